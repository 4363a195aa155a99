// The charge mechanisms beyond the baseline (charge_mechanisms.hpp) in the
// DEM, against their analytic limits: leakage and wall relaxation decay
// exponentially, breakdown caps the charge, initial charge sets q/m(0),
// contamination lowers Delta phi per impact, adhesion holds charged spheres,
// the area laws; and the charge ledger balances with all of them on.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/charge_record.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/hertz_mindlin.hpp"
#include "tribo/dem/simulation.hpp"
#include "dem_test_support.hpp"

namespace tribo::dem {
namespace {

constexpr double kRadius = 0.5e-3;
constexpr double kDensity = 950.0;

double SphereMass() { return kDensity * 4.0 / 3.0 * kPi * std::pow(kRadius, 3); }

// The bounce box of charging_test.cc: one sphere, gravity off, elastic and
// frictionless, base and lid 0.2 mm beyond its reach.
SimulationOptions BounceBox(double alpha) {
  SimulationOptions o;
  o.particle_material = {5e7, 0.4, kDensity};
  o.particle_wall = {1.0, 0.0};
  o.particle_particle = {1.0, 0.0};
  o.gravity_m_per_s2 = 0.0;
  o.vibration = {0.0, 20.0};
  o.container = {0.004, 2.0 * kRadius + 2e-4};
  o.charging.enabled = true;
  o.charging.work_function_difference_eV = 0.5;
  o.charging.acceleration = alpha;
  o.charging.wall_charge_field = false;
  o.wall_mesh.patch_size_m = 1e-3;
  const double y_star = EffectiveYoungModulus(o.particle_material, o.wall_material);
  o.time_step_s = HertzContactTime(y_star, kRadius, SphereMass(), 0.3) / 200.0;
  o.max_impact_speed_m_per_s = 0.5;
  return o;
}

std::shared_ptr<const ChargeSubModel> Make(const std::string& keyword, std::vector<double> values) {
  const MechanismSpec* spec = FindMechanism(keyword);
  EXPECT_NE(spec, nullptr) << keyword;
  return spec->make(values);
}

ParticleArrays OneSphere(double z_m, double vz_m_per_s) {
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, z_m), kRadius, kDensity);
  p.velocity_m_per_s[0] = Vec3(0.0, 0.0, vz_m_per_s);
  return p;
}

// Steps until `impacts` wall impacts have happened and the last has ended.
void StepThroughImpacts(Simulation& sim, int impacts) {
  auto count = [&] {
    const auto d = sim.Diagnostics();
    return d.collisions.wall_impacts[0] + d.collisions.wall_impacts[1];
  };
  while (count() < impacts) sim.Step();
  while (sim.Diagnostics().wall_contacts[0] + sim.Diagnostics().wall_contacts[1] > 0) sim.Step();
  sim.CommitChargeTransfers();
}

TEST(ChargeLeakage, LoneChargedSphereDecaysExponentially) {
  // A sphere at rest in the middle of a large box, no contact: its charge
  // from InitialCharge decays as exp(-alpha t_vib / tau_p). Tolerance 1e-6
  // (issue); the decay is exact per commit, so rounding is all that is left.
  auto o = BounceBox(100.0);
  o.container = {0.01, 0.01};
  o.time_step_s = 3e-6;
  const double tau_s = 1.5;  // experiment time: 0.05 s simulated at alpha = 100
  o.charging.mechanisms = {Make("initial_charge", {-20.0, 0.0, 1.0}), Make("leakage", {tau_s})};
  Simulation sim(o, OneSphere(0.005, 0.0));
  sim.SetVibration(true);
  const double q0 = sim.particles().charge_C[0];
  EXPECT_NEAR(q0, -20e-6 * SphereMass(), 1e-12 * std::abs(q0));
  for (int block = 1; block <= 6; ++block) {
    sim.Run(1237);  // not a multiple of the commit interval
    const double t_exp = o.charging.acceleration * sim.vibration_time_s();
    const double expected = q0 * std::exp(-t_exp / tau_s);
    EXPECT_NEAR(sim.particles().charge_C[0] / expected, 1.0, 1e-6) << "t_exp " << t_exp;
    const auto d = sim.Diagnostics();
    EXPECT_NEAR(d.particle_charge_C + d.charge_ledger.leaked_C, q0, 1e-12 * std::abs(q0));
  }
  EXPECT_LT(std::abs(sim.particles().charge_C[0]), 0.3 * std::abs(q0)) << "the test must cover > 1 tau";
}

