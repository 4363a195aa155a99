// Fitting Delta phi per humidity and the Delta phi(RH) curves, on forward
// models whose answers are known in closed form.
#include "tribo/calibration/work_function_fit.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/calibration/statistics.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

// q/m per eV rising to a saturation that falls with the mass loading, as the
// wall charge caps it (DESIGN.md sec. 2.7): -40 / m_g^0.5 (1 - exp(-t / 100 s)).
ChargingResponse AnalyticResponse(double mass_loading_g) {
  ChargingResponse r;
  for (int k = 0; k <= 600; ++k) {
    const double t = 1.0 * k;
    r.time_s.push_back(t);
    r.q_per_m_uC_per_kg_per_eV.push_back(-40.0 / std::sqrt(mass_loading_g) * (1.0 - std::exp(-t / 100.0)));
  }
  return r;
}

LinearResponseModel AnalyticModel() {
  std::map<BedCondition, ChargingResponse> responses;
  for (double m : {5.0, 10.0, 20.0}) responses[BedCondition{m, 0.0, 0.0}] = AnalyticResponse(m);
  return LinearResponseModel(std::move(responses));
}

std::vector<Measurement> Readings(const LinearResponseModel& model, double rh, double phi, double sigma,
                                  std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<Measurement> rows;
  int line = 2;
  for (double m : {5.0, 10.0, 20.0})
    for (double t : {60.0, 180.0, 300.0, 600.0}) {
      Measurement r;
      r.rh_percent = rh;
      r.mass_loading_g = m;
      r.time_s = t;
      r.sigma_uC_per_kg = sigma;
      r.line = line++;
      r.q_per_m_uC_per_kg = model.Predict(phi, r).q_per_m_uC_per_kg + noise(rng);
      rows.push_back(r);
    }
  return rows;
}

TEST(ChargingResponse, InterpolatesLinearlyAndRefusesTimesBeyondTheRun) {
  ChargingResponse r{{0.0, 10.0, 30.0}, {0.0, -2.0, -4.0}};
  EXPECT_DOUBLE_EQ(r.At(0.0), 0.0);
  EXPECT_DOUBLE_EQ(r.At(5.0), -1.0);
  EXPECT_DOUBLE_EQ(r.At(10.0), -2.0);
  EXPECT_DOUBLE_EQ(r.At(20.0), -3.0);
  EXPECT_DOUBLE_EQ(r.At(30.0), -4.0);
  EXPECT_THROW(r.At(31.0), InputError);
}

TEST(WorkFunctionFit, RecoversDeltaPhiWithTheAnalyticStandardError) {
  const LinearResponseModel model = AnalyticModel();
  std::mt19937_64 rng(7);
  const double sigma = 0.3;
  int within_two_sigma = 0;
  const int trials = 40;
  for (int trial = 0; trial < trials; ++trial) {
    const auto rows = Readings(model, 30.0, 0.62, sigma, rng);
    const WorkFunctionFit fit = FitWorkFunction(rows, model);
    ASSERT_TRUE(fit.converged);
    // Linear least squares: sigma_phi^2 = 1 / sum (r_k / sigma)^2.
    double s = 0.0;
    for (const auto& r : rows) {
      const double g = model.Predict(1.0, r).q_per_m_uC_per_kg;
      s += g * g / (sigma * sigma);
    }
    EXPECT_NEAR(fit.standard_error_eV, 1.0 / std::sqrt(s), 1e-9);
    // ... and the estimate is the closed-form one.
    double num = 0.0;
    for (const auto& r : rows) num += model.Predict(1.0, r).q_per_m_uC_per_kg * r.q_per_m_uC_per_kg / (sigma * sigma);
    EXPECT_NEAR(fit.work_function_difference_eV, num / s, 1e-9);
    if (std::abs(fit.work_function_difference_eV - 0.62) < 2.0 * fit.standard_error_eV) ++within_two_sigma;
    EXPECT_EQ(fit.num_points, 12);
    EXPECT_EQ(fit.residuals.size(), 12u);
  }
  // 95 % coverage expected; 40 trials put 34 or more inside with probability > 0.99.
  EXPECT_GE(within_two_sigma, 34);
}

