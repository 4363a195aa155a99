// Hertz-Mindlin contact law (paper eqs. 3-7): the stateless kernel against its
// formulas, and whole impacts against Hertz theory and the restitution law.
#include "tribo/dem/hertz_mindlin.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <ostream>
#include <string>

#include "dem_test_support.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

using test_support::ElasticFrictionlessOptions;
using test_support::ImpactMeasurement;
using test_support::MeasurePairImpact;
using test_support::MeasureWallImpact;
using test_support::SphereMass_kg;

// The kernel evaluates closed-form expressions; only rounding separates it
// from the same formulas written here in another order.
constexpr double kFormulaRelTol = 1e-12;
// Impact figures measured with dt = contact time / 200: the contact start and
// end are only known to one step (0.5 %), plus the O(dt^2) Verlet error.
constexpr double kImpactRelTol = 0.02;
constexpr double kStepsPerContact = 200.0;

const Material kParticle{5.0e7, 0.4, 950.0};   // softened polyethylene (project default)
const Material kGlass{6.3e10, 0.22, 2500.0};   // wall
constexpr double kRadius_m = 0.5e-3;

// ---- effective constants (eqs. 5-7) ----------------------------------------

TEST(EffectiveModuli, MatchTheDefinitions) {
  const double y = 1.0 / ((1 - 0.4 * 0.4) / 5.0e7 + (1 - 0.22 * 0.22) / 6.3e10);
  EXPECT_NEAR(EffectiveYoungModulus(kParticle, kGlass), y, kFormulaRelTol * y);
  // 1/G* = (2 - nu_i)/G_i + (2 - nu_j)/G_j with G = Y / (2 (1 + nu)).
  const double g_p = 5.0e7 / (2 * 1.4), g_w = 6.3e10 / (2 * 1.22);
  const double g = 1.0 / ((2 - 0.4) / g_p + (2 - 0.22) / g_w);
  EXPECT_NEAR(EffectiveShearModulus(kParticle, kGlass), g, kFormulaRelTol * g);
  // Identical spheres: Y* = Y / (2 (1 - nu^2)).
  EXPECT_NEAR(EffectiveYoungModulus(kParticle, kParticle), 5.0e7 / (2 * 0.84), 1e-12 * 3e7);
}

TEST(DampingRatio, FollowsEquation6) {
  for (double e : {0.1, 0.5, 0.8, 0.95}) {
    const double beta = std::log(e) / std::sqrt(std::log(e) * std::log(e) + kPi * kPi);
    EXPECT_NEAR(DampingRatio(e), beta, 1e-14) << "e = " << e;
    EXPECT_LT(DampingRatio(e), 0.0);
  }
  EXPECT_EQ(DampingRatio(1.0), 0.0);
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.5, 0.3});
  EXPECT_NEAR(c.damping_prefactor, 2.0 * std::sqrt(5.0 / 6.0) * std::abs(DampingRatio(0.5)), 1e-14);
  EXPECT_EQ(c.friction, 0.3);
}

// ---- the kernel ------------------------------------------------------------

ContactKinematics Kinematics(double overlap_m, const Vec3& normal, const Vec3& velocity) {
  ContactKinematics k;
  k.overlap_m = overlap_m;
  k.normal = normal.normalized();
  k.relative_velocity_m_per_s = velocity;
  k.effective_radius_m = kRadius_m;
  k.effective_mass_kg = SphereMass_kg(kRadius_m, kParticle.density_kg_per_m3);
  return k;
}

TEST(HertzMindlinForce, NormalForceAtRestIsHertz) {
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.8, 0.3});
  for (double overlap : {1e-8, 1e-7, 1e-6, 1e-5}) {
    Vec3 xi = Vec3::Zero();
    const ContactForce f =
        HertzMindlinForce(c, Kinematics(overlap, Vec3(0.3, -0.2, 1.0), Vec3::Zero()), 1e-6, xi);
    const double hertz = 4.0 / 3.0 * c.effective_young_modulus_Pa * std::sqrt(kRadius_m) *
                         std::pow(overlap, 1.5);
    EXPECT_NEAR(f.normal_force_N, hertz, kFormulaRelTol * hertz) << "overlap " << overlap;
    EXPECT_EQ(f.tangential_force_N.norm(), 0.0);
    EXPECT_FALSE(f.sliding);
    EXPECT_EQ(xi.norm(), 0.0);
  }
}

