// Tests of the charge record's wall zones (WallZones): the zones, and each
// zone's field per coulomb from clusters against the patch-by-patch sum.
#include "tribo/dem/wall_zones.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

namespace tribo::dem {
namespace {

// The calibration bed's container and mesh (R 10 mm, H 30 mm, 1 mm patches,
// layer height 2 mm).
struct Bed {
  CylinderContainer container{0.010, 0.030};
  WallChargeMesh mesh{container, WallMeshOptions{1e-3}};
  WallZones zones{mesh, container, 2e-3};
};

TEST(WallZones, RingsOfEqualAreaBandsByHeightAndTheLid) {
  const Bed bed;
  const auto patches = bed.mesh.patches();
  double total = 0.0, base = 0.0;
  for (std::size_t k = 0; k < patches.size(); ++k) {
    const int zone = bed.zones.zone_of()[k];
    const WallPatch& p = patches[k];
    total += p.area_m2;
    if (p.wall == Wall::kBase) {
      base += p.area_m2;
      EXPECT_LT(zone, ChargeRecord::kBaseRings);
    } else if (p.wall == Wall::kSide) {
      ASSERT_GE(zone, ChargeRecord::kBaseRings);
      ASSERT_LT(zone, ChargeRecord::kWallZones - 1);
      const int band = zone - ChargeRecord::kBaseRings;
      const double low = band == 0 ? 0.0 : ChargeRecord::kSideBandEdgeLayers[band - 1] * 2e-3;
      const double high = band == ChargeRecord::kSideBands - 1 ? 1.0 : ChargeRecord::kSideBandEdgeLayers[band] * 2e-3;
      EXPECT_GE(p.centre_m.z(), low);
      EXPECT_LE(p.centre_m.z(), high);
    } else {
      EXPECT_EQ(zone, ChargeRecord::kWallZones - 1);
    }
  }
  double zones = 0.0;
  for (int z = 0; z < ChargeRecord::kWallZones; ++z) zones += bed.zones.Area_m2(z);
  EXPECT_NEAR(zones, total, 1e-12 * total);
  // Equal-area rings, to one ring of the mesh (a ring of patches lies in one zone).
  std::map<long, double> mesh_rings;
  for (const WallPatch& p : patches)
    if (p.wall == Wall::kBase) mesh_rings[std::lround(1e7 * std::hypot(p.centre_m.x(), p.centre_m.y()))] += p.area_m2;
  double largest = 0.0;
  for (const auto& [rho, area] : mesh_rings) largest = std::max(largest, area);
  for (int z = 0; z < ChargeRecord::kBaseRings; ++z)
    EXPECT_NEAR(bed.zones.Area_m2(z), base / ChargeRecord::kBaseRings, largest) << "ring " << z;
}

// Clusters against the patch-by-patch sum, at points in the bed (pair
// contacts, any direction) and on the walls (wall contacts, along the
// normal, the own patch left out): within 1 % of the largest zone field at
// the point (measured 2.9e-3: a cluster's monopole and quadrupole beyond 3
// of its extents; the monopole alone was 5e-2).
TEST(WallZones, ClusterFieldsFollowThePatchSum) {
  const Bed bed;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double worst = 0.0;
  auto check = [&](const Vec3& x, const Vec3& n, std::size_t own) {
    const auto fast = bed.zones.FieldsPerCharge(x, n, own);
    const auto direct = bed.zones.DirectFieldsPerCharge(x, n, own);
    double scale = 0.0;
    for (const double f : direct) scale = std::max(scale, std::abs(f));
    ASSERT_GT(scale, 0.0);
    for (int z = 0; z < ChargeRecord::kWallZones; ++z) {
      EXPECT_NEAR(fast[z], direct[z], 1e-2 * scale) << "zone " << z << " at " << x.transpose();
      worst = std::max(worst, std::abs(fast[z] - direct[z]) / scale);
    }
  };
  for (int k = 0; k < 200; ++k) {  // in the bed: up to 12 mm high, 0.5 mm from the walls
    const double rho = 9.5e-3 * std::sqrt(u(rng)), phi = 2.0 * kPi * u(rng);
    const Vec3 x(rho * std::cos(phi), rho * std::sin(phi), 0.5e-3 + 11.5e-3 * u(rng));
    const Vec3 n = Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
    check(x, n, SIZE_MAX);
  }
  for (int k = 0; k < 100; ++k) {  // wall contacts: on the base and the side, up to 12 mm
    const double phi = 2.0 * kPi * u(rng);
    if (k % 2 == 0) {
      const double rho = 9.5e-3 * std::sqrt(u(rng));
      const Vec3 x(rho * std::cos(phi), rho * std::sin(phi), 0.0);
      check(x, -Vec3::UnitZ(), bed.mesh.PatchAt(Wall::kBase, x));
    } else {
      const Vec3 x(0.010 * std::cos(phi), 0.010 * std::sin(phi), 12e-3 * u(rng));
      check(x, Vec3(std::cos(phi), std::sin(phi), 0.0), bed.mesh.PatchAt(Wall::kSide, x));
    }
  }
  std::printf("worst cluster error %.2e of the largest zone field\n", worst);
}

// A zone's field per coulomb times its charge is the field of that charge
// spread evenly over the zone (WallChargeMesh::Field_V_per_m): within 1 %,
// as the patch fields differ between the two beyond 1.5 edges (multipoles,
// within 1.5e-2 of a patch's field there; measured 3e-3 of the total).
TEST(WallZones, ZoneFieldsAreTheFieldOfAnEvenlySpreadCharge) {
  Bed bed;
  const double charge[ChargeRecord::kWallZones] = {1e-12, -2e-12, 3e-12, 4e-12, -1e-12, 2e-12, 5e-13, -3e-12};
  const auto patches = bed.mesh.patches();
  auto q = bed.mesh.mutable_charge_C();
  for (std::size_t k = 0; k < patches.size(); ++k) {
    const int z = bed.zones.zone_of()[k];
    q[k] = charge[z] * patches[k].area_m2 / bed.zones.Area_m2(z);
  }
  for (const Vec3& x : {Vec3(1e-3, 2e-3, 3e-3), Vec3(-6e-3, 4e-3, 1e-3), Vec3(0.0, -9e-3, 8e-3)}) {
    const Vec3 n = Vec3(0.3, -0.5, 0.8).normalized();
    const auto per_charge = bed.zones.DirectFieldsPerCharge(x, n, SIZE_MAX);
    double sum = 0.0;
    for (int z = 0; z < ChargeRecord::kWallZones; ++z) sum += charge[z] * per_charge[z];
    const double field = bed.mesh.Field_V_per_m(x).dot(n);
    EXPECT_NEAR(sum, field, 1e-2 * std::abs(field)) << x.transpose();
    std::printf("spread charge at %g %g %g mm: %.2e of the field\n", 1e3 * x.x(), 1e3 * x.y(), 1e3 * x.z(), std::abs(sum - field) / std::abs(field));
  }
}

}  // namespace
}  // namespace tribo::dem
