#include "tribo/calibration/diagnosis.hpp"

#include <ceres/ceres.h>
#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <nlopt.hpp>
#include <numeric>
#include <set>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/calibration/work_function_fit.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::string Num(double v, int digits = 3) {
  std::ostringstream s;
  s.precision(digits);
  s << v;
  return s.str();
}

// ----- Statistics ------------------------------------------------------------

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

// ----- The table's layout ------------------------------------------------------

struct Layout {
  std::vector<double> rh;                  // ascending
  std::vector<BedCondition> conditions;    // ascending
  std::vector<std::vector<double>> times;  // per condition: the distinct times of its readings
  std::vector<int> h, c, t;                // per reading: humidity, condition, time index
  std::vector<double> time, y, sigma, mass;
  std::vector<int> line;
  std::size_t n() const { return y.size(); }
};

Layout MakeLayout(const ExperimentTable& table) {
  Layout L;
  L.rh = table.RelativeHumidities();
  std::set<BedCondition> conditions;
  for (const Measurement& m : table.rows) conditions.insert(BedCondition::Of(m));
  L.conditions.assign(conditions.begin(), conditions.end());
  L.times.resize(L.conditions.size());
  auto index_of = [&](const BedCondition& b) {
    return static_cast<int>(std::lower_bound(L.conditions.begin(), L.conditions.end(), b) - L.conditions.begin());
  };
  for (const Measurement& m : table.rows) L.times[index_of(BedCondition::Of(m))].push_back(m.time_s);
  for (auto& t : L.times) {
    std::sort(t.begin(), t.end());
    t.erase(std::unique(t.begin(), t.end()), t.end());
  }
  for (const Measurement& m : table.rows) {
    const int c = index_of(BedCondition::Of(m));
    L.h.push_back(static_cast<int>(std::lower_bound(L.rh.begin(), L.rh.end(), m.rh_percent) - L.rh.begin()));
    L.c.push_back(c);
    L.t.push_back(static_cast<int>(std::lower_bound(L.times[c].begin(), L.times[c].end(), m.time_s) - L.times[c].begin()));
    L.time.push_back(m.time_s);
    L.y.push_back(m.q_per_m_uC_per_kg);
    L.sigma.push_back(m.sigma_uC_per_kg);
    L.mass.push_back(m.mass_loading_g);
    L.line.push_back(m.line);
  }
  return L;
}

// ----- A candidate model ---------------------------------------------------------

// One fitted mechanism parameter of a candidate.
struct Free {
  int mechanism = 0, index = 0;
  bool per_rh = false, log_scale = false;
  bool linear = false;  // the initial charge in a candidate linear in the charges: solved in closed form
  double lower = 0.0, upper = 0.0;  // in the search's coordinate (log10 for log-scale ones)
};

// A coordinate of the nonlinear search: a free parameter (at one humidity or
// shared), or Delta phi at a humidity (for candidates not linear in it).
struct Slot {
  int free = -1;  // -1: Delta phi
  int h = -1;     // -1: shared by all humidities
};

class Candidate {
 public:
  Candidate(const Layout& layout, const ReducedChargingModel& model, std::vector<std::string> keywords)
      : L_(layout), model_(model), keywords_(std::move(keywords)) {
    for (const std::string& k : keywords_) {
      const dem::MechanismSpec* spec = dem::FindMechanism(k);
      if (!spec) throw InputError("diagnosis: no mechanism '" + k + "'");
      specs_.push_back(spec);
      if (k == "breakdown" || k == "wall_adhesion") linear_ = false;
    }
    for (std::size_t m = 0; m < specs_.size(); ++m) {
      for (std::size_t p = 0; p < specs_[m]->parameters.size(); ++p) {
        const dem::MechanismParameter& par = specs_[m]->parameters[p];
        if (!par.fitted) continue;
        Free f;
        f.mechanism = static_cast<int>(m);
        f.index = static_cast<int>(p);
        f.per_rh = par.humidity_dependent && L_.rh.size() > 1;
        f.log_scale = par.log_scale;
        f.lower = par.log_scale ? std::log10(std::max(par.min_value, 1e-300)) : par.min_value;
        f.upper = par.log_scale ? std::log10(par.max_value) : par.max_value;
        if (specs_[m]->keyword == "initial_charge" && par.name == "q_per_m_uC_per_kg") {
          f.linear = linear_;
          initial_free_ = static_cast<int>(frees_.size());
        }
        if (specs_[m]->keyword == "wall_adhesion") {  // below 1e-3 of the weight every touching sphere is held alike
          f.lower = std::max(f.lower, -3.0);
        }
        frees_.push_back(f);
      }
    }
    for (std::size_t f = 0; f < frees_.size(); ++f) {
      if (frees_[f].linear) continue;
      if (frees_[f].per_rh)
        for (std::size_t h = 0; h < L_.rh.size(); ++h) slots_.push_back({static_cast<int>(f), static_cast<int>(h)});
      else
        slots_.push_back({static_cast<int>(f), -1});
    }
    if (!linear_)
      for (std::size_t h = 0; h < L_.rh.size(); ++h) slots_.push_back({-1, static_cast<int>(h)});
    linear_size_ = linear_ ? L_.rh.size() + (initial_free_ >= 0 ? 1 : 0) : 0;
  }

  // A correction added to every prediction (the coupled DEM's difference
  // from the reduced model at an earlier fit), held fixed in the fit.
  void SetOffset(std::vector<double> offset) { offset_ = std::move(offset); }
  double Offset(std::size_t i) const { return offset_.empty() ? 0.0 : offset_[i]; }

  const std::vector<std::string>& keywords() const { return keywords_; }
  bool linear() const { return linear_; }
  const std::vector<Slot>& slots() const { return slots_; }
  const std::vector<Free>& frees() const { return frees_; }
  std::size_t linear_size() const { return linear_size_; }
  int initial_free() const { return initial_free_; }
  const dem::MechanismSpec& spec(int m) const { return *specs_[static_cast<std::size_t>(m)]; }

  double Lower(std::size_t s) const { return slots_[s].free < 0 ? -20.0 : frees_[slots_[s].free].lower; }
  double Upper(std::size_t s) const { return slots_[s].free < 0 ? 20.0 : frees_[slots_[s].free].upper; }
  double Step(std::size_t s, double u) const {
    if (slots_[s].free < 0 || frees_[slots_[s].free].log_scale) return 1e-4 * std::max(1.0, std::abs(u));
    return 1e-4 * std::max(std::abs(u), (Upper(s) - Lower(s)) / 100.0);
  }

