// The near/far contact field against direct summation.
#include "tribo/dem/contact_field.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/neighbor_list.hpp"

namespace tribo::dem {
namespace {

constexpr double kRadius = 0.5e-3;

// Mean surface charge density of the test walls (the patches get 0.5 to 1.5 times it).
constexpr double kWallSigma_C_per_m2 = 1e-5;

double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

CylinderContainer Box() { return CylinderContainer{0.008, 0.012}; }

// A packed random bed with tribocharged-looking charges (mostly negative,
// 1e-11 C scale) and a charged wall.
struct Bed {
  ParticleArrays particles;
  WallChargeMesh wall{Box(), WallMeshOptions{}};
  explicit Bed(std::uint64_t seed) {
    InsertionOptions o;
    o.count = 600;
    o.radius_min_m = o.radius_max_m = kRadius;
    o.z_max_m = 0.008;
    o.min_gap_m = 1e-5;
    o.seed = seed;
    particles = InsertRandomPacking(o, Box(), 950.0);
    std::mt19937_64 rng(seed);
    for (double& q : particles.charge_C) q = -1e-11 * (0.3 + Uniform(rng)) + (Uniform(rng) < 0.1 ? 1.2e-11 : 0.0);
    auto wall_q = wall.mutable_charge_C();
    for (std::size_t k = 0; k < wall.size(); ++k)
      wall_q[k] = kWallSigma_C_per_m2 * wall.patches()[k].area_m2 * (0.5 + Uniform(rng));
  }
};

Vec3 RandomDirection(std::mt19937_64& rng) {
  const double z = 2.0 * Uniform(rng) - 1.0, phi = 2.0 * kPi * Uniform(rng);
  const double s = std::sqrt(1.0 - z * z);
  return Vec3(s * std::cos(phi), s * std::sin(phi), z);
}

TEST(ContactField, NearSetsHoldEveryParticleWithinTheMargin) {
  Bed bed(11);
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, &bed.wall, 1);
  const double margin = ContactFieldOptions{}.near_margin_m;
  const auto pairs = BruteForcePairs(bed.particles.position_m, bed.particles.radius_m, margin);
  std::size_t entries = 0;
  for (std::size_t i = 0; i < bed.particles.size(); ++i) entries += field.NearParticles(i).size();
  EXPECT_EQ(entries, 2 * pairs.size());  // both directions
  for (const auto& [i, j] : pairs) {
    const auto near = field.NearParticles(i);
    EXPECT_NE(std::find(near.begin(), near.end(), j), near.end()) << i << " " << j;
  }
}

// RMS relative error of the particle field at random contact points (a
// third of the particles, a near partner taken out) against direct
// summation, after a fresh refresh.
double ParticleFieldErrorAtContacts(std::uint64_t seed, const ContactFieldOptions& options) {
  Bed bed(seed);
  ContactField field(Box(), options);
  field.Refresh(bed.particles, &bed.wall, 1);
  std::mt19937_64 rng(seed + 100);
  double err2 = 0.0, ref2 = 0.0;
  for (std::size_t i = 0; i < bed.particles.size(); i += 3) {
    const Vec3 c = bed.particles.position_m[i] + kRadius * RandomDirection(rng);
    const auto near = field.NearParticles(i);
    const std::size_t partner = near.empty() ? kNoSource : near[0];
    const Vec3 ref = DirectField_V_per_m(bed.particles.position_m, bed.particles.charge_C, c, i, partner);
    const Vec3 fast = field.ParticleField_V_per_m(bed.particles, i, c, partner);
    err2 += (fast - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  return std::sqrt(err2 / ref2);
}

TEST(ContactField, ParticleFieldAtContactPointsMatchesDirectSummation) {
  // Fresh refresh, contact points on the sphere surfaces. The far part is
  // expanded to first order about the centre; what is left is second order
  // in r / (distance to the nearest far source) plus the tree's error at its
  // opening angle (0.7, grouped), large in a bed whose charges flip sign from
  // sphere to sphere: measured RMS relative errors 0.77e-2 .. 0.80e-2 over
  // three seeds at the default 1 mm margin (0.99e-2 .. 1.02e-2 with the
  // earlier one walk per particle at 0.6; 1.6e-2 at 0.5 mm with theta 0.4,
  // 6e-2 there without the gradient term). The test allows 1.5e-2.
  for (const std::uint64_t seed : {1u, 2u, 3u})
    EXPECT_LT(ParticleFieldErrorAtContacts(seed, ContactFieldOptions{}), 1.5e-2) << "seed " << seed;
}

TEST(ContactField, ParticleFieldByP3MAtContactPointsMatchesDirectSummation) {
  // The same with the far particle field from P3M (charging.field_solver =
  // "p3m", its contact-field options): what is left is the same first-order
  // expansion about the centre and the mesh's error. Measured 7.9e-3 /
  // 7.7e-3 / 7.8e-3 over the three seeds; the same 1.5e-2 allowed.
  ContactFieldOptions options;
  options.particle_solver = ParticleFieldSolver::kP3M;
  for (const std::uint64_t seed : {1u, 2u, 3u})
    EXPECT_LT(ParticleFieldErrorAtContacts(seed, options), 1.5e-2) << "seed " << seed;
}

TEST(ContactField, WallFieldAtWallContactsMatchesDirectSummation) {
  // Points on the walls under the particles near them (where wall contacts
  // charge) and on the sphere surfaces elsewhere; reference: the patch sum.
  Bed bed(5);
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, &bed.wall, 1);
  std::mt19937_64 rng(7);
  double err2_wall = 0.0, ref2_wall = 0.0, err2_bulk = 0.0, ref2_bulk = 0.0;
  int wall_points = 0, bulk_points = 0;
  for (std::size_t i = 0; i < bed.particles.size(); ++i) {
    const Vec3& x = bed.particles.position_m[i];
    if (!field.NearPatches(i).empty() && x.z() < 2.0 * kRadius) {
      const Vec3 c(x.x(), x.y(), 0.0);
      const double ref = bed.wall.Field_V_per_m(c).z();
      const double fast = field.WallField_V_per_m(bed.wall, i, c).z();
      err2_wall += (fast - ref) * (fast - ref);
      ref2_wall += ref * ref;
      ++wall_points;
    } else {
      const Vec3 c = x + kRadius * RandomDirection(rng);
      const Vec3 ref = bed.wall.Field_V_per_m(c), fast = field.WallField_V_per_m(bed.wall, i, c);
      err2_bulk += (fast - ref).squaredNorm(); ++bulk_points;
      ref2_bulk += ref.squaredNorm();
    }
  }
  ASSERT_GT(wall_points, 20);
  // The normal field at the base (what a base contact feels): the tree's
  // error on the patches (exact squares within 1.5 edges, monopole +
  // quadrupole beyond, in the cells' moments too), measured 7.0e-4 (4.0e-3
  // with patches beyond 8 extents as point charges and out of the cells'
  // quadrupoles; 4.8e-3 with exact squares within 5 extents). Tolerance 1.5x.
  EXPECT_LT(std::sqrt(err2_wall / ref2_wall), 1.05e-3);
  // Elsewhere, relative to sigma/(2 eps0) (the field inside a closed,
  // uniformly charged container nearly cancels, so relative to itself means
  // little): the in-plane field of the patches just outside the near set is
  // not followed; with sigma jumping by +-50 % from patch to patch measured
  // 5.6e-2 of sigma/(2 eps0) (tree at 0.6 inside, 0.4 at the walls).
  const double scale = kWallSigma_C_per_m2 / (2.0 * kVacuumPermittivity_F_per_m);
  EXPECT_LT(std::sqrt(err2_bulk / bulk_points) / scale, 0.1);
}

TEST(ContactField, NearSourcesFollowTheirCurrentPositionsAndCharges) {
  // Only i's near particles carry charge, so the far part vanishes and the
  // field after moving them (less than margin/2) and recharging them must be
  // the direct sum to rounding.
  Bed bed(9);
  const std::size_t i = 300;
  ContactField probe(Box(), ContactFieldOptions{});
  probe.Refresh(bed.particles, &bed.wall, 1);
  const auto near_before = probe.NearParticles(i);
  std::vector<std::uint32_t> near(near_before.begin(), near_before.end());
  ASSERT_GT(near.size(), 3u);
  for (std::size_t k = 0; k < bed.particles.size(); ++k) bed.particles.charge_C[k] = 0.0;
  for (const std::uint32_t j : near) bed.particles.charge_C[j] = -1e-11;
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, nullptr, 1);
  std::mt19937_64 rng(3);
  for (const std::uint32_t j : near) {
    bed.particles.position_m[j] += 0.4 * ContactFieldOptions{}.near_margin_m * 0.5 * RandomDirection(rng);
    bed.particles.charge_C[j] = -2e-11 * Uniform(rng);
  }
  const Vec3 c = bed.particles.position_m[i] + kRadius * Vec3::UnitX();
  const Vec3 ref = DirectField_V_per_m(bed.particles.position_m, bed.particles.charge_C, c, i, near[0]);
  const Vec3 fast = field.ParticleField_V_per_m(bed.particles, i, c, near[0]);
  EXPECT_LT((fast - ref).norm(), 1e-6 * ref.norm());
}

TEST(ContactField, ARefreshThatKeepsTheNearSetsGivesTheFieldOfAFreshOne) {
  // A charge-only refresh (keep_particle_near_sets) after the particles
  // moved (less than the margin) and were recharged: its near sets are those
  // made before the move, its far field is the solver's now, less those near
  // particles. The field at contact points must match direct summation as
  // closely as after a fresh refresh, for both solvers. Measured RMS
  // relative errors: kept 7.7e-3 (Barnes-Hut) / 7.8e-3 (P3M), fresh 7.4e-3 /
  // 7.6e-3; the test allows 1.5e-2, as for the fresh refresh above.
  for (const ParticleFieldSolver solver : {ParticleFieldSolver::kBarnesHut, ParticleFieldSolver::kP3M}) {
    ContactFieldOptions options;
    options.particle_solver = solver;
    Bed bed(21);
    ContactField kept(Box(), options);
    kept.Refresh(bed.particles, &bed.wall, 1);
    const auto near_before = kept.NearParticles(77);
    const std::vector<std::uint32_t> near77(near_before.begin(), near_before.end());
    std::mt19937_64 rng(5);
    for (std::size_t k = 0; k < bed.particles.size(); ++k) {
      bed.particles.position_m[k] += 0.2 * options.near_margin_m * RandomDirection(rng);
      bed.particles.charge_C[k] *= 1.0 + Uniform(rng);
    }
    ContactField::Parts charges{true, false};
    charges.keep_particle_near_sets = true;
    kept.Refresh(bed.particles, &bed.wall, 1, charges);
    const auto near_after = kept.NearParticles(77);
    EXPECT_TRUE(std::equal(near_after.begin(), near_after.end(), near77.begin(), near77.end()));
    ContactField fresh(Box(), options);
    fresh.Refresh(bed.particles, &bed.wall, 1);
    double err_kept = 0.0, err_fresh = 0.0, ref2 = 0.0;
    for (std::size_t i = 0; i < bed.particles.size(); i += 3) {
      const Vec3 c = bed.particles.position_m[i] + kRadius * RandomDirection(rng);
      const Vec3 ref = DirectField_V_per_m(bed.particles.position_m, bed.particles.charge_C, c, i, kNoSource);
      err_kept += (kept.ParticleField_V_per_m(bed.particles, i, c) - ref).squaredNorm();
      err_fresh += (fresh.ParticleField_V_per_m(bed.particles, i, c) - ref).squaredNorm();
      ref2 += ref.squaredNorm();
    }
    EXPECT_LT(std::sqrt(err_kept / ref2), 1.5e-2) << static_cast<int>(solver);
    EXPECT_LT(std::sqrt(err_fresh / ref2), 1.5e-2) << static_cast<int>(solver);
  }
}

TEST(ContactField, KeptNearSetsAgeFromWhereTheyWereMade) {
  // Near sets kept over a charge-only refresh are stale once the particles
  // have moved a margin since they were made, not since that refresh: one
  // particle moved 0.6 margin before the refresh and 0.6 after must make
  // the particle part stale (each move alone does not).
  Bed bed(22);
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, &bed.wall, 1);
  const double margin = ContactFieldOptions{}.near_margin_m;
  bed.particles.position_m[100] += 0.6 * margin * Vec3::UnitX();
  EXPECT_FALSE(field.StaleParts(bed.particles, 0.0).particles);
  ContactField::Parts charges{true, false};
  charges.keep_particle_near_sets = true;
  field.Refresh(bed.particles, &bed.wall, 1, charges);
  bed.particles.position_m[100] += 0.6 * margin * Vec3::UnitX();
  EXPECT_TRUE(field.StaleParts(bed.particles, 0.0).particles);
  // A refresh that makes the near sets anew starts the count again.
  field.Refresh(bed.particles, &bed.wall, 1, ContactField::Parts{true, false});
  bed.particles.position_m[100] += 0.6 * margin * Vec3::UnitX();
  EXPECT_FALSE(field.StaleParts(bed.particles, 0.0).particles);
}

