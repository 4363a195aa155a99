// A mechanics candidate's responses, fit, errors and held-out error
// (detail/mechanics_fit.hpp).
#include "tribo/calibration/detail/mechanics_fit.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "tribo/calibration/statistics.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration::detail {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// Fritsch-Carlson slopes of the piecewise-cubic Hermite interpolant through
// (x_k, y_k): monotone between nodes, so a shift never overshoots its nodes.
std::vector<double> HermiteSlopes(const std::vector<double>& x, const std::vector<double>& y) {
  const std::size_t n = x.size();
  std::vector<double> d(n, 0.0), m(n > 1 ? n - 1 : 0);
  for (std::size_t k = 0; k + 1 < n; ++k) m[k] = (y[k + 1] - y[k]) / (x[k + 1] - x[k]);
  if (n < 2) return d;
  d[0] = m[0];
  d[n - 1] = m[n - 2];
  for (std::size_t k = 1; k + 1 < n; ++k) {
    if (m[k - 1] * m[k] <= 0.0) continue;
    const double w1 = 2.0 * (x[k + 1] - x[k]) + (x[k] - x[k - 1]), w2 = (x[k + 1] - x[k]) + 2.0 * (x[k] - x[k - 1]);
    d[k] = (w1 + w2) / (w1 / m[k - 1] + w2 / m[k]);
  }
  return d;
}

// The interpolant with node slopes d (HermiteSlopes) and its derivative at u
// (clamped into the nodes' span).
std::pair<double, double> Hermite(const std::vector<double>& x, const std::vector<double>& y,
                                  const std::vector<double>& d, double u) {
  if (x.size() == 1) return {y[0], 0.0};
  u = std::clamp(u, x.front(), x.back());
  std::size_t k = static_cast<std::size_t>(std::upper_bound(x.begin(), x.end(), u) - x.begin());
  k = std::clamp<std::size_t>(k, 1, x.size() - 1) - 1;
  const double h = x[k + 1] - x[k], s = (u - x[k]) / h;
  const double h00 = (1 + 2 * s) * (1 - s) * (1 - s), h10 = s * (1 - s) * (1 - s), h01 = s * s * (3 - 2 * s),
               h11 = s * s * (s - 1);
  const double value = h00 * y[k] + h10 * h * d[k] + h01 * y[k + 1] + h11 * h * d[k + 1];
  const double dh00 = 6 * s * s - 6 * s, dh10 = 3 * s * s - 4 * s + 1, dh01 = -dh00, dh11 = 3 * s * s - 2 * s;
  const double slope = (dh00 * y[k] + dh10 * h * d[k] + dh01 * y[k + 1] + dh11 * h * d[k + 1]) / h;
  return {value, slope};
}

// Delta phi in closed form over the readings `of` (active ones) for the
// responses s, and the chi^2 it leaves (weighed by sigma alone).
struct Projected {
  double phi = 0.0, chi2 = 0.0, curvature = 0.0;  // curvature: sum s^2 / sigma^2
};
Projected Project(const Layout& L, const std::vector<std::size_t>& of, const std::vector<char>& active,
                  const std::vector<double>& s) {
  double sy = 0.0, ss = 0.0;
  for (const std::size_t i : of) {
    if (!active[i]) continue;
    const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
    sy += w * s[i] * L.y[i];
    ss += w * s[i] * s[i];
  }
  Projected p;
  p.phi = ss > 0.0 ? sy / ss : 0.0;
  p.curvature = ss;
  for (const std::size_t i : of) {
    if (!active[i]) continue;
    const double d = (p.phi * s[i] - L.y[i]) / L.sigma[i];
    p.chi2 += d * d;
  }
  return p;
}

// The minimum of f over [lo, hi]: a scan of `points`, then golden sections
// around the best point of the scan.
template <class F>
double Minimize(F&& f, double lo, double hi, int points = 121) {
  if (!(hi > lo)) return lo;
  double best = lo, best_f = f(lo);
  const double step = (hi - lo) / (points - 1);
  for (int k = 1; k < points; ++k) {
    const double u = lo + k * step;
    const double v = f(u);
    if (v < best_f) {
      best_f = v;
      best = u;
    }
  }
  double a = std::max(lo, best - step), b = std::min(hi, best + step);
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - g * (b - a), d = a + g * (b - a), fc = f(c), fd = f(d);
  for (int k = 0; k < 60 && b - a > 1e-10 * (hi - lo); ++k) {
    if (fc < fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - g * (b - a);
      fc = f(c);
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + g * (b - a);
      fd = f(d);
    }
  }
  const double u = 0.5 * (a + b);
  return f(u) <= best_f ? u : best;
}

}  // namespace

