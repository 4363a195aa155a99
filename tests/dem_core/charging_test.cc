// Tribocharging in the DEM core against the condenser model's analytic
// results (DESIGN.md 2.2): charge per impact, saturation, area correction,
// conservation.
#include <gtest/gtest.h>

#include <cmath>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/hertz_mindlin.hpp"
#include "tribo/dem/simulation.hpp"
#include "dem_test_support.hpp"

namespace tribo::dem {
namespace {

constexpr double kRadius = 0.5e-3;
constexpr double kDensity = 950.0;

SimulationOptions ChargingBox(double young_modulus_Pa, double restitution) {
  SimulationOptions o;
  o.particle_material = {young_modulus_Pa, 0.4, kDensity};
  o.particle_wall = {restitution, 0.0};
  o.particle_particle = {restitution, 0.0};
  o.gravity_m_per_s2 = 0.0;
  o.vibration = {0.0, 20.0};  // charging runs on the vibration clock; no shaking here
  o.container = {0.004, 0.003};
  o.charging.enabled = true;
  o.charging.work_function_difference_eV = 0.5;
  o.charging.acceleration = 1.0;
  o.charging.wall_relative_permittivity = 4.0;
  o.wall_mesh.patch_size_m = 1e-3;
  // A time step of 1/200 of the contact time at 0.3 m/s resolves the loading.
  const double m = kDensity * 4.0 / 3.0 * kPi * std::pow(kRadius, 3);
  const double y_star = EffectiveYoungModulus(o.particle_material, o.wall_material);
  o.time_step_s = HertzContactTime(y_star, kRadius, m, 0.3) / 200.0;
  o.max_impact_speed_m_per_s = 0.5;
  return o;
}

// One sphere moving down at `speed`; returns the simulation after its first
// base contact has ended.
Simulation SingleImpact(const SimulationOptions& o, double speed) {
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, kRadius + 1e-5), kRadius, kDensity);
  p.velocity_m_per_s[0] = Vec3(0.0, 0.0, -speed);
  Simulation sim(o, std::move(p));
  sim.SetVibration(true);
  bool touched = false;
  for (int step = 0; step < 100000; ++step) {
    sim.Step();
    const int base = sim.Diagnostics().wall_contacts[0];
    if (base) touched = true;
    if (touched && !base) break;
  }
  EXPECT_TRUE(touched);
  sim.CommitChargeTransfers();
  return sim;
}

double ExpectedImpactCharge(const SimulationOptions& o, double speed) {
  const double m = kDensity * 4.0 / 3.0 * kPi * std::pow(kRadius, 3);
  const double y_sim = EffectiveYoungModulus(o.particle_material, o.wall_material);
  Material real = o.particle_material, wall_real = o.wall_material;
  real.young_modulus_Pa = o.charging.particle_real_young_modulus_Pa;
  wall_real.young_modulus_Pa = o.charging.wall_real_young_modulus_Pa;
  const double c_a = AreaCorrection(y_sim, EffectiveYoungModulus(real, wall_real), o.charging.area_exponent);
  const double a_max = HertzContactArea_m2(kRadius, HertzMaxOverlap(y_sim, kRadius, m, speed));
  return -kVacuumPermittivity_F_per_m * c_a * a_max * o.charging.ContactField_V_per_m();
}

TEST(Charging, SingleImpactChargeMatchesHertzArea) {
  // Tolerance 2 % (issue): the self field and the deposited charge change the
  // result by ~1e-3; the time step resolves A_max to ~1e-4.
  const auto o = ChargingBox(5e7, 1.0);
  const Simulation sim = SingleImpact(o, 0.3);
  const double expected = ExpectedImpactCharge(o, 0.3);
  EXPECT_NEAR(sim.particles().charge_C[0], expected, 0.02 * std::abs(expected));
  // Sign convention: Delta phi > 0 charges the particle negatively.
  EXPECT_LT(sim.particles().charge_C[0], 0.0);
  // Order of magnitude of DESIGN.md 2.7 for the real modulus: ~ -1.7e-14 C.
  EXPECT_GT(expected, -3e-14);
  EXPECT_LT(expected, -1e-14);
}

TEST(Charging, SofteningIsUndoneByTheAreaCorrection) {
  // Tolerance 3 % (issue): Y = 5e7 and 2e8 Pa give the same charge per impact.
  const double soft = SingleImpact(ChargingBox(5e7, 1.0), 0.3).particles().charge_C[0];
  const double stiff = SingleImpact(ChargingBox(2e8, 1.0), 0.3).particles().charge_C[0];
  EXPECT_NEAR(soft / stiff, 1.0, 0.03);
  // Without the correction they would differ by (4)^(2/5) = 1.74.
}

