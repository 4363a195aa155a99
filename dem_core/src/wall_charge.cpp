// Wall patch mesh of the cylinder and the exact field of a uniformly charged
// square patch (closed-form integrals of Coulomb's law over the square).
#include "tribo/dem/wall_charge.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::dem {

std::string WallMeshOptions::Validate() const {
  if (!(patch_size_m > 0.0) || !std::isfinite(patch_size_m)) {
    std::ostringstream out;
    out << "charging.wall_patch_size_m must be > 0; got " << patch_size_m;
    return out.str();
  }
  return {};
}

namespace {

// v + sqrt(a2 + v^2) without cancellation for v < 0 (a2 = u^2 + z^2 > 0).
double VPlusR(double v, double r, double a2) { return v >= 0.0 ? v + r : a2 / (r - v); }

}  // namespace

// Square [-s/2, s/2]^2 in local (x', y'), target at local (x, y, z); with
// u_i = x'_i - x, v_j = y'_j - y, R_ij = |(u_i, v_j, z)| and k = 1/(4 pi eps0),
// integrating E = k sigma int int (r - r') / |r - r'|^3 dA' gives
//   E_x = k sigma sum_ij s_ij ln(v_j + R_ij),  E_y = k sigma sum_ij s_ij ln(u_i + R_ij),
//   E_z = k sigma sum_ij s_ij atan(u_i v_j / (z R_ij)),  s_ij = +1 if i = j, else -1.
Vec3 UniformSquareField_V_per_m(double q, double area, const Vec3& centre, const Vec3& u,
                                const Vec3& v, const Vec3& point) {
  const Vec3 n = u.cross(v);
  const Vec3 d = point - centre;
  const double half = 0.5 * std::sqrt(area);
  const double x = d.dot(u), y = d.dot(v);
  // A point on the patch's plane is taken on its front side (the container
  // side, +n), where a touching particle sits: E_n -> +sigma / (2 eps0).
  const double z_raw = d.dot(n);
  const double z = std::abs(z_raw) < 1e-9 * half ? 1e-9 * half : z_raw;
  const double sigma = q / area;
  const double k = sigma / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  const double us[2] = {-half - x, half - x};
  const double vs[2] = {-half - y, half - y};
  // The signed sums of logarithms as logarithms of ratios (two logs, not
  // eight), and the signed sum of arctangents (the solid angle the square
  // subtends, in (0, 2 pi) on the front side, (-2 pi, 0) behind) as the
  // argument of the product of 1 +- i t (one atan2, not four), unwrapped
  // by the side.
  double x_num = 1.0, x_den = 1.0, y_num = 1.0, y_den = 1.0;
  double re = 1.0, im = 0.0;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      const double a = us[i], b = vs[j];
      const double r = std::sqrt(a * a + b * b + z * z);
      const double vx = VPlusR(b, r, a * a + z * z), vy = VPlusR(a, r, b * b + z * z);
      const double t = (i == j ? 1.0 : -1.0) * (a * b / (z * r));
      const double re_next = re - im * t;
      im = im + re * t;
      re = re_next;
      if (i == j) {
        x_num *= vx;
        y_num *= vy;
      } else {
        x_den *= vx;
        y_den *= vy;
      }
    }
  }
  double ez = std::atan2(im, re);
  if (z > 0.0 && ez < 0.0) ez += 2.0 * kPi;
  if (z < 0.0 && ez > 0.0) ez -= 2.0 * kPi;
  return k * (std::log(x_num / x_den) * u + std::log(y_num / y_den) * v + ez * n);
}

Vec3 SquareMultipoleField_V_per_m(double q, double area, const Vec3& centre, const Vec3& u, const Vec3& v,
                                  const Vec3& point) {
  // phi = k (q / R + r^T Theta r / (2 R^5)), E = -grad phi.
  const Vec3 n = u.cross(v);
  const Vec3 r = point - centre;
  const double r2 = r.squaredNorm();
  if (r2 == 0.0) return Vec3::Zero();
  const double inv_r2 = 1.0 / r2;
  const double inv_r3 = inv_r2 / std::sqrt(r2);
  const double inv_r5 = inv_r3 * inv_r2;
  const double ru = r.dot(u), rv = r.dot(v), rn = r.dot(n);
  const double t = q * area / 12.0;
  const Vec3 theta_r = t * (ru * u + rv * v - 2.0 * rn * n);
  const double r_theta_r = t * (ru * ru + rv * rv - 2.0 * rn * rn);
  constexpr double k = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  return k * ((q * inv_r3 + 2.5 * r_theta_r * inv_r5 * inv_r2) * r - inv_r5 * theta_r);
}

