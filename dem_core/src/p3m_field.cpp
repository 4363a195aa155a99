// P3M field of point charges: Gaussian-split pairs within a cutoff on a cell list; the long
// range by B-spline spreading, a free-space FFT convolution and B-spline differentiation.
#include "tribo/dem/p3m_field.hpp"

#include <omp.h>

#include <algorithm>
#include <bit>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <unsupported/Eigen/FFT>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::dem {

namespace {
constexpr double kCoulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
constexpr double kTwoOverSqrtPi = 1.1283791670955126;
constexpr std::uint32_t kNotSorted = std::numeric_limits<std::uint32_t>::max();
constexpr int kMaxOrder = 7;
constexpr int kCellReach = 2;  // cells of edge r_c / 2 searched on each side of a target's cell
constexpr int kSelfTable = 8;  // cells per axis of the self-field table
// The influence function's correction to the kernel: computed on a periodic
// grid of this many points per axis, kept within this many of the origin.
constexpr int kCorrectionGrid = 64;
constexpr int kCorrectionReach = 16;
static_assert(kCorrectionReach >= kMaxOrder - 1, "a stencil's offsets lie within the correction's reach");
// Kernels kept for the padded grids last used (a breathing bed's few sizes).
constexpr std::size_t kKeptKernels = 4;
// Beyond this many padded mesh points (16 bytes each in the spectrum) Build
// refuses rather than allocate gigabytes.
constexpr double kMaxPaddedPoints = 1.5e8;

// The smallest m >= n of the form 2^a 3^b 5^c (the radices kissfft does
// fast), a multiple of `multiple_of` (a power of 2).
int FftSize(int n, int multiple_of) {
  for (int m = std::max(n, multiple_of);; ++m) {
    if (m % multiple_of != 0) continue;
    int r = m;
    for (const int f : {2, 3, 5})
      while (r % f == 0) r /= f;
    if (r == 1) return m;
  }
}

// The cardinal B-spline M_p (support [0, p)) at u = t + j, j = 0 .. p-1,
// with t in [0, 1), and its first and second derivatives in u. The mesh
// point of weight j is floor(v) - j where v = (x - origin) / h + p / 2 and
// t = v - floor(v). Recursion M_k(u) = (u M_{k-1}(u) + (k - u) M_{k-1}(u-1)) / (k-1);
// M_k' (u) = M_{k-1}(u) - M_{k-1}(u-1).
struct SplineWeights {
  double w[kMaxOrder], dw[kMaxOrder], d2w[kMaxOrder];
};
// b[k][j] is kept zero outside 0 <= j < k (one column of padding on each
// side), so the recursion and the differences need no branches; the order
// as a template parameter lets the compiler unroll them.
template <int P>
void BSplineOfOrder(double t, SplineWeights& s) {
  double b[P + 1][P + 2] = {};  // b[k][j + 1] = M_k(t + j), zero at j = -1 and j >= k
  b[1][1] = 1.0;
  for (int k = 2; k <= P; ++k) {
    const double inv = 1.0 / (k - 1);
    for (int j = 0; j < k; ++j) b[k][j + 1] = ((t + j) * b[k - 1][j + 1] + (k - t - j) * b[k - 1][j]) * inv;
  }
  for (int j = 0; j < P; ++j) {
    s.w[j] = b[P][j + 1];
    s.dw[j] = b[P - 1][j + 1] - b[P - 1][j];
    s.d2w[j] = b[P - 2][j + 1] - 2.0 * b[P - 2][j] + (j >= 1 ? b[P - 2][j - 1] : 0.0);
  }
}

void BSpline(int p, double t, SplineWeights& s) {
  static_assert(kMaxOrder == 7, "BSpline dispatches the orders 3 .. 7");
  switch (p) {
    case 3: return BSplineOfOrder<3>(t, s);
    case 4: return BSplineOfOrder<4>(t, s);
    case 5: return BSplineOfOrder<5>(t, s);
    case 6: return BSplineOfOrder<6>(t, s);
    default: return BSplineOfOrder<7>(t, s);
  }
}

// g += scale * sums, for gradients as xx, yy, zz, xy, xz, yz.
inline void AddScaledGradient(double scale, const std::array<double, 6>& sums, double* g) {
  for (int c = 0; c < 6; ++c) g[c] += scale * sums[c];
}

// exp(-w) for w >= 0 (taken as 700 above 700: exp(-700) ~ 1e-304), without a call (so that loops over it
// vectorise): 2^y, y = -w log2(e), as 2^n e^f with n = round(y) put into the
// exponent bits and e^f, |f| <= ln2 / 2, by its Taylor series to degree 10
// (relative error below 1e-11).
inline double ExpOfMinus(double w) {
  const double y = -std::min(w, 700.0) * 1.4426950408889634;
  const double n = std::floor(y + 0.5);
  const double f = (y - n) * 0.6931471805599453;
  const double e =
      1.0 + f * (1.0 + f * (0.5 + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (1.0 / 120.0 + f * (1.0 / 720.0 +
      f * (1.0 / 5040.0 + f * (1.0 / 40320.0 + f * (1.0 / 362880.0 + f * (1.0 / 3628800.0))))))))));
  // n + 1.5 * 2^52 holds n in its low mantissa bits; less the magic's bits it is n.
  constexpr double kMagic = 6755399441055744.0;
  const std::int64_t ni = std::bit_cast<std::int64_t>(n + kMagic) - std::bit_cast<std::int64_t>(kMagic);
  return e * std::bit_cast<double>(static_cast<std::uint64_t>(ni + 1023) << 52);
}

// The same in single precision (w taken as 80 above 80): Taylor to degree 7
// (relative error below 1e-8, under float's rounding).
inline float ExpOfMinus(float w) {
  const float y = -std::min(w, 80.0f) * 1.44269504f;
  const float n = std::floor(y + 0.5f);
  const float f = (y - n) * 0.693147181f;
  const float e = 1.0f + f * (1.0f + f * (0.5f + f * (1.0f / 6.0f + f * (1.0f / 24.0f + f * (1.0f / 120.0f +
                  f * (1.0f / 720.0f + f * (1.0f / 5040.0f)))))));
  constexpr float kMagic = 12582912.0f;  // 1.5 * 2^23
  const std::int32_t ni = std::bit_cast<std::int32_t>(n + kMagic) - std::bit_cast<std::int32_t>(kMagic);
  return e * std::bit_cast<float>(static_cast<std::uint32_t>(ni + 127) << 23);
}

// The short-range factor of the split, S(u) = erfc(u) + 2u exp(-u^2)/sqrt(pi)
// (the field of the short-range part of a charge is S q d / r^3), with
// erfc from Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7), and
// u dS/du = -4 u^3 exp(-u^2) / sqrt(pi).
template <typename Real>
inline void ShortRangeFactor(Real u, Real& s, Real& u_ds) {
  const Real t = Real(1) / (Real(1) + Real(0.3275911) * u);
  const Real g = ExpOfMinus(u * u);
  const Real erfc = t * (Real(0.254829592) + t * (Real(-0.284496736) + t * (Real(1.421413741) +
                    t * (Real(-1.453152027) + t * Real(1.061405429))))) * g;
  s = erfc + Real(kTwoOverSqrtPi) * u * g;
  u_ds = Real(-2.0 * kTwoOverSqrtPi) * u * u * u * g;
}

