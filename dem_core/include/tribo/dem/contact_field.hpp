// The electric field at charging contacts, fast: a near part summed exactly
// at the contact point from the current positions and charges, and a far part
// from Barnes-Hut trees (for the particles P3M on request), evaluated once per particle when the cache is
// refreshed and held until the next refresh.
//
// Which sources are near is fixed at the refresh: for particle i, the
// particles j with |x_i - x_j| < r_i + r_j + margin and the wall patches that
// any point within r_i + margin of x_i can lie on. The far part of i is the
// tree field minus those near sources, so every source is counted exactly
// once however the particles move afterwards. The caller refreshes before
// a particle touching a wall has moved margin (so the patch under every
// wall contact is near) or any particle has moved margin relative to the
// bed (StaleParts); a contact partner that is not near is taken out of
// the far part by its own term.
//
// The far particle field is kept at the particle centre with its gradient,
// E_far(c) = E_far(x_i) + G_i (c - x_i - u), u the bed's mean displacement
// since the refresh (the far sources move with it), so its error is second order in
// r_i / (distance to the nearest far source). The far wall field of a
// particle near walls is kept at the centre and at its projection onto each
// wall it has near patches on (its anchors), and interpolated linearly in the
// height above the wall nearest to the evaluation point: the charged wall
// with the near patches cut out has a normal field that grows from 0 at the
// wall on the scale of the hole. Its in-plane variation is not followed (a
// gradient from point-charge patches is worse than none this close).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "tribo/dem/container.hpp"
#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/p3m_field.hpp"
#include "tribo/dem/particles.hpp"
#include "tribo/dem/types.hpp"
#include "tribo/dem/wall_charge.hpp"

namespace tribo::dem {

struct ContactFieldOptions {
  double near_margin_m = 1.0e-3;        // > 0; see above
  // Trees for the far parts. The particles' is wider than the solver's
  // default (0.4): only sources beyond the near set are approximated, the
  // gradient carries the error at the contact point further, and the
  // refresh is the cost. It is evaluated per group of up to 32 particles
  // (BarnesHutField::FieldsAt), whose opening test is stricter than one per
  // particle, so 0.7 grouped is as accurate as 0.6 per particle and faster.
  // The wall charge's field at the particle centres uses 0.6; at the anchors
  // on the walls it keeps 0.4: the normal field at the wall is what a wall
  // contact charges against. Leaves of 16 particles; the wall trees keep 8.
  // (The errors and timings behind these choices: docs/benchmarks.md.)
  BarnesHutField::Options particle_tree{0.7, 16, 32};
  // The solver of the particles' far field (field and gradient at every
  // particle at a refresh): the tree above or P3M (particle_mesh), whose
  // cost grows as N (config charging.field_solver = "barnes_hut" | "p3m").
  ParticleFieldSolver particle_solver = ParticleFieldSolver::kBarnesHut;
  // P3M for the particles. Its error at contact points is dominated by the
  // far part's expansion about the centre, as Barnes-Hut's, so a mesh lighter
  // than the solver's own defaults serves: order 5, sigma = h, r_c = 3 sigma
  // (a lighter one still costs accuracy; docs/benchmarks.md). Its
  // spacing, unless given, is particle_mesh_spacing_in_diameters times the
  // mean particle diameter (the packing sets the charges' spacing where they
  // are; the bounding box of a vibrated bed would not), fixed at the first
  // refresh, so that the kernel transforms P3MField keeps for its last few
  // padded grids serve the later refreshes.
  P3MField::Options particle_mesh = [] {
    P3MField::Options o;
    o.order = 5;
    o.sigma_in_spacings = 1.0;
    o.cutoff_in_sigmas = 3.0;
    return o;
  }();
  double particle_mesh_spacing_in_diameters = 1.2;  // > 0
  // Whether CentreField_V_per_m is wanted (the electrostatic forces): the
  // wall part then also sums its near patches' fields at the centres.
  bool centre_fields = true;
  // The wall trees carry each patch's quadrupole, so a patch reached one by
  // one needs its own field (WallChargeMesh::PatchField_V_per_m) only where
  // that is the exact square, within kPatchExactWithinEdges = 1.5 edges:
  // 2.7 extents covers it for every patch shape (extent >= the radius
  // sqrt(area / pi) of a disc of the patch's area, 1.5 / sqrt(1 / pi) = 2.66).
  BarnesHutField::Options wall_tree{0.6, 8, 32, 2.7};
  BarnesHutField::Options wall_tree_at_walls{0.4, 8, 32, 2.7};
  std::string Validate() const;
};

// The two halves of the contact field's cache: the particles' near sets and
// far field, and the wall's near patches, anchors and far field.
struct ContactFieldParts {
  bool particles = true;
  bool wall = true;
  // With particles: keep the particle near sets and refresh only the far
  // field. For a refresh the charges call for (SetChargeScales) between two
  // checks of StaleParts, which keep the near sets valid while the particles
  // move less than its slack; the next check measures the motion from where
  // the near sets were made. Only for the same bed the near sets were made
  // for (a different bed of as many particles would keep wrong ones).
  bool keep_particle_near_sets = false;
  bool any() const { return particles || wall; }
};

class ContactField {
 public:
  ContactField(const CylinderContainer& container, const ContactFieldOptions& options);