MechanicsCandidate::MechanicsCandidate(const Layout& L, const ReducedChargingModel& model, const MechanicsGrid& grid)
    : spec_(FindMechanics(grid.keyword)), grid_(grid), L_(L) {
  if (!spec_) throw InputError("diagnosis: no mechanics candidate '" + grid.keyword + "'");
  const std::size_t n = L.n();
  base_.resize(n);
  auto response = [&](const std::map<BedCondition, ChargingResponse>& of, std::size_t i, const std::string& what) {
    const BedCondition& c = L.conditions[static_cast<std::size_t>(L.c[i])];
    const auto it = of.find(c);
    if (it == of.end() || !it->second.Covers(L.time[i]))
      throw InputError("diagnosis: the mechanics candidate " + grid.keyword + " has no " + what + " response of the bed of " +
                       c.Describe() + " at " + RoundTripText(L.time[i]) + " s");
    return it->second.At(L.time[i]);
  };
  for (std::size_t i = 0; i < n; ++i) base_[i] = response(model.responses(), i, "baseline");
  std::vector<double> reference(n);
  for (std::size_t i = 0; i < n; ++i) reference[i] = response(grid.config_response, i, "config");
  shift_.assign(grid.nodes.size(), std::vector<double>(n, 0.0));
  if (spec_->onset) {
    if (grid.rh_percent != L.rh)
      throw InputError("diagnosis: the mechanics candidate " + grid.keyword + " was run at other humidities than the table's");
    // shift_[h][i]: the bridged bed at humidity h, for the readings at h.
    for (std::size_t h = 0; h < grid.nodes.size(); ++h)
      for (std::size_t i = 0; i < n; ++i)
        if (static_cast<std::size_t>(L.h[i]) == h)
          shift_[h][i] = response(grid.response[h][h], i, "bridged") - reference[i];
    for (const double v : grid.nodes) x_.push_back(v);
    lower_ = 0.0;
    upper_ = grid.nodes.empty() ? 100.0 : grid.nodes.back();
    return;
  }
  for (std::size_t k = 0; k < grid.nodes.size(); ++k) {
    x_.push_back(spec_->log_scale ? std::log10(grid.nodes[k]) : grid.nodes[k]);
    if (k == grid.config_node) continue;
    for (std::size_t i = 0; i < n; ++i) shift_[k][i] = response(grid.response[k][0], i, "node") - reference[i];
  }
  const double lo = spec_->log_scale ? std::log10(spec_->lower) : spec_->lower;
  const double hi = spec_->log_scale ? std::log10(spec_->upper) : spec_->upper;
  lower_ = std::max(lo, x_.front());
  upper_ = std::min(hi, x_.back());
  // Each reading's interpolant, once: its node values and slopes.
  node_shift_.assign(n, std::vector<double>(x_.size()));
  node_slope_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < x_.size(); ++k) node_shift_[i][k] = shift_[k][i];
    node_slope_[i] = HermiteSlopes(x_, node_shift_[i]);
  }
  if (x_.size() < 3) return;
  // The leave-one-out errors of the interior nodes, per node and reading.
  std::vector<std::vector<double>> left_out(x_.size() - 2, std::vector<double>(n, 0.0));
  scatter_.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    double sum = 0.0;
    for (std::size_t k = 1; k + 1 < x_.size(); ++k) {
      std::vector<double> x, y;
      for (std::size_t j = 0; j < x_.size(); ++j)
        if (j != k) {
          x.push_back(x_[j]);
          y.push_back(shift_[j][i]);
        }
      const double e = shift_[k][i] - Hermite(x, y, HermiteSlopes(x, y), x_[k]).first;
      left_out[k - 1][i] = e;
      sum += e * e;
    }
    scatter_[i] = std::sqrt(sum / static_cast<double>(x_.size() - 2) / 1.5);
  }
  // Their correlation between two times of one bed condition: the mean
  // product of the scaled errors over those pairs, over their mean square.
  // (Every humidity holds the same grid responses, so a pair at one time is
  // left out: it is the same error twice.)
  double products = 0.0, squares = 0.0, pairs = 0.0, readings = 0.0;
  for (const auto& e : left_out)
    for (std::size_t a = 0; a < n; ++a) {
      if (scatter_[a] <= 0.0) continue;
      const double ea = e[a] / scatter_[a];
      squares += ea * ea;
      readings += 1.0;
      for (std::size_t b = a + 1; b < n; ++b) {
        if (L.c[b] != L.c[a] || L.t[b] == L.t[a] || scatter_[b] <= 0.0) continue;
        products += ea * e[b] / scatter_[b];
        pairs += 1.0;
      }
    }
  if (pairs > 0.0 && squares > 0.0)
    series_correlation_ = std::clamp((products / pairs) / (squares / readings), 0.0, kMaxSeriesCorrelation);
}