TEST(WorkFunctionFit, ReducedChiSquareNearOneWhenTheModelIsRight) {
  const LinearResponseModel model = AnalyticModel();
  std::mt19937_64 rng(11);
  double sum = 0.0;
  const int trials = 50;
  for (int trial = 0; trial < trials; ++trial)
    sum += FitWorkFunction(Readings(model, 50.0, 0.4, 0.2, rng), model).reduced_chi2();
  EXPECT_NEAR(sum / trials, 1.0, 0.15);  // mean of chi^2_11 / 11 over 50 draws: sd 0.06
}

TEST(WorkFunctionFit, PerHumidityFitsEachHumidityAlone) {
  const LinearResponseModel model = AnalyticModel();
  std::mt19937_64 rng(3);
  ExperimentTable table;
  for (auto [rh, phi] : {std::pair{70.0, 0.3}, std::pair{10.0, 0.8}, std::pair{40.0, 0.6}})
    for (const auto& r : Readings(model, rh, phi, 0.05, rng)) table.rows.push_back(r);
  const auto fits = FitWorkFunctionPerHumidity(table, model);
  ASSERT_EQ(fits.size(), 3u);
  EXPECT_EQ(fits[0].rh_percent, 10.0);
  EXPECT_NEAR(fits[0].work_function_difference_eV, 0.8, 4.0 * fits[0].standard_error_eV);
  EXPECT_NEAR(fits[1].work_function_difference_eV, 0.6, 4.0 * fits[1].standard_error_eV);
  EXPECT_NEAR(fits[2].work_function_difference_eV, 0.3, 4.0 * fits[2].standard_error_eV);
}

TEST(WorkFunctionFit, NoSensitivityIsAnError) {
  const LinearResponseModel model = AnalyticModel();
  Measurement at_start;
  at_start.rh_percent = 30.0;
  at_start.mass_loading_g = 5.0;
  at_start.time_s = 0.0;  // q/m(0) = 0 for every Delta phi
  at_start.sigma_uC_per_kg = 1.0;
  at_start.line = 9;
  const std::vector<Measurement> rows{at_start};
  EXPECT_THROW(FitWorkFunction(rows, model), InputError);
  Measurement unknown = at_start;
  unknown.time_s = 60.0;
  unknown.mass_loading_g = 7.0;  // no response simulated for it
  EXPECT_THROW(FitWorkFunction(std::vector<Measurement>{unknown}, model), InputError);
}

std::vector<HumidityPoint> PointsOf(CurveForm form, const std::vector<double>& p, double error_eV) {
  std::vector<HumidityPoint> points;
  for (double rh : {10.0, 20.0, 35.0, 50.0, 65.0, 80.0, 90.0})
    points.push_back({rh, EvaluateCurve(form, p, rh), error_eV});
  return points;
}

TEST(HumidityCurveFit, EachFormRecoversItsOwnParameters) {
  const std::vector<std::pair<CurveForm, std::vector<double>>> cases = {
      {CurveForm::kLinear, {0.9, -0.008}},
      {CurveForm::kExponential, {0.9, 60.0}},
      {CurveForm::kLogistic, {0.8, 55.0, 12.0}},
      {CurveForm::kGab, {0.85, 8.0, 0.8}},
      {CurveForm::kLogistic4, {0.8, 45.0, 10.0, 0.15}},
      {CurveForm::kGabOffset, {0.85, 8.0, 0.8, 0.1}}};
  for (const auto& [form, truth] : cases) {
    const CurveFit fit = FitHumidityCurve(form, PointsOf(form, truth, 0.01));
    ASSERT_TRUE(fit.converged) << CurveFormName(form);
    EXPECT_LT(fit.chi2, 1e-8) << CurveFormName(form);
    for (std::size_t k = 0; k < truth.size(); ++k)
      EXPECT_NEAR(fit.parameters[k], truth[k], 1e-4 * std::abs(truth[k])) << CurveFormName(form) << " p" << k;
    EXPECT_TRUE(fit.aicc_defined);
    ASSERT_TRUE(fit.leave_one_out_defined);
    EXPECT_LT(fit.leave_one_out_rms_eV, 1e-5) << CurveFormName(form);
    for (double e : fit.standard_errors) EXPECT_TRUE(std::isfinite(e) && e > 0.0) << CurveFormName(form);
  }
}

