// Near/far split of the field at charging contacts (see contact_field.hpp).
#include "tribo/dem/contact_field.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>

#include "tribo/dem/cell_list.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"
#include "parallel.hpp"

namespace tribo::dem {

namespace {

constexpr double kCoulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);

Vec3 PointChargeField(double q, const Vec3& source, const Vec3& x) {
  const Vec3 d = x - source;
  const double d2 = d.squaredNorm();
  if (d2 == 0.0) return Vec3::Zero();
  return (kCoulomb * q / (d2 * std::sqrt(d2))) * d;
}

}  // namespace

std::string ContactFieldOptions::Validate() const {
  if (!(near_margin_m > 0.0) || !std::isfinite(near_margin_m)) {
    std::ostringstream out;
    out << "charging.near_field_margin_m must be > 0; got " << near_margin_m;
    return out.str();
  }
  for (const auto* t : {&particle_tree, &wall_tree, &wall_tree_at_walls})
    if (const std::string m = t->Validate(); !m.empty()) return m;
  if (!(particle_mesh_spacing_in_diameters > 0.0) || !std::isfinite(particle_mesh_spacing_in_diameters)) {
    std::ostringstream out;
    out << "particle_mesh_spacing_in_diameters must be > 0; got " << particle_mesh_spacing_in_diameters;
    return out.str();
  }
  return particle_mesh.Validate();
}

ContactField::ContactField(const CylinderContainer& container, const ContactFieldOptions& options)
    : container_(container), options_(options) {
  if (const std::string m = options_.Validate(); !m.empty()) throw ConfigError(m);
}

void ContactField::RestoreParticleMesh(double mesh_spacing_m, const std::vector<std::int64_t>& grids,
                                       int num_threads) {
  if (!(mesh_spacing_m > 0.0)) {
    particle_mesh_.reset();
    return;
  }
  if (grids.size() % 3 != 0)
    throw std::invalid_argument(std::to_string(grids.size()) + " values, not a multiple of 3");
  P3MField::Options mesh = options_.particle_mesh;
  mesh.mesh_spacing_m = mesh_spacing_m;
  particle_mesh_ = std::make_unique<P3MField>(mesh);
  std::vector<std::array<int, 3>> padded(grids.size() / 3);
  for (std::size_t k = 0; k < padded.size(); ++k)
    for (int d = 0; d < 3; ++d) padded[k][d] = static_cast<int>(grids[3 * k + d]);
  particle_mesh_->RestoreKeptKernels(padded, num_threads);
}

void ContactField::BuildPatchGrid(const WallChargeMesh& wall) {
  patch_grid_mesh_ = &wall;
  const auto patches = wall.patches();
  max_patch_extent_m_ = 0.0;
  for (const WallPatch& p : patches) max_patch_extent_m_ = std::max(max_patch_extent_m_, p.extent_m);
  // Cells about as large as a query radius, so that a query visits few cells.
  patch_cell_m_ = std::max(2.0 * max_patch_extent_m_, 1e-6);
  const double r = container_.radius_m;
  patch_lower_ = Vec3(-r, -r, 0.0) - Vec3::Constant(patch_cell_m_);
  const Vec3 upper = Vec3(r, r, container_.height_m) + Vec3::Constant(patch_cell_m_);
  for (int a = 0; a < 3; ++a)
    patch_dims_[a] = std::max(1, static_cast<int>(std::ceil((upper[a] - patch_lower_[a]) / patch_cell_m_)));
  const std::size_t cells = static_cast<std::size_t>(patch_dims_[0]) * patch_dims_[1] * patch_dims_[2];
  auto cell_of = [&](const Vec3& x) {
    int c[3];
    for (int a = 0; a < 3; ++a)
      c[a] = std::clamp(static_cast<int>((x[a] - patch_lower_[a]) / patch_cell_m_), 0, patch_dims_[a] - 1);
    return (static_cast<std::size_t>(c[2]) * patch_dims_[1] + c[1]) * patch_dims_[0] + c[0];
  };
  patch_cell_begin_.assign(cells + 1, 0);
  for (const WallPatch& p : patches) ++patch_cell_begin_[cell_of(p.centre_m) + 1];
  for (std::size_t c = 0; c < cells; ++c) patch_cell_begin_[c + 1] += patch_cell_begin_[c];
  patch_cell_index_.assign(patches.size(), 0);
  std::vector<std::uint32_t> fill(patch_cell_begin_.begin(), patch_cell_begin_.end() - 1);
  for (std::uint32_t k = 0; k < patches.size(); ++k) patch_cell_index_[fill[cell_of(patches[k].centre_m)]++] = k;
}

