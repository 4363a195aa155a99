// Simulation set-up and bookkeeping: option validation and the Hertz time-step
// limit (messages by their text), the container-frame body force against the
// analytic free flight, diagnostics and the non-finite guard.
#include "tribo/dem/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>

#include "dem_test_support.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/hertz_mindlin.hpp"

namespace tribo::dem {
namespace {

using test_support::SphereMass_kg;

ParticleArrays OneSphere(double radius_m = 0.5e-3, const Vec3& x = Vec3(0.0, 0.0, 0.02)) {
  ParticleArrays p;
  p.Add(x, radius_m, 950.0);
  return p;
}

std::string ConstructionError(const SimulationOptions& o, ParticleArrays p) {
  try {
    Simulation sim(o, std::move(p));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

// ---- the time-step limit ----------------------------------------------------

TEST(TimeStep, ShortestContactTimeIsTheSmallerOfWallAndPairImpacts) {
  SimulationOptions o;
  const double r = 0.3e-3, m = SphereMass_kg(r, o.particle_material.density_kg_per_m3);
  const double v = o.max_impact_speed_m_per_s;
  const double wall = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.wall_material), r, m, v);
  const double pair =
      HertzContactTime(EffectiveYoungModulus(o.particle_material, o.particle_material), r / 2, m / 2, v);
  EXPECT_DOUBLE_EQ(ShortestContactTime_s(o, r), std::min(wall, pair));
  // Hertz: t_c ~ r v^{-1/5} for a given material.
  EXPECT_NEAR(ShortestContactTime_s(o, 2 * r) / ShortestContactTime_s(o, r), 2.0, 1e-12);
  o.max_impact_speed_m_per_s = 32.0;
  EXPECT_NEAR(ShortestContactTime_s(o, r) / std::min(wall, pair), 0.5, 1e-12);
}

TEST(TimeStep, TooLargeAStepIsRefusedWithTheHertzContactTime) {
  SimulationOptions o;
  ParticleArrays p;
  p.Add(Vec3(0, 0, 0.01), 0.5e-3, 950.0);
  p.Add(Vec3(0, 0, 0.02), 0.3e-3, 950.0);  // the smallest sphere sets the limit
  const double limit = o.max_time_step_fraction * ShortestContactTime_s(o, 0.3e-3);
  o.time_step_s = 1.01 * limit;
  const std::string m = ConstructionError(o, p);
  EXPECT_NE(m.find("run.time_step_s"), std::string::npos) << m;
  EXPECT_NE(m.find("Hertz contact time"), std::string::npos) << m;
  EXPECT_NE(m.find("run.max_impact_speed_m_per_s"), std::string::npos) << m;
  o.time_step_s = 0.99 * limit;
  EXPECT_EQ(ConstructionError(o, p), "");
  // The default bed's production step (2 us for 0.5 mm spheres) is allowed.
  EXPECT_EQ(ConstructionError(SimulationOptions{}, OneSphere()), "");
  // A higher expected impact speed shortens the contact and tightens the limit.
  o.max_impact_speed_m_per_s = 5.0;
  EXPECT_NE(ConstructionError(o, p).find("run.time_step_s"), std::string::npos);
  // So does a larger fraction loosen it.
  o.max_impact_speed_m_per_s = 1.0;
  o.time_step_s = 1.5 * limit;
  o.max_time_step_fraction = 0.2;
  EXPECT_EQ(ConstructionError(o, p), "");
}

// ---- option validation ------------------------------------------------------

struct BadOption {
  std::function<void(SimulationOptions&)> edit;
  std::string expected;  // the whole message
};

TEST(SimulationOptions, EachBadValueIsNamedWithItsRange) {
  const BadOption cases[] = {
      {[](SimulationOptions& o) { o.particle_material.poisson_ratio = 0.7; },
       "particles.poisson_ratio must be in [0, 0.5); got 0.7"},
      {[](SimulationOptions& o) { o.particle_material.young_modulus_Pa = -1; },
       "particles.young_modulus_Pa must be > 0; got -1"},
      {[](SimulationOptions& o) { o.particle_material.density_kg_per_m3 = 0; },
       "particles.density_kg_per_m3 must be > 0; got 0"},
      {[](SimulationOptions& o) { o.wall_material.poisson_ratio = -0.1; },
       "wall.poisson_ratio must be in [0, 0.5); got -0.1"},
      {[](SimulationOptions& o) { o.particle_particle.restitution = 0; },
       "contact.particle_particle.restitution must be in (0, 1]; got 0"},
      {[](SimulationOptions& o) { o.particle_wall.restitution = 1.2; },
       "contact.particle_wall.restitution must be in (0, 1]; got 1.2"},
      {[](SimulationOptions& o) { o.particle_wall.friction = -0.3; },
       "contact.particle_wall.friction must be >= 0; got -0.3"},
      {[](SimulationOptions& o) { o.container.radius_m = 0; }, "container.radius_m must be > 0; got 0"},
      {[](SimulationOptions& o) { o.container.height_m = -0.04; }, "container.height_m must be > 0; got -0.04"},
      {[](SimulationOptions& o) { o.vibration.amplitude_m = -1e-3; },
       "vibration.amplitude_m must be >= 0; got -0.001"},
      {[](SimulationOptions& o) { o.vibration.frequency_Hz = 0; }, "vibration.frequency_Hz must be > 0; got 0"},
      {[](SimulationOptions& o) { o.gravity_m_per_s2 = -9.81; }, "run.gravity_m_per_s2 must be >= 0; got -9.81"},
      {[](SimulationOptions& o) { o.time_step_s = 0; }, "run.time_step_s must be > 0; got 0"},
      {[](SimulationOptions& o) { o.max_time_step_fraction = 1.5; },
       "run.max_time_step_fraction must be in (0, 1]; got 1.5"},
      {[](SimulationOptions& o) { o.max_impact_speed_m_per_s = 0; },
       "run.max_impact_speed_m_per_s must be > 0; got 0"},
      {[](SimulationOptions& o) { o.skin_m = 0; }, "run.skin_m must be > 0; got 0"},
      {[](SimulationOptions& o) { o.num_threads = 0; }, "run.threads must be >= 1; got 0"},
      {[](SimulationOptions& o) { o.sort_every_builds = -1; }, "run.sort_every_builds must be >= 0; got -1"},
  };
  for (const BadOption& c : cases) {
    SimulationOptions o;
    c.edit(o);
    EXPECT_EQ(o.Validate(), c.expected);
    EXPECT_EQ(ConstructionError(o, OneSphere()), c.expected);
  }
  EXPECT_EQ(SimulationOptions{}.Validate(), "");
}

TEST(SimulationOptions, NonFiniteValuesAreRejected) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (auto edit : std::vector<std::function<void(SimulationOptions&)>>{
           [&](SimulationOptions& o) { o.particle_material.young_modulus_Pa = inf; },
           [&](SimulationOptions& o) { o.particle_material.poisson_ratio = nan; },
           [&](SimulationOptions& o) { o.particle_wall.restitution = nan; },
           [&](SimulationOptions& o) { o.particle_wall.friction = inf; },
           [&](SimulationOptions& o) { o.container.radius_m = nan; },
           [&](SimulationOptions& o) { o.vibration.amplitude_m = inf; },
           [&](SimulationOptions& o) { o.gravity_m_per_s2 = nan; },
           [&](SimulationOptions& o) { o.time_step_s = nan; },
           [&](SimulationOptions& o) { o.skin_m = inf; },
       }) {
    SimulationOptions o;
    edit(o);
    EXPECT_NE(o.Validate(), "");
    EXPECT_THROW(Simulation(o, OneSphere()), ConfigError);
  }
}

TEST(SimulationOptions, NoParticlesIsAConfigError) {
  EXPECT_EQ(ConstructionError(SimulationOptions{}, ParticleArrays{}), "particles.count must be >= 1; got 0");
}

// ---- integration in the container frame ------------------------------------

TEST(Simulation, FreeFlightUnderGravityIsExact) {
  // A constant force is integrated exactly by velocity Verlet:
  // z(t) = z0 + v0 t - g t^2 / 2 up to rounding.
  SimulationOptions o;
  ParticleArrays p = OneSphere(0.5e-3, Vec3(1e-3, -2e-3, 30e-3));
  p.velocity_m_per_s[0] = Vec3(0.01, 0.02, 0.1);
  Simulation sim(o, std::move(p));
  const long steps = 5000;  // 10 ms, clear of every wall
  sim.Run(steps);
  const double t = steps * o.time_step_s;
  // The clock adds dt each step: rounding only.
  EXPECT_NEAR(sim.time_s(), t, 1e-12 * t);
  EXPECT_EQ(sim.step_count(), steps);
  const Vec3& x = sim.particles().position_m[0];
  const Vec3& v = sim.particles().velocity_m_per_s[0];
  constexpr double kRounding_m = 1e-13;  // 5000 additions to a 3e-2 m coordinate (ulp 3.5e-18 m)
  EXPECT_NEAR(x.z(), 30e-3 + 0.1 * t - 0.5 * o.gravity_m_per_s2 * t * t, kRounding_m);
  EXPECT_NEAR(x.x(), 1e-3 + 0.01 * t, kRounding_m);
  EXPECT_NEAR(x.y(), -2e-3 + 0.02 * t, kRounding_m);
  EXPECT_NEAR(v.z(), 0.1 - o.gravity_m_per_s2 * t, 1e-12);
}

TEST(Simulation, FreeFlightInTheVibratingFrameFollowsTheFrameForce) {
  // Container frame, z_c = A sin(w t): z'' = -g + A w^2 sin(w t), so from
  // z0, v0 at t_vib = 0: z = z0 + (v0 + A w) t - g t^2/2 - A sin(w t).
  SimulationOptions o;
  o.vibration = Vibration{1.5e-3, 20.0};
  const double z0 = 20e-3, v0 = 0.3;
  ParticleArrays p = OneSphere(0.5e-3, Vec3(0, 0, z0));
  p.velocity_m_per_s[0] = Vec3(0, 0, v0);
  Simulation sim(o, std::move(p));
  sim.Run(100);  // vibration off: the clock does not run
  EXPECT_EQ(sim.vibration_time_s(), 0.0);
  EXPECT_EQ(sim.Diagnostics().vibration_time_s, 0.0);
  const Vec3 x_on = sim.particles().position_m[0], v_on = sim.particles().velocity_m_per_s[0];
  sim.SetVibration(true);
  EXPECT_TRUE(sim.vibrating());
  const double w = o.vibration.AngularFrequency_rad_per_s(), a = o.vibration.amplitude_m;
  const double g = o.gravity_m_per_s2;
  double worst = 0.0;
  for (long s = 1; s <= 10000; ++s) {  // 20 ms, a 0.4 period; the sphere stays clear of the walls
    sim.Step();
    const double t = sim.vibration_time_s();
    const double z = x_on.z() + (v_on.z() + a * w) * t - 0.5 * g * t * t - a * std::sin(w * t);
    worst = std::max(worst, std::abs(sim.particles().position_m[0].z() - z));
  }
  EXPECT_NEAR(sim.vibration_time_s(), 10000 * o.time_step_s, 1e-12 * 0.02);
  // Verlet's global error for a force varying as sin(w t): ~ dt^2 A w^2 t / 12 ~ 1e-13 m.
  constexpr double kVerletError_m = 1e-10;
  std::printf("[measured] vibrating-frame free flight over 20 ms: max |z - analytic| = %.2e m\n", worst);
  EXPECT_LT(worst, kVerletError_m);
  // The wrong sign of the frame force would be off by 2 A (w t - sin w t) ~ 6 mm.
  // Turning vibration off and on again restarts the vibration clock.
  sim.SetVibration(false);
  sim.Step();
  sim.SetVibration(true);
  EXPECT_EQ(sim.vibration_time_s(), 0.0);
}

// ---- diagnostics and guards -------------------------------------------------

TEST(Simulation, DiagnosticsSumTheParticles) {
  SimulationOptions o;
  o.gravity_m_per_s2 = 0.0;
  o.time_step_s = 1e-6;  // the 0.3 mm sphere's limit is 1.84e-6 s
  ParticleArrays p;
  p.Add(Vec3(0, 0, 0.4e-3), 0.5e-3, 950.0);    // pressed into the base
  p.Add(Vec3(0, 0, 0.02), 0.3e-3, 950.0);      // free, moving and spinning
  p.Add(Vec3(0.0146, 0, 0.03), 0.5e-3, 950.0);  // into the side wall (R = 15 mm)
  p.velocity_m_per_s[1] = Vec3(0.1, -0.2, 0.3);
  p.angular_velocity_rad_per_s[1] = Vec3(10, 0, -20);
  const ParticleArrays copy = p;
  Simulation sim(o, std::move(p));
  const BedDiagnostics d = sim.Diagnostics();
  double ke = 0, ke_rot = 0, m = 0, mz = 0;
  for (std::size_t i = 0; i < copy.size(); ++i) {
    ke += 0.5 * copy.mass_kg[i] * copy.velocity_m_per_s[i].squaredNorm();
    ke_rot += 0.5 * copy.moment_of_inertia_kg_m2[i] * copy.angular_velocity_rad_per_s[i].squaredNorm();
    m += copy.mass_kg[i];
    mz += copy.mass_kg[i] * copy.position_m[i].z();
  }
  EXPECT_NEAR(d.translational_kinetic_energy_J, ke, 1e-15 * ke);
  EXPECT_NEAR(d.rotational_kinetic_energy_J, ke_rot, 1e-15 * ke_rot);
  EXPECT_NEAR(d.centre_of_mass_height_m, mz / m, 1e-15);
  EXPECT_EQ(d.wall_contacts, (std::array<int, kNumWalls>{1, 0, 1}));
  EXPECT_EQ(d.particle_contacts, 0);
  EXPECT_EQ(d.collisions.wall_impacts[0], 1);
  EXPECT_EQ(d.collisions.wall_impacts[2], 1);
  EXPECT_NEAR(copy.moment_of_inertia_kg_m2[1], 0.4 * copy.mass_kg[1] * 0.3e-3 * 0.3e-3, 1e-25);
  EXPECT_GT(sim.MemoryBytes(), 0u);
}

TEST(Simulation, NonFiniteStateIsANumericalError) {
  SimulationOptions o;
  Simulation sim(o, OneSphere());
  sim.Run(10);
  sim.mutable_particles().velocity_m_per_s[0].x() = std::numeric_limits<double>::quiet_NaN();
  try {
    sim.Run(10);
    FAIL() << "a NaN velocity went unnoticed";
  } catch (const NumericalError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("particle 0"), std::string::npos) << m;
    EXPECT_NE(m.find("run.time_step_s"), std::string::npos) << m;
  }
}

