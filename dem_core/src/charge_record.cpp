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
         bytes(commit_group_charge_C_per_kg) + bytes(near_particle_field_V_per_m) + bytes(event_first_near) +
         bytes(near_source) + bytes(near_field_V_per_m_per_C) + bytes(far_group_field_V_per_m_per_C_per_kg) +
         bytes(patch_zone) + bytes(commit_wall_zone_charge_C) + bytes(wall_zone_field_V_per_m_per_C) +
         bytes(apply_after_commit) + bytes(sample_group) +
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
  if (commit_group_charge_C_per_kg.size() != c * kGroups) return "the group charges do not match the commits";
  if (patch_zone.size() != patch_wall.size()) return "the patch zones do not match the patches";
  for (const auto zone : patch_zone)
    if (zone >= kWallZones) return "a patch is in wall zone " + std::to_string(zone);
  if (commit_wall_zone_charge_C.size() != c * kWallZones) return "the wall zone charges do not match the commits";
  if (wall_zone_field_V_per_m_per_C.size() != e * kWallZones) return "the wall zone fields do not match the events";
  if (near_particle_field_V_per_m.size() != e || apply_after_commit.size() != e ||
      far_group_field_V_per_m_per_C_per_kg.size() != e * kGroups)
    return "the near-field arrays do not match the events";
  if (event_first_near.size() != e + 1 || event_first_near.front() != 0 || event_first_near.back() != near_source.size())
    return "the near offsets do not span the near spheres";
  for (std::size_t k = 0; k < e; ++k)
    if (event_first_near[k] > event_first_near[k + 1]) return "near offsets decrease";
  if (near_field_V_per_m_per_C.size() != near_source.size()) return "the near fields do not match the near spheres";
  for (const auto id : near_source)
    if (id >= n) return "a near sphere is " + std::to_string(id);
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
    if (k > 0 && sample_commits[k] < sample_commits[k - 1])
      return "sample " + std::to_string(k) + " follows fewer commits than the one before";
    if (sample_first_touching[k] > sample_first_touching[k + 1]) return "touching offsets decrease";
  }
  if (s > 0 && sample_first_touching.back() != touching.size()) return "touching offsets do not end at the list";
  // An event applied after an earlier commit is one of pairs summed over
  // the commits since the sum commit (or the sample) before: it is in a sum
  // commit, whose events all name such commits, in ascending order. Every
  // other commit's events are applied after it.
  std::uint64_t window = 0;  // the first commit the next sum commit may name
  std::size_t next_sample = 0;
  for (std::size_t k = 0; k < c; ++k) {
    while (next_sample < s && sample_commits[next_sample] <= k) window = std::max<std::uint64_t>(window, sample_commits[next_sample++]);
    const std::uint64_t begin = commit_first_event[k], end = commit_first_event[k + 1];
    if (begin < end && apply_after_commit[begin] != k) {  // a sum commit
      for (std::uint64_t v = begin; v < end; ++v)
        if (apply_after_commit[v] >= k || apply_after_commit[v] < window ||
            (v > begin && apply_after_commit[v] < apply_after_commit[v - 1]))
          return "event " + std::to_string(v) + " is applied after a commit of another window or out of order";
      window = k + 1;
    } else {
      for (std::uint64_t v = begin; v < end; ++v)
        if (apply_after_commit[v] != k) return "event " + std::to_string(v) + " is applied after another commit";
    }
  }
  if (sample_layer.size() != s * n) return "the sample layers do not match the samples";
  for (const auto layer : sample_layer)
    if (layer >= kLayers) return "a sphere is in layer " + std::to_string(layer);
  if (sample_group.size() != s * n) return "the sample groups do not match the samples";
  for (const auto group : sample_group)
    if (group >= kGroups) return "a sphere is in group " + std::to_string(group);
  for (const auto id : touching)
    if (id >= n) return "a touching sphere is " + std::to_string(id);
  return {};
}

}  // namespace tribo::dem