TEST(HertzMindlinForce, NormalDampingOpposesTheNormalVelocity) {
  const double overlap = 2e-6;
  const double m = SphereMass_kg(kRadius_m, kParticle.density_kg_per_m3);
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.5, 0.3});
  const double hertz =
      4.0 / 3.0 * c.effective_young_modulus_Pa * std::sqrt(kRadius_m) * std::pow(overlap, 1.5);
  const double s_n = 2.0 * c.effective_young_modulus_Pa * std::sqrt(kRadius_m * overlap);
  const double gamma_n = 2.0 * std::sqrt(5.0 / 6.0) * std::abs(DampingRatio(0.5)) * std::sqrt(s_n * m);
  const Vec3 n = Vec3::UnitZ();
  for (double v_n : {-0.3, 0.3}) {  // < 0: approaching (i moves against the normal)
    Vec3 xi = Vec3::Zero();
    const ContactForce f = HertzMindlinForce(c, Kinematics(overlap, n, v_n * n), 1e-7, xi);
    EXPECT_NEAR(f.normal_force_N, hertz - gamma_n * v_n, kFormulaRelTol * hertz);
    if (v_n < 0) EXPECT_GT(f.normal_force_N, hertz) << "damping must add repulsion while approaching";
    else EXPECT_LT(f.normal_force_N, hertz) << "damping must reduce the force while separating";
  }
  // e = 1: no damping at all.
  const PairCoefficients elastic = MakePairCoefficients(kParticle, kGlass, ContactLaw{1.0, 0.3});
  Vec3 xi = Vec3::Zero();
  const ContactForce f = HertzMindlinForce(elastic, Kinematics(overlap, n, -0.3 * n), 1e-7, xi);
  EXPECT_NEAR(f.normal_force_N, hertz, kFormulaRelTol * hertz);
}

TEST(HertzMindlinForce, StickingSpringAndDamping) {
  // Small tangential motion: F_t = -S_t xi - gamma_t v_t, xi = v_t dt.
  const double overlap = 2e-6, dt = 1e-7;
  const double m = SphereMass_kg(kRadius_m, kParticle.density_kg_per_m3);
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.5, 0.3});
  const Vec3 v_t(1e-3, -2e-3, 0.0);
  Vec3 xi = Vec3::Zero();
  const ContactForce f = HertzMindlinForce(c, Kinematics(overlap, Vec3::UnitZ(), v_t), dt, xi);
  const double s_t = 8.0 * c.effective_shear_modulus_Pa * std::sqrt(kRadius_m * overlap);
  const double gamma_t = c.damping_prefactor * std::sqrt(s_t * m);
  EXPECT_FALSE(f.sliding);
  EXPECT_LT((xi - v_t * dt).norm(), kFormulaRelTol * (v_t * dt).norm());
  const Vec3 expected = -s_t * v_t * dt - gamma_t * v_t;
  EXPECT_LT((f.tangential_force_N - expected).norm(), kFormulaRelTol * expected.norm());
  EXPECT_LT(f.tangential_force_N.dot(v_t), 0.0) << "friction must oppose the slip";
  EXPECT_LE(f.tangential_force_N.norm(), c.friction * std::abs(f.normal_force_N));
}

