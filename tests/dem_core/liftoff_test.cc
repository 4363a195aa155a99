// A sphere resting on the vibrated base (container frame, body acceleration
// -g + A w^2 sin(w t)) leaves it once the base's downward acceleration
// exceeds g, sin(w t) = 1/Gamma for a rigid contact, plus the time the
// unloading Hertz contact needs; it never leaves when Gamma < 1.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "dem_test_support.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

using test_support::SphereMass_kg;

constexpr double kRadius_m = 0.5e-3;

// The DEM lift-off against a reference integration of the same 1-D problem
// (RK4, 50 sub-steps per DEM step): the first step without contact comes at
// most one step after the reference crossing, plus the Verlet error.
constexpr double kReferenceTolSteps = 2.0;
// The lag behind the rigid prediction comes from the inner problem near
// lift-off, m d'' = m a' (t - t*) - k d^{3/2} - damping: its time scale is
// (m/k)^{2/7} a'^{-1/7}, so with the same a' the lag scales as Y*^{-2/7}.
// Corrections are O(lag * omega) ~ 1 %.
constexpr double kLagScalingRelTol = 0.05;
// Below Gamma = 1 the overlap follows the quasi-static Hertz overlap
// (m (g - A w^2 sin w t) / k)^{2/3}: the contact frequency (~2e4 rad/s) is
// far above w; measured 3.4e-3 at the lightest load (0.1 m g).
constexpr double kQuasiStaticRelTol = 0.02;

struct LiftoffSetup {
  double young_modulus_Pa = 5.0e7;    // the project's softened particle modulus
  double time_step_s = 2.0e-6;
  double amplitude_m = 1.5e-3;        // Gamma = 2.41 at 20 Hz
  double frequency_Hz = 20.0;
  double restitution = 0.5;           // sphere-base, damps the settling quickly
};

SimulationOptions Options(const LiftoffSetup& c) {
  SimulationOptions o;
  o.particle_material.young_modulus_Pa = c.young_modulus_Pa;
  o.particle_wall = ContactLaw{c.restitution, 0.3};
  o.time_step_s = c.time_step_s;
  o.vibration = Vibration{c.amplitude_m, c.frequency_Hz};
  return o;
}

double HertzConstant(const SimulationOptions& o) {  // k in F = k delta^{3/2}
  return 4.0 / 3.0 * EffectiveYoungModulus(o.particle_material, o.wall_material) * std::sqrt(kRadius_m);
}

double StaticOverlap_m(const SimulationOptions& o, double load_N) {
  return std::pow(load_N / HertzConstant(o), 2.0 / 3.0);
}

// The sphere settled on the base (vibration off), ready for SetVibration.
Simulation SettledSphere(const SimulationOptions& o) {
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const double delta = StaticOverlap_m(o, m * o.gravity_m_per_s2);
  ParticleArrays p;
  // Slightly above the static overlap, so that settling has something to damp.
  p.Add(Vec3(0.0, 0.0, kRadius_m - 0.8 * delta), kRadius_m, o.particle_material.density_kg_per_m3);
  Simulation sim(o, std::move(p));
  sim.Run(std::lround(20e-3 / o.time_step_s));  // 20 ms: ~90 periods of the contact oscillation
  EXPECT_EQ(sim.Diagnostics().wall_contacts[0], 1);
  EXPECT_LT(std::abs(sim.particles().velocity_m_per_s[0].z()), 1e-7) << "not settled";
  EXPECT_NEAR(kRadius_m - sim.particles().position_m[0].z(), delta, 1e-3 * delta);
  return sim;
}

// Vibration time of the first step without base contact; -1 if none.
double DemLiftoffTime_s(Simulation& sim, long max_steps) {
  sim.SetVibration(true);
  for (long s = 1; s <= max_steps; ++s) {
    sim.Step();
    if (sim.Diagnostics().wall_contacts[0] == 0) return sim.vibration_time_s();
  }
  return -1.0;
}