TEST(HumidityCurveFit, NloptGlobalSearchAloneFindsTheBasin) {
  // Truths away from the fixed starts (a sharp logistic step at 20 %, a GAB
  // curve with a strong C): Ceres from NLopt's start alone recovers them.
  const std::vector<std::pair<CurveForm, std::vector<double>>> cases = {
      {CurveForm::kLogistic, {0.7, 20.0, 3.0}}, {CurveForm::kGab, {0.6, 300.0, 0.3}}, {CurveForm::kExponential, {-0.5, 8.0}}};
  for (const auto& [form, truth] : cases) {
    const auto points = PointsOf(form, truth, 0.01);
    const std::vector<double> start = GlobalSearchStart(form, points);
    ASSERT_EQ(start.size(), truth.size());
    EXPECT_EQ(GlobalSearchStart(form, points), start) << "the seeded search repeats itself";
    // The search itself has come close: chi^2 at its point is small against
    // the data's spread (chi^2 of the best constant, sum ((phi - mean)/se)^2).
    auto chi2_of = [&](const std::vector<double>& p) {
      double c = 0.0;
      for (const auto& q : points) {
        const double r = (EvaluateCurve(form, p, q.rh_percent) - q.work_function_difference_eV) / q.standard_error_eV;
        c += r * r;
      }
      return c;
    };
    double mean = 0.0, spread = 0.0;
    for (const auto& q : points) mean += q.work_function_difference_eV / points.size();
    for (const auto& q : points) spread += std::pow((q.work_function_difference_eV - mean) / q.standard_error_eV, 2);
    EXPECT_LT(chi2_of(start), 1e-3 * spread) << CurveFormName(form) << ": " << chi2_of(start) << " of " << spread;
    const CurveFit fit = FitHumidityCurveFrom(form, points, start);
    EXPECT_LT(fit.chi2, 1e-6) << CurveFormName(form);
    for (std::size_t k = 0; k < truth.size(); ++k)
      EXPECT_NEAR(fit.parameters[k], truth[k], 1e-3 * std::abs(truth[k])) << CurveFormName(form) << " p" << k;
  }
}

TEST(HumidityCurveFit, AiccPicksTheFormTheDataCameFrom) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (const auto& [form, truth] :
       std::vector<std::pair<CurveForm, std::vector<double>>>{{CurveForm::kLogistic, {0.8, 50.0, 8.0}},
                                                              {CurveForm::kLinear, {0.9, -0.008}},
                                                              {CurveForm::kLogistic4, {0.8, 50.0, 8.0, 0.25}}}) {
    auto points = PointsOf(form, truth, 0.01);
    for (auto& p : points) p.work_function_difference_eV += noise(rng);
    const auto fits = FitHumidityCurves(points);
    ASSERT_EQ(fits.size(), 6u);
    EXPECT_EQ(fits.front().form, form) << "first: " << CurveFormName(fits.front().form);
    for (std::size_t k = 1; k < fits.size(); ++k) EXPECT_LE(fits[k - 1].aicc, fits[k].aicc);
  }
}

TEST(HumidityCurveFit, EveryFormReportsItsGoodnessOfFit) {
  // Points of a logistic with a wet limit of 0.25 eV, errors 0.01 eV: the
  // three-parameter logistic (whose wet limit is 0) fails its test, the
  // four-parameter one passes it.
  const auto points = PointsOf(CurveForm::kLogistic4, {0.8, 50.0, 8.0, 0.25}, 0.01);
  const CurveFit three = FitHumidityCurve(CurveForm::kLogistic, points);
  const CurveFit four = FitHumidityCurve(CurveForm::kLogistic4, points);
  EXPECT_EQ(three.num_parameters, 3);
  EXPECT_NEAR(three.reduced_chi2(), three.chi2 / 4.0, 1e-12);
  EXPECT_LT(three.p_value, 0.01) << three.chi2;
  EXPECT_GT(four.p_value, 0.99) << four.chi2;  // exact points: chi^2 near 0
  EXPECT_NEAR(three.p_value, ChiSquareSurvival(three.chi2, 4.0), 1e-15);
}