TEST(HertzMindlinForce, CoulombCapRescalesTheHistory) {
  const double overlap = 2e-6, dt = 1e-6;
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.8, 0.3});
  const double s_t = 8.0 * c.effective_shear_modulus_Pa * std::sqrt(kRadius_m * overlap);
  Vec3 xi(1e-6, 0.0, 0.0);  // already far beyond the sticking limit
  const Vec3 v_t(0.5, 0.2, 0.0);
  const ContactForce f = HertzMindlinForce(c, Kinematics(overlap, Vec3::UnitZ(), v_t), dt, xi);
  const double cap = c.friction * std::abs(f.normal_force_N);
  ASSERT_TRUE(f.sliding);
  EXPECT_NEAR(f.tangential_force_N.norm(), cap, kFormulaRelTol * cap);
  // Direction: opposite to the spring's stretch xi_old + v_t dt.
  const Vec3 stretch = Vec3(1e-6, 0.0, 0.0) + v_t * dt;
  EXPECT_NEAR(f.tangential_force_N.normalized().dot(-stretch.normalized()), 1.0, 1e-12);
  // History rescaled so that the spring alone gives the capped force.
  EXPECT_NEAR(xi.norm(), cap / s_t, kFormulaRelTol * cap / s_t);
  EXPECT_LT((-s_t * xi - f.tangential_force_N).norm(), kFormulaRelTol * cap);
  EXPECT_NEAR(f.tangential_force_N.dot(Vec3::UnitZ()), 0.0, 1e-12 * cap);
}

TEST(HertzMindlinForce, CapUsesTheMagnitudeOfANegativeNormalForce) {
  // At the end of unloading the damped normal force can be attractive; the
  // friction limit is mu |F_n| and stays finite.
  const double overlap = 1e-8;
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.1, 0.3});
  Vec3 xi(1e-4, 0.0, 0.0);
  const ContactForce f =
      HertzMindlinForce(c, Kinematics(overlap, Vec3::UnitZ(), Vec3(0.0, 0.0, 1.0)), 1e-7, xi);
  ASSERT_LT(f.normal_force_N, 0.0);
  EXPECT_TRUE(f.sliding);
  EXPECT_NEAR(f.tangential_force_N.norm(), 0.3 * std::abs(f.normal_force_N),
              kFormulaRelTol * std::abs(f.normal_force_N));
}

// Eq. 4 switches to mu |F_n| when the tangential force reaches it, so the
// total tangential force (spring + damping) should never exceed mu |F_n|.
// Regression: the kernel once compared only the spring with the limit and
// added the damping afterwards (as LIGGGHTS does), so a sticking contact with
// a large slip velocity exceeded it.
TEST(HertzMindlinForce, TotalTangentialForceNeverExceedsTheCoulombLimit) {
  const double overlap = 2e-6, dt = 1e-7;
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.5, 0.3});
  const double s_t = 8.0 * c.effective_shear_modulus_Pa * std::sqrt(kRadius_m * overlap);
  Vec3 xi0 = Vec3::Zero();
  const double cap =
      0.3 * HertzMindlinForce(c, Kinematics(overlap, Vec3::UnitZ(), Vec3::Zero()), dt, xi0).normal_force_N;
  // Spring at 90 % of the limit, still stretching at 0.1 m/s.
  Vec3 xi(0.9 * cap / s_t, 0.0, 0.0);
  const Vec3 v_t(0.1, 0.0, 0.0);
  const ContactForce f = HertzMindlinForce(c, Kinematics(overlap, Vec3::UnitZ(), v_t), dt, xi);
  std::printf("[measured] |F_t| = %.4e N, mu |F_n| = %.4e N, ratio %.3f, sliding %d\n",
              f.tangential_force_N.norm(), c.friction * std::abs(f.normal_force_N),
              f.tangential_force_N.norm() / (c.friction * std::abs(f.normal_force_N)), f.sliding);
  EXPECT_LE(f.tangential_force_N.norm(), c.friction * std::abs(f.normal_force_N) * (1 + kFormulaRelTol));
}

