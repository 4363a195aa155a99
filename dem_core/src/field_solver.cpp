// Direct-summation and Barnes-Hut (quadrupole) fields of point charges.
#include "tribo/dem/field_solver.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"
#include "parallel.hpp"

namespace tribo::dem {

namespace {
constexpr double kCoulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
constexpr std::uint32_t kNotInTree = std::numeric_limits<std::uint32_t>::max();
constexpr int kMaxDepth = 40;

// Adds the gradient of a point charge's field at offset d (d2 = |d|^2,
// q_d3 = q / |d|^3): G_ab = q_d3 (delta_ab - 3 d_a d_b / d2), in the order
// xx, yy, zz, xy, xz, yz.
inline void AddPointChargeGradient(double q_d3, const Vec3& d, double d2, double* g) {
  const double rr = -3.0 * q_d3 / d2;
  g[0] += q_d3 + rr * d.x() * d.x();
  g[1] += q_d3 + rr * d.y() * d.y();
  g[2] += q_d3 + rr * d.z() * d.z();
  g[3] += rr * d.x() * d.y();
  g[4] += rr * d.x() * d.z();
  g[5] += rr * d.y() * d.z();
}
}  // namespace

Vec3 DirectField_V_per_m(std::span<const Vec3> position_m, std::span<const double> charge_C,
                         const Vec3& x, std::size_t skip_a, std::size_t skip_b) {
  Vec3 e = Vec3::Zero();
  for (std::size_t k = 0; k < position_m.size(); ++k) {
    if (k == skip_a || k == skip_b || charge_C[k] == 0.0) continue;
    const Vec3 d = x - position_m[k];
    const double r2 = d.squaredNorm();
    e += (charge_C[k] / (r2 * std::sqrt(r2))) * d;
  }
  return kCoulomb * e;
}

std::string BarnesHutField::Options::Validate() const {
  std::ostringstream out;
  if (!(opening_angle > 0.0 && opening_angle <= 1.0))
    out << "field.opening_angle must be in (0, 1]; got " << opening_angle;
  else if (leaf_size < 1)
    out << "field.leaf_size must be >= 1; got " << leaf_size;
  else if (group_size < 1)
    out << "field.group_size must be >= 1; got " << group_size;
  else if (!(exact_within_extents > 0.0))
    out << "field.exact_within_extents must be > 0; got " << exact_within_extents;
  return out.str();
}

BarnesHutField::BarnesHutField(const Options& options) : options_(options) {
  if (const std::string m = options_.Validate(); !m.empty()) throw ConfigError(m);
}

void BarnesHutField::Build(std::span<const Vec3> position_m, std::span<const double> charge_C,
                           std::span<const double> extent_m, std::span<const Eigen::Matrix3d> quadrupole) {
  nodes_.clear();
  position_m_.clear();
  charge_C_.clear();
  extent_m_.clear();
  source_of_.clear();
  leaves_.clear();
  source_quadrupole_.clear();
  build_quadrupole_ = quadrupole;
  rank_of_.assign(position_m.size(), kNotInTree);
  for (std::size_t k = 0; k < position_m.size(); ++k) {
    if (charge_C[k] == 0.0) continue;
    source_of_.push_back(k);
  }
  if (source_of_.empty()) return;
  Vec3 lo = position_m[source_of_[0]], hi = lo;
  for (const std::size_t k : source_of_) {
    lo = lo.cwiseMin(position_m[k]);
    hi = hi.cwiseMax(position_m[k]);
  }
  for (const std::size_t k : source_of_) {
    position_m_.push_back(position_m[k]);
    charge_C_.push_back(charge_C[k]);
    extent_m_.push_back(extent_m.empty() ? 0.0 : extent_m[k]);
  }
  const double edge = std::max((hi - lo).maxCoeff(), 1e-12) * (1.0 + 1e-9);
  BuildNode(0.5 * (lo + hi), edge, 0, static_cast<std::uint32_t>(source_of_.size()), 0);
  const std::size_t m = source_of_.size();
  if (!quadrupole.empty()) {
    source_quadrupole_.resize(m);
    for (std::size_t t = 0; t < m; ++t) {
      const Eigen::Matrix3d& th = quadrupole[source_of_[t]];
      source_quadrupole_[t] = {th(0, 0), th(1, 1), th(2, 2), th(0, 1), th(0, 2), th(1, 2)};
    }
  }
  build_quadrupole_ = {};
  source_x_.resize(m);
  source_y_.resize(m);
  source_z_.resize(m);
  for (std::uint32_t t = 0; t < m; ++t) {
    rank_of_[source_of_[t]] = t;
    source_x_[t] = position_m_[t].x();
    source_y_[t] = position_m_[t].y();
    source_z_[t] = position_m_[t].z();
  }
  // The target groups of FieldsAt: the largest cells of at most group_size
  // sources (or leaves), in tree order (nodes are made depth first with the
  // octants in order).
  leaves_.clear();
  std::vector<std::int32_t> stack = {0};
  while (!stack.empty()) {
    const Node& node = nodes_[static_cast<std::size_t>(stack.back())];
    const std::int32_t k = stack.back();
    stack.pop_back();
    if (node.leaf || node.last - node.first <= static_cast<std::uint32_t>(options_.group_size)) {
      leaves_.push_back(k);
      continue;
    }
    for (int o = 7; o >= 0; --o)
      if (node.child[o] >= 0) stack.push_back(node.child[o]);
  }
}

std::int32_t BarnesHutField::BuildNode(const Vec3& centre, double edge, std::uint32_t first,
                                       std::uint32_t last, int depth) {
  const auto index = static_cast<std::int32_t>(nodes_.size());
  nodes_.emplace_back();
  {
    Node& n = nodes_.back();
    n.centre = centre;
    n.edge_m = edge;
    n.first = first;
    n.last = last;
  }
  if (last - first <= static_cast<std::uint32_t>(options_.leaf_size) || depth >= kMaxDepth) {
    // A leaf: its moments from its sources.
    Node& n = nodes_[static_cast<std::size_t>(index)];
    for (std::uint32_t t = first; t < last; ++t) {
      n.edge_m = std::max(n.edge_m, extent_m_[t]);
      const Vec3 d = position_m_[t] - centre;
      const double q = charge_C_[t];
      n.charge_C += q;
      n.dipole += q * d;
      n.quadrupole += q * (3.0 * d * d.transpose() - d.squaredNorm() * Eigen::Matrix3d::Identity());
      if (!build_quadrupole_.empty()) n.quadrupole += build_quadrupole_[source_of_[t]];
    }
    return index;
  }
  // Partition [first, last) into the 8 octants by counting (stable, so the
  // order is reproducible; linear in the node's sources).
  auto octant = [&](const Vec3& y) {
    return (y.x() >= centre.x() ? 1 : 0) | (y.y() >= centre.y() ? 2 : 0) | (y.z() >= centre.z() ? 4 : 0);
  };
  std::uint32_t bounds[9] = {};
  std::vector<std::uint8_t>& which = build_octant_;
  which.resize(last - first);
  for (std::uint32_t t = first; t < last; ++t) {
    which[t - first] = static_cast<std::uint8_t>(octant(position_m_[t]));
    ++bounds[which[t - first] + 1];
  }
  bounds[0] = first;
  for (int o = 0; o < 8; ++o) bounds[o + 1] += bounds[o];
  {
    std::uint32_t fill[8];
    std::copy(bounds, bounds + 8, fill);
    auto& pos = build_position_;
    auto& q = build_charge_;
    auto& ext = build_extent_;
    auto& src = build_source_;
    pos.resize(last - first);
    q.resize(last - first);
    ext.resize(last - first);
    src.resize(last - first);
    for (std::uint32_t t = first; t < last; ++t) {
      const std::uint32_t to = fill[which[t - first]]++ - first;
      pos[to] = position_m_[t];
      q[to] = charge_C_[t];
      ext[to] = extent_m_[t];
      src[to] = source_of_[t];
    }
    std::copy(pos.begin(), pos.end(), position_m_.begin() + first);
    std::copy(q.begin(), q.end(), charge_C_.begin() + first);
    std::copy(ext.begin(), ext.end(), extent_m_.begin() + first);
    std::copy(src.begin(), src.end(), source_of_.begin() + first);
  }
  nodes_[static_cast<std::size_t>(index)].leaf = false;
  for (int o = 0; o < 8; ++o) {
    if (bounds[o + 1] == bounds[o]) continue;
    const Vec3 offset(o & 1 ? 0.25 : -0.25, o & 2 ? 0.25 : -0.25, o & 4 ? 0.25 : -0.25);
    const std::int32_t child = BuildNode(centre + edge * offset, 0.5 * edge, bounds[o], bounds[o + 1], depth + 1);
    nodes_[static_cast<std::size_t>(index)].child[o] = child;
  }
  // Moments from the children's, shifted to this centre: with d = c_child - c,
  // p' = p + Q d and Theta' = Theta + 3 (p d^T + d p^T) + 3 Q d d^T - (2 p.d + Q |d|^2) I.
  Node& n = nodes_[static_cast<std::size_t>(index)];
  for (const std::int32_t c : n.child) {
    if (c < 0) continue;
    const Node& child = nodes_[static_cast<std::size_t>(c)];
    const Vec3 d = child.centre - n.centre;
    const Eigen::Matrix3d pd = child.dipole * d.transpose();
    n.edge_m = std::max(n.edge_m, child.edge_m);
    n.charge_C += child.charge_C;
    n.dipole += child.dipole + child.charge_C * d;
    n.quadrupole += child.quadrupole + 3.0 * (pd + pd.transpose()) + 3.0 * child.charge_C * d * d.transpose() -
                    (2.0 * child.dipole.dot(d) + child.charge_C * d.squaredNorm()) * Eigen::Matrix3d::Identity();
  }
  return index;
}

Vec3 BarnesHutField::SourceQuadrupoleField(std::uint32_t t, const Vec3& r) const {
  if (source_quadrupole_.empty()) return Vec3::Zero();
  // phi = r^T Theta r / (2 R^5): E = 2.5 (r^T Theta r) r / R^7 - Theta r / R^5.
  const auto& th = source_quadrupole_[t];
  const Vec3 theta_r(th[0] * r.x() + th[3] * r.y() + th[4] * r.z(), th[3] * r.x() + th[1] * r.y() + th[5] * r.z(),
                     th[4] * r.x() + th[5] * r.y() + th[2] * r.z());
  const double r2 = r.squaredNorm();
  const double inv_r5 = 1.0 / (r2 * r2 * std::sqrt(r2));
  return (2.5 * r.dot(theta_r) * inv_r5 / r2) * r - inv_r5 * theta_r;
}

Vec3 BarnesHutField::FieldAt(const Vec3& x, std::size_t skip_a, std::size_t skip_b,
                             const ExtendedSourceField* extended) const {
  Vec3 e = Vec3::Zero();
  if (nodes_.empty()) return e;
  const std::uint32_t a = skip_a < rank_of_.size() ? rank_of_[skip_a] : kNotInTree;
  const std::uint32_t b = skip_b < rank_of_.size() ? rank_of_[skip_b] : kNotInTree;
  Accumulate<false>(0, x, a, b, extended, e, nullptr);
  return kCoulomb * e;
}

Vec3 BarnesHutField::FieldAndGradientAt(const Vec3& x, Eigen::Matrix3d& gradient, std::size_t skip_a,
                                        std::size_t skip_b, const ExtendedSourceField* extended) const {
  Vec3 e = Vec3::Zero();
  gradient.setZero();
  if (nodes_.empty()) return e;
  const std::uint32_t a = skip_a < rank_of_.size() ? rank_of_[skip_a] : kNotInTree;
  const std::uint32_t b = skip_b < rank_of_.size() ? rank_of_[skip_b] : kNotInTree;
  double g[6] = {0, 0, 0, 0, 0, 0};
  Accumulate<true>(0, x, a, b, extended, e, g);
  gradient << g[0], g[3], g[4], g[3], g[1], g[5], g[4], g[5], g[2];
  gradient *= kCoulomb;
  return kCoulomb * e;
}

template <bool kGradient>
void BarnesHutField::Accumulate(std::int32_t index, const Vec3& x, std::uint32_t skip_a,
                                std::uint32_t skip_b, const ExtendedSourceField* extended,
                                Vec3& e, double* gradient) const {
  const Node& n = nodes_[static_cast<std::size_t>(index)];
  const Vec3 r = x - n.centre;
  const double r2 = r.squaredNorm();
  const bool holds_skipped = (skip_a >= n.first && skip_a < n.last) || (skip_b >= n.first && skip_b < n.last);
  // Far: s/d < theta, and d beyond the cell's half-diagonal (x outside it);
  // s covers the extent of extended sources too.
  const double s = n.edge_m;
  if (!holds_skipped && s * s < options_.opening_angle * options_.opening_angle * r2 && r2 > 0.75 * s * s) {
    // Monopole, dipole and quadrupole of the cell about its centre:
    // phi = Q/R + p.r/R^3 + r^T Theta r / (2 R^5); E = -grad phi.
    const double inv_r2 = 1.0 / r2;
    const double inv_r = std::sqrt(inv_r2);
    const double inv_r3 = inv_r * inv_r2;
    const double inv_r5 = inv_r3 * inv_r2;
    const double pr = n.dipole.dot(r);
    const Vec3 theta_r = n.quadrupole * r;
    const double r_theta_r = r.dot(theta_r);
    e += n.charge_C * inv_r3 * r + (3.0 * pr * inv_r5) * r - inv_r3 * n.dipole - inv_r5 * theta_r +
         (2.5 * r_theta_r * inv_r5 * inv_r2) * r;
    if constexpr (kGradient) {
      // Monopole: Q (I/R^3 - 3 r r^T/R^5); dipole:
      // 3 (p r^T + r p^T + (p.r) I)/R^5 - 15 (p.r) r r^T/R^7.
      // gradient holds xx, yy, zz, xy, xz, yz.
      const double diag = n.charge_C * inv_r3 + 3.0 * pr * inv_r5;
      const double rr = -3.0 * n.charge_C * inv_r5 - 15.0 * pr * inv_r5 * inv_r2;
      const double p3 = 3.0 * inv_r5;
      const Vec3& p = n.dipole;
      gradient[0] += diag + rr * r.x() * r.x() + 2.0 * p3 * p.x() * r.x();
      gradient[1] += diag + rr * r.y() * r.y() + 2.0 * p3 * p.y() * r.y();
      gradient[2] += diag + rr * r.z() * r.z() + 2.0 * p3 * p.z() * r.z();
      gradient[3] += rr * r.x() * r.y() + p3 * (p.x() * r.y() + p.y() * r.x());
      gradient[4] += rr * r.x() * r.z() + p3 * (p.x() * r.z() + p.z() * r.x());
      gradient[5] += rr * r.y() * r.z() + p3 * (p.y() * r.z() + p.z() * r.y());
    }
    return;
  }
  if (n.leaf) {
    for (std::uint32_t t = n.first; t < n.last; ++t) {
      if (t == skip_a || t == skip_b) continue;
      const Vec3 d = x - position_m_[t];
      const double d2 = d.squaredNorm();
      // An extended source beyond exact_within_extents of its extent acts as
      // a point charge with its own quadrupole (when given).
      const double exact_within = options_.exact_within_extents * extent_m_[t];
      const bool exact = extended && extent_m_[t] > 0.0 && d2 < exact_within * exact_within;
      if (exact) e += (*extended)(source_of_[t], x) / kCoulomb;  // accumulated in units of 1/k
      if (d2 == 0.0 || (exact && !kGradient)) continue;
      const double inv_d3 = 1.0 / (d2 * std::sqrt(d2));
      if (!exact) e += (charge_C_[t] * inv_d3) * d + SourceQuadrupoleField(t, d);
      if constexpr (kGradient) AddPointChargeGradient(charge_C_[t] * inv_d3, d, d2, gradient);
    }
    return;
  }
  for (const std::int32_t c : n.child) {
    if (c >= 0) Accumulate<kGradient>(c, x, skip_a, skip_b, extended, e, gradient);
  }
}

// The interaction lists of one target group (the cells used as multipoles
// and the point sources summed directly), one array per component so the
// sums over them vectorise, and the group's targets and results.
namespace {
// Columns of doubles that grow together, one row per list entry.
template <int kColumns>
struct Columns {
  std::array<std::vector<double>, kColumns> column;
  std::size_t size = 0;
  void Append(const std::array<double, kColumns>& row) {
    if (size == column[0].size())
      for (auto& c : column) c.resize(std::max<std::size_t>(64, 2 * c.size()));
    for (int c = 0; c < kColumns; ++c) column[c][size] = row[c];
    ++size;
  }
  const double* operator[](int c) const { return column[c].data(); }
};
}  // namespace

struct BarnesHutField::GroupScratch {
  // Cells: centre, charge, dipole, quadrupole (xx, yy, zz, xy, xz, yz).
  Columns<13> cells;
  // Point sources: position and charge.
  Columns<4> points;
  // Targets (the group's own sources, in tree order) and their sums in
  // units of 1/k: field, gradient (xx, yy, zz, xy, xz, yz).
  std::vector<double> x, y, z, q;
  std::vector<Vec3> field;
  std::vector<std::array<double, 6>> gradient;
  std::vector<std::uint32_t> extended_sources;  // tree order
  std::vector<std::int32_t> stack;
  std::vector<std::uint32_t> target;  // index of each target given to FieldsAt (with excluded sources)
  std::vector<std::uint8_t> left_out;  // per excluded source of a target: not summed by the walk
  // Fills x, y, z, q from tree-order arrays [first, first + m) and returns
  // the radius of the points about `centre`.
  double SetTargets(const std::vector<double>& ax, const std::vector<double>& ay, const std::vector<double>& az,
                    const std::vector<double>& aq, std::size_t first, std::size_t m, const Vec3& centre) {
    x.assign(ax.begin() + first, ax.begin() + first + m);
    y.assign(ay.begin() + first, ay.begin() + first + m);
    z.assign(az.begin() + first, az.begin() + first + m);
    q.assign(aq.begin() + first, aq.begin() + first + m);
    double r2 = 0.0;
    for (std::size_t t = 0; t < m; ++t) r2 = std::max(r2, (Vec3(x[t], y[t], z[t]) - centre).squaredNorm());
    return std::sqrt(r2);
  }
};

namespace {

// Fields at (x, y, z) of the cells of a list, summed into e and g.
// The list sums are compiled for AVX-512 and AVX2 too, one picked at load
// time by what the processor has (8 or 4 lanes instead of SSE2's 2; the
// lanes' partial sums then add up in another order, so results differ in
// rounding between such machines, not between runs or thread counts on
// one). The wider lanes make the far field clearly faster (docs/benchmarks.md).
// (GCC only: clang does not multiversion function templates.)
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define TRIBO_LIST_SUM_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define TRIBO_LIST_SUM_CLONES
#endif

template <bool kGradient>
TRIBO_LIST_SUM_CLONES void SumCells(const Columns<13>& cells, double x, double y, double z, Vec3& e, std::array<double, 6>& g) {
  double ex = 0, ey = 0, ez = 0, gxx = 0, gyy = 0, gzz = 0, gxy = 0, gxz = 0, gyz = 0;
  const std::size_t n = cells.size;
  const double *cx = cells[0], *cy = cells[1], *cz = cells[2], *cq = cells[3];
  const double *px = cells[4], *py = cells[5], *pz = cells[6];
  const double *txx = cells[7], *tyy = cells[8], *tzz = cells[9];
  const double *txy = cells[10], *txz = cells[11], *tyz = cells[12];
#pragma omp simd reduction(+ : ex, ey, ez, gxx, gyy, gzz, gxy, gxz, gyz)
  for (std::size_t k = 0; k < n; ++k) {
    // As in Accumulate: phi = Q/R + p.r/R^3 + r^T Theta r / (2 R^5), E = -grad phi.
    const double rx = x - cx[k], ry = y - cy[k], rz = z - cz[k];
    const double r2 = rx * rx + ry * ry + rz * rz;
    const double inv_r2 = 1.0 / r2;
    const double inv_r = std::sqrt(inv_r2);
    const double inv_r3 = inv_r * inv_r2;
    const double inv_r5 = inv_r3 * inv_r2;
    const double pr = px[k] * rx + py[k] * ry + pz[k] * rz;
    const double ux = txx[k] * rx + txy[k] * ry + txz[k] * rz;
    const double uy = txy[k] * rx + tyy[k] * ry + tyz[k] * rz;
    const double uz = txz[k] * rx + tyz[k] * ry + tzz[k] * rz;
    const double rur = rx * ux + ry * uy + rz * uz;
    const double radial = cq[k] * inv_r3 + 3.0 * pr * inv_r5 + 2.5 * rur * inv_r5 * inv_r2;
    ex += radial * rx - inv_r3 * px[k] - inv_r5 * ux;
    ey += radial * ry - inv_r3 * py[k] - inv_r5 * uy;
    ez += radial * rz - inv_r3 * pz[k] - inv_r5 * uz;
    if constexpr (kGradient) {
      // From the monopole and dipole, as in Accumulate.
      const double diag = cq[k] * inv_r3 + 3.0 * pr * inv_r5;
      const double rr = -3.0 * cq[k] * inv_r5 - 15.0 * pr * inv_r5 * inv_r2;
      const double p3 = 3.0 * inv_r5;
      gxx += diag + rr * rx * rx + 2.0 * p3 * px[k] * rx;
      gyy += diag + rr * ry * ry + 2.0 * p3 * py[k] * ry;
      gzz += diag + rr * rz * rz + 2.0 * p3 * pz[k] * rz;
      gxy += rr * rx * ry + p3 * (px[k] * ry + py[k] * rx);
      gxz += rr * rx * rz + p3 * (px[k] * rz + pz[k] * rx);
      gyz += rr * ry * rz + p3 * (py[k] * rz + pz[k] * ry);
    }
  }
  e += Vec3(ex, ey, ez);
  if constexpr (kGradient) {
    g[0] += gxx, g[1] += gyy, g[2] += gzz, g[3] += gxy, g[4] += gxz, g[5] += gyz;
  }
}

// Fields at (x, y, z) of the point charges [0, n) at (sx, sy, sz); one at
// the target's own position (the target itself) does not act on it.
template <bool kGradient>
TRIBO_LIST_SUM_CLONES void SumPoints(const double* sx, const double* sy, const double* sz, const double* sq, std::size_t n, double x,
               double y, double z, Vec3& e, std::array<double, 6>& g) {
  double ex = 0, ey = 0, ez = 0, gxx = 0, gyy = 0, gzz = 0, gxy = 0, gxz = 0, gyz = 0;
#pragma omp simd reduction(+ : ex, ey, ez, gxx, gyy, gzz, gxy, gxz, gyz)
  for (std::size_t k = 0; k < n; ++k) {
    const double dx = x - sx[k], dy = y - sy[k], dz = z - sz[k], qk = sq[k];
    const double d2 = dx * dx + dy * dy + dz * dz;
    // Selects rather than a branch, so that the loop vectorises.
    const bool acts = d2 > 0.0;
    const double inv_d = 1.0 / std::sqrt(acts ? d2 : 1.0);
    const double inv_d2 = inv_d * inv_d;
    const double q_d3 = (acts ? qk : 0.0) * inv_d * inv_d2;
    ex += q_d3 * dx;
    ey += q_d3 * dy;
    ez += q_d3 * dz;
    if constexpr (kGradient) {
      const double rr = -3.0 * q_d3 * inv_d2;
      gxx += q_d3 + rr * dx * dx;
      gyy += q_d3 + rr * dy * dy;
      gzz += q_d3 + rr * dz * dz;
      gxy += rr * dx * dy;
      gxz += rr * dx * dz;
      gyz += rr * dy * dz;
    }
  }
  e += Vec3(ex, ey, ez);
  if constexpr (kGradient) {
    g[0] += gxx, g[1] += gyy, g[2] += gzz, g[3] += gxy, g[4] += gxz, g[5] += gyz;
  }
}

}  // namespace

template <bool kGradient>
void BarnesHutField::GroupFields(const Vec3& centre, double radius, std::int32_t own_node,
                                 const ExtendedSourceField* extended, const ExcludedSources* excluded,
                                 GroupScratch& l) const {
  const std::size_t m = l.x.size();
  const double inv_theta = 1.0 / options_.opening_angle;
  // The interaction lists: a cell is a multipole when s / d < theta for the
  // nearest point of the group's sphere, d = |c - centre| - radius, i.e.
  // |c - centre| > s / theta + radius (then also d > s > the cell's
  // half-diagonal, as theta <= 1). Sources of the leaves reached go to the
  // point list, or, when extended and within kExactWithinExtents of their
  // extent of the sphere, to the list that decides target by target. The
  // own node's sources (the targets themselves) are summed from the
  // targets' arrays.
  l.cells.size = 0;
  l.points.size = 0;
  l.extended_sources.clear();
  l.stack.clear();
  l.stack.push_back(0);
  while (!l.stack.empty()) {
    const std::int32_t index = l.stack.back();
    l.stack.pop_back();
    if (index == own_node) continue;
    const Node& n = nodes_[static_cast<std::size_t>(index)];
    const double reach = n.edge_m * inv_theta + radius;
    if ((n.centre - centre).squaredNorm() > reach * reach) {
      const Eigen::Matrix3d& th = n.quadrupole;
      l.cells.Append({n.centre.x(), n.centre.y(), n.centre.z(), n.charge_C, n.dipole.x(), n.dipole.y(), n.dipole.z(),
                      th(0, 0), th(1, 1), th(2, 2), th(0, 1), th(0, 2), th(1, 2)});
    } else if (n.leaf) {
      for (std::uint32_t k = n.first; k < n.last; ++k) {
        const double exact_within = options_.exact_within_extents * extent_m_[k] + radius;
        if (extended && extent_m_[k] > 0.0 && (position_m_[k] - centre).squaredNorm() < exact_within * exact_within) {
          l.extended_sources.push_back(k);
          continue;
        }
        if (!source_quadrupole_.empty()) {
          // A source with a quadrupole of its own: a cell of one source.
          const auto& th = source_quadrupole_[k];
          l.cells.Append({source_x_[k], source_y_[k], source_z_[k], charge_C_[k], 0.0, 0.0, 0.0, th[0], th[1], th[2],
                          th[3], th[4], th[5]});
          continue;
        }
        l.points.Append({source_x_[k], source_y_[k], source_z_[k], charge_C_[k]});
      }
    } else {
      for (int o = 7; o >= 0; --o)
        if (n.child[o] >= 0) l.stack.push_back(n.child[o]);
    }
  }
  l.field.assign(m, Vec3::Zero());
  l.gradient.assign(kGradient ? m : 0, std::array<double, 6>{});
  std::array<double, 6> unused{};
  for (std::size_t t = 0; t < m; ++t) {
    std::array<double, 6>& g = kGradient ? l.gradient[t] : unused;
    SumCells<kGradient>(l.cells, l.x[t], l.y[t], l.z[t], l.field[t], g);
    SumPoints<kGradient>(l.points[0], l.points[1], l.points[2], l.points[3], l.points.size, l.x[t], l.y[t], l.z[t],
                         l.field[t], g);
    if (own_node >= 0)
      SumPoints<kGradient>(l.x.data(), l.y.data(), l.z.data(), l.q.data(), m, l.x[t], l.y[t], l.z[t], l.field[t], g);
    // Extended sources close to the group, as in Accumulate's leaves: their
    // own field within exact_within_extents of their extent, a point
    // charge's (with its own quadrupole) beyond, and a point charge's
    // gradient.
    const Vec3 x(l.x[t], l.y[t], l.z[t]);
    std::span<const std::uint32_t> out_of_t;
    if (excluded) {
      const std::size_t r = excluded->row_of_target.empty() ? l.target[t] : excluded->row_of_target[l.target[t]];
      out_of_t = excluded->sources.subspan(excluded->row_begin[r], excluded->row_begin[r + 1] - excluded->row_begin[r]);
      l.left_out.assign(out_of_t.size(), 0);
    }
    for (const std::uint32_t k : l.extended_sources) {
      if (!out_of_t.empty()) {
        const auto at = std::lower_bound(out_of_t.begin(), out_of_t.end(), static_cast<std::uint32_t>(source_of_[k]));
        if (at != out_of_t.end() && *at == source_of_[k]) {
          l.left_out[static_cast<std::size_t>(at - out_of_t.begin())] = 1;
          continue;
        }
      }
      const Vec3 d = x - position_m_[k];
      const double d2 = d.squaredNorm();
      const double exact_within = options_.exact_within_extents * extent_m_[k];
      const bool exact = d2 < exact_within * exact_within;
      if (exact) l.field[t] += (*extended)(source_of_[k], x) / kCoulomb;
      if (d2 == 0.0 || (exact && !kGradient)) continue;
      const double q_d3 = charge_C_[k] / (d2 * std::sqrt(d2));
      if (!exact) l.field[t] += q_d3 * d + SourceQuadrupoleField(k, d);
      if constexpr (kGradient) AddPointChargeGradient(q_d3, d, d2, g.data());
    }
    // Excluded sources that the lists summed: taken away as they were
    // summed, the own node's as point charges, the others (a point, a cell
    // of one source with its quadrupole, or part of a multipole cell) as a
    // point charge with its own quadrupole. Sources of no charge are not in
    // the tree.
    const Node* own = own_node >= 0 ? &nodes_[static_cast<std::size_t>(own_node)] : nullptr;
    for (std::size_t s = 0; s < out_of_t.size(); ++s) {
      if (l.left_out[s] || rank_of_[out_of_t[s]] == kNotInTree) continue;
      const std::uint32_t k = rank_of_[out_of_t[s]];
      const Vec3 d = x - position_m_[k];
      const double d2 = d.squaredNorm();
      if (d2 == 0.0) continue;
      const double q_d3 = charge_C_[k] / (d2 * std::sqrt(d2));
      const bool in_own = own != nullptr && k >= own->first && k < own->last;
      l.field[t] -= in_own ? Vec3(q_d3 * d) : Vec3(q_d3 * d + SourceQuadrupoleField(k, d));
      if constexpr (kGradient) AddPointChargeGradient(-q_d3, d, d2, g.data());
    }
  }
}

void BarnesHutField::FieldsAt(std::span<const Vec3> targets, std::span<Vec3> field,
                              std::span<Eigen::Matrix3d> gradient, bool targets_are_sources,
                              const ExtendedSourceField* extended, int num_threads,
                              const ExcludedSources* excluded) const {
  const auto n = static_cast<std::uint32_t>(targets.size());
  if (nodes_.empty()) {
    std::fill(field.begin(), field.end(), Vec3::Zero());
    for (auto& g : gradient) g.setZero();
    return;
  }
  const bool self = targets_are_sources && rank_of_.size() == n;
  if (excluded) {
    // GroupFields looks the excluded sources up by bisection.
    const std::size_t rows = excluded->row_begin.empty() ? 0 : excluded->row_begin.size() - 1;
    if (excluded->row_of_target.empty() ? rows < n : excluded->row_of_target.size() != n)
      throw std::invalid_argument("BarnesHutField::FieldsAt: excluded sources without a row for every target");
    for (const std::uint32_t r : excluded->row_of_target)
      if (r >= rows) throw std::invalid_argument("BarnesHutField::FieldsAt: a target's excluded row is out of range");
    for (std::size_t r = 0; r < rows; ++r)
      for (std::uint32_t s = excluded->row_begin[r] + 1; s < excluded->row_begin[r + 1]; ++s)
        if (!(excluded->sources[s - 1] < excluded->sources[s]))
          throw std::invalid_argument("BarnesHutField::FieldsAt: excluded sources not ascending in a row");
  }
  // The target groups: for sources as targets the cells of leaves_ (the
  // charge-free targets, not in the tree, are done one by one after);
  // otherwise the leaves of an octree over the targets.
  BarnesHutField target_tree(Options{options_.opening_angle, options_.group_size, options_.group_size});
  const BarnesHutField& groups_of = self ? *this : target_tree;
  if (!self) target_tree.Build(targets, std::vector<double>(n, 1.0));
  std::vector<std::int32_t> group_nodes;
  if (self) group_nodes = leaves_;
  else
    for (std::size_t k = 0; k < target_tree.nodes_.size(); ++k)
      if (target_tree.nodes_[k].leaf) group_nodes.push_back(static_cast<std::int32_t>(k));
  const auto num_groups = static_cast<std::uint32_t>(group_nodes.size());
  detail::RunOnThreads(num_threads, n, [&](int t, int num) {
    const auto [first, last] = RowBlock(num_groups, t, num);
    GroupScratch scratch;
    for (std::uint32_t gi = first; gi < last; ++gi) {
      const Node& node = groups_of.nodes_[static_cast<std::size_t>(group_nodes[gi])];
      const double radius = scratch.SetTargets(groups_of.source_x_, groups_of.source_y_, groups_of.source_z_,
                                               groups_of.charge_C_, node.first, node.last - node.first, node.centre);
      const std::int32_t own = self ? group_nodes[gi] : -1;
      if (excluded) {
        scratch.target.clear();
        for (std::uint32_t r = node.first; r < node.last; ++r)
          scratch.target.push_back(static_cast<std::uint32_t>(groups_of.source_of_[r]));
      }
      if (gradient.empty()) GroupFields<false>(node.centre, radius, own, extended, excluded, scratch);
      else GroupFields<true>(node.centre, radius, own, extended, excluded, scratch);
      for (std::uint32_t r = node.first; r < node.last; ++r) {
        const std::size_t k = groups_of.source_of_[r], u = r - node.first;
        field[k] = kCoulomb * scratch.field[u];
        if (!gradient.empty()) {
          const auto& g = scratch.gradient[u];
          gradient[k] << g[0], g[3], g[4], g[3], g[1], g[5], g[4], g[5], g[2];
          gradient[k] *= kCoulomb;
        }
      }
    }
  });
  // Targets left out of the groups: sources of zero charge (not in this
  // tree), one by one.
  if (self) {
    for (std::uint32_t k = 0; k < n; ++k) {
      if (rank_of_[k] != kNotInTree) continue;
      field[k] = gradient.empty() ? FieldAt(targets[k], k, kNoSource, extended)
                                  : FieldAndGradientAt(targets[k], gradient[k], k, kNoSource, extended);
      if (!excluded) continue;
      // Its excluded sources taken away again.
      const std::size_t r = excluded->row_of_target.empty() ? k : excluded->row_of_target[k];
      for (std::uint32_t s = excluded->row_begin[r]; s < excluded->row_begin[r + 1]; ++s) {
        const std::uint32_t e = excluded->sources[s];
        if (e == k || rank_of_[e] == kNotInTree) continue;
        const std::uint32_t t = rank_of_[e];
        const Vec3 d = targets[k] - position_m_[t];
        const double d2 = d.squaredNorm();
        if (d2 == 0.0) continue;
        // As Accumulate's leaves sum it (within a multipole cell: the
        // source's own expansion stands for its part of the cell's).
        const double q_d3 = charge_C_[t] / (d2 * std::sqrt(d2));
        const double exact_within = options_.exact_within_extents * extent_m_[t];
        const bool exact = extended && extent_m_[t] > 0.0 && d2 < exact_within * exact_within;
        field[k] -= exact ? (*extended)(e, targets[k]) : Vec3(kCoulomb * (q_d3 * d + SourceQuadrupoleField(t, d)));
        if (!gradient.empty()) {
          double g[6] = {0, 0, 0, 0, 0, 0};
          AddPointChargeGradient(-kCoulomb * q_d3, d, d2, g);
          Eigen::Matrix3d m;
          m << g[0], g[3], g[4], g[3], g[1], g[5], g[4], g[5], g[2];
          gradient[k] += m;
        }
      }
    }
  }
}

}  // namespace tribo::dem
