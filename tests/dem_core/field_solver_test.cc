// The Barnes-Hut field against direct summation, and Coulomb's law.
#include "tribo/dem/field_solver.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "tribo/dem/charge_transfer.hpp"

namespace tribo::dem {
namespace {

double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

TEST(DirectField, CoulombForceBetweenTwoCharges) {
  // Exact to rounding: F = q1 q2 / (4 pi eps0 d^2) along the line.
  const std::vector<Vec3> x = {Vec3(0, 0, 0), Vec3(0.003, 0.004, 0)};
  const std::vector<double> q = {2e-12, -3e-12};
  const Vec3 e_at_1 = DirectField_V_per_m(x, q, x[1], 1);
  const Vec3 force = q[1] * e_at_1;
  const double expected = 2e-12 * 3e-12 / (4 * kPi * kVacuumPermittivity_F_per_m * 0.005 * 0.005);
  EXPECT_NEAR(force.norm(), expected, 1e-12 * expected);
  EXPECT_LT(force.dot(x[1] - x[0]), 0.0);  // opposite charges attract
}

class BarnesHutAccuracy : public ::testing::TestWithParam<int> {};

TEST_P(BarnesHutAccuracy, RelativeErrorBelow1e3OnRandomBeds) {
  // Tolerance 1e-3 (issue) on the RMS field over the targets, default theta (0.4).
  std::mt19937_64 rng(static_cast<std::uint64_t>(GetParam()));
  const int n = 2000;
  std::vector<Vec3> x(n);
  std::vector<double> q(n);
  for (int k = 0; k < n; ++k) {
    x[k] = Vec3(0.03 * Uniform(rng) - 0.015, 0.03 * Uniform(rng) - 0.015, 0.01 * Uniform(rng));
    // Mostly negative charges, as in a tribocharged bed, with some spread.
    q[k] = -1e-11 * (0.2 + Uniform(rng)) + (k % 7 == 0 ? 1.5e-11 : 0.0);
  }
  BarnesHutField tree(BarnesHutField::Options{});
  tree.Build(x, q);
  double err2 = 0, ref2 = 0;
  for (int k = 0; k < n; k += 5) {
    const Vec3 ref = DirectField_V_per_m(x, q, x[k], static_cast<std::size_t>(k));
    const Vec3 fast = tree.FieldAt(x[k], static_cast<std::size_t>(k));
    err2 += (fast - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  EXPECT_LT(std::sqrt(err2 / ref2), 1e-3);
}

INSTANTIATE_TEST_SUITE_P(Seeds, BarnesHutAccuracy, ::testing::Values(1, 2, 3));

// A slab of mostly negative charges, as in the accuracy test above; every
// `zero_every`-th charge zero (0: none).
void RandomSlab(std::uint64_t seed, int n, std::vector<Vec3>& x, std::vector<double>& q, int zero_every = 0) {
  std::mt19937_64 rng(seed);
  x.resize(n);
  q.resize(n);
  for (int k = 0; k < n; ++k) {
    x[k] = Vec3(0.03 * Uniform(rng) - 0.015, 0.03 * Uniform(rng) - 0.015, 0.01 * Uniform(rng));
    q[k] = -1e-11 * (0.2 + Uniform(rng)) + (k % 7 == 0 ? 1.5e-11 : 0.0);
    if (zero_every > 0 && k % zero_every == 0) q[k] = 0.0;
  }
}

// dE_a/dx_b at x of all charges but `skip`, by direct summation.
Eigen::Matrix3d DirectGradient(const std::vector<Vec3>& x, const std::vector<double>& q, const Vec3& at,
                               std::size_t skip) {
  Eigen::Matrix3d g = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (k == skip) continue;
    const Vec3 d = at - x[k];
    const double d2 = d.squaredNorm();
    g += q[k] / (d2 * std::sqrt(d2)) * (Eigen::Matrix3d::Identity() - (3.0 / d2) * d * d.transpose());
  }
  return g / (4.0 * kPi * kVacuumPermittivity_F_per_m);
}

TEST(BarnesHut, GroupedFieldsAtTheChargesMatchDirectSummation) {
  // FieldsAt with the charges as targets walks the tree once per group of
  // up to group_size charges; its opening test is stricter than one walk
  // per target, so the same 1e-3 (issue) holds at the default theta. Some
  // charges are zero (not in the tree: their targets are done one by one).
  // Measured RMS relative errors 3.0e-4 / 2.4e-4 (field) over the two seeds.
  // The gradient of a multipole cell comes from its monopole and dipole
  // only, but the near sources dominate it: measured 1.2e-4 / 4.5e-5, the
  // test allows 1e-3.
  for (const std::uint64_t seed : {4u, 5u}) {
    std::vector<Vec3> x;
    std::vector<double> q;
    RandomSlab(seed, 3000, x, q, 13);
    BarnesHutField tree(BarnesHutField::Options{});
    tree.Build(x, q);
    std::vector<Vec3> e(x.size());
    std::vector<Eigen::Matrix3d> g(x.size());
    tree.FieldsAt(x, e, g, true);
    double err2 = 0, ref2 = 0, gerr2 = 0, gref2 = 0;
    for (std::size_t k = 0; k < x.size(); k += 7) {
      const Vec3 ref = DirectField_V_per_m(x, q, x[k], k);
      err2 += (e[k] - ref).squaredNorm();
      ref2 += ref.squaredNorm();
      const Eigen::Matrix3d gref = DirectGradient(x, q, x[k], k);
      gerr2 += (g[k] - gref).squaredNorm();
      gref2 += gref.squaredNorm();
    }
    EXPECT_LT(std::sqrt(err2 / ref2), 1e-3) << "seed " << seed;
    EXPECT_LT(std::sqrt(gerr2 / gref2), 1e-3) << "seed " << seed;
  }
}

TEST(BarnesHut, GroupedFieldsAtOtherPointsMatchDirectSummation) {
  // Targets that are not the sources are grouped by an octree of their own
  // (measured RMS relative error 2.9e-4).
  std::vector<Vec3> x, targets;
  std::vector<double> q, unused;
  RandomSlab(6, 2500, x, q);
  RandomSlab(7, 1500, targets, unused);
  BarnesHutField tree(BarnesHutField::Options{});
  tree.Build(x, q);
  std::vector<Vec3> e(targets.size());
  tree.FieldsAt(targets, e, {}, false);
  double err2 = 0, ref2 = 0;
  for (std::size_t k = 0; k < targets.size(); k += 3) {
    const Vec3 ref = DirectField_V_per_m(x, q, targets[k]);
    err2 += (e[k] - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  EXPECT_LT(std::sqrt(err2 / ref2), 1e-3);
}

TEST(BarnesHut, GroupedFieldsDoNotDependOnTheThreadCount) {
  std::vector<Vec3> x;
  std::vector<double> q;
  RandomSlab(8, 4000, x, q, 17);
  BarnesHutField tree(BarnesHutField::Options{});
  tree.Build(x, q);
  std::vector<Vec3> e1(x.size()), e2(x.size());
  std::vector<Eigen::Matrix3d> g1(x.size()), g2(x.size());
  tree.FieldsAt(x, e1, g1, true, nullptr, 1);
  tree.FieldsAt(x, e2, g2, true, nullptr, 2);
  for (std::size_t k = 0; k < x.size(); ++k) {
    ASSERT_EQ(e1[k], e2[k]) << k;
    ASSERT_EQ(g1[k], g2[k]) << k;
  }
}

TEST(BarnesHut, GroupedFieldsUseTheExtendedSourcesOwnFieldClose) {
  // Extended sources reached one by one and within 8 extents of a target
  // use the given field (here a point charge's plus a constant marker); the
  // grouped walk decides that target by target as the single-target walk
  // does. At theta 0.1 no cell used as a multipole holds a source within 8
  // extents (it is beyond 10 edges >= 10 extents), so both walks give the
  // marker to the same sources and agree to the tree's accuracy otherwise
  // (measured: 538 of 600 targets with markers, RMS difference 1.4e-6).
  std::vector<Vec3> x, targets;
  std::vector<double> q, unused;
  RandomSlab(9, 1500, x, q);
  RandomSlab(10, 600, targets, unused);
  const std::vector<double> extent(x.size(), 2e-4);
  const Vec3 marker(1e3, 0, 0);
  const BarnesHutField::ExtendedSourceField own = [&](std::size_t k, const Vec3& at) {
    const Vec3 d = at - x[k];
    return Vec3(q[k] / (4.0 * kPi * kVacuumPermittivity_F_per_m * d.squaredNorm() * d.norm()) * d + marker);
  };
  BarnesHutField tree(BarnesHutField::Options{0.1, 8, 32});
  tree.Build(x, q, extent);
  std::vector<Vec3> grouped(targets.size());
  tree.FieldsAt(targets, grouped, {}, false, &own);
  double err2 = 0, ref2 = 0;
  int with_marker = 0;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Vec3 single = tree.FieldAt(targets[k], kNoSource, kNoSource, &own);
    err2 += (grouped[k] - single).squaredNorm();
    ref2 += single.squaredNorm();
    // The number of markers (sources within 8 extents) is the same in both.
    const double markers = std::round((single - DirectField_V_per_m(x, q, targets[k])).x() / marker.x());
    with_marker += markers > 0 ? 1 : 0;
    EXPECT_NEAR((grouped[k] - single).x(), 0.0, 0.5 * marker.x()) << k;
  }
  EXPECT_GT(with_marker, 100);
  EXPECT_LT(std::sqrt(err2 / ref2), 1e-5);
}

// Rows of sources within `reach` of each point (ascending), as CSR.
void SourcesWithin(const std::vector<Vec3>& sources, const std::vector<Vec3>& points, double reach,
                   std::vector<std::uint32_t>& row_begin, std::vector<std::uint32_t>& rows) {
  row_begin.assign(1, 0);
  rows.clear();
  for (const Vec3& at : points) {
    for (std::uint32_t k = 0; k < sources.size(); ++k)
      if ((sources[k] - at).norm() < reach) rows.push_back(k);
    row_begin.push_back(static_cast<std::uint32_t>(rows.size()));
  }
}

// RMS relative error of FieldsAt with the rows excluded against direct
// summation without them (nor the target itself when targets are sources).
// With quadrupoles: each source carries its own (given to Build, no
// extended field), and the reference sums them too.
double ExcludedFieldError(const std::vector<Vec3>& x, const std::vector<double>& q, const std::vector<double>& extent,
                          const std::vector<Vec3>& targets, const std::vector<std::uint32_t>& row_of_target,
                          const std::vector<Vec3>& row_points, double theta, bool targets_are_sources,
                          int* excluded_count = nullptr, const std::vector<Eigen::Matrix3d>& quadrupoles = {}) {
  std::vector<std::uint32_t> row_begin, rows;
  SourcesWithin(x, row_points, 1.5e-3, row_begin, rows);
  if (excluded_count) *excluded_count = static_cast<int>(rows.size());
  const BarnesHutField::ExtendedSourceField own = [&](std::size_t k, const Vec3& at) {
    const Vec3 d = at - x[k];
    return Vec3(q[k] / (4.0 * kPi * kVacuumPermittivity_F_per_m * d.squaredNorm() * d.norm()) * d);
  };
  BarnesHutField tree(BarnesHutField::Options{theta, 8, 32});
  tree.Build(x, q, extent, quadrupoles);
  const BarnesHutField::ExcludedSources excluded{row_begin, rows, row_of_target};
  std::vector<Vec3> fast(targets.size());
  tree.FieldsAt(targets, fast, {}, targets_are_sources, quadrupoles.empty() ? &own : nullptr, 1, &excluded);
  const double k_coulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  double err2 = 0, ref2 = 0;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const std::size_t r = row_of_target.empty() ? k : row_of_target[k];
    Vec3 ref = Vec3::Zero();
    for (std::size_t j = 0; j < x.size(); ++j) {
      if (targets_are_sources && j == k) continue;
      if (std::binary_search(rows.begin() + row_begin[r], rows.begin() + row_begin[r + 1], static_cast<std::uint32_t>(j)))
        continue;
      const Vec3 d = targets[k] - x[j];
      const double d2 = d.squaredNorm();
      if (d2 == 0.0) continue;
      ref += k_coulomb * q[j] / (d2 * std::sqrt(d2)) * d;
      if (!quadrupoles.empty()) {
        // phi = d^T Theta d / (2 |d|^5): E = 2.5 (d^T Theta d) d / |d|^7 - Theta d / |d|^5.
        const Vec3 theta_d = quadrupoles[j] * d;
        const double inv_d5 = 1.0 / (d2 * d2 * std::sqrt(d2));
        ref += k_coulomb * ((2.5 * d.dot(theta_d) * inv_d5 / d2) * d - inv_d5 * theta_d);
      }
    }
    err2 += (fast[k] - ref).squaredNorm();
    ref2 += ref.squaredNorm();
  }
  return std::sqrt(err2 / ref2);
}

TEST(BarnesHut, FieldsAtLeavesTheExcludedSourcesOut) {
  // Each target leaves out the sources within 1.5 mm of a point of its own
  // (its row): the field of the others, against direct summation. At theta
  // 0.4 the excluded sources are reached one by one and skipped; at 0.9
  // more of them sit in cells used as multipoles and are taken away again.
  // Measured RMS relative errors: 2.3e-4 (0.4) and 6.2e-3 (0.9) at foreign
  // targets with rows of their own, 1.7e-4 with two targets per row, 5.6e-4
  // with the sources as targets (every fifth without charge: those go one by
  // one); with nothing excluded the same trees give 1.5e-4, 4.3e-3 and
  // 2.8e-4 (the excluded near sources leave a smaller field to be relative
  // to). The test allows 1e-3 at 0.4 and 1e-2 at 0.9.
  std::vector<Vec3> x, targets;
  std::vector<double> q, unused;
  RandomSlab(31, 1500, x, q);
  RandomSlab(32, 600, targets, unused);
  const std::vector<double> extent(x.size(), 2e-4);
  int excluded = 0;
  EXPECT_LT(ExcludedFieldError(x, q, extent, targets, {}, targets, 0.4, false, &excluded), 1e-3);
  EXPECT_GT(excluded, 600);  // several per target
  EXPECT_LT(ExcludedFieldError(x, q, extent, targets, {}, targets, 0.9, false), 1e-2);
  // Two targets per row: target k uses row k / 2, at the first one's point.
  std::vector<std::uint32_t> row_of_target(targets.size());
  std::vector<Vec3> row_points;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    row_of_target[k] = static_cast<std::uint32_t>(k / 2);
    if (k % 2 == 0) row_points.push_back(targets[k]);
  }
  EXPECT_LT(ExcludedFieldError(x, q, extent, targets, row_of_target, row_points, 0.4, false), 1e-3);
  // The sources as targets, every fifth of no charge.
  std::vector<Vec3> y;
  std::vector<double> qy;
  RandomSlab(33, 1500, y, qy, 5);
  EXPECT_LT(ExcludedFieldError(y, qy, extent, y, {}, y, 0.4, true), 1e-3);
  // Sources with quadrupoles of their own and no extended field: every
  // excluded source is summed (as a point with its quadrupole, or in a
  // cell) and taken away again; at theta 0.05 the lists hold nearly only
  // points, so what is left is rounding (measured 1.7e-15). A take-away that
  // missed the quadrupoles was off by 1.3 here, at both thetas.
  std::vector<Eigen::Matrix3d> quadrupole(x.size());
  std::mt19937_64 rng(34);
  for (std::size_t k = 0; k < x.size(); ++k) {
    const Vec3 u = Vec3(Uniform(rng) - 0.5, Uniform(rng) - 0.5, Uniform(rng) - 0.5).normalized();
    quadrupole[k] = std::abs(q[k]) * 4e-8 * (3.0 * u * u.transpose() - Eigen::Matrix3d::Identity());
  }
  EXPECT_LT(ExcludedFieldError(x, q, extent, targets, {}, targets, 0.05, false, nullptr, quadrupole), 1e-9);
  EXPECT_LT(ExcludedFieldError(x, q, extent, targets, {}, targets, 0.4, false, nullptr, quadrupole), 1e-3);
}

TEST(BarnesHut, FieldsAtRefusesExcludedRowsThatAreNotAscending) {
  std::vector<Vec3> x, targets;
  std::vector<double> q, unused;
  RandomSlab(35, 200, x, q);
  RandomSlab(36, 3, targets, unused);
  BarnesHutField tree(BarnesHutField::Options{});
  tree.Build(x, q);
  const std::vector<std::uint32_t> row_begin = {0, 2, 2, 3}, rows = {5, 4, 7};
  const BarnesHutField::ExcludedSources excluded{row_begin, rows, {}};
  std::vector<Vec3> field(targets.size());
  EXPECT_THROW(tree.FieldsAt(targets, field, {}, false, nullptr, 1, &excluded), std::invalid_argument);
  const std::vector<std::uint32_t> short_begin = {0, 2};
  const BarnesHutField::ExcludedSources too_few{short_begin, rows, {}};
  EXPECT_THROW(tree.FieldsAt(targets, field, {}, false, nullptr, 1, &too_few), std::invalid_argument);
}

TEST(BarnesHut, SkipsTheGivenSourcesExactly) {
  const std::vector<Vec3> x = {Vec3(0, 0, 0), Vec3(0.001, 0, 0), Vec3(0.0, 0.002, 0.001)};
  const std::vector<double> q = {1e-12, 5e-12, -2e-12};
  BarnesHutField tree(BarnesHutField::Options{0.5, 1});
  tree.Build(x, q);
  const Vec3 probe(0.0005, 0.0001, 0.0);
  const Vec3 fast = tree.FieldAt(probe, 0, 1);
  const Vec3 ref = DirectField_V_per_m(x, q, probe, 0, 1);
  EXPECT_LT((fast - ref).norm(), 1e-9 * ref.norm());
}

}  // namespace
}  // namespace tribo::dem
