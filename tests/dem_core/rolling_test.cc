// A sphere launched sliding on the base: Coulomb friction decelerates it and
// spins it up until it rolls without slipping at 5/7 of its launch speed.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "dem_test_support.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

using test_support::SphereMass_kg;

// Rigid-body answer: while sliding, dv/dt = -mu g and r dw/dt = 5/2 mu g, so
// v = w r is reached at t* = 2 v0 / (7 mu g) with v = 5/7 v0. The contact
// spring only adds small oscillations (~1e-3 of v0), and the lever arm
// r - delta differs from r by 1e-4.
constexpr double kRollingSpeedRelTol = 0.02;
// t* is read off the first step with |v - w (r - delta)| below 1 % of v0,
// plus the 0.01 v0 / (7/2 mu g) that the linearly decaying slip still needs;
// what is left is one step and the spring's take-over (~0.1 %).
constexpr double kTransitionTimeRelTol = 0.01;
// The sliding deceleration is mu g exactly (no damping while sliding).
constexpr double kDecelerationRelTol = 0.01;

constexpr double kRadius_m = 0.5e-3;
constexpr double kFriction = 0.3;

struct RollingRun {
  double final_speed_ratio = 0.0;    // v_x / v0 at the end
  double final_slip_ratio = 0.0;     // (v - w r) / v0 at the end
  double transition_time_s = -1.0;   // first time with |slip| < 1 % v0
  double early_deceleration = 0.0;   // from v over the first 2 ms
  double max_vertical_speed = 0.0;   // |v_z| during the run
};

RollingRun Roll(double v0, double friction, long steps) {
  SimulationOptions o;
  o.particle_wall = ContactLaw{0.8, friction};
  const double g = o.gravity_m_per_s2;
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const double y = EffectiveYoungModulus(o.particle_material, o.wall_material);
  // Static overlap: m g = 4/3 Y* sqrt(r) delta^{3/2}.
  const double delta = std::pow(3.0 * m * g / (4.0 * y * std::sqrt(kRadius_m)), 2.0 / 3.0);
  ParticleArrays p;
  p.Add(Vec3(-4e-3, 0.0, kRadius_m - delta), kRadius_m, o.particle_material.density_kg_per_m3);
  p.velocity_m_per_s[0] = Vec3(v0, 0.0, 0.0);
  Simulation sim(o, std::move(p));

  RollingRun r;
  const double dt = o.time_step_s;
  const long early_steps = std::lround(2e-3 / dt);
  for (long s = 1; s <= steps; ++s) {
    sim.Step();
    const auto& q = sim.particles();
    const double v = q.velocity_m_per_s[0].x();
    // Contact point velocity v + (w x (-r z))_x = v - w_y r.
    const double lever = q.position_m[0].z();  // r - delta
    const double slip = v - q.angular_velocity_rad_per_s[0].y() * lever;
    r.max_vertical_speed = std::max(r.max_vertical_speed, std::abs(q.velocity_m_per_s[0].z()));
    if (r.transition_time_s < 0 && std::abs(slip) < 0.01 * v0)
      r.transition_time_s = s * dt + 0.01 * v0 / (3.5 * friction * g);
    if (s == early_steps) r.early_deceleration = (v0 - v) / (s * dt);
    if (s == steps) {
      r.final_speed_ratio = v / v0;
      r.final_slip_ratio = slip / v0;
    }
  }
  EXPECT_EQ(sim.Diagnostics().wall_contacts[0], 1) << "the sphere left the base";
  return r;
}

TEST(Rolling, SlidingSphereEndsRollingAtFiveSeventhsOfItsSpeed) {
  const double g = kStandardGravity_m_per_s2;
  for (double v0 : {0.05, 0.1}) {
    const double t_star = 2.0 * v0 / (7.0 * kFriction * g);
    const long steps = std::lround(2.0 * t_star / 2.0e-6);  // run to 2 t*
    const RollingRun r = Roll(v0, kFriction, steps);
    std::printf("[measured] v0 = %.2f m/s: v_end/v0 = %.5f (5/7 = %.5f, err %+.3f %%), slip/v0 = %+.2e, "
                "t* = %.4e s (theory %.4e, err %+.2f %%), sliding deceleration %.4f m/s^2 (mu g = %.4f, "
                "err %+.3f %%), max |v_z| = %.2e m/s\n",
                v0, r.final_speed_ratio, 5.0 / 7.0, 100 * (r.final_speed_ratio * 7 / 5 - 1),
                r.final_slip_ratio, r.transition_time_s, t_star, 100 * (r.transition_time_s / t_star - 1),
                r.early_deceleration, kFriction * g, 100 * (r.early_deceleration / (kFriction * g) - 1),
                r.max_vertical_speed);
    EXPECT_NEAR(r.final_speed_ratio, 5.0 / 7.0, kRollingSpeedRelTol * 5.0 / 7.0) << "v0 = " << v0;
    EXPECT_LT(std::abs(r.final_slip_ratio), kRollingSpeedRelTol) << "still slipping";
    EXPECT_NEAR(r.transition_time_s, t_star, kTransitionTimeRelTol * t_star);
    EXPECT_NEAR(r.early_deceleration, kFriction * g, kDecelerationRelTol * kFriction * g);
  }
}

TEST(Rolling, FrictionlessSphereKeepsSlidingWithoutSpin) {
  // Control: with mu = 0 nothing couples translation and rotation.
  const RollingRun r = Roll(0.1, 0.0, 5000);
  EXPECT_NEAR(r.final_speed_ratio, 1.0, 1e-9);
  EXPECT_NEAR(r.final_slip_ratio, 1.0, 1e-9);
}

}  // namespace
}  // namespace tribo::dem