// Reference: the sphere's height z in the container frame,
//   m z'' = m (-g + A w^2 sin w t) + k d^{3/2} - gamma_n(d) z',  d = r - z > 0,
// with the damping of eq. 3, from rest at the static overlap; RK4 with step
// h, returning the (linearly interpolated) time at which d reaches 0.
double ReferenceLiftoffTime_s(const SimulationOptions& o, double h) {
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const double g = o.gravity_m_per_s2;
  const double y = EffectiveYoungModulus(o.particle_material, o.wall_material);
  const double k = HertzConstant(o);
  const double prefactor = 2.0 * std::sqrt(5.0 / 6.0) * std::abs(DampingRatio(o.particle_wall.restitution));
  const double aw2 = o.vibration.amplitude_m * std::pow(o.vibration.AngularFrequency_rad_per_s(), 2);
  const double w = o.vibration.AngularFrequency_rad_per_s();
  auto acc = [&](double t, double z, double v) {
    double a = -g + aw2 * std::sin(w * t);
    const double d = kRadius_m - z;
    if (d > 0) {
      const double s_n = 2.0 * y * std::sqrt(kRadius_m * d);
      a += (k * std::pow(d, 1.5) - prefactor * std::sqrt(s_n * m) * v) / m;
    }
    return a;
  };
  double z = kRadius_m - StaticOverlap_m(o, m * g), v = 0.0, t = 0.0;
  const double t_end = 1.0 / o.vibration.frequency_Hz;
  while (t < t_end) {
    const double k1z = v, k1v = acc(t, z, v);
    const double k2z = v + 0.5 * h * k1v, k2v = acc(t + 0.5 * h, z + 0.5 * h * k1z, v + 0.5 * h * k1v);
    const double k3z = v + 0.5 * h * k2v, k3v = acc(t + 0.5 * h, z + 0.5 * h * k2z, v + 0.5 * h * k2v);
    const double k4z = v + h * k3v, k4v = acc(t + h, z + h * k3z, v + h * k3v);
    const double z_next = z + h / 6 * (k1z + 2 * k2z + 2 * k3z + k4z);
    v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (kRadius_m - z_next <= 0.0) {
      const double d0 = kRadius_m - z, d1 = kRadius_m - z_next;
      return t + h * d0 / (d0 - d1);
    }
    z = z_next;
    t += h;
  }
  return -1.0;
}

double RigidLiftoffTime_s(const SimulationOptions& o) {
  return std::asin(1.0 / o.vibration.Intensity(o.gravity_m_per_s2)) /
         o.vibration.AngularFrequency_rad_per_s();
}

TEST(Liftoff, SphereLeavesTheBaseWhereTheHertzContactUnloads) {
  for (double restitution : {0.5, 0.9}) {
    LiftoffSetup c;
    c.restitution = restitution;
    const SimulationOptions o = Options(c);
    const double gamma = o.vibration.Intensity(o.gravity_m_per_s2);
    ASSERT_GT(gamma, 1.0);
    Simulation sim = SettledSphere(o);
    const double dt = o.time_step_s;
    const double measured = DemLiftoffTime_s(sim, std::lround(0.5 / o.vibration.frequency_Hz / dt));
    const double reference = ReferenceLiftoffTime_s(o, dt / 50);
    const double rigid = RigidLiftoffTime_s(o);
    const double w = o.vibration.AngularFrequency_rad_per_s();
    std::printf("[measured] Gamma %.3f, e %.2f, dt %.1e s: lift-off at t_vib = %.5e s, reference ODE "
                "%.5e s (%+.2f steps), rigid sin(wt) = 1/Gamma at %.5e s (lag %.2f steps, %.2e s, phase "
                "%.4f rad)\n",
                gamma, restitution, dt, measured, reference, (measured - reference) / dt, rigid,
                (measured - rigid) / dt, measured - rigid, w * (measured - rigid));
    ASSERT_GT(measured, 0.0) << "no lift-off within half a period";
    EXPECT_NEAR(measured, reference, kReferenceTolSteps * dt);
    // Lift-off cannot precede the instant the net body force turns upward.
    EXPECT_GT(measured, rigid);
  }
}