TEST(HertzMindlinForce, HistoryIsRotatedOntoTheNewTangentPlaneWithItsLength) {
  const double overlap = 2e-6;
  const PairCoefficients c = MakePairCoefficients(kParticle, kGlass, ContactLaw{0.8, 100.0});
  const double s_t = 8.0 * c.effective_shear_modulus_Pa * std::sqrt(kRadius_m * overlap);
  const Vec3 xi_old(3e-8, -1e-8, 0.0);  // in the plane of the old normal z
  // From a tilt of 1e-4 rad (the small-angle branch) to 73 degrees.
  for (const Vec3& tilted : {Vec3(1e-4, 0.0, 1.0), Vec3(0.2, 0.1, 1.0), Vec3(-0.5, 0.4, 1.0), Vec3(1.0, 1.0, 0.3)}) {
    Vec3 xi = xi_old;
    const Vec3 n = tilted.normalized();
    const ContactForce f = HertzMindlinForce(c, Kinematics(overlap, n, Vec3::Zero()), 1e-7, xi);
    EXPECT_NEAR(xi.dot(n), 0.0, 1e-12 * xi_old.norm()) << "history left the tangent plane";
    EXPECT_NEAR(xi.norm(), xi_old.norm(), kFormulaRelTol * xi_old.norm()) << "length changed";
    // No slip velocity: only the spring acts, and it lies in the tangent plane.
    EXPECT_FALSE(f.sliding);
    EXPECT_LT((f.tangential_force_N + s_t * xi).norm(), kFormulaRelTol * s_t * xi_old.norm());
    // The projection keeps the in-plane direction of the old history.
    const Vec3 projected = (xi_old - xi_old.dot(n) * n).normalized();
    EXPECT_NEAR(xi.normalized().dot(projected), 1.0, 1e-12);
  }
}

// ---- impacts in the simulation ---------------------------------------------

struct WallCase {
  Wall wall;
  double speed_m_per_s;
};
void PrintTo(const WallCase& c, std::ostream* out) {
  *out << kWallNames[static_cast<int>(c.wall)] << " at " << c.speed_m_per_s << " m/s";
}

class WallImpact : public ::testing::TestWithParam<WallCase> {};

TEST_P(WallImpact, ContactTimeAndMaxOverlapAreHertzian) {
  const auto [wall, v] = GetParam();
  SimulationOptions o = ElasticFrictionlessOptions();
  const double y = EffectiveYoungModulus(o.particle_material, o.wall_material);
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const double t_c = HertzContactTime(y, kRadius_m, m, v);  // wall: r* = r, m* = m
  const double delta_max = HertzMaxOverlap(y, kRadius_m, m, v);
  o.time_step_s = t_c / kStepsPerContact;
  const ImpactMeasurement r =
      MeasureWallImpact(o, wall, kRadius_m, v, 0.5 * v * o.time_step_s * 10, 2000);
  ASSERT_TRUE(r.separated);
  const double dt_err = r.contact_time_s / t_c - 1.0;
  const double overlap_err = r.max_overlap_m / delta_max - 1.0;
  std::printf("[measured] wall %s v=%.2f m/s: t_c %.4e s (Hertz %.4e, err %+.3f %%), "
              "delta_max %.4e m (Hertz %.4e, err %+.3f %%), e %.6f\n",
              std::string(kWallNames[static_cast<int>(wall)]).c_str(), v, r.contact_time_s, t_c,
              100 * dt_err, r.max_overlap_m, delta_max, 100 * overlap_err, r.restitution);
  EXPECT_NEAR(r.contact_time_s, t_c, kImpactRelTol * t_c);
  EXPECT_NEAR(r.max_overlap_m, delta_max, kImpactRelTol * delta_max);
  EXPECT_NEAR(r.restitution, 1.0, kImpactRelTol) << "e = 1 must give an elastic bounce";
}

INSTANTIATE_TEST_SUITE_P(
    BaseLidSide, WallImpact,
    ::testing::Values(WallCase{Wall::kBase, 0.1}, WallCase{Wall::kBase, 0.5},
                      WallCase{Wall::kBase, 1.0}, WallCase{Wall::kLid, 0.5},
                      WallCase{Wall::kSide, 0.5}),
    [](const auto& info) {
      return std::string(kWallNames[static_cast<int>(info.param.wall)]) + "_" +
             std::to_string(static_cast<int>(std::lround(info.param.speed_m_per_s * 100))) + "cm_per_s";
    });