// ParticleArrays is a plain struct: nothing stops a caller from filling its
// vectors by hand. Regression: the constructor did not check that they have
// one length, and with `id` short the spatial sort read and wrote past its end.
TEST(Simulation, ArraysOfDifferentLengthsAreAConfigError) {
  ParticleArrays p;
  p.Add(Vec3(0, 0, 0.01), 0.5e-3, 950.0);
  p.Add(Vec3(3e-3, 0, 0.01), 0.5e-3, 950.0);
  p.id.clear();
  EXPECT_THROW(Simulation(SimulationOptions{}, std::move(p)), ConfigError);
}

// mutable_particles() hands out the arrays, masses included. Regression: the
// kicks used 1/m cached at construction, so a mass changed afterwards was
// only half used.
TEST(Simulation, MassChangedThroughMutableParticlesIsUsed) {
  SimulationOptions o;
  o.gravity_m_per_s2 = 0.0;
  ParticleArrays p;
  p.Add(Vec3(0, 0, 0.5e-3 - 1e-7), 0.5e-3, 950.0);  // both pressed 0.1 um into the base
  p.Add(Vec3(5e-3, 0, 0.5e-3 - 1e-7), 0.5e-3, 950.0);
  Simulation sim(o, std::move(p));
  auto& q = sim.mutable_particles();
  const std::size_t heavy = q.id[0] == 1 ? 0 : 1, light = 1 - heavy;
  q.mass_kg[heavy] *= 4.0;
  q.moment_of_inertia_kg_m2[heavy] *= 4.0;
  sim.Step();
  // Same wall force on both (the damping term differs by ~sqrt(4) but the
  // first step starts at rest): the heavy sphere gains 1/4 of the speed.
  const double ratio = sim.particles().velocity_m_per_s[light].z() / sim.particles().velocity_m_per_s[heavy].z();
  std::printf("[measured] speed ratio light/heavy after one step: %.4f (expected 4)\n", ratio);
  EXPECT_NEAR(ratio, 4.0, 0.05);
}

}  // namespace
}  // namespace tribo::dem
