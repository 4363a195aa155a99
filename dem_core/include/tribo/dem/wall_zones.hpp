// The wall zones of a charge record (ChargeRecord::kWallZones): the base in
// rings of equal area, the side in height bands, the lid. The breakdown
// replay corrects the scaled wall field per zone, as it corrects the far
// particle field per group; for that the record keeps, per contact, each
// zone's field per coulomb spread evenly over the zone's area.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "tribo/dem/charge_record.hpp"
#include "tribo/dem/container.hpp"
#include "tribo/dem/types.hpp"
#include "tribo/dem/wall_charge.hpp"

namespace tribo::dem {

class WallZones {
 public:
  using ZoneFields = std::array<double, ChargeRecord::kWallZones>;
  // Zones of `mesh`'s patches, side bands bounded at
  // ChargeRecord::kSideBandEdgeLayers times `layer_height_m`; the patches
  // of each zone grouped in clusters about `layer_height_m` across.
  WallZones(const WallChargeMesh& mesh, const CylinderContainer& container, double layer_height_m);

  const std::vector<std::uint8_t>& zone_of() const { return zone_of_; }  // by patch
  double Area_m2(int zone) const { return area_m2_[static_cast<std::size_t>(zone)]; }

  // Each zone's field along `direction` at `point`, per coulomb spread evenly
  // over the zone's area, without patch `own_patch` (SIZE_MAX: none). A
  // cluster beyond 3 of its extents from the point counts by its monopole and
  // quadrupole, a nearer one patch by patch (WallChargeMesh's patch fields).
  ZoneFields FieldsPerCharge(const Vec3& point, const Vec3& direction, std::size_t own_patch) const;
  // The same summed patch by patch everywhere (the reference of the test).
  ZoneFields DirectFieldsPerCharge(const Vec3& point, const Vec3& direction, std::size_t own_patch) const;

 private:
  struct Cluster {
    Vec3 centroid_m = Vec3::Zero();
    double area_m2 = 0.0, extent_m = 0.0;
    Eigen::Matrix3d quadrupole_m4 = Eigen::Matrix3d::Zero();  // sum of A (3 s s^T - s^2 I) about the centroid
    std::uint8_t zone = 0;
    std::uint32_t first = 0, end = 0;  // its patches in patch_
  };
  const WallChargeMesh& mesh_;
  std::vector<std::uint8_t> zone_of_;
  std::vector<Cluster> clusters_;
  std::vector<std::uint32_t> patch_;
  ZoneFields area_m2_{};
};

}  // namespace tribo::dem