// The short-range fields at (x, y, z) of the sources [0, n) of the arrays
// that are closer than r_c (r2 < rc2) and not at zero distance, summed into
// e (and g: xx, yy, zz, xy, xz, yz), in units of 1/k; inv_a = 1 / (sqrt2 sigma).
// In single precision, coordinates relative to the cells' origin (16 lanes
// on AVX-512), branch-free over the sources, compiled for AVX-512 and AVX2
// too (as the Barnes-Hut list sums).
// (GCC only: clang does not multiversion function templates.)
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define TRIBO_PAIR_SUM_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define TRIBO_PAIR_SUM_CLONES
#endif
template <bool kGradient>
TRIBO_PAIR_SUM_CLONES void SumPairs(const float* sx, const float* sy, const float* sz, const float* sq, std::size_t n,
                                    float x, float y, float z, float rc2, float inv_a, double* e, double* g) {
  using Real = float;
  Real ex = 0, ey = 0, ez = 0, gxx = 0, gyy = 0, gzz = 0, gxy = 0, gxz = 0, gyz = 0;
#pragma omp simd reduction(+ : ex, ey, ez, gxx, gyy, gzz, gxy, gxz, gyz)
  for (std::size_t k = 0; k < n; ++k) {
    const Real dx = x - sx[k], dy = y - sy[k], dz = z - sz[k];
    const Real r2 = dx * dx + dy * dy + dz * dz;
    const bool in = r2 < rc2 && r2 > Real(0);
    const Real r2s = in ? r2 : rc2;  // a harmless distance for the lanes left out
    const Real r = std::sqrt(r2s);
    Real s, u_ds;
    ShortRangeFactor(r * inv_a, s, u_ds);
    // E = q S d / r^3; dE_a/dx_b = q (S / r^3) (delta_ab - 3 d_a d_b / r^2) + q (u dS/du) d_a d_b / r^5.
    const Real q_r3 = in ? sq[k] / (r2s * r) : Real(0);
    const Real f = q_r3 * s;
    ex += f * dx;
    ey += f * dy;
    ez += f * dz;
    if constexpr (kGradient) {
      const Real c = q_r3 * (u_ds - Real(3) * s) / r2s;
      gxx += f + c * dx * dx;
      gyy += f + c * dy * dy;
      gzz += f + c * dz * dz;
      gxy += c * dx * dy;
      gxz += c * dx * dz;
      gyz += c * dy * dz;
    }
  }
  e[0] += ex;
  e[1] += ey;
  e[2] += ez;
  if constexpr (kGradient) AddScaledGradient(1.0, {gxx, gyy, gzz, gxy, gxz, gyz}, g);
}
}  // namespace

struct P3MField::FftPlans {
  std::vector<Eigen::FFT<double>> fft;                     // one per thread
  std::vector<std::vector<std::complex<double>>> line;     // one per thread
  std::vector<std::vector<double>> real_line;              // one per thread
  void Resize(int threads, int longest) {
    if (static_cast<int>(fft.size()) < threads) {
      fft.resize(threads);
      for (auto& f : fft) f.SetFlag(Eigen::FFT<double>::HalfSpectrum);
    }
    line.resize(threads);
    real_line.resize(threads);
    for (auto& l : line) l.resize(2 * static_cast<std::size_t>(longest));  // a line and its transform
    for (auto& l : real_line) l.resize(longest);
  }
};

std::string P3MField::Options::Validate() const {
  std::ostringstream out;
  if (!(mesh_spacing_m >= 0.0 && std::isfinite(mesh_spacing_m)))
    out << "p3m.mesh_spacing_m must be >= 0 (0: from the charges' spacing); got " << mesh_spacing_m;
  else if (!(spacing_per_charge > 0.0 && std::isfinite(spacing_per_charge)))
    out << "p3m.spacing_per_charge must be > 0; got " << spacing_per_charge;
  else if (order < 3 || order > kMaxOrder)
    out << "p3m.order must be in [3, " << kMaxOrder << "]; got " << order;
  else if (!(sigma_in_spacings >= 0.5 && sigma_in_spacings <= 4.0))
    out << "p3m.sigma_in_spacings must be in [0.5, 4]; got " << sigma_in_spacings;
  else if (!(cutoff_in_sigmas >= 2.0 && cutoff_in_sigmas <= 8.0))
    out << "p3m.cutoff_in_sigmas must be in [2, 8]; got " << cutoff_in_sigmas;
  return out.str();
}

P3MField::P3MField(const Options& options) : options_(options), plans_(std::make_unique<FftPlans>()) {
  if (const std::string m = options_.Validate(); !m.empty()) throw ConfigError(m);
}
P3MField::~P3MField() = default;
P3MField::P3MField(P3MField&&) noexcept = default;
P3MField& P3MField::operator=(P3MField&&) noexcept = default;

void P3MField::Build(std::span<const Vec3> position_m, std::span<const double> charge_C,
                     std::span<const Vec3> also_cover, int num_threads) {
  // A Build that fails leaves no half-built state behind: the instance is
  // then as new (no mesh: every point is off it), its kept kernels dropped.
  try {
    BuildMesh(position_m, charge_C, also_cover, num_threads);
  } catch (...) {
    kernels_.clear();
    kernel_h_m_ = kernel_sigma_m_ = 0.0;
    kernel_order_ = 0;
    mesh_ = padded_ = {0, 0, 0};
    mesh_charge_.clear();
    source_x_.clear();
    source_y_.clear();
    source_z_.clear();
    source_q_.clear();
    source_xf_.clear();
    source_yf_.clear();
    source_zf_.clear();
    source_qf_.clear();
    source_of_.clear();
    sorted_of_.clear();
    cell_begin_.assign(2, 0);
    cells_ = {1, 1, 1};
    throw;
  }
}

