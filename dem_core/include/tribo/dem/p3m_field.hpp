// Electric field of point charges by particle-particle particle-mesh (P3M)
// summation with free-space boundaries: the second fast solver, whose cost
// grows as N from the smallest beds on (Barnes-Hut's approaches N log N only
// at large N).
//
// The Coulomb kernel is split with a Gaussian of width sigma,
//   1/r = erfc(r / (sqrt2 sigma)) / r + erf(r / (sqrt2 sigma)) / r,
// the short-range part summed over pairs closer than the cutoff r_c (a cell
// list), the smooth long-range part on a mesh of spacing h: the charges are
// spread onto it with cardinal B-splines of order p (p points per axis), the
// potential is their convolution with the long-range kernel (Hockney's
// free-space method: FFTs on a grid padded to twice the mesh, so no periodic
// images), and the field at a point is minus the gradient of the same
// B-spline interpolation of that potential. The kernel on the mesh is the
// sampled erf(r / (sqrt2 sigma)) / r plus a short-ranged correction that
// makes its transform the optimal influence function of ad-P3M (the
// B-splines' smoothing and aliasing taken out in the least-squares sense).
// A charge's mesh field at its own position (not zero below a spacing) is
// subtracted from a table.
//
// Errors: the pairs beyond r_c (the short-range field of one charge just
// beyond it is S(u) = erfc(u) + 2u exp(-u^2) / sqrt(pi) of its Coulomb
// field, u = r_c / (sqrt2 sigma): 6.6e-3 at the default r_c = 3.5 sigma) and
// the mesh's (about 3e-3 of a lone charge's field at one or two spacings,
// below 1e-4 from ten on, at the defaults). On random beds the RMS relative
// error of the field is about 3e-4 at the defaults. The mesh follows the
// charges' bounding box (and any points Build is asked to cover); the cost
// is O(N) for the pairs, spreading and interpolation and O(M log M) for the
// FFTs of the M ~ 8 box volume / h^3 padded mesh points.
#pragma once

#include <array>
#include <complex>
#include <cstdint>
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

class P3MField {
 public:
  struct Options {
    // Mesh spacing h (m); 0: spacing_per_charge times (box volume / N)^(1/3),
    // N the nonzero charges and the box that of all positions given to
    // Build (charged or not) and of also_cover. >= 0.
    double mesh_spacing_m = 0.0;
    // h in mean spacings of the charges when mesh_spacing_m is 0; > 0.
    double spacing_per_charge = 1.0;
    // B-spline order p (mesh points per axis a charge is spread onto), in
    // [3, 7]; the field is continuous from p = 3, its gradient from p = 4.
    // Higher orders are more accurate at the same h (docs/benchmarks.md).
    int order = 6;
    // sigma / h: the split's Gaussian in mesh spacings, in [0.5, 4].
    double sigma_in_spacings = 1.0;
    // r_c / sigma, in [2, 8]: pairs closer than r_c are summed directly.
    double cutoff_in_sigmas = 3.5;
    std::string Validate() const;
  };

  explicit P3MField(const Options& options);
  ~P3MField();
  P3MField(P3MField&&) noexcept;
  P3MField& operator=(P3MField&&) noexcept;

  // Spreads the charges onto the mesh and solves for its potential (copies
  // the charges; zero charges are dropped). The mesh covers the sources and
  // the points in `also_cover` (where the field will be asked for). The
  // FFTs run on num_threads OpenMP threads; the result does not depend on
  // their number. The kernel's transform is kept for the last few padded
  // grids used (same spacing): a later Build whose mesh fits one of them,
  // with at most twice the points of the grid it would make anew, reuses
  // it. A Build that throws leaves the instance as new.
  void Build(std::span<const Vec3> position_m, std::span<const double> charge_C,
             std::span<const Vec3> also_cover = {}, int num_threads = 1);
  // Field at x of all charges except the sources skip_a and skip_b (indices
  // into the arrays given to Build; their long-range part is taken out
  // analytically). x must lie in the mesh (else std::out_of_range).
  Vec3 FieldAt(const Vec3& x, std::size_t skip_a = kNoSource, std::size_t skip_b = kNoSource) const;
  // The field at many targets, and when `gradient` is not empty its
  // gradient G_ab = dE_a/dx_b (the mesh part from the B-splines' second
  // derivatives: continuous from order 4), on num_threads OpenMP threads.
  // targets_are_sources: targets[k] is source k and does not act on
  // itself. The result does not depend on num_threads.
  void FieldsAt(std::span<const Vec3> targets, std::span<Vec3> field, std::span<Eigen::Matrix3d> gradient,
                bool targets_are_sources, int num_threads = 1) const;