WallChargeMesh::WallChargeMesh(const CylinderContainer& c, const WallMeshOptions& o)
    : container_(c) {
  if (const std::string m = o.Validate(); !m.empty()) throw ConfigError(m);
  const double s = o.patch_size_m;
  // Base and lid: rings of equal width, each split into sectors of about s.
  const int rings = std::max(1, static_cast<int>(std::lround(c.radius_m / s)));
  base_rings_ = rings;
  for (int k = 0; k < rings; ++k) {
    const double r_mid = (k + 0.5) * c.radius_m / rings;
    ring_first_patch_.push_back(std::accumulate(ring_sectors_.begin(), ring_sectors_.end(), 0));
    ring_sectors_.push_back(k == 0 ? 1 : std::max(1, static_cast<int>(std::lround(2.0 * kPi * r_mid / s))));
  }
  side_bands_ = std::max(1, static_cast<int>(std::lround(c.height_m / s)));
  side_sectors_ = std::max(3, static_cast<int>(std::lround(2.0 * kPi * c.radius_m / s)));

  auto add_disk = [&](Wall wall, double z, const Vec3& normal) {
    for (int k = 0; k < rings; ++k) {
      const double r0 = k * c.radius_m / rings, r1 = (k + 1) * c.radius_m / rings;
      const int m = ring_sectors_[static_cast<std::size_t>(k)];
      const double area = kPi * (r1 * r1 - r0 * r0) / m;
      for (int j = 0; j < m; ++j) {
        const double phi = 2.0 * kPi * (j + 0.5) / m;
        // Centroid radius of the annular sector (the centre for the central disk).
        const double rc = (k == 0) ? 0.0
                                   : (2.0 / 3.0) * (r1 * r1 * r1 - r0 * r0 * r0) / (r1 * r1 - r0 * r0) *
                                         std::sin(kPi / m) / (kPi / m);
        WallPatch p;
        p.wall = wall;
        p.centre_m = Vec3(rc * std::cos(phi), rc * std::sin(phi), z);
        p.normal = normal;
        p.tangent_u = Vec3(std::cos(phi), std::sin(phi), 0.0);
        p.tangent_v = normal.cross(p.tangent_u);
        p.area_m2 = area;
        // Farthest point of the annular sector from its centroid: one of its
        // four corners (the whole rim for the central disk).
        p.extent_m = r1;
        if (k > 0) {
          p.extent_m = 0.0;
          for (const double rr : {r0, r1})
            for (const double dphi : {-kPi / m, kPi / m})
              p.extent_m = std::max(p.extent_m, std::hypot(rr * std::cos(dphi) - rc, rr * std::sin(dphi)));
        }
        patches_.push_back(p);
      }
    }
  };
  add_disk(Wall::kBase, 0.0, Vec3::UnitZ());
  lid_offset_ = patches_.size();
  add_disk(Wall::kLid, c.height_m, -Vec3::UnitZ());
  side_offset_ = patches_.size();
  for (int b = 0; b < side_bands_; ++b) {
    for (int j = 0; j < side_sectors_; ++j) {
      const double phi = 2.0 * kPi * (j + 0.5) / side_sectors_;
      WallPatch p;
      p.wall = Wall::kSide;
      p.normal = Vec3(-std::cos(phi), -std::sin(phi), 0.0);
      p.centre_m = Vec3(c.radius_m * std::cos(phi), c.radius_m * std::sin(phi),
                        (b + 0.5) * c.height_m / side_bands_);
      p.tangent_u = Vec3::UnitZ();
      p.tangent_v = p.normal.cross(p.tangent_u);
      p.area_m2 = (2.0 * kPi * c.radius_m / side_sectors_) * (c.height_m / side_bands_);
      // Half the diagonal of the band's chord rectangle (the arc bulges by
      // less than R (1 - cos(pi/sectors)), added too).
      const double chord = 2.0 * c.radius_m * std::sin(kPi / side_sectors_);
      p.extent_m = 0.5 * std::hypot(chord, c.height_m / side_bands_) +
                   c.radius_m * (1.0 - std::cos(kPi / side_sectors_));
      patches_.push_back(p);
    }
  }
  charge_C_.assign(patches_.size(), 0.0);
}