// The sphere bounces between base and lid (gravity off, e = 1) until its
// charge stops changing; returns its final charge.
double BounceUntilSaturated(bool wall_field, double acceleration, int impacts,
                            double patch_size_m = 1e-3) {
  auto o = ChargingBox(5e7, 1.0);
  o.wall_mesh.patch_size_m = patch_size_m;
  o.container.height_m = 2.0 * kRadius + 2e-4;  // 0.2 mm of free flight between impacts
  o.charging.wall_charge_field = wall_field;
  o.charging.acceleration = acceleration;
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, kRadius + 1e-4), kRadius, kDensity);
  p.velocity_m_per_s[0] = Vec3(0.0, 0.0, -0.3);
  Simulation sim(o, std::move(p));
  sim.SetVibration(true);
  while (sim.Diagnostics().collisions.wall_impacts[0] + sim.Diagnostics().collisions.wall_impacts[1] < impacts)
    sim.Run(100);
  return sim.particles().charge_C[0];
}

TEST(Charging, RepeatedImpactsSaturateAtTheSelfLimitedCharge) {
  // Tolerance 1 % (issue). With alpha = 100 an impact moves ~10 % of the
  // remaining charge, so 150 impacts are saturated to < 1e-6.
  ChargingOptions ch;
  ch.work_function_difference_eV = 0.5;
  const double q_sat = SaturationCharge_C(ch, kRadius);
  const double q = BounceUntilSaturated(false, 100.0, 150);
  EXPECT_NEAR(q, q_sat, 0.01 * std::abs(q_sat));
  // DESIGN.md 2.7: about -1.7e-11 C for this sphere.
  EXPECT_NEAR(q_sat, -1.7e-11, 0.1e-11);
}

TEST(Charging, WallChargeFieldStopsChargingEarlierAndLower) {
  // The charge left on the wall under the contact adds sigma/(2 eps0) against
  // V_c/delta_c: an extra feedback, so the limit is lower and is approached
  // faster. 0.5 mm patches make the effect large (the central base patch has
  // about the sphere's cross-section).
  const double without_20 = BounceUntilSaturated(false, 100.0, 20, 0.5e-3);
  const double without = BounceUntilSaturated(false, 100.0, 150, 0.5e-3);
  const double with_20 = BounceUntilSaturated(true, 100.0, 20, 0.5e-3);
  const double with_wall = BounceUntilSaturated(true, 100.0, 150, 0.5e-3);
  EXPECT_LT(std::abs(with_wall), 0.8 * std::abs(without));  // lower
  // Earlier: a larger fraction of the own limit after 20 impacts.
  EXPECT_GT(with_20 / with_wall, without_20 / without + 0.02);
}

// Three square-lattice layers of spheres (about 230) in the cylinder R = 6 mm
// of LatticeBedOptions.
ParticleArrays LatticeBed() { return test_support::ThreeLayerLattice(kRadius, kDensity); }

SimulationOptions LatticeBedOptions(const ChargingOptions& charging, double alpha) {
  SimulationOptions o;
  o.container = {0.006, 0.02};
  o.vibration = {1.5e-3, 20.0};
  o.charging = charging;
  o.charging.enabled = true;
  o.charging.acceleration = alpha;
  return o;
}

TEST(Charging, TotalChargeIsConservedInAVibratedBed) {
  ParticleArrays p = LatticeBed();
  const std::size_t n = p.size();
  Simulation sim(LatticeBedOptions(ChargingOptions{}, 100.0), std::move(p));
  sim.Run(2000);
  EXPECT_EQ(sim.Diagnostics().charge_transfers, 0) << "no charging while settling";
  sim.SetVibration(true);
  sim.Run(8000);
  const auto d = sim.Diagnostics();
  EXPECT_GT(d.charge_transfers, 100) << "the test must exercise charging";
  EXPECT_LT(d.particle_charge_C, 0.0);
  // Tolerance: rounding of ~1e5 additions of charges ~1e-14 C.
  EXPECT_NEAR(d.particle_charge_C + d.wall_charge_C, 0.0, 1e-9 * std::abs(d.particle_charge_C));
  EXPECT_GT(n, 100u);
}

// A container large enough that only the nearest wall's image matters;
// electrostatic forces on, gravity off.
SimulationOptions LargeChargedBox() {
  SimulationOptions o;
  o.gravity_m_per_s2 = 0.0;
  o.container = {0.05, 0.1};
  o.charging.enabled = true;
  o.charging.electrostatic_forces = true;
  return o;
}

// Electrostatic forces: two charges in the middle of a large container.
TEST(ElectrostaticForces, CoulombForceBetweenTwoChargedSpheres) {
  const SimulationOptions o = LargeChargedBox();
  ParticleArrays p;
  const double d = 0.004;
  p.Add(Vec3(0.0, 0.0, 0.05), kRadius, kDensity);
  p.Add(Vec3(d, 0.0, 0.05), kRadius, kDensity);
  p.charge_C = {-1e-11, 2e-11};
  Simulation sim(o, std::move(p));
  const std::size_t first = sim.particles().id[0] == 0 ? 0 : 1;
  const double expected = 2e-22 / (4 * kPi * kVacuumPermittivity_F_per_m * d * d);
  const Vec3 f = sim.ElectrostaticForce_N(first);
  // Tolerance 1 %: the images in walls 50 mm away add (d / 2h)^2 ~ 0.2 %.
  EXPECT_NEAR(f.x(), expected, 0.01 * expected);  // attraction towards the second sphere
  EXPECT_NEAR(f.y(), 0.0, 1e-6 * expected);
}