TEST(ContactField, CentreFieldsForTheForcesHoldTheNearPatches) {
  // The wall trees leave the near patches out; with centre_fields (the
  // electrostatic forces) they are added back at the centres. Against the
  // patch sum plus direct summation over the other particles, over the
  // particles that have near patches: measured RMS relative error 2.0e-3
  // (the trees' error, with the particles' at theta 0.7); allowed 5e-3.
  // Without the patches added back it would be wrong by their field, 0.49
  // of the whole here, which the second check shows to be large.
  Bed bed(23);
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, &bed.wall, 1);
  double err2 = 0.0, ref2 = 0.0, near2 = 0.0;
  int counted = 0;
  for (std::size_t i = 0; i < bed.particles.size(); ++i) {
    if (field.NearPatches(i).empty()) continue;
    const Vec3& x = bed.particles.position_m[i];
    const Vec3 ref = DirectField_V_per_m(bed.particles.position_m, bed.particles.charge_C, x, i) + bed.wall.Field_V_per_m(x);
    Vec3 near = Vec3::Zero();
    for (const std::uint32_t k : field.NearPatches(i)) near += bed.wall.PatchField_V_per_m(k, x);
    err2 += (field.CentreField_V_per_m(i) - ref).squaredNorm();
    ref2 += ref.squaredNorm();
    near2 += near.squaredNorm();
    ++counted;
  }
  ASSERT_GT(counted, 50);
  EXPECT_LT(std::sqrt(err2 / ref2), 5e-3);
  EXPECT_GT(std::sqrt(near2 / ref2), 0.1);
}

