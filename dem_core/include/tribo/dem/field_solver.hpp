// Electric field of point charges: direct summation (the reference the tests
// use) and a Barnes-Hut octree with quadrupole moments (the fast solver).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

inline constexpr std::size_t kNoSource = std::numeric_limits<std::size_t>::max();

// The fast solvers of the particles' field: BarnesHutField (below) or
// P3MField (p3m_field.hpp).
enum class ParticleFieldSolver { kBarnesHut, kP3M };

// E(x) = sum_k q_k (x - y_k) / (4 pi eps0 |x - y_k|^3) over all k except
// skip_a and skip_b, by direct summation.
Vec3 DirectField_V_per_m(std::span<const Vec3> position_m, std::span<const double> charge_C,
                         const Vec3& x, std::size_t skip_a = kNoSource, std::size_t skip_b = kNoSource);

class BarnesHutField {
 public:
  struct Options {
    // A cell of edge s at distance d is used as a multipole when s / d < this;
    // in (0, 1]; smaller is more accurate and slower (docs/benchmarks.md).
    double opening_angle = 0.4;
    int leaf_size = 8;  // at most this many charges in a leaf cell, >= 1
    // FieldsAt with targets_are_sources walks the tree once per cell of at
    // most this many charges (>= 1) for all of them together.
    int group_size = 32;
    // Extended sources reached one by one within this many of their extents
    // of a target use their own field (ExtendedSourceField), beyond it their
    // monopole and, when given to Build, their own quadrupole; > 0. With
    // the point charge alone 8 keeps a square patch within 1e-2 of its field
    // (5.7 edges); with its quadrupole (the wall trees of ContactField) the
    // patch's own field is needed only as close as it is exact.
    double exact_within_extents = 8.0;
    std::string Validate() const;
  };

  // Exact field of an extended source k (index given to Build) at x, used
  // where the source is too close to be a point charge.
  using ExtendedSourceField = std::function<Vec3(std::size_t k, const Vec3& x)>;

  explicit BarnesHutField(const Options& options);
  // Builds the tree over the charges (copies them; zero charges are dropped).
  // extent_m (optional): the size of extended sources (0 for point charges);
  // a cell holding them is used as a multipole only beyond extent / theta.
  // quadrupole (optional): each source's own quadrupole about its position,
  // sum q (3 d d^T - |d|^2 I) over its charge (a uniformly charged square:
  // q a^2 / 12 (u u^T + v v^T - 2 n n^T)); it enters the cells' moments and
  // the field of the source where it is not taken as extended.
  void Build(std::span<const Vec3> position_m, std::span<const double> charge_C,
             std::span<const double> extent_m = {}, std::span<const Eigen::Matrix3d> quadrupole = {});
  // Field at x of all charges except the sources skip_a and skip_b (indices
  // into the arrays given to Build). Extended sources reached one by one
  // use `extended` when given (else they count as point charges).
  Vec3 FieldAt(const Vec3& x, std::size_t skip_a = kNoSource, std::size_t skip_b = kNoSource,
               const ExtendedSourceField* extended = nullptr) const;
  // The field and its gradient G_ab = dE_a/dx_b at x, for the far field
  // near a point: E(x + d) ~ E + G d. The gradient of a multipole cell comes
  // from its monopole and dipole (one order below its field); extended
  // sources reached one by one give their exact field but a point charge's
  // gradient.
  Vec3 FieldAndGradientAt(const Vec3& x, Eigen::Matrix3d& gradient, std::size_t skip_a = kNoSource,
                          std::size_t skip_b = kNoSource, const ExtendedSourceField* extended = nullptr) const;
  // The field (and, when `gradient` is not empty, its gradient) at many
  // targets, spread over num_threads OpenMP threads. targets_are_sources:
  // targets[k] is source k given to Build and does not act on itself.
  // The targets are taken in groups (GroupFields): for sources as targets
  // the largest cells of at most group_size charges, else the leaves of an
  // octree of group_size targets over them. One walk of the tree per group
  // makes its interaction lists, a cell used as a multipole only when
  // s / d < theta for the group's nearest possible target (so at least as
  // accurate as one walk per target at the same theta), and the sums over
  // the lists run in contiguous arrays. The result does not depend on
  // num_threads.
  //
  // excluded (optional): sources left out target by target. Target k leaves
  // out the sources row_begin[r] .. row_begin[r + 1] of `sources` (indices
  // given to Build, strictly ascending; else std::invalid_argument),
  // r = row_of_target[k] (r = k when that is empty). A left-out source the
  // walk reaches one by one as an extended source is not summed; one it
  // sums otherwise (as a point, or inside a multipole cell) is taken away
  // again as it was summed: as a point charge with its own quadrupole (the
  // targets' own cell, with sources as targets: as a point charge). So the
  // result is the field of the others, with no near source's field first
  // added and then taken away where it need not be.
  struct ExcludedSources {
    std::span<const std::uint32_t> row_begin, sources, row_of_target;
  };
  void FieldsAt(std::span<const Vec3> targets, std::span<Vec3> field, std::span<Eigen::Matrix3d> gradient,
                bool targets_are_sources, const ExtendedSourceField* extended = nullptr,
                int num_threads = 1, const ExcludedSources* excluded = nullptr) const;
  std::size_t num_nodes() const { return nodes_.size(); }

