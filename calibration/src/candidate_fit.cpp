// Fitting a candidate of the diagnosis (detail/candidate_fit.hpp): NLopt's
// global stage, Ceres from the best starts, the scores, errors and profiles.
#include "tribo/calibration/detail/candidate_fit.hpp"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <numeric>
#include <string>

#include "tribo/calibration/statistics.hpp"
#include "tribo/calibration/text.hpp"

namespace tribo::calibration::detail {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// The projected residuals as a Ceres cost, derivatives by forward differences.
class ProjectedCost final : public ceres::CostFunction {
 public:
  // held: a slot kept at its value (a profile), whose column is not needed.
  ProjectedCost(const Candidate& candidate, const std::vector<char>& active, int held = -1)
      : c_(candidate), active_(active), held_(held) {
    set_num_residuals(static_cast<int>(active.size()));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(candidate.slots().size()));
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const std::size_t m = c_.slots().size(), n = active_.size();
    const std::vector<double> u(parameters[0], parameters[0] + m);
    std::vector<std::vector<double>> points = {u};
    std::vector<double> steps(m);
    if (jacobians && jacobians[0])
      for (std::size_t j = 0; j < m; ++j) {
        if (static_cast<int>(j) == held_) continue;
        steps[j] = c_.Step(j, u[j]);
        if (u[j] + steps[j] > c_.Upper(j)) steps[j] = -steps[j];
        points.push_back(u);
        points.back()[j] += steps[j];
      }
    const auto bases = c_.EvaluateMany(points);
    const std::vector<double> r = c_.ResidualsOf(bases[0], active_);
    std::copy(r.begin(), r.end(), residuals);
    std::size_t next = 1;
    for (std::size_t j = 0; j < m && jacobians && jacobians[0]; ++j) {
      if (static_cast<int>(j) == held_) {
        for (std::size_t i = 0; i < n; ++i) jacobians[0][i * m + j] = 0.0;
        continue;
      }
      const std::vector<double> rj = c_.ResidualsOf(bases[next++], active_);
      for (std::size_t i = 0; i < n; ++i) jacobians[0][i * m + j] = (rj[i] - r[i]) / steps[j];
    }
    return true;
  }

 private:
  const Candidate& c_;
  const std::vector<char>& active_;
  int held_ = -1;
};

bool AtBound(const Candidate& c, std::size_t s, double u) {
  const double span = c.Upper(s) - c.Lower(s);
  return u <= c.Lower(s) + 1e-6 * span || u >= c.Upper(s) - 1e-6 * span;
}

}  // namespace

double Chi2(const std::vector<double>& r) {
  double s = 0.0;
  for (const double x : r) s += x * x;
  return s;
}

double Polish(const Candidate& candidate, std::vector<double>& u, const std::vector<char>& active, int iterations,
              int held) {
  if (u.empty() || (u.size() == 1 && held == 0)) return Chi2(candidate.Residuals(u, active));
  ceres::Problem problem;
  problem.AddResidualBlock(new ProjectedCost(candidate, active, held), nullptr, u.data());
  if (held >= 0) problem.SetManifold(u.data(), new ceres::SubsetManifold(static_cast<int>(u.size()), {held}));
  for (std::size_t s = 0; s < u.size(); ++s) {
    problem.SetParameterLowerBound(u.data(), static_cast<int>(s), candidate.Lower(s));
    problem.SetParameterUpperBound(u.data(), static_cast<int>(s), candidate.Upper(s));
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = iterations;
  options.function_tolerance = 1e-7;
  options.parameter_tolerance = 1e-7;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  return Chi2(candidate.Residuals(u, active));
}

std::vector<double> ScaledChi2PerHumidity(const Candidate& candidate, const Layout& L, std::span<const double> u,
                                          const std::vector<char>& active, std::vector<double>* scale) {
  std::vector<double> per(L.rh.size(), 0.0);
  if (candidate.linear()) {
    const std::vector<double> r = candidate.Residuals(u, active);
    for (std::size_t i = 0; i < L.n(); ++i) per[static_cast<std::size_t>(L.h[i])] += r[i] * r[i];
    return per;
  }
  const auto B = candidate.Evaluate(u);
  std::vector<double> num(L.rh.size(), 0.0), den(L.rh.size(), 0.0);
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!active[i]) continue;
    const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
    num[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * (L.y[i] - candidate.Offset(i));
    den[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * B.a[i];
  }
  std::vector<double> s(L.rh.size());
  for (std::size_t h = 0; h < s.size(); ++h) s[h] = den[h] > 0.0 ? num[h] / den[h] : 1.0;
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!active[i]) continue;
    const double d = (s[static_cast<std::size_t>(L.h[i])] * B.a[i] + candidate.Offset(i) - L.y[i]) / L.sigma[i];
    per[static_cast<std::size_t>(L.h[i])] += d * d;
  }
  if (scale) *scale = s;
  return per;
}