TEST(ContactField, OwnPatchGivesSigmaOverTwoEpsilonAtABaseContact) {
  // A sphere resting on the base, one charged patch under it: E_z at the
  // contact point is sigma / (2 eps0) (to the patch formula's rounding).
  const CylinderContainer box = Box();
  WallChargeMesh wall(box, WallMeshOptions{});
  ParticleArrays p;
  const Vec3 x(0.0031, 0.0017, kRadius);
  p.Add(x, kRadius, 950.0);
  const Vec3 c(x.x(), x.y(), 0.0);
  const std::size_t k = wall.PatchAt(Wall::kBase, c);
  wall.Deposit(k, 3e-11);
  ContactField field(box, ContactFieldOptions{});
  field.Refresh(p, &wall, 1);
  const auto patches = field.NearPatches(0);
  EXPECT_TRUE(std::binary_search(patches.begin(), patches.end(), static_cast<std::uint32_t>(k)));
  const double sigma = 3e-11 / wall.patches()[k].area_m2;
  const double e_z = field.WallField_V_per_m(wall, 0, c).z();
  EXPECT_NEAR(e_z, sigma / (2.0 * kVacuumPermittivity_F_per_m), 1e-9 * sigma / kVacuumPermittivity_F_per_m);
}

TEST(ContactField, WallFieldAlongTheNormalIsTheWallFieldsComponent) {
  // At base contacts (the near patches of the base skip their squares) and
  // in the bulk, WallFieldAlong_V_per_m is WallField_V_per_m . direction
  // (tolerance 1e-5 of sigma / (2 eps0): the square's formula takes a point
  // on its plane 1e-9 half-edges in front, which leaves ~1e-9 h / (pi delta)
  // of sigma / (2 eps0) at a distance delta outside its edge, where the
  // skipped square gives the limit on the plane, 0; measured up to 1.3e-6
  // at one point 0.1 um from an edge, 3e-8 elsewhere).
  Bed bed(5);
  ContactField field(Box(), ContactFieldOptions{});
  field.Refresh(bed.particles, &bed.wall, 1);
  const double scale = kWallSigma_C_per_m2 / (2.0 * kVacuumPermittivity_F_per_m);
  int base_points = 0;
  for (std::size_t i = 0; i < bed.particles.size(); ++i) {
    const Vec3& x = bed.particles.position_m[i];
    const bool at_base = !field.NearPatches(i).empty() && x.z() < 2.0 * kRadius;
    const Vec3 c = at_base ? Vec3(x.x(), x.y(), 0.0) : Vec3(x + Vec3(0.0, 0.0, -kRadius));
    base_points += at_base ? 1 : 0;
    for (const Vec3& dir : {Vec3(-Vec3::UnitZ()), Vec3(0.6, 0.0, -0.8)}) {
      EXPECT_NEAR(field.WallFieldAlong_V_per_m(bed.wall, i, c, dir), field.WallField_V_per_m(bed.wall, i, c).dot(dir),
                  1e-5 * scale)
          << i;
    }
  }
  EXPECT_GT(base_points, 20);
}