double MechanicsCandidate::Response(std::size_t i, double u) const {
  return base_[i] + Hermite(x_, node_shift_[i], node_slope_[i], u).first;
}

double MechanicsCandidate::Slope(std::size_t i, double u) const {
  return Hermite(x_, node_shift_[i], node_slope_[i], u).second;
}

double MechanicsCandidate::OnsetResponse(std::size_t i, std::size_t first_bridged) const {
  const auto h = static_cast<std::size_t>(L_.h[i]);
  return base_[i] + (h >= first_bridged ? shift_[h][i] : 0.0);
}

namespace {

// The readings of each humidity.
std::vector<std::vector<std::size_t>> ByHumidity(const Layout& L) {
  std::vector<std::vector<std::size_t>> of(L.rh.size());
  for (std::size_t i = 0; i < L.n(); ++i) of[static_cast<std::size_t>(L.h[i])].push_back(i);
  return of;
}

// The fitted values: u per humidity (the same at each for a shared
// constant; the first bridged humidity, as a double, for an onset) and
// Delta phi per humidity.
struct MechanicsSolution {
  std::vector<double> u, phi;
  double chi2 = 0.0;
  std::size_t first_bridged = 0;  // onset only
};

MechanicsSolution Solve(const MechanicsCandidate& c, const Layout& L, const std::vector<char>& active) {
  const auto of = ByHumidity(L);
  const std::size_t H = L.rh.size();
  MechanicsSolution sol;
  sol.u.assign(H, 0.0);
  sol.phi.assign(H, 0.0);
  std::vector<double> s(L.n(), 0.0);
  auto chi2_at = [&](std::size_t h, double u) {
    for (const std::size_t i : of[h]) s[i] = c.Response(i, u);
    return Project(L, of[h], active, s).chi2;
  };
  if (c.spec().onset) {
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < H; ++j) {
      double total = 0.0;
      for (std::size_t h = 0; h < H; ++h) {
        for (const std::size_t i : of[h]) s[i] = c.OnsetResponse(i, j);
        total += Project(L, of[h], active, s).chi2;
      }
      if (total < best) {
        best = total;
        sol.first_bridged = j;
      }
    }
    sol.u.assign(H, c.grid().nodes[sol.first_bridged]);
  } else if (c.spec().per_rh) {
    for (std::size_t h = 0; h < H; ++h)
      sol.u[h] = Minimize([&](double u) { return chi2_at(h, u); }, c.lower(), c.upper());
  } else {
    const double u = Minimize(
        [&](double v) {
          double total = 0.0;
          for (std::size_t h = 0; h < H; ++h) total += chi2_at(h, v);
          return total;
        },
        c.lower(), c.upper());
    sol.u.assign(H, u);
  }
  for (std::size_t h = 0; h < H; ++h) {
    for (const std::size_t i : of[h])
      s[i] = c.spec().onset ? c.OnsetResponse(i, sol.first_bridged) : c.Response(i, sol.u[h]);
    const Projected p = Project(L, of[h], active, s);
    sol.phi[h] = p.phi;
    sol.chi2 += p.chi2;
  }
  return sol;
}

std::vector<double> Predictions(const MechanicsCandidate& c, const Layout& L, const MechanicsSolution& sol) {
  std::vector<double> p(L.n());
  for (std::size_t i = 0; i < L.n(); ++i) {
    const auto h = static_cast<std::size_t>(L.h[i]);
    p[i] = sol.phi[h] * (c.spec().onset ? c.OnsetResponse(i, sol.first_bridged) : c.Response(i, sol.u[h]));
  }
  return p;
}

