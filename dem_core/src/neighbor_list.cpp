// Half Verlet list with a skin, built from the cell list in one pass into per-thread
// buffers joined in row order (so the list does not depend on the number of threads).
#include "tribo/dem/neighbor_list.hpp"

#include "parallel.hpp"

#include <algorithm>

namespace tribo::dem {

namespace {

// Appends to `out` every j > i in the 27 cells around particle i's cell whose
// centre is closer than r_i + r_j + skin; returns how many.
std::uint32_t AppendCandidates(const CellList& cells, std::span<const Vec3> x,
                               std::span<const double> r, std::uint32_t i, double skin,
                               std::vector<std::uint32_t>& out) {
  const auto c = cells.CellOf(x[i]);
  const auto& dims = cells.dims();
  const auto start = cells.cell_start();
  const auto members = cells.cell_particle();
  const Vec3 xi = x[i];
  const double ri = r[i];
  const std::size_t before = out.size();
  for (int cz = std::max(0, c[2] - 1); cz <= std::min(dims[2] - 1, c[2] + 1); ++cz) {
    for (int cy = std::max(0, c[1] - 1); cy <= std::min(dims[1] - 1, c[1] + 1); ++cy) {
      const int cx_lo = std::max(0, c[0] - 1), cx_hi = std::min(dims[0] - 1, c[0] + 1);
      // Cells cx_lo..cx_hi of a row are contiguous in the CSR.
      const std::uint32_t first = start[cells.Index(cx_lo, cy, cz)];
      const std::uint32_t last = start[cells.Index(cx_hi, cy, cz) + 1];
      for (std::uint32_t m = first; m < last; ++m) {
        const std::uint32_t j = members[m];
        if (j <= i) continue;
        const double cut = ri + r[j] + skin;
        if ((xi - x[j]).squaredNorm() < cut * cut) out.push_back(j);
      }
    }
  }
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(before), out.end());
  return static_cast<std::uint32_t>(out.size() - before);
}

}  // namespace

