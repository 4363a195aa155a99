// The closed glass cylinder holding the bed: flat base at z = 0, flat lid at
// z = height, side wall at radius R, all at rest in the container frame.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

enum class Wall : std::uint8_t { kBase = 0, kLid = 1, kSide = 2 };
inline constexpr int kNumWalls = 3;
inline constexpr std::array<std::string_view, kNumWalls> kWallNames = {"base", "lid", "side"};

// Reorders per-wall-contact state (slot kNumWalls i + w) when the spheres are
// renumbered: new sphere k is old sphere old_index[k]. Every array indexed by
// slot must follow the spheres, or a contact would read another's history.
// An empty array (the state is off) stays empty.
template <class T>
void PermuteWallSlots(std::vector<T>& slots, std::span<const std::uint32_t> old_index) {
  if (slots.empty()) return;
  std::vector<T> permuted(slots.size());
  for (std::size_t k = 0; k < old_index.size(); ++k)
    for (std::size_t w = 0; w < kNumWalls; ++w)
      permuted[kNumWalls * k + w] = slots[kNumWalls * static_cast<std::size_t>(old_index[k]) + w];
  slots.swap(permuted);
}

struct CylinderContainer {
  double radius_m = 0.015;  // inner radius R of the side wall, > 0
  double height_m = 0.040;  // lid height above the base, > 0

  std::string Validate(const std::string& name) const;
};

// Overlap of a sphere (centre x, radius r) with one wall, and the unit normal
// from the wall into the container at the contact. overlap <= 0: no contact.
struct WallGap {
  double overlap_m;
  Vec3 normal;
};

inline WallGap BaseGap(const Vec3& x, double r) { return {r - x.z(), Vec3::UnitZ()}; }

inline WallGap LidGap(const CylinderContainer& c, const Vec3& x, double r) {
  return {x.z() + r - c.height_m, -Vec3::UnitZ()};
}

// Side wall: the normal points to the axis. A sphere exactly on the axis has
// no side contact, so the normal is never undefined where it is used.
inline WallGap SideGap(const CylinderContainer& c, const Vec3& x, double r) {
  const double rho2 = x.x() * x.x() + x.y() * x.y();
  const double inner = c.radius_m - r;
  if (inner > 0.0 && rho2 <= inner * inner) return {-1.0, Vec3::Zero()};
  const double rho = std::sqrt(rho2);
  if (rho == 0.0) return {-1.0, Vec3::Zero()};
  return {rho + r - c.radius_m, Vec3(-x.x() / rho, -x.y() / rho, 0.0)};
}

}  // namespace tribo::dem