TEST(ChargeLeakage, ARestartedVibrationLeaksFromItsOwnStart) {
  // Vibration stopped and started again: its clock starts from 0, and the
  // leakage runs from there (not from where the first vibration left it).
  auto o = BounceBox(100.0);
  o.container = {0.01, 0.01};
  o.time_step_s = 3e-6;
  const double tau_s = 1.5;
  o.charging.mechanisms = {Make("initial_charge", {-20.0, 0.0, 1.0}), Make("leakage", {tau_s})};
  Simulation sim(o, OneSphere(0.005, 0.0));
  sim.SetVibration(true);
  sim.Run(4000);
  sim.SetVibration(false);
  sim.Run(100);
  sim.SetVibration(true);
  const double q_restart = sim.particles().charge_C[0];
  sim.Run(1237);
  const double t_exp = o.charging.acceleration * sim.vibration_time_s();
  ASSERT_GT(t_exp, 0.0);
  EXPECT_NEAR(sim.particles().charge_C[0] / (q_restart * std::exp(-t_exp / tau_s)), 1.0, 1e-6) << "t_exp " << t_exp;
}

TEST(WallChargeRelaxation, WallTotalDecaysExponentially) {
  // Charge the walls by a few bounces, then hold the sphere still between
  // base and lid: the wall total decays as exp(-alpha t / tau_w).
  auto o = BounceBox(100.0);
  const double tau_s = 2.0;
  o.charging.mechanisms = {Make("wall_relaxation", {tau_s})};
  Simulation sim(o, OneSphere(kRadius + 1e-4, -0.3));
  sim.SetVibration(true);
  StepThroughImpacts(sim, 4);
  auto& p = sim.mutable_particles();
  p.position_m[0] = Vec3(0.0, 0.0, 0.5 * o.container.height_m);
  p.velocity_m_per_s[0].setZero();
  sim.Run(10);
  const double w0 = sim.Diagnostics().wall_charge_C, t0 = sim.vibration_time_s();
  ASSERT_GT(w0, 0.0);
  for (int block = 0; block < 4; ++block) {
    sim.Run(3001);
    const double t = o.charging.acceleration * (sim.vibration_time_s() - t0);
    EXPECT_NEAR(sim.Diagnostics().wall_charge_C / (w0 * std::exp(-t / tau_s)), 1.0, 1e-9);
  }
  const auto d = sim.Diagnostics();
  EXPECT_NEAR(d.particle_charge_C + d.wall_charge_C + d.charge_ledger.wall_relaxed_C, 0.0,
              1e-9 * std::abs(d.particle_charge_C));
}

TEST(AirBreakdown, RepeatedImpactsSaturateAtTheCap) {
  // V_c/delta_c = 1 MV/m would saturate at q_sat; a cap of E_bd = 0.5 MV/m
  // on the surface field stops the sphere at E_bd 4 pi eps0 r^2 / (1 + beta).
  // Tolerance 1 % (issue).
  auto o = BounceBox(100.0);
  const double e_bd = 5e5;
  o.charging.mechanisms = {Make("breakdown", {e_bd})};
  Simulation sim(o, OneSphere(kRadius + 1e-4, -0.3));
  sim.SetVibration(true);
  StepThroughImpacts(sim, 150);
  const double beta = o.charging.ImageFactor();
  const double cap = e_bd * 4.0 * kPi * kVacuumPermittivity_F_per_m * kRadius * kRadius / (1.0 + beta);
  EXPECT_NEAR(sim.particles().charge_C[0], -cap, 0.01 * cap);
  EXPECT_GT(std::abs(SaturationCharge_C(o.charging, kRadius)), 1.5 * cap) << "the cap must bind";
  const auto d = sim.Diagnostics();
  EXPECT_LT(d.charge_ledger.discharged_C, 0.0) << "the negative excess went to the gas";
  EXPECT_NEAR(d.particle_charge_C + d.wall_charge_C + d.charge_ledger.discharged_C, 0.0, 1e-9 * cap);
}