void NeighborList::Build(std::span<const Vec3> x, std::span<const double> r, const Vec3& lower,
                         const Vec3& upper, double skin_m, int num_threads, bool track_area) {
  skin_m_ = skin_m;
  const auto n = static_cast<std::uint32_t>(x.size());
  const double max_radius = r.empty() ? 0.0 : *std::max_element(r.begin(), r.end());
  cells_.Bin(x, lower, upper, 2.0 * max_radius + skin_m);

  // Keep only the pairs in contact of the current list, to carry their
  // history over (the new list reuses the current arrays' memory).
  const bool has_old = row_begin_.size() == static_cast<std::size_t>(n) + 1;
  old_row_begin_.assign(has_old ? static_cast<std::size_t>(n) + 1 : 0, 0);
  old_neighbor_.clear();
  old_tangential_displacement_m_.clear();
  old_contact_area_m2_.clear();
  old_max_contact_area_m2_.clear();
  if (has_old) {
    const bool areas = !contact_area_m2_.empty();
    for (std::uint32_t i = 0; i < n; ++i) {
      for (std::uint32_t k = row_begin_[i]; k < row_begin_[i + 1]; ++k) {
        if (!in_contact_[k]) continue;
        old_neighbor_.push_back(neighbor_[k]);
        old_tangential_displacement_m_.push_back(tangential_displacement_m_[k]);
        if (areas) {
          old_contact_area_m2_.push_back(contact_area_m2_[k]);
          old_max_contact_area_m2_.push_back(max_contact_area_m2_[k]);
        }
      }
      old_row_begin_[i + 1] = static_cast<std::uint32_t>(old_neighbor_.size());
    }
  }

  row_begin_.assign(static_cast<std::size_t>(n) + 1, 0);
  thread_neighbors_.resize(static_cast<std::size_t>(num_threads));
  detail::RunOnThreads(num_threads, n, [&](int t, int num) {
    auto& buffer = thread_neighbors_[static_cast<std::size_t>(t)];
    buffer.clear();
    const auto [lo, hi] = RowBlock(n, t, num);
    for (std::uint32_t i = lo; i < hi; ++i) {
      row_begin_[i + 1] = AppendCandidates(cells_, x, r, i, skin_m, buffer);
    }
  });
  for (std::uint32_t i = 0; i < n; ++i) row_begin_[i + 1] += row_begin_[i];
  const std::uint32_t num_pairs = row_begin_[n];
  neighbor_.resize(num_pairs);
  in_contact_.assign(num_pairs, 0);
  tangential_displacement_m_.assign(num_pairs, Vec3::Zero());
  contact_area_m2_.assign(track_area ? num_pairs : 0, 0.0);
  max_contact_area_m2_.assign(track_area ? num_pairs : 0, 0.0);
  pending_area_m2_.assign(track_area ? num_pairs : 0, 0.0);
  const bool carry_area = track_area && !old_contact_area_m2_.empty();

  detail::RunOnThreads(num_threads, n, [&](int thread, int num) {
    const auto t = static_cast<std::size_t>(thread);
    const auto& buffer = thread_neighbors_[t];
    if (!buffer.empty()) {
      std::copy(buffer.begin(), buffer.end(),
                neighbor_.begin() + row_begin_[RowBlock(n, thread, num).first]);
    }
    if (has_old) {
      const auto [lo, hi] = RowBlock(n, thread, num);
      for (std::uint32_t i = lo; i < hi; ++i) {
        const auto old_first = old_neighbor_.begin() + old_row_begin_[i];
        const auto old_last = old_neighbor_.begin() + old_row_begin_[i + 1];
        for (std::uint32_t k = row_begin_[i]; k < row_begin_[i + 1]; ++k) {
          const auto it = std::lower_bound(old_first, old_last, neighbor_[k]);
          if (it == old_last || *it != neighbor_[k]) continue;
          const auto old_k = it - old_neighbor_.begin();
          in_contact_[k] = 1;
          tangential_displacement_m_[k] = old_tangential_displacement_m_[old_k];
          if (carry_area) {
            contact_area_m2_[k] = old_contact_area_m2_[old_k];
            max_contact_area_m2_[k] = old_max_contact_area_m2_[old_k];
          }
        }
      }
    }
  });
  position_at_build_m_.assign(x.begin(), x.end());
  // Rows are sorted by partner: the last entry is the row's largest.
  max_partner_offset_ = 0;
  for (std::uint32_t i = 0; i < n; ++i)
    if (row_begin_[i + 1] > row_begin_[i])
      max_partner_offset_ = std::max(max_partner_offset_, neighbor_[row_begin_[i + 1] - 1] - i);
  ++builds_;
}