void ContactField::PatchesNear(const Vec3& x, double radius, std::vector<std::uint32_t>& out,
                               std::size_t row_start) const {
  const auto patches = patch_grid_mesh_->patches();
  int lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::clamp(static_cast<int>(std::floor((x[a] - radius - patch_lower_[a]) / patch_cell_m_)), 0, patch_dims_[a] - 1);
    hi[a] = std::clamp(static_cast<int>(std::floor((x[a] + radius - patch_lower_[a]) / patch_cell_m_)), 0, patch_dims_[a] - 1);
  }
  for (int cz = lo[2]; cz <= hi[2]; ++cz)
    for (int cy = lo[1]; cy <= hi[1]; ++cy)
      for (int cx = lo[0]; cx <= hi[0]; ++cx) {
        const std::size_t c = (static_cast<std::size_t>(cz) * patch_dims_[1] + cy) * patch_dims_[0] + cx;
        for (std::uint32_t s = patch_cell_begin_[c]; s < patch_cell_begin_[c + 1]; ++s) {
          const std::uint32_t k = patch_cell_index_[s];
          const double reach = radius + patches[k].extent_m;
          if ((patches[k].centre_m - x).squaredNorm() < reach * reach) out.push_back(k);
        }
      }
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(row_start), out.end());
}

void ContactField::WallPoint(Wall w, const Vec3& x, Vec3& point, Vec3& normal) const {
  if (w == Wall::kBase) {
    normal = Vec3::UnitZ();
    point = Vec3(x.x(), x.y(), 0.0);
  } else if (w == Wall::kLid) {
    normal = -Vec3::UnitZ();
    point = Vec3(x.x(), x.y(), container_.height_m);
  } else {
    const double rho = std::hypot(x.x(), x.y());
    const Vec3 radial = rho > 0.0 ? Vec3(x.x() / rho, x.y() / rho, 0.0) : Vec3::UnitX();
    normal = -radial;
    point = Vec3(radial.x() * container_.radius_m, radial.y() * container_.radius_m, x.z());
  }
}

void ContactField::Refresh(const ParticleArrays& p, const WallChargeMesh* wall, int num_threads, Parts parts) {
  const auto n = static_cast<std::uint32_t>(p.size());
  if (n != position_at_refresh_m_.size()) parts = Parts{true, true};  // first refresh, or a new bed
  if (parts.particles) RefreshParticles(p, num_threads, parts.keep_particle_near_sets);
  if (parts.wall) RefreshWall(p, wall, num_threads);
}

void ContactField::RefreshParticles(const ParticleArrays& p, int num_threads, bool keep_near_sets) {
  const auto n = static_cast<std::uint32_t>(p.size());
  position_at_refresh_m_ = p.position_m;
  charge_at_refresh_C_ = p.charge_C;
  mean_displacement_m_.setZero();
  if (!keep_near_sets || position_at_near_sets_m_.size() != n) {
    position_at_near_sets_m_ = p.position_m;
    BuildNearParticles(p, num_threads);
  }
  ComputeFarParticleField(p, num_threads);
}