struct PairCase {
  double r1_m, r2_m, speed_m_per_s;
};
void PrintTo(const PairCase& c, std::ostream* out) {
  *out << "r " << c.r1_m << " m and " << c.r2_m << " m at " << c.speed_m_per_s << " m/s";
}

class PairImpact : public ::testing::TestWithParam<PairCase> {};

TEST_P(PairImpact, ContactTimeAndMaxOverlapAreHertzian) {
  const auto [r1, r2, v] = GetParam();
  SimulationOptions o = ElasticFrictionlessOptions();
  const double rho = o.particle_material.density_kg_per_m3;
  const double y = EffectiveYoungModulus(o.particle_material, o.particle_material);
  const double m1 = SphereMass_kg(r1, rho), m2 = SphereMass_kg(r2, rho);
  const double r_eff = r1 * r2 / (r1 + r2), m_eff = m1 * m2 / (m1 + m2);
  const double t_c = HertzContactTime(y, r_eff, m_eff, v);
  const double delta_max = HertzMaxOverlap(y, r_eff, m_eff, v);
  o.time_step_s = t_c / kStepsPerContact;
  const ImpactMeasurement r = MeasurePairImpact(o, r1, r2, v, v * o.time_step_s * 5, 2000);
  ASSERT_TRUE(r.separated);
  std::printf("[measured] pair r=%.2f/%.2f mm v=%.2f m/s: t_c %.4e s (Hertz %.4e, err %+.3f %%), "
              "delta_max %.4e m (Hertz %.4e, err %+.3f %%), e %.6f\n",
              r1 * 1e3, r2 * 1e3, v, r.contact_time_s, t_c, 100 * (r.contact_time_s / t_c - 1),
              r.max_overlap_m, delta_max, 100 * (r.max_overlap_m / delta_max - 1), r.restitution);
  EXPECT_NEAR(r.contact_time_s, t_c, kImpactRelTol * t_c);
  EXPECT_NEAR(r.max_overlap_m, delta_max, kImpactRelTol * delta_max);
  EXPECT_NEAR(r.restitution, 1.0, kImpactRelTol);
}

INSTANTIATE_TEST_SUITE_P(MonoAndPolydisperse, PairImpact,
                         ::testing::Values(PairCase{0.5e-3, 0.5e-3, 0.5}, PairCase{0.5e-3, 0.5e-3, 0.1},
                                           PairCase{0.5e-3, 0.3e-3, 0.5}),
                         [](const auto& info) {
                           std::string name = "r";
                           name += std::to_string(std::lround(info.param.r1_m * 1e6));
                           name += "um_r";
                           name += std::to_string(std::lround(info.param.r2_m * 1e6));
                           name += "um_";
                           name += std::to_string(std::lround(info.param.speed_m_per_s * 100));
                           name += "cm_per_s";
                           return name;
                         });

class Restitution : public ::testing::TestWithParam<double> {};

TEST_P(Restitution, SphereWallBounceHasTheConfiguredCoefficient) {
  const double e = GetParam();
  SimulationOptions o = ElasticFrictionlessOptions();
  o.particle_wall.restitution = e;
  const double v = 0.5;
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  o.time_step_s = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.wall_material),
                                   kRadius_m, m, v) / kStepsPerContact;
  const ImpactMeasurement r = MeasureWallImpact(o, Wall::kBase, kRadius_m, v, v * o.time_step_s * 5, 4000);
  ASSERT_TRUE(r.separated);
  std::printf("[measured] wall restitution: configured %.2f, measured %.5f (err %+.3f %%)\n", e,
              r.restitution, 100 * (r.restitution / e - 1));
  EXPECT_NEAR(r.restitution, e, kImpactRelTol * e);
}

