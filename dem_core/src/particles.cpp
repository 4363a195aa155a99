// Structure-of-arrays particle storage of the DEM core.
#include "tribo/dem/particles.hpp"

#include <algorithm>
#include <numeric>

namespace tribo::dem {

void ParticleArrays::Add(const Vec3& position, double radius, double density_kg_per_m3) {
  const double mass = density_kg_per_m3 * 4.0 / 3.0 * kPi * radius * radius * radius;
  position_m.push_back(position);
  velocity_m_per_s.push_back(Vec3::Zero());
  angular_velocity_rad_per_s.push_back(Vec3::Zero());
  force_N.push_back(Vec3::Zero());
  torque_N_m.push_back(Vec3::Zero());
  radius_m.push_back(radius);
  mass_kg.push_back(mass);
  moment_of_inertia_kg_m2.push_back(0.4 * mass * radius * radius);
  charge_C.push_back(0.0);
  id.push_back(static_cast<std::uint32_t>(id.size()));
}

namespace {
template <typename T>
void Gather(std::vector<T>& values, std::span<const std::uint32_t> old_index) {
  std::vector<T> out(values.size());
  for (std::size_t k = 0; k < old_index.size(); ++k) out[k] = values[old_index[k]];
  values.swap(out);
}
}  // namespace

void ParticleArrays::Permute(std::span<const std::uint32_t> old_index) {
  Gather(position_m, old_index);
  Gather(velocity_m_per_s, old_index);
  Gather(angular_velocity_rad_per_s, old_index);
  Gather(force_N, old_index);
  Gather(torque_N_m, old_index);
  Gather(radius_m, old_index);
  Gather(mass_kg, old_index);
  Gather(moment_of_inertia_kg_m2, old_index);
  Gather(charge_C, old_index);
  Gather(id, old_index);
}

double ParticleArrays::TotalMass_kg() const {
  return std::accumulate(mass_kg.begin(), mass_kg.end(), 0.0);
}

double ParticleArrays::MaxRadius_m() const {
  return radius_m.empty() ? 0.0 : *std::max_element(radius_m.begin(), radius_m.end());
}

double ParticleArrays::MinRadius_m() const {
  return radius_m.empty() ? 0.0 : *std::min_element(radius_m.begin(), radius_m.end());
}

std::size_t ParticleArrays::MemoryBytes() const {
  return (position_m.capacity() + velocity_m_per_s.capacity() +
          angular_velocity_rad_per_s.capacity() + force_N.capacity() + torque_N_m.capacity()) *
             sizeof(Vec3) +
         (radius_m.capacity() + mass_kg.capacity() + moment_of_inertia_kg_m2.capacity() +
          charge_C.capacity()) *
             sizeof(double) +
         id.capacity() * sizeof(std::uint32_t);
}

}  // namespace tribo::dem
