// The diagnosis (DESIGN.md sec. 1.3, 2.6): where the baseline charging model
// and an experiment table disagree, and which physics of the mechanism
// library (tribo/dem/charge_mechanisms.hpp) the baseline left out.
//
// Diagnose() fits the baseline (Delta phi per humidity), judges it against
// the readings' uncertainties, maps its standardized residuals over RH x
// mass loading x part of the charging curve, then fits every mechanism of
// the registry (and the best one paired with each other) with the reduced
// forward model and scores them by chi^2, AICc, BIC, a likelihood-ratio test
// against the baseline and the error on held-out mass loadings. Its verdict comes from
// those statistics alone: nothing of a table but its readings is read.
//
// How a candidate is fitted. A mechanism's parameter that the registry marks
// humidity dependent is fitted per humidity, the others once for the table;
// Delta phi is always per humidity. When every mechanism of a candidate is
// linear in Delta phi (MechanismSpec::linearity: all but a cap or a
// threshold on the charge), the replay is linear in Delta phi and in a
// linear_response parameter (the initial charge), so those are solved in
// closed form for every value of the other parameters (variable
// projection), and the search runs over the rest: NLopt's DIRECT-L over the
// parameters shared by all humidities, a grid per humidity for the
// per-humidity ones, then Ceres (bounded Levenberg-Marquardt, derivatives by
// forward differences of the projected residuals) from the two best starts.
// Log-scale parameters are searched in log10. Standard errors come from the
// Jacobian of the weighted residuals at the optimum over all parameters;
// a parameter on a bound of its range has none (its effect is below what the
// readings resolve, or beyond the range). Nothing here branches on a
// mechanism's keyword: what a mechanism says about itself (linearity,
// ranges searched, prose, exclusive groups) is on its registry entry.
//
// The pieces (internal, tribo/calibration/detail/): diagnosis_layout (the
// table's readings indexed), diagnosis_candidate (a candidate's coordinates
// and replays), candidate_fit (its fit, scores, errors and profiles),
// residual_map (the map and the structure tests), mechanism_detectability
// (what a table could not reveal), diagnosis_verdict (the decision) and
// diagnosis_report (the words and diagnosis.txt).
#pragma once

#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/statistics.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration {

struct DiagnosisOptions {
  // The baseline explains the table when the p-value of its chi^2 is at
  // least this, and no candidate's likelihood-ratio test passes
  // `lrt_significance` divided by the number of single mechanisms tried
  // (Bonferroni).
  double significance = 0.01;
  double lrt_significance = 1e-3;
  // A candidate explains the table when its chi^2 p-value is at least this.
  double acceptable_p_value = 1e-3;
  // Two candidates within this AICc of each other explain it about equally.
  double ambiguity_aicc = 2.0;
  // Also fit the best single mechanism paired with each of the others, when
  // a mismatch is detected and it leaves chi^2 with a p-value below this.
  bool pairs = true;
  double pairs_below_p_value = 0.05;
  // The mechanisms tried (registry keywords); empty: every one.
  std::vector<std::string> mechanisms;
  bool held_out = true;   // the held-out-mass-loading error of every candidate
  int threads = 0;        // OpenMP threads for the replays (0: all)
  // Called with a line of progress ("leakage: fitted", ...) when set.
  std::function<void(int done, int total, const std::string& what)> progress;
};

// One fitted mechanism parameter, at one humidity or shared by all (rh NaN).
struct FittedParameter {
  std::string mechanism;             // keyword
  std::string name;                  // the registry's, with its unit
  double rh_percent = std::numeric_limits<double>::quiet_NaN();
  double value = 0.0;
  double standard_error = std::numeric_limits<double>::quiet_NaN();  // NaN: at a bound, or not resolved
  bool log_scale = false;
  double log10_standard_error = std::numeric_limits<double>::quiet_NaN();  // of log10(value), log-scale ones
  double lower = 0.0, upper = 0.0;   // the range searched
  bool at_bound = false;
  bool no_effect = false;            // moves no reading at its value: not resolved, not counted
  bool from_profile = false;         // its effect comes in steps: the error from the chi^2 profile (+-1)
  bool closed_form = false;          // solved in closed form (q/m is linear in it): no search coordinate
  // The two-standard-error range from the profile of chi^2 (every other
  // quantity refitted, chi^2 within 4 of its minimum): value +- 2 SE for a
  // parameter whose chi^2 is a parabola, asymmetric where it is not (a
  // leakage time far beyond the vibration time, whose effect fades as it
  // grows). An end that reaches the range searched is open there. NaN:
  // not profiled (only the chosen model's parameters are).
  double range_2se_lower = std::numeric_limits<double>::quiet_NaN();
  double range_2se_upper = std::numeric_limits<double>::quiet_NaN();
  bool range_open_lower = false, range_open_upper = false;
};

