// The charge record's writer: the run's constants, each commit's totals and
// transfers with the fields they met, the pair sums and the samples.
#include "tribo/dem/charge_record_writer.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>

namespace tribo::dem {

ChargeRecordWriter::ChargeRecordWriter(ChargeRecord& record, const Bed& bed, const Run& run,
                                       std::span<const double> wall_contact_area_m2)
    : record_(&record),
      particle_field_(run.charging.particle_field),
      wall_charge_field_(run.charging.wall_charge_field),
      direct_contact_field_(run.charging.direct_contact_field),
      acceleration_(run.charging.acceleration),
      wall_area_correction_(run.wall_area_correction),
      container_radius_m_(run.container.radius_m) {
  const ParticleArrays& p = bed.particles;
  const std::size_t n = p.size();
  const ChargingOptions& ch = run.charging;
  ChargeRecord& r = record;
  pairs_first_commit_ = r.commits();
  r.mass_kg.assign(n, 0.0);
  r.radius_m.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    r.mass_kg[p.id[i]] = p.mass_kg[i];
    r.radius_m[p.id[i]] = p.radius_m[i];
  }
  r.patch_wall.clear();
  for (const WallPatch& patch : bed.wall_charge.patches()) r.patch_wall.push_back(static_cast<std::uint8_t>(patch.wall));
  r.acceleration = ch.acceleration;
  r.image_factor = ch.ImageFactor();
  r.work_function_difference_eV = ch.work_function_difference_eV;
  r.contact_field_V_per_m = ch.ContactField_V_per_m();
  r.gravity_m_per_s2 = run.gravity_m_per_s2;
  r.wall_area_correction = run.wall_area_correction;
  r.grounded_wall = ch.grounded_wall;
  const double radius = p.MaxRadius_m();
  r.layer_height_m = 4.0 * radius;
  // The breakdown replay's near spheres and groups (ChargeRecord).
  r.near_radius_m = ChargeRecord::kNearRadii * radius;
  for (int k = 0; k < ChargeRecord::kRings - 1; ++k) r.ring_edge_m[k] = ChargeRecord::kRingEdgeRadii[k] * radius;
  if (r.event_first_near.empty()) r.event_first_near.push_back(r.near_source.size());
  wall_zones_ = std::make_unique<WallZones>(bed.wall_charge, run.container, r.layer_height_m);
  r.patch_zone = wall_zones_->zone_of();
  group_of_.assign(n, 0);
  r.initial_charge_C = run.initial_charge_C;
  layer_of_.assign(n, 0);
  max_area_m2_.assign(wall_contact_area_m2.begin(), wall_contact_area_m2.end());
  pending_new_area_m2_.assign(kNumWalls * n, 0.0);
  low_area_m2_.assign(kNumWalls * n, 0.0);
  high_area_m2_.assign(kNumWalls * n, 0.0);
}

void ChargeRecordWriter::CommitStart(const Bed& bed) {
  ChargeRecord& r = *record_;
  const ParticleArrays& p = bed.particles;
  if (r.commit_first_event.empty()) r.commit_first_event.push_back(r.events());
  r.commit_vibration_time_s.push_back(bed.vibration_time_s);
  double total = 0.0;
  for (const double q : p.charge_C) total += q;
  r.commit_particle_charge_C.push_back(total);
  r.commit_wall_charge_C.push_back(bed.wall_charge.TotalCharge_C());
  // Charge per kg of each layer and of each group (the spheres where the last sample saw them).
  auto per_kg = [&](const std::vector<std::uint8_t>& zone_of, int zones, std::vector<double>& out) {
    double charge[ChargeRecord::kGroups] = {}, mass[ChargeRecord::kGroups] = {};
    for (std::size_t k = 0; k < p.size(); ++k) {
      const std::uint8_t zone = zone_of[p.id[k]];
      charge[zone] += p.charge_C[k];
      mass[zone] += p.mass_kg[k];
    }
    for (int c = 0; c < zones; ++c) out.push_back(mass[c] > 0.0 ? charge[c] / mass[c] : 0.0);
  };
  static_assert(ChargeRecord::kLayers <= ChargeRecord::kGroups,
                "the layers' sums use the groups' arrays, so there must be no more layers than groups");
  per_kg(layer_of_, ChargeRecord::kLayers, r.commit_layer_charge_C_per_kg);
  per_kg(group_of_, ChargeRecord::kGroups, r.commit_group_charge_C_per_kg);
  // The spheres' places for this commit's event fields.
  if (particle_field_) {
    const std::size_t n = p.size();
    for (auto* v : {&x_, &y_, &z_, &mass_, &per_charge_, &distance2_}) v->resize(n);
    layer_now_.resize(n);
    group_now_.resize(n);
    const double inverse_height = 1.0 / r.layer_height_m;
    for (std::size_t s = 0; s < n; ++s) {
      const Vec3& x = p.position_m[s];
      x_[s] = x.x();
      y_[s] = x.y();
      z_[s] = x.z();
      mass_[s] = p.mass_kg[s];
      layer_now_[s] = static_cast<std::uint8_t>(std::clamp(static_cast<int>(x.z() * inverse_height), 0, ChargeRecord::kLayers - 1));
      group_now_[s] = group_of_[p.id[s]];
    }
  }
  double zone_charge[ChargeRecord::kWallZones] = {};
  const auto patch_charge = bed.wall_charge.charge_C();
  for (std::size_t k = 0; k < patch_charge.size(); ++k) zone_charge[r.patch_zone[k]] += patch_charge[k];
  r.commit_wall_zone_charge_C.insert(r.commit_wall_zone_charge_C.end(), std::begin(zone_charge), std::end(zone_charge));
}