TEST(InitialCharge, QPerMAtTheStartAndItsSpread) {
  // q/m at t = 0 equals (q/m)_0 without spread; with spread s the per-sphere
  // q_i/m_i scatter with standard deviation s |(q/m)_0| (230 spheres: the
  // sample sd within 20 %), drawn from (seed, id) alone.
  SimulationOptions o;
  o.container = {0.006, 0.02};
  o.vibration = {1.5e-3, 20.0};
  o.charging.enabled = true;
  o.charging.mechanisms = {Make("initial_charge", {15.0, 0.0, 1.0})};
  {
    Simulation sim(o, test_support::ThreeLayerLattice(kRadius, kDensity));
    EXPECT_EQ(sim.Diagnostics().charge_per_mass_uC_per_kg, 0.0) << "nothing before the vibration";
    sim.SetVibration(true);
    EXPECT_NEAR(sim.Diagnostics().charge_per_mass_uC_per_kg, 15.0, 1e-9);
    EXPECT_NEAR(sim.Diagnostics().charge_ledger.initial_C, sim.Diagnostics().particle_charge_C, 1e-20);
  }
  o.charging.mechanisms = {Make("initial_charge", {15.0, 0.4, 7.0})};
  Simulation sim(o, test_support::ThreeLayerLattice(kRadius, kDensity));
  sim.SetVibration(true);
  const auto& p = sim.particles();
  double sum = 0.0, sum2 = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double x = 1e6 * p.charge_C[i] / p.mass_kg[i] / 15.0 - 1.0;
    sum += x;
    sum2 += x * x;
    EXPECT_EQ(p.charge_C[i], sim.charge_mechanisms().InitialCharge_C(p.id[i], p.mass_kg[i]));
  }
  const double n = static_cast<double>(p.size());
  const double sd = std::sqrt(sum2 / n - (sum / n) * (sum / n));
  EXPECT_NEAR(sd, 0.4, 0.08);
}

TEST(WallContamination, EachImpactLowersThePatchsDeltaPhi) {
  // alpha = 1 and n_c = 1: the sphere alternates base and lid, each time
  // on the same central patch; the second base impact moves
  // 1 - f_c (1 - e^-1) of the first's charge (the self field changes that by
  // ~1e-3 at alpha = 1; tolerance 1 %).
  auto o = BounceBox(1.0);
  const double f_c = 0.5;
  o.charging.mechanisms = {Make("wall_contamination", {f_c, 1.0})};
  Simulation sim(o, OneSphere(kRadius + 1e-4, -0.3));
  sim.SetVibration(true);
  StepThroughImpacts(sim, 1);
  const double q1 = sim.particles().charge_C[0];
  StepThroughImpacts(sim, 2);
  const double q2 = sim.particles().charge_C[0];
  StepThroughImpacts(sim, 3);
  const double q3 = sim.particles().charge_C[0];
  const double expected = 1.0 - f_c * (1.0 - std::exp(-1.0));
  EXPECT_NEAR((q3 - q2) / q1, expected, 0.01 * expected);
  EXPECT_NEAR((q2 - q1) / q1, 1.0, 0.01) << "the lid's patch was still clean";
  // Each simulated impact counts alpha experiment impacts on its patch.
  const auto impacts = sim.patch_impacts();
  const double total = std::accumulate(impacts.begin(), impacts.end(), 0.0);
  const auto d = sim.Diagnostics();
  EXPECT_EQ(total, o.charging.acceleration * static_cast<double>(d.collisions.wall_impacts[0] + d.collisions.wall_impacts[1]));

  // Without the mechanism the same increments stay the same.
  auto clean = BounceBox(1.0);
  Simulation baseline(clean, OneSphere(kRadius + 1e-4, -0.3));
  baseline.SetVibration(true);
  StepThroughImpacts(baseline, 1);
  EXPECT_NEAR(baseline.particles().charge_C[0], q1, 1e-12 * std::abs(q1));
}