// The covariance of a mechanics candidate's readings: sigma^2 on the
// diagonal, plus its grid's error. A grid run is one chaotic trajectory per
// node and bed condition, the same for every humidity (its response per eV
// scaled by Delta phi there), so the grid's error at two readings of one bed
// condition is Delta phi_h g_i Delta phi_h' g_j times 1 at the same time and
// the series correlation rho at two times (g = GridScatter). Dense: a table
// has a few hundred readings at most.
// The packings' deviation (ReadingWeights::packing_sigma_uC_per_kg, already
// in sigma on the diagonal) is shared the same way, with its own
// correlation.
Eigen::MatrixXd ReadingCovariance(const MechanicsCandidate& c, const Layout& L, const std::vector<char>& active,
                                  const std::vector<double>& phi, const ReadingWeights* weights) {
  const auto n = static_cast<Eigen::Index>(L.n());
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(n, n);
  const double rho = c.SeriesCorrelation();
  const bool packings = weights && weights->packing_sigma_uC_per_kg.size() == L.n();
  const double rho_p = packings ? weights->packing_series_correlation : 0.0;
  auto packing = [&](std::size_t i) { return packings ? weights->packing_sigma_uC_per_kg[i] : 0.0; };
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!active[i]) continue;
    C(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i)) = L.sigma[i] * L.sigma[i];
    const double gi = phi[static_cast<std::size_t>(L.h[i])] * c.GridScatter(i), pi = packing(i);
    if (gi == 0.0 && pi == 0.0) continue;
    for (std::size_t j = 0; j < L.n(); ++j) {
      if (!active[j] || L.c[j] != L.c[i]) continue;
      const double gj = phi[static_cast<std::size_t>(L.h[j])] * c.GridScatter(j);
      const bool same_time = L.t[i] == L.t[j];
      double shared = gi * gj * (same_time ? 1.0 : rho);
      if (i != j) shared += pi * packing(j) * (same_time ? 1.0 : rho_p);
      C(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) += shared;
    }
  }
  return C;
}

}  // namespace

