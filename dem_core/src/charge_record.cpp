// Size and consistency checks of a charge record.
#include "tribo/dem/charge_record.hpp"

namespace tribo::dem {

std::size_t ChargeRecord::MemoryBytes() const {
  auto bytes = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  return bytes(mass_kg) + bytes(radius_m) + bytes(patch_wall) + bytes(commit_vibration_time_s) +
         bytes(commit_particle_charge_C) + bytes(commit_wall_charge_C) + bytes(commit_first_event) + bytes(particle) +
         bytes(partner) + bytes(flags) + bytes(transfer_m2) + bytes(new_area_transfer_m2) + bytes(area_low_m2) +
         bytes(area_high_m2) + bytes(particle_field_V_per_m) + bytes(wall_field_V_per_m) +
         bytes(own_patch_field_V_per_m_C) + bytes(layer_field_V_per_m_per_C_per_kg) +
         bytes(commit_layer_charge_C_per_kg) + bytes(sample_layer) + bytes(sample_vibration_time_s) + bytes(sample_commits) +
         bytes(sample_first_touching) + bytes(touching);
}

std::string ChargeRecord::Validate() const {
  const std::size_t n = mass_kg.size(), e = particle.size(), c = commit_vibration_time_s.size();
  if (radius_m.size() != n) return "radius_m has " + std::to_string(radius_m.size()) + " entries, mass_kg " + std::to_string(n);
  for (const auto size : {partner.size(), flags.size(), transfer_m2.size(), new_area_transfer_m2.size(), area_low_m2.size(),
                          area_high_m2.size(), particle_field_V_per_m.size(), wall_field_V_per_m.size(),
                          own_patch_field_V_per_m_C.size()})
    if (size != e) return "the event arrays differ in length";
  if (layer_field_V_per_m_per_C_per_kg.size() != e * kLayers) return "the layer fields do not match the events";
  if (commit_layer_charge_C_per_kg.size() != c * kLayers) return "the layer charges do not match the commits";
  if (commit_particle_charge_C.size() != c || commit_wall_charge_C.size() != c ||
      commit_first_event.size() != (c == 0 ? 0 : c + 1))
    return "the commit arrays differ in length";
  for (std::size_t k = 0; k + 1 < commit_first_event.size(); ++k)
    if (commit_first_event[k] > commit_first_event[k + 1]) return "commit offsets decrease";
  if (!commit_first_event.empty() && commit_first_event.back() != e) return "commit offsets do not end at the events";
  for (std::size_t k = 0; k < e; ++k) {
    if (particle[k] >= n) return "event " + std::to_string(k) + " names particle " + std::to_string(particle[k]);
    if ((flags[k] & kWall) ? partner[k] >= patch_wall.size() : partner[k] >= n)
      return "event " + std::to_string(k) + " names partner " + std::to_string(partner[k]);
  }
  for (const auto w : patch_wall)
    if (w > 2) return "a patch names wall " + std::to_string(w);
  const std::size_t s = sample_vibration_time_s.size();
  if (sample_commits.size() != s || sample_first_touching.size() != (s == 0 ? 0 : s + 1))
    return "the sample arrays differ in length";
  for (std::size_t k = 0; k < s; ++k) {
    if (sample_commits[k] > c) return "sample " + std::to_string(k) + " follows more commits than recorded";
    if (sample_first_touching[k] > sample_first_touching[k + 1]) return "touching offsets decrease";
  }
  if (s > 0 && sample_first_touching.back() != touching.size()) return "touching offsets do not end at the list";
  if (sample_layer.size() != s * n) return "the sample layers do not match the samples";
  for (const auto layer : sample_layer)
    if (layer >= kLayers) return "a sphere is in layer " + std::to_string(layer);
  for (const auto id : touching)
    if (id >= n) return "a touching sphere is " + std::to_string(id);
  return {};
}

}  // namespace tribo::dem
