// The result files of `tribocal fit`, `validate` and `diagnose`, in one place:
// their names, the layout of every table (CSV and HDF5, result_tables.hpp)
// and the JSON records. The commands write what these functions return, and
// `export` reads a fit's results file back through ReadFitCurves, so the
// writer and the reader cannot drift apart.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "tribo/calibration/dem_correction.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/fidelity_check.hpp"
#include "tribo/calibration/fit_delta_phi.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/holdout_validation.hpp"
#include "tribo/calibration/result_tables.hpp"

namespace tribo::calibration {

// What a command writes: text files (CSV, JSON, TOML, text) and one HDF5
// results file of tables with the inputs as its root attributes.
struct ResultFiles {
  std::vector<std::pair<std::string, std::string>> texts;  // file name, contents
  std::string hdf5_name;
  ResultAttributes hdf5_attributes;
  std::vector<ResultTable> hdf5_tables;
};

// Every file name each command may write, plots included: a run removes
// those of an earlier run that it does not write itself.
const std::vector<std::string>& FitOutputNames();
const std::vector<std::string>& ValidateOutputNames();
const std::vector<std::string>& DiagnoseOutputNames();

// The files of `tribocal fit`: the per-humidity fits, residuals, predicted
// curves, the curve forms (humidity_curves, delta_phi_curve, and in the
// HDF5 file curve_parameters and curve_covariance for export), the
// responses, the fidelity check when it ran, humidity_curve.toml for
// `tribocal simulate`, fit.json and fit.h5.
ResultFiles FitResultFiles(const PreparedCalibration& run, const DeltaPhiFit& fit,
                           const std::optional<FidelityCheck>& fidelity);

// The files of `tribocal validate` (validation.csv per held-out reading,
// validation_summary.csv per humidity and mass loading, .json, .h5).
ResultFiles ValidationResultFiles(const PreparedCalibration& run, const std::vector<double>& holdout_mass_g,
                                  const HoldoutValidation& validation);

// The files of `tribocal diagnose` (diagnosis.txt, candidates.csv,
// readings.csv, fidelity.csv when the DEM check ran, .json, .h5).
ResultFiles DiagnosisResultFiles(const PreparedCalibration& run, const DiagnosisReport& report,
                                 const std::optional<DemCorrection>& correction);

// A curve form of a fit as its results file holds it.
struct StoredCurve {
  CurveForm form = CurveForm::kLinear;
  std::vector<std::string> names;        // the parameters', with units
  std::vector<double> parameters;
  std::vector<double> covariance;        // k x k, row-major; NaN where the fit had none
  double chi2 = 0.0, reduced_chi2 = 0.0, p_value = 0.0, aicc = 0.0;  // NaN where undefined
};

// A fit's results file read back (what `tribocal export` needs).
struct StoredFit {
  std::vector<double> rh_percent, work_function_difference_eV, standard_error_eV;  // per humidity
  std::vector<bool> converged;
  std::string table, config;             // the inputs' paths as the fit was given them
  std::string selected_curve;            // "" when the fit selected none
  std::string selected_curve_reason;
};

// Throws tribo::InputError naming `path` when a table or column is missing.
StoredFit ReadFitResults(const ResultsFile& file, const std::string& path);
// The curve forms of the fit, ranked ("linear, exponential, ..."); InputError
// when it has none (fewer than two humidities).
std::string FitCurveForms(const ResultsFile& file, const std::string& path);
// The curve `form_name` of the fit: tribo::ConfigError naming --form when
// there is no such form or the fit has none of it; InputError when its
// parameters are incomplete.
StoredCurve ReadFitCurve(const ResultsFile& file, const std::string& path, const std::string& form_name);

}  // namespace tribo::calibration