TEST_P(Restitution, SphereSphereBounceHasTheConfiguredCoefficient) {
  const double e = GetParam();
  SimulationOptions o = ElasticFrictionlessOptions();
  o.particle_particle.restitution = e;
  const double v = 0.5;
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  o.time_step_s = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.particle_material),
                                   0.5 * kRadius_m, 0.5 * m, v) / kStepsPerContact;
  const ImpactMeasurement r = MeasurePairImpact(o, kRadius_m, kRadius_m, v, v * o.time_step_s * 5, 4000);
  ASSERT_TRUE(r.separated);
  std::printf("[measured] pair restitution: configured %.2f, measured %.5f (err %+.3f %%)\n", e,
              r.restitution, 100 * (r.restitution / e - 1));
  EXPECT_NEAR(r.restitution, e, kImpactRelTol * e);
}

INSTANTIATE_TEST_SUITE_P(Coefficients, Restitution, ::testing::Values(0.5, 0.8, 0.95),
                         [](const auto& info) {
                           std::string name = "e";  // ("e" + to_string trips GCC 12's -Wrestrict)
                           name += std::to_string(static_cast<int>(std::lround(info.param * 100)));
                           return name;
                         });

// A sphere hitting the base obliquely (gravity off): the per-step contact
// force is force_N of the sphere (normal along z, tangential along x).
struct ObliqueResult {
  double normal_restitution = 0.0;
  double dv_t = 0.0, w_y = 0.0;              // tangential velocity loss, spin gained
  double abs_normal_impulse_N_s = 0.0;       // sum of |F_n| dt over the contact
  double max_coulomb_ratio = 0.0;            // max |F_t| / (mu |F_n|) over the contact
};

ObliqueResult ObliqueWallImpact(double e, double mu, double v_n, double v_t) {
  SimulationOptions o = ElasticFrictionlessOptions();
  o.particle_wall = ContactLaw{e, mu};
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  o.time_step_s = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.wall_material), kRadius_m,
                                   m, v_n) / kStepsPerContact;
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, kRadius_m + 5 * v_n * o.time_step_s), kRadius_m, o.particle_material.density_kg_per_m3);
  p.velocity_m_per_s[0] = Vec3(v_t, 0.0, -v_n);
  Simulation sim(o, std::move(p));
  ObliqueResult r;
  bool touched = false;
  for (int s = 0; s < 4000; ++s) {
    sim.Step();
    const bool touching = sim.Diagnostics().wall_contacts[0] != 0;
    if (touching) {
      const Vec3& f = sim.particles().force_N[0];
      r.abs_normal_impulse_N_s += std::abs(f.z()) * o.time_step_s;
      if (f.z() != 0.0) r.max_coulomb_ratio = std::max(r.max_coulomb_ratio, std::abs(f.x()) / (mu * std::abs(f.z())));
    }
    touched |= touching;
    if (touched && !touching) break;
  }
  EXPECT_TRUE(touched);
  EXPECT_EQ(sim.Diagnostics().wall_contacts[0], 0) << "contact did not end";
  const Vec3 v = sim.particles().velocity_m_per_s[0];
  r.normal_restitution = v.z() / v_n;
  r.dv_t = v_t - v.x();
  r.w_y = sim.particles().angular_velocity_rad_per_s[0].y();
  EXPECT_NEAR(v.y(), 0.0, 1e-12);
  return r;
}

