// Fine phase: a half Verlet list (pairs i < j closer than r_i + r_j + skin),
// built from the cell list and rebuilt when a particle has moved skin/2.
// Each pair carries its contact history, kept across rebuilds.
#pragma once

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "tribo/dem/cell_list.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

// History of one particle pair, zero while the spheres do not touch.
struct PairContactState {
  Vec3 tangential_displacement_m = Vec3::Zero();  // Mindlin spring xi
  std::uint8_t in_contact = 0;                    // 1 while the spheres overlap
};

class NeighborList {
 public:
  // Builds the list for the given positions and radii; pairs already in the
  // previous list keep their PairContactState. `lower`/`upper` bound the
  // region the particles live in (the cell grid covers it).
  void Build(std::span<const Vec3> position_m, std::span<const double> radius_m,
             const Vec3& lower, const Vec3& upper, double skin_m, int num_threads);

  // True when some particle has moved more than skin/2 since the last build.
  bool NeedsRebuild(std::span<const Vec3> position_m) const;

  std::size_t num_particles() const { return row_begin_.empty() ? 0 : row_begin_.size() - 1; }
  std::size_t num_pairs() const { return neighbor_.size(); }
  long builds() const { return builds_; }
  double skin_m() const { return skin_m_; }

  // Pairs of particle i: entries row_begin()[i] .. row_begin()[i+1], each with
  // partner neighbor()[k] > i and state()[k].
  std::span<const std::uint32_t> row_begin() const { return row_begin_; }
  std::span<const std::uint32_t> neighbor() const { return neighbor_; }
  std::span<PairContactState> state() { return state_; }
  std::span<const PairContactState> state() const { return state_; }

  std::size_t MemoryBytes() const;

 private:
  CellList cells_;
  std::vector<std::uint32_t> row_begin_, neighbor_;
  std::vector<PairContactState> state_;
  std::vector<std::uint32_t> old_row_begin_, old_neighbor_;
  std::vector<PairContactState> old_state_;
  std::vector<Vec3> position_at_build_m_;
  double skin_m_ = 0.0;
  long builds_ = 0;
};

// Reference for tests: every pair i < j with |x_i - x_j| < r_i + r_j + margin,
// by checking all N(N-1)/2 pairs.
std::vector<std::pair<std::uint32_t, std::uint32_t>> BruteForcePairs(
    std::span<const Vec3> position_m, std::span<const double> radius_m, double margin_m);

}  // namespace tribo::dem