TEST(HumidityCurveFit, TheBandIsTheDeltaMethodOfTheCovariance) {
  // sqrt(g' C g) with g from automatic differentiation, against central
  // differences of the curve over its parameters.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (const CurveForm form : kAllCurveForms) {
    const std::vector<double> truth = form == CurveForm::kLinear        ? std::vector<double>{0.9, -0.008}
                                      : form == CurveForm::kExponential ? std::vector<double>{0.9, 60.0}
                                      : form == CurveForm::kLogistic    ? std::vector<double>{0.8, 55.0, 12.0}
                                      : form == CurveForm::kGab         ? std::vector<double>{0.85, 8.0, 0.8}
                                      : form == CurveForm::kLogistic4   ? std::vector<double>{0.8, 45.0, 10.0, 0.15}
                                                                        : std::vector<double>{0.85, 8.0, 0.8, 0.1};
    auto points = PointsOf(form, truth, 0.01);
    for (auto& p : points) p.work_function_difference_eV += noise(rng);
    const CurveFit fit = FitHumidityCurve(form, points);
    const std::size_t k = fit.parameters.size();
    ASSERT_EQ(fit.covariance.size(), k * k) << CurveFormName(form);
    for (const double rh : {5.0, 37.0, 72.0}) {
      std::vector<double> g(k), p = fit.parameters;
      for (std::size_t j = 0; j < k; ++j) {
        const double h = 1e-6 * std::max(1.0, std::abs(p[j]));
        p[j] = fit.parameters[j] + h;
        const double up = EvaluateCurve(form, p, rh);
        p[j] = fit.parameters[j] - h;
        g[j] = (up - EvaluateCurve(form, p, rh)) / (2.0 * h);
        p[j] = fit.parameters[j];
      }
      double var = 0.0;
      for (std::size_t i = 0; i < k; ++i)
        for (std::size_t j = 0; j < k; ++j) var += g[i] * fit.covariance[i * k + j] * g[j];
      const double sigma = CurveSigma(form, fit.parameters, fit.covariance, rh);
      EXPECT_GT(sigma, 0.0) << CurveFormName(form);
      EXPECT_NEAR(sigma, std::sqrt(var), 1e-6 * std::sqrt(var)) << CurveFormName(form) << " at " << rh;
    }
  }
}

TEST(HumidityCurveFit, NoFormForAStaircaseGivesTheMonotoneCurve) {
  // Two steps (0.8 eV dry, 0.5 eV between 35 and 50 %, 0.2 eV wet) with
  // errors of 0.005 eV: no closed form follows both, so the choice falls to
  // the monotone curve, which passes through the points and never rises.
  std::vector<HumidityPoint> points;
  for (const auto& [rh, phi] : std::vector<std::pair<double, double>>{
           {10, 0.80}, {20, 0.80}, {35, 0.50}, {50, 0.50}, {65, 0.20}, {80, 0.20}, {90, 0.20}})
    points.push_back({rh, phi, 0.005});
  const auto fits = FitHumidityCurves(points);
  const auto choice = ChooseCurve(fits, points);
  ASSERT_TRUE(choice.has_value());
  EXPECT_TRUE(choice->no_form_passes) << choice->reason;
  EXPECT_EQ(choice->criterion, kMonotoneChoiceCriterion);
  for (const auto& f : fits) EXPECT_LT(f.p_value, 0.01) << CurveFormName(f.form);
  EXPECT_EQ(choice->curve.form, CurveForm::kMonotone);
  EXPECT_NE(choice->reason.find("no form describes the per-humidity values"), std::string::npos) << choice->reason;
  for (const auto& q : points) EXPECT_NEAR(choice->curve.Evaluate(q.rh_percent), q.work_function_difference_eV, 1e-12);
  for (double rh = 0.0; rh < 100.0; rh += 0.5)
    EXPECT_LE(choice->curve.Evaluate(rh + 0.5), choice->curve.Evaluate(rh) + 1e-15) << rh;
  // A shape a form has keeps its form.
  const auto smooth = PointsOf(CurveForm::kLogistic, {0.8, 50.0, 8.0}, 0.01);
  const auto kept = ChooseCurve(FitHumidityCurves(smooth), smooth);
  ASSERT_TRUE(kept.has_value());
  EXPECT_FALSE(kept->no_form_passes);
  EXPECT_NE(kept->curve.form, CurveForm::kMonotone);
}