  // The start: the registry's defaults (clamped into the range searched),
  // Delta phi the baseline's.
  std::vector<double> Start(const std::vector<double>& baseline_delta_phi) const {
    std::vector<double> u(slots_.size());
    for (std::size_t s = 0; s < slots_.size(); ++s) {
      if (slots_[s].free < 0) {
        u[s] = baseline_delta_phi[static_cast<std::size_t>(slots_[s].h)];
        continue;
      }
      const Free& f = frees_[slots_[s].free];
      const double d = spec(f.mechanism).parameters[f.index].default_value;
      u[s] = std::clamp(f.log_scale ? std::log10(std::max(d, 1e-300)) : d, f.lower, f.upper);
    }
    return u;
  }

  // The mechanisms' parameter values at humidity h, natural units; the
  // linear initial charge is 1 (the basis of its response).
  std::vector<std::vector<double>> ValuesAt(std::span<const double> u, std::size_t h,
                                            double initial_charge = 1.0) const {
    std::vector<std::vector<double>> v(specs_.size());
    for (std::size_t m = 0; m < specs_.size(); ++m)
      for (const auto& p : specs_[m]->parameters) v[m].push_back(p.default_value);
    for (std::size_t s = 0; s < slots_.size(); ++s) {
      const Slot& slot = slots_[s];
      if (slot.free < 0 || (slot.h >= 0 && static_cast<std::size_t>(slot.h) != h)) continue;
      const Free& f = frees_[slot.free];
      v[f.mechanism][f.index] = f.log_scale ? std::pow(10.0, u[s]) : u[s];
    }
    if (initial_free_ >= 0 && frees_[initial_free_].linear) {
      const Free& f = frees_[initial_free_];
      v[f.mechanism][f.index] = initial_charge;
    }
    return v;
  }

  double DeltaPhiSlot(std::span<const double> u, std::size_t h) const {
    for (std::size_t s = 0; s < slots_.size(); ++s)
      if (slots_[s].free < 0 && static_cast<std::size_t>(slots_[s].h) == h) return u[s];
    return kNan;
  }

  // Per reading: for a linear candidate the response per eV (a) and per
  // unit initial charge (b); else the prediction itself (in a).
  struct Basis {
    std::vector<double> a, b;
  };
  Basis Evaluate(std::span<const double> u) const;
  // The same at several points at once: the replays they need are shared
  // out over the threads together, and those of one condition and the same
  // mechanism values (points that differ in Delta phi only) share a pass.
  std::vector<Basis> EvaluateMany(const std::vector<std::vector<double>>& points) const;

  // Predictions at every reading from a basis and the linear coefficients.
  std::vector<double> Predict(const Basis& B, std::span<const double> coef) const {
    std::vector<double> p(L_.n());
    for (std::size_t i = 0; i < L_.n(); ++i) {
      if (!linear_) {
        p[i] = B.a[i] + Offset(i);
        continue;
      }
      p[i] = coef[static_cast<std::size_t>(L_.h[i])] * B.a[i] + Offset(i);
      if (initial_free_ >= 0) p[i] += coef[L_.rh.size()] * B.b[i];
    }
    return p;
  }

  // The linear coefficients (Delta phi per humidity, the initial charge)
  // that minimise chi^2 over the active readings, for this basis.
  std::vector<double> SolveLinear(const Basis& B, const std::vector<char>& active) const {
    const std::size_t m = linear_size_;
    Eigen::MatrixXd X = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(L_.n()), static_cast<Eigen::Index>(m));
    Eigen::VectorXd Y = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(L_.n()));
    for (std::size_t i = 0; i < L_.n(); ++i) {
      if (!active[i]) continue;
      const auto r = static_cast<Eigen::Index>(i);
      X(r, L_.h[i]) = B.a[i] / L_.sigma[i];
      if (initial_free_ >= 0) X(r, static_cast<Eigen::Index>(L_.rh.size())) = B.b[i] / L_.sigma[i];
      Y(r) = (L_.y[i] - Offset(i)) / L_.sigma[i];
    }
    const Eigen::VectorXd x = X.colPivHouseholderQr().solve(Y);
    std::vector<double> coef(x.data(), x.data() + x.size());
    if (initial_free_ >= 0) {  // the initial charge within its range
      const Free& f = frees_[initial_free_];
      double& q0 = coef[L_.rh.size()];
      if (q0 < f.lower || q0 > f.upper) {
        q0 = std::clamp(q0, f.lower, f.upper);
        for (std::size_t h = 0; h < L_.rh.size(); ++h) {  // Delta phi again with q0 held
          double num = 0.0, den = 0.0;
          for (std::size_t i = 0; i < L_.n(); ++i) {
            if (!active[i] || static_cast<std::size_t>(L_.h[i]) != h) continue;
            const double w = 1.0 / (L_.sigma[i] * L_.sigma[i]);
            num += w * B.a[i] * (L_.y[i] - Offset(i) - q0 * B.b[i]);
            den += w * B.a[i] * B.a[i];
          }
          coef[h] = den > 0.0 ? num / den : 0.0;
        }
      }
    }
    return coef;
  }

  // Weighted residuals at u over the active readings (0 elsewhere), with
  // the linear coefficients projected out; coef receives them.
  std::vector<double> Residuals(std::span<const double> u, const std::vector<char>& active,
                                std::vector<double>* coef = nullptr) const {
    return ResidualsOf(Evaluate(u), active, coef);
  }
  std::vector<double> ResidualsOf(const Basis& B, const std::vector<char>& active,
                                  std::vector<double>* coef = nullptr) const {
    std::vector<double> c = linear_ ? SolveLinear(B, active) : std::vector<double>{};
    const std::vector<double> p = Predict(B, c);
    std::vector<double> r(L_.n(), 0.0);
    for (std::size_t i = 0; i < L_.n(); ++i)
      if (active[i]) r[i] = (p[i] - L_.y[i]) / L_.sigma[i];
    if (coef) *coef = std::move(c);
    return r;
  }

 private:
  const Layout& L_;
  const ReducedChargingModel& model_;
  std::vector<std::string> keywords_;
  std::vector<const dem::MechanismSpec*> specs_;
  std::vector<Free> frees_;
  std::vector<Slot> slots_;
  std::vector<double> offset_;
  bool linear_ = true;
  int initial_free_ = -1;
  std::size_t linear_size_ = 0;
  // Replayed series at the condition's table times, by (condition, the
  // mechanisms' values, Delta phi): a point of the search met again (a
  // humidity whose parameters did not move, shared parameters at every
  // humidity) costs nothing.
  mutable std::map<std::vector<double>, std::vector<double>> cache_;
  mutable std::mutex mutex_;
};

Candidate::Basis Candidate::Evaluate(std::span<const double> u) const {
  return EvaluateMany({std::vector<double>(u.begin(), u.end())}).front();
}