void ContactField::BuildNearParticles(const ParticleArrays& p, int num_threads) {
  const auto n = static_cast<std::uint32_t>(p.size());
  const double margin = options_.near_margin_m;

  // Near particles: a cell list with cells half as wide as the largest
  // pair's reach (fewer candidates than cells as wide: 5^3 half cells hold
  // ~0.58 of the 3^3 whole cells' volume), one pass per thread into its own
  // buffer, then joined in order. Rows are in cell order, not sorted.
  const double cutoff_max = 2.0 * p.MaxRadius_m() + margin;
  CellList cells;
  {
    Vec3 lo = p.position_m[0], hi = p.position_m[0];
    for (const Vec3& x : p.position_m) {
      lo = lo.cwiseMin(x);
      hi = hi.cwiseMax(x);
    }
    cells.Bin(p.position_m, lo, hi, 0.5 * cutoff_max);
  }
  const auto dims = cells.dims();
  const auto cell_start = cells.cell_start();
  const auto cell_particle = cells.cell_particle();
  // Positions and radii in cell order, one array per coordinate, so that
  // the candidates of a run of cells are read contiguously.
  std::vector<double> cell_x(n), cell_y(n), cell_z(n), cell_radius(n);
  for (std::uint32_t s = 0; s < n; ++s) {
    const std::uint32_t j = cell_particle[s];
    cell_x[s] = p.position_m[j].x();
    cell_y[s] = p.position_m[j].y();
    cell_z[s] = p.position_m[j].z();
    cell_radius[s] = p.radius_m[j];
  }
  const int threads = std::max(1, num_threads);
  std::vector<std::vector<std::uint32_t>> found(static_cast<std::size_t>(threads));
  near_particle_begin_.assign(n + 1, 0);
  detail::RunOnThreads(num_threads, n, [&](int t, int num) {
    const auto [first, last] = RowBlock(n, t, num);
    std::vector<std::uint32_t>& out = found[static_cast<std::size_t>(t)];
    out.clear();
    // The candidate runs of one particle: one x-run of cells per (y, z) is
    // contiguous in the CSR.
    std::array<std::uint32_t, 25> run_first{}, run_last{};
    for (std::uint32_t i = first; i < last; ++i) {
      const double xi = p.position_m[i].x(), yi = p.position_m[i].y(), zi = p.position_m[i].z();
      const double reach_i = p.radius_m[i] + margin;
      const auto c = cells.CellOf(p.position_m[i]);
      const int x_lo = std::max(c[0] - 2, 0), x_hi = std::min(c[0] + 2, dims[0] - 1);
      int runs = 0;
      std::size_t candidates = 0;
      for (int z = std::max(c[2] - 2, 0); z <= std::min(c[2] + 2, dims[2] - 1); ++z)
        for (int y = std::max(c[1] - 2, 0); y <= std::min(c[1] + 2, dims[1] - 1); ++y) {
          run_first[runs] = cell_start[cells.Index(x_lo, y, z)];
          run_last[runs] = cell_start[cells.Index(x_hi, y, z) + 1];
          candidates += run_last[runs] - run_first[runs];
          ++runs;
        }
      // Branch-free: every candidate is written, the count advances only for
      // those within reach (the same rows, in the same order, as pushing
      // them one by one, without a mispredicted branch per candidate); the
      // row is sized once for all its candidates.
      const std::size_t row_start = out.size();
      out.resize(row_start + candidates);
      std::uint32_t* row = out.data() + row_start;
      std::size_t count = 0;
      for (int r = 0; r < runs; ++r)
        for (std::uint32_t s = run_first[r]; s < run_last[r]; ++s) {
          const double dx = xi - cell_x[s], dy = yi - cell_y[s], dz = zi - cell_z[s];
          const double reach = reach_i + cell_radius[s];
          const bool near = dx * dx + dy * dy + dz * dz < reach * reach && cell_particle[s] != i;
          row[count] = cell_particle[s];
          count += near ? 1 : 0;
        }
      out.resize(row_start + count);
      near_particle_begin_[i + 1] = static_cast<std::uint32_t>(count);
    }
  });
  for (std::uint32_t i = 0; i < n; ++i) near_particle_begin_[i + 1] += near_particle_begin_[i];
  near_particle_.clear();
  near_particle_.reserve(near_particle_begin_[n]);
  for (const auto& f : found) near_particle_.insert(near_particle_.end(), f.begin(), f.end());
}