double Sum(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

std::vector<std::vector<double>> GlobalStarts(const Candidate& candidate, const Layout& L,
                                              const std::vector<double>& baseline_delta_phi,
                                              const std::vector<char>& active) {
  std::vector<double> u = candidate.Start(baseline_delta_phi);
  const std::vector<double> defaults = u;
  const auto& slots = candidate.slots();
  std::vector<std::size_t> shared;
  for (std::size_t s = 0; s < slots.size(); ++s)
    if (slots[s].free >= 0 && slots[s].h < 0) shared.push_back(s);
  if (shared.size() == 1 && candidate.linear()) {
    // One shared parameter of a candidate linear in Delta phi: a grid of 25
    // points over its range, whose replays run side by side (EvaluateMany),
    // and its best point; DIRECT-L's 40 evaluations come one at a time. A
    // threshold (adhesion) or a cap makes chi^2 step in its parameter, where
    // a grid can step over the narrow range that helps and no polish moves
    // off a plateau; and a 7 x 7 grid over two parameters ended worse than
    // DIRECT-L on a table (wall_contamination on c14: chi^2 79.84 against
    // 79.63). Those keep DIRECT-L, whose division refines around its best
    // rectangles.
    constexpr int kPoints = 25;
    const std::size_t s = shared.front();
    std::vector<std::vector<double>> grid;
    for (int a = 0; a < kPoints; ++a) {
      std::vector<double> v = u;
      v[s] = candidate.Lower(s) + (candidate.Upper(s) - candidate.Lower(s)) * a / (kPoints - 1);
      grid.push_back(std::move(v));
    }
    candidate.EvaluateMany(grid);  // the replays of every grid point at once, then from the cache
    double best = std::numeric_limits<double>::infinity();
    for (const std::vector<double>& v : grid) {
      const double chi2 = Sum(ScaledChi2PerHumidity(candidate, L, v, active));
      if (chi2 < best) {
        best = chi2;
        u = v;
      }
    }
  } else if (!shared.empty()) {
    nlopt::opt opt(nlopt::GN_DIRECT_L, static_cast<unsigned>(shared.size()));
    std::vector<double> lo, hi, x;
    for (const std::size_t s : shared) {
      lo.push_back(candidate.Lower(s));
      hi.push_back(candidate.Upper(s));
      x.push_back(u[s]);
    }
    opt.set_lower_bounds(lo);
    opt.set_upper_bounds(hi);
    opt.set_maxeval(static_cast<int>(25 * shared.size() + 15));
    struct Data {
      const Candidate* c;
      const Layout* L;
      std::vector<double> u;
      const std::vector<std::size_t>* shared;
      const std::vector<char>* active;
    } data{&candidate, &L, u, &shared, &active};
    opt.set_min_objective(
        [](const std::vector<double>& x, std::vector<double>&, void* p) {
          auto* d = static_cast<Data*>(p);
          for (std::size_t k = 0; k < x.size(); ++k) d->u[(*d->shared)[k]] = x[k];
          return Sum(ScaledChi2PerHumidity(*d->c, *d->L, d->u, *d->active));
        },
        &data);
    double best = 0.0;
    try {
      opt.optimize(x, best);
    } catch (const std::exception&) {  // a stop by maxeval is a result here; x holds the best point
    }
    for (std::size_t k = 0; k < shared.size(); ++k) u[shared[k]] = x[k];
  }
  // Per-humidity parameters: a grid, the best value at each humidity.
  std::map<int, std::vector<std::size_t>> per_rh;  // free -> its slots
  for (std::size_t s = 0; s < slots.size(); ++s)
    if (slots[s].free >= 0 && slots[s].h >= 0) per_rh[slots[s].free].push_back(s);
  for (const auto& [f, list] : per_rh) {
    constexpr int kGrid = 13;
    std::vector<double> best(L.rh.size(), std::numeric_limits<double>::infinity()), arg(L.rh.size());
    std::vector<std::vector<double>> grid;
    for (int g = 0; g < kGrid; ++g) {
      std::vector<double> v = u;
      const double value = candidate.Lower(list[0]) + (candidate.Upper(list[0]) - candidate.Lower(list[0])) * g / (kGrid - 1);
      for (const std::size_t s : list) v[s] = value;
      grid.push_back(std::move(v));
    }
    candidate.EvaluateMany(grid);  // the replays of every grid point at once, then from the cache
    for (int g = 0; g < kGrid; ++g) {
      const std::vector<double>& v = grid[static_cast<std::size_t>(g)];
      const double value = v[list[0]];
      const std::vector<double> per = ScaledChi2PerHumidity(candidate, L, v, active);
      for (const std::size_t s : list) {
        const auto h = static_cast<std::size_t>(slots[s].h);
        if (per[h] < best[h]) {
          best[h] = per[h];
          arg[h] = value;
        }
      }
    }
    for (const std::size_t s : list) u[s] = arg[static_cast<std::size_t>(slots[s].h)];
  }
  std::vector<std::vector<double>> starts = {u, defaults};
  if (!candidate.linear()) {  // Delta phi to the scale the search found
    for (auto& start : starts) {
      std::vector<double> scale;
      ScaledChi2PerHumidity(candidate, L, start, active, &scale);
      for (std::size_t s = 0; s < slots.size(); ++s)
        if (slots[s].free < 0) start[s] *= scale[static_cast<std::size_t>(slots[s].h)];
    }
  }
  return starts;
}

std::vector<double> StartFromSingles(const Candidate& candidate, const std::vector<const CandidateFit*>& singles,
                                     const CandidateFit& phi_from) {
  std::vector<double> u(candidate.slots().size());
  for (std::size_t s = 0; s < u.size(); ++s) {
    const Slot& slot = candidate.slots()[s];
    const std::size_t h = slot.h >= 0 ? static_cast<std::size_t>(slot.h) : 0;
    if (slot.free < 0) {
      u[s] = phi_from.delta_phi_eV[h];
      continue;
    }
    const Free& f = candidate.frees()[slot.free];
    const std::string& keyword = candidate.spec(f.mechanism).keyword;
    for (const CandidateFit* fit : singles)
      for (std::size_t m = 0; m < fit->mechanisms.size(); ++m)
        if (fit->mechanisms[m] == keyword) {
          const double v = fit->values[h][m][static_cast<std::size_t>(f.index)];
          u[s] = std::clamp(f.log_scale ? std::log10(v) : v, candidate.Lower(s), candidate.Upper(s));
        }
  }
  return u;
}

Solution FitCandidate(const Candidate& candidate, const Layout& L, const std::vector<double>& baseline_delta_phi,
                      const std::vector<char>& active, std::vector<std::vector<double>> starts) {
  Solution best;
  best.chi2 = std::numeric_limits<double>::infinity();
  if (starts.empty()) starts = GlobalStarts(candidate, L, baseline_delta_phi, active);
  for (std::vector<double> u : starts) {
    const double chi2 = Polish(candidate, u, active, 40);
    if (chi2 < best.chi2) best = {u, {}, chi2};
  }
  candidate.Residuals(best.u, active, &best.coef);
  return best;
}

CandidateFit DescribeFit(const Candidate& candidate, const Layout& L, const Solution& sol,
                         const std::map<std::size_t, Eigen::VectorXd>& columns_of) {
  CandidateFit fit;
  fit.mechanisms = candidate.keywords();
  fit.name = fit.mechanisms.empty() ? "baseline" : "";
  for (const auto& k : fit.mechanisms) fit.name += (fit.name.empty() ? "" : "+") + k;
  fit.rh_percent = L.rh;
  const auto B = candidate.Evaluate(sol.u);
  fit.predicted_uC_per_kg = candidate.Predict(B, sol.coef);
  fit.readings = static_cast<int>(L.weighed());
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!L.active[i]) continue;
    const double d = (fit.predicted_uC_per_kg[i] - L.y[i]) / L.sigma[i];
    fit.chi2 += d * d;
  }
  // The Jacobian of the weighted predictions over every fitted quantity not
  // on a bound: the slots (forward differences, the linear ones held), then
  // the linear coefficients (the basis itself).
  const auto& slots = candidate.slots();
  std::vector<std::size_t> free_slots;
  for (std::size_t s = 0; s < slots.size(); ++s)
    if (!AtBound(candidate, s, sol.u[s])) free_slots.push_back(s);
  // A slot whose unit change moves chi^2 by less than 1e-8 has no effect on
  // the readings where it sits (a breakdown field above every sphere's
  // field, say): not resolved, and not counted among the fitted quantities.
  std::vector<Eigen::VectorXd> columns;
  std::vector<std::size_t> no_effect, kept;
  std::vector<std::vector<double>> points;
  std::vector<double> steps;
  for (const std::size_t s : free_slots) {
    double step = candidate.Step(s, sol.u[s]);
    if (sol.u[s] + step > candidate.Upper(s)) step = -step;
    points.push_back(sol.u);
    points.back()[s] += step;
    steps.push_back(step);
  }
  const auto bases = candidate.EvaluateMany(points);
  for (std::size_t k = 0; k < free_slots.size(); ++k) {
    const std::size_t s = free_slots[k];
    const double step = steps[k];
    const std::vector<double> p = candidate.Predict(bases[k], sol.coef);
    Eigen::VectorXd col(static_cast<Eigen::Index>(L.n()));
    for (std::size_t i = 0; i < L.n(); ++i)
      col(static_cast<Eigen::Index>(i)) = L.active[i] ? (p[i] - fit.predicted_uC_per_kg[i]) / step / L.sigma[i] : 0.0;
    if (col.squaredNorm() < 1e-8) {
      no_effect.push_back(s);
      continue;
    }
    if (const auto it = columns_of.find(s); it != columns_of.end()) col = it->second;
    kept.push_back(s);
    columns.push_back(std::move(col));
  }
  free_slots = kept;
  // A flat slot may still move the readings in steps (wall adhesion holds a
  // sphere or not): its error from the profile of chi^2 along it instead,
  // the half-width of the range where chi^2 stays within 1 of its minimum
  // (Delta phi refitted, the other parameters held).
  std::map<std::size_t, double> profile_se;
  {
    const double chi2_min = Sum(ScaledChi2PerHumidity(candidate, L, sol.u, L.active));
    for (const std::size_t s : no_effect) {
      const double d = 0.01 * (candidate.frees()[slots[s].free].log_scale ? 1.0 : candidate.Upper(s) - candidate.Lower(s));
      constexpr int kSteps = 60;
      std::vector<std::vector<double>> scan;
      for (int k = -kSteps; k <= kSteps; ++k) {
        scan.push_back(sol.u);
        scan.back()[s] = std::clamp(sol.u[s] + k * d, candidate.Lower(s), candidate.Upper(s));
      }
      candidate.EvaluateMany(scan);
      double reach[2] = {-1.0, -1.0};  // steps to chi^2_min + 1, below and above
      for (int side = 0; side < 2; ++side)
        for (int k = 1; k <= kSteps && reach[side] < 0.0; ++k) {
          const auto& v = scan[static_cast<std::size_t>(kSteps + (side ? k : -k))];
          if (Sum(ScaledChi2PerHumidity(candidate, L, v, L.active)) > chi2_min + 1.0) reach[side] = k;
        }
      if (reach[0] > 0.0 && reach[1] > 0.0) profile_se[s] = 0.5 * (reach[0] + reach[1]) * d;
    }
  }
  const std::size_t ncol = free_slots.size() + sol.coef.size();
  Eigen::MatrixXd J(static_cast<Eigen::Index>(L.n()), static_cast<Eigen::Index>(ncol));
  for (std::size_t k = 0; k < free_slots.size(); ++k) J.col(static_cast<Eigen::Index>(k)) = columns[k];
  for (std::size_t j = 0; j < sol.coef.size(); ++j) {
    for (std::size_t i = 0; i < L.n(); ++i) {
      double d = 0.0;
      if (j < L.rh.size()) d = static_cast<std::size_t>(L.h[i]) == j ? B.a[i] : 0.0;
      else d = B.b[i];
      J(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(free_slots.size() + j)) = L.active[i] ? d / L.sigma[i] : 0.0;
    }
  }
  Eigen::MatrixXd cov = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(ncol), static_cast<Eigen::Index>(ncol), kNan);
  if (ncol > 0) {
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(JtJ);
    if (eig.info() == Eigen::Success && eig.eigenvalues().minCoeff() > 1e-12 * std::max(1.0, eig.eigenvalues().maxCoeff()))
      cov = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  }
  fit.fitted = static_cast<int>(ncol + profile_se.size());
  fit.nominal_fitted = static_cast<int>(slots.size() + sol.coef.size());
  auto se = [&](std::size_t col) { return std::sqrt(cov(static_cast<Eigen::Index>(col), static_cast<Eigen::Index>(col))); };
  // Delta phi per humidity.
  fit.delta_phi_eV.assign(L.rh.size(), kNan);
  fit.delta_phi_se_eV.assign(L.rh.size(), kNan);
  std::vector<std::pair<std::string, std::size_t>> names;  // column of each named quantity
  for (std::size_t h = 0; h < L.rh.size(); ++h) {
    const std::string name = "delta_phi_eV at rh_percent " + RoundTripText(L.rh[h]);
    if (candidate.linear()) {
      fit.delta_phi_eV[h] = sol.coef[h];
      fit.delta_phi_se_eV[h] = se(free_slots.size() + h);
      names.push_back({name, free_slots.size() + h});
    } else {
      for (std::size_t k = 0; k < free_slots.size(); ++k)
        if (slots[free_slots[k]].free < 0 && static_cast<std::size_t>(slots[free_slots[k]].h) == h) {
          fit.delta_phi_se_eV[h] = se(k);
          names.push_back({name, k});
        }
      fit.delta_phi_eV[h] = candidate.DeltaPhiSlot(sol.u, h);
    }
  }
  // The mechanisms' parameters.
  auto describe_free = [&](const Free& f, int h, double u, double se_u, bool at_bound) {
    const dem::MechanismParameter& par = candidate.spec(f.mechanism).parameters[f.index];
    FittedParameter p;
    p.mechanism = candidate.spec(f.mechanism).keyword;
    p.name = par.name;
    p.rh_percent = h >= 0 ? L.rh[static_cast<std::size_t>(h)] : kNan;
    p.log_scale = f.log_scale;
    p.value = f.log_scale ? std::pow(10.0, u) : u;
    p.lower = f.log_scale ? std::pow(10.0, f.lower) : f.lower;
    p.upper = f.log_scale ? std::pow(10.0, f.upper) : f.upper;
    p.at_bound = at_bound;
    if (!at_bound && std::isfinite(se_u)) {
      p.standard_error = f.log_scale ? p.value * std::log(10.0) * se_u : se_u;
      if (f.log_scale) p.log10_standard_error = se_u;
    }
    fit.parameters.push_back(p);
    return p.mechanism + "." + p.name + (h >= 0 ? " at rh_percent " + RoundTripText(L.rh[static_cast<std::size_t>(h)]) : "") +
           (f.log_scale ? " (log10)" : "");
  };
  for (std::size_t s = 0; s < slots.size(); ++s) {
    if (slots[s].free < 0) continue;
    const auto it = std::find(free_slots.begin(), free_slots.end(), s);
    const bool unresolved = it == free_slots.end();
    const bool flat = std::find(no_effect.begin(), no_effect.end(), s) != no_effect.end();
    const std::size_t col = unresolved ? 0 : static_cast<std::size_t>(it - free_slots.begin());
    const std::string name = describe_free(candidate.frees()[slots[s].free], slots[s].h, sol.u[s],
                                           unresolved ? kNan : se(col), unresolved && !flat);
    if (flat && profile_se.count(s)) {  // resolved by its profile
      FittedParameter& p = fit.parameters.back();
      const Free& f = candidate.frees()[slots[s].free];
      p.standard_error = f.log_scale ? p.value * std::log(10.0) * profile_se[s] : profile_se[s];
      if (f.log_scale) p.log10_standard_error = profile_se[s];
      p.from_profile = true;
    } else if (flat) {
      fit.parameters.back().no_effect = true;
    }
    if (!unresolved) names.push_back({name, col});
  }
  if (candidate.closed_form_free() >= 0 && candidate.linear()) {
    const std::size_t col = free_slots.size() + L.rh.size();
    const Free& f = candidate.frees()[candidate.closed_form_free()];
    const double q0 = sol.coef[L.rh.size()];
    const bool bound = q0 <= f.lower || q0 >= f.upper;
    names.push_back({describe_free(f, -1, q0, se(col), bound), col});
    fit.parameters.back().closed_form = true;
  }
  for (const auto& [name, col] : names) fit.covariance_names.push_back(name);
  for (const auto& [n1, c1] : names)
    for (const auto& [n2, c2] : names)
      fit.covariance.push_back(cov(static_cast<Eigen::Index>(c1), static_cast<Eigen::Index>(c2)));
  // The parameter values per humidity, for the fidelity check.
  const double q0 = candidate.closed_form_free() >= 0 && candidate.linear() ? sol.coef[L.rh.size()] : 1.0;
  for (std::size_t h = 0; h < L.rh.size(); ++h) fit.values.push_back(candidate.ValuesAt(sol.u, h, q0));
  const auto n = static_cast<double>(fit.readings);
  const auto k = static_cast<double>(fit.fitted);
  fit.aicc = fit.chi2 + 2.0 * k + (n - k - 1.0 > 0.0 ? 2.0 * k * (k + 1.0) / (n - k - 1.0) : std::numeric_limits<double>::infinity());
  fit.bic = fit.chi2 + k * std::log(n);
  fit.p_value = ChiSquareSurvival(fit.chi2, n - k);
  return fit;
}

