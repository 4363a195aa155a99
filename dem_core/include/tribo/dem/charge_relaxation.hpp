// Leakage and wall-charge relaxation (ChargeLeakage, WallChargeRelaxation;
// DESIGN.md 2.2, 2.6) between two times, exactly, with the charge they take.
//
// Every charge decays as exp(-rate dt_exp) over an interval of experiment
// time dt_exp = alpha dt_vib (every charge process runs on the accelerated
// clock), and what it loses goes to the ledger. The DEM (Simulation) and the
// reduced replay (calibration/reduced_kinetics) both advance this clock and
// apply Decay, so the two agree by construction.
#pragma once

#include <cmath>

#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::dem {

// The decay over one interval: the factors on the particles' and on the
// wall's charges, and whether each part decays at all.
struct ChargeDecay {
  bool particles_decay = false;
  double particle_factor = 1.0;  // exp(-rate_particles dt_exp), in (0, 1]
  bool wall_decays = false;
  double wall_factor = 1.0;      // exp(-rate_wall dt_exp), in (0, 1]
};

// q -> f q; returns the charge taken, q (1 - f), for the ledger.
inline double Decay(double& charge_C, double factor) {
  const double taken_C = charge_C * (1.0 - factor);
  charge_C *= factor;
  return taken_C;
}

// The clock of the continuous processes: the vibration time (simulated) up
// to which they have run. A value type; the owner checkpoints it.
class ChargeRelaxation {
 public:
  ChargeRelaxation() = default;
  // alpha and the decay rates (1 / tau, experiment time) of `mechanisms`.
  ChargeRelaxation(double acceleration, const ChargeMechanisms& mechanisms)
      : acceleration_(acceleration),
        particle_rate_per_s_(mechanisms.particle_decay_rate_per_s()),
        wall_rate_per_s_(mechanisms.wall_decay_rate_per_s()) {}

  // The decay from the time last reached to `vibration_time_s`, which is
  // then reached (an interval of no or negative length decays nothing).
  ChargeDecay AdvanceTo(double vibration_time_s) {
    const double dt_exp = acceleration_ * (vibration_time_s - relaxed_until_s_);
    relaxed_until_s_ = vibration_time_s;
    ChargeDecay decay;
    if (!(dt_exp > 0.0)) return decay;
    if (particle_rate_per_s_ > 0.0) {
      decay.particles_decay = true;
      decay.particle_factor = std::exp(-particle_rate_per_s_ * dt_exp);
    }
    if (wall_rate_per_s_ > 0.0) {
      decay.wall_decays = true;
      decay.wall_factor = std::exp(-wall_rate_per_s_ * dt_exp);
    }
    return decay;
  }
  // Back to vibration time 0 (the vibration clock restarts).
  void Restart() { relaxed_until_s_ = 0.0; }
  double relaxed_until_s() const { return relaxed_until_s_; }
  // For a checkpoint: visits the clock's state under `name`.
  template <class Visitor>
  void VisitState(Visitor& v, const char* name) {
    v(name, relaxed_until_s_);
  }

 private:
  double acceleration_ = 1.0;         // alpha
  double particle_rate_per_s_ = 0.0;  // ChargeLeakage's 1 / tau (0: none)
  double wall_rate_per_s_ = 0.0;      // WallChargeRelaxation's 1 / tau (0: none)
  double relaxed_until_s_ = 0.0;
};

}  // namespace tribo::dem
