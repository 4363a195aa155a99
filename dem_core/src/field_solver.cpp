// Direct-summation and Barnes-Hut (quadrupole) fields of point charges.
#include "tribo/dem/field_solver.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"
#include "parallel.hpp"

namespace tribo::dem {

namespace {
constexpr double kCoulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
constexpr std::uint32_t kNotInTree = std::numeric_limits<std::uint32_t>::max();
// An extended source reached one by one is summed with its own field
// (ExtendedSourceField) within this many of its extents, and as a point
// charge beyond. For a wall patch (extent = half its diagonal) that is
// 5.7 edges; a point charge is within 1.0e-2 of the square's field at 5
// edges (wall_charge.hpp) and closer beyond.
constexpr double kExactWithinExtents = 8.0;
constexpr int kMaxDepth = 40;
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
  return out.str();
}

BarnesHutField::BarnesHutField(const Options& options) : options_(options) {
  if (const std::string m = options_.Validate(); !m.empty()) throw ConfigError(m);
}

void BarnesHutField::Build(std::span<const Vec3> position_m, std::span<const double> charge_C,
                           std::span<const double> extent_m) {
  nodes_.clear();
  position_m_.clear();
  charge_C_.clear();
  extent_m_.clear();
  source_of_.clear();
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
  for (std::uint32_t t = 0; t < source_of_.size(); ++t) rank_of_[source_of_[t]] = t;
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
      // An extended source beyond kExactWithinExtents of its extent acts as
      // a point charge (its own quadrupole, ~ q extent^2, is left out).
      const bool exact = extended && extent_m_[t] > 0.0 &&
                         d2 < kExactWithinExtents * kExactWithinExtents * extent_m_[t] * extent_m_[t];
      if (exact) e += (*extended)(source_of_[t], x) / kCoulomb;  // accumulated in units of 1/k
      if (d2 == 0.0 || (exact && !kGradient)) continue;
      const double inv_d3 = 1.0 / (d2 * std::sqrt(d2));
      if (!exact) e += (charge_C_[t] * inv_d3) * d;
      if constexpr (kGradient) {
        const double q_d3 = charge_C_[t] * inv_d3, rr = -3.0 * q_d3 / d2;
        gradient[0] += q_d3 + rr * d.x() * d.x();
        gradient[1] += q_d3 + rr * d.y() * d.y();
        gradient[2] += q_d3 + rr * d.z() * d.z();
        gradient[3] += rr * d.x() * d.y();
        gradient[4] += rr * d.x() * d.z();
        gradient[5] += rr * d.y() * d.z();
      }
    }
    return;
  }
  for (const std::int32_t c : n.child) {
    if (c >= 0) Accumulate<kGradient>(c, x, skip_a, skip_b, extended, e, gradient);
  }
}

void BarnesHutField::FieldsAt(std::span<const Vec3> targets, std::span<Vec3> field,
                              std::span<Eigen::Matrix3d> gradient, bool targets_are_sources,
                              const ExtendedSourceField* extended, int num_threads) const {
  const auto n = static_cast<std::uint32_t>(targets.size());
  // Sources as targets go in tree order (the charge-free ones after them):
  // consecutive targets then walk nearly the same cells, which stay in
  // cache. Each target's sum is the same in any order.
  std::vector<std::uint32_t> order;
  if (targets_are_sources && rank_of_.size() == n) {
    order.reserve(n);
    for (const std::size_t k : source_of_) order.push_back(static_cast<std::uint32_t>(k));
    for (std::uint32_t k = 0; k < n; ++k)
      if (rank_of_[k] == kNotInTree) order.push_back(k);
  }
  detail::RunOnThreads(num_threads, n, [&](int t, int num) {
    const auto [first, last] = RowBlock(n, t, num);
    for (std::uint32_t slot = first; slot < last; ++slot) {
      const std::uint32_t k = order.empty() ? slot : order[slot];
      const std::size_t self = targets_are_sources ? k : kNoSource;
      field[k] = gradient.empty() ? FieldAt(targets[k], self, kNoSource, extended)
                                  : FieldAndGradientAt(targets[k], gradient[k], self, kNoSource, extended);
    }
  });
}

}  // namespace tribo::dem