// Sphere A bounces between base and lid on one patch (wall contamination,
// n_c = 1) while sphere B flies past at mid-height, 2 mm aside, timed to
// cross into A's sorting cell in the middle of A's second base impact. With
// sorting at every list build (a skin of 0.2 um rebuilds at almost every
// step) the two are renumbered during that contact. Returns A's charge and
// the run's charge record; `swapped_in_contact` says whether the
// renumbering happened while A touched the base.
struct PassingSphereRun {
  double charge_of_a_C = 0.0;
  ChargeRecord record;
  bool swapped_in_contact = false;
};
PassingSphereRun RunPassingSphere(int sort_every_builds) {
  auto o = BounceBox(1.0);
  o.charging.mechanisms = {Make("wall_contamination", {0.5, 1.0})};
  o.skin_m = 2e-7;
  o.sort_every_builds = sort_every_builds;
  const double v = 0.3, gap = 1e-4, travel = 2e-4, v_b = 0.5;
  const double t_c = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.wall_material), kRadius,
                                      SphereMass(), v);
  // A's second base contact begins after a base impact, a lid impact and two crossings.
  const double t_swap = gap / v + 2.0 * t_c + 2.0 * travel / v + 0.25 * t_c;
  const double cell = 2.0 * kRadius + o.skin_m, radius = o.container.radius_m;
  const double x_swap = std::floor(radius / cell) * cell - radius;  // where B enters A's column of cells
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, kRadius + gap), kRadius, kDensity);  // A, id 0
  p.velocity_m_per_s[0] = Vec3(0.0, 0.0, -v);
  p.Add(Vec3(x_swap - v_b * t_swap, 2e-3, kRadius + gap), kRadius, kDensity);  // B, id 1
  p.velocity_m_per_s[1] = Vec3(v_b, 0.0, 0.0);
  PassingSphereRun run;
  Simulation sim(o, std::move(p));
  sim.SetChargeRecord(&run.record);
  sim.SetVibration(true);
  const auto& q = sim.particles();
  const std::uint64_t first = q.id[0];
  auto impacts = [&] {
    const auto d = sim.Diagnostics();
    return d.collisions.wall_impacts[0] + d.collisions.wall_impacts[1];
  };
  while (impacts() < 3 || sim.Diagnostics().wall_contacts[0] > 0) {
    sim.Step();
    if (q.id[0] != first && !run.swapped_in_contact) run.swapped_in_contact = sim.Diagnostics().wall_contacts[0] > 0;
  }
  sim.CommitChargeTransfers();
  run.charge_of_a_C = q.charge_C[q.id[0] == 0 ? 0 : 1];
  return run;
}

TEST(SortingTheSpheres, KeepsEachWallContactsPotentialFactorAndRecordedAreas) {
  // Renumbering the spheres mid-contact must not hand A's contact B's
  // potential factor (1, B never touched a wall) or B's largest area (0):
  // sorted at every build, A's charge and every recorded wall event are
  // those of the run that never sorts, to rounding.
  const PassingSphereRun sorted = RunPassingSphere(1), unsorted = RunPassingSphere(0);
  ASSERT_TRUE(sorted.swapped_in_contact) << "the test must renumber the spheres during A's base contact";
  ASSERT_FALSE(unsorted.swapped_in_contact);
  EXPECT_NEAR(sorted.charge_of_a_C, unsorted.charge_of_a_C, 1e-12 * std::abs(unsorted.charge_of_a_C));
  const ChargeRecord &a = sorted.record, &b = unsorted.record;
  ASSERT_EQ(a.events(), b.events());
  ASSERT_GE(a.events(), 3u);
  for (std::size_t e = 0; e < a.events(); ++e) {
    EXPECT_EQ(a.particle[e], b.particle[e]) << "event " << e;
    EXPECT_EQ(a.flags[e], b.flags[e]) << "event " << e;
    EXPECT_NEAR(a.transfer_m2[e], b.transfer_m2[e], 1e-12 * std::abs(b.transfer_m2[e])) << "event " << e;
    EXPECT_NEAR(a.new_area_transfer_m2[e], b.new_area_transfer_m2[e], 1e-12 * std::abs(b.transfer_m2[e]))
        << "event " << e;
    EXPECT_NEAR(a.area_high_m2[e], b.area_high_m2[e], 1e-12 * std::abs(b.area_high_m2[e])) << "event " << e;
    EXPECT_NEAR(a.area_low_m2[e], b.area_low_m2[e], 1e-12 * std::abs(b.area_high_m2[e])) << "event " << e;
  }
}