TEST(HumidityCurveFit, TheMonotoneCurvePoolsViolatorsIntoWeightedMeans) {
  // A falling curve with one rise (30 -> 50 %): those two are pooled into
  // their weighted mean, with the variance of that mean.
  const std::vector<HumidityPoint> points = {{10, 0.9, 0.01}, {30, 0.6, 0.01}, {50, 0.7, 0.02}, {70, 0.3, 0.01}};
  const CurveFit m = MonotoneCurve(points);
  const double w1 = 1.0 / (0.01 * 0.01), w2 = 1.0 / (0.02 * 0.02), mean = (w1 * 0.6 + w2 * 0.7) / (w1 + w2);
  EXPECT_EQ(m.num_parameters, 3);  // three blocks
  EXPECT_NEAR(m.Evaluate(30.0), mean, 1e-12);
  EXPECT_NEAR(m.Evaluate(50.0), mean, 1e-12);
  EXPECT_NEAR(m.Evaluate(10.0), 0.9, 1e-12);
  EXPECT_NEAR(m.Evaluate(0.0), 0.9, 1e-12);    // constant beyond the ends
  EXPECT_NEAR(m.Evaluate(100.0), 0.3, 1e-12);
  const std::size_t n = 4, k = 2 * n;
  EXPECT_NEAR(m.covariance[(n + 1) * k + (n + 2)], 1.0 / (w1 + w2), 1e-15);
  EXPECT_NEAR(CurveSigma(CurveForm::kMonotone, m.parameters, m.covariance, 30.0), std::sqrt(1.0 / (w1 + w2)), 1e-9);
  EXPECT_NEAR(m.chi2, w1 * std::pow(mean - 0.6, 2) + w2 * std::pow(mean - 0.7, 2), 1e-9);
}

// A fit of `form` as FitHumidityCurve reports it, made up from its chi^2
// at n humidities: what ChooseCurve reads, without fitting.
CurveFit FitWithChi2(CurveForm form, int k, int n, double chi2) {
  CurveFit f;
  f.form = form;
  f.num_parameters = k;
  f.num_points = n;
  f.chi2 = chi2;
  f.p_value = n > k ? ChiSquareSurvival(chi2, n - k) : std::nan("");
  f.aicc_defined = n > k + 1;
  f.aicc = f.aicc_defined ? chi2 + 2.0 * k + 2.0 * k * (k + 1.0) / (n - k - 1.0) : 0.0;
  f.bic = chi2 + k * std::log(static_cast<double>(n));
  f.converged = true;
  return f;
}

TEST(HumidityCurveFit, AtFiveHumiditiesTheOnlyPassingFormIsChosenWithoutAnAicc) {
  // Five humidities of a logistic with a wet limit, errors 0.002 eV: every
  // form of up to 3 parameters fails its test, logistic4 passes but has no
  // AICc (n - k - 1 = 0). It is chosen (by the count of parameters and BIC,
  // which exist here), not the monotone curve.
  std::vector<HumidityPoint> points;
  for (const double rh : {10.0, 30.0, 50.0, 70.0, 90.0})
    points.push_back({rh, EvaluateCurve(CurveForm::kLogistic4, std::vector<double>{0.8, 50.0, 10.0, 0.2}, rh), 0.002});
  const auto fits = FitHumidityCurves(points);
  for (const auto& f : fits) {
    if (f.num_parameters < 4) {
      EXPECT_LT(f.p_value, 0.01) << CurveFormName(f.form);
    }
  }
  const auto choice = ChooseCurve(fits, points);
  ASSERT_TRUE(choice.has_value());
  EXPECT_EQ(choice->curve.form, CurveForm::kLogistic4) << choice->reason;
  EXPECT_FALSE(choice->curve.aicc_defined);
  EXPECT_GE(choice->curve.p_value, 0.01);
  EXPECT_NEAR(choice->curve.bic, choice->curve.chi2 + 4.0 * std::log(5.0), 1e-12);
  EXPECT_FALSE(choice->no_form_passes);
  EXPECT_EQ(choice->criterion, kFormChoiceCriterion);
  EXPECT_NE(choice->reason.find("the best by AICc, " + CurveFormName(fits.front().form)), std::string::npos)
      << choice->reason;
}