CandidateFit FitMechanics(const MechanicsCandidate& c, const Layout& L, const std::vector<char>& active,
                          const ReadingWeights* weights) {
  const MechanicsSpec& spec = c.spec();
  const auto of = ByHumidity(L);
  const std::size_t H = L.rh.size();
  const MechanicsSolution sol = Solve(c, L, active);
  CandidateFit fit;
  fit.kind = "mechanics";
  fit.name = spec.keyword;
  fit.mechanisms = {spec.keyword};
  fit.rh_percent = L.rh;
  fit.predicted_uC_per_kg = Predictions(c, L, sol);
  fit.grid_scatter_uC_per_kg.resize(L.n());
  for (std::size_t i = 0; i < L.n(); ++i)
    fit.grid_scatter_uC_per_kg[i] = std::abs(sol.phi[static_cast<std::size_t>(L.h[i])]) * c.GridScatter(i);
  fit.readings = static_cast<int>(std::count(active.begin(), active.end(), 1));
  for (std::size_t i = 0; i < L.n(); ++i)
    if (active[i]) {
      const double d = (fit.predicted_uC_per_kg[i] - L.y[i]) / L.sigma[i];
      fit.chi2 += d * d;
    }
  auto natural = [&](double u) { return spec.log_scale ? std::pow(10.0, u) : u; };
  const double lo_u = c.lower(), hi_u = c.upper();
  // The fit weighs the readings by sigma alone, as every candidate's; its
  // errors and ranges are those of that estimator under the readings' full
  // covariance, the grid's error included (ReadingCovariance).
  const Eigen::MatrixXd covariance = ReadingCovariance(c, L, active, sol.phi, weights);
  const double tolerance = 1e-6 * (hi_u - lo_u);
  // The constant's slots: one per humidity, or one shared (the onset too).
  const std::size_t slots = spec.per_rh ? H : 1;
  std::vector<std::size_t> free_slots;
  std::vector<Eigen::VectorXd> columns;
  std::vector<FittedParameter> params;
  for (std::size_t k = 0; k < slots; ++k) {
    FittedParameter p;
    p.mechanism = spec.keyword;
    p.name = spec.name;
    p.rh_percent = spec.per_rh ? L.rh[k] : kNan;
    p.log_scale = spec.log_scale;
    const double u = sol.u[spec.per_rh ? k : 0];
    p.value = natural(u);
    p.lower = natural(lo_u);
    p.upper = natural(hi_u);
    if (spec.onset) {
      // Resolved only to the interval between the humidities on either side.
      const std::size_t j = sol.first_bridged;
      p.lower = 0.0;
      p.upper = 100.0;
      const double below = j == 0 ? 0.0 : L.rh[j - 1];
      p.standard_error = 0.5 * (L.rh[j] - below);
      p.from_profile = true;
      p.range_2se_lower = below;
      p.range_2se_upper = L.rh[j];
      params.push_back(p);
      continue;
    }
    p.at_bound = u <= lo_u + tolerance || u >= hi_u - tolerance;
    if (!p.at_bound) {
      Eigen::VectorXd col = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(L.n()));
      for (std::size_t i = 0; i < L.n(); ++i) {
        const auto h = static_cast<std::size_t>(L.h[i]);
        if (!active[i] || (spec.per_rh && h != k)) continue;
        col(static_cast<Eigen::Index>(i)) = sol.phi[h] * c.Slope(i, sol.u[h]);
      }
      double information = 0.0;  // in sigma alone
      for (std::size_t i = 0; i < L.n(); ++i)
        information += col(static_cast<Eigen::Index>(i)) * col(static_cast<Eigen::Index>(i)) / (L.sigma[i] * L.sigma[i]);
      if (information < 1e-8) {
        p.no_effect = true;
      } else {
        free_slots.push_back(params.size());
        columns.push_back(std::move(col));
      }
    }
    params.push_back(p);
  }
  // Delta phi's columns: the responses themselves.
  const std::size_t ncol = columns.size() + H;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(L.n()), static_cast<Eigen::Index>(ncol));
  for (std::size_t k = 0; k < columns.size(); ++k) J.col(static_cast<Eigen::Index>(k)) = columns[k];
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!active[i]) continue;
    const auto h = static_cast<std::size_t>(L.h[i]);
    const double s = spec.onset ? c.OnsetResponse(i, sol.first_bridged) : c.Response(i, sol.u[h]);
    J(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(columns.size() + h)) = s;
  }
  // The sandwich: M^-1 (J^T W C W J) M^-1 with W = diag(1 / sigma^2) and
  // M = J^T W J; `naive` is M^-1, the errors sigma alone would give.
  Eigen::MatrixXd cov = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(ncol), static_cast<Eigen::Index>(ncol), kNan);
  Eigen::MatrixXd naive = cov;
  {
    Eigen::MatrixXd WJ = J;
    for (std::size_t i = 0; i < L.n(); ++i) WJ.row(static_cast<Eigen::Index>(i)) /= L.sigma[i] * L.sigma[i];
    const Eigen::MatrixXd M = J.transpose() * WJ;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M);
    if (eig.info() == Eigen::Success && eig.eigenvalues().minCoeff() > 1e-12 * std::max(1.0, eig.eigenvalues().maxCoeff())) {
      naive = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
      cov = naive * (WJ.transpose() * covariance * WJ) * naive;
    }
  }
  auto se = [&](std::size_t col) { return std::sqrt(cov(static_cast<Eigen::Index>(col), static_cast<Eigen::Index>(col))); };
  for (std::size_t k = 0; k < free_slots.size(); ++k) {
    FittedParameter& p = params[free_slots[k]];
    const double se_u = se(k);
    if (!std::isfinite(se_u)) continue;
    p.standard_error = spec.log_scale ? p.value * std::log(10.0) * se_u : se_u;
    if (spec.log_scale) p.log10_standard_error = se_u;
  }
  // Two-standard-error ranges from the profile of chi^2 in sigma along the
  // constant (Delta phi refitted): where it stays within 4 k of its minimum,
  // k the ratio of the constant's variance under the full covariance to
  // sigma's alone (the profile's curvature is sigma's; the grid's error
  // widens it by k, as a dispersion factor does).
  if (!spec.onset) {
    std::vector<double> s(L.n(), 0.0);
    for (std::size_t k = 0; k < slots; ++k) {
      FittedParameter& p = params[k];
      if (p.no_effect) continue;
      auto chi2_at = [&](double u) {
        double total = 0.0;
        for (std::size_t h = 0; h < H; ++h) {
          if (spec.per_rh && h != k) continue;
          for (const std::size_t i : of[h]) s[i] = c.Response(i, u);
          total += Project(L, of[h], active, s).chi2;
        }
        return total;
      };
      // The widening: from the sandwich where the constant is free, else
      // (on a bound) from the grid's variance over sigma^2 at its readings.
      double widening = 1.0;
      const auto free = std::find(free_slots.begin(), free_slots.end(), k);
      if (free != free_slots.end()) {
        const auto col = static_cast<Eigen::Index>(free - free_slots.begin());
        if (std::isfinite(cov(col, col)) && naive(col, col) > 0.0) widening = std::max(1.0, cov(col, col) / naive(col, col));
      } else {
        double sum = 0.0;
        int count = 0;
        for (std::size_t i = 0; i < L.n(); ++i) {
          const auto h = static_cast<std::size_t>(L.h[i]);
          if (!active[i] || (spec.per_rh && h != k)) continue;
          const double g = sol.phi[h] * c.GridScatter(i) / L.sigma[i];
          sum += g * g;
          ++count;
        }
        if (count > 0) widening = 1.0 + sum / count;
      }
      p.profile_widening = widening;
      const double u0 = sol.u[spec.per_rh ? k : 0], chi2_min = chi2_at(u0), rise = 4.0 * widening;
      auto crossing = [&](double towards, bool& open) {
        constexpr int kSteps = 200;
        double prev_u = u0, prev = chi2_min;
        for (int j = 1; j <= kSteps; ++j) {
          const double u = u0 + (towards - u0) * j / kSteps;
          const double v = chi2_at(u);
          if (v > chi2_min + rise) {
            const double f = (chi2_min + rise - prev) / (v - prev);
            return prev_u + f * (u - prev_u);
          }
          prev_u = u;
          prev = v;
        }
        open = true;
        return towards;
      };
      p.range_2se_lower = natural(crossing(lo_u, p.range_open_lower));
      p.range_2se_upper = natural(crossing(hi_u, p.range_open_upper));
    }
  }
  fit.parameters = params;
  fit.delta_phi_eV = sol.phi;
  fit.delta_phi_se_eV.assign(H, kNan);
  for (std::size_t h = 0; h < H; ++h) fit.delta_phi_se_eV[h] = se(columns.size() + h);
  for (std::size_t h = 0; h < H; ++h) fit.covariance_names.push_back("delta_phi_eV at rh_percent " + RoundTripText(L.rh[h]));
  for (std::size_t k = 0; k < free_slots.size(); ++k) {
    const FittedParameter& p = params[free_slots[k]];
    fit.covariance_names.push_back(p.mechanism + "." + p.name +
                                   (spec.per_rh ? " at rh_percent " + RoundTripText(p.rh_percent) : std::string()) +
                                   (spec.log_scale ? " (log10)" : ""));
  }
  // Rows and columns in the names' order: Delta phi first, then the constant.
  std::vector<std::size_t> order;
  for (std::size_t h = 0; h < H; ++h) order.push_back(columns.size() + h);
  for (std::size_t k = 0; k < free_slots.size(); ++k) order.push_back(k);
  for (const std::size_t a : order)
    for (const std::size_t b : order) fit.covariance.push_back(cov(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)));
  const int resolved_onset = spec.onset ? 1 : 0;
  fit.fitted = static_cast<int>(ncol) + resolved_onset;
  fit.nominal_fitted = static_cast<int>(H + slots);
  const auto n = static_cast<double>(fit.readings);
  const auto kf = static_cast<double>(fit.fitted);
  fit.aicc = fit.chi2 + 2.0 * kf +
             (n - kf - 1.0 > 0.0 ? 2.0 * kf * (kf + 1.0) / (n - kf - 1.0) : std::numeric_limits<double>::infinity());
  fit.bic = fit.chi2 + kf * std::log(n);
  fit.p_value = ChiSquareSurvival(fit.chi2, n - kf);
  return fit;
}

double MechanicsHeldOutError(const MechanicsCandidate& c, const Layout& L) {
  std::vector<double> masses = L.mass;
  std::sort(masses.begin(), masses.end());
  masses.erase(std::unique(masses.begin(), masses.end()), masses.end());
  if (masses.size() < 2) return kNan;
  double sum = 0.0;
  int count = 0;
  for (const double m : masses) {
    std::vector<char> kept = L.active;
    for (std::size_t i = 0; i < L.n(); ++i)
      if (L.mass[i] == m) kept[i] = 0;
    const std::vector<double> p = Predictions(c, L, Solve(c, L, kept));
    for (std::size_t i = 0; i < L.n(); ++i)
      if (L.active[i] && L.mass[i] == m) {
        const double d = (p[i] - L.y[i]) / L.sigma[i];
        sum += d * d;
        ++count;
      }
  }
  return count ? std::sqrt(sum / count) : kNan;
}

}  // namespace tribo::calibration::detail