double ChargeRecordWriter::WallFieldAlong(const Bed& bed, std::size_t i, const Vec3& contact,
                                          const Vec3& outward) const {
  if (!wall_charge_field_) return 0.0;
  return direct_contact_field_ ? bed.wall_charge.Field_V_per_m(contact).dot(outward)
                               : bed.contact_field->WallFieldAlong_V_per_m(bed.wall_charge, i, contact, outward);
}

void ChargeRecordWriter::Wall(const Bed& bed, const WallTransfer& t) {
  ChargeRecord& r = *record_;
  const double wall_n = WallFieldAlong(bed, t.i, t.contact, t.outward);
  const double own =
      wall_charge_field_ ? bed.wall_charge.PatchFieldAlongPerCharge_V_per_m_C(t.patch, t.contact, t.outward) : 0.0;
  r.particle.push_back(bed.particles.id[t.i]);
  r.partner.push_back(static_cast<std::uint32_t>(t.patch));
  r.flags.push_back(ChargeRecord::kWall | (t.new_impact ? ChargeRecord::kNewImpact : 0));
  r.transfer_m2.push_back(t.transfer_m2);
  r.new_area_transfer_m2.push_back(wall_area_correction_ * acceleration_ * pending_new_area_m2_[t.slot]);
  pending_new_area_m2_[t.slot] = 0.0;
  r.area_low_m2.push_back(low_area_m2_[t.slot]);
  r.area_high_m2.push_back(high_area_m2_[t.slot]);
  r.particle_field_V_per_m.push_back(t.external_n_V_per_m - wall_n);
  r.wall_field_V_per_m.push_back(wall_n - own * bed.wall_charge.charge_C()[t.patch]);
  r.own_patch_field_V_per_m_C.push_back(own);
  r.apply_after_commit.push_back(static_cast<std::uint32_t>(r.commits() - 1));
  EventFields(bed, t.contact, t.outward, t.i, kNoSource, t.patch);
}

void ChargeRecordWriter::Pair(const Bed& bed, const PairTransfer& t) {
  // Pair events are summed per pair over kPairSumCommits commits or until
  // the next sample (FlushPairs writes them): resting contacts commit at
  // every interval, and their field-driven exchange is second order in q/m.
  const double wall_n = WallFieldAlong(bed, t.i, t.contact, t.outward);
  const auto& id = bed.particles.id;
  const bool forward = id[t.i] < id[t.j];
  const std::uint64_t key =
      forward ? (std::uint64_t{id[t.i]} << 32 | id[t.j]) : (std::uint64_t{id[t.j]} << 32 | id[t.i]);
  SummedPair& pair = pairs_[key];
  const double sign = forward ? 1.0 : -1.0;  // the fields along the normal outward from the lower id
  const double transfer = t.transfer_m2;
  pair.transfer_m2 += transfer;
  pair.particle_field_m2_V_per_m += sign * transfer * (t.external_n_V_per_m - wall_n);
  pair.wall_field_m2_V_per_m += sign * transfer * wall_n;
  pair.commit_m2 += transfer * static_cast<double>(record_->commits() - 1);
}