void NeighborList::Renumber(std::span<const std::uint32_t> old_index) {
  const auto n = static_cast<std::uint32_t>(old_index.size());
  std::vector<std::uint32_t> new_index(n);
  for (std::uint32_t k = 0; k < n; ++k) new_index[old_index[k]] = k;
  std::vector<std::uint32_t> count(static_cast<std::size_t>(n) + 1, 0);
  for (std::uint32_t i = 0; i + 1 < row_begin_.size(); ++i) {
    for (std::uint32_t k = row_begin_[i]; k < row_begin_[i + 1]; ++k) {
      if (in_contact_[k]) ++count[std::min(new_index[i], new_index[neighbor_[k]]) + 1];
    }
  }
  for (std::uint32_t i = 0; i < n; ++i) count[i + 1] += count[i];
  std::vector<std::uint32_t> neighbor(count[n]);
  std::vector<Vec3> history(count[n]);
  const bool areas = !contact_area_m2_.empty();
  std::vector<double> area(areas ? count[n] : 0), max_area(areas ? count[n] : 0);
  std::vector<std::uint32_t> fill(count.begin(), count.end() - 1);
  for (std::uint32_t i = 0; i + 1 < row_begin_.size(); ++i) {
    for (std::uint32_t k = row_begin_[i]; k < row_begin_[i + 1]; ++k) {
      if (!in_contact_[k]) continue;
      // The pair keeps the same xi: it belongs to the ordered pair (lo, hi),
      // so swapping the roles of i and j flips its sign.
      const std::uint32_t a = new_index[i], b = new_index[neighbor_[k]];
      const std::uint32_t slot = fill[std::min(a, b)]++;
      neighbor[slot] = std::max(a, b);
      history[slot] = a < b ? tangential_displacement_m_[k] : Vec3(-tangential_displacement_m_[k]);
      if (areas) {
        area[slot] = contact_area_m2_[k];
        max_area[slot] = max_contact_area_m2_[k];
      }
    }
  }
  // Sort each row by partner, carrying the history along.
  for (std::uint32_t i = 0; i < n; ++i) {
    if (count[i + 1] - count[i] < 2) continue;
    std::vector<std::uint32_t> order(count[i + 1] - count[i]);
    for (std::uint32_t k = 0; k < order.size(); ++k) order[k] = count[i] + k;
    std::sort(order.begin(), order.end(), [&](auto x, auto y) { return neighbor[x] < neighbor[y]; });
    std::vector<std::uint32_t> nb;
    std::vector<Vec3> h;
    std::vector<double> a, ma;
    for (const auto k : order) {
      nb.push_back(neighbor[k]);
      h.push_back(history[k]);
      if (areas) {
        a.push_back(area[k]);
        ma.push_back(max_area[k]);
      }
    }
    for (std::uint32_t k = 0; k < order.size(); ++k) {
      neighbor[count[i] + k] = nb[k];
      history[count[i] + k] = h[k];
      if (areas) {
        area[count[i] + k] = a[k];
        max_area[count[i] + k] = ma[k];
      }
    }
  }
  row_begin_.swap(count);
  neighbor_.swap(neighbor);
  tangential_displacement_m_.swap(history);
  contact_area_m2_.swap(area);
  max_contact_area_m2_.swap(max_area);
  in_contact_.assign(neighbor_.size(), 1);
  std::vector<Vec3> at_build(n);
  for (std::uint32_t k = 0; k < n && k < position_at_build_m_.size(); ++k)
    at_build[k] = position_at_build_m_[old_index[k]];
  position_at_build_m_.swap(at_build);
}

bool NeighborList::NeedsRebuild(std::span<const Vec3> x) const {
  if (position_at_build_m_.size() != x.size()) return true;
  const double limit2 = RebuildThreshold_m2();
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!((x[i] - position_at_build_m_[i]).squaredNorm() <= limit2)) return true;  // NaN too
  }
  return false;
}

std::int64_t NeighborList::Find(std::uint32_t i, std::uint32_t j) const {
  if (i >= num_particles()) return -1;
  const auto first = neighbor_.begin() + row_begin_[i];
  const auto last = neighbor_.begin() + row_begin_[i + 1];
  const auto it = std::lower_bound(first, last, j);
  return (it != last && *it == j) ? it - neighbor_.begin() : -1;
}

std::size_t NeighborList::MemoryBytes() const {
  std::size_t buffers = 0;
  for (const auto& b : thread_neighbors_) buffers += b.capacity() * sizeof(std::uint32_t);
  return cells_.MemoryBytes() + buffers +
         (row_begin_.capacity() + neighbor_.capacity() + old_row_begin_.capacity() +
          old_neighbor_.capacity()) *
             sizeof(std::uint32_t) +
         in_contact_.capacity() +
         (tangential_displacement_m_.capacity() + old_tangential_displacement_m_.capacity() +
          position_at_build_m_.capacity()) *
             sizeof(Vec3) +
         (contact_area_m2_.capacity() + max_contact_area_m2_.capacity() +
          pending_area_m2_.capacity() + old_contact_area_m2_.capacity() + old_max_contact_area_m2_.capacity()) *
             sizeof(double);
}

std::vector<std::pair<std::uint32_t, std::uint32_t>> BruteForcePairs(
    std::span<const Vec3> x, std::span<const double> r, double margin_m) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
  for (std::uint32_t i = 0; i < x.size(); ++i) {
    for (std::uint32_t j = i + 1; j < x.size(); ++j) {
      const double cut = r[i] + r[j] + margin_m;
      if ((x[i] - x[j]).squaredNorm() < cut * cut) pairs.emplace_back(i, j);
    }
  }
  return pairs;
}

}  // namespace tribo::dem