TEST(ObliqueImpact, GrossSlidingTransfersMuTimesTheNormalImpulse) {
  // Steep incidence (v_t / v_n = 2 > 7/2 mu (1 + e) = 0.7): the contact
  // slides throughout, so the tangential impulse is mu times the normal one,
  // m (1 + e) v_n: v_t' = v_t - mu (1 + e) v_n, and the spin w = J_t (r - delta) / I
  // rolls the sphere forward: 5/2 mu (1 + e) v_n / r less the lever's ~1 % (r - delta).
  // e = 1: no damping, so the normal force never turns attractive.
  constexpr double kSlidingImpulseRelTol = 0.005;  // measured 0.000 %
  constexpr double kSpinRelTol = 0.02;             // the lever r - delta averages ~0.99 r
  const double mu = 0.1, e = 1.0, v_n = 0.5, v_t = 1.0;
  const ObliqueResult r = ObliqueWallImpact(e, mu, v_n, v_t);
  const double m = SphereMass_kg(kRadius_m, 950.0);
  const double expected_dv_t = mu * (1 + e) * v_n;
  const double expected_w = 2.5 * expected_dv_t / kRadius_m;
  std::printf("[measured] oblique sliding impact, e %.2f mu %.2f: v_n'/v_n %.5f, dv_t %.5f m/s (mu(1+e)v_n "
              "%.5f, err %+.3f %%), w_y %.2f rad/s (5/2 mu(1+e)v_n/r %.2f, err %+.3f %%), max |F_t|/(mu|F_n|) "
              "%.6f\n",
              e, mu, r.normal_restitution, r.dv_t, expected_dv_t, 100 * (r.dv_t / expected_dv_t - 1), r.w_y,
              expected_w, 100 * (r.w_y / expected_w - 1), r.max_coulomb_ratio);
  EXPECT_NEAR(r.normal_restitution, e, kImpactRelTol * e);
  EXPECT_NEAR(r.dv_t, expected_dv_t, kSlidingImpulseRelTol * expected_dv_t);
  EXPECT_NEAR(r.abs_normal_impulse_N_s, m * (1 + e) * v_n, kImpactRelTol * m * (1 + e) * v_n);
  EXPECT_NEAR(r.w_y, expected_w, kSpinRelTol * expected_w);
  EXPECT_LT(r.w_y, expected_w) << "the lever r - delta is shorter than r";
  EXPECT_LE(r.max_coulomb_ratio, 1.0 + 1e-12);
}

// With damping (e < 1) eq. 4 still bounds the tangential force by
// mu |F_n| at every instant, so the tangential impulse is at most
// mu * sum |F_n| dt. Regression: with the cap on the spring alone, e = 0.5
// gave |F_t| up to ~2 mu |F_n| and a 7.7 % larger tangential impulse.
TEST(ObliqueImpact, DampedSlidingImpactRespectsTheCoulombLimit) {
  for (double e : {0.5, 0.8}) {
    const double mu = 0.1, v_n = 0.5, v_t = 1.0;
    const ObliqueResult r = ObliqueWallImpact(e, mu, v_n, v_t);
    const double m = SphereMass_kg(kRadius_m, 950.0);
    const double bound = mu * r.abs_normal_impulse_N_s / m;  // largest dv_t eq. 4 allows
    std::printf("[measured] oblique sliding impact, e %.2f mu %.2f: dv_t %.5f m/s, mu sum|F_n|dt/m %.5f "
                "(excess %+.2f %%), rigid mu(1+e)v_n %.5f, max |F_t|/(mu|F_n|) %.3f\n",
                e, mu, r.dv_t, bound, 100 * (r.dv_t / bound - 1), mu * (1 + e) * v_n, r.max_coulomb_ratio);
    EXPECT_LE(r.dv_t, bound * (1 + 1e-9)) << "e = " << e;
    EXPECT_LE(r.max_coulomb_ratio, 1.0 + 1e-12) << "e = " << e;
  }
}

TEST(Restitution, DoesNotDependOnImpactSpeed) {
  // Hertz with the damping of eq. 4 (gamma ~ delta^{1/4}) is scale free: e(v) = e.
  SimulationOptions o = ElasticFrictionlessOptions();
  o.particle_wall.restitution = 0.7;
  const double m = SphereMass_kg(kRadius_m, o.particle_material.density_kg_per_m3);
  const double y = EffectiveYoungModulus(o.particle_material, o.wall_material);
  for (double v : {0.05, 1.0}) {
    o.time_step_s = HertzContactTime(y, kRadius_m, m, v) / kStepsPerContact;
    const ImpactMeasurement r = MeasureWallImpact(o, Wall::kBase, kRadius_m, v, v * o.time_step_s * 5, 4000);
    ASSERT_TRUE(r.separated);
    std::printf("[measured] wall restitution at v=%.2f m/s: %.5f (configured 0.70)\n", v, r.restitution);
    EXPECT_NEAR(r.restitution, 0.7, kImpactRelTol * 0.7) << "v = " << v;
  }
}

}  // namespace
}  // namespace tribo::dem