TEST(WallAdhesion, ChargedSphereOnTheBaseIsHeldWhenItsImageForceBeatsTheRatio) {
  // Image force beta q^2 / (16 pi eps0 r^2) = 2 m g for this (q/m)_0: held
  // at hold_force_ratio 1, collected at 3.
  auto o = BounceBox(100.0);
  o.gravity_m_per_s2 = kStandardGravity_m_per_s2;
  o.particle_wall = {0.3, 0.3};
  const double beta = o.charging.ImageFactor();
  const double m = SphereMass();
  const double q = std::sqrt(2.0 * m * o.gravity_m_per_s2 * 16.0 * kPi * kVacuumPermittivity_F_per_m * kRadius *
                             kRadius / beta);
  for (const double ratio : {1.0, 3.0}) {
    o.charging.mechanisms = {Make("initial_charge", {1e6 * q / m, 0.0, 1.0}), Make("wall_adhesion", {ratio})};
    Simulation sim(o, OneSphere(kRadius - 1e-7, 0.0));
    sim.SetVibration(true);
    sim.Run(200);
    const auto d = sim.Diagnostics();
    ASSERT_EQ(d.wall_contacts[0], 1);
    EXPECT_EQ(d.held_on_wall, ratio == 1.0 ? 1 : 0) << ratio;
    EXPECT_EQ(d.collected_mass_kg, ratio == 1.0 ? 0.0 : m) << ratio;
  }
}

TEST(RoughContactArea, SingleImpactChargeFollowsThePowerLaw) {
  // gamma = 3/2: A_max = pi r delta_max (c_A delta_max / delta_ref)^(1/2),
  // charge -eps0 c_A A_max V_c/delta_c (self field ~1e-3 at alpha = 1;
  // tolerance 2 %, as the Hertz single-impact test).
  auto o = BounceBox(1.0);
  o.container.height_m = 0.01;
  const double delta_ref = 0.5e-6;
  o.charging.mechanisms = {Make("rough_contact", {1.5, delta_ref})};
  Simulation sim(o, OneSphere(kRadius + 1e-5, -0.3));
  sim.SetVibration(true);
  StepThroughImpacts(sim, 1);
  const double y_sim = EffectiveYoungModulus(o.particle_material, o.wall_material);
  Material real = o.particle_material, wall_real = o.wall_material;
  real.young_modulus_Pa = o.charging.particle_real_young_modulus_Pa;
  wall_real.young_modulus_Pa = o.charging.wall_real_young_modulus_Pa;
  const double c_a = AreaCorrection(y_sim, EffectiveYoungModulus(real, wall_real), o.charging.area_exponent);
  const double delta = HertzMaxOverlap(y_sim, kRadius, SphereMass(), 0.3);
  const double area = kPi * kRadius * delta * std::sqrt(c_a * delta / delta_ref);
  const double expected = -kVacuumPermittivity_F_per_m * c_a * area * o.charging.ContactField_V_per_m();
  EXPECT_NEAR(sim.particles().charge_C[0], expected, 0.02 * std::abs(expected));
}

TEST(NewAreaOnly, ARestingSphereStopsChargingWhileTheDefaultKeepsGoing) {
  // A sphere resting on the vibrated base (Gamma < 1, it never lifts off):
  // its overlap breathes with the frame acceleration. The paper's form moves
  // charge on every growth; new_area_only only until the largest overlap is
  // reached (the first cycle).
  auto o = BounceBox(100.0);
  o.gravity_m_per_s2 = kStandardGravity_m_per_s2;
  o.container.height_m = 0.01;
  o.particle_wall = {0.3, 0.3};
  o.vibration = {0.3e-3, 20.0};  // Gamma = 0.48
  o.time_step_s = 2e-6;
  auto run = [&](bool new_area_only, double seconds) {
    auto options = o;
    if (new_area_only) options.charging.mechanisms = {Make("new_area_only", {})};
    Simulation sim(options, OneSphere(kRadius - 1e-7, 0.0));
    sim.Run(20000);  // settle on the base
    sim.SetVibration(true);
    sim.Run(static_cast<std::int64_t>(seconds / options.time_step_s));
    return sim.particles().charge_C[0];
  };
  const double default_2 = run(false, 0.1), default_4 = run(false, 0.2);
  const double new_2 = run(true, 0.1), new_4 = run(true, 0.2);
  EXPECT_LT(default_4, 1.5 * default_2) << "the default keeps charging (negative charges)";
  EXPECT_NEAR(new_4, new_2, 1e-3 * std::abs(new_2)) << "new area only: no more charge after the first cycle";
  EXPECT_LT(std::abs(new_4), 0.5 * std::abs(default_4));
}