void ContactField::ComputeFarParticleField(const ParticleArrays& p, int num_threads) {
  const auto n = static_cast<std::uint32_t>(p.size());
  far_particle_field_.assign(n, Vec3::Zero());
  far_particle_gradient_.assign(n, Eigen::Matrix3d::Zero());
  centre_particle_field_.assign(n, Vec3::Zero());
  particle_scale_ = 1.0;
  particle_charge_sum_at_refresh_C_ = 0.0;
  for (const double q : p.charge_C) particle_charge_sum_at_refresh_C_ += q;
  if (options_.particle_solver == ParticleFieldSolver::kP3M) {
    if (!particle_mesh_) {
      P3MField::Options mesh = options_.particle_mesh;
      if (mesh.mesh_spacing_m == 0.0 && n > 0) {
        double diameter_sum = 0.0;
        for (const double r : p.radius_m) diameter_sum += 2.0 * r;
        mesh.mesh_spacing_m = options_.particle_mesh_spacing_in_diameters * diameter_sum / n;
      }
      particle_mesh_ = std::make_unique<P3MField>(mesh);
    }
    particle_mesh_->Build(p.position_m, p.charge_C, {}, num_threads);
    particle_mesh_->FieldsAt(p.position_m, far_particle_field_, far_particle_gradient_, true, num_threads);
  } else {
    BarnesHutField particle_tree(options_.particle_tree);
    particle_tree.Build(p.position_m, p.charge_C);
    particle_tree.FieldsAt(p.position_m, far_particle_field_, far_particle_gradient_, true, nullptr, num_threads);
  }
  // Far part: the solver's field and gradient minus the near particles'.
  detail::RunOnThreads(num_threads, n, [&](int t, int num) {
    const auto [first, last] = RowBlock(n, t, num);
    for (std::uint32_t i = first; i < last; ++i) {
      const Vec3& x = p.position_m[i];
      centre_particle_field_[i] = far_particle_field_[i];
      for (const std::uint32_t j : NearParticles(i)) {
        const Vec3 d = x - p.position_m[j];
        const double d2 = d.squaredNorm();
        if (d2 == 0.0) continue;
        const double kq_d3 = kCoulomb * p.charge_C[j] / (d2 * std::sqrt(d2));
        far_particle_field_[i] -= kq_d3 * d;
        far_particle_gradient_[i] -= kq_d3 * (Eigen::Matrix3d::Identity() - (3.0 / d2) * d * d.transpose());
      }
    }
  });
  max_far_particle_field_V_per_m_ = 0.0;
  for (const Vec3& f : far_particle_field_) max_far_particle_field_V_per_m_ = std::max(max_far_particle_field_V_per_m_, f.norm());
}

