// `tribocal export` on the results of a fit of a small bed at five
// humidities: the exported curve is the fit's, its TOML form is what
// `tribocal simulate` reads, its band is the delta method of the fit's
// covariance, and a grid beyond the fitted range is refused unless asked for.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "simulate_test_support.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/dem/bed_config.hpp"

namespace tribo::app::testing {
namespace {

class ExportCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new TempFolder;
    WriteText(tmp_->config(), ConfigText::SmallCalibrationBed().Render());
    const std::string table = (tmp_->case_dir() / "table.csv").string();
    const std::string key = (tmp_->case_dir() / "key.json").string();
    RunResult r = RunTribocalCommand(
        *tmp_, "synthesize",
        {"-c", tmp_->config().string(), "--rh", "10,30,50,70,90", "--mass", "0.03,0.05", "--time", "0.5,1",
         "--noise", "0.02", "--noise-floor", "0.001", "--seed", "6", "-o", table, "--answer-key", key, "-q"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    fit_dir_ = new std::string((tmp_->case_dir() / "fit").string());
    r = RunTribocalCommand(*tmp_, "fit", {table, "-c", tmp_->config().string(), "-o", *fit_dir_, "-q", "--no-plot"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() {
    delete fit_dir_;
    delete tmp_;
  }

  // The fit's record of its selected curve: form and parameters in order.
  static std::pair<calibration::CurveForm, std::vector<double>> SelectedCurve(nlohmann::json* record = nullptr) {
    const auto fit = nlohmann::json::parse(ReadText(*fit_dir_ + "/fit.json"));
    const std::string form = fit["selected_curve"].get<std::string>();
    for (const auto& c : fit["humidity_curves"])
      if (c["form"] == form) {
        calibration::CurveForm f{};
        EXPECT_TRUE(calibration::CurveFormOf(form, f));
        std::vector<double> p;
        for (const auto& name : calibration::CurveParameterNames(f)) p.push_back(c["parameters"][name].get<double>());
        if (record) *record = c;
        return {f, p};
      }
    ADD_FAILURE() << "no selected curve in fit.json";
    return {};
  }

  static TempFolder* tmp_;
  static std::string* fit_dir_;
};
TempFolder* ExportCli::tmp_ = nullptr;
std::string* ExportCli::fit_dir_ = nullptr;

TEST_F(ExportCli, TheExportedCurveIsTheFitsAtTheFittedHumidities) {
  const std::string out = (tmp_->case_dir() / "curve.json").string();
  const RunResult r = RunTribocalCommand(*tmp_, "export", {*fit_dir_, "--rh", "10,30,50,70,90", "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto [form, p] = SelectedCurve();
  const auto j = nlohmann::json::parse(ReadText(out));
  EXPECT_EQ(j["form"].get<std::string>(), calibration::CurveFormName(form));
  ASSERT_EQ(j["grid"].size(), 5u);
  for (const auto& row : j["grid"]) {
    const double rh = row["rh_percent"].get<double>();
    EXPECT_NEAR(row["delta_phi_eV"].get<double>(), calibration::EvaluateCurve(form, p, rh), 1e-12) << rh;
    EXPECT_FALSE(row["extrapolated"].get<bool>());
  }
  // The per-humidity values are the fit's own.
  const auto fit = nlohmann::json::parse(ReadText(*fit_dir_ + "/fit.json"));
  ASSERT_EQ(j["per_humidity"].size(), fit["work_function_fits"].size());
  for (std::size_t k = 0; k < j["per_humidity"].size(); ++k)
    EXPECT_EQ(j["per_humidity"][k]["delta_phi_eV"], fit["work_function_fits"][k]["work_function_difference_eV"]);
  EXPECT_EQ(j["fitted_range_percent"], nlohmann::json({10.0, 90.0}));
}

TEST_F(ExportCli, TheTomlFormIsWhatSimulateReads) {
  const std::string out = (tmp_->case_dir() / "curve.toml").string();
  const RunResult r = RunTribocalCommand(*tmp_, "export", {*fit_dir_, "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // The exported table's two lines, verbatim, in a bed config at 40 % RH.
  std::string rh_line, phi_line;
  for (const auto& line : Lines(ReadText(out))) {
    if (line.rfind("rh_percent = ", 0) == 0) rh_line = line.substr(13);
    if (line.rfind("work_function_difference_eV = ", 0) == 0) phi_line = line.substr(30);
  }
  ASSERT_FALSE(rh_line.empty());
  ASSERT_FALSE(phi_line.empty());
  const fs::path config = tmp_->case_dir() / "bed_from_export.toml";
  WriteText(config, ConfigText::SmallCalibrationBed()
                        .Set("charging.humidity_curve", "rh_percent", rh_line)
                        .Set("charging.humidity_curve", "work_function_difference_eV", phi_line)
                        .Render());
  const dem::BedConfig c = dem::ReadBedConfig(config.string());
  const auto [form, p] = SelectedCurve();
  ASSERT_TRUE(c.humidity_curve.has_value());
  EXPECT_DOUBLE_EQ(c.humidity_curve->min_rh_percent(), 10.0);
  EXPECT_DOUBLE_EQ(c.humidity_curve->max_rh_percent(), 90.0);
  for (double rh = 10.0; rh <= 90.0; rh += 1.0)
    EXPECT_NEAR(c.humidity_curve->Evaluate(rh), calibration::EvaluateCurve(form, p, rh), 1e-12) << rh;
  EXPECT_NEAR(c.simulation.charging.work_function_difference_eV, calibration::EvaluateCurve(form, p, 40.0), 1e-12);
}

TEST_F(ExportCli, TheBandIsTheDeltaMethodOfTheFitsCovariance) {
  const std::string out = (tmp_->case_dir() / "band.json").string();
  const RunResult r = RunTribocalCommand(*tmp_, "export", {*fit_dir_, "--rh", "10:90:20", "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json record;
  const auto [form, p] = SelectedCurve(&record);
  const auto j = nlohmann::json::parse(ReadText(out));
  const std::size_t k = p.size();
  std::vector<double> cov;
  for (const auto& row : record["covariance"])
    for (const auto& v : row) cov.push_back(v.get<double>());
  ASSERT_EQ(cov.size(), k * k);
  for (const auto& row : j["grid"]) {
    const double rh = row["rh_percent"].get<double>();
    // The gradient by central differences.
    std::vector<double> g(k), q = p;
    for (std::size_t a = 0; a < k; ++a) {
      const double h = 1e-6 * std::max(1.0, std::abs(p[a]));
      q[a] = p[a] + h;
      const double up = calibration::EvaluateCurve(form, q, rh);
      q[a] = p[a] - h;
      g[a] = (up - calibration::EvaluateCurve(form, q, rh)) / (2.0 * h);
      q[a] = p[a];
    }
    double var = 0.0;
    for (std::size_t a = 0; a < k; ++a)
      for (std::size_t b = 0; b < k; ++b) var += g[a] * cov[a * k + b] * g[b];
    const double sigma = row["sigma_eV"].get<double>(), phi = row["delta_phi_eV"].get<double>();
    EXPECT_GT(sigma, 0.0);
    EXPECT_NEAR(sigma, std::sqrt(var), 1e-6 * std::sqrt(var)) << rh;
    EXPECT_NEAR(row["upper_2sigma_eV"].get<double>() - phi, 2.0 * sigma, 1e-12);
    EXPECT_NEAR(phi - row["lower_1sigma_eV"].get<double>(), sigma, 1e-12);
  }
}

TEST_F(ExportCli, AGridBeyondTheFittedRangeNeedsExtrapolate) {
  const std::string out = (tmp_->case_dir() / "wide.csv").string();
  RunResult r = RunTribocalCommand(*tmp_, "export", {*fit_dir_, "--rh", "0:100:5", "-o", out});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--rh: 4 of the 21 humidities lie outside the fitted range 10-90 %"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("give --extrapolate"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  r = RunTribocalCommand(*tmp_, "export", {*fit_dir_, "--rh", "0:100:5", "--extrapolate", "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = ReadText(out);
  EXPECT_NE(text.find("4 grid humidities lie outside it (extrapolated, --extrapolate)"), std::string::npos) << text;
  const auto lines = Lines(text);
  std::size_t flagged = 0, rows = 0;
  for (const auto& line : lines) {
    if (line.empty() || line[0] == '#' || line.rfind("rh_percent", 0) == 0) continue;
    ++rows;
    flagged += line.back() == '1' ? 1 : 0;
  }
  EXPECT_EQ(rows, 21u);
  EXPECT_EQ(flagged, 4u);  // 0, 5, 95 and 100 %
}

TEST_F(ExportCli, BadRequestsAreOneMessageAndNoFile) {
  const std::string out = (tmp_->case_dir() / "bad.csv").string();
  auto refused = [&](const std::vector<std::string>& args, const std::string& message) {
    std::vector<std::string> all = args;
    all.push_back("-o");
    all.push_back(out);
    const RunResult r = RunTribocalCommand(*tmp_, "export", all);
    EXPECT_EQ(r.exit_code, 2) << message;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << message;
  };
  refused({*fit_dir_, "--form", "spline"}, "--form spline: no such curve form; ");
  refused({*fit_dir_, "--rh", "10:90"}, "--rh '10:90': expected LO:HI:STEP");
  refused({*fit_dir_, "--rh", "50,30"}, "humidities must increase strictly; 30 follows 50");
  refused({*fit_dir_, "--rh", "20,x"}, "'x' is not a number");
  refused({*fit_dir_, "--format", "xlsx"}, "--format xlsx: allowed are csv, json, toml");
  refused({(tmp_->case_dir() / "nowhere").string()}, "no such file (give a `tribocal fit` output folder or its fit.h5)");
  refused({tmp_->config().string()}, "not an HDF5 file");
  // A file on which HDF5 itself reads freed memory (found by fuzzing): the
  // reading child process dies, tribocal says so and writes nothing.
  const std::string hostile = std::string(TRIBOCAL_SOURCE_DIR) + "/tests/data/fuzz/checkpoint_hdf5_use_after_free.h5";
  refused({hostile}, hostile + ": cannot read the results file");
}

}  // namespace
}  // namespace tribo::app::testing
