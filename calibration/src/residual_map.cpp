// The baseline's residuals mapped over RH x mass loading x phase, and the
// tests of their structure (detail/residual_map.hpp).
#include "tribo/calibration/detail/residual_map.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <numeric>
#include <string>
#include <tuple>

namespace tribo::calibration::detail {

double NormalUpper(double z) { return 0.5 * std::erfc(z / std::sqrt(2.0)); }

// Pearson's r of x and y, and the two-sided p-value of r = 0 (Fisher's z).
std::pair<double, double> Correlation(const std::vector<double>& x, const std::vector<double>& y) {
  const auto n = static_cast<double>(x.size());
  if (x.size() < 4) return {0.0, 1.0};
  const double mx = std::accumulate(x.begin(), x.end(), 0.0) / n, my = std::accumulate(y.begin(), y.end(), 0.0) / n;
  double sxy = 0.0, sxx = 0.0, syy = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
    syy += (y[i] - my) * (y[i] - my);
  }
  if (sxx <= 0.0 || syy <= 0.0) return {0.0, 1.0};
  const double r = std::clamp(sxy / std::sqrt(sxx * syy), -0.999999, 0.999999);
  const double z = std::atanh(r) * std::sqrt(n - 3.0);
  return {r, 2.0 * NormalUpper(std::abs(z))};
}

const char* PhaseOf(double t, double t_max) {
  if (t < 0.25 * t_max) return "start";
  if (t < 0.6 * t_max) return "rise";
  return "plateau";
}

std::vector<ResidualCell> ResidualMap(const Layout& L, const std::vector<double>& predicted) {
  // Differences relative to the series' largest reading (one humidity and
  // bed condition): a reading near zero does not blow them up.
  std::map<std::pair<int, int>, double> largest;
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!L.active[i]) continue;
    double& m = largest[{L.h[i], L.c[i]}];
    m = std::max(m, std::abs(L.y[i]));
  }
  std::map<std::tuple<double, double, int>, ResidualCell> cells;
  const char* phases[] = {"start", "rise", "plateau"};
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!L.active[i]) continue;
    const auto& times = L.times[static_cast<std::size_t>(L.c[i])];
    const char* phase = PhaseOf(L.time[i], times.back());
    const int p = static_cast<int>(std::find_if(std::begin(phases), std::end(phases),
                                                [&](const char* s) { return std::string(s) == phase; }) - std::begin(phases));
    ResidualCell& cell = cells[{L.rh[static_cast<std::size_t>(L.h[i])], L.mass[i], p}];
    cell.rh_percent = L.rh[static_cast<std::size_t>(L.h[i])];
    cell.mass_loading_g = L.mass[i];
    cell.phase = phase;
    ++cell.readings;
    cell.mean_sigma += (predicted[i] - L.y[i]) / L.sigma[i];
    cell.mean_relative += (std::abs(predicted[i]) - std::abs(L.y[i])) / std::max(largest[{L.h[i], L.c[i]}], L.sigma[i]);
  }
  std::vector<ResidualCell> out;
  for (auto& [key, cell] : cells) {
    cell.mean_sigma /= cell.readings;
    cell.mean_relative /= cell.readings;
    cell.z = cell.mean_sigma * std::sqrt(static_cast<double>(cell.readings));
    out.push_back(cell);
  }
  return out;
}

std::vector<StructureTest> StructureTests(const Layout& L, const std::vector<double>& predicted) {
  std::vector<StructureTest> out;
  // The weighed rows in the order (RH, mass loading, time).
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < L.n(); ++i)
    if (L.active[i]) order.push_back(i);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return std::tuple(L.h[a], L.mass[a], L.time[a]) < std::tuple(L.h[b], L.mass[b], L.time[b]);
  });
  std::vector<double> z(L.n());
  for (std::size_t i = 0; i < L.n(); ++i) z[i] = (predicted[i] - L.y[i]) / L.sigma[i];
  std::vector<double> time, mass, rh, zw;
  for (const std::size_t i : order) {
    time.push_back(L.time[i]);
    mass.push_back(L.mass[i]);
    rh.push_back(L.rh[static_cast<std::size_t>(L.h[i])]);
    zw.push_back(z[i]);
  }
  double pos = 0.0, neg = 0.0, runs = 0.0;
  int last = 0;
  for (const std::size_t i : order) {
    const int sign = z[i] >= 0.0 ? 1 : -1;
    (sign > 0 ? pos : neg) += 1.0;
    if (sign != last) runs += 1.0;
    last = sign;
  }
  const double n = pos + neg;
  if (pos > 0 && neg > 0 && n > 2) {
    const double mean = 1.0 + 2.0 * pos * neg / n;
    const double var = 2.0 * pos * neg * (2.0 * pos * neg - n) / (n * n * (n - 1.0));
    const double zr = (runs - mean) / std::sqrt(var);
    out.push_back({"runs of one sign", runs, NormalUpper(-zr),
                   "fewer runs of residuals of one sign (in the order RH, mass loading, time) than chance gives: the "
                   "model misses a shape, not noise"});
  } else {
    out.push_back({"runs of one sign", runs, n > 2 ? 0.0 : 1.0, "every residual has the same sign"});
  }
  const auto [rt, pt] = Correlation(time, zw);
  out.push_back({"trend with time", rt, pt, "correlation of the standardized residuals with the vibration time"});
  const auto [rm, pm] = Correlation(mass, zw);
  out.push_back({"trend with mass loading", rm, pm, "correlation of the standardized residuals with the mass loading"});
  const auto [rr, pr] = Correlation(rh, zw);
  out.push_back({"trend with humidity", rr, pr, "correlation of the standardized residuals with the relative humidity"});
  return out;
}

}  // namespace tribo::calibration::detail
