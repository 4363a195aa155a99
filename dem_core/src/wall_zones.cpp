// Wall zones of a charge record and their fields per coulomb.
#include "tribo/dem/wall_zones.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

#include "tribo/dem/charge_transfer.hpp"

namespace tribo::dem {

WallZones::WallZones(const WallChargeMesh& mesh, const CylinderContainer& container, double layer_height_m)
    : mesh_(mesh) {
  const auto patches = mesh.patches();
  const double radius = container.radius_m, edge = layer_height_m;
  for (const WallPatch& patch : patches) {
    const Vec3& x = patch.centre_m;
    if (patch.wall == Wall::kBase) {  // rings of equal area: rho^2 / R^2 in thirds
      const double f = (x.x() * x.x() + x.y() * x.y()) / (radius * radius);
      zone_of_.push_back(static_cast<std::uint8_t>(
          std::clamp(static_cast<int>(f * ChargeRecord::kBaseRings), 0, ChargeRecord::kBaseRings - 1)));
    } else if (patch.wall == Wall::kSide) {
      int band = 0;
      while (band < ChargeRecord::kSideBands - 1 && x.z() > ChargeRecord::kSideBandEdgeLayers[band] * layer_height_m)
        ++band;
      zone_of_.push_back(static_cast<std::uint8_t>(ChargeRecord::kBaseRings + band));
    } else {
      zone_of_.push_back(static_cast<std::uint8_t>(ChargeRecord::kWallZones - 1));
    }
  }
  // A patch's cell: its zone, then about `edge` along each direction of its
  // wall (height and arc on the side; radius and arc on the base and lid).
  std::map<std::tuple<int, int, int>, std::vector<std::uint32_t>> cells;
  for (std::uint32_t k = 0; k < patches.size(); ++k) {
    const Vec3& x = patches[k].centre_m;
    const double angle = std::atan2(x.y(), x.x()) + kPi;  // [0, 2 pi]
    int a = 0, b = 0;
    if (patches[k].wall == Wall::kSide) {
      a = static_cast<int>(x.z() / edge);
      b = static_cast<int>(angle * radius / edge);
    } else {
      a = static_cast<int>(std::hypot(x.x(), x.y()) / edge);
      const int sectors = std::max(1, static_cast<int>(2.0 * kPi * (a + 0.5)));
      b = static_cast<int>(angle / (2.0 * kPi) * sectors);
    }
    cells[{zone_of_[k], a, b}].push_back(k);
  }
  for (const auto& [key, members] : cells) {
    Cluster c;
    c.zone = static_cast<std::uint8_t>(std::get<0>(key));
    c.first = static_cast<std::uint32_t>(patch_.size());
    for (const std::uint32_t k : members) {
      c.centroid_m += patches[k].area_m2 * patches[k].centre_m;
      c.area_m2 += patches[k].area_m2;
      patch_.push_back(k);
    }
    c.centroid_m /= c.area_m2;
    for (const std::uint32_t k : members) {
      const WallPatch& p = patches[k];
      const Vec3 s = p.centre_m - c.centroid_m;
      c.extent_m = std::max(c.extent_m, s.norm() + p.extent_m);
      // The patch's offset, and its own square (second moment A a^2 / 12 along each edge).
      const double a2 = p.area_m2 / 12.0;
      const Eigen::Matrix3d second = p.area_m2 * (s * s.transpose() + a2 * (p.tangent_u * p.tangent_u.transpose() +
                                                                            p.tangent_v * p.tangent_v.transpose()));
      c.quadrupole_m4 += 3.0 * second - second.trace() * Eigen::Matrix3d::Identity();
    }
    c.end = static_cast<std::uint32_t>(patch_.size());
    area_m2_[c.zone] += c.area_m2;
    clusters_.push_back(c);
  }
}

WallZones::ZoneFields WallZones::FieldsPerCharge(const Vec3& point, const Vec3& direction, std::size_t own_patch) const {
  const double coulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  const auto patches = mesh_.patches();
  ZoneFields sum{};
  for (const Cluster& c : clusters_) {
    const Vec3 d = point - c.centroid_m;
    const double d2 = d.squaredNorm();
    double field = 0.0;
    if (d2 > 9.0 * c.extent_m * c.extent_m) {
      // -grad of A / d + d^T Q d / (2 d^5).
      const double inv_d2 = 1.0 / d2, inv_d3 = inv_d2 / std::sqrt(d2);
      const Vec3 qd = c.quadrupole_m4 * d;
      const Vec3 e = c.area_m2 * inv_d3 * d + inv_d3 * inv_d2 * (2.5 * d.dot(qd) * inv_d2 * d - qd);
      field = coulomb * e.dot(direction);
    } else {
      for (std::uint32_t m = c.first; m < c.end; ++m) {
        const std::uint32_t k = patch_[m];
        if (k != own_patch) field += patches[k].area_m2 * mesh_.PatchFieldAlongPerCharge_V_per_m_C(k, point, direction);
      }
    }
    sum[c.zone] += field;
  }
  for (std::size_t z = 0; z < sum.size(); ++z) sum[z] = area_m2_[z] > 0.0 ? sum[z] / area_m2_[z] : 0.0;
  return sum;
}

WallZones::ZoneFields WallZones::DirectFieldsPerCharge(const Vec3& point, const Vec3& direction,
                                                       std::size_t own_patch) const {
  const auto patches = mesh_.patches();
  ZoneFields sum{};
  for (std::size_t k = 0; k < patches.size(); ++k)
    if (k != own_patch) sum[zone_of_[k]] += patches[k].area_m2 * mesh_.PatchFieldAlongPerCharge_V_per_m_C(k, point, direction);
  for (std::size_t z = 0; z < sum.size(); ++z) sum[z] = area_m2_[z] > 0.0 ? sum[z] / area_m2_[z] : 0.0;
  return sum;
}

}  // namespace tribo::dem
