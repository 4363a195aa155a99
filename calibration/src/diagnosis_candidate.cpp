// A candidate model of the diagnosis (detail/diagnosis_candidate.hpp): its
// search coordinates from the registry, its replays and the linear solve.
#include "tribo/calibration/detail/diagnosis_candidate.hpp"

#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration::detail {

namespace {
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
}  // namespace

bool CanBePaired(std::string_view keyword_a, std::string_view keyword_b) {
  const dem::MechanismSpec* a = dem::FindMechanism(keyword_a);
  const dem::MechanismSpec* b = dem::FindMechanism(keyword_b);
  return !(a && b && !a->exclusive_group.empty() && a->exclusive_group == b->exclusive_group);
}

Candidate::Candidate(const Layout& layout, const ReducedChargingModel& model, std::vector<std::string> keywords)
    : L_(layout), model_(model), keywords_(std::move(keywords)) {
  int closed_form = 0;  // fitted linear_response parameters
  for (const std::string& k : keywords_) {
    const dem::MechanismSpec* spec = dem::FindMechanism(k);
    if (!spec) throw InputError("diagnosis: no mechanism '" + k + "'");
    specs_.push_back(spec);
    if (spec->linearity != dem::Linearity::kLinear) linear_ = false;
    for (const auto& par : spec->parameters) closed_form += par.fitted && par.linear_response ? 1 : 0;
  }
  if (closed_form > 1) linear_ = false;  // their responses cannot be told apart at Delta phi = 0
  for (std::size_t m = 0; m < specs_.size(); ++m) {
    for (std::size_t p = 0; p < specs_[m]->parameters.size(); ++p) {
      const dem::MechanismParameter& par = specs_[m]->parameters[p];
      if (!par.fitted) continue;
      Free f;
      f.mechanism = static_cast<int>(m);
      f.index = static_cast<int>(p);
      f.per_rh = par.humidity_dependent && L_.rh.size() > 1;
      f.log_scale = par.log_scale;
      const double lower = std::max(par.min_value, par.diagnosis_min_value);
      f.lower = par.log_scale ? std::log10(std::max(lower, 1e-300)) : lower;
      f.upper = par.log_scale ? std::log10(par.max_value) : par.max_value;
      if (par.linear_response && closed_form_free_ < 0) {
        f.linear = linear_;
        closed_form_free_ = static_cast<int>(frees_.size());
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
  linear_size_ = linear_ ? L_.rh.size() + (closed_form_free_ >= 0 ? 1 : 0) : 0;
}

double Candidate::Step(std::size_t s, double u) const {
  if (slots_[s].free < 0 || frees_[slots_[s].free].log_scale) return 1e-4 * std::max(1.0, std::abs(u));
  return 1e-4 * std::max(std::abs(u), (Upper(s) - Lower(s)) / 100.0);
}

std::vector<double> Candidate::Start(const std::vector<double>& baseline_delta_phi) const {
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

std::vector<std::vector<double>> Candidate::ValuesAt(std::span<const double> u, std::size_t h,
                                                     double closed_form_value) const {
  std::vector<std::vector<double>> v(specs_.size());
  for (std::size_t m = 0; m < specs_.size(); ++m)
    for (const auto& p : specs_[m]->parameters) v[m].push_back(p.default_value);
  for (std::size_t s = 0; s < slots_.size(); ++s) {
    const Slot& slot = slots_[s];
    if (slot.free < 0 || (slot.h >= 0 && static_cast<std::size_t>(slot.h) != h)) continue;
    const Free& f = frees_[slot.free];
    v[f.mechanism][f.index] = f.log_scale ? std::pow(10.0, u[s]) : u[s];
  }
  if (closed_form_free_ >= 0 && frees_[closed_form_free_].linear) {
    const Free& f = frees_[closed_form_free_];
    v[f.mechanism][f.index] = closed_form_value;
  }
  return v;
}

double Candidate::DeltaPhiSlot(std::span<const double> u, std::size_t h) const {
  for (std::size_t s = 0; s < slots_.size(); ++s)
    if (slots_[s].free < 0 && static_cast<std::size_t>(slots_[s].h) == h) return u[s];
  return kNan;
}

Candidate::Basis Candidate::Evaluate(std::span<const double> u) const {
  return EvaluateMany({std::vector<double>(u.begin(), u.end())}).front();
}

std::vector<Candidate::Basis> Candidate::EvaluateMany(const std::vector<std::vector<double>>& points) const {
  // The replays needed: per point, humidity and condition, the mechanisms'
  // values and the Delta phi list (linear: 1, and 0 with the closed-form
  // parameter); those of one condition and the same values share one replay
  // (several Delta phi side by side).
  struct Need {
    std::size_t c = 0;
    std::vector<std::vector<double>> values;
    std::vector<double> phis;
    std::vector<std::vector<double>> keys;
  };
  const std::size_t H = L_.rh.size(), C = L_.conditions.size(), P = points.size();
  const bool initial = closed_form_free_ >= 0 && linear_;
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
  // The needs of one condition replay side by side (SeriesAtMany), in chunks
  // of about 8 replays on one record, and in at least as many chunks as
  // there are threads when there are enough needs: the largest records first.
  std::vector<const Need*> list;
  std::vector<std::vector<std::size_t>> by_condition(C);
  for (const auto& [g, need] : needs) {
    by_condition[need.c].push_back(list.size());
    list.push_back(&need);
  }
  std::vector<std::vector<std::size_t>> chunks;
  {
    auto events = [&](std::size_t c) { return model_.records().at(L_.conditions[c]).front()->particle.size(); };
    std::vector<std::size_t> order(C);
    for (std::size_t c = 0; c < C; ++c) order[c] = c;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return events(a) > events(b); });
    // (Within a parallel region, as when the diagnosis fits candidates side
    // by side, the loop below runs on the calling thread alone.)
    const auto threads = static_cast<std::size_t>(omp_in_parallel() ? 1 : std::max(1, omp_get_max_threads()));
    for (const std::size_t c : order) {
      const std::vector<std::size_t>& mine = by_condition[c];
      if (mine.empty()) continue;
      // Replays on the charge record: a linear need's 0-eV one goes to the
      // relaxation record when the condition has one.
      const bool relaxation = model_.relaxation_records().count(L_.conditions[c]) > 0;
      std::size_t lanes = 0;
      for (const std::size_t k : mine) lanes += linear_ && relaxation ? 1 : list[k]->phis.size();
      const std::size_t count = std::min(mine.size(), std::max((lanes + 7) / 8, threads));
      for (std::size_t part = 0; part < count; ++part)
        chunks.emplace_back(mine.begin() + static_cast<std::ptrdiff_t>(part * mine.size() / count),
                            mine.begin() + static_cast<std::ptrdiff_t>((part + 1) * mine.size() / count));
    }
  }
  std::vector<std::vector<std::vector<double>>> results(list.size());
  ForEachOnThreads(chunks.size(), !omp_in_parallel(), [&](std::size_t chunk) {
    const std::vector<std::size_t>& members = chunks[chunk];
    const std::size_t c = list[members.front()]->c;
    std::vector<dem::ChargeMechanisms> mechanisms;
    mechanisms.reserve(members.size());
    std::vector<ReducedChargingModel::SeriesRequest> requests;
    for (const std::size_t k : members) {
      dem::ChargeSubModels models;
      for (std::size_t m = 0; m < specs_.size(); ++m) models.push_back(specs_[m]->make(list[k]->values[m]));
      mechanisms.emplace_back(std::move(models));
    }
    for (std::size_t j = 0; j < members.size(); ++j) requests.push_back({list[members[j]]->phis, &mechanisms[j]});
    const auto series = model_.SeriesAtMany(L_.conditions[c], requests);
    for (std::size_t j = 0; j < members.size(); ++j)
      for (const auto& one : series[j]) {
        const ChargingResponse r = one.AsResponse();
        std::vector<double> at;
        for (const double t : L_.times[c]) at.push_back(r.At(t));
        results[members[j]].push_back(std::move(at));
      }
  });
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

std::vector<double> Candidate::Predict(const Basis& B, std::span<const double> coef) const {
  std::vector<double> p(L_.n());
  for (std::size_t i = 0; i < L_.n(); ++i) {
    if (!linear_) {
      p[i] = B.a[i] + Offset(i);
      continue;
    }
    p[i] = coef[static_cast<std::size_t>(L_.h[i])] * B.a[i] + Offset(i);
    if (closed_form_free_ >= 0) p[i] += coef[L_.rh.size()] * B.b[i];
  }
  return p;
}

std::vector<double> Candidate::SolveLinear(const Basis& B, const std::vector<char>& active) const {
  const std::size_t m = linear_size_;
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(L_.n()), static_cast<Eigen::Index>(m));
  Eigen::VectorXd Y = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(L_.n()));
  for (std::size_t i = 0; i < L_.n(); ++i) {
    if (!active[i]) continue;
    const auto r = static_cast<Eigen::Index>(i);
    X(r, L_.h[i]) = B.a[i] / L_.sigma[i];
    if (closed_form_free_ >= 0) X(r, static_cast<Eigen::Index>(L_.rh.size())) = B.b[i] / L_.sigma[i];
    Y(r) = (L_.y[i] - Offset(i)) / L_.sigma[i];
  }
  const Eigen::VectorXd x = X.colPivHouseholderQr().solve(Y);
  std::vector<double> coef(x.data(), x.data() + x.size());
  if (closed_form_free_ >= 0) {  // the closed-form parameter within its range
    const Free& f = frees_[closed_form_free_];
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

std::vector<double> Candidate::ResidualsOf(const Basis& B, const std::vector<char>& active,
                                           std::vector<double>* coef) const {
  std::vector<double> c = linear_ ? SolveLinear(B, active) : std::vector<double>{};
  const std::vector<double> p = Predict(B, c);
  std::vector<double> r(L_.n(), 0.0);
  for (std::size_t i = 0; i < L_.n(); ++i)
    if (active[i]) r[i] = (p[i] - L_.y[i]) / L_.sigma[i];
  if (coef) *coef = std::move(c);
  return r;
}

}  // namespace tribo::calibration::detail