TEST(ElectrostaticForces, ImageAttractionToTheBase) {
  const SimulationOptions o = LargeChargedBox();
  ParticleArrays p;
  const double h = 0.002, q = -1.7e-11;
  p.Add(Vec3(0.0, 0.0, h), kRadius, kDensity);
  p.charge_C = {q};
  Simulation sim(o, std::move(p));
  const double beta = o.charging.ImageFactor();
  const double expected = -beta * q * q / (4 * kPi * kVacuumPermittivity_F_per_m * 4 * h * h);
  EXPECT_NEAR(sim.ElectrostaticForce_N(0).z(), expected, 1e-9 * std::abs(expected));
  // Order of magnitude: compared with the weight m g of the sphere.
  const double weight = sim.particles().mass_kg[0] * 9.81;
  EXPECT_GT(std::abs(expected), 0.01 * weight);
}

}  // namespace
}  // namespace tribo::dem

namespace tribo::dem {
namespace {

// A small bed (about 230 spheres in three layers) charged fast enough
// (alpha = 2000) that the particles' and the wall's fields shape q/m.
Simulation ChargedBed(const ChargingOptions& charging, std::int64_t vibration_steps) {
  Simulation sim(LatticeBedOptions(charging, 2000.0), LatticeBed());
  sim.Run(2000);
  sim.SetVibration(true);
  sim.Run(vibration_steps);
  return sim;
}

double ChargePerMass(const Simulation& sim) { return sim.Diagnostics().charge_per_mass_uC_per_kg; }

TEST(ContactFieldInABed, FastFieldGivesTheChargeOfDirectSummation) {
  // The same bed with the contact field from the near/far split and from
  // direct summation at every commit. Tolerance 1 %: the split's field error
  // (below 1e-2 of the field, test contact_field_test) enters q/m diluted
  // by the part of the driving field the feedback makes up. Measured
  // -4.855 vs -4.826 uC/kg (0.60 %), no field -7.587 (-4.857, 0.66 %, with
  // the contact field of before the grouped trees). With alpha = 2000 the
  // charges grow by half between refreshes every 5000 steps; without the
  // charge scales (ContactField::SetChargeScales) the fast run caught only
  // 65 % of the particle-field effect.
  // With the particles' far field from P3M (charging.field_solver = "p3m"):
  // the same tolerance; measured -4.850 uC/kg (0.51 %).
  ChargingOptions fast, direct, mesh;
  direct.direct_contact_field = true;
  mesh.field_solver = ParticleFieldSolver::kP3M;
  const Simulation a = ChargedBed(fast, 15000);
  const Simulation b = ChargedBed(direct, 15000);
  ChargingOptions none;
  none.particle_field = none.wall_charge_field = false;
  const Simulation c = ChargedBed(none, 15000);
  const Simulation d = ChargedBed(mesh, 15000);
  const double q_fast = ChargePerMass(a), q_direct = ChargePerMass(b), q_none = ChargePerMass(c);
  const double q_mesh = ChargePerMass(d);
  EXPECT_LT(q_direct, 0.0);
  // The field feedback must matter here, or the comparison shows nothing.
  EXPECT_GT(std::abs(q_none - q_direct), 0.1 * std::abs(q_direct)) << q_none << " vs " << q_direct;
  EXPECT_NEAR(q_fast, q_direct, 0.01 * std::abs(q_direct));
  EXPECT_NEAR(q_mesh, q_direct, 0.01 * std::abs(q_direct));
}

TEST(ContactFieldInABed, CommittingEveryStepOrEvery50GivesTheSameCharge) {
  // Summing a contact's area increments over up to 50 steps before one
  // implicit update; tolerance 1 % (the first-order argument in
  // charge_transfer.hpp, plus the field being taken at the commit).
  // Measured -4.794 (every step) vs -4.826 uC/kg (every 50), 0.65 %.
  ChargingOptions every_step, batched;
  every_step.charge_update_interval_steps = 1;
  every_step.direct_contact_field = batched.direct_contact_field = true;
  batched.charge_update_interval_steps = 50;
  const double q1 = ChargePerMass(ChargedBed(every_step, 15000));
  const double q50 = ChargePerMass(ChargedBed(batched, 15000));
  EXPECT_LT(q1, 0.0);
  EXPECT_NEAR(q50, q1, 0.01 * std::abs(q1));
}

}  // namespace
}  // namespace tribo::dem
