// Basic numeric types and physical constants shared by the DEM core.
// SI units everywhere; names carry the unit where it could be ambiguous.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <numbers>

namespace tribo::dem {

using Vec3 = Eigen::Vector3d;

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kStandardGravity_m_per_s2 = 9.81;

}  // namespace tribo::dem