void ContactField::RefreshWall(const ParticleArrays& p, const WallChargeMesh* wall, int num_threads) {
  const auto n = static_cast<std::uint32_t>(p.size());
  const double margin = options_.near_margin_m;
  wall_position_at_refresh_m_ = p.position_m;
  // Near patches: those a point within r_i + margin of x_i can lie on.
  near_patch_begin_.assign(n + 1, 0);
  near_patch_.clear();
  anchor_begin_.assign(n + 1, 0);
  anchor_.clear();
  if (wall != nullptr) {
    if (patch_grid_mesh_ != wall) BuildPatchGrid(*wall);
    // One pass per thread over its block into its own buffers, joined in order.
    const int threads = std::max(1, num_threads);
    std::vector<std::vector<std::uint32_t>> patches_of(static_cast<std::size_t>(threads));
    std::vector<std::vector<Anchor>> anchors_of(static_cast<std::size_t>(threads));
    detail::RunOnThreads(num_threads, n, [&](int t, int num) {
      const auto [first, last] = RowBlock(n, t, num);
      std::vector<std::uint32_t>& found = patches_of[static_cast<std::size_t>(t)];
      std::vector<Anchor>& anchors = anchors_of[static_cast<std::size_t>(t)];
      found.clear();
      anchors.clear();
      for (std::uint32_t i = first; i < last; ++i) {
        const Vec3& x = p.position_m[i];
        const double reach = p.radius_m[i] + margin;
        const double rho = std::hypot(x.x(), x.y());
        const double gap = std::min({x.z(), container_.height_m - x.z(), container_.radius_m - rho});
        const std::size_t row_start = found.size(), anchors_start = anchors.size();
        if (gap < reach + max_patch_extent_m_) PatchesNear(x, reach, found, row_start);
        near_patch_begin_[i + 1] = static_cast<std::uint32_t>(found.size() - row_start);
        bool on_wall[kNumWalls] = {false, false, false};
        for (std::size_t s = row_start; s < found.size(); ++s) on_wall[static_cast<int>(wall->patches()[found[s]].wall)] = true;
        for (int w = 0; w < kNumWalls; ++w) {
          if (!on_wall[w]) continue;
          Anchor a;
          WallPoint(static_cast<Wall>(w), x, a.point_m, a.normal);
          a.far_field_V_per_m = Vec3::Zero();
          anchors.push_back(a);
        }
        anchor_begin_[i + 1] = static_cast<std::uint32_t>(anchors.size() - anchors_start);
      }
    });
    for (std::uint32_t i = 0; i < n; ++i) {
      near_patch_begin_[i + 1] += near_patch_begin_[i];
      anchor_begin_[i + 1] += anchor_begin_[i];
    }
    for (const auto& f : patches_of) near_patch_.insert(near_patch_.end(), f.begin(), f.end());
    for (const auto& a : anchors_of) anchor_.insert(anchor_.end(), a.begin(), a.end());
  }

  // Far fields from the trees, without the near patches.
  BarnesHutField wall_tree(options_.wall_tree), wall_tree_at_walls(options_.wall_tree_at_walls);
  BarnesHutField::ExtendedSourceField patch_field;
  if (wall != nullptr) {
    std::vector<Vec3> centre;
    std::vector<double> extent;
    for (const WallPatch& patch : wall->patches()) {
      centre.push_back(patch.centre_m);
      extent.push_back(patch.extent_m);
    }
    // With the patches' own quadrupoles the trees need the patch field
    // (exact squares) only where it is exact (options: exact_within_extents).
    std::vector<Eigen::Matrix3d> quadrupole(wall->size());
    for (std::size_t k = 0; k < wall->size(); ++k) quadrupole[k] = wall->PatchQuadrupole_C_m2(k);
    wall_tree.Build(centre, wall->charge_C(), extent, quadrupole);
    wall_tree_at_walls.Build(centre, wall->charge_C(), extent, quadrupole);
    patch_field = [wall](std::size_t k, const Vec3& x) { return wall->PatchField_V_per_m(k, x); };
  }
  far_wall_field_centre_.assign(n, Vec3::Zero());
  centre_wall_field_.assign(n, Vec3::Zero());
  wall_scale_ = 1.0;
  wall_charge_sum_at_refresh_C_ = 0.0;
  if (wall != nullptr)
    for (const double q : wall->charge_C()) wall_charge_sum_at_refresh_C_ += q;
  // The trees leave each particle's near patches out (at its centre and at
  // its anchors); the centre field for the forces adds them back.
  std::vector<Vec3> anchor_point;
  std::vector<std::uint32_t> particle_of_anchor;
  if (wall != nullptr) {
    const BarnesHutField::ExcludedSources at_centres{near_patch_begin_, near_patch_, {}};
    wall_tree.FieldsAt(p.position_m, far_wall_field_centre_, {}, false, &patch_field, num_threads, &at_centres);
    anchor_point.reserve(anchor_.size());
    particle_of_anchor.reserve(anchor_.size());
    for (std::uint32_t i = 0; i < n; ++i)
      for (std::uint32_t s = anchor_begin_[i]; s < anchor_begin_[i + 1]; ++s) {
        anchor_point.push_back(anchor_[s].point_m);
        particle_of_anchor.push_back(i);
      }
    std::vector<Vec3> far_at_anchor(anchor_point.size());
    const BarnesHutField::ExcludedSources at_anchors{near_patch_begin_, near_patch_, particle_of_anchor};
    wall_tree_at_walls.FieldsAt(anchor_point, far_at_anchor, {}, false, &patch_field, num_threads, &at_anchors);
    for (std::size_t s = 0; s < anchor_.size(); ++s) anchor_[s].far_field_V_per_m = far_at_anchor[s];
    if (options_.centre_fields) {
      detail::RunOnThreads(num_threads, n, [&](int t, int num) {
        const auto [first, last] = RowBlock(n, t, num);
        for (std::uint32_t i = first; i < last; ++i) {
          Vec3 f = far_wall_field_centre_[i];
          for (const std::uint32_t k : NearPatches(i)) f += wall->PatchField_V_per_m(k, p.position_m[i]);
          centre_wall_field_[i] = f;
        }
      });
    }
  }
  max_far_wall_field_V_per_m_ = 0.0;
  for (const Vec3& f : far_wall_field_centre_) max_far_wall_field_V_per_m_ = std::max(max_far_wall_field_V_per_m_, f.norm());
  for (const Anchor& a : anchor_) max_far_wall_field_V_per_m_ = std::max(max_far_wall_field_V_per_m_, a.far_field_V_per_m.norm());
}