TEST(HumidityCurveFit, TheFewestParametersThatPassAreChosenThenTheLowestBic) {
  // Twelve humidities: logistic4 has the lowest AICc (18.7) and passes, but
  // logistic and gab (3 parameters) pass too (p 0.018, 0.067): the fewer
  // parameters win, and between those two the lower BIC (gab; listed after
  // logistic, so that the first one found is not simply taken). Linear (2)
  // fails.
  const int n = 12;
  const std::vector<CurveFit> fits = {FitWithChi2(CurveForm::kLogistic4, 4, n, 5.0),
                                      FitWithChi2(CurveForm::kLogistic, 3, n, 20.0),
                                      FitWithChi2(CurveForm::kGab, 3, n, 16.0),
                                      FitWithChi2(CurveForm::kLinear, 2, n, 60.0)};
  ASSERT_LT(fits[0].aicc, fits[1].aicc);
  ASSERT_LT(fits[0].aicc, fits[2].aicc);
  for (int i = 0; i < 3; ++i) ASSERT_GE(fits[static_cast<std::size_t>(i)].p_value, 0.01);
  ASSERT_LT(fits[3].p_value, 0.01);
  std::vector<HumidityPoint> points;
  for (int i = 0; i < n; ++i) points.push_back({5.0 + 7.5 * i, 0.8 - 0.005 * i, 0.01});
  const auto choice = ChooseCurve(fits, points);
  ASSERT_TRUE(choice.has_value());
  EXPECT_EQ(choice->curve.form, CurveForm::kGab) << choice->reason;
  EXPECT_FALSE(choice->no_form_passes);
  // Without gab, the other 3-parameter form, not the best by AICc.
  const std::vector<CurveFit> two = {fits[0], fits[1], fits[3]};
  EXPECT_EQ(ChooseCurve(two, points)->curve.form, CurveForm::kLogistic);
}

TEST(HumidityCurveFit, WhenNoTestedFormPassesTheMonotoneCurveIsUsed) {
  // Three humidities falling steeply at the wet end: linear, the only form
  // with a degree of freedom for its test, fails; the 3-parameter forms
  // cannot be tested. The monotone curve is used (before, nothing was:
  // no form had an AICc).
  const std::vector<HumidityPoint> points = {{10, 0.80, 0.005}, {50, 0.75, 0.005}, {90, 0.20, 0.005}};
  const auto fits = FitHumidityCurves(points);
  const auto choice = ChooseCurve(fits, points);
  ASSERT_TRUE(choice.has_value());
  EXPECT_EQ(choice->curve.form, CurveForm::kMonotone);
  EXPECT_TRUE(choice->no_form_passes);
  EXPECT_EQ(choice->criterion, kMonotoneChoiceCriterion);
  EXPECT_NE(choice->reason.find("even the closest, linear"), std::string::npos) << choice->reason;
  EXPECT_NE(choice->reason.find("cannot be tested"), std::string::npos) << choice->reason;
  // Two humidities: no form can be tested, so none is chosen.
  const std::vector<HumidityPoint> two(points.begin(), points.begin() + 2);
  EXPECT_FALSE(ChooseCurve(FitHumidityCurves(two), two).has_value());
}

TEST(HumidityCurveFit, TooFewHumiditiesForAForm) {
  const auto points = PointsOf(CurveForm::kLinear, {0.9, -0.008}, 0.01);
  const std::vector<HumidityPoint> two(points.begin(), points.begin() + 2);
  EXPECT_THROW(FitHumidityCurve(CurveForm::kLogistic, two), InputError);
  const auto fits = FitHumidityCurves(two);  // only the two-parameter forms, AICc undefined
  ASSERT_EQ(fits.size(), 2u);
  EXPECT_FALSE(fits[0].aicc_defined);
}

}  // namespace
}  // namespace tribo::calibration