std::vector<Candidate::Basis> Candidate::EvaluateMany(const std::vector<std::vector<double>>& points) const {
  // The replays needed: per point, humidity and condition, the mechanisms'
  // values and the Delta phi list (linear: 1, and 0 with the initial
  // charge); those of one condition and the same values share one replay
  // (several Delta phi side by side).
  struct Need {
    std::size_t c = 0;
    std::vector<std::vector<double>> values;
    std::vector<double> phis;
    std::vector<std::vector<double>> keys;
  };
  const std::size_t H = L_.rh.size(), C = L_.conditions.size(), P = points.size();
  const bool initial = initial_free_ >= 0 && linear_;
  using Keys = std::vector<std::vector<std::vector<double>>>;
  std::vector<Keys> key(P, Keys(H, std::vector<std::vector<double>>(C))), key0 = key;
  std::map<std::vector<double>, Need> needs;  // by (c, flattened values)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (cache_.size() > 20000) cache_.clear();
    for (std::size_t q = 0; q < P; ++q)
      for (std::size_t h = 0; h < H; ++h) {
        const auto values = ValuesAt(points[q], h);
        std::vector<double> flat;
        for (const auto& v : values) flat.insert(flat.end(), v.begin(), v.end());
        const std::vector<double> phis = linear_ ? (initial ? std::vector<double>{1.0, 0.0} : std::vector<double>{1.0})
                                                 : std::vector<double>{DeltaPhiSlot(points[q], h)};
        for (std::size_t c = 0; c < C; ++c) {
          std::vector<double> group = {static_cast<double>(c)};
          group.insert(group.end(), flat.begin(), flat.end());
          for (std::size_t k = 0; k < phis.size(); ++k) {
            std::vector<double> full = group;
            full.push_back(phis[k]);
            (k == 0 ? key : key0)[q][h][c] = full;
            if (cache_.count(full)) continue;
            Need& need = needs[group];
            if (need.keys.empty()) {
              need.c = c;
              need.values = values;
            }
            if (std::find(need.keys.begin(), need.keys.end(), full) == need.keys.end()) {
              need.keys.push_back(full);
              need.phis.push_back(phis[k]);
            }
          }
        }
      }
  }
  std::vector<const Need*> list;
  for (const auto& [g, need] : needs) list.push_back(&need);
  std::vector<std::vector<std::vector<double>>> results(list.size());
#pragma omp parallel for schedule(dynamic)
  for (std::size_t k = 0; k < list.size(); ++k) {
    const Need& need = *list[k];
    dem::ChargeSubModels models;
    for (std::size_t m = 0; m < specs_.size(); ++m) models.push_back(specs_[m]->make(need.values[m]));
    const dem::ChargeMechanisms mechanisms(std::move(models));
    const auto series = model_.SeriesAt(L_.conditions[need.c], need.phis, mechanisms);
    for (const auto& one : series) {
      const ChargingResponse r = one.AsResponse();
      std::vector<double> at;
      for (const double t : L_.times[need.c]) at.push_back(r.At(t));
      results[k].push_back(std::move(at));
    }
  }
  std::vector<Basis> out(P);
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t k = 0; k < list.size(); ++k)
    for (std::size_t j = 0; j < list[k]->keys.size(); ++j) cache_[list[k]->keys[j]] = std::move(results[k][j]);
  for (std::size_t q = 0; q < P; ++q) {
    Basis& B = out[q];
    B.a.resize(L_.n());
    B.b.assign(L_.n(), 0.0);
    for (std::size_t i = 0; i < L_.n(); ++i) {
      const auto h = static_cast<std::size_t>(L_.h[i]), c = static_cast<std::size_t>(L_.c[i]);
      const auto t = static_cast<std::size_t>(L_.t[i]);
      const double s1 = cache_.at(key[q][h][c])[t];
      if (initial) {
        const double s0 = cache_.at(key0[q][h][c])[t];
        B.a[i] = s1 - s0;
        B.b[i] = s0;
      } else {
        B.a[i] = s1;
      }
    }
  }
  return out;
}

// ----- Fitting a candidate -----------------------------------------------------------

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

double Chi2(const std::vector<double>& r) {
  double s = 0.0;
  for (const double x : r) s += x * x;
  return s;
}