void P3MField::BuildMesh(std::span<const Vec3> position_m, std::span<const double> charge_C,
                         std::span<const Vec3> also_cover, int num_threads) {
  if (position_m.size() != charge_C.size())
    throw std::invalid_argument("P3MField::Build: positions and charges differ in number");
  for (const std::span<const Vec3> points : {position_m, also_cover})
    for (const Vec3& x : points)
      if (!x.allFinite()) throw std::invalid_argument("P3MField::Build: a position is not finite");
  if (!plans_) plans_ = std::make_unique<FftPlans>();  // a moved-from instance
  num_threads = std::max(1, num_threads);
  const int p = options_.order;

  // The charges (zero ones dropped) and the box of them and the points to cover.
  std::vector<std::size_t> kept;
  kept.reserve(position_m.size());
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  Vec3 source_lo = lo, source_hi = hi;
  for (std::size_t k = 0; k < position_m.size(); ++k) {
    lo = lo.cwiseMin(position_m[k]);  // zero charges too: they may be targets
    hi = hi.cwiseMax(position_m[k]);
    if (charge_C[k] == 0.0) continue;
    kept.push_back(k);
    source_lo = source_lo.cwiseMin(position_m[k]);
    source_hi = source_hi.cwiseMax(position_m[k]);
  }
  for (const Vec3& x : also_cover) {
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
  const std::size_t n = kept.size();
  if (position_m.empty() && also_cover.empty()) lo = hi = Vec3::Zero();
  if (n == 0) source_lo = source_hi = lo;

  // Mesh spacing, the split's sigma and cutoff.
  const Vec3 extent = hi - lo;
  if (options_.mesh_spacing_m > 0.0) {
    h_m_ = options_.mesh_spacing_m;
  } else {
    const double longest = extent.maxCoeff();
    if (longest > 0.0 && n > 0) {
      // Flat or thin boxes: each extent at least a thousandth of the longest.
      const double volume = std::max(extent.x(), 1e-3 * longest) * std::max(extent.y(), 1e-3 * longest) *
                            std::max(extent.z(), 1e-3 * longest);
      h_m_ = options_.spacing_per_charge * std::cbrt(volume / static_cast<double>(n));
    } else {
      h_m_ = 1.0;  // one point: any mesh gives the field of nothing else (zero)
    }
  }
  sigma_m_ = options_.sigma_in_spacings * h_m_;
  cutoff_m_ = options_.cutoff_in_sigmas * sigma_m_;

  // Mesh points: every B-spline stencil of a point in [lo, hi] on the mesh
  // (nodes floor((x - origin)/h + p/2) - j, j < p).
  origin_m_ = lo - Vec3::Constant((0.5 * p + 0.25) * h_m_);
  // The kernels kept are for one spacing, sigma and order.
  const bool same_family = kernel_h_m_ == h_m_ && kernel_sigma_m_ == sigma_m_ && kernel_order_ == p;
  if (!same_family) {
    kernels_.clear();
    kernel_h_m_ = h_m_;
    kernel_sigma_m_ = sigma_m_;
    kernel_order_ = p;
  }
  // The padded grid: at least 2 mesh - 1 points per axis, so that no
  // periodic image reaches the mesh. A kept kernel's grid serves while it is
  // large enough and has at most twice the points of the grid made anew (a
  // bed that breathes goes back and forth between a few grids).
  auto too_large = [&](double padded_points) {
    std::ostringstream out;
    out << "P3MField: a padded mesh of " << padded_points << " points (spacing " << h_m_ << " m over a box of "
        << extent.transpose() << " m) is above the limit of " << kMaxPaddedPoints
        << "; give a larger p3m.mesh_spacing_m";
    return NumericalError(out.str());
  };
  std::array<int, 3> fresh;
  double at_least = 1.0;  // 2 mesh - 1 per axis, in double before any integer cast
  for (int d = 0; d < 3; ++d) {
    const double points_d = std::floor((hi[d] - origin_m_[d]) / h_m_ + 0.5 * p) + 2.0;
    at_least *= 2.0 * points_d - 1.0;
    if (!(at_least <= kMaxPaddedPoints)) throw too_large(at_least);
    mesh_[d] = static_cast<int>(points_d);
    fresh[d] = FftSize(2 * mesh_[d] - 1, d == 0 ? 4 : 1);
  }
  auto points = [](const std::array<int, 3>& a) { return static_cast<double>(a[0]) * a[1] * a[2]; };
  std::size_t chosen = kernels_.size();
  for (std::size_t i = 0; i < kernels_.size(); ++i) {
    const auto& g = kernels_[i].padded;
    bool fits = points(g) <= 2.0 * points(fresh);
    for (int d = 0; d < 3; ++d) fits = fits && g[d] >= 2 * mesh_[d] - 1;
    if (fits && (chosen == kernels_.size() || points(g) < points(kernels_[chosen].padded))) chosen = i;
  }
  padded_ = chosen < kernels_.size() ? kernels_[chosen].padded : fresh;
  if (points(padded_) > kMaxPaddedPoints) throw too_large(points(padded_));

  // Spreading (serial: the stencils overlap).
  const std::size_t mesh_points = static_cast<std::size_t>(mesh_[0]) * mesh_[1] * mesh_[2];
  mesh_charge_.assign(mesh_points, 0.0);
  for (const std::size_t k : kept) {
    SplineWeights s[3];
    int base[3];
    for (int d = 0; d < 3; ++d) {
      const double v = (position_m[k][d] - origin_m_[d]) / h_m_ + 0.5 * p;
      base[d] = static_cast<int>(std::floor(v));
      BSpline(p, v - base[d], s[d]);
    }
    const double q = charge_C[k];
    for (int jz = 0; jz < p; ++jz)
      for (int jy = 0; jy < p; ++jy) {
        const double qyz = q * s[1].w[jy] * s[2].w[jz];
        double* row = &mesh_charge_[static_cast<std::size_t>(base[0]) +
                                    static_cast<std::size_t>(mesh_[0]) *
                                        (static_cast<std::size_t>(base[1] - jy) +
                                         static_cast<std::size_t>(mesh_[1]) * (base[2] - jz))];
        for (int jx = 0; jx < p; ++jx) row[-jx] += qyz * s[0].w[jx];
      }
  }

  plans_->Resize(num_threads, std::max({padded_[0], padded_[1], padded_[2]}));
  PrepareKernelTables(!same_family);
  if (chosen < kernels_.size()) {
    std::rotate(kernels_.begin() + static_cast<std::ptrdiff_t>(chosen),
                kernels_.begin() + static_cast<std::ptrdiff_t>(chosen) + 1, kernels_.end());  // now the last
  } else {
    std::vector<double> spectrum = TransformKernel(num_threads);
    if (kernels_.size() >= kKeptKernels) kernels_.erase(kernels_.begin());  // the least recently used
    kernels_.push_back({padded_, std::move(spectrum)});
  }
  Convolve(num_threads);

  // The pair search: sources sorted by cells of edge r_c / 2 over their box
  // (5 x 5 x 5 of them hold the sphere of r_c: 58 % of the volume of the 27
  // cells of edge r_c).
  cell_origin_m_ = source_lo;
  cell_edge_m_ = 0.5 * cutoff_m_;
  std::size_t num_cells = 1;
  for (int d = 0; d < 3; ++d) {
    cells_[d] = static_cast<int>(std::floor((source_hi[d] - source_lo[d]) / cell_edge_m_)) + 1;
    num_cells *= static_cast<std::size_t>(cells_[d]);
  }
  std::vector<std::uint32_t> cell_of(n);
  cell_begin_.assign(num_cells + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t c = 0;
    for (int d = 2; d >= 0; --d) {
      const int cd = std::clamp(static_cast<int>((position_m[kept[i]][d] - cell_origin_m_[d]) / cell_edge_m_), 0,
                                cells_[d] - 1);
      c = c * static_cast<std::size_t>(cells_[d]) + static_cast<std::size_t>(cd);
    }
    cell_of[i] = static_cast<std::uint32_t>(c);
    ++cell_begin_[c + 1];
  }
  for (std::size_t c = 0; c < num_cells; ++c) cell_begin_[c + 1] += cell_begin_[c];
  std::vector<std::uint32_t> fill(cell_begin_.begin(), cell_begin_.end() - 1);
  source_x_.resize(n);
  source_y_.resize(n);
  source_z_.resize(n);
  source_q_.resize(n);
  source_of_.resize(n);
  sorted_of_.assign(position_m.size(), kNotSorted);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t r = fill[cell_of[i]]++;
    const std::size_t k = kept[i];
    source_x_[r] = position_m[k].x();
    source_y_[r] = position_m[k].y();
    source_z_[r] = position_m[k].z();
    source_q_[r] = charge_C[k];
    source_of_[r] = k;
    sorted_of_[k] = r;
  }
  // Single-precision copies relative to the cells' origin for FieldsAt's
  // pair sums: within float's range, and its resolution there (1e-7 of the
  // box) puts the pair sums' relative rounding near 1e-6, far below the
  // method's error.
  source_xf_.resize(n);
  source_yf_.resize(n);
  source_zf_.resize(n);
  source_qf_.resize(n);
  for (std::size_t r = 0; r < n; ++r) {
    source_xf_[r] = static_cast<float>(source_x_[r] - cell_origin_m_.x());
    source_yf_[r] = static_cast<float>(source_y_[r] - cell_origin_m_.y());
    source_zf_[r] = static_cast<float>(source_z_[r] - cell_origin_m_.z());
    source_qf_[r] = static_cast<float>(source_q_[r]);
  }
}

