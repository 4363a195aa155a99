// The P3M field against direct summation: random beds (charges as targets
// and other points), gradients, a pair of charges, skipped sources, the
// charges' fields of themselves, thread-count independence and bad input.
#include "tribo/dem/p3m_field.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/field_solver.hpp"

namespace tribo::dem {
namespace {

constexpr double kK = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);

double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// n charges in a 30 x 30 x 10 mm slab (the 4k bed's density at n = 4000):
// mostly negative, as in a tribocharged bed, or (neutral) of both signs
// summing to about zero.
void RandomSlab(std::uint64_t seed, int n, std::vector<Vec3>& x, std::vector<double>& q, bool neutral = false) {
  std::mt19937_64 rng(seed);
  x.resize(n);
  q.resize(n);
  for (int k = 0; k < n; ++k) {
    x[k] = Vec3(0.03 * Uniform(rng) - 0.015, 0.03 * Uniform(rng) - 0.015, 0.01 * Uniform(rng));
    q[k] = neutral ? 2e-11 * (Uniform(rng) - 0.5) : -1e-11 * (0.2 + Uniform(rng)) + (k % 7 == 0 ? 1.5e-11 : 0.0);
  }
}

// RMS over the targets of |fast - direct| against RMS |direct|.
double RmsRelativeError(const std::vector<Vec3>& x, const std::vector<double>& q, std::span<const Vec3> targets,
                        std::span<const Vec3> fast, bool targets_are_sources) {
  double err2 = 0, ref2 = 0;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Vec3 ref = DirectField_V_per_m(x, q, targets[k], targets_are_sources ? k : kNoSource);
    err2 += (fast[k] - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  return std::sqrt(err2 / ref2);
}

class P3MAccuracy : public ::testing::TestWithParam<int> {};

TEST_P(P3MAccuracy, RelativeErrorBelow1e3AtTheChargesOfRandomBeds) {
  // Tolerance 1e-3 (issue) on the RMS field at the charges, default options.
  // Measured 1.1e-4 / 1.9e-4 / 4.5e-4 (mostly negative) and 8.9e-5 / 1.9e-4 /
  // 5.0e-4 (neutral) over the three seeds.
  for (const bool neutral : {false, true}) {
    std::vector<Vec3> x;
    std::vector<double> q;
    RandomSlab(static_cast<std::uint64_t>(GetParam()), 3000, x, q, neutral);
    P3MField p3m(P3MField::Options{});
    p3m.Build(x, q);
    std::vector<Vec3> e(x.size());
    p3m.FieldsAt(x, e, {}, true);
    EXPECT_LT(RmsRelativeError(x, q, x, e, true), 1e-3) << (neutral ? "neutral" : "mostly negative");
  }
}

INSTANTIATE_TEST_SUITE_P(Seeds, P3MAccuracy, ::testing::Values(1, 2, 3));

TEST(P3M, FieldsAtOtherPointsMatchDirectSummation) {
  // Targets inside the slab and up to 10 mm outside it (the mesh covers them
  // when given to Build). Measured RMS relative error 4.6e-4.
  std::vector<Vec3> x, targets;
  std::vector<double> q, unused;
  RandomSlab(6, 2500, x, q);
  RandomSlab(7, 1500, targets, unused);
  for (std::size_t k = 0; k < targets.size(); k += 3) targets[k] *= 1.6;
  P3MField p3m(P3MField::Options{});
  p3m.Build(x, q, targets);
  std::vector<Vec3> e(targets.size());
  p3m.FieldsAt(targets, e, {}, false);
  EXPECT_LT(RmsRelativeError(x, q, targets, e, false), 1e-3);
}

TEST(P3M, GradientMatchesDirectSummation) {
  // dE_a/dx_b at the charges: the pairs' exactly, the mesh's from the
  // B-splines' second derivatives. Measured RMS relative error 1.4e-4 (the
  // gradient is dominated by the nearest charges, summed exactly).
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(4, 3000, x, q);
  P3MField p3m(P3MField::Options{});
  p3m.Build(x, q);
  std::vector<Vec3> e(x.size());
  std::vector<Eigen::Matrix3d> g(x.size());
  p3m.FieldsAt(x, e, g, true);
  double err2 = 0, ref2 = 0;
  for (std::size_t k = 0; k < x.size(); k += 7) {
    Eigen::Matrix3d ref = Eigen::Matrix3d::Zero();
    for (std::size_t j = 0; j < x.size(); ++j) {
      if (j == k) continue;
      const Vec3 d = x[k] - x[j];
      const double d2 = d.squaredNorm();
      ref += kK * q[j] / (d2 * std::sqrt(d2)) * (Eigen::Matrix3d::Identity() - (3.0 / d2) * d * d.transpose());
    }
    err2 += (g[k] - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  EXPECT_LT(std::sqrt(err2 / ref2), 1e-3);
}

TEST(P3M, CoulombFieldOfOneChargeAtAllDistances) {
  // The field of a lone charge against Coulomb's law from 0.3 to 30 mesh
  // spacings (h = 1 mm, so sigma = 1 mm and r_c = 3.5 mm at the defaults).
  // Within r_c the pair sum is exact but for the mesh's error; just beyond
  // it the truncated short-range part, S(u_c) = erfc(u_c) + 2 u_c
  // exp(-u_c^2) / sqrt(pi) of the field (6.6e-3), is missing. Allowed: that
  // plus 1e-3 everywhere (measured worst 5.0e-3, just beyond r_c), and 2e-4
  // from three cutoffs on (measured worst 1.3e-5).
  P3MField::Options options;
  options.mesh_spacing_m = 1e-3;
  const double uc = options.cutoff_in_sigmas / std::sqrt(2.0);
  const double truncation = std::erfc(uc) + 2.0 * uc * std::exp(-uc * uc) / std::sqrt(kPi);
  const double cutoff = options.cutoff_in_sigmas * options.sigma_in_spacings * options.mesh_spacing_m;
  const std::vector<Vec3> x = {Vec3(0.00031, 0.00017, 0.00043)};
  const std::vector<double> q = {1e-11};
  double worst = 0.0, worst_far = 0.0;
  for (const double r : {0.3e-3, 0.7e-3, 1e-3, 1.5e-3, 2e-3, 3e-3, 3.6e-3, 5e-3, 8e-3, 1.3e-2, 3e-2}) {
    for (const Vec3& direction : {Vec3(1, 0, 0), Vec3(0.6, 0.48, 0.64), Vec3(-0.3, 0.9, -0.2)}) {
      const std::vector<Vec3> target = {x[0] + r * direction.normalized()};
      P3MField p3m(options);
      p3m.Build(x, q, target);
      const Vec3 e = p3m.FieldAt(target[0]);
      const Vec3 ref = DirectField_V_per_m(x, q, target[0]);
      const double error = (e - ref).norm() / ref.norm();
      worst = std::max(worst, error);
      if (r >= 3.0 * cutoff) worst_far = std::max(worst_far, error);
    }
  }
  EXPECT_LT(worst, truncation + 1e-3);
  EXPECT_LT(worst_far, 2e-4);
  // The force on a second charge 5 mm away, F = q1 q2 / (4 pi eps0 d^2),
  // and its sign (measured 4.8e-5 off).
  const std::vector<Vec3> pair = {Vec3(0, 0, 0), Vec3(0.003, 0.004, 0)};
  const std::vector<double> charges = {2e-12, -3e-12};
  P3MField p3m(options);
  p3m.Build(pair, charges);
  const Vec3 force = charges[1] * p3m.FieldAt(pair[1], 1);
  const double expected = kK * 2e-12 * 3e-12 / (0.005 * 0.005);
  EXPECT_NEAR(force.norm(), expected, 1e-3 * expected);
  EXPECT_LT(force.dot(pair[1] - pair[0]), 0.0);  // opposite charges attract
}

TEST(P3M, SkipsTheGivenSources) {
  // FieldAt(x, a, b) takes sources a and b out: their pair part as summed,
  // their mesh part as the analytic long-range field it stands for, or at
  // a source's own position its mesh field there exactly. Against a mesh
  // built without them (same mesh): the difference is the mesh's error for
  // the skipped charges' long-range part, a few 1e-3 of a charge's field a
  // few spacings away (see above; here 3.5 spacings: measured 1.8e-3 of the
  // skipped charges' field at the probe, 5e-3 allowed) and, at a source's
  // own position, the self-field table's (measured 8.7e-6 of the field
  // there, 1e-4 allowed).
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(13, 400, x, q);
  P3MField::Options options;
  options.mesh_spacing_m = 2e-3;  // the same mesh for all (auto spacing follows the number of charges)
  P3MField all(options), without(options);
  all.Build(x, q);
  std::vector<double> q_without = q;
  q_without[0] = q_without[1] = 0.0;  // zero charges still span the mesh
  without.Build(x, q_without);
  const Vec3 probe = 0.5 * (x[0] + x[1]) + Vec3(1e-4, 0, 0);
  const Vec3 skipped = DirectField_V_per_m(x, q, probe) - DirectField_V_per_m(x, q, probe, 0, 1);
  EXPECT_LT((all.FieldAt(probe, 0, 1) - without.FieldAt(probe)).norm(), 5e-3 * skipped.norm());
  std::vector<double> q_without_1 = q;
  q_without_1[1] = 0.0;
  P3MField without_1(options);
  without_1.Build(x, q_without_1);
  const Vec3 at_source = without_1.FieldAt(x[1]);
  EXPECT_LT((all.FieldAt(x[1], 1) - at_source).norm(), 1e-4 * at_source.norm());
}

TEST(P3M, SkippingAFarSourceOrOneSourceTwice) {
  // A skipped source 40 sigma away (its long-range part taken out
  // analytically: the short-range factor there underflows to 0, not to
  // garbage; measured 1.5e-4 of the field left there), and the same source
  // given as both skips (taken out once).
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(14, 400, x, q);
  P3MField::Options options;
  options.mesh_spacing_m = 1e-3;
  const Vec3 far = x[0] + Vec3(0.04, 0, 0);
  const std::vector<Vec3> cover = {far};
  P3MField p3m(options);
  p3m.Build(x, q, cover);
  const Vec3 ref = DirectField_V_per_m(x, q, far, 0);
  EXPECT_LT((p3m.FieldAt(far, 0) - ref).norm(), 1e-3 * ref.norm());
  const Vec3 probe = x[5] + Vec3(3e-4, 0, 0);
  EXPECT_EQ(p3m.FieldAt(probe, 5, 5), p3m.FieldAt(probe, 5));
}

TEST(P3M, AFailedBuildLeavesAUsableInstance) {
  // A mesh too large for the limit throws (NumericalError, with the
  // spacing and box); the instance is then as new: points are off its mesh,
  // and the next Build gives the fields of a fresh instance.
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(15, 500, x, q);
  P3MField::Options options;
  options.mesh_spacing_m = 1e-3;
  P3MField p3m(options), fresh(options);
  p3m.Build(x, q);  // kernels kept for this spacing
  std::vector<Vec3> spread = x;
  spread[0] = Vec3(-10.0, -10.0, 0.0);
  EXPECT_THROW(p3m.Build(spread, q), NumericalError);
  EXPECT_THROW(p3m.FieldAt(x[1]), std::out_of_range);
  p3m.Build(x, q);
  fresh.Build(x, q);
  std::vector<Vec3> a(x.size()), b(x.size());
  p3m.FieldsAt(x, a, {}, true);
  fresh.FieldsAt(x, b, {}, true);
  for (std::size_t k = 0; k < x.size(); ++k) ASSERT_EQ(a[k], b[k]) << k;
}

TEST(P3M, ALoneChargeFeelsNoFieldOfItsOwn) {
  // The mesh gives a charge a field at its own position (the mesh is not
  // translation invariant below a spacing); as a source it is subtracted,
  // from a table over its offsets from the mesh. Measured before the
  // subtraction up to 3.7e-3 of q / (4 pi eps0 h^2), after it 2.3e-4 (the
  // table's trilinear interpolation); 5e-4 allowed.
  P3MField::Options options;
  options.mesh_spacing_m = 1e-3;
  std::mt19937_64 rng(3);
  double worst_kept = 0.0, worst_left = 0.0;
  for (int i = 0; i < 40; ++i) {
    // The uncharged points set the mesh's box, so the charge's offsets from
    // the mesh vary.
    const std::vector<Vec3> x = {1e-3 * Vec3(Uniform(rng), Uniform(rng), Uniform(rng)), Vec3(0.01, 0.01, 0.01),
                                 Vec3(-0.002, -0.002, -0.002)};
    const std::vector<double> q = {1e-11, 0.0, 0.0};
    P3MField p3m(options);
    p3m.Build(x, q);
    std::vector<Vec3> as_source(3), as_point(3);
    p3m.FieldsAt(x, as_source, {}, true);
    p3m.FieldsAt(x, as_point, {}, false);
    worst_left = std::max(worst_left, as_source[0].norm());
    worst_kept = std::max(worst_kept, as_point[0].norm());
  }
  const double scale = kK * 1e-11 / (1e-3 * 1e-3);
  EXPECT_LT(worst_left, 5e-4 * scale);
  EXPECT_GT(worst_kept, 1e-3 * scale);  // there was something to subtract
}

TEST(P3M, FieldsDoNotDependOnTheThreadCount) {
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(8, 4000, x, q);
  P3MField one(P3MField::Options{}), two(P3MField::Options{});
  one.Build(x, q, {}, 1);
  two.Build(x, q, {}, 2);
  std::vector<Vec3> e1(x.size()), e2(x.size());
  std::vector<Eigen::Matrix3d> g1(x.size()), g2(x.size());
  one.FieldsAt(x, e1, g1, true, 1);
  two.FieldsAt(x, e2, g2, true, 2);
  for (std::size_t k = 0; k < x.size(); ++k) {
    ASSERT_EQ(e1[k], e2[k]) << k;
    ASSERT_EQ(g1[k], g2[k]) << k;
  }
}

TEST(P3M, KeepsItsKernelForTheSameMesh) {
  // A second Build on the same mesh reuses the kernel's transform and gives
  // the same fields as a new instance.
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(11, 1500, x, q);
  std::vector<double> q2(q.size());
  for (std::size_t k = 0; k < q.size(); ++k) q2[k] = (k % 3 == 0 ? 2.0 : -0.5) * q[k];
  P3MField::Options options;
  options.mesh_spacing_m = 1.5e-3;
  P3MField reused(options);
  reused.Build(x, q2);
  reused.Build(x, q);
  P3MField fresh(options);
  fresh.Build(x, q);
  std::vector<Vec3> a(x.size()), b(x.size());
  reused.FieldsAt(x, a, {}, true);
  fresh.FieldsAt(x, b, {}, true);
  for (std::size_t k = 0; k < x.size(); ++k) ASSERT_EQ(a[k], b[k]) << k;
}

TEST(P3M, NoChargesGiveNoField) {
  const std::vector<Vec3> x = {Vec3(0, 0, 0), Vec3(0.01, 0, 0)};
  const std::vector<double> q = {0.0, 0.0};
  P3MField p3m(P3MField::Options{});
  p3m.Build(x, q);
  std::vector<Vec3> e(2);
  p3m.FieldsAt(x, e, {}, true);
  EXPECT_EQ(e[0], Vec3::Zero());
  EXPECT_EQ(e[1], Vec3::Zero());
}

TEST(P3M, RefusesPointsOffTheMeshAndBadOptions) {
  const std::vector<Vec3> x = {Vec3(0, 0, 0), Vec3(0.01, 0, 0)};
  const std::vector<double> q = {1e-12, -1e-12};
  P3MField p3m(P3MField::Options{});
  p3m.Build(x, q);
  EXPECT_THROW(p3m.FieldAt(Vec3(0.5, 0, 0)), std::out_of_range);
  P3MField::Options bad;
  bad.order = 9;
  try {
    P3MField rejected(bad);
    FAIL() << "order 9 accepted";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "p3m.order must be in [3, 7]; got 9");
  }
  bad = P3MField::Options{};
  bad.cutoff_in_sigmas = 1.0;
  EXPECT_EQ(bad.Validate(), "p3m.cutoff_in_sigmas must be in [2, 8]; got 1");
}

}  // namespace
}  // namespace tribo::dem
