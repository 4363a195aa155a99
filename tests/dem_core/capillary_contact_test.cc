// Liquid bridges at the walls inside the simulation (contact.capillary):
// a sphere hangs from the lid at the Hertz overlap that balances F_0 - m g,
// and falls below the onset humidity; a sphere leaving the base loses the
// work of the bridge's force curve up to its rupture distance, or is pulled
// back when it has less; a bridged bed resumes bit for bit from a checkpoint.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tribo/dem/capillary_bridge.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/simulation.hpp"
#include "tribo/dem/state_archive.hpp"

namespace tribo::dem {
namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kRadius_m = 0.5e-3;

SimulationOptions Wet(double rh_percent) {
  SimulationOptions o;
  o.capillary.enabled = true;
  o.relative_humidity_percent = rh_percent;
  return o;
}

double OnsetHumidity_percent(const SimulationOptions& o) {
  return CapillaryOnsetHumidity_percent(o.capillary.contact_angle_particle_deg * kDeg,
                                        o.capillary.contact_angle_wall_deg * kDeg, o.capillary);
}

CapillaryBridge BridgeOf(const SimulationOptions& o) {
  return FormCapillaryBridge(kRadius_m, o.relative_humidity_percent, o.capillary.contact_angle_particle_deg * kDeg,
                             o.capillary.contact_angle_wall_deg * kDeg, o.capillary);
}

ParticleArrays SphereAt(double z_m, double vz_m_per_s = 0.0) {
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, z_m), kRadius_m, 950.0);
  p.velocity_m_per_s[0] = Vec3(0.0, 0.0, vz_m_per_s);
  return p;
}

TEST(CapillaryContact, ASphereHangsFromTheLidAboveTheOnsetAndFallsBelowIt) {
  SimulationOptions probe = Wet(50.0);
  const double onset = OnsetHumidity_percent(probe);
  ASSERT_GT(onset, 40.0);
  ASSERT_LT(onset, 85.0);
  const double lid = probe.container.height_m;
  // Touching the lid by 10 nm, at rest; gravity pulls it away.
  {
    const SimulationOptions o = Wet(onset + 15.0);
    Simulation sim(o, SphereAt(lid - kRadius_m + 1e-8));
    sim.Run(25000);  // 50 ms: free fall would take it 12 mm down
    const CapillaryBridge b = BridgeOf(o);
    const double weight = sim.particles().mass_kg[0] * o.gravity_m_per_s2;
    ASSERT_GT(b.force_at_contact_N, 10.0 * weight);
    // Hertz: F_0 - m g = 4/3 Y* sqrt(r) delta^(3/2) at rest.
    const double y = EffectiveYoungModulus(o.particle_material, o.wall_material);
    const double overlap = std::pow(3.0 * (b.force_at_contact_N - weight) / (4.0 * y * std::sqrt(kRadius_m)), 2.0 / 3.0);
    const double measured = sim.particles().position_m[0].z() + kRadius_m - lid;
    std::printf("[measured] hanging from the lid at RH %.1f %%: overlap %.4e m, Hertz balance %.4e m\n",
                o.relative_humidity_percent, measured, overlap);
    EXPECT_NEAR(measured, overlap, 0.02 * overlap);  // the damped oscillation has decayed to < 2 %
    const BedDiagnostics d = sim.Diagnostics();
    EXPECT_EQ(d.wall_bridges, 1);
    EXPECT_EQ(d.stretched_wall_bridges, 0);
    EXPECT_EQ(d.wall_contacts[1], 1);
  }
  {
    const SimulationOptions o = Wet(onset - 10.0);
    Simulation sim(o, SphereAt(lid - kRadius_m + 1e-8));
    sim.Run(25000);
    EXPECT_LT(sim.particles().position_m[0].z(), lid - kRadius_m - 5e-3);
    EXPECT_EQ(sim.Diagnostics().wall_bridges, 0);
  }
}

// The work of the bridge's pull from contact to rupture, by Simpson's rule.
double BridgeWork_J(const CapillaryBridge& b) {
  const int n = 200000;
  const double h = b.rupture_distance_m / n;
  double sum = b.Force_N(0.0) + b.Force_N(b.rupture_distance_m);
  for (int k = 1; k < n; ++k) sum += (k % 2 ? 4.0 : 2.0) * b.Force_N(k * h);
  return sum * h / 3.0;
}

