// The plots of the calibration commands, as gnuplot scripts run in the
// output folder (their data: the result CSVs written beside them, or inline).
// A missing gnuplot is a warning: the plots are left out, nothing else.
#pragma once

#include <filesystem>
#include <optional>
#include <vector>

#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"

namespace tribo::app {

// Runs a gnuplot script (removed after), warning when no plot came of it.
void RunGnuplot(const std::filesystem::path& script, const std::filesystem::path& png, const char* what);

// fit.png: Delta phi per humidity with the curve forms (the chosen one's 1-
// and 2-sigma bands), and the readings against the predictions; from
// work_function_fit.csv, delta_phi_curve.csv and residuals.csv in `dir`.
void PlotFit(const std::filesystem::path& dir, const std::vector<calibration::CurveFit>& curves,
             const std::optional<calibration::CurveChoice>& choice, double rh_lo, double rh_hi,
             const std::filesystem::path& png);
// q_per_m.png of fit: q/m against time per mass loading, readings and the
// fit's curves (residuals.csv, predicted_curves.csv).
void PlotCurves(const std::filesystem::path& dir, const calibration::ExperimentTable& table,
                const std::filesystem::path& png);
// validation.png: held-out readings against their predictions (validation.csv beside it).
void PlotValidation(const std::filesystem::path& png);

// The plots of diagnose: the baseline's residual map, the readings with the
// baseline and the chosen model, the candidates' AICc, and the parameters.
void PlotResidualMap(const std::filesystem::path& dir, const calibration::DiagnosisReport& r,
                     const calibration::ExperimentTable& table, const std::filesystem::path& png);
void PlotReadings(const std::filesystem::path& dir, const calibration::DiagnosisReport& r,
                  const calibration::ExperimentTable& table, const std::filesystem::path& png);
void PlotRanking(const std::filesystem::path& dir, const calibration::DiagnosisReport& r,
                 const std::filesystem::path& png);
void PlotParameters(const std::filesystem::path& dir, const calibration::DiagnosisReport& r,
                    const std::filesystem::path& png);

}  // namespace tribo::app
