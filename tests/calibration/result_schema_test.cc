// The one result schema (result_schema.hpp): what fit writes, export reads
// back; and the names of the files every command writes are its outputs.
#include "tribo/calibration/result_schema.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include "tribo/calibration/curve_export.hpp"
#include "tribo/calibration/fit_delta_phi.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

namespace fs = std::filesystem;

// q/m = Delta phi (-m t), with m in g and t in s.
class ProportionalModel : public ForwardModel {
 public:
  Prediction Predict(double phi, const Measurement& m) const override {
    const double per_eV = -m.mass_loading_g * m.time_s;
    return {phi * per_eV, per_eV};
  }
};

// Four humidities on the line Delta phi = 0.9 - 0.008 RH, two readings each.
PreparedCalibration FourHumidities() {
  PreparedCalibration run;
  run.request.table_path = "table.csv";
  run.request.config_path = "bed.toml";
  ExperimentTable& t = run.inputs.table;
  int line = 1;
  for (const double rh : {20.0, 40.0, 60.0, 80.0})
    for (const double time : {1.0, 2.0}) {
      Measurement m;
      m.line = ++line;
      m.rh_percent = rh;
      m.mass_loading_g = 1.0;
      m.time_s = time;
      m.q_per_m_uC_per_kg = -(0.9 - 0.008 * rh) * time * (1.0 + (time == 1.0 ? 0.01 : -0.01));
      m.sigma_uC_per_kg = 0.02;
      t.rows.push_back(m);
    }
  run.forward.responses[BedCondition{1.0, 0.0, 0.0}] = ChargingResponse{{0.0, 1.0, 2.0}, {0.0, -1.0, -2.0}};
  run.forward.model = std::make_unique<ProportionalModel>();
  return run;
}

TEST(ResultSchema, WhatFitWritesExportReadsBack) {
  const PreparedCalibration run = FourHumidities();
  const DeltaPhiFit fit = FitDeltaPhi(run.inputs.table, *run.forward.model, {});
  ASSERT_EQ(fit.fits.size(), 4u);
  ASSERT_TRUE(fit.choice);
  const ResultFiles files = FitResultFiles(run, fit, std::nullopt);
  const auto& names = FitOutputNames();
  EXPECT_NE(std::find(names.begin(), names.end(), files.hdf5_name), names.end());
  for (const auto& [name, text] : files.texts) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name << " is not among fit's outputs";
    EXPECT_FALSE(text.empty()) << name;
  }

  const fs::path dir = fs::temp_directory_path() / "tribocal_result_schema_test";
  fs::create_directories(dir);
  const std::string path = (dir / files.hdf5_name).string();
  WriteResultsHdf5(path, files.hdf5_attributes, files.hdf5_tables);
  const ResultsFile file = ReadResultsHdf5(path);
  const StoredFit stored = ReadFitResults(file, path);
  ASSERT_EQ(stored.rh_percent.size(), 4u);
  for (std::size_t h = 0; h < 4; ++h) {
    EXPECT_EQ(stored.rh_percent[h], fit.fits[h].rh_percent);
    EXPECT_EQ(stored.work_function_difference_eV[h], fit.fits[h].work_function_difference_eV);
    EXPECT_EQ(stored.standard_error_eV[h], fit.fits[h].standard_error_eV);
    EXPECT_EQ(stored.converged[h], fit.fits[h].converged);
  }
  EXPECT_EQ(stored.table, "table.csv");
  EXPECT_EQ(stored.config, "bed.toml");
  EXPECT_EQ(stored.selected_curve, CurveFormName(fit.choice->curve.form));
  std::string forms;
  for (const auto& c : fit.curves) forms += (forms.empty() ? "" : ", ") + CurveFormName(c.form);
  EXPECT_EQ(FitCurveForms(file, path), forms);

  const StoredCurve linear = ReadFitCurve(file, path, "linear");
  const auto it = std::find_if(fit.curves.begin(), fit.curves.end(),
                               [](const CurveFit& c) { return c.form == CurveForm::kLinear; });
  ASSERT_NE(it, fit.curves.end());
  EXPECT_EQ(linear.parameters, it->parameters);
  EXPECT_EQ(linear.names, CurveParameterNames(CurveForm::kLinear));
  ASSERT_EQ(linear.covariance.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(linear.covariance[k], it->covariance[k]);
  EXPECT_EQ(linear.chi2, it->chi2);
  EXPECT_THROW(ReadFitCurve(file, path, "no_such_form"), ConfigError);

  // Export from the same file: the curve at the fitted humidities.
  CurveExportOptions options;
  options.form = "linear";
  options.rh_grid = "20,80";
  options.format = "csv";
  const CurveExport exported = ExportCurve(path, options);
  EXPECT_EQ(exported.form, "linear");
  EXPECT_EQ(exported.points, 2u);
  EXPECT_FALSE(exported.extrapolated);
  EXPECT_NE(exported.text.find("\n20," + RoundTripText(it->Evaluate(20.0)) + ","), std::string::npos) << exported.text;
  fs::remove_all(dir);
}

TEST(ResultSchema, AResultsFileWithoutTheFitsTableIsRefusedByName) {
  const fs::path path = fs::temp_directory_path() / "tribocal_result_schema_empty.h5";
  ResultTable other{"other", {}};
  other.Number("x", "1", {1.0});
  WriteResultsHdf5(path.string(), {}, {other});
  try {
    ReadFitResults(ReadResultsHdf5(path.string()), path.string());
    ADD_FAILURE() << "read a file without /work_function_fit";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(path.string() + ": no /work_function_fit table", 0), 0u) << e.what();
  }
  fs::remove(path);
}

}  // namespace
}  // namespace tribo::calibration
