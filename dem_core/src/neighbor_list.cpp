// Half Verlet list with a skin, built from the cell list in two passes
// (count, then fill) so that the pair order does not depend on the threads.
#include "tribo/dem/neighbor_list.hpp"

#include <algorithm>

namespace tribo::dem {

namespace {

// Calls visit(j) for every j > i in the 27 cells around particle i's cell
// whose centre is closer than r_i + r_j + skin.
template <typename Visit>
void ForEachCandidate(const CellList& cells, std::span<const Vec3> x, std::span<const double> r,
                      std::uint32_t i, double skin, Visit&& visit) {
  const auto c = cells.CellOf(x[i]);
  const auto& dims = cells.dims();
  const auto start = cells.cell_start();
  const auto members = cells.cell_particle();
  for (int cz = std::max(0, c[2] - 1); cz <= std::min(dims[2] - 1, c[2] + 1); ++cz) {
    for (int cy = std::max(0, c[1] - 1); cy <= std::min(dims[1] - 1, c[1] + 1); ++cy) {
      for (int cx = std::max(0, c[0] - 1); cx <= std::min(dims[0] - 1, c[0] + 1); ++cx) {
        const auto cell = cells.Index(cx, cy, cz);
        for (std::uint32_t m = start[cell]; m < start[cell + 1]; ++m) {
          const std::uint32_t j = members[m];
          if (j <= i) continue;
          const double cut = r[i] + r[j] + skin;
          if ((x[i] - x[j]).squaredNorm() < cut * cut) visit(j);
        }
      }
    }
  }
}

}  // namespace

void NeighborList::Build(std::span<const Vec3> x, std::span<const double> r, const Vec3& lower,
                         const Vec3& upper, double skin_m, int num_threads) {
  skin_m_ = skin_m;
  const auto n = static_cast<std::uint32_t>(x.size());
  const double max_radius = r.empty() ? 0.0 : *std::max_element(r.begin(), r.end());
  cells_.Bin(x, lower, upper, 2.0 * max_radius + skin_m);

  std::swap(old_row_begin_, row_begin_);
  std::swap(old_neighbor_, neighbor_);
  std::swap(old_state_, state_);
  const bool has_old = old_row_begin_.size() == static_cast<std::size_t>(n) + 1;

  row_begin_.assign(static_cast<std::size_t>(n) + 1, 0);
#pragma omp parallel for schedule(static) num_threads(num_threads)
  for (std::int64_t ii = 0; ii < static_cast<std::int64_t>(n); ++ii) {
    const auto i = static_cast<std::uint32_t>(ii);
    std::uint32_t count = 0;
    ForEachCandidate(cells_, x, r, i, skin_m, [&](std::uint32_t) { ++count; });
    row_begin_[i + 1] = count;
  }
  for (std::uint32_t i = 0; i < n; ++i) row_begin_[i + 1] += row_begin_[i];
  neighbor_.resize(row_begin_[n]);
  state_.assign(row_begin_[n], PairContactState{});

#pragma omp parallel for schedule(static) num_threads(num_threads)
  for (std::int64_t ii = 0; ii < static_cast<std::int64_t>(n); ++ii) {
    const auto i = static_cast<std::uint32_t>(ii);
    std::uint32_t k = row_begin_[i];
    ForEachCandidate(cells_, x, r, i, skin_m, [&](std::uint32_t j) { neighbor_[k++] = j; });
    // Neighbours in ascending order: the same list whatever the binning.
    std::sort(neighbor_.begin() + row_begin_[i], neighbor_.begin() + row_begin_[i + 1]);
    if (!has_old) continue;
    for (std::uint32_t m = row_begin_[i]; m < row_begin_[i + 1]; ++m) {
      const auto old_first = old_neighbor_.begin() + old_row_begin_[i];
      const auto old_last = old_neighbor_.begin() + old_row_begin_[i + 1];
      const auto it = std::lower_bound(old_first, old_last, neighbor_[m]);
      if (it != old_last && *it == neighbor_[m]) state_[m] = old_state_[it - old_neighbor_.begin()];
    }
  }
  position_at_build_m_.assign(x.begin(), x.end());
  ++builds_;
}

bool NeighborList::NeedsRebuild(std::span<const Vec3> x) const {
  if (position_at_build_m_.size() != x.size()) return true;
  const double limit2 = 0.25 * skin_m_ * skin_m_;
  const auto n = static_cast<std::int64_t>(x.size());
  for (std::int64_t i = 0; i < n; ++i) {
    if ((x[i] - position_at_build_m_[i]).squaredNorm() > limit2) return true;
  }
  return false;
}

std::size_t NeighborList::MemoryBytes() const {
  return cells_.MemoryBytes() +
         (row_begin_.capacity() + neighbor_.capacity() + old_row_begin_.capacity() +
          old_neighbor_.capacity()) *
             sizeof(std::uint32_t) +
         (state_.capacity() + old_state_.capacity()) * sizeof(PairContactState) +
         position_at_build_m_.capacity() * sizeof(Vec3);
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