 public:
  struct GroupScratch;  // FieldsAt's per-thread sums (defined with GroupFields)
 private:
  struct Node {
    Vec3 centre = Vec3::Zero();     // expansion centre: the cell's geometric centre
    double edge_m = 0.0;            // for the opening test: max(cell edge, largest source extent)
    double charge_C = 0.0;          // monopole
    Vec3 dipole = Vec3::Zero();     // sum q (y - c)
    Eigen::Matrix3d quadrupole = Eigen::Matrix3d::Zero();  // sum q (3 d d^T - |d|^2 I)
    std::uint32_t first = 0, last = 0;  // sources [first, last) in tree order
    std::int32_t child[8] = {-1, -1, -1, -1, -1, -1, -1, -1};
    bool leaf = true;
  };
  std::int32_t BuildNode(const Vec3& centre, double edge, std::uint32_t first, std::uint32_t last, int depth);
  // GroupFields: the field (and gradient) at the targets in the scratch
  // (within `radius` of `centre`), in units of 1/k, into the scratch's sums.
  // own_node >= 0: the targets are that node's sources, which act on each
  // other but not on themselves.
  template <bool kGradient>
  void GroupFields(const Vec3& centre, double radius, std::int32_t own_node, const ExtendedSourceField* extended,
                   const ExcludedSources* excluded, GroupScratch& scratch) const;
  // Field (in units of 1/k) at offset r from source t of its own quadrupole.
  Vec3 SourceQuadrupoleField(std::uint32_t t, const Vec3& r) const;
  template <bool kGradient>
  void Accumulate(std::int32_t node, const Vec3& x, std::uint32_t skip_a, std::uint32_t skip_b,
                  const ExtendedSourceField* extended, Vec3& e, double* gradient) const;

  Options options_;
  std::vector<Node> nodes_;
  std::vector<Vec3> position_m_;         // tree order
  std::vector<double> charge_C_;
  std::vector<double> extent_m_;
  std::vector<std::size_t> source_of_;   // tree order -> index given to Build
  std::vector<std::uint32_t> rank_of_;   // index given to Build -> tree order (or UINT32_MAX)
  // Tree order, one array per coordinate, for GroupFields' loops.
  std::vector<double> source_x_, source_y_, source_z_;
  // The sources' own quadrupoles (xx, yy, zz, xy, xz, yz; empty: none).
  std::vector<std::array<double, 6>> source_quadrupole_;
  std::span<const Eigen::Matrix3d> build_quadrupole_;  // Build's input, while building
  std::vector<std::int32_t> leaves_;     // FieldsAt's target groups (cells), in tree order
  // Scratch of Build's octant partition.
  std::vector<std::uint8_t> build_octant_;
  std::vector<Vec3> build_position_;
  std::vector<double> build_charge_, build_extent_;
  std::vector<std::size_t> build_source_;
};

}  // namespace tribo::dem