// Hockney and Eastwood's optimal influence function for B-spline spreading
// and field interpolation by the B-splines' derivatives (ad-P3M; Ballenegger,
// Cerda and Holm, J. Chem. Theory Comput. 8, 936 (2012)), for the split's
// reference potential R(k) = 4 pi exp(-k^2 sigma^2 / 2) / k^2:
//   G(k) = sum_m k_m^2 U(k_m) R(k_m) / (h^3 D(k) F(k)),  k_m = k + 2 pi m / h,
//   U = prod_a u(k_a h / 2),  u(x) = sinc(x)^(2p),
//   D = prod_a D_a,  D_a = sum_j u(k_a h / 2 + pi j),
//   F = sum_m k_m^2 U(k_m) = sum_a F_a prod_(b != a) D_b,  F_a = sum_j (k_a + 2 pi j / h)^2 u(k_a h / 2 + pi j),
// all separable by axis (k_m^2 R(k_m) is a Gaussian). G less the transform
// of the sampled kernel (R and its aliases, over h^3) is smooth and
// periodic in k (the aliases in the numerator matter at the zone's edge;
// without them the correction rings along the axes with a tail ~ 1 / m),
// so its inverse transform c(m) is short-ranged. It is found once per
// sigma / h and order on a periodic grid of kCorrectionGrid points per axis
// in units of h (c scales as 1 / h) and added to the sampled kernel within
// kCorrectionReach points of the origin.
void P3MField::ComputeKernelCorrection() {
  const int p = options_.order, q = kCorrectionGrid;
  const double s = options_.sigma_in_spacings;
  // The correction depends on sigma / h and the order alone: kept for the
  // process (a few of them, 40 kB each), so new instances need not redo it.
  struct Kept {
    double sigma_in_spacings;
    int order;
    std::vector<double> correction;
  };
  static std::mutex kept_mutex;
  static std::vector<Kept> kept;
  {
    const std::lock_guard<std::mutex> lock(kept_mutex);
    for (const Kept& k : kept)
      if (k.sigma_in_spacings == s && k.order == p) {
        correction_ = k.correction;
        correction_sigma_in_spacings_ = s;
        correction_order_ = p;
        return;
      }
  }
  auto sinc2p = [&](double y) { return y == 0.0 ? 1.0 : std::pow(std::sin(y) / y, 2 * p); };
  // Per axis, in units of h: k, D_a, F_a and the numerator's factor
  // n_a = sum_j u(x + pi j) exp(-(k + 2 pi j)^2 s^2 / 2).
  std::vector<double> kk(q), dsum(q), fsum(q), nsum(q);
  for (int i = 0; i < q; ++i) {
    const int m = i <= q / 2 ? i : i - q;
    const double x = kPi * m / q;  // k h / 2
    kk[i] = 2.0 * x;
    dsum[i] = fsum[i] = nsum[i] = 0.0;
    for (int j = -3; j <= 3; ++j) {
      const double kj = 2.0 * (x + kPi * j), uj = sinc2p(x + kPi * j);
      dsum[i] += uj;
      fsum[i] += kj * kj * uj;
      nsum[i] += uj * std::exp(-0.5 * kj * kj * s * s);
    }
  }
  std::vector<std::complex<double>> c(static_cast<std::size_t>(q) * q * q);
  for (int z = 0; z < q; ++z)
    for (int y = 0; y < q; ++y)
      for (int x = 0; x < q; ++x) {
        const std::size_t i = x + static_cast<std::size_t>(q) * (y + static_cast<std::size_t>(q) * z);
        if (x == 0 && y == 0 && z == 0) {
          c[i] = kPi * p / 3.0;  // the limit at k = 0: R (1 / W - 1), 1 / W - 1 ~ p k^2 / 12
          continue;
        }
        const double d = dsum[x] * dsum[y] * dsum[z];
        const double f = fsum[x] * dsum[y] * dsum[z] + dsum[x] * fsum[y] * dsum[z] + dsum[x] * dsum[y] * fsum[z];
        const double g = 4.0 * kPi * nsum[x] * nsum[y] * nsum[z] / (d * f);
        // The sampled kernel's transform: R and its nearest aliases.
        double r = 0.0;
        for (int jz = -1; jz <= 1; ++jz)
          for (int jy = -1; jy <= 1; ++jy)
            for (int jx = -1; jx <= 1; ++jx) {
              const double ax = kk[x] + 2.0 * kPi * jx, ay = kk[y] + 2.0 * kPi * jy, az = kk[z] + 2.0 * kPi * jz;
              const double k2 = ax * ax + ay * ay + az * az;
              if (0.5 * k2 * s * s < 40.0) r += 4.0 * kPi * std::exp(-0.5 * k2 * s * s) / k2;
            }
        c[i] = g - r;
      }
  // Inverse transform, axis by axis (normalised: 1 / q per axis).
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> line(q), out(q);
  for (int axis = 0; axis < 3; ++axis) {
    const std::size_t stride = axis == 0 ? 1 : axis == 1 ? q : static_cast<std::size_t>(q) * q;
    for (int a = 0; a < q; ++a)
      for (int b = 0; b < q; ++b) {
        const std::size_t base = axis == 0   ? static_cast<std::size_t>(q) * (a + static_cast<std::size_t>(q) * b)
                                 : axis == 1 ? a + static_cast<std::size_t>(q) * q * b
                                             : a + static_cast<std::size_t>(q) * b;
        for (int i = 0; i < q; ++i) line[i] = c[base + i * stride];
        fft.inv(out.data(), line.data(), q);
        for (int i = 0; i < q; ++i) c[base + i * stride] = out[i];
      }
  }
  constexpr int r = kCorrectionReach + 1;
  correction_.assign(static_cast<std::size_t>(r) * r * r, 0.0);
  for (int z = 0; z < r; ++z)
    for (int y = 0; y < r; ++y)
      for (int x = 0; x < r; ++x)
        correction_[x + static_cast<std::size_t>(r) * (y + static_cast<std::size_t>(r) * z)] =
            c[x + static_cast<std::size_t>(q) * (y + static_cast<std::size_t>(q) * z)].real();
  correction_sigma_in_spacings_ = s;
  correction_order_ = p;
  const std::lock_guard<std::mutex> lock(kept_mutex);
  if (kept.size() >= 8) kept.erase(kept.begin());
  kept.push_back({s, p, correction_});
}