void ChargeRecordWriter::CommitEnd(const Bed& bed) {
  record_->commit_first_event.push_back(record_->events());
  if (record_->commits() - pairs_first_commit_ >= ChargeRecord::kPairSumCommits) FlushPairs(bed);
}

std::uint8_t ChargeRecordWriter::GroupOf(const Vec3& x) const {
  const ChargeRecord& r = *record_;
  const int band = std::clamp(static_cast<int>(x.z() / r.layer_height_m), 0, ChargeRecord::kHeightBands - 1);
  const double from_side = container_radius_m_ - std::hypot(x.x(), x.y());
  int ring = 0;
  while (ring < ChargeRecord::kRings - 1 && from_side > r.ring_edge_m[ring]) ++ring;
  return static_cast<std::uint8_t>(band + ChargeRecord::kHeightBands * ring);
}

namespace {

// Every sphere's field per coulomb along `outward` at the contact (cx, cy,
// cz), and its squared distance: the costly part of an event's
// fields, elementwise (so the same values at any lane width but for the
// multiply-adds the wider clones fuse), compiled for AVX-512 and AVX2 too
// as the field solver's list sums are. (GCC only: clang does not
// multiversion functions this way.)
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define TRIBO_EVENT_FIELD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define TRIBO_EVENT_FIELD_CLONES
#endif
TRIBO_EVENT_FIELD_CLONES void FieldsAlong(std::size_t n, const double* __restrict x, const double* __restrict y,
                                          const double* __restrict z, double cx, double cy, double cz, double nx,
                                          double ny, double nz, double coulomb, double* __restrict per_charge,
                                          double* __restrict distance2) {
#pragma omp simd
  for (std::size_t s = 0; s < n; ++s) {
    const double dx = cx - x[s], dy = cy - y[s], dz = cz - z[s];
    const double d2 = dx * dx + dy * dy + dz * dz;
    distance2[s] = d2;
    per_charge[s] = coulomb * (dx * nx + dy * ny + dz * nz) / (d2 * std::sqrt(d2));
  }
}

}  // namespace

void ChargeRecordWriter::EventFields(const Bed& bed, const Vec3& contact, const Vec3& outward, std::size_t i,
                                     std::size_t j, std::size_t own_patch) {
  const double coulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  ChargeRecord& r = *record_;
  const double near2 = r.near_radius_m * r.near_radius_m;
  double layer_field[ChargeRecord::kLayers] = {}, group_field[ChargeRecord::kGroups] = {}, near = 0.0;
  const ParticleArrays& p = bed.particles;
  // Without the particle field no charge on a sphere acts on a contact, an
  // initial charge's neither: the fields are zero and no sphere is near.
  const std::size_t sources = particle_field_ ? p.size() : 0;
  if (sources > 0) {
    FieldsAlong(sources, x_.data(), y_.data(), z_.data(), contact.x(), contact.y(), contact.z(), outward.x(),
                outward.y(), outward.z(), coulomb, per_charge_.data(), distance2_.data());
    for (const std::size_t own : {i, j})
      if (own < sources) distance2_[own] = 0.0;  // the event's own spheres: left out below
  }
  for (std::size_t s = 0; s < sources; ++s) {
    const double d2 = distance2_[s];
    if (!(d2 > 0.0)) continue;
    const double per_charge = per_charge_[s], weighted = mass_[s] * per_charge;
    layer_field[layer_now_[s]] += weighted;
    if (d2 < near2) {
      const auto stored = static_cast<float>(per_charge);
      r.near_source.push_back(p.id[s]);
      r.near_field_V_per_m_per_C.push_back(stored);
      near += static_cast<double>(stored) * p.charge_C[s];
    } else {
      group_field[group_now_[s]] += weighted;
    }
  }
  for (const double f : layer_field) r.layer_field_V_per_m_per_C_per_kg.push_back(static_cast<float>(f));
  for (const double f : group_field) r.far_group_field_V_per_m_per_C_per_kg.push_back(static_cast<float>(f));
  r.near_particle_field_V_per_m.push_back(near);
  r.event_first_near.push_back(r.near_source.size());
  // Each wall zone's field per coulomb spread evenly over it (WallZones).
  WallZones::ZoneFields zone_field{};
  if (wall_charge_field_) zone_field = wall_zones_->FieldsPerCharge(contact, outward, own_patch);
  for (const double f : zone_field) r.wall_zone_field_V_per_m_per_C.push_back(static_cast<float>(f));
}

