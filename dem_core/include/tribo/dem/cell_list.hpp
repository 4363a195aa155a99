// Broad phase: a uniform grid of cubic cells over an axis-aligned box, with
// the particles binned by a counting sort (cell_start / cell_particle CSR).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

class CellList {
 public:
  // Cells have edge >= min_cell_size_m; points outside [lower, upper] are
  // clamped into the border cells, so every point is binned.
  void Bin(std::span<const Vec3> points, const Vec3& lower, const Vec3& upper,
           double min_cell_size_m);

  std::array<int, 3> CellOf(const Vec3& x) const;
  std::int64_t Index(int cx, int cy, int cz) const {
    return (static_cast<std::int64_t>(cz) * dims_[1] + cy) * dims_[0] + cx;
  }
  const std::array<int, 3>& dims() const { return dims_; }
  // Points of cell c are cell_particle()[cell_start()[c] .. cell_start()[c+1]).
  std::span<const std::uint32_t> cell_start() const { return cell_start_; }
  std::span<const std::uint32_t> cell_particle() const { return cell_particle_; }
  std::size_t MemoryBytes() const;

 private:
  Vec3 lower_ = Vec3::Zero();
  double inverse_cell_size_ = 1.0;
  std::array<int, 3> dims_ = {1, 1, 1};
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::uint32_t> cell_particle_;
  std::vector<std::uint32_t> cell_of_point_;
};

}  // namespace tribo::dem