TEST(Liftoff, LagBehindTheRigidPredictionVanishesAsTheContactStiffens) {
  // Same vibration, Y = 5e7 Pa and 1e9 Pa (dt shrunk with the contact time).
  LiftoffSetup soft, stiff;
  soft.time_step_s = 5e-7;
  stiff.young_modulus_Pa = 1e9;
  stiff.time_step_s = 5e-7;
  double lag[2];
  double y_star[2];
  int k = 0;
  for (const LiftoffSetup& c : {soft, stiff}) {
    const SimulationOptions o = Options(c);
    Simulation sim = SettledSphere(o);
    const double measured = DemLiftoffTime_s(sim, std::lround(0.5 / c.frequency_Hz / c.time_step_s));
    ASSERT_GT(measured, 0.0);
    lag[k] = measured - RigidLiftoffTime_s(o);
    y_star[k] = EffectiveYoungModulus(o.particle_material, o.wall_material);
    std::printf("[measured] Y = %.1e Pa: lag behind sin(wt) = 1/Gamma: %.3e s (%.1f steps, phase %.4f rad)\n",
                c.young_modulus_Pa, lag[k], lag[k] / c.time_step_s,
                lag[k] * o.vibration.AngularFrequency_rad_per_s());
    ++k;
  }
  const double predicted_ratio = std::pow(y_star[1] / y_star[0], -2.0 / 7.0);
  std::printf("[measured] lag ratio stiff/soft %.4f, predicted (Y*2/Y*1)^(-2/7) = %.4f\n", lag[1] / lag[0],
              predicted_ratio);
  EXPECT_NEAR(lag[1] / lag[0], predicted_ratio, kLagScalingRelTol * predicted_ratio);
}

TEST(Liftoff, NoLiftoffBelowGammaOneAndTheContactFollowsTheLoad) {
  LiftoffSetup c;
  c.amplitude_m = 0.9 * kStandardGravity_m_per_s2 / std::pow(2 * kPi * c.frequency_Hz, 2);  // Gamma = 0.9
  const SimulationOptions o = Options(c);
  ASSERT_NEAR(o.vibration.Intensity(o.gravity_m_per_s2), 0.9, 1e-12);
  Simulation sim = SettledSphere(o);
  sim.SetVibration(true);
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const long period_steps = std::lround(1.0 / c.frequency_Hz / c.time_step_s);
  long steps_without_contact = 0;
  double worst_quasi_static = 0.0, max_speed = 0.0;
  for (long s = 1; s <= period_steps; ++s) {
    sim.Step();
    if (sim.Diagnostics().wall_contacts[0] == 0) ++steps_without_contact;
    const double t = sim.vibration_time_s();
    const double load = m * (o.gravity_m_per_s2 - o.vibration.FrameAcceleration_m_per_s2(t));
    const double overlap = kRadius_m - sim.particles().position_m[0].z();
    worst_quasi_static = std::max(worst_quasi_static, std::abs(overlap / StaticOverlap_m(o, load) - 1));
    max_speed = std::max(max_speed, sim.particles().velocity_m_per_s[0].norm());
  }
  std::printf("[measured] Gamma 0.9: %ld steps without base contact in one period; overlap vs "
              "quasi-static Hertz: max rel. deviation %.2e; max |v| (container frame) %.2e m/s\n",
              steps_without_contact, worst_quasi_static, max_speed);
  EXPECT_EQ(steps_without_contact, 0);
  EXPECT_LT(worst_quasi_static, kQuasiStaticRelTol);
}

}  // namespace
}  // namespace tribo::dem
