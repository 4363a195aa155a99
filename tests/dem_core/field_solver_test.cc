// The Barnes-Hut field against direct summation, and Coulomb's law.
#include "tribo/dem/field_solver.hpp"

#include <gtest/gtest.h>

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
