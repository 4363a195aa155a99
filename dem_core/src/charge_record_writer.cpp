// The charge record's writer: the run's constants, each commit's totals and
// transfers with the fields they met, the pair sums and the samples.
#include "tribo/dem/charge_record_writer.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <omp.h>
#include <tuple>

#include "tribo/dem/neighbor_list.hpp"

namespace tribo::dem {

ChargeRecordWriter::ChargeRecordWriter(ChargeRecord& record, const Bed& bed, const Run& run,
                                       std::span<const double> wall_contact_area_m2)
    : record_(&record),
      particle_field_(run.charging.particle_field),
      wall_charge_field_(run.charging.wall_charge_field),
      direct_contact_field_(run.charging.direct_contact_field),
      acceleration_(run.charging.acceleration),
      wall_area_correction_(run.wall_area_correction),
      container_radius_m_(run.container.radius_m),
      threads_(std::max(1, run.threads)) {
  thread_.resize(static_cast<std::size_t>(threads_));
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
  prepared_.clear();
  next_prepared_ = 0;
  if (particle_field_) {
    const std::size_t n = p.size();
    for (auto* v : {&x_, &y_, &z_, &mass_}) v->resize(n);
    for (ThreadScratch& t : thread_) {
      t.per_charge.resize(n);
      t.distance2.resize(n);
    }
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
  if (next_prepared_ < prepared_.size()) {
    AppendEventFields(bed, prepared_[next_prepared_++]);
    return;
  }
  // Not prepared: this event alone, on thread 0's scratch (its near spheres
  // dropped again once appended).
  ThreadScratch& scratch = thread_.front();
  const std::size_t kept = scratch.near.size();
  PreparedEvent e;
  PrepareOne(bed, EventPlace{t.contact, t.outward, t.i, kNoSource, t.patch}, 0, e);
  AppendEventFields(bed, e);
  scratch.near.resize(kept);
}

void ChargeRecordWriter::PrepareWallEvents(const Bed& bed, std::span<const EventPlace> events) { Prepare(bed, events); }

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

void ChargeRecordWriter::Prepare(const Bed& bed, std::span<const EventPlace> events) {
  prepared_.resize(events.size());
  next_prepared_ = 0;
  for (ThreadScratch& t : thread_) t.near.clear();
  const auto count = static_cast<std::uint32_t>(events.size());
  auto body = [&](int t, int num) {
    const auto [first, last] = RowBlock(count, t, num);
    for (std::uint32_t m = first; m < last; ++m) PrepareOne(bed, events[m], t, prepared_[m]);
  };
  // Each event costs a pass over the spheres: threads pay off beyond a few.
  const std::size_t work = events.size() * (particle_field_ ? bed.particles.size() : 1);
  if (threads_ > 1 && work > 20000) {
#pragma omp parallel num_threads(threads_)
    body(omp_get_thread_num(), omp_get_num_threads());
  } else {
    body(0, 1);
  }
}

void ChargeRecordWriter::PrepareOne(const Bed& bed, const EventPlace& e, int thread, PreparedEvent& out) {
  const double coulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  const ChargeRecord& r = *record_;
  const double near2 = r.near_radius_m * r.near_radius_m;
  double layer_field[ChargeRecord::kLayers] = {}, group_field[ChargeRecord::kGroups] = {};
  ThreadScratch& scratch = thread_[static_cast<std::size_t>(thread)];
  out.thread = thread;
  out.near_begin = static_cast<std::uint32_t>(scratch.near.size());
  // Without the particle field no charge on a sphere acts on a contact, an
  // initial charge's neither: the fields are zero and no sphere is near.
  const std::size_t sources = particle_field_ ? bed.particles.size() : 0;
  if (sources > 0) {
    FieldsAlong(sources, x_.data(), y_.data(), z_.data(), e.contact.x(), e.contact.y(), e.contact.z(), e.outward.x(),
                e.outward.y(), e.outward.z(), coulomb, scratch.per_charge.data(), scratch.distance2.data());
    for (const std::size_t own : {e.i, e.j})
      if (own < sources) scratch.distance2[own] = 0.0;  // the event's own spheres: left out below
  }
  for (std::size_t s = 0; s < sources; ++s) {
    const double d2 = scratch.distance2[s];
    if (!(d2 > 0.0)) continue;
    const double per_charge = scratch.per_charge[s], weighted = mass_[s] * per_charge;
    layer_field[layer_now_[s]] += weighted;
    if (d2 < near2)
      scratch.near.push_back({static_cast<std::uint32_t>(s), static_cast<float>(per_charge)});
    else
      group_field[group_now_[s]] += weighted;
  }
  out.near_end = static_cast<std::uint32_t>(scratch.near.size());
  for (int k = 0; k < ChargeRecord::kLayers; ++k) out.layer[k] = static_cast<float>(layer_field[k]);
  for (int k = 0; k < ChargeRecord::kGroups; ++k) out.group[k] = static_cast<float>(group_field[k]);
  // Each wall zone's field per coulomb spread evenly over it (WallZones).
  WallZones::ZoneFields zone_field{};
  if (wall_charge_field_) zone_field = wall_zones_->FieldsPerCharge(e.contact, e.outward, e.own_patch);
  for (int k = 0; k < ChargeRecord::kWallZones; ++k) out.zone[k] = static_cast<float>(zone_field[static_cast<std::size_t>(k)]);
}

void ChargeRecordWriter::AppendEventFields(const Bed& bed, const PreparedEvent& e) {
  ChargeRecord& r = *record_;
  const ParticleArrays& p = bed.particles;
  const auto& near_spheres = thread_[static_cast<std::size_t>(e.thread)].near;
  double near = 0.0;
  for (std::uint32_t k = e.near_begin; k < e.near_end; ++k) {
    const NearSphere& n = near_spheres[k];
    r.near_source.push_back(p.id[n.index]);
    r.near_field_V_per_m_per_C.push_back(n.field_V_per_m_per_C);
    near += static_cast<double>(n.field_V_per_m_per_C) * p.charge_C[n.index];
  }
  r.layer_field_V_per_m_per_C_per_kg.insert(r.layer_field_V_per_m_per_C_per_kg.end(), std::begin(e.layer), std::end(e.layer));
  r.far_group_field_V_per_m_per_C_per_kg.insert(r.far_group_field_V_per_m_per_C_per_kg.end(), std::begin(e.group),
                                                std::end(e.group));
  r.near_particle_field_V_per_m.push_back(near);
  r.event_first_near.push_back(r.near_source.size());
  r.wall_zone_field_V_per_m_per_C.insert(r.wall_zone_field_V_per_m_per_C.end(), std::begin(e.zone), std::end(e.zone));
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
    // Where each pair is now; their fields on the run's threads.
    std::vector<EventPlace> places;
    places.reserve(pairs.size());
    for (const auto& [target, key, pair] : pairs) {
      const auto a = static_cast<std::uint32_t>(key >> 32), b = static_cast<std::uint32_t>(key & 0xffffffffu);
      const std::uint32_t ia = index_of[a], ib = index_of[b];
      const Vec3 d = p.position_m[ib] - p.position_m[ia];
      const double dist = d.norm();
      const Vec3 outward = dist > 0.0 ? Vec3(d / dist) : Vec3::UnitZ();
      places.push_back({p.position_m[ia] + p.radius_m[ia] * outward, outward, ia, ib, SIZE_MAX});
    }
    Prepare(bed, places);
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      const auto& [target, key, pair] = pairs[k];
      const auto a = static_cast<std::uint32_t>(key >> 32), b = static_cast<std::uint32_t>(key & 0xffffffffu);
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
      AppendEventFields(bed, prepared_[k]);
    }
    prepared_.clear();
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
