// Charge deposited on the container walls, stored on a mesh of patches
// (base and lid: equal-area rings x sectors; side: bands x sectors). Each
// patch is a uniformly charged flat square of the patch's area in the local
// tangent plane, whose field is exact (not a point charge): it tends to
// sigma / (2 eps0) at the surface and to q / (4 pi eps0 d^2) far away.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tribo/dem/container.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

struct WallMeshOptions {
  double patch_size_m = 1.0e-3;  // target edge of a patch, > 0 (sets the ring, band and sector counts)
  std::string Validate() const;
};

struct WallPatch {
  Wall wall = Wall::kBase;
  Vec3 centre_m = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();   // into the container
  Vec3 tangent_u = Vec3::UnitX();  // edges of the equivalent square
  Vec3 tangent_v = Vec3::UnitY();
  double area_m2 = 0.0;
  double extent_m = 0.0;         // every point of the patch lies within this distance of centre_m
};

class WallChargeMesh {
 public:
  WallChargeMesh(const CylinderContainer& container, const WallMeshOptions& options);

  // The patch holding a point of wall `wall` (the point is projected onto it).
  std::size_t PatchAt(Wall wall, const Vec3& point_m) const;
  void Deposit(std::size_t patch, double charge_C) { charge_C_[patch] += charge_C; }

  std::span<const WallPatch> patches() const { return patches_; }
  std::span<const double> charge_C() const { return charge_C_; }
  std::span<double> mutable_charge_C() { return charge_C_; }
  double TotalCharge_C() const;
  std::size_t size() const { return patches_.size(); }

  // Field of patch k at a point: exact for the equivalent uniformly charged
  // square within kPatchExactWithinEdges of its edge from its centre, its
  // monopole and quadrupole beyond (there within 1.5e-2 of the patch's own
  // field, which at 1.5 edges is 7 % of the sigma / (2 eps0) next to a
  // patch; the wall field at contacts in the contact-field test moved from
  // 3.9e-3 to 4.0e-3 against exact squares within 2.5 edges).
  Vec3 PatchField_V_per_m(std::size_t k, const Vec3& point_m) const;
  // PatchField_V_per_m(k, point).dot(direction), but without evaluating the
  // square when the point lies in the patch's plane
  // and `direction` is along its normal (a contact point on the base or the
  // lid): there the field along the normal is sigma / (2 eps0) on the
  // square (taken on its front side, as PatchField_V_per_m does) and 0 off
  // it, the rest of the field lying in the plane. That is the limit on the
  // plane; PatchField_V_per_m takes such a point 1e-9 half-edges h in front,
  // which differs by ~1e-9 h / (pi delta) of sigma / (2 eps0) at a distance
  // delta from the square's edge (1e-6 at 0.1 um) and by ~1e-9 elsewhere.
  double PatchFieldAlong_V_per_m(std::size_t k, const Vec3& point_m, const Vec3& direction) const;
  // The same per coulomb on patch k (the field is linear in its charge).
  double PatchFieldAlongPerCharge_V_per_m_C(std::size_t k, const Vec3& point_m, const Vec3& direction) const;
  // The quadrupole about its centre of patch k's equivalent square with its
  // present charge, q a^2 / 12 (u u^T + v v^T - 2 n n^T) (the one of the
  // multipole field beyond kPatchExactWithinEdges).
  Eigen::Matrix3d PatchQuadrupole_C_m2(std::size_t k) const;
  // The exact field of the square everywhere (for checks).
  Vec3 ExactPatchField_V_per_m(std::size_t k, const Vec3& point_m) const;
  // Field of all patches at a point (direct summation; exact within 5
  // edges, monopole + quadrupole beyond: within 1.2e-4 of each patch's field).
  Vec3 Field_V_per_m(const Vec3& point_m) const;
  static constexpr double kPatchExactWithinEdges = 1.5;

  // Checkpoints (state_archive.hpp): the patch charges (the geometry comes
  // from the options).
  template <class Visitor>
  void VisitState(Visitor& v) {
    const std::size_t n = charge_C_.size();
    v("charge_C", charge_C_);
    if constexpr (Visitor::kLoading) v.Expect("charge_C", charge_C_.size(), n);
  }

 private:
  double PatchFieldAlongWithCharge(std::size_t k, double charge_C, const Vec3& point_m, const Vec3& direction) const;

  CylinderContainer container_;
  int base_rings_ = 1, base_sectors_per_ring_unit_ = 1, side_bands_ = 1, side_sectors_ = 1;
  std::vector<int> ring_first_patch_;   // base ring k starts at patch ring_first_patch_[k]
  std::vector<int> ring_sectors_;
  std::size_t lid_offset_ = 0, side_offset_ = 0;
  std::vector<WallPatch> patches_;
  std::vector<double> charge_C_;
};

// Field at `point` of a uniformly charged square (charge q, area A) centred
// at `centre` in the plane spanned by the unit vectors u, v (normal u x v).
Vec3 UniformSquareField_V_per_m(double charge_C, double area_m2, const Vec3& centre_m,
                                const Vec3& u, const Vec3& v, const Vec3& point_m);
// Its monopole and quadrupole: the square's quadrupole (about its centre,
// sum q (3 d d^T - |d|^2 I)) is q A / 12 (u u^T + v v^T - 2 n n^T). The
// relative error against the exact field at distance d from the centre,
// worst direction, is 8.7e-2, 1.5e-2, 4.7e-3, 9.1e-4, 1.2e-4 at d = 1, 1.5,
// 2, 3, 5 edges (a point charge: 0.24, 0.11, 6.2e-2, 2.8e-2, 1.0e-2).
Vec3 SquareMultipoleField_V_per_m(double charge_C, double area_m2, const Vec3& centre_m, const Vec3& u,
                                  const Vec3& v, const Vec3& point_m);

}  // namespace tribo::dem