// The long-range kernel on the padded mesh and its transform (real: the
// kernel is even): the split's erf(r / (sqrt2 sigma)) / r (sqrt(2/pi) / sigma
// at 0) at the periodic nearest offsets (only offsets below the mesh size
// are ever used, so the sum is free-space) plus the influence function's
// correction c(m) / h near the origin.
std::vector<double> P3MField::TransformKernel(int num_threads) {
  const int px = padded_[0], py = padded_[1], pz = padded_[2];
  const int kx_count = px / 2 + 1;
  auto offset = [](int i, int period) { return i <= period / 2 ? i : period - i; };
  // The kernel on one octant of offsets (it is even in each), then mirrored.
  const int hx = px / 2 + 1, hy = py / 2 + 1, hz = pz / 2 + 1;
  std::vector<double> octant(static_cast<std::size_t>(hx) * hy * hz);
  for (int z = 0; z < hz; ++z)
    for (int y = 0; y < hy; ++y)
      for (int x = 0; x < hx; ++x)
        octant[x + static_cast<std::size_t>(hx) * (y + static_cast<std::size_t>(hy) * z)] = KernelAt(x, y, z);
  spectrum_.assign(static_cast<std::size_t>(kx_count) * py * pz, {0.0, 0.0});
  auto& plans = *plans_;
  // x: real lines of every (y, z).
#pragma omp parallel for num_threads(num_threads) schedule(static) if (num_threads > 1)
  for (int yz = 0; yz < py * pz; ++yz) {
    const int t = omp_get_thread_num();
    const int y = yz % py, z = yz / py;
    const double* src = &octant[static_cast<std::size_t>(hx) *
                                (offset(y, py) + static_cast<std::size_t>(hy) * offset(z, pz))];
    double* line = plans.real_line[t].data();
    for (int x = 0; x < px; ++x) line[x] = src[offset(x, px)];
    plans.fft[t].fwd(&spectrum_[static_cast<std::size_t>(kx_count) * yz], line, px);
  }
  // y, then z: complex lines.
  TransformLines(1, pz, py, py, true, num_threads);
  TransformLines(2, py, pz, pz, true, num_threads);
  std::vector<double> kernel(spectrum_.size());
  for (std::size_t i = 0; i < spectrum_.size(); ++i) kernel[i] = spectrum_[i].real();
  return kernel;
}

void P3MField::PrepareKernelTables(bool new_family) {
  const int p = options_.order;
  if (correction_.empty() || correction_sigma_in_spacings_ != options_.sigma_in_spacings || correction_order_ != p)
    ComputeKernelCorrection();
  if (new_family) TabulateNearKernel();
}

std::vector<std::array<int, 3>> P3MField::kept_kernel_grids() const {
  std::vector<std::array<int, 3>> grids;
  for (const KeptKernel& k : kernels_) grids.push_back(k.padded);
  return grids;
}

void P3MField::RestoreKeptKernels(std::span<const std::array<int, 3>> grids, int num_threads) {
  kernels_.clear();
  kernel_h_m_ = kernel_sigma_m_ = 0.0;
  kernel_order_ = 0;
  mesh_ = padded_ = {0, 0, 0};
  mesh_charge_.clear();
  if (grids.empty()) return;
  if (!(options_.mesh_spacing_m > 0.0))
    throw std::logic_error("P3MField::RestoreKeptKernels needs a fixed Options::mesh_spacing_m");
  if (grids.size() > kKeptKernels)
    throw std::invalid_argument("P3MField::RestoreKeptKernels: " + std::to_string(grids.size()) +
                                " grids, at most " + std::to_string(kKeptKernels) + " are kept");
  for (const auto& g : grids) {
    const double points = static_cast<double>(g[0]) * g[1] * g[2];
    if (g[0] < 1 || g[1] < 1 || g[2] < 1 || !(points <= kMaxPaddedPoints))
      throw std::invalid_argument("P3MField::RestoreKeptKernels: a padded grid of " + std::to_string(g[0]) + " x " +
                                  std::to_string(g[1]) + " x " + std::to_string(g[2]) +
                                  " points, outside 1 .. 1.5e8 points");
  }
  // As BuildMesh sets them for this spacing.
  const int p = options_.order;
  h_m_ = options_.mesh_spacing_m;
  sigma_m_ = options_.sigma_in_spacings * h_m_;
  cutoff_m_ = options_.cutoff_in_sigmas * sigma_m_;
  kernel_h_m_ = h_m_;
  kernel_sigma_m_ = sigma_m_;
  kernel_order_ = p;
  PrepareKernelTables(true);
  for (const auto& g : grids) {
    padded_ = g;
    plans_->Resize(num_threads, std::max({g[0], g[1], g[2]}));
    kernels_.push_back({g, TransformKernel(num_threads)});
  }
  padded_ = {0, 0, 0};
}

// The mesh's kernel at the offset (x, y, z) >= 0 mesh points: the split's
// erf(r / (sqrt2 sigma)) / r (sqrt(2/pi) / sigma at 0) plus the influence
// function's correction c(m) / h within its reach.
double P3MField::KernelAt(int x, int y, int z) const {
  constexpr int r = kCorrectionReach + 1;
  const double a = std::sqrt(2.0) * sigma_m_;
  const double dist = h_m_ * std::sqrt(static_cast<double>(x * x + y * y + z * z));
  double k = dist > 0.0 ? std::erf(dist / a) / dist : kTwoOverSqrtPi / a;
  if (x < r && y < r && z < r) k += correction_[x + static_cast<std::size_t>(r) * (y + static_cast<std::size_t>(r) * z)] / h_m_;
  return k;
}

// The kernel at the offsets within one stencil width, for the charges'
// fields of themselves, and their table.
void P3MField::TabulateNearKernel() {
  const int p = options_.order, w = 2 * p - 1;
  near_kernel_.assign(static_cast<std::size_t>(w) * w * w, 0.0);
  for (int oz = -(p - 1); oz <= p - 1; ++oz)
    for (int oy = -(p - 1); oy <= p - 1; ++oy)
      for (int ox = -(p - 1); ox <= p - 1; ++ox)
        near_kernel_[(ox + p - 1) + w * ((oy + p - 1) + static_cast<std::size_t>(w) * (oz + p - 1))] =
            KernelAt(std::abs(ox), std::abs(oy), std::abs(oz));
  TabulateSelfField();
}