TEST(ChargeLedger, BalancesWithEveryMechanismOnInAVibratedBed) {
  // Sigma particle + Sigma wall + leaked + relaxed + discharged = initial,
  // to rounding, in a vibrated lattice bed with all mechanisms on.
  SimulationOptions o;
  o.container = {0.006, 0.02};
  o.vibration = {1.5e-3, 20.0};
  o.charging.enabled = true;
  o.charging.acceleration = 300.0;
  o.charging.work_function_difference_eV = 2.0;
  o.charging.mechanisms = {Make("initial_charge", {2.0, 0.5, 3.0}), Make("leakage", {20.0}),
                           Make("wall_relaxation", {10.0}),    Make("breakdown", {2e5}),
                           Make("wall_adhesion", {1.0}),       Make("new_area_only", {}),
                           Make("rough_contact", {1.3, 1e-6}), Make("wall_contamination", {0.5, 300.0})};
  Simulation sim(o, test_support::ThreeLayerLattice(kRadius, kDensity));
  sim.Run(2000);
  sim.SetVibration(true);
  sim.Run(8000);
  const auto d = sim.Diagnostics();
  const auto& l = d.charge_ledger;
  EXPECT_GT(d.charge_transfers, 100);
  for (const double part : {l.initial_C, l.leaked_C, l.wall_relaxed_C, l.discharged_C})
    EXPECT_NE(part, 0.0) << "every process must act";
  const double scale = std::abs(l.initial_C) + std::abs(d.particle_charge_C) + std::abs(d.wall_charge_C);
  EXPECT_NEAR(d.particle_charge_C + d.wall_charge_C + l.Lost_C(), l.initial_C, 1e-9 * scale);
}

TEST(MechanismRegistry, KeywordsParametersAndRangeMessages) {
  for (const char* k : {"leakage", "wall_relaxation", "breakdown", "initial_charge", "wall_adhesion",
                        "new_area_only", "rough_contact", "wall_contamination"})
    EXPECT_NE(FindMechanism(k), nullptr) << k;
  EXPECT_EQ(FindMechanism("magic"), nullptr);
  MechanismSetting leak{"leakage", {HumidityDependent::Constant(0.01)}};
  EXPECT_EQ(ValidateMechanismSetting(leak),
            "charging.leakage.time_constant_s must be in [0.1, 1e+07] (tau_p, experiment time: dq_i/dt = -q_i / "
            "tau_p); got 0.01");
  leak.parameters[0] = HumidityDependent::Exponential(1000.0, 20.0);  // 1000 exp(-RH/20): 6.7 at 100 %
  EXPECT_EQ(ValidateMechanismSetting(leak), "");
  EXPECT_NEAR(MakeSubModels(std::span(&leak, 1), 40.0)[0]->ParticleDecayRate_per_s(), std::exp(2.0) / 1000.0, 1e-15);
  MechanismSetting spread{"initial_charge",
                          {HumidityDependent::Table({10, 90}, {1, 2}), HumidityDependent::Constant(0),
                           HumidityDependent::Constant(1)}};
  EXPECT_EQ(ValidateMechanismSetting(spread).rfind("charging.initial_charge.q_per_m_uC_per_kg must be one number", 0),
            0u);
  MechanismSetting table{"breakdown", {HumidityDependent::Table({10, 50, 90}, {3e6, 2e6, 1e6})}};
  EXPECT_EQ(MakeSubModels(std::span(&table, 1), 30.0)[0]->ParticleChargeLimit_C(1.0, 0.0),
            2.5e6 * 4.0 * kPi * kVacuumPermittivity_F_per_m);
  EXPECT_THROW(MakeSubModels(std::span(&table, 1), 95.0), ConfigError);
  ChargingOptions twice;
  twice.mechanisms = {Make("leakage", {10.0}), Make("leakage", {20.0})};
  EXPECT_EQ(twice.Validate(), "charging.leakage is given twice");
}

