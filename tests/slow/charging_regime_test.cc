// Charging in the default regime (label slow): the charge-transfer
// acceleration alpha does not change q/m at a given experiment time, and at
// fixed Delta phi and experiment time q/m is higher at lower mass loading
// (the paper's finding).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

constexpr double kRadius = 0.5e-3;
constexpr double kDensity = 950.0;

// Polyethylene-like spheres in a glass cylinder R = 8 mm, vibrated at 20 Hz,
// A = 1.5 mm (Gamma = 2.4), Delta phi = 0.5 eV, all other charging options
// at their defaults (field feedback from particles and wall charge on).
SimulationOptions Bed(double alpha) {
  SimulationOptions o;
  o.particle_material = {5.0e7, 0.4, kDensity};
  o.particle_particle = {0.8, 0.3};
  o.particle_wall = {0.8, 0.3};
  o.container = {0.008, 0.020};
  o.vibration = {1.5e-3, 20.0};
  o.charging.enabled = true;
  o.charging.work_function_difference_eV = 0.5;
  o.charging.acceleration = alpha;
  return o;
}

ParticleArrays Packing(const SimulationOptions& o, int count) {
  InsertionOptions in;
  in.count = count;
  in.radius_min_m = in.radius_max_m = kRadius;
  in.z_max_m = 0.015;
  in.seed = 20261213;
  return InsertRandomPacking(in, o.container, kDensity);
}

// q/m (uC/kg) at the given experiment times, after 0.05 s of settling.
std::vector<double> ChargePerMassAt(double alpha, int count, const std::vector<double>& experiment_times_s) {
  const SimulationOptions o = Bed(alpha);
  Simulation sim(o, Packing(o, count));
  const double dt = o.time_step_s;
  sim.Run(static_cast<std::int64_t>(std::llround(0.05 / dt)));
  sim.SetVibration(true);
  std::vector<double> q_per_m;
  for (const double t_exp : experiment_times_s) {
    const auto target = static_cast<std::int64_t>(std::llround(t_exp / alpha / dt));
    const std::int64_t done = sim.step_count() - static_cast<std::int64_t>(std::llround(0.05 / dt));
    sim.Run(target - done);
    const BedDiagnostics d = sim.Diagnostics();
    EXPECT_NEAR(d.experiment_time_s, t_exp, alpha * dt);
    q_per_m.push_back(d.charge_per_mass_uC_per_kg);
  }
  return q_per_m;
}

TEST(ChargingRegime, AlphaAndHalfAlphaAgreeAtTheSameExperimentTime) {
  // Issue tolerance: 5 % at the same experiment time. 300 spheres (about
  // one and a half layers), alpha = 100 (the default configs' value) and
  // 50, compared at 50 and 100 s of experiment time (10 and 20 vibration
  // periods at alpha = 100). Measured -3.57 % and -2.60 %. Earlier the
  // acceleration's premise, collision statistics that are stationary while
  // charge builds, does not hold yet: the bed is still settling into its
  // vibrated state, and at 25 s (5 periods at alpha = 100, 10 at 50) the
  // two differed by -5.13 %.
  const std::vector<double> times = {50.0, 100.0};
  const std::vector<double> fast = ChargePerMassAt(100.0, 300, times);
  const std::vector<double> slow = ChargePerMassAt(50.0, 300, times);
  for (std::size_t k = 0; k < times.size(); ++k) {
    std::printf("t_exp = %5.1f s: q/m = %.4f (alpha 100) vs %.4f (alpha 50) uC/kg, difference %.2f %%\n",
                times[k], fast[k], slow[k], 100.0 * (fast[k] - slow[k]) / slow[k]);
    EXPECT_LT(slow[k], 0.0);
    EXPECT_NEAR(fast[k], slow[k], 0.05 * std::abs(slow[k])) << "t_exp = " << times[k] << " s";
  }
}

TEST(ChargingRegime, ChargePerMassIsHigherAtLowerMassLoading) {
  // Three loadings (0.075, 0.15 and 0.30 g of 1 mm spheres: 150, 300 and 600),
  // the same Delta phi and 50 s of experiment time: |q/m| must fall with
  // the loading, by more than 5 % from each loading to the next. Measured
  // -16.67, -12.18 and -7.55 uC/kg.
  const std::vector<int> counts = {150, 300, 600};
  std::vector<double> q_per_m;
  for (const int n : counts) {
    q_per_m.push_back(ChargePerMassAt(100.0, n, {50.0})[0]);
    std::printf("%d spheres (%.3f g): q/m = %.4f uC/kg at 50 s\n", n,
                1e3 * n * kDensity * 4.0 / 3.0 * kPi * std::pow(kRadius, 3), q_per_m.back());
  }
  for (std::size_t k = 0; k + 1 < counts.size(); ++k) {
    EXPECT_LT(q_per_m[k], 0.0);
    EXPECT_LT(q_per_m[k], 1.05 * q_per_m[k + 1]) << counts[k] << " vs " << counts[k + 1] << " spheres";
  }
}

}  // namespace
}  // namespace tribo::dem