std::size_t WallChargeMesh::PatchAt(Wall wall, const Vec3& x) const {
  const double phi = std::atan2(x.y(), x.x());
  const double turn = (phi < 0.0 ? phi + 2.0 * kPi : phi) / (2.0 * kPi);
  if (wall == Wall::kSide) {
    const int b = std::clamp(static_cast<int>(x.z() / container_.height_m * side_bands_), 0, side_bands_ - 1);
    const int j = std::clamp(static_cast<int>(turn * side_sectors_), 0, side_sectors_ - 1);
    return side_offset_ + static_cast<std::size_t>(b * side_sectors_ + j);
  }
  const double rho = std::hypot(x.x(), x.y());
  const int k = std::clamp(static_cast<int>(rho / container_.radius_m * base_rings_), 0, base_rings_ - 1);
  const int m = ring_sectors_[static_cast<std::size_t>(k)];
  const int j = std::clamp(static_cast<int>(turn * m), 0, m - 1);
  const std::size_t offset = wall == Wall::kBase ? 0 : lid_offset_;
  return offset + static_cast<std::size_t>(ring_first_patch_[static_cast<std::size_t>(k)] + j);
}

double WallChargeMesh::TotalCharge_C() const {
  return std::accumulate(charge_C_.begin(), charge_C_.end(), 0.0);
}

namespace {
Vec3 PatchFieldSwitched(const WallPatch& p, double q, const Vec3& x, double exact_within_edges) {
  if ((x - p.centre_m).squaredNorm() < exact_within_edges * exact_within_edges * p.area_m2)
    return UniformSquareField_V_per_m(q, p.area_m2, p.centre_m, p.tangent_u, p.tangent_v, x);
  return SquareMultipoleField_V_per_m(q, p.area_m2, p.centre_m, p.tangent_u, p.tangent_v, x);
}
}  // namespace

Vec3 WallChargeMesh::PatchField_V_per_m(std::size_t k, const Vec3& x) const {
  return PatchFieldSwitched(patches_[k], charge_C_[k], x, kPatchExactWithinEdges);
}

double WallChargeMesh::PatchFieldAlong_V_per_m(std::size_t k, const Vec3& x, const Vec3& direction) const {
  return PatchFieldAlongWithCharge(k, charge_C_[k], x, direction);
}

double WallChargeMesh::PatchFieldAlongPerCharge_V_per_m_C(std::size_t k, const Vec3& x, const Vec3& direction) const {
  return PatchFieldAlongWithCharge(k, 1.0, x, direction);
}

double WallChargeMesh::PatchFieldAlongWithCharge(std::size_t k, double q, const Vec3& x, const Vec3& direction) const {
  const WallPatch& p = patches_[k];
  const Vec3 n = p.tangent_u.cross(p.tangent_v);
  const Vec3 d = x - p.centre_m;
  const double half = 0.5 * std::sqrt(p.area_m2);
  // In the plane as UniformSquareField_V_per_m takes it, and direction x n = 0.
  if (std::abs(d.dot(n)) < 1e-9 * half && direction.cross(n).squaredNorm() == 0.0) {
    const bool on_square = std::abs(d.dot(p.tangent_u)) < half && std::abs(d.dot(p.tangent_v)) < half;
    if (!on_square) return 0.0;
    return q / p.area_m2 / (2.0 * kVacuumPermittivity_F_per_m) * n.dot(direction);
  }
  return PatchFieldSwitched(p, q, x, kPatchExactWithinEdges).dot(direction);
}

Eigen::Matrix3d WallChargeMesh::PatchQuadrupole_C_m2(std::size_t k) const {
  const WallPatch& p = patches_[k];
  const Vec3 n = p.tangent_u.cross(p.tangent_v);
  return (charge_C_[k] * p.area_m2 / 12.0) *
         (p.tangent_u * p.tangent_u.transpose() + p.tangent_v * p.tangent_v.transpose() - 2.0 * n * n.transpose());
}

Vec3 WallChargeMesh::ExactPatchField_V_per_m(std::size_t k, const Vec3& x) const {
  const WallPatch& p = patches_[k];
  return UniformSquareField_V_per_m(charge_C_[k], p.area_m2, p.centre_m, p.tangent_u, p.tangent_v, x);
}

Vec3 WallChargeMesh::Field_V_per_m(const Vec3& x) const {
  constexpr double kExactWithin = 5.0;
  Vec3 e = Vec3::Zero();
  for (std::size_t p = 0; p < patches_.size(); ++p) {
    if (charge_C_[p] == 0.0) continue;
    e += PatchFieldSwitched(patches_[p], charge_C_[p], x, kExactWithin);
  }
  return e;
}

}  // namespace tribo::dem