namespace {

// CSR rows reordered: new row k is old row old_index[k]; entries mapped by `map`.
template <typename T, typename Map>
void PermuteRows(std::vector<std::uint32_t>& begin, std::vector<T>& entries,
                 std::span<const std::uint32_t> old_index, Map&& map) {
  std::vector<std::uint32_t> new_begin(begin.size(), 0);
  std::vector<T> new_entries;
  new_entries.reserve(entries.size());
  for (std::size_t k = 0; k < old_index.size(); ++k) {
    for (std::uint32_t s = begin[old_index[k]]; s < begin[old_index[k] + 1]; ++s) new_entries.push_back(map(entries[s]));
    new_begin[k + 1] = static_cast<std::uint32_t>(new_entries.size());
  }
  begin.swap(new_begin);
  entries.swap(new_entries);
}

template <typename T>
void PermuteValues(std::vector<T>& v, std::span<const std::uint32_t> old_index) {
  if (v.empty()) return;
  std::vector<T> out(v.size());
  for (std::size_t k = 0; k < old_index.size(); ++k) out[k] = v[old_index[k]];
  v.swap(out);
}

}  // namespace

void ContactField::Renumber(std::span<const std::uint32_t> old_index) {
  if (!refreshed()) return;
  std::vector<std::uint32_t> new_index(old_index.size());
  for (std::uint32_t k = 0; k < old_index.size(); ++k) new_index[old_index[k]] = k;
  PermuteRows(near_particle_begin_, near_particle_, old_index, [&](std::uint32_t j) { return new_index[j]; });
  PermuteRows(near_patch_begin_, near_patch_, old_index, [](std::uint32_t k) { return k; });
  PermuteRows(anchor_begin_, anchor_, old_index, [](const Anchor& a) { return a; });
  PermuteValues(position_at_refresh_m_, old_index);
  PermuteValues(position_at_near_sets_m_, old_index);
  PermuteValues(wall_position_at_refresh_m_, old_index);
  PermuteValues(charge_at_refresh_C_, old_index);
  PermuteValues(far_particle_field_, old_index);
  PermuteValues(far_particle_gradient_, old_index);
  PermuteValues(far_wall_field_centre_, old_index);
  PermuteValues(centre_particle_field_, old_index);
  PermuteValues(centre_wall_field_, old_index);
}