double HeldOutError(const Candidate& candidate, const Layout& L, const Solution& sol) {
  std::vector<double> masses = L.mass;
  std::sort(masses.begin(), masses.end());
  masses.erase(std::unique(masses.begin(), masses.end()), masses.end());
  if (masses.size() < 2) return kNan;
  double sum2 = 0.0;
  std::size_t count = 0;
  for (const double m : masses) {
    std::vector<char> active(L.n());
    for (std::size_t i = 0; i < L.n(); ++i) active[i] = L.mass[i] != m && L.active[i];
    std::vector<double> u = sol.u, coef;
    Polish(candidate, u, active, 15);
    candidate.Residuals(u, active, &coef);
    const std::vector<double> p = candidate.Predict(candidate.Evaluate(u), coef);
    for (std::size_t i = 0; i < L.n(); ++i) {
      if (active[i] || !L.active[i]) continue;
      const double d = (p[i] - L.y[i]) / L.sigma[i];
      sum2 += d * d;
      ++count;
    }
  }
  return std::sqrt(sum2 / static_cast<double>(count));
}

void ProfileRanges(const Candidate& candidate, const Solution& sol, const Layout& L, CandidateFit& fit) {
  const std::vector<char>& all = L.active;
  const auto& slots = candidate.slots();
  std::size_t k = 0;  // fit.parameters follows the mechanism slots in order
  for (std::size_t s = 0; s < slots.size(); ++s) {
    if (slots[s].free < 0) continue;
    FittedParameter& p = fit.parameters[k++];
    if (p.at_bound || p.no_effect || p.from_profile || !std::isfinite(p.standard_error)) continue;
    const double se = p.log_scale ? p.log10_standard_error : p.standard_error;
    double ends[2];
    bool open[2] = {false, false};
    for (int side = 0; side < 2; ++side) {
      const double dir = side ? 1.0 : -1.0, bound = side ? candidate.Upper(s) : candidate.Lower(s);
      std::vector<double> u = sol.u;
      double prev_x = sol.u[s], prev_d = 0.0;
      ends[side] = bound;
      open[side] = true;
      for (const double steps : {1.0, 2.0, 3.0, 4.5, 7.0, 11.0, 17.0, 26.0}) {
        double x = sol.u[s] + dir * steps * se;
        const bool last = dir * (x - bound) >= 0.0;
        if (last) x = bound;
        u[s] = x;
        const double d = Polish(candidate, u, all, 20, static_cast<int>(s)) - sol.chi2;
        if (d >= 4.0) {
          const double a = std::sqrt(std::max(prev_d, 0.0)), b = std::sqrt(d);
          ends[side] = prev_x + (x - prev_x) * (2.0 - a) / (b - a);
          open[side] = false;
          break;
        }
        prev_x = x;
        prev_d = d;
        if (last) break;
      }
    }
    auto natural = [&](double u) { return p.log_scale ? std::pow(10.0, u) : u; };
    p.range_2se_lower = natural(ends[0]);
    p.range_2se_upper = natural(ends[1]);
    p.range_open_lower = open[0];
    p.range_open_upper = open[1];
  }
}

Solution SolutionOf(const Candidate& candidate, const Layout& L, const CandidateFit& fit) {
  Solution sol;
  sol.u = StartFromSingles(candidate, {&fit}, fit);
  sol.chi2 = Chi2(candidate.Residuals(sol.u, L.active, &sol.coef));
  return sol;
}

}  // namespace tribo::calibration::detail