void ChargeRecordWriter::FlushPairs(const Bed& bed) {
  ChargeRecord& r = *record_;
  const ParticleArrays& p = bed.particles;
  if (!pairs_.empty()) {
    // The pairs summed since the last flush, as one commit at this time,
    // each with its transfer-weighted fields, the layer fields and near
    // spheres at its present contact point, and the commit of its
    // transfer-weighted mean to be applied after (in that order, then by ids).
    const auto first_commit = static_cast<double>(pairs_first_commit_);
    const auto last_commit = static_cast<double>(r.commits() - 1);
    CommitStart(bed);
    std::vector<std::uint32_t> index_of(p.size());
    for (std::uint32_t k = 0; k < p.size(); ++k) index_of[p.id[k]] = k;
    std::vector<std::tuple<std::uint32_t, std::uint64_t, SummedPair>> pairs;
    pairs.reserve(pairs_.size());
    for (const auto& [key, pair] : pairs_) {
      const double mean = std::clamp(pair.commit_m2 / pair.transfer_m2, first_commit, last_commit);
      pairs.emplace_back(static_cast<std::uint32_t>(std::lround(mean)), key, pair);
    }
    std::sort(pairs.begin(), pairs.end(), [](const auto& a, const auto& b) {
      return std::get<0>(a) != std::get<0>(b) ? std::get<0>(a) < std::get<0>(b) : std::get<1>(a) < std::get<1>(b);
    });
    for (const auto& [target, key, pair] : pairs) {
      const auto a = static_cast<std::uint32_t>(key >> 32), b = static_cast<std::uint32_t>(key & 0xffffffffu);
      const std::uint32_t ia = index_of[a], ib = index_of[b];
      const Vec3 d = p.position_m[ib] - p.position_m[ia];
      const double dist = d.norm();
      const Vec3 outward = dist > 0.0 ? Vec3(d / dist) : Vec3::UnitZ();
      const Vec3 contact = p.position_m[ia] + p.radius_m[ia] * outward;
      r.particle.push_back(a);
      r.partner.push_back(b);
      r.flags.push_back(0);
      r.transfer_m2.push_back(pair.transfer_m2);
      r.new_area_transfer_m2.push_back(0.0);
      r.area_low_m2.push_back(0.0);
      r.area_high_m2.push_back(0.0);
      r.particle_field_V_per_m.push_back(pair.particle_field_m2_V_per_m / pair.transfer_m2);
      r.wall_field_V_per_m.push_back(pair.wall_field_m2_V_per_m / pair.transfer_m2);
      r.own_patch_field_V_per_m_C.push_back(0.0);
      r.apply_after_commit.push_back(target);
      EventFields(bed, contact, outward, ia, ib, SIZE_MAX);
    }
    r.commit_first_event.push_back(r.events());
    pairs_.clear();
  }
  pairs_first_commit_ = r.commits();
}

void ChargeRecordWriter::Sample(const Bed& bed, std::span<const std::uint8_t> wall_contact_mask) {
  ChargeRecord& r = *record_;
  const ParticleArrays& p = bed.particles;
  FlushPairs(bed);
  if (r.sample_first_touching.empty()) r.sample_first_touching.push_back(0);
  r.sample_vibration_time_s.push_back(bed.vibration_time_s);
  r.sample_commits.push_back(r.commits());
  for (std::size_t i = 0; i < p.size(); ++i)
    if (wall_contact_mask[i] != 0) r.touching.push_back(p.id[i]);
  r.sample_first_touching.push_back(r.touching.size());
  // The layers for the commits until the next sample.
  for (std::size_t k = 0; k < p.size(); ++k)
    layer_of_[p.id[k]] = static_cast<std::uint8_t>(
        std::clamp(static_cast<int>(p.position_m[k].z() / r.layer_height_m), 0, ChargeRecord::kLayers - 1));
  r.sample_layer.insert(r.sample_layer.end(), layer_of_.begin(), layer_of_.end());
  for (std::size_t k = 0; k < p.size(); ++k) group_of_[p.id[k]] = GroupOf(p.position_m[k]);
  r.sample_group.insert(r.sample_group.end(), group_of_.begin(), group_of_.end());
}

}  // namespace tribo::dem