// Every registry entry states what a user of the mechanism needs to know
// about it, so that nothing outside the registry branches on its keyword:
// a new entry that leaves a field out fails here.
TEST(MechanismRegistry, EveryEntryStatesItsLinearityNoEffectLimitAndProse) {
  std::vector<std::string> keywords;
  for (const MechanismSpec& spec : MechanismRegistry()) {
    SCOPED_TRACE(spec.keyword);
    EXPECT_FALSE(spec.keyword.empty());
    EXPECT_FALSE(spec.title.empty());
    EXPECT_NE(spec.linearity, Linearity::kUnstated) << "linear in Delta phi or not";
    EXPECT_FALSE(spec.signature.empty()) << "the sentence the diagnosis gives for it";
    EXPECT_FALSE(spec.physics.empty());
    if (!spec.signature.empty()) {
      EXPECT_TRUE(std::islower(static_cast<unsigned char>(spec.signature.front()))) << "starts in lower case";
      EXPECT_NE(spec.signature.back(), '.') << "no final stop: the report adds it";
    }
    EXPECT_TRUE(spec.make) << "a factory";
    int linear_responses = 0;
    for (const MechanismParameter& p : spec.parameters) {
      SCOPED_TRACE(p.name);
      EXPECT_FALSE(p.meaning.empty());
      EXPECT_LE(p.min_value, p.default_value);
      EXPECT_LE(p.default_value, p.max_value);
      EXPECT_FALSE(std::isnan(p.no_effect_value)) << "the no-effect limit is stated";
      if (p.log_scale) {
        EXPECT_GT(p.max_value, 0.0);
      }
      if (p.linear_response) {
        ++linear_responses;
        EXPECT_FALSE(p.log_scale) << "solved in closed form on its own scale";
        EXPECT_TRUE(p.fitted);
      }
      EXPECT_LE(p.diagnosis_min_value, p.max_value);
    }
    EXPECT_LE(linear_responses, 1);
    if (linear_responses > 0) {
      EXPECT_EQ(spec.linearity, Linearity::kLinear);
    }
    keywords.push_back(spec.keyword);
  }
  std::sort(keywords.begin(), keywords.end());
  EXPECT_EQ(std::adjacent_find(keywords.begin(), keywords.end()), keywords.end()) << "keywords are unique";
}

// The no-effect limit of every entry is one: the sub-model made at it (the
// infinities the registry gives where a time constant or a field is beyond
// reach) leaves every hook of the charge commit neutral.
TEST(MechanismRegistry, EachNoEffectLimitLeavesTheChargeCommitAlone) {
  for (const MechanismSpec& spec : MechanismRegistry()) {
    if (spec.parameters.empty()) continue;  // on or off: its limit is leaving it out
    SCOPED_TRACE(spec.keyword);
    std::vector<double> limit;
    for (const MechanismParameter& p : spec.parameters) limit.push_back(p.no_effect_value);
    const ChargeMechanisms m(ChargeSubModels{spec.make(limit)});
    EXPECT_EQ(m.particle_decay_rate_per_s(), 0.0);
    EXPECT_EQ(m.wall_decay_rate_per_s(), 0.0);
    EXPECT_FALSE(m.has_charge_limit());
    EXPECT_FALSE(m.has_wall_potential_factor());
    EXPECT_FALSE(m.has_initial_charge());
    EXPECT_FALSE(m.has_wall_hold());
    EXPECT_TRUE(m.area_law().IsHertz());
    EXPECT_FALSE(m.area_law().only_new_area);
    // And at its defaults it does something (else the diagnosis probes nothing).
    std::vector<double> defaults;
    for (const MechanismParameter& p : spec.parameters) defaults.push_back(p.default_value);
    defaults.front() = spec.parameters.front().linear_response ? 1.0 : defaults.front();
    const ChargeMechanisms on(ChargeSubModels{spec.make(defaults)});
    const bool acts = on.particle_decay_rate_per_s() != 0.0 || on.wall_decay_rate_per_s() != 0.0 ||
                      on.has_charge_limit() || on.has_wall_potential_factor() || on.has_initial_charge() ||
                      on.has_wall_hold() || !on.area_law().IsHertz() || on.area_law().only_new_area;
    EXPECT_TRUE(acts);
  }
}

// Two contact-area laws replace the same law: they form one exclusive group.
TEST(MechanismRegistry, TheAreaLawsFormOneExclusiveGroup) {
  for (const MechanismSpec& spec : MechanismRegistry()) {
    SCOPED_TRACE(spec.keyword);
    const ChargeMechanisms on(ChargeSubModels{spec.make([&] {
      std::vector<double> v;
      for (const MechanismParameter& p : spec.parameters) v.push_back(p.default_value);
      return v;
    }())});
    const bool area_law = !on.area_law().IsHertz() || on.area_law().only_new_area;
    EXPECT_EQ(spec.exclusive_group == "area law", area_law);
  }
}

}  // namespace
}  // namespace tribo::dem