ContactField::Parts ContactField::StaleParts(const ParticleArrays& p, double slack) {
  const std::size_t n = p.size();
  if (n != position_at_refresh_m_.size() || n != position_at_near_sets_m_.size() ||
      n != wall_position_at_refresh_m_.size())
    return Parts{true, true};
  // The bed's mean displacement since the far field's refresh (which that
  // field follows) and since the near sets were made (against which their
  // particles' motion counts); the same unless a refresh kept the near sets.
  Vec3 mean = Vec3::Zero(), mean_near = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    mean += p.position_m[i] - position_at_refresh_m_[i];
    mean_near += p.position_m[i] - position_at_near_sets_m_[i];
  }
  mean /= static_cast<double>(n);
  mean_near /= static_cast<double>(n);
  mean_displacement_m_ = mean;
  double relative2 = 0.0;
  bool wall_stale = false;
  for (std::size_t i = 0; i < n; ++i) {
    relative2 = std::max(relative2, (p.position_m[i] - position_at_near_sets_m_[i] - mean_near).squaredNorm());
    const Vec3& x = p.position_m[i];
    const double r = p.radius_m[i];
    const double gap = std::min({x.z() - r, container_.height_m - x.z() - r,
                                 container_.radius_m - std::hypot(x.x(), x.y()) - r});
    if (gap < slack && (x - wall_position_at_refresh_m_[i]).norm() + slack >= options_.near_margin_m) wall_stale = true;
  }
  return Parts{!(std::sqrt(relative2) + slack < options_.near_margin_m), wall_stale};
}

ContactField::Parts ContactField::SetChargeScales(double particle_sum, double wall_sum, double limit,
                                                  double ignorable_field) {
  auto scale = [limit, ignorable_field](double now, double then, double max_far, double& out) {
    if (then == 0.0) {
      out = 1.0;  // the far part is zero and stays so only while no charge appears
      return now == 0.0;
    }
    out = now / then;
    return (out >= 1.0 / limit && out <= limit) || std::abs(out - 1.0) * max_far <= ignorable_field;
  };
  const bool particles_ok =
      scale(particle_sum, particle_charge_sum_at_refresh_C_, max_far_particle_field_V_per_m_, particle_scale_);
  const bool wall_ok = scale(wall_sum, wall_charge_sum_at_refresh_C_, max_far_wall_field_V_per_m_, wall_scale_);
  return Parts{!particles_ok, !wall_ok};
}

Vec3 ContactField::ParticleField_V_per_m(const ParticleArrays& p, std::size_t i, const Vec3& c,
                                         std::size_t partner) const {
  Vec3 e = FarParticleField_V_per_m(i, c, partner);
  for (const std::uint32_t j : NearParticles(i)) {
    if (j == partner) continue;
    e += PointChargeField(p.charge_C[j], p.position_m[j], c);
  }
  return e;
}

double ContactField::FieldAlongTerms(const ParticleArrays& p, const WallChargeMesh* wall, std::size_t i,
                                     const Vec3& c, std::size_t partner, const Vec3& direction, bool particle_field,
                                     bool wall_field, std::vector<SourceTerm>& particle_terms,
                                     std::vector<SourceTerm>& patch_terms) const {
  double far = 0.0;
  if (particle_field) {
    far += FarParticleField_V_per_m(i, c, partner).dot(direction);
    for (const std::uint32_t j : NearParticles(i)) {
      if (j == partner) continue;
      particle_terms.push_back({j, PointChargeField(1.0, p.position_m[j], c).dot(direction)});
    }
  }
  if (wall_field && wall != nullptr) {
    far += FarWallField_V_per_m(i, c).dot(direction);
    for (const std::uint32_t k : NearPatches(i))
      patch_terms.push_back({k, wall->PatchFieldAlongPerCharge_V_per_m_C(k, c, direction)});
  }
  return far;
}