TEST(ContactField, RejectsANonPositiveMargin) {
  ContactFieldOptions o;
  o.near_margin_m = 0.0;
  EXPECT_NE(o.Validate().find("charging.near_field_margin_m must be > 0"), std::string::npos);
}

TEST(ContactField, TwoThreadsGiveTheSameCacheAsOne) {
  // The near sets and anchors are gathered per thread and joined in order,
  // the trees' (and P3M's) targets are independent: the cache must not
  // depend on the thread count (600 particles: above the threading threshold).
  Bed bed(12);
  for (const ParticleFieldSolver solver : {ParticleFieldSolver::kBarnesHut, ParticleFieldSolver::kP3M}) {
    ContactFieldOptions options;
    options.particle_solver = solver;
    ContactField one(Box(), options), two(Box(), options);
    one.Refresh(bed.particles, &bed.wall, 1);
    two.Refresh(bed.particles, &bed.wall, 2);
    std::mt19937_64 rng(4);
    for (std::size_t i = 0; i < bed.particles.size(); ++i) {
      const auto a = one.NearParticles(i), b = two.NearParticles(i);
      ASSERT_TRUE(std::equal(a.begin(), a.end(), b.begin(), b.end())) << i;
      const auto pa = one.NearPatches(i), pb = two.NearPatches(i);
      ASSERT_TRUE(std::equal(pa.begin(), pa.end(), pb.begin(), pb.end())) << i;
      const Vec3 c = bed.particles.position_m[i] + kRadius * RandomDirection(rng);
      ASSERT_EQ(one.ParticleField_V_per_m(bed.particles, i, c), two.ParticleField_V_per_m(bed.particles, i, c)) << i;
      ASSERT_EQ(one.WallField_V_per_m(bed.wall, i, c), two.WallField_V_per_m(bed.wall, i, c)) << i;
    }
  }
}

}  // namespace
}  // namespace tribo::dem
