// A candidate model of the diagnosis: the baseline plus some mechanisms of
// the registry, as coordinates of a search and replays of the reduced model.
#pragma once

#include <cstddef>
#include <exception>
#include <map>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration::detail {

// f(k) for k in [0, n) on the OpenMP threads (dynamic schedule) when
// `parallel`, else on the calling thread; no exception leaves the parallel
// region: the first thrown is rethrown once every k is done.
template <class F>
void ForEachOnThreads(std::size_t n, bool parallel, F&& f) {
  std::vector<std::exception_ptr> errors(n);
#pragma omp parallel for schedule(dynamic) if (parallel)
  for (std::size_t k = 0; k < n; ++k) {
    try {
      f(k);
    } catch (...) {
      errors[k] = std::current_exception();
    }
  }
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

// One fitted mechanism parameter of a candidate.
struct Free {
  int mechanism = 0, index = 0;
  bool per_rh = false, log_scale = false;
  // A linear_response parameter (the initial charge) in a candidate linear
  // in the charges: solved in closed form, no search coordinate.
  bool linear = false;
  double lower = 0.0, upper = 0.0;  // in the search's coordinate (log10 for log-scale ones)
};

// A coordinate of the nonlinear search: a free parameter (at one humidity or
// shared), or Delta phi at a humidity (for candidates not linear in it).
struct Slot {
  int free = -1;  // -1: Delta phi
  int h = -1;     // -1: shared by all humidities
};

// Whether the diagnosis may pair two mechanisms: not two of one exclusive
// group of the registry (two contact-area laws replace the same law).
bool CanBePaired(std::string_view keyword_a, std::string_view keyword_b);

// The candidate of some registry keywords on a table's layout. Linear when
// every mechanism is linear in Delta phi (MechanismSpec::linearity) and at
// most one linear_response parameter is fitted: Delta phi per humidity and
// that parameter are then solved in closed form (variable projection), the
// rest searched. Holds references to the layout and the model, which must
// outlive it. Throws tribo::InputError for an unknown keyword.
class Candidate {
 public:
  Candidate(const Layout& layout, const ReducedChargingModel& model, std::vector<std::string> keywords);

  // A correction added to every prediction (the coupled DEM's difference
  // from the reduced model at an earlier fit), held fixed in the fit.
  void SetOffset(std::vector<double> offset) { offset_ = std::move(offset); }
  double Offset(std::size_t i) const { return offset_.empty() ? 0.0 : offset_[i]; }

  const std::vector<std::string>& keywords() const { return keywords_; }
  bool linear() const { return linear_; }
  const std::vector<Slot>& slots() const { return slots_; }
  const std::vector<Free>& frees() const { return frees_; }
  std::size_t linear_size() const { return linear_size_; }
  // The free parameter solved in closed form with Delta phi (its
  // MechanismParameter::linear_response), -1 when none.
  int closed_form_free() const { return closed_form_free_; }
  const dem::MechanismSpec& spec(int m) const { return *specs_[static_cast<std::size_t>(m)]; }

  // The range searched of slot s, in the search's coordinate, and the step
  // of its forward differences at u.
  double Lower(std::size_t s) const { return slots_[s].free < 0 ? -20.0 : frees_[slots_[s].free].lower; }
  double Upper(std::size_t s) const { return slots_[s].free < 0 ? 20.0 : frees_[slots_[s].free].upper; }
  double Step(std::size_t s, double u) const;

  // The start: the registry's defaults (clamped into the range searched),
  // Delta phi the baseline's.
  std::vector<double> Start(const std::vector<double>& baseline_delta_phi) const;

  // The mechanisms' parameter values at humidity h, natural units; the
  // closed-form parameter is `closed_form_value` (1: the basis of its response).
  std::vector<std::vector<double>> ValuesAt(std::span<const double> u, std::size_t h,
                                            double closed_form_value = 1.0) const;

  // Delta phi's slot value at humidity h (a candidate not linear in it), NaN when none.
  double DeltaPhiSlot(std::span<const double> u, std::size_t h) const;

  // Per reading: for a linear candidate the response per eV (a) and per
  // unit of the closed-form parameter (b); else the prediction itself (in a).
  struct Basis {
    std::vector<double> a, b;
  };
  Basis Evaluate(std::span<const double> u) const;
  // The same at several points at once: the replays they need are shared
  // out over the threads together, and those of one condition and the same
  // mechanism values (points that differ in Delta phi only) share a pass.
  std::vector<Basis> EvaluateMany(const std::vector<std::vector<double>>& points) const;

  // Predictions at every reading from a basis and the linear coefficients.
  std::vector<double> Predict(const Basis& B, std::span<const double> coef) const;

  // The linear coefficients (Delta phi per humidity, the closed-form
  // parameter) that minimise chi^2 over the active readings, for this basis.
  std::vector<double> SolveLinear(const Basis& B, const std::vector<char>& active) const;

  // Weighted residuals at u over the active readings (0 elsewhere), with
  // the linear coefficients projected out; coef receives them.
  std::vector<double> Residuals(std::span<const double> u, const std::vector<char>& active,
                                std::vector<double>* coef = nullptr) const {
    return ResidualsOf(Evaluate(u), active, coef);
  }
  std::vector<double> ResidualsOf(const Basis& B, const std::vector<char>& active,
                                  std::vector<double>* coef = nullptr) const;

 private:
  const Layout& L_;
  const ReducedChargingModel& model_;
  std::vector<std::string> keywords_;
  std::vector<const dem::MechanismSpec*> specs_;
  std::vector<Free> frees_;
  std::vector<Slot> slots_;
  std::vector<double> offset_;
  bool linear_ = true;
  int closed_form_free_ = -1;
  std::size_t linear_size_ = 0;
  // Replayed series at the condition's table times, by (condition, the
  // mechanisms' values, Delta phi): a point of the search met again (a
  // humidity whose parameters did not move, shared parameters at every
  // humidity) costs nothing.
  mutable std::map<std::vector<double>, std::vector<double>> cache_;
  mutable std::mutex mutex_;
};

}  // namespace tribo::calibration::detail