// Ceres from u (bounded), the slot `held` kept where it is; returns the
// chi^2 reached.
double Polish(const Candidate& candidate, std::vector<double>& u, const std::vector<char>& active, int iterations,
              int held = -1) {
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

// For a candidate not linear in Delta phi: chi^2 per humidity after scaling
// the predictions at u by the best factor per humidity (a quick stand-in
// for refitting Delta phi during the global search); scale receives the
// factors.
std::vector<double> ScaledChi2PerHumidity(const Candidate& candidate, const Layout& L, std::span<const double> u,
                                          const std::vector<char>& active, std::vector<double>* scale = nullptr) {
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

// The global stage: NLopt's DIRECT-L over the shared parameters, then a grid
// per humidity for each per-humidity parameter; for candidates not linear
// in Delta phi, Delta phi rescaled at the end. Returns the starts for Ceres.
std::vector<std::vector<double>> GlobalStarts(const Candidate& candidate, const Layout& L,
                                              const std::vector<double>& baseline_delta_phi,
                                              const std::vector<char>& active) {
  std::vector<double> u = candidate.Start(baseline_delta_phi);
  const std::vector<double> defaults = u;
  const auto& slots = candidate.slots();
  std::vector<std::size_t> shared;
  for (std::size_t s = 0; s < slots.size(); ++s)
    if (slots[s].free >= 0 && slots[s].h < 0) shared.push_back(s);
  if (!shared.empty()) {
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

struct Solution {
  std::vector<double> u, coef;
  double chi2 = 0.0;
};

// A start from earlier fits: each mechanism's parameters from the fit that
// holds it (a pair's from its mechanisms alone), Delta phi from `phi_from`.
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
                      const std::vector<char>& active, std::vector<std::vector<double>> starts = {}) {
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

bool AtBound(const Candidate& c, std::size_t s, double u) {
  const double span = c.Upper(s) - c.Lower(s);
  return u <= c.Lower(s) + 1e-6 * span || u >= c.Upper(s) - 1e-6 * span;
}

// The scores and standard errors of a fitted candidate; `columns` replaces
// the Jacobian's column of a slot by another (the coupled DEM's, weighted).
CandidateFit Describe(const Candidate& candidate, const Layout& L, const Solution& sol,
                      const std::map<std::size_t, Eigen::VectorXd>& columns_of = {}) {
  CandidateFit fit;
  fit.mechanisms = candidate.keywords();
  fit.name = fit.mechanisms.empty() ? "baseline" : "";
  for (const auto& k : fit.mechanisms) fit.name += (fit.name.empty() ? "" : "+") + k;
  fit.rh_percent = L.rh;
  const auto B = candidate.Evaluate(sol.u);
  fit.predicted_uC_per_kg = candidate.Predict(B, sol.coef);
  fit.readings = static_cast<int>(L.n());
  for (std::size_t i = 0; i < L.n(); ++i) {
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
      col(static_cast<Eigen::Index>(i)) = (p[i] - fit.predicted_uC_per_kg[i]) / step / L.sigma[i];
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
    const double chi2_min = Sum(ScaledChi2PerHumidity(candidate, L, sol.u, std::vector<char>(L.n(), 1)));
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
          if (Sum(ScaledChi2PerHumidity(candidate, L, v, std::vector<char>(L.n(), 1))) > chi2_min + 1.0) reach[side] = k;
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
      J(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(free_slots.size() + j)) = d / L.sigma[i];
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
  if (candidate.initial_free() >= 0 && candidate.linear()) {
    const std::size_t col = free_slots.size() + L.rh.size();
    const Free& f = candidate.frees()[candidate.initial_free()];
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
  const double q0 = candidate.initial_free() >= 0 && candidate.linear() ? sol.coef[L.rh.size()] : 1.0;
  for (std::size_t h = 0; h < L.rh.size(); ++h) fit.values.push_back(candidate.ValuesAt(sol.u, h, q0));
  const auto n = static_cast<double>(fit.readings);
  const auto k = static_cast<double>(fit.fitted);
  fit.aicc = fit.chi2 + 2.0 * k + (n - k - 1.0 > 0.0 ? 2.0 * k * (k + 1.0) / (n - k - 1.0) : std::numeric_limits<double>::infinity());
  fit.bic = fit.chi2 + k * std::log(n);
  fit.p_value = ChiSquareSurvival(fit.chi2, n - k);
  return fit;
}

// The held-out-mass-loading error: the candidate fitted without each mass
// loading in turn (from the whole table's optimum) predicts it; the RMS of
// (prediction - reading) / sigma over every held-out reading.
double HeldOutError(const Candidate& candidate, const Layout& L, const Solution& sol) {
  std::vector<double> masses = L.mass;
  std::sort(masses.begin(), masses.end());
  masses.erase(std::unique(masses.begin(), masses.end()), masses.end());
  if (masses.size() < 2) return kNan;
  double sum2 = 0.0;
  std::size_t count = 0;
  for (const double m : masses) {
    std::vector<char> active(L.n());
    for (std::size_t i = 0; i < L.n(); ++i) active[i] = L.mass[i] != m;
    std::vector<double> u = sol.u, coef;
    Polish(candidate, u, active, 15);
    candidate.Residuals(u, active, &coef);
    const std::vector<double> p = candidate.Predict(candidate.Evaluate(u), coef);
    for (std::size_t i = 0; i < L.n(); ++i) {
      if (active[i]) continue;
      const double d = (p[i] - L.y[i]) / L.sigma[i];
      sum2 += d * d;
      ++count;
    }
  }
  return std::sqrt(sum2 / static_cast<double>(count));
}

// The two-standard-error ranges of a fitted candidate's mechanism
// parameters from the profile of chi^2: each parameter resolved by the
// Jacobian is moved away from its optimum in steps of its standard error,
// every other quantity refitted at each step (from the step before), until
// chi^2 rises by 4; the crossing is interpolated in sqrt(Delta chi^2), which
// is linear where chi^2 is a parabola.
void ProfileRanges(const Candidate& candidate, const Solution& sol, std::size_t n, CandidateFit& fit) {
  const std::vector<char> all(n, 1);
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

// ----- What the residuals say ------------------------------------------------------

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
    double& m = largest[{L.h[i], L.c[i]}];
    m = std::max(m, std::abs(L.y[i]));
  }
  std::map<std::tuple<double, double, int>, ResidualCell> cells;
  const char* phases[] = {"start", "rise", "plateau"};
  for (std::size_t i = 0; i < L.n(); ++i) {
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
  // Rows in the order (RH, mass loading, time).
  std::vector<std::size_t> order(L.n());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return std::tuple(L.h[a], L.mass[a], L.time[a]) < std::tuple(L.h[b], L.mass[b], L.time[b]);
  });
  std::vector<double> z(L.n());
  for (std::size_t i = 0; i < L.n(); ++i) z[i] = (predicted[i] - L.y[i]) / L.sigma[i];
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
  const auto [rt, pt] = Correlation(L.time, z);
  out.push_back({"trend with time", rt, pt, "correlation of the standardized residuals with the vibration time"});
  const auto [rm, pm] = Correlation(L.mass, z);
  out.push_back({"trend with mass loading", rm, pm, "correlation of the standardized residuals with the mass loading"});
  std::vector<double> rh(L.n());
  for (std::size_t i = 0; i < L.n(); ++i) rh[i] = L.rh[static_cast<std::size_t>(L.h[i])];
  const auto [rr, pr] = Correlation(rh, z);
  out.push_back({"trend with humidity", rr, pr, "correlation of the standardized residuals with the relative humidity"});
  return out;
}

std::string RangeText(std::vector<double> v, const std::string& unit) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  if (v.size() == 1) return Num(v[0]) + unit;
  std::string s;
  for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + Num(v[k]);
  return s + unit;
}

std::string Percent(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), v >= 10.0 ? "%.0f" : "%.1f", v);
  return text;
}

// The mismatch in words, from the significant cells (|z| > 3) of the map.
std::string LocationText(const Layout& L, const std::vector<ResidualCell>& map) {
  std::vector<double> all_mass = L.mass;
  std::sort(all_mass.begin(), all_mass.end());
  all_mass.erase(std::unique(all_mass.begin(), all_mass.end()), all_mass.end());
  std::string out;
  std::vector<std::string> agree;
  const std::pair<const char*, const char*> phases[] = {
      {"start", "early"}, {"rise", "during the rise"}, {"plateau", "on the plateau"}};
  for (const auto& [phase, phrase] : phases) {
    bool any_cell = false, flagged = false;
    for (const int sign : {1, -1}) {
      std::vector<double> rh, mass, rel;
      for (const auto& c : map) {
        if (c.phase != phase) continue;
        any_cell = true;
        if (std::abs(c.z) > 3.0 && (c.mean_relative > 0) == (sign > 0)) {
          rh.push_back(c.rh_percent);
          mass.push_back(c.mass_loading_g);
          rel.push_back(100.0 * std::abs(c.mean_relative));
        }
      }
      if (rh.empty()) continue;
      flagged = true;
      std::sort(rel.begin(), rel.end());
      std::vector<double> m = mass;
      std::sort(m.begin(), m.end());
      m.erase(std::unique(m.begin(), m.end()), m.end());
      out += std::string(out.empty() ? "" : "; ") + phrase + " at RH " + RangeText(rh, " %") + ", the model's |q/m| is " +
             (sign > 0 ? "above" : "below") + " the readings by " +
             (std::round(rel.front()) == std::round(rel.back()) ? Percent(rel.back())
                                                                 : Percent(rel.front()) + "-" + Percent(rel.back())) +
             " % of the series' largest reading" +
             (m.size() == all_mass.size() && all_mass.size() > 1 ? " at every mass loading"
                                                                 : " at mass loading " + RangeText(m, " g"));
    }
    if (any_cell && !flagged) agree.push_back(phase);
  }
  if (out.empty()) return "";
  if (!agree.empty()) {
    out += "; the ";
    for (std::size_t k = 0; k < agree.size(); ++k) out += (k ? (k + 1 == agree.size() ? " and " : ", ") : "") + agree[k];
    out += " readings agree";
  }
  out[0] = static_cast<char>(std::toupper(out[0]));
  return out + ".";
}

// What each mechanism does to q/m(t), in a sentence: why a residual pattern points to it.
std::string Signature(const std::string& keyword) {
  static const std::map<std::string, std::string> text = {
      {"leakage",
       "charge leaks off the particles in proportion to their charge (surface conduction of adsorbed water), so |q/m| "
       "levels off below the baseline's plateau by a fraction that changes little with mass loading, and faster where "
       "the air is wetter"},
      {"wall_relaxation",
       "the glass loses its charge to the mount, which weakens the counter-field that slows the charging: the late "
       "|q/m| grows above the baseline's plateau"},
      {"breakdown",
       "the gas breaks down at the surface of a strongly charged sphere, which caps its charge: the strongest charging "
       "(dry air, small beds) is flattened most"},
      {"initial_charge",
       "the particles carried charge from handling when the vibration started: the readings differ from the baseline "
       "most at the start, and the difference fades as the contacts charge them"},
      {"wall_adhesion",
       "spheres held on the glass by their image force are not collected by the Faraday cup, so the collected |q/m| "
       "falls below the bed's, most where many spheres touch the wall"},
      {"new_area_only",
       "a contact charges only on area beyond the largest it had, so repeated loading of the same contact adds "
       "nothing: the charging slows where contacts breathe"},
      {"rough_contact",
       "the charging area grows with the overlap faster than Hertz's (area in proportion to load), so hard impacts "
       "charge more than soft ones: q/m scales differently between mass loadings"},
      {"wall_contamination",
       "polymer transferred to the glass lowers the wall's effective Delta phi as it is struck, so the charging slows "
       "with the impacts: the plateau falls below the baseline, more in beds that strike the wall more often"}};
  const auto it = text.find(keyword);
  return it == text.end() ? keyword : it->second;
}

std::string ParameterText(const CandidateFit& fit) {
  std::string s;
  for (const auto& p : fit.parameters) {
    s += (s.empty() ? "" : "; ") + p.mechanism + "." + p.name;
    if (!std::isnan(p.rh_percent)) s += " at RH " + Num(p.rh_percent) + " %";
    s += " = " + Num(p.value, 4);
    if (p.at_bound) {
      s += " (at the bound of [" + Num(p.lower) + ", " + Num(p.upper) + "]: not resolved)";
    } else if (p.no_effect) {
      s += " (no effect on the readings there: not resolved)";
    } else if (std::isfinite(p.standard_error)) {
      s += " +- " + Num(p.standard_error, 2) + (p.from_profile ? " (from the chi^2 profile)" : "");
      if (std::isfinite(p.range_2se_lower))
        s += " (2-SE profile range " + Num(p.range_2se_lower) + (p.range_open_lower ? " (the bound)" : "") + " to " +
             Num(p.range_2se_upper) + (p.range_open_upper ? " (the bound)" : "") + ")";
    }
  }
  return s.empty() ? "no parameters" : s;
}

std::string DeltaPhiText(const CandidateFit& fit) {
  std::string s;
  for (std::size_t h = 0; h < fit.rh_percent.size(); ++h)
    s += (h ? ", " : "") + Num(fit.delta_phi_eV[h], 4) + (std::isfinite(fit.delta_phi_se_eV[h]) ? " +- " + Num(fit.delta_phi_se_eV[h], 2) : "");
  return s + " eV at RH " + RangeText(fit.rh_percent, " %");
}

// Sets OpenMP's thread count for a diagnosis and restores it on the way
// out (also when a fit throws).
class ThreadCount {
 public:
  explicit ThreadCount(int threads) : saved_(omp_get_max_threads()), set_(threads > 0) {
    if (set_) omp_set_num_threads(threads);
  }
  ~ThreadCount() {
    if (set_) omp_set_num_threads(saved_);
  }
  ThreadCount(const ThreadCount&) = delete;
  ThreadCount& operator=(const ThreadCount&) = delete;

 private:
  int saved_;
  bool set_;
};

}  // namespace

