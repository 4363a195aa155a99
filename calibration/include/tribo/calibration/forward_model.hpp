// What the calibration asks of a forward model: the q/m it predicts at the
// condition of a measurement (mass loading, vibration, time) for a given
// work-function difference Delta phi (DESIGN.md sec. 3, "Forward models").
#pragma once

#include <map>
#include <span>
#include <string>
#include <tuple>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"

namespace tribo::calibration {

struct Prediction {
  double q_per_m_uC_per_kg = 0.0;
  double derivative_uC_per_kg_per_eV = 0.0;  // d(q/m)/d(Delta phi)
};

class ForwardModel {
 public:
  virtual ~ForwardModel() = default;
  virtual Prediction Predict(double work_function_difference_eV, const Measurement& condition) const = 0;
};

// The bed a measurement was taken in, without its humidity and time: the
// forward model runs one simulation per such condition.
struct BedCondition {
  double mass_loading_g = 0.0;
  double frequency_hz = 0.0;  // 0: the base config's
  double amplitude_mm = 0.0;  // 0: the base config's
  auto Key() const { return std::tuple(mass_loading_g, frequency_hz, amplitude_mm); }
  bool operator<(const BedCondition& o) const { return Key() < o.Key(); }
  static BedCondition Of(const Measurement& m) {
    return {m.mass_loading_g, m.frequency_hz.value_or(0.0), m.amplitude_mm.value_or(0.0)};
  }
  // "mass_loading_g 0.5[, frequency_hz 20][, amplitude_mm 1.5]", numbers round-trip.
  std::string Describe() const;
};

// q/m per eV of Delta phi against experiment time, for one bed condition.
struct ChargingResponse {
  std::vector<double> time_s;                    // ascending, starting at 0
  std::vector<double> q_per_m_uC_per_kg_per_eV;  // at those times
  // Whether At accepts t: within [first, last] time, the last with a
  // tolerance of 1e-9 of it (experiment times are products alpha n dt, and
  // a table's 0.45 s may be a rounding step beyond the sample meant for it).
  bool Covers(double t) const;
  // Linear interpolation (the last value within the tolerance beyond the
  // last time); throws tribo::InputError when t is not covered.
  double At(double t) const;
  // As one array for sending between MPI ranks: [n, times..., values...].
  std::vector<double> Packed() const;
  static ChargingResponse Unpacked(const double* packed);
};

// The baseline charging model moves charge in proportion to the driving
// field V_c/delta_c + E, and E is linear in the charges; with no initial
// charge and no electrostatic force on the mechanics, q/m(t) is therefore
// exactly Delta phi times q/m(t) at 1 eV. One simulated response per bed
// condition then predicts every Delta phi.
class LinearResponseModel : public ForwardModel {
 public:
  explicit LinearResponseModel(std::map<BedCondition, ChargingResponse> responses)
      : responses_(std::move(responses)) {}
  Prediction Predict(double work_function_difference_eV, const Measurement& condition) const override;
  const std::map<BedCondition, ChargingResponse>& responses() const { return responses_; }

 private:
  std::map<BedCondition, ChargingResponse> responses_;
};

}  // namespace tribo::calibration