struct CandidateFit {
  std::string name;                  // "baseline", "leakage", "leakage+initial_charge"
  std::vector<std::string> mechanisms;
  std::vector<double> rh_percent;    // the table's humidities, ascending
  std::vector<double> delta_phi_eV, delta_phi_se_eV;  // per humidity
  std::vector<FittedParameter> parameters;
  // Every fitted quantity's name and their covariance (row-major), Delta
  // phi first; parameters on a bound are left out.
  std::vector<std::string> covariance_names;
  std::vector<double> covariance;
  std::vector<double> predicted_uC_per_kg;  // at every reading, table order
  double chi2 = 0.0;
  int readings = 0;
  int fitted = 0;                    // k: Delta phi values plus mechanism parameters
  double aicc = 0.0, bic = 0.0;
  double p_value = 0.0;              // of chi^2 with readings - k degrees of freedom
  double lrt_p_value = 1.0;          // against the baseline (1 for the baseline)
  double held_out_rms_sigma = std::numeric_limits<double>::quiet_NaN();  // NaN: one mass loading only
  bool errors_from_dem = false;      // standard errors from the coupled DEM's sensitivities (ErrorsFromDemSensitivities)
  double reduced_chi2() const { return readings > fitted ? chi2 / (readings - fitted) : std::numeric_limits<double>::quiet_NaN(); }
  // The mechanisms as sub-model settings at humidity k (what the coupled DEM
  // runs in the fidelity check), each parameter a constant there.
  std::vector<dem::MechanismSetting> SettingsAt(std::size_t humidity) const;
  std::vector<std::vector<std::vector<double>>> values;  // [humidity][mechanism][parameter], natural units
};

// A cell of the residual map: the baseline's standardized residuals
// (model - reading) / sigma at one humidity, mass loading and part of the
// charging curve.
struct ResidualCell {
  double rh_percent = 0.0;
  double mass_loading_g = 0.0;
  std::string phase;                 // "start", "rise", "plateau"
  int readings = 0;
  double mean_sigma = 0.0;           // mean standardized residual
  double mean_relative = 0.0;        // mean (|model| - |reading|) / the series' largest |reading|
  double z = 0.0;                    // mean_sigma * sqrt(readings): significance of the cell
};

struct StructureTest {
  std::string name;                  // "runs in time", "trend with time", ...
  double statistic = 0.0;
  double p_value = 1.0;
  std::string meaning;
};

enum class Verdict {
  kNoMissingPhysics,  // the baseline fits within the uncertainties
  kExplained,         // a candidate is chosen (possibly with a runner-up within the AICc margin)
  kNotExplained,      // the mismatch is real, and no candidate fits within the uncertainties
};

struct DiagnosisReport {
  Verdict verdict = Verdict::kNoMissingPhysics;
  std::string headline;              // the one line a person reads first
  CandidateFit baseline;
  std::vector<CandidateFit> candidates;  // ranked by AICc, best first
  int chosen = -1;                   // into candidates (kExplained), else -1
  std::vector<int> equally_good;     // other candidates within the AICc margin of the chosen
  std::string distinguishing_measurement;  // what would tell the chosen and the equally good apart
  bool pairs_tried = false;
  std::vector<ResidualCell> residual_map;
  std::vector<StructureTest> structure;
  std::string location;              // the mismatch in words ("" when none)
  std::string reasoning;             // why the chosen model (or none)
  // Mechanisms this table could not have revealed at a typical setting:
  // their effect there, after refitting Delta phi, within the noise.
  std::vector<std::string> undetectable;
  std::vector<std::string> undetectable_reason;
  std::vector<std::string> lines;    // diagnosis.txt
};

// Throws tribo::InputError when the model has no record of one of the
// table's bed conditions.
DiagnosisReport Diagnose(const ExperimentTable& table, const ReducedChargingModel& model,
                         const DiagnosisOptions& options = {});

// The fit of `fit`'s mechanisms again, from its parameters, with
// `correction_uC_per_kg` (one per reading, table order) added to the reduced
// model's predictions: the coupled DEM's difference from the reduced model
// at `fit`'s parameters (the fidelity check's), so that the parameters come
// out as the coupled DEM's to first order (a defect correction). Scores
// against `baseline` as in Diagnose.
CandidateFit RefitWithCorrection(const ExperimentTable& table, const ReducedChargingModel& model,
                                 const CandidateFit& fit, const CandidateFit& baseline,
                                 const std::vector<double>& correction_uC_per_kg, const DiagnosisOptions& options = {});

// The coupled DEM's response to one fitted mechanism parameter of a
// corrected fit: q/m at every reading (table order) with the parameter
// moved by `step` in the fit's coordinate (log10 of the value for
// log-scale parameters), everything else held, and at the fit itself.
// Readings the parameter cannot reach (other humidities, for a parameter
// per humidity) carry the same value in both.
struct DemSensitivity {
  std::size_t parameter = 0;  // index into CandidateFit::parameters
  double step = 0.0;
  std::vector<double> shifted_uC_per_kg, at_fit_uC_per_kg;
};

// The standard errors (and two-standard-error profile ranges) of a fit
// corrected by the coupled DEM (RefitWithCorrection's result, with the
// correction it was fitted with), from the DEM's own sensitivities: the
// reduced model's Jacobian with the columns of the given parameters
// replaced by the DEM's differences. Where the reduced model is more (or
// less) sensitive to a parameter than the DEM, its errors would be too
// small (large); the profile ranges are stretched about the value by the
// same ratio of errors.
void ErrorsFromDemSensitivities(const ExperimentTable& table, const ReducedChargingModel& model,
                                const std::vector<double>& correction_uC_per_kg,
                                const std::vector<DemSensitivity>& sensitivities, CandidateFit& fit,
                                const DiagnosisOptions& options = {});

// Throws tribo::ConfigError ("WHAT: no mechanism 'x'; the library has ...")
// for a keyword no mechanism of the registry has.
void CheckMechanismKeywords(const std::vector<std::string>& keywords, const std::string& what);

// A fit's mechanism parameters ("leakage.time_constant_s at RH 50 % = 120
// +- 15; ...") and its Delta phi per humidity, in words.
std::string DescribeParameters(const CandidateFit& fit);
std::string DescribeDeltaPhi(const CandidateFit& fit);

// "no missing physics detected", "explained", "not explained by the library".
const char* VerdictName(Verdict verdict);

}  // namespace tribo::calibration