  // The mesh of the last Build: points per axis and spacing (m); the
  // padded FFT grid; the split's sigma and cutoff (m).
  std::array<int, 3> mesh_points() const { return mesh_; }
  std::array<int, 3> padded_points() const { return padded_; }
  double mesh_spacing_m() const { return h_m_; }
  double sigma_m() const { return sigma_m_; }
  double cutoff_m() const { return cutoff_m_; }
  std::size_t MemoryBytes() const;

  // Checkpoints: the padded grids whose kernel transforms are kept, least
  // recently used first. RestoreKeptKernels recomputes them (for a fixed
  // Options::mesh_spacing_m, else std::logic_error), so that the next Build
  // chooses its grid as the saved instance would have; the mesh itself is
  // made by that Build.
  std::vector<std::array<int, 3>> kept_kernel_grids() const;
  double mesh_spacing_option_m() const { return options_.mesh_spacing_m; }
  void RestoreKeptKernels(std::span<const std::array<int, 3>> grids, int num_threads = 1);

 private:
  struct FftPlans;  // one set of 1-D FFTs per thread (Eigen's kissfft)
  // The mesh's part of the field at x (and, when g is not null, of its
  // gradient: xx, yy, zz, xy, xz, yz), in units of 1/k, added to e and g;
  // x must be on the mesh (Covers).
  void MeshPart(const Vec3& x, Vec3& e, double* g) const;
  bool Covers(const Vec3& x) const;
  // The pair search's cell of x, clamped to the grid (index and per axis).
  std::size_t CellOf(const Vec3& x, std::array<int, 3>& cell) const;
  // The mesh part of the field (and gradient) of a charge q at y at y
  // itself (not zero: the mesh is not translation invariant below h),
  // in units of 1/k, added to e and g: from a table over the offsets from
  // the mesh (SelfField), or exactly per unit charge at offsets t in [0, 1)
  // per axis (ExactSelfField, which fills the table).
  void SelfField(const Vec3& y, double q, Vec3& e, double* g) const;
  void ExactSelfField(const std::array<double, 3>& t, Vec3& e, double* g) const;
  void TabulateSelfField();
  void ThrowNotCovered(const Vec3& x) const;
  void BuildMesh(std::span<const Vec3> position_m, std::span<const double> charge_C,
                 std::span<const Vec3> also_cover, int num_threads);
  std::vector<double> TransformKernel(int num_threads);
  // The influence-function correction (when the options changed it) and,
  // for a new spacing/sigma/order, the near-kernel and self-field tables.
  void PrepareKernelTables(bool new_family);
  void TabulateNearKernel();
  double KernelAt(int x, int y, int z) const;
  void ComputeKernelCorrection();
  void Convolve(int num_threads);
  void TransformLines(int axis, int other, int in, int out, bool forward, int num_threads);

  Options options_;
  double h_m_ = 0.0, sigma_m_ = 0.0, cutoff_m_ = 0.0;
  Vec3 origin_m_ = Vec3::Zero();              // mesh point (0, 0, 0)
  std::array<int, 3> mesh_ = {0, 0, 0};       // mesh points per axis
  std::array<int, 3> padded_ = {0, 0, 0};     // FFT grid, >= 2 mesh - 1 per axis
  std::vector<double> mesh_charge_;           // spread charge, then the potential (C/m)
  // The kernel's transforms (real: (padded x / 2 + 1) x padded y x padded
  // z) for the padded grids used last, the current one last; all for
  // kernel_h_m_, kernel_sigma_m_ and kernel_order_.
  struct KeptKernel {
    std::array<int, 3> padded;
    std::vector<double> spectrum;
  };
  std::vector<KeptKernel> kernels_;
  double kernel_h_m_ = 0.0, kernel_sigma_m_ = 0.0;
  int kernel_order_ = 0;
  std::vector<double> correction_;            // c(m) h at offsets [0, reach]^3 (even in each)
  double correction_sigma_in_spacings_ = 0.0;
  int correction_order_ = 0;
  std::vector<double> near_kernel_;           // the kernel at offsets within (-p, p) per axis
  std::vector<double> self_table_;            // per unit charge: e (3) and g (6) at offset grid points
  std::vector<std::complex<double>> spectrum_;
  std::unique_ptr<FftPlans> plans_;
  // Sources sorted by the cells (edge >= r_c) of the pair search, one array
  // per coordinate; cell c holds [cell_begin_[c], cell_begin_[c + 1]).
  std::vector<double> source_x_, source_y_, source_z_, source_q_;
  std::vector<float> source_xf_, source_yf_, source_zf_, source_qf_;  // the same, float, relative to cell_origin_m_
  std::vector<std::size_t> source_of_;        // sorted -> index given to Build
  std::vector<std::uint32_t> sorted_of_;      // index given to Build -> sorted (or UINT32_MAX)
  std::vector<std::uint32_t> cell_begin_;
  Vec3 cell_origin_m_ = Vec3::Zero();
  double cell_edge_m_ = 0.0;
  std::array<int, 3> cells_ = {0, 0, 0};
};

}  // namespace tribo::dem
