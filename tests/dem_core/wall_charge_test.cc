// Tests of the wall charge mesh and the field of a uniformly charged patch.
#include "tribo/dem/wall_charge.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>

#include "tribo/dem/charge_transfer.hpp"

namespace tribo::dem {
namespace {

constexpr double kEps0 = kVacuumPermittivity_F_per_m;

// Midpoint quadrature of Coulomb's law over the square, n x n cells.
Vec3 QuadratureField(double q, double area, const Vec3& c, const Vec3& u, const Vec3& v,
                     const Vec3& x, int n) {
  const double s = std::sqrt(area);
  Vec3 e = Vec3::Zero();
  const double dq = q / (n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const Vec3 src = c + ((i + 0.5) / n - 0.5) * s * u + ((j + 0.5) / n - 0.5) * s * v;
      const Vec3 d = x - src;
      e += dq * d / (4.0 * kPi * kEps0 * std::pow(d.norm(), 3));
    }
  return e;
}

TEST(UniformSquareField, MatchesQuadratureOffThePlane) {
  // Tolerance: 400x400 midpoint quadrature is accurate to ~1e-5 at these distances.
  constexpr double kRelTol = 1e-4;
  const double q = 1e-12, area = 1e-6;
  const Vec3 c(0.001, -0.002, 0.0), u = Vec3::UnitX(), v = Vec3::UnitY();
  for (const Vec3& x : {Vec3(0.0013, -0.0021, 0.0004), Vec3(0.003, 0.001, 0.0002),
                        Vec3(0.0, -0.002, -0.0007), Vec3(0.0012, -0.0018, 0.002)}) {
    const Vec3 exact = UniformSquareField_V_per_m(q, area, c, u, v, x);
    const Vec3 quad = QuadratureField(q, area, c, u, v, x, 400);
    EXPECT_LT((exact - quad).norm(), kRelTol * quad.norm()) << x.transpose();
  }
}

TEST(UniformSquareField, TendsToSigmaOverTwoEps0AtTheSurface) {
  // Tolerance: at z = 1e-4 s above the centre the exact value differs from
  // sigma/(2 eps0) by about 2 z / (sqrt(2) s) ~ 1.3e-4 relative.
  const double q = 3e-12, area = 4e-6;
  const Vec3 e = UniformSquareField_V_per_m(q, area, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(),
                                            Vec3(0.0, 0.0, 2e-7));
  const double sigma_over_2eps0 = q / area / (2.0 * kEps0);
  EXPECT_NEAR(e.z(), sigma_over_2eps0, 2e-4 * sigma_over_2eps0);
  EXPECT_NEAR(e.x(), 0.0, 1e-9 * sigma_over_2eps0);
  // Exactly on the plane: the front (container) side.
  const Vec3 on = UniformSquareField_V_per_m(q, area, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(),
                                             Vec3(1e-4, -2e-4, 0.0));
  EXPECT_NEAR(on.z(), sigma_over_2eps0, 1e-6 * sigma_over_2eps0);
}

TEST(UniformSquareField, MirrorsThroughItsPlane) {
  // The solid angle is taken from one atan2 and unwrapped by the side of
  // the plane: behind the square E_z flips and the in-plane field stays,
  // to rounding, near it (where the solid angle exceeds pi) and far.
  const double q = 1e-12, area = 1e-6;
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> coord(-2e-3, 2e-3);
  for (int t = 0; t < 200; ++t) {
    const double z = (t < 100 ? 1e-5 : 1e-3) * (0.1 + std::abs(coord(rng)) * 500.0);
    const Vec3 front(coord(rng), coord(rng), z), back(front.x(), front.y(), -z);
    const Vec3 ef = UniformSquareField_V_per_m(q, area, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(), front);
    const Vec3 eb = UniformSquareField_V_per_m(q, area, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(), back);
    EXPECT_GT(ef.z(), 0.0);
    EXPECT_NEAR(eb.z(), -ef.z(), 1e-12 * ef.norm());
    EXPECT_NEAR(eb.x(), ef.x(), 1e-12 * ef.norm());
    EXPECT_NEAR(eb.y(), ef.y(), 1e-12 * ef.norm());
  }
}

TEST(UniformSquareField, FarFieldIsThePointCharge) {
  // Tolerance: the quadrupole correction at d = 50 s is ~ (s/d)^2 / 10 ~ 4e-5.
  const double q = -2e-12, area = 1e-6;
  const Vec3 x(0.03, 0.04, 0.02);
  const Vec3 e = UniformSquareField_V_per_m(q, area, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(), x);
  const Vec3 point = q * x / (4.0 * kPi * kEps0 * std::pow(x.norm(), 3));
  EXPECT_LT((e - point).norm(), 1e-4 * point.norm());
}

TEST(SquareMultipoleField, ApproachesTheExactFieldAsTheFourthPowerOfDistance) {
  // Worst of 2000 random directions (both sides of the plane) at d = 2, 3,
  // 5 edges: the relative errors quoted in wall_charge.hpp, with 20 % room;
  // between distances they fall as d^-4 (the next moment, the hexadecapole,
  // within 20 %); and the point charge alone is much worse.
  const double q = 3e-12, edge = 1e-3, area = edge * edge;
  const Vec3 u = Vec3(1, 1, 0).normalized(), v = Vec3(-1, 1, 1).normalized();
  const Vec3 w = u.cross(v).normalized();
  const Vec3 v_perp = w.cross(u);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  const std::pair<double, double> cases[] = {{2.0, 4.7e-3}, {3.0, 9.1e-4}, {5.0, 1.2e-4}};
  double previous_worst = 0.0, previous_edges = 0.0;
  for (const auto& [edges, quoted] : cases) {
    double worst = 0.0, worst_point = 0.0;
    for (int t = 0; t < 2000; ++t) {
      Vec3 d(normal(rng), normal(rng), normal(rng));
      d *= edges * edge / d.norm();
      const Vec3 x = Vec3(0.01, 0.0, 0.0) + d;
      const Vec3 exact = UniformSquareField_V_per_m(q, area, Vec3(0.01, 0.0, 0.0), u, v_perp, x);
      const Vec3 multipole = SquareMultipoleField_V_per_m(q, area, Vec3(0.01, 0.0, 0.0), u, v_perp, x);
      const Vec3 point = q * d / (4.0 * kPi * kEps0 * std::pow(d.norm(), 3));
      worst = std::max(worst, (multipole - exact).norm() / exact.norm());
      worst_point = std::max(worst_point, (point - exact).norm() / exact.norm());
    }
    EXPECT_LT(worst, 1.2 * quoted) << edges << " edges";
    EXPECT_GT(worst_point, 10.0 * worst) << edges << " edges";
    if (previous_edges > 0.0) {
      const double fourth_power = std::pow(edges / previous_edges, 4);
      EXPECT_NEAR(previous_worst / worst, fourth_power, 0.2 * fourth_power) << edges << " edges";
    }
    previous_worst = worst;
    previous_edges = edges;
  }
}

TEST(WallChargeMesh, PatchFieldSwitchesToTheMultipoleOnlyFarFromThePatch) {
  WallChargeMesh mesh(CylinderContainer{0.015, 0.04}, WallMeshOptions{1e-3});
  const std::size_t k = mesh.PatchAt(Wall::kBase, Vec3(0.004, 0.003, 0.0));
  mesh.Deposit(k, -2e-12);
  const WallPatch& p = mesh.patches()[k];
  const double edge = std::sqrt(p.area_m2);
  // Close (on the patch and 1.2 edges above it): the exact square.
  for (const Vec3& x : {Vec3(p.centre_m + 0.2 * edge * p.tangent_u), Vec3(p.centre_m + 1.2 * edge * p.normal)})
    EXPECT_EQ(mesh.PatchField_V_per_m(k, x), mesh.ExactPatchField_V_per_m(k, x));
  // Beyond kPatchExactWithinEdges (1.5): the multipole, within its error
  // there (1.53e-2 of the square's field at 1.5 edges, worst direction).
  const Vec3 x = p.centre_m + 1.6 * edge * (p.normal + p.tangent_v).normalized();
  const Vec3 exact = mesh.ExactPatchField_V_per_m(k, x);
  EXPECT_NE(mesh.PatchField_V_per_m(k, x), exact);
  EXPECT_LT((mesh.PatchField_V_per_m(k, x) - exact).norm(), 1.6e-2 * exact.norm());
}

TEST(WallChargeMesh, PatchesTileTheWalls) {
  const CylinderContainer c{0.015, 0.040};
  const WallChargeMesh mesh(c, WallMeshOptions{1e-3});
  double base = 0, lid = 0, side = 0;
  for (const auto& p : mesh.patches()) {
    (p.wall == Wall::kBase ? base : p.wall == Wall::kLid ? lid : side) += p.area_m2;
  }
  // Areas add up to the walls' areas to rounding.
  EXPECT_NEAR(base, kPi * c.radius_m * c.radius_m, 1e-12);
  EXPECT_NEAR(lid, kPi * c.radius_m * c.radius_m, 1e-12);
  EXPECT_NEAR(side, 2 * kPi * c.radius_m * c.height_m, 1e-12);
  // Each patch's own centre maps back to it.
  for (std::size_t k = 0; k < mesh.size(); ++k) {
    EXPECT_EQ(mesh.PatchAt(mesh.patches()[k].wall, mesh.patches()[k].centre_m), k);
  }
}

TEST(WallChargeMesh, DepositsAddUp) {
  WallChargeMesh mesh(CylinderContainer{0.01, 0.02}, WallMeshOptions{1e-3});
  mesh.Deposit(mesh.PatchAt(Wall::kBase, Vec3(0.002, 0.001, 0.0)), 1e-12);
  mesh.Deposit(mesh.PatchAt(Wall::kSide, Vec3(0.0, 0.01, 0.005)), -4e-12);
  EXPECT_DOUBLE_EQ(mesh.TotalCharge_C(), -3e-12);
}

TEST(WallChargeMesh, FieldAlongADirectionIsThePatchFieldsComponent) {
  // PatchFieldAlong_V_per_m skips the square only for a point in a flat
  // patch's plane with the direction along its normal; everywhere it is
  // PatchField_V_per_m . direction (tolerance 1e-7 of sigma / (2 eps0): the
  // square's formula takes a point on the plane 1e-9 half-edges in front;
  // these points are not within 0.1 um of an edge).
  WallChargeMesh mesh(CylinderContainer{0.015, 0.04}, WallMeshOptions{1e-3});
  for (std::size_t k = 0; k < mesh.size(); ++k) mesh.Deposit(k, 1e-13 * (1.0 + static_cast<double>(k % 5)));
  const Vec3 on_base(0.0031, 0.0017, 0.0), on_lid(-0.002, 0.004, 0.04), above(0.0031, 0.0017, 4e-4),
      at_side(0.0, 0.015, 0.003);
  int in_plane_on_square = 0;
  for (const Vec3& x : {on_base, on_lid, above, at_side}) {
    for (const Vec3& dir : {Vec3(-Vec3::UnitZ()), Vec3(Vec3::UnitZ()), Vec3(0.6, 0.0, 0.8), Vec3(0.0, 1.0, 0.0)}) {
      for (std::size_t k = 0; k < mesh.size(); ++k) {
        const WallPatch& p = mesh.patches()[k];
        if ((p.centre_m - x).norm() > 4e-3) continue;
        const double sigma_scale = mesh.charge_C()[k] / p.area_m2 / (2.0 * kVacuumPermittivity_F_per_m);
        const double along = mesh.PatchFieldAlong_V_per_m(k, x, dir);
        EXPECT_NEAR(along, mesh.PatchField_V_per_m(k, x).dot(dir), 1e-7 * sigma_scale) << k << " " << x.transpose();
        if (std::abs(along) > 0.5 * sigma_scale && (x == on_base || x == on_lid) && dir.z() * dir.z() == 1.0)
          ++in_plane_on_square;
      }
    }
  }
  EXPECT_EQ(in_plane_on_square, 4);  // the patch under each of the two points, for +-z
}

TEST(WallChargeMesh, FieldOfAChargedMeshMatchesThePatchByPatchSum) {
  // Field_V_per_m treats patches beyond 5 edges as monopole + quadrupole
  // (1.2e-4 of each one's field). The total field inside the container
  // largely cancels, so the error is measured against the scale of the
  // contributions, sum_k |E_k|: tolerance 1e-3 of it.
  WallChargeMesh mesh(CylinderContainer{0.015, 0.04}, WallMeshOptions{1e-3});
  for (std::size_t k = 0; k < mesh.size(); k += 3) mesh.Deposit(k, 1e-13 * (1.0 + static_cast<double>(k % 5)));
  // On the base (a contact point), near the side wall, and mid-container.
  for (const Vec3& x : {Vec3(0.001, 0.002, 0.0), Vec3(0.0, 0.0145, 0.003), Vec3(0.005, -0.003, 0.02)}) {
    Vec3 exact = Vec3::Zero();
    double scale = 0.0;
    for (std::size_t k = 0; k < mesh.size(); ++k) {
      const Vec3 e = mesh.ExactPatchField_V_per_m(k, x);
      exact += e;
      scale += e.norm();
    }
    EXPECT_LT((mesh.Field_V_per_m(x) - exact).norm(), 1e-3 * scale) << x.transpose();
  }
}

}  // namespace
}  // namespace tribo::dem