void CheckMechanismKeywords(const std::vector<std::string>& keywords, const std::string& what) {
  for (const std::string& k : keywords)
    if (!dem::FindMechanism(k)) {
      std::string known;
      for (const auto& spec : dem::MechanismRegistry()) known += (known.empty() ? "" : ", ") + spec.keyword;
      throw ConfigError(what + ": no mechanism '" + k + "'; the library has " + known);
    }
}

std::string DescribeParameters(const CandidateFit& fit) { return ParameterText(fit); }
std::string DescribeDeltaPhi(const CandidateFit& fit) { return DeltaPhiText(fit); }

namespace {
// The table's layout, with a correction of one value per reading checked against it.
Layout LayoutWithCorrection(const ExperimentTable& table, const std::vector<double>& correction_uC_per_kg) {
  Layout L = MakeLayout(table);
  if (correction_uC_per_kg.size() != L.n())
    throw InputError("diagnosis: a correction needs one value per reading (" + std::to_string(L.n()) + "), got " +
                     std::to_string(correction_uC_per_kg.size()));
  return L;
}
}  // namespace

CandidateFit RefitWithCorrection(const ExperimentTable& table, const ReducedChargingModel& model,
                                 const CandidateFit& fit, const CandidateFit& baseline,
                                 const std::vector<double>& correction_uC_per_kg, const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  const Layout L = LayoutWithCorrection(table, correction_uC_per_kg);
  const std::vector<char> all(L.n(), 1);
  Candidate c(L, model, fit.mechanisms);
  c.SetOffset(correction_uC_per_kg);
  const Solution sol = FitCandidate(c, L, baseline.delta_phi_eV, all, {StartFromSingles(c, {&fit}, fit)});
  CandidateFit out = Describe(c, L, sol);
  if (options.held_out) out.held_out_rms_sigma = HeldOutError(c, L, sol);
  ProfileRanges(c, sol, L.n(), out);
  const double dchi2 = baseline.chi2 - out.chi2;
  out.lrt_p_value = dchi2 > 0.0 ? ChiSquareSurvival(dchi2, std::max(1.0, static_cast<double>(out.fitted - baseline.fitted))) : 1.0;
  return out;
}