Vec3 ContactField::FarParticleField_V_per_m(std::size_t i, const Vec3& c, std::size_t partner) const {
  const Vec3 offset = c - position_at_refresh_m_[i] - mean_displacement_m_;
  Vec3 far = far_particle_field_[i] + far_particle_gradient_[i] * offset;
  const auto near = NearParticles(i);
  if (partner != kNoSource && std::find(near.begin(), near.end(), static_cast<std::uint32_t>(partner)) == near.end()) {
    // A partner that came closer than the near set allows since the
    // refresh: its part of the far expansion (as of the refresh) is taken
    // out, so that it is excluded as the caller asks.
    const Vec3 d = position_at_refresh_m_[i] - position_at_refresh_m_[partner];
    const double d2 = d.squaredNorm();
    if (d2 > 0.0) {
      const double kq_d3 = kCoulomb * charge_at_refresh_C_[partner] / (d2 * std::sqrt(d2));
      far -= kq_d3 * d + kq_d3 * (offset - (3.0 * d.dot(offset) / d2) * d);
    }
  }
  return particle_scale_ * far;
}

Vec3 ContactField::WallField_V_per_m(const WallChargeMesh& wall, std::size_t i, const Vec3& c) const {
  Vec3 e = FarWallField_V_per_m(i, c);
  for (const std::uint32_t k : NearPatches(i)) e += wall.PatchField_V_per_m(k, c);
  return e;
}

double ContactField::WallFieldAlong_V_per_m(const WallChargeMesh& wall, std::size_t i, const Vec3& c,
                                            const Vec3& direction) const {
  double e = FarWallField_V_per_m(i, c).dot(direction);
  for (const std::uint32_t k : NearPatches(i)) e += wall.PatchFieldAlong_V_per_m(k, c, direction);
  return e;
}

Vec3 ContactField::FarWallField_V_per_m(std::size_t i, const Vec3& c) const {
  Vec3 e = far_wall_field_centre_[i];
  // The anchor of the wall nearest to c; linear in the height above it,
  // between the anchor (0) and the centre (h_i), extrapolated up to 2 h_i.
  const Anchor* nearest = nullptr;
  double h_c = HUGE_VAL;
  for (std::uint32_t s = anchor_begin_[i]; s < anchor_begin_[i + 1]; ++s) {
    const double h = (c - anchor_[s].point_m).dot(anchor_[s].normal);
    if (h < h_c) {
      h_c = h;
      nearest = &anchor_[s];
    }
  }
  if (nearest != nullptr) {
    const double h_centre = (wall_position_at_refresh_m_[i] - nearest->point_m).dot(nearest->normal);
    const double s = h_centre > 0.0 ? std::clamp(h_c / h_centre, 0.0, 2.0) : 0.0;
    e = nearest->far_field_V_per_m + s * (far_wall_field_centre_[i] - nearest->far_field_V_per_m);
  }
  return wall_scale_ * e;
}

std::size_t ContactField::MemoryBytes() const {
  return (particle_mesh_ ? particle_mesh_->MemoryBytes() : 0) +
         (near_particle_begin_.capacity() + near_particle_.capacity() + near_patch_begin_.capacity() +
          near_patch_.capacity() + patch_cell_begin_.capacity() + patch_cell_index_.capacity() +
          anchor_begin_.capacity()) *
             sizeof(std::uint32_t) +
         anchor_.capacity() * sizeof(Anchor) + far_particle_gradient_.capacity() * sizeof(Eigen::Matrix3d) +
         (position_at_refresh_m_.capacity() + position_at_near_sets_m_.capacity() + wall_position_at_refresh_m_.capacity() + far_particle_field_.capacity() + far_wall_field_centre_.capacity() +
          centre_particle_field_.capacity() + centre_wall_field_.capacity()) *
             sizeof(Vec3);
}

}  // namespace tribo::dem