// The mesh field (and gradient) of a charge q at y at y itself, in units of
// 1/k: E_a = -q sum over both stencils of d_a W(y - m h) K(m - n) W(y - n h),
// which splits per axis into sums over the offset o = m - n of stencil
// weights, A(o) = sum_j W_j W_{j+o}, B(o) = sum_j W'_j W_{j+o}, C(o) = sum_j W''_j W_{j+o}
// (node m of weight j is base - j, so m - n = j' - j).
void P3MField::ExactSelfField(const std::array<double, 3>& t, Vec3& e, double* g) const {
  const int p = options_.order, w = 2 * p - 1;
  double a[3][2 * kMaxOrder - 1], b[3][2 * kMaxOrder - 1], c[3][2 * kMaxOrder - 1];
  for (int d = 0; d < 3; ++d) {
    SplineWeights s;
    BSpline(p, t[d], s);
    for (int o = -(p - 1); o <= p - 1; ++o) {
      double sa = 0, sb = 0, sc = 0;
      for (int j = std::max(0, -o); j < std::min(p, p - o); ++j) {
        sa += s.w[j] * s.w[j + o];
        sb += s.dw[j] * s.w[j + o];
        sc += s.d2w[j] * s.w[j + o];
      }
      a[d][o + p - 1] = sa;
      b[d][o + p - 1] = sb;
      c[d][o + p - 1] = sc;
    }
  }
  double ex = 0, ey = 0, ez = 0, gxx = 0, gyy = 0, gzz = 0, gxy = 0, gxz = 0, gyz = 0;
  for (int oz = 0; oz < w; ++oz)
    for (int oy = 0; oy < w; ++oy) {
      const double* k = &near_kernel_[static_cast<std::size_t>(w) * (oy + static_cast<std::size_t>(w) * oz)];
      double ka = 0, kb = 0, kc = 0;  // sum over x of K A_x, K B_x, K C_x
      for (int ox = 0; ox < w; ++ox) {
        ka += k[ox] * a[0][ox];
        kb += k[ox] * b[0][ox];
        kc += k[ox] * c[0][ox];
      }
      ex += kb * a[1][oy] * a[2][oz];
      ey += ka * b[1][oy] * a[2][oz];
      ez += ka * a[1][oy] * b[2][oz];
      if (g) {
        gxx += kc * a[1][oy] * a[2][oz];
        gyy += ka * c[1][oy] * a[2][oz];
        gzz += ka * a[1][oy] * c[2][oz];
        gxy += kb * b[1][oy] * a[2][oz];
        gxz += kb * a[1][oy] * b[2][oz];
        gyz += ka * b[1][oy] * b[2][oz];
      }
    }
  e += (-1.0 / h_m_) * Vec3(ex, ey, ez);
  if (g) AddScaledGradient(-1.0 / (h_m_ * h_m_), {gxx, gyy, gzz, gxy, gxz, gyz}, g);
}

// The self field depends on the charge's position only through its offsets
// t in [0, 1)^3 from the mesh (periodic in each, smooth: the B-splines are
// C^(p-2)); tabulated with the kernel on kSelfTable^3 cells and
// interpolated trilinearly. At the defaults the self field reaches 3.7e-3
// of q / (4 pi eps0 h^2) and the table is off by up to 2.3e-4 of it
// (p3m_field_test).
void P3MField::TabulateSelfField() {
  constexpr int m = kSelfTable + 1;
  self_table_.assign(static_cast<std::size_t>(m) * m * m * 9, 0.0);
  for (int iz = 0; iz < m; ++iz)
    for (int iy = 0; iy < m; ++iy)
      for (int ix = 0; ix < m; ++ix) {
        Vec3 e = Vec3::Zero();
        double g[6] = {0, 0, 0, 0, 0, 0};
        ExactSelfField({static_cast<double>(ix) / kSelfTable, static_cast<double>(iy) / kSelfTable,
                        static_cast<double>(iz) / kSelfTable},
                       e, g);
        double* row = &self_table_[9 * (ix + static_cast<std::size_t>(m) * (iy + static_cast<std::size_t>(m) * iz))];
        for (int c = 0; c < 3; ++c) row[c] = e[c];
        for (int c = 0; c < 6; ++c) row[3 + c] = g[c];
      }
}