void ErrorsFromDemSensitivities(const ExperimentTable& table, const ReducedChargingModel& model,
                                const std::vector<double>& correction_uC_per_kg,
                                const std::vector<DemSensitivity>& sensitivities, CandidateFit& fit,
                                const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  const Layout L = LayoutWithCorrection(table, correction_uC_per_kg);
  Candidate c(L, model, fit.mechanisms);
  c.SetOffset(correction_uC_per_kg);
  Solution sol;
  sol.u = StartFromSingles(c, {&fit}, fit);
  sol.chi2 = Chi2(c.Residuals(sol.u, std::vector<char>(L.n(), 1), &sol.coef));
  // The slot of each parameter: fit.parameters follows the mechanism slots.
  std::vector<std::size_t> slot_of;
  for (std::size_t s = 0; s < c.slots().size(); ++s)
    if (c.slots()[s].free >= 0) slot_of.push_back(s);
  std::map<std::size_t, Eigen::VectorXd> columns;
  for (const DemSensitivity& d : sensitivities) {
    if (d.parameter < fit.parameters.size() && fit.parameters[d.parameter].closed_form) continue;  // its column is exact
    if (d.parameter >= slot_of.size() || d.shifted_uC_per_kg.size() != L.n() || d.at_fit_uC_per_kg.size() != L.n() ||
        !(std::abs(d.step) > 0.0))
      throw InputError("diagnosis: a DEM sensitivity needs a fitted parameter, a step and one value per reading");
    Eigen::VectorXd col(static_cast<Eigen::Index>(L.n()));
    for (std::size_t i = 0; i < L.n(); ++i)
      col(static_cast<Eigen::Index>(i)) = (d.shifted_uC_per_kg[i] - d.at_fit_uC_per_kg[i]) / d.step / L.sigma[i];
    columns[slot_of[d.parameter]] = col;
  }
  CandidateFit out = Describe(c, L, sol, columns);
  for (std::size_t k = 0; k < fit.parameters.size() && k < out.parameters.size(); ++k) {
    const FittedParameter& old = fit.parameters[k];
    FittedParameter& now = out.parameters[k];
    now.range_2se_lower = old.range_2se_lower;
    now.range_2se_upper = old.range_2se_upper;
    now.range_open_lower = old.range_open_lower;
    now.range_open_upper = old.range_open_upper;
    if (!std::isfinite(old.standard_error) || !std::isfinite(now.standard_error) || !std::isfinite(old.range_2se_lower))
      continue;
    // The profile's half-widths scaled by the ratio of errors, in the fit's coordinate.
    const double r = now.standard_error / old.standard_error;
    auto to_u = [&](double v) { return now.log_scale ? std::log10(v) : v; };
    auto from_u = [&](double u) { return now.log_scale ? std::pow(10.0, u) : u; };
    const double centre = to_u(now.value);
    if (!old.range_open_lower) now.range_2se_lower = from_u(centre - r * (centre - to_u(old.range_2se_lower)));
    if (!old.range_open_upper) now.range_2se_upper = from_u(centre + r * (to_u(old.range_2se_upper) - centre));
  }
  out.held_out_rms_sigma = fit.held_out_rms_sigma;
  out.lrt_p_value = fit.lrt_p_value;
  out.errors_from_dem = true;
  fit = std::move(out);
}

const char* VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kNoMissingPhysics: return "no missing physics detected";
    case Verdict::kExplained: return "explained";
    case Verdict::kNotExplained: return "mismatch located, not explained by the library";
  }
  return "";
}

std::vector<dem::MechanismSetting> CandidateFit::SettingsAt(std::size_t humidity) const {
  std::vector<dem::MechanismSetting> out;
  for (std::size_t m = 0; m < mechanisms.size(); ++m) {
    dem::MechanismSetting s;
    s.keyword = mechanisms[m];
    for (const double v : values.at(humidity).at(m)) s.parameters.push_back(dem::HumidityDependent::Constant(v));
    out.push_back(std::move(s));
  }
  return out;
}

