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

// Beds with no more particles than this run their parallel loops on one
// thread: there a parallel region costs more than the work it shares.
inline constexpr std::uint32_t kMinParticlesPerThread = 256;

// Rows [first, second) that thread t of num_threads handles, in the list
// build and in the force loop (contiguous static blocks).
inline std::pair<std::uint32_t, std::uint32_t> RowBlock(std::uint32_t n, int t, int num_threads) {
  const auto lo = static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(t) /
                  static_cast<std::uint64_t>(num_threads);
  const auto hi = static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(t + 1) /
                  static_cast<std::uint64_t>(num_threads);
  return {static_cast<std::uint32_t>(lo), static_cast<std::uint32_t>(hi)};
}

class NeighborList {
 public:
  // Builds the list for the given positions and radii; pairs already in the
  // previous list keep their contact history. `lower`/`upper` bound the
  // region the particles live in (the cell grid covers it).
  // track_contact_area: keep the charging history (contact_area_m2,
  // max_contact_area_m2); without it those spans are empty.
  void Build(std::span<const Vec3> position_m, std::span<const double> radius_m,
             const Vec3& lower, const Vec3& upper, double skin_m, int num_threads,
             bool track_contact_area = false);

  // Follows a reordering of the particles (new index k was old_index[k]):
  // the pairs in contact and their history are renumbered, so the next
  // Build carries them over. Pairs not in contact are dropped; call Build
  // before the list is used again.
  void Renumber(std::span<const std::uint32_t> old_index);

  // True when some particle has moved more than skin/2 since the last build.
  bool NeedsRebuild(std::span<const Vec3> position_m) const;
  // Squared displacement of particle i since the last build; the list is
  // valid while every one stays below (skin/2)^2 = RebuildThreshold_m2().
  double DisplacementSinceBuild_m2(std::size_t i, const Vec3& x) const {
    return (x - position_at_build_m_[i]).squaredNorm();
  }
  double RebuildThreshold_m2() const { return 0.25 * skin_m_ * skin_m_; }
  bool built() const { return !row_begin_.empty(); }

  std::size_t num_particles() const { return row_begin_.empty() ? 0 : row_begin_.size() - 1; }
  std::size_t num_pairs() const { return neighbor_.size(); }
  long builds() const { return builds_; }
  // The largest j - i over the pairs (i, j) of the list (0 when empty): row
  // i's partners all lie in (i, i + max_partner_offset()].
  std::uint32_t max_partner_offset() const { return max_partner_offset_; }
  double skin_m() const { return skin_m_; }

  // Pairs of particle i: entries k = row_begin()[i] .. row_begin()[i+1] - 1,
  // each with partner neighbor()[k] > i and its contact history: in_contact()[k]
  // (1 while the spheres overlap) and tangential_displacement_m()[k] (the
  // Mindlin spring xi, zero while they do not). The flag is kept apart from
  // xi so that the force loop reads only one byte for pairs not in contact.
  std::span<const std::uint32_t> row_begin() const { return row_begin_; }
  std::span<const std::uint32_t> neighbor() const { return neighbor_; }
  std::span<std::uint8_t> in_contact() { return in_contact_; }
  std::span<const std::uint8_t> in_contact() const { return in_contact_; }
  std::span<Vec3> tangential_displacement_m() { return tangential_displacement_m_; }
  std::span<const Vec3> tangential_displacement_m() const { return tangential_displacement_m_; }
  // Charging history of the pair: the contact area of the last step and the
  // largest area reached in the current contact (both 0 while apart).
  std::span<double> contact_area_m2() { return contact_area_m2_; }
  std::span<double> max_contact_area_m2() { return max_contact_area_m2_; }
  // Area increments of the pair not yet turned into charge (zero after every
  // build: the simulation commits them before it rebuilds).
  std::span<double> pending_area_m2() { return pending_area_m2_; }
  // Index of pair (i, j), i < j, or -1 when it is not in the list.
  std::int64_t Find(std::uint32_t i, std::uint32_t j) const;

  std::size_t MemoryBytes() const;

  // Checkpoints (state_archive.hpp): the list, its contact history, where it
  // was built and how many builds there have been (the cell list and the
  // old_* arrays are remade by every Build). track_contact_area as given to
  // Build: the area arrays then go with the pairs, else they are empty.
  template <class Visitor>
  void VisitState(Visitor& v, bool track_contact_area) {
    v.Sized("row_begin", row_begin_);
    v("neighbor", neighbor_);
    v("in_contact", in_contact_);
    v("tangential_displacement_m", tangential_displacement_m_);
    v("contact_area_m2", contact_area_m2_);
    v("max_contact_area_m2", max_contact_area_m2_);
    v("pending_area_m2", pending_area_m2_);
    v.Sized("position_at_build_m", position_at_build_m_);
    v("skin_m", skin_m_);
    v("max_partner_offset", max_partner_offset_);
    std::int64_t builds = builds_;
    v("builds", builds);
    builds_ = static_cast<long>(builds);
    if constexpr (Visitor::kLoading) {
      const std::size_t pairs = neighbor_.size();
      v.ExpectRows("row_begin", row_begin_, pairs);
      v.ExpectIndices("neighbor", neighbor_, num_particles());
      v.Expect("in_contact", in_contact_.size(), pairs);
      v.Expect("tangential_displacement_m", tangential_displacement_m_.size(), pairs);
      const std::size_t area_entries = track_contact_area ? pairs : 0;
      v.Expect("contact_area_m2", contact_area_m2_.size(), area_entries);
      v.Expect("max_contact_area_m2", max_contact_area_m2_.size(), area_entries);
      v.Expect("pending_area_m2", pending_area_m2_.size(), area_entries);
    }
  }

 private:
  CellList cells_;
  std::vector<std::uint32_t> row_begin_, neighbor_;
  std::vector<std::uint8_t> in_contact_;
  std::vector<Vec3> tangential_displacement_m_;
  std::vector<double> contact_area_m2_, max_contact_area_m2_, pending_area_m2_;
  // The pairs in contact of the previous list, to carry their history over a rebuild.
  std::vector<std::uint32_t> old_row_begin_, old_neighbor_;
  std::vector<Vec3> old_tangential_displacement_m_;
  std::vector<double> old_contact_area_m2_, old_max_contact_area_m2_;
  // Per-thread candidate buffers of the build.
  std::vector<std::vector<std::uint32_t>> thread_neighbors_;
  std::vector<Vec3> position_at_build_m_;
  double skin_m_ = 0.0;
  std::uint32_t max_partner_offset_ = 0;
  long builds_ = 0;
};

// Reference for tests: every pair i < j with |x_i - x_j| < r_i + r_j + margin,
// by checking all N(N-1)/2 pairs.
std::vector<std::pair<std::uint32_t, std::uint32_t>> BruteForcePairs(
    std::span<const Vec3> position_m, std::span<const double> radius_m, double margin_m);

}  // namespace tribo::dem
