// Uniform-grid binning of points (counting sort) for the neighbour search.
#include "tribo/dem/cell_list.hpp"

#include <algorithm>
#include <cmath>

namespace tribo::dem {

void CellList::Bin(std::span<const Vec3> points, const Vec3& lower, const Vec3& upper,
                   double min_cell_size_m) {
  lower_ = lower;
  const Vec3 extent = upper - lower;
  // Cubic cells of edge min_cell_size_m; the grid may overhang `upper`.
  inverse_cell_size_ = 1.0 / min_cell_size_m;
  for (int d = 0; d < 3; ++d) {
    dims_[d] = std::max(1, static_cast<int>(std::ceil(extent[d] * inverse_cell_size_)));
  }
  const std::size_t num_cells = static_cast<std::size_t>(dims_[0]) * dims_[1] * dims_[2];
  cell_start_.assign(num_cells + 1, 0);
  cell_of_point_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto c = CellOf(points[i]);
    const auto index = static_cast<std::uint32_t>(Index(c[0], c[1], c[2]));
    cell_of_point_[i] = index;
    ++cell_start_[index + 1];
  }
  for (std::size_t c = 0; c < num_cells; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_particle_.resize(points.size());
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t i = 0; i < points.size(); ++i) {
    cell_particle_[fill[cell_of_point_[i]]++] = static_cast<std::uint32_t>(i);
  }
}

std::array<int, 3> CellList::CellOf(const Vec3& x) const {
  std::array<int, 3> c;
  for (int d = 0; d < 3; ++d) {
    const double u = (x[d] - lower_[d]) * inverse_cell_size_;
    // NaN and points outside the box go to the border cells.
    int k = (u >= 0.0) ? static_cast<int>(std::min(u, static_cast<double>(dims_[d] - 1))) : 0;
    c[d] = std::clamp(k, 0, dims_[d] - 1);
  }
  return c;
}

std::size_t CellList::MemoryBytes() const {
  return (cell_start_.capacity() + cell_particle_.capacity() + cell_of_point_.capacity()) *
         sizeof(std::uint32_t);
}

}  // namespace tribo::dem