DiagnosisReport Diagnose(const ExperimentTable& table, const ReducedChargingModel& model, const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  CheckMechanismKeywords(options.mechanisms, "diagnosis: mechanisms");
  const Layout L = MakeLayout(table);
  for (const auto& c : L.conditions)
    if (!model.records().count(c)) throw InputError("diagnosis: the reduced model has no record of the bed of " + c.Describe());
  const std::vector<char> all(L.n(), 1);
  DiagnosisReport report;

  // The candidates: every mechanism of the registry alone, then the best paired with each other.
  std::vector<std::vector<std::string>> singles;
  for (const auto& spec : dem::MechanismRegistry())
    if (options.mechanisms.empty() ||
        std::find(options.mechanisms.begin(), options.mechanisms.end(), spec.keyword) != options.mechanisms.end())
      singles.push_back({spec.keyword});
  const int total = 1 + static_cast<int>(singles.size()) + (options.pairs ? static_cast<int>(singles.size()) - 1 : 0);
  int done = 0;
  auto tick = [&](const std::string& what) {
    ++done;
    if (options.progress) options.progress(done, total, what);
  };

  const Candidate base(L, model, {});
  const Solution base_sol = FitCandidate(base, L, {}, all);
  report.baseline = Describe(base, L, base_sol);
  if (options.held_out) report.baseline.held_out_rms_sigma = HeldOutError(base, L, base_sol);
  tick("baseline");
  const std::vector<double>& phi0 = report.baseline.delta_phi_eV;

  // Pairs start from the fits of their two mechanisms alone.
  auto fit_one = [&](const std::vector<std::string>& keywords) {
    const Candidate c(L, model, keywords);
    std::vector<std::vector<double>> starts;
    if (keywords.size() > 1) {
      std::vector<const CandidateFit*> parts;
      for (const auto& k : keywords)
        for (const auto& single : report.candidates)
          if (single.mechanisms.size() == 1 && single.mechanisms[0] == k) parts.push_back(&single);
      for (const CandidateFit* p : parts) starts.push_back(StartFromSingles(c, parts, *p));
    }
    const Solution sol = FitCandidate(c, L, phi0, all, starts);
    CandidateFit fit = Describe(c, L, sol);
    if (options.held_out) fit.held_out_rms_sigma = HeldOutError(c, L, sol);
    const double dchi2 = report.baseline.chi2 - fit.chi2;
    const double dk = fit.fitted - report.baseline.fitted;
    fit.lrt_p_value = dchi2 > 0.0 ? ChiSquareSurvival(dchi2, std::max(1.0, dk)) : 1.0;
    tick(fit.name);
    return fit;
  };
  for (const auto& k : singles) report.candidates.push_back(fit_one(k));
  auto by_aicc = [](const CandidateFit& a, const CandidateFit& b) { return a.aicc < b.aicc; };
  std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);
  // Detection rests on the single mechanisms: the baseline's chi^2, and the
  // best likelihood-ratio test (Bonferroni over the singles tried).
  const double bonferroni = options.lrt_significance / static_cast<double>(std::max<std::size_t>(1, singles.size()));
  const bool baseline_fails = report.baseline.p_value < options.significance;
  const bool lrt_detects = !report.candidates.empty() && report.candidates.front().lrt_p_value < bonferroni &&
                           report.candidates.front().aicc < report.baseline.aicc;
  const bool detected = baseline_fails || lrt_detects;
  // Pairs only where a single mechanism leaves a misfit: when one already
  // fits within the uncertainties, a second could only fit the noise.
  report.pairs_tried = options.pairs && detected && !report.candidates.empty() &&
                       report.candidates.front().p_value < options.pairs_below_p_value;
  if (!report.pairs_tried) {
    done = total;
    if (options.progress) options.progress(done, total, "");
  }
  if (report.pairs_tried) {
    // The best single mechanism with each of the others (forward selection:
    // a second mechanism need not help alone, as a leakage hidden behind an
    // initial charge); two area laws replace the same area and are not paired.
    auto area = [](const std::string& k) { return k == "new_area_only" || k == "rough_contact"; };
    const std::string first = report.candidates.front().mechanisms[0];
    std::vector<std::string> others;
    for (std::size_t k = 1; k < report.candidates.size(); ++k) others.push_back(report.candidates[k].mechanisms[0]);
    for (const std::string& other : others) {
      if (area(first) && area(other)) {
        tick("(two area laws: not paired)");
        continue;
      }
      report.candidates.push_back(fit_one({first, other}));
    }
    std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);
  }

  // What the baseline's residuals say.
  report.residual_map = ResidualMap(L, report.baseline.predicted_uC_per_kg);
  report.structure = StructureTests(L, report.baseline.predicted_uC_per_kg);
  report.location = LocationText(L, report.residual_map);

  // Which mechanisms this table could not have revealed: each at a typical
  // setting (the registry's defaults; an initial charge of a tenth of the
  // largest reading, of its sign), Delta phi refitted, against the baseline.
  double largest = 0.0;
  for (const double y : L.y)
    if (std::abs(y) > std::abs(largest)) largest = y;
  for (const auto& spec : dem::MechanismRegistry()) {
    const Candidate c(L, model, {spec.keyword});
    std::vector<double> u = c.Start(phi0);
    double q0 = 0.1 * largest;
    for (std::size_t s = 0; s < c.slots().size(); ++s) {
      const auto& slot = c.slots()[s];
      if (slot.free >= 0 && spec.parameters[c.frees()[slot.free].index].name == "q_per_m_uC_per_kg") u[s] = q0;
    }
    // The probe's q/m against the baseline's, Delta phi refitted to the baseline's predictions.
    const auto B = c.Evaluate(u);
    std::vector<double> p;
    if (c.linear()) {
      std::vector<double> coef(c.linear_size());
      for (std::size_t h = 0; h < L.rh.size(); ++h) {
        double num = 0.0, den = 0.0;
        for (std::size_t i = 0; i < L.n(); ++i) {
          if (static_cast<std::size_t>(L.h[i]) != h) continue;
          const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
          const double extra = c.initial_free() >= 0 ? q0 * B.b[i] : 0.0;
          num += w * B.a[i] * (report.baseline.predicted_uC_per_kg[i] - extra);
          den += w * B.a[i] * B.a[i];
        }
        coef[h] = den > 0.0 ? num / den : 0.0;
      }
      if (c.initial_free() >= 0) coef[L.rh.size()] = q0;
      p = c.Predict(B, coef);
    } else {
      std::vector<double> num(L.rh.size(), 0.0), den(L.rh.size(), 0.0);
      for (std::size_t i = 0; i < L.n(); ++i) {
        const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
        num[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * report.baseline.predicted_uC_per_kg[i];
        den[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * B.a[i];
      }
      p = B.a;
      for (std::size_t i = 0; i < L.n(); ++i) {
        const auto h = static_cast<std::size_t>(L.h[i]);
        p[i] *= den[h] > 0.0 ? num[h] / den[h] : 1.0;
      }
    }
    double effect = 0.0;
    for (std::size_t i = 0; i < L.n(); ++i) {
      const double d = (p[i] - report.baseline.predicted_uC_per_kg[i]) / L.sigma[i];
      effect += d * d;
    }
    if (effect < 9.0) {
      std::string setting;
      for (std::size_t s = 0; s < c.slots().size(); ++s) {
        const auto& slot = c.slots()[s];
        if (slot.free < 0 || (slot.h > 0)) continue;
        const Free& f = c.frees()[slot.free];
        setting += (setting.empty() ? "" : ", ") + spec.parameters[f.index].name + " " +
                   Num(f.log_scale ? std::pow(10.0, u[s]) : u[s]);
      }
      report.undetectable.push_back(spec.keyword);
      report.undetectable_reason.push_back("at " + (setting.empty() ? std::string("its only setting") : setting) +
                                           " it moves the readings by chi^2 " + Num(effect, 2) +
                                           " after Delta phi is refitted (below 9, a 3-sigma change)");
    }
  }

  // The verdict.
  const CandidateFit& b = report.baseline;
  if (!detected) {
    report.verdict = Verdict::kNoMissingPhysics;
    report.headline = "No missing physics detected: the baseline fits within the uncertainties (chi^2/dof " +
                      Num(b.reduced_chi2()) + ", p = " + Num(b.p_value, 2) + ")";
    report.reasoning = "No mechanism improves the fit beyond chance (best: " +
                       (report.candidates.empty() ? std::string("none")
                                                  : report.candidates.front().name + ", likelihood-ratio p = " +
                                                        Num(report.candidates.front().lrt_p_value, 2)) +
                       ", against " + Num(bonferroni, 2) + " after " + std::to_string(singles.size()) +
                       " mechanisms).";
  } else {
    // Among the candidates within the AICc margin of the best, the one with
    // the fewest mechanisms (parsimony), then the lowest AICc.
    const double best_aicc = report.candidates.front().aicc;
    int chosen = 0;
    for (std::size_t k = 0; k < report.candidates.size(); ++k) {
      const auto& c = report.candidates[k];
      if (c.aicc - best_aicc >= options.ambiguity_aicc) break;
      if (c.mechanisms.size() < report.candidates[static_cast<std::size_t>(chosen)].mechanisms.size())
        chosen = static_cast<int>(k);
    }
    const CandidateFit& c = report.candidates[static_cast<std::size_t>(chosen)];
    const bool acceptable = c.p_value >= options.acceptable_p_value && c.aicc < b.aicc;
    if (acceptable) {
      report.verdict = Verdict::kExplained;
      report.chosen = chosen;
      {  // the chosen model's profile ranges, from its candidate rebuilt at the fitted values
        CandidateFit& fit = report.candidates[static_cast<std::size_t>(chosen)];
        const Candidate cand(L, model, fit.mechanisms);
        Solution sol;
        sol.u = StartFromSingles(cand, {&fit}, fit);
        sol.chi2 = Chi2(cand.Residuals(sol.u, all, &sol.coef));
        ProfileRanges(cand, sol, L.n(), fit);
      }
      for (std::size_t k = 0; k < report.candidates.size(); ++k) {
        const auto& o = report.candidates[k];
        if (static_cast<int>(k) == chosen || o.aicc - c.aicc >= options.ambiguity_aicc) continue;
        // A pair that holds the chosen mechanism adds to it, it does not replace it.
        const bool holds_chosen = std::all_of(c.mechanisms.begin(), c.mechanisms.end(), [&](const std::string& k) {
          return std::find(o.mechanisms.begin(), o.mechanisms.end(), k) != o.mechanisms.end();
        });
        if (holds_chosen && o.mechanisms.size() > c.mechanisms.size()) continue;
        report.equally_good.push_back(static_cast<int>(k));
      }
      report.headline = "Missing physics: " + c.name + " (chi^2/dof " + Num(b.reduced_chi2()) + " -> " +
                        Num(c.reduced_chi2()) + ")";
      if (!report.equally_good.empty()) {
        const auto& o = report.candidates[static_cast<std::size_t>(report.equally_good.front())];
        report.headline += "; " + o.name + " explains it about as well (AICc " + Num(o.aicc - c.aicc, 2) + " higher)";
        // Where their predictions part most, in sigma.
        std::size_t at = 0;
        double most = -1.0;
        for (std::size_t i = 0; i < L.n(); ++i) {
          const double d = std::abs(c.predicted_uC_per_kg[i] - o.predicted_uC_per_kg[i]) / L.sigma[i];
          if (d > most) {
            most = d;
            at = i;
          }
        }
        const auto& times = L.times[static_cast<std::size_t>(L.c[at])];
        std::vector<double> masses = L.mass;
        std::sort(masses.begin(), masses.end());
        std::string where = "at RH " + Num(L.rh[static_cast<std::size_t>(L.h[at])]) + " %, " + Num(L.mass[at]) + " g, " +
                            Num(L.time[at]) + " s their predictions differ most (" + Num(most, 2) + " sigma)";
        std::string how = "repeated readings there";
        if (L.time[at] == times.back()) how += ", or longer vibration times, where they part further";
        if (L.mass[at] == masses.front() || L.mass[at] == masses.back())
          how += std::string(", or a mass loading beyond ") + Num(L.mass[at]) + " g";
        report.distinguishing_measurement = where + ": " + how + " would tell " + c.name + " and " + o.name + " apart";
      }
      std::string why;
      for (const auto& k : c.mechanisms) why += (why.empty() ? "" : " And ") + std::string(1, static_cast<char>(std::toupper(Signature(k)[0]))) + Signature(k).substr(1) + ".";
      report.reasoning = (report.location.empty() ? std::string() : report.location + " ") + why +
                         " Fitted: " + ParameterText(c) + ". Delta phi " + DeltaPhiText(c) + " (baseline: " +
                         DeltaPhiText(b) + "). chi^2/dof " + Num(b.reduced_chi2()) + " -> " + Num(c.reduced_chi2()) +
                         ", AICc " + Num(b.aicc - c.aicc, 3) + " lower than the baseline's" +
                         (report.candidates.size() > 1
                              ? ", " + Num((chosen == 0 ? report.candidates[1].aicc : report.candidates[0].aicc) - c.aicc, 3) +
                                    " to the " + (chosen == 0 ? "runner-up (" + report.candidates[1].name + ")"
                                                              : "best (" + report.candidates[0].name + ")")
                              : std::string()) +
                         ", likelihood-ratio p = " + Num(c.lrt_p_value, 2) + ", held-out error " +
                         Num(b.held_out_rms_sigma) + " -> " + Num(c.held_out_rms_sigma) + " sigma RMS.";
    } else {
      report.verdict = Verdict::kNotExplained;
      report.headline = "Mismatch located, not explained by the library: the best attempt, " + c.name +
                        ", leaves chi^2/dof " + Num(c.reduced_chi2()) + " (p = " + Num(c.p_value, 2) + ")";
      report.reasoning = (report.location.empty() ? std::string() : report.location + " ") +
                         "No mechanism of the library, alone or in the pairs tried, brings chi^2 within the "
                         "uncertainties (p >= " + Num(options.acceptable_p_value, 2) + "). Best attempt " + c.name + ": " +
                         ParameterText(c) + "; chi^2/dof " + Num(b.reduced_chi2()) + " -> " + Num(c.reduced_chi2()) + ".";
    }
  }

  // diagnosis.txt
  auto& t = report.lines;
  t.push_back("tribocal diagnose: " + table.source);
  t.push_back("");
  t.push_back(report.headline + ".");
  t.push_back("");
  t.push_back("Baseline: Delta phi " + DeltaPhiText(b) + "; chi^2 " + Num(b.chi2, 4) + " for " +
              std::to_string(b.readings - b.fitted) + " degrees of freedom (chi^2/dof " + Num(b.reduced_chi2()) +
              ", p = " + Num(b.p_value, 2) + "); held-out-mass error " + Num(b.held_out_rms_sigma) + " sigma RMS.");
  t.push_back("Residual structure (baseline):");
  for (const auto& s : report.structure)
    t.push_back("  " + s.name + ": statistic " + Num(s.statistic) + ", p = " + Num(s.p_value, 2));
  t.push_back(report.location.empty() ? "Location: no cell of RH x mass loading x phase departs beyond 3 sigma."
                                      : "Location: " + report.location);
  t.push_back("");
  t.push_back(report.reasoning);
  if (!report.distinguishing_measurement.empty()) t.push_back("To tell them apart: " + report.distinguishing_measurement + ".");
  t.push_back("");
  t.push_back("Candidates (by AICc): name, chi^2/dof, p, dAICc to the baseline, BIC, LRT p, held-out sigma RMS");
  for (const auto& c : report.candidates)
    t.push_back("  " + c.name + ": " + Num(c.reduced_chi2()) + ", " + Num(c.p_value, 2) + ", " + Num(c.aicc - b.aicc, 4) +
                ", " + Num(c.bic, 5) + ", " + Num(c.lrt_p_value, 2) + ", " + Num(c.held_out_rms_sigma));
  if (!report.pairs_tried && options.pairs)
    t.push_back(detected ? "  (pairs not tried: the best single mechanism fits within the uncertainties, p >= " +
                               Num(options.pairs_below_p_value, 2) + ")"
                         : "  (pairs not tried: no mismatch detected)");
  if (!report.undetectable.empty()) {
    t.push_back("");
    t.push_back("This table could not have revealed:");
    for (std::size_t k = 0; k < report.undetectable.size(); ++k)
      t.push_back("  " + report.undetectable[k] + ": " + report.undetectable_reason[k]);
  }
  return report;
}

}  // namespace tribo::calibration