  using Parts = ContactFieldParts;
  // Rebuilds the near sets and far fields of the given parts from the
  // current state (both on the first call).
  void Refresh(const ParticleArrays& particles, const WallChargeMesh* wall, int num_threads,
               Parts parts = Parts{});
  bool refreshed() const { return !far_particle_field_.empty(); }
  // The parts whose near sets may miss a contact that can form while each
  // particle moves less than `slack` more. The wall part: a particle within
  // slack of a wall has moved a margin since the wall part's refresh. The
  // particle part: a particle has moved a margin relative to the bed's mean
  // displacement (pair distances then have changed by at most 2 margin; a
  // contact partner from outside the near set is taken out of the far part
  // exactly, see ParticleField_V_per_m, so this bounds only how stale the
  // far part of the other particles gets). The bed moving as a whole (it
  // does, twice per vibration period) keeps the particle part. Records the
  // mean displacement, which the far particle field follows.
  Parts StaleParts(const ParticleArrays& particles, double slack_m);
  // Follows a reordering of the particles (new index k was old_index[k]).
  void Renumber(std::span<const std::uint32_t> old_index);

  // Field at point c near particle i (its contact point) of every particle
  // except i and `partner` (kNoSource: none).
  Vec3 ParticleField_V_per_m(const ParticleArrays& particles, std::size_t i, const Vec3& c,
                             std::size_t partner = kNoSource) const;
  // A near source's part of a field along a direction, per coulomb of its
  // charge.
  struct SourceTerm {
    std::uint32_t source;  // particle or patch index
    double per_charge;     // V/m per C
  };
  // ParticleField_V_per_m(particles, i, c, partner).dot(direction) (when
  // particle_field) plus WallFieldAlong_V_per_m(*wall, i, c, direction)
  // (when wall_field), split so that it can be formed later with the near
  // sources' charges of then: returns the far parts and appends the near
  // particles' and near patches' terms (the same sum to rounding).
  double FieldAlongTerms(const ParticleArrays& particles, const WallChargeMesh* wall, std::size_t i, const Vec3& c,
                         std::size_t partner, const Vec3& direction, bool particle_field, bool wall_field,
                         std::vector<SourceTerm>& particle_terms, std::vector<SourceTerm>& patch_terms) const;
  // Field at point c near particle i of the charge on the wall patches.
  Vec3 WallField_V_per_m(const WallChargeMesh& wall, std::size_t i, const Vec3& c) const;
  // WallField_V_per_m(...).dot(direction) (the same but next to a patch
  // edge, see PatchFieldAlong_V_per_m), with the
  // near patches by WallChargeMesh::PatchFieldAlong_V_per_m (no square to
  // evaluate for the patches of a flat wall a contact point lies on).
  double WallFieldAlong_V_per_m(const WallChargeMesh& wall, std::size_t i, const Vec3& c,
                                const Vec3& direction) const;
  // Field at particle i's centre, of all other particles and the wall
  // charge, as at the refresh with the charge scales applied (for the
  // electrostatic force).
  // Needs options centre_fields (std::logic_error without).
  Vec3 CentreField_V_per_m(std::size_t i) const {
    if (!options_.centre_fields) throw std::logic_error("ContactField::CentreField_V_per_m: options centre_fields is off");
    return particle_scale_ * centre_particle_field_[i] + wall_scale_ * centre_wall_field_[i];
  }

