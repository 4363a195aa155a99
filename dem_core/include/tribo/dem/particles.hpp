// The particles of a bed as a structure of arrays, one array per property,
// with the unit in every name. Index i is the same particle in every array.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

struct ParticleArrays {
  std::vector<Vec3> position_m;
  std::vector<Vec3> velocity_m_per_s;            // container frame
  std::vector<Vec3> angular_velocity_rad_per_s;
  std::vector<Vec3> force_N;                      // total force of the last force evaluation
  std::vector<Vec3> torque_N_m;
  std::vector<double> radius_m;
  std::vector<double> mass_kg;
  std::vector<double> moment_of_inertia_kg_m2;   // 2/5 m r^2 (solid sphere)
  std::vector<double> charge_C;                  // particle charge q_i (0 at creation)
  std::vector<std::uint32_t> id;                 // index at creation; kept when the arrays are reordered

  std::size_t size() const { return position_m.size(); }

  // Appends a solid sphere at rest.
  void Add(const Vec3& position, double radius, double density_kg_per_m3);

  // Reorders every array: new index k holds the particle that was at old_index[k].
  void Permute(std::span<const std::uint32_t> old_index);

  double TotalMass_kg() const;
  double MaxRadius_m() const;
  double MinRadius_m() const;
  // Heap bytes held by the arrays (capacity, not size).
  std::size_t MemoryBytes() const;

  // Checkpoints (state_archive.hpp): every array. Loading into arrays of a
  // bed keeps its particle count; loading into empty ones (to make the
  // Simulation that then restores the rest) takes the saved count, the same
  // for every array.
  template <class Visitor>
  void VisitState(Visitor& v) {
    const bool filling = Visitor::kLoading && position_m.empty();
    auto visit = [&](const char* name, auto& values) {
      if constexpr (Visitor::kLoading) {
        if (filling) {
          v(name, values);
          v.Expect(name, values.size(), position_m.size());  // loaded first
          return;
        }
      }
      v.Sized(name, values);
    };
    visit("position_m", position_m);
    visit("velocity_m_per_s", velocity_m_per_s);
    visit("angular_velocity_rad_per_s", angular_velocity_rad_per_s);
    visit("force_N", force_N);
    visit("torque_N_m", torque_N_m);
    visit("radius_m", radius_m);
    visit("mass_kg", mass_kg);
    visit("moment_of_inertia_kg_m2", moment_of_inertia_kg_m2);
    visit("charge_C", charge_C);
    visit("id", id);
  }
};

}  // namespace tribo::dem