void P3MField::SelfField(const Vec3& y, double q, Vec3& e, double* g) const {
  constexpr int m = kSelfTable + 1;
  const int p = options_.order;
  int cell[3];
  double f[3];
  for (int d = 0; d < 3; ++d) {
    const double v = (y[d] - origin_m_[d]) / h_m_ + 0.5 * p;
    const double t = (v - std::floor(v)) * kSelfTable;
    cell[d] = std::min(static_cast<int>(t), kSelfTable - 1);
    f[d] = t - cell[d];
  }
  double sum[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  for (int corner = 0; corner < 8; ++corner) {
    const int dx = corner & 1, dy = (corner >> 1) & 1, dz = corner >> 2;
    const double weight = (dx ? f[0] : 1.0 - f[0]) * (dy ? f[1] : 1.0 - f[1]) * (dz ? f[2] : 1.0 - f[2]);
    const double* row = &self_table_[9 * ((cell[0] + dx) + static_cast<std::size_t>(m) *
                                                            ((cell[1] + dy) + static_cast<std::size_t>(m) * (cell[2] + dz)))];
    for (int c = 0; c < 9; ++c) sum[c] += weight * row[c];
  }
  e += q * Vec3(sum[0], sum[1], sum[2]);
  if (g)
    for (int c = 0; c < 6; ++c) g[c] += q * sum[3 + c];
}

// The 1-D FFTs of the spectrum's complex lines along y (axis 1) or z
// (axis 2), for every kx and the other coordinate below `other`: the first
// `in` points of each line are read (the rest taken as zero) and the first
// `out` points of its transform written back.
void P3MField::TransformLines(int axis, int other, int in, int out, bool forward, int num_threads) {
  const int kx_count = padded_[0] / 2 + 1, py = padded_[1];
  const int len = padded_[axis];
  const std::size_t stride = axis == 1 ? kx_count : static_cast<std::size_t>(kx_count) * py;
  auto& plans = *plans_;
#pragma omp parallel for num_threads(num_threads) schedule(static) if (num_threads > 1)
  for (int lineno = 0; lineno < kx_count * other; ++lineno) {
    const int t = omp_get_thread_num();
    const int kx = lineno % kx_count, o = lineno / kx_count;
    std::complex<double>* base =
        &spectrum_[kx + static_cast<std::size_t>(kx_count) * (axis == 1 ? static_cast<std::size_t>(py) * o : o)];
    auto& line = plans.line[t];
    std::complex<double>* transform = line.data() + len;
    for (int i = 0; i < len; ++i) line[i] = i < in ? base[i * stride] : std::complex<double>(0.0, 0.0);
    if (forward)
      plans.fft[t].fwd(transform, line.data(), len);
    else
      plans.fft[t].inv(transform, line.data(), len);
    for (int i = 0; i < out; ++i) base[i * stride] = transform[i];
  }
}

// mesh_charge_ (charge per mesh point) -> potential per 1/k at the mesh
// points: the convolution with the kernel on the padded mesh, transforming
// only the lines that hold charge on the way in and keeping only the mesh's
// own points on the way out.
void P3MField::Convolve(int num_threads) {
  const int nx = mesh_[0], ny = mesh_[1], nz = mesh_[2];
  const int px = padded_[0], py = padded_[1], pz = padded_[2];
  const int kx_count = px / 2 + 1;
  spectrum_.assign(static_cast<std::size_t>(kx_count) * py * pz, {0.0, 0.0});
  auto& plans = *plans_;
  auto at = [&](int kx, int y, int z) -> std::complex<double>& {
    return spectrum_[kx + static_cast<std::size_t>(kx_count) * (y + static_cast<std::size_t>(py) * z)];
  };
  // x forward: the mesh's rows.
#pragma omp parallel for num_threads(num_threads) schedule(static) if (num_threads > 1)
  for (int yz = 0; yz < ny * nz; ++yz) {
    const int t = omp_get_thread_num();
    const int y = yz % ny, z = yz / ny;
    double* line = plans.real_line[t].data();
    const double* src = &mesh_charge_[static_cast<std::size_t>(nx) * yz];
    std::copy(src, src + nx, line);
    std::fill(line + nx, line + px, 0.0);
    plans.fft[t].fwd(&at(0, y, z), line, px);
  }
  // y forward, on the planes z < nz.
  TransformLines(1, nz, ny, py, true, num_threads);
  const std::size_t z_stride = static_cast<std::size_t>(kx_count) * py;
  // z forward, times the kernel, z inverse (keeping z < nz).
#pragma omp parallel for num_threads(num_threads) schedule(static) if (num_threads > 1)
  for (int lineno = 0; lineno < kx_count * py; ++lineno) {
    const int t = omp_get_thread_num();
    std::complex<double>* base = &spectrum_[lineno];
    const double* kernel = &kernels_.back().spectrum[lineno];
    auto& line = plans.line[t];
    std::complex<double>* out = line.data() + pz;
    for (int z = 0; z < pz; ++z) line[z] = z < nz ? base[z * z_stride] : std::complex<double>(0.0, 0.0);
    plans.fft[t].fwd(out, line.data(), pz);
    for (int z = 0; z < pz; ++z) out[z] *= kernel[z * z_stride];
    plans.fft[t].inv(line.data(), out, pz);
    for (int z = 0; z < nz; ++z) base[z * z_stride] = line[z];
  }
  // y inverse (keeping y < ny), on the planes z < nz.
  TransformLines(1, nz, py, ny, false, num_threads);
  // x inverse: the mesh's rows, now the potential.
#pragma omp parallel for num_threads(num_threads) schedule(static) if (num_threads > 1)
  for (int yz = 0; yz < ny * nz; ++yz) {
    const int t = omp_get_thread_num();
    const int y = yz % ny, z = yz / ny;
    double* line = plans.real_line[t].data();
    plans.fft[t].inv(line, &at(0, y, z), px);
    std::copy(line, line + nx, &mesh_charge_[static_cast<std::size_t>(nx) * yz]);
  }
}

std::size_t P3MField::MemoryBytes() const {
  std::size_t bytes = (source_xf_.capacity() + source_yf_.capacity() + source_zf_.capacity() + source_qf_.capacity()) *
                          sizeof(float) +
                      (mesh_charge_.capacity() + correction_.capacity() +
                       near_kernel_.capacity() + self_table_.capacity() + source_x_.capacity() +
                       source_y_.capacity() + source_z_.capacity() + source_q_.capacity()) *
                          sizeof(double) +
                      spectrum_.capacity() * sizeof(std::complex<double>) +
                      source_of_.capacity() * sizeof(std::size_t) +
                      (sorted_of_.capacity() + cell_begin_.capacity()) * sizeof(std::uint32_t);
  for (const KeptKernel& k : kernels_) bytes += k.spectrum.capacity() * sizeof(double);
  if (plans_) {
    for (const auto& l : plans_->line) bytes += l.capacity() * sizeof(std::complex<double>);
    for (const auto& l : plans_->real_line) bytes += l.capacity() * sizeof(double);
  }
  return bytes;
}

bool P3MField::Covers(const Vec3& x) const {
  const int p = options_.order;
  for (int d = 0; d < 3; ++d) {
    const double v = (x[d] - origin_m_[d]) / h_m_ + 0.5 * p;
    if (!(v >= p - 1 && v < mesh_[d])) return false;  // nodes floor(v) - p + 1 .. floor(v)
  }
  return true;
}

void P3MField::ThrowNotCovered(const Vec3& x) const {
  std::ostringstream out;
  out << "P3MField: the point (" << x.transpose() << ") m is outside the mesh built for the charges"
      << " (give it to Build in also_cover)";
  throw std::out_of_range(out.str());
}

void P3MField::MeshPart(const Vec3& x, Vec3& e, double* g) const {
  const int p = options_.order;
  SplineWeights s[3];
  int base[3];
  for (int d = 0; d < 3; ++d) {
    const double v = (x[d] - origin_m_[d]) / h_m_ + 0.5 * p;
    base[d] = static_cast<int>(std::floor(v));
    BSpline(p, v - base[d], s[d]);
  }
  // E = -grad sum_m W(x - m h) phi_m; dW/dx = M_p'(u) / h.
  const double inv_h = 1.0 / h_m_, inv_h2 = inv_h * inv_h;
  double ex = 0, ey = 0, ez = 0, gxx = 0, gyy = 0, gzz = 0, gxy = 0, gxz = 0, gyz = 0;
  for (int jz = 0; jz < p; ++jz)
    for (int jy = 0; jy < p; ++jy) {
      const double* row = &mesh_charge_[static_cast<std::size_t>(base[0]) +
                                        static_cast<std::size_t>(mesh_[0]) *
                                            (static_cast<std::size_t>(base[1] - jy) +
                                             static_cast<std::size_t>(mesh_[1]) * (base[2] - jz))];
      double r0 = 0, r1 = 0, r2 = 0;  // sum over x of phi w, phi dw, phi d2w
      for (int jx = 0; jx < p; ++jx) {
        const double phi = row[-jx];
        r0 += phi * s[0].w[jx];
        r1 += phi * s[0].dw[jx];
        r2 += phi * s[0].d2w[jx];
      }
      const double wy = s[1].w[jy], dwy = s[1].dw[jy], wz = s[2].w[jz], dwz = s[2].dw[jz];
      ex -= r1 * wy * wz;
      ey -= r0 * dwy * wz;
      ez -= r0 * wy * dwz;
      if (g) {
        const double d2wy = s[1].d2w[jy], d2wz = s[2].d2w[jz];
        gxx -= r2 * wy * wz;
        gyy -= r0 * d2wy * wz;
        gzz -= r0 * wy * d2wz;
        gxy -= r1 * dwy * wz;
        gxz -= r1 * wy * dwz;
        gyz -= r0 * dwy * dwz;
      }
    }
  e += Vec3(ex, ey, ez) * inv_h;
  if (g) AddScaledGradient(inv_h2, {gxx, gyy, gzz, gxy, gxz, gyz}, g);
}

Vec3 P3MField::FieldAt(const Vec3& x, std::size_t skip_a, std::size_t skip_b) const {
  Vec3 all = Vec3::Zero();
  FieldsAt(std::span<const Vec3>(&x, 1), std::span<Vec3>(&all, 1), {}, false, 1);
  Vec3 e = Vec3::Zero();  // the skipped sources' part, in units of 1/k
  // Skipped sources: out with their whole field, the short-range part as
  // summed (within r_c) and the long-range part as the mesh approximates it,
  // q d / r^3 (erf(u) - 2u exp(-u^2) / sqrt(pi)).
  for (int which = 0; which < 2; ++which) {
    const std::size_t k = which == 0 ? skip_a : skip_b;
    if (which == 1 && skip_b == skip_a) break;  // the same source, taken out once
    if (k == kNoSource || k >= sorted_of_.size() || sorted_of_[k] == kNotSorted) continue;
    const std::uint32_t r = sorted_of_[k];
    const Vec3 d = x - Vec3(source_x_[r], source_y_[r], source_z_[r]);
    const double r2 = d.squaredNorm();
    if (r2 == 0.0) {  // x is the source: its mesh field there exactly
      Vec3 self = Vec3::Zero();
      SelfField(x, source_q_[r], self, nullptr);
      e -= self;
      continue;
    }
    const double dist = std::sqrt(r2);
    double s = 0.0, u_ds;
    if (r2 >= cutoff_m_ * cutoff_m_) ShortRangeFactor(dist / (std::sqrt(2.0) * sigma_m_), s, u_ds);
    e -= (source_q_[r] * (1.0 - s) / (r2 * dist)) * d;
  }
  return all + kCoulomb * e;
}

std::size_t P3MField::CellOf(const Vec3& x, std::array<int, 3>& cell) const {
  std::size_t c = 0;
  for (int d = 2; d >= 0; --d) {
    cell[d] = std::clamp(static_cast<int>(std::floor((x[d] - cell_origin_m_[d]) / cell_edge_m_)), 0, cells_[d] - 1);
    c = c * static_cast<std::size_t>(cells_[d]) + static_cast<std::size_t>(cell[d]);
  }
  return c;
}

void P3MField::FieldsAt(std::span<const Vec3> targets, std::span<Vec3> field, std::span<Eigen::Matrix3d> gradient,
                        bool targets_are_sources, int num_threads) const {
  if (field.size() != targets.size() || (!gradient.empty() && gradient.size() != targets.size()))
    throw std::invalid_argument("P3MField::FieldsAt: targets, fields and gradients differ in number");
  for (const Vec3& x : targets)
    if (!Covers(x)) ThrowNotCovered(x);
  const bool with_gradient = !gradient.empty();
  // The targets by the pair search's cell they lie in (clamped to the grid,
  // whose 5 x 5 x 5 cells around then hold all sources within r_c of them):
  // each cell's candidates are gathered once into contiguous arrays, which
  // its targets then sum over in one pass each.
  const std::size_t num_cells = cell_begin_.size() - 1;
  std::vector<std::uint32_t> group_begin(num_cells + 1, 0), group(targets.size()), cell_of(targets.size());
  std::array<int, 3> unused;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    cell_of[k] = static_cast<std::uint32_t>(CellOf(targets[k], unused));
    ++group_begin[cell_of[k] + 1];
  }
  for (std::size_t c = 0; c < num_cells; ++c) group_begin[c + 1] += group_begin[c];
  {
    std::vector<std::uint32_t> fill(group_begin.begin(), group_begin.end() - 1);
    for (std::size_t k = 0; k < targets.size(); ++k) group[fill[cell_of[k]]++] = static_cast<std::uint32_t>(k);
  }
  const long long cells = static_cast<long long>(num_cells);
#pragma omp parallel num_threads(std::max(1, num_threads)) if (num_threads > 1)
  {
    // The candidates of a cell, in single precision (source_xf_ ...), so
    // that twice as many fit a vector.
    std::vector<float> cx, cy, cz, cq;
#pragma omp for schedule(dynamic, 16)
    for (long long c = 0; c < cells; ++c) {
      if (group_begin[c] == group_begin[c + 1]) continue;
      std::array<int, 3> cell;
      CellOf(targets[group[group_begin[c]]], cell);
      cx.clear();
      cy.clear();
      cz.clear();
      cq.clear();
      const int x_lo = std::max(cell[0] - kCellReach, 0), x_hi = std::min(cell[0] + kCellReach, cells_[0] - 1);
      for (int iz = std::max(cell[2] - kCellReach, 0); iz <= std::min(cell[2] + kCellReach, cells_[2] - 1); ++iz)
        for (int iy = std::max(cell[1] - kCellReach, 0); iy <= std::min(cell[1] + kCellReach, cells_[1] - 1); ++iy) {
          const std::size_t row = static_cast<std::size_t>(cells_[0]) *
                                  (static_cast<std::size_t>(iy) + static_cast<std::size_t>(cells_[1]) * iz);
          const std::uint32_t first = cell_begin_[row + x_lo], last = cell_begin_[row + x_hi + 1];
          cx.insert(cx.end(), source_xf_.begin() + first, source_xf_.begin() + last);
          cy.insert(cy.end(), source_yf_.begin() + first, source_yf_.begin() + last);
          cz.insert(cz.end(), source_zf_.begin() + first, source_zf_.begin() + last);
          cq.insert(cq.end(), source_qf_.begin() + first, source_qf_.begin() + last);
        }
      const float rc2 = static_cast<float>(cutoff_m_ * cutoff_m_);
      const float inv_a = static_cast<float>(1.0 / (std::sqrt(2.0) * sigma_m_));
      for (std::uint32_t i = group_begin[c]; i < group_begin[c + 1]; ++i) {
        const std::size_t k = group[i];
        const Vec3& x = targets[k];
        Vec3 e = Vec3::Zero();
        double g[6] = {0, 0, 0, 0, 0, 0};
        double pair[3] = {0, 0, 0};
        MeshPart(x, e, with_gradient ? g : nullptr);
        const Vec3 local = x - cell_origin_m_;
        const float lx = static_cast<float>(local.x()), ly = static_cast<float>(local.y()),
                    lz = static_cast<float>(local.z());
        if (with_gradient)
          SumPairs<true>(cx.data(), cy.data(), cz.data(), cq.data(), cx.size(), lx, ly, lz, rc2, inv_a, pair, g);
        else
          SumPairs<false>(cx.data(), cy.data(), cz.data(), cq.data(), cx.size(), lx, ly, lz, rc2, inv_a, pair,
                                 nullptr);
        e += Vec3(pair[0], pair[1], pair[2]);
        if (targets_are_sources && k < sorted_of_.size() && sorted_of_[k] != kNotSorted) {
          Vec3 self = Vec3::Zero();
          double gs[6] = {0, 0, 0, 0, 0, 0};
          SelfField(x, source_q_[sorted_of_[k]], self, with_gradient ? gs : nullptr);
          e -= self;
          for (int j = 0; j < 6; ++j) g[j] -= gs[j];
        }
        field[k] = kCoulomb * e;
        if (with_gradient) {
          Eigen::Matrix3d& m = gradient[k];
          m << g[0], g[3], g[4], g[3], g[1], g[5], g[4], g[5], g[2];
          m *= kCoulomb;
        }
      }
    }
  }
}

}  // namespace tribo::dem