TEST(CapillaryContact, ASphereLeavingTheBaseLosesTheBridgesWorkOrIsPulledBack) {
  SimulationOptions o = Wet(85.0);
  o.gravity_m_per_s2 = 0.0;
  o.time_step_s = 1e-9;  // some 100 steps across the rupture distance at these speeds
  const CapillaryBridge b = BridgeOf(o);
  ASSERT_TRUE(b.exists());
  const double work = BridgeWork_J(b);
  const double mass = 950.0 * 4.0 / 3.0 * kPi * std::pow(kRadius_m, 3);
  // Three times the work: it escapes with two thirds of its kinetic energy.
  {
    const double v0 = std::sqrt(2.0 * 3.0 * work / mass);
    Simulation sim(o, SphereAt(kRadius_m - 1e-11, v0));
    EXPECT_EQ(sim.Diagnostics().wall_bridges, 1);
    const auto steps = static_cast<std::int64_t>(std::ceil(3.0 * b.rupture_distance_m / (0.5 * v0) / o.time_step_s));
    sim.Run(steps);
    ASSERT_GT(sim.particles().position_m[0].z() - kRadius_m, b.rupture_distance_m);
    const double v1 = sim.particles().velocity_m_per_s[0].z();
    const double lost = 0.5 * mass * (v0 * v0 - v1 * v1);
    std::printf("[measured] bridge rupture: lost %.4e J, work of F(D) to D_r = %.4e J (D_r %.3e m)\n", lost, work,
                b.rupture_distance_m);
    // The 10 pm start overlap and the steps across D_r cost well under 1 %.
    EXPECT_NEAR(lost, work, 0.01 * work);
    EXPECT_EQ(sim.Diagnostics().wall_bridges, 0);
  }
  // Half the work: it stops where the pull has taken its kinetic energy, well
  // within the rupture distance, and comes back.
  {
    const double v0 = std::sqrt(2.0 * 0.5 * work / mass);
    Simulation sim(o, SphereAt(kRadius_m - 1e-11, v0));
    double highest = 0.0;
    for (int k = 0; k < 100000; ++k) {  // 0.1 ms, longer than the rise
      sim.Step();
      highest = std::max(highest, sim.particles().position_m[0].z() - kRadius_m);
    }
    // The turning point D* of the closed form: its work to D* is half the work.
    double lo = 0.0, hi = b.rupture_distance_m;
    for (int k = 0; k < 60; ++k) {
      const double mid = 0.5 * (lo + hi);
      CapillaryBridge cut = b;
      cut.rupture_distance_m = mid;
      (BridgeWork_J(cut) < 0.5 * work ? lo : hi) = mid;
    }
    std::printf("[measured] captured sphere: highest gap %.4e m, closed-form turning point %.4e m\n", highest, lo);
    EXPECT_NEAR(highest, lo, 0.02 * lo);
    EXPECT_LT(highest, b.rupture_distance_m);
    EXPECT_EQ(sim.Diagnostics().wall_bridges, 1);
  }
}

TEST(CapillaryContact, ABridgedBedResumesBitForBitFromACheckpoint) {
  SimulationOptions o = Wet(85.0);
  o.vibration = Vibration{1.5e-3, 30.0};
  ParticleArrays p;
  for (int k = 0; k < 12; ++k)
    p.Add(Vec3(-6e-3 + 1.1e-3 * k, 0.3e-3 * (k % 3), kRadius_m + 0.2e-3 * (k % 2)), kRadius_m, 950.0);
  Simulation first(o, p);
  first.SetVibration(true);
  first.Run(20000);
  StateArchive archive;
  first.SaveState(archive);
  first.Run(5000);
  Simulation second(o, p);
  second.SetVibration(true);
  second.RestoreState(archive);
  second.Run(5000);
  for (std::size_t i = 0; i < p.size(); ++i)
    EXPECT_EQ(first.particles().position_m[i], second.particles().position_m[i]) << i;
  EXPECT_EQ(first.Diagnostics().wall_bridges, second.Diagnostics().wall_bridges);
  EXPECT_GT(first.Diagnostics().wall_bridges, 0);
}

TEST(CapillaryContact, BadOptionsAreRefusedAtConstruction) {
  SimulationOptions o = Wet(120.0);
  EXPECT_EQ(o.Validate(), "contact.capillary.relative_humidity_percent must be in [0, 100]; got 120");
  o = Wet(80.0);
  o.capillary.contact_angle_particle_deg = 60.0;
  EXPECT_EQ(o.Validate(),
            "contact.capillary.contact_angle_particle_deg must be in [90, 180] (below 90 the spheres would bridge "
            "to each other, which is not modelled); got 60");
  // Off, the humidity is not looked at.
  o = Wet(120.0);
  o.capillary.enabled = false;
  EXPECT_EQ(o.Validate(), "");
}

}  // namespace
}  // namespace tribo::dem