  // Charging between refreshes: the far parts hold the charges of the
  // refresh, scaled by (sum of particle charges now) / (sum at the refresh)
  // and likewise for the wall. Exact while the charge pattern grows
  // self-similarly, as it does while a bed charges up from neutral; the
  // caller refreshes when a scale leaves [1/limit, limit] and the part's
  // field could be off by more than ignorable_field: |scale - 1| times the
  // part's largest far field at the refresh (the change the scaling stands
  // for) exceeds it.
  // Returns the parts whose scale is undefined (zero sum at the refresh,
  // some charge now) or out of bounds: refresh those.
  Parts SetChargeScales(double particle_charge_sum_C, double wall_charge_sum_C, double limit,
                        double ignorable_field_V_per_m = 0.0);

  // Near sets, for tests: particles (in no particular order) and patches
  // (ascending) of particle i.
  std::span<const std::uint32_t> NearParticles(std::size_t i) const {
    return {near_particle_.data() + near_particle_begin_[i], near_particle_.data() + near_particle_begin_[i + 1]};
  }
  std::span<const std::uint32_t> NearPatches(std::size_t i) const {
    return {near_patch_.data() + near_patch_begin_[i], near_patch_.data() + near_patch_begin_[i + 1]};
  }
  std::size_t MemoryBytes() const;

  // Checkpoints (state_archive.hpp): the near sets, far fields, anchors,
  // positions and charge sums of the last refreshes and the charge scales;
  // with P3M the mesh spacing and the padded grids of its kept kernels
  // (recomputed on loading, so later refreshes choose their grids as the
  // saved field would have). The patch grid is remade from `wall`.
  template <class Visitor>
  void VisitState(Visitor& v, const WallChargeMesh* wall, int num_threads);

 private:
  void RestoreParticleMesh(double mesh_spacing_m, const std::vector<std::int64_t>& grids, int num_threads);
  void RefreshParticles(const ParticleArrays& particles, int num_threads, bool keep_near_sets);
  // The particle near sets at the current positions.
  void BuildNearParticles(const ParticleArrays& particles, int num_threads);
  // The solver's field and gradient at every centre, less the near particles'.
  void ComputeFarParticleField(const ParticleArrays& particles, int num_threads);
  void RefreshWall(const ParticleArrays& particles, const WallChargeMesh* wall, int num_threads);
  // Appends the patches whose centre is within `radius` of x (a static grid
  // over the mesh) to `out`, sorted from out[row_start] on.
  void PatchesNear(const Vec3& x, double radius, std::vector<std::uint32_t>& out, std::size_t row_start) const;
  void BuildPatchGrid(const WallChargeMesh& wall);
  // The far wall field at point c near particle i (scale applied).
  Vec3 FarWallField_V_per_m(std::size_t i, const Vec3& c) const;
  // The far particle field at point c near particle i without `partner`
  // (scale applied).
  Vec3 FarParticleField_V_per_m(std::size_t i, const Vec3& c, std::size_t partner) const;
  // The point of wall w closest to x, and the wall's normal there (into the container).
  void WallPoint(Wall w, const Vec3& x, Vec3& point, Vec3& normal) const;

  struct Anchor {
    Vec3 point_m, normal, far_field_V_per_m;
  };

  CylinderContainer container_;
  ContactFieldOptions options_;
  std::unique_ptr<P3MField> particle_mesh_;  // particle_solver kP3M: kept across refreshes (its kernel)
  std::vector<Vec3> position_at_refresh_m_;     // at the particle part's refresh (the far field's)
  std::vector<Vec3> position_at_near_sets_m_;   // where the particle near sets were made
  std::vector<double> charge_at_refresh_C_;
  std::vector<Vec3> wall_position_at_refresh_m_;  // at the wall part's refresh
  Vec3 mean_displacement_m_ = Vec3::Zero();  // of the bed since the refresh, at the last check
  std::vector<std::uint32_t> near_particle_begin_, near_particle_;
  std::vector<std::uint32_t> near_patch_begin_, near_patch_;
  std::vector<Vec3> far_particle_field_;     // at the centre
  std::vector<Eigen::Matrix3d> far_particle_gradient_;  // its gradient there
  std::vector<Vec3> far_wall_field_centre_;  // at the centre
  std::vector<std::uint32_t> anchor_begin_;  // anchors of particle i: anchor_[anchor_begin_[i] ..)
  std::vector<Anchor> anchor_;
  std::vector<Vec3> centre_particle_field_, centre_wall_field_;
  double particle_charge_sum_at_refresh_C_ = 0.0, wall_charge_sum_at_refresh_C_ = 0.0;
  double particle_scale_ = 1.0, wall_scale_ = 1.0;
  // The largest far field of each part at its refresh (particles: at the
  // centres; wall: at the centres and anchors).
  double max_far_particle_field_V_per_m_ = 0.0, max_far_wall_field_V_per_m_ = 0.0;
  // Patch grid: cells of edge patch_cell_m_ over the container's bounding box.
  const WallChargeMesh* patch_grid_mesh_ = nullptr;
  double patch_cell_m_ = 0.0, max_patch_extent_m_ = 0.0;
  std::array<int, 3> patch_dims_ = {0, 0, 0};
  Vec3 patch_lower_ = Vec3::Zero();
  std::vector<std::uint32_t> patch_cell_begin_, patch_cell_index_;
};

template <class Visitor>
void ContactField::VisitState(Visitor& v, const WallChargeMesh* wall, int num_threads) {
  v.Sized("position_at_refresh_m", position_at_refresh_m_);
  v.Sized("position_at_near_sets_m", position_at_near_sets_m_);
  v.Sized("charge_at_refresh_C", charge_at_refresh_C_);
  v.Sized("wall_position_at_refresh_m", wall_position_at_refresh_m_);
  v("mean_displacement_m", mean_displacement_m_);
  v.Sized("near_particle_begin", near_particle_begin_);
  v("near_particle", near_particle_);
  v.Sized("near_patch_begin", near_patch_begin_);
  v("near_patch", near_patch_);
  v.Sized("far_particle_field_V_per_m", far_particle_field_);
  v.Sized("far_particle_gradient_V_per_m2", far_particle_gradient_);
  v.Sized("far_wall_field_centre_V_per_m", far_wall_field_centre_);
  v.Sized("anchor_begin", anchor_begin_);
  std::vector<Vec3> anchor_point, anchor_normal, anchor_field;
  if constexpr (!Visitor::kLoading) {
    for (const Anchor& a : anchor_) {
      anchor_point.push_back(a.point_m);
      anchor_normal.push_back(a.normal);
      anchor_field.push_back(a.far_field_V_per_m);
    }
  }
  v("anchor_point_m", anchor_point);
  v("anchor_normal", anchor_normal);
  v("anchor_far_field_V_per_m", anchor_field);
  v.Sized("centre_particle_field_V_per_m", centre_particle_field_);
  v.Sized("centre_wall_field_V_per_m", centre_wall_field_);
  v("particle_charge_sum_at_refresh_C", particle_charge_sum_at_refresh_C_);
  v("wall_charge_sum_at_refresh_C", wall_charge_sum_at_refresh_C_);
  v("particle_scale", particle_scale_);
  v("wall_scale", wall_scale_);
  v("max_far_particle_field_V_per_m", max_far_particle_field_V_per_m_);
  v("max_far_wall_field_V_per_m", max_far_wall_field_V_per_m_);
  double mesh_spacing_m = particle_mesh_ ? particle_mesh_->mesh_spacing_option_m() : 0.0;
  std::vector<std::int64_t> grids;
  if constexpr (!Visitor::kLoading) {
    if (particle_mesh_)
      for (const auto& g : particle_mesh_->kept_kernel_grids()) grids.insert(grids.end(), g.begin(), g.end());
  }
  v("p3m_mesh_spacing_m", mesh_spacing_m);
  v("p3m_kept_kernel_grids", grids);
  if constexpr (Visitor::kLoading) {
    const std::size_t particles = far_particle_field_.size();
    v.ExpectRows("near_particle_begin", near_particle_begin_, near_particle_.size());
    v.ExpectIndices("near_particle", near_particle_, particles);
    v.ExpectRows("near_patch_begin", near_patch_begin_, near_patch_.size());
    v.ExpectIndices("near_patch", near_patch_, wall ? wall->size() : 0);
    v.ExpectRows("anchor_begin", anchor_begin_, anchor_point.size());
    v.Expect("anchor_normal", anchor_normal.size(), anchor_point.size());
    v.Expect("anchor_far_field_V_per_m", anchor_field.size(), anchor_point.size());
    anchor_.resize(anchor_point.size());
    for (std::size_t k = 0; k < anchor_.size(); ++k) anchor_[k] = Anchor{anchor_point[k], anchor_normal[k], anchor_field[k]};
    try {
      RestoreParticleMesh(mesh_spacing_m, grids, num_threads);
    } catch (const std::invalid_argument& e) {
      v.Fail("p3m_kept_kernel_grids", e.what());
    }
    if (wall) BuildPatchGrid(*wall);
  }
}

}  // namespace tribo::dem
