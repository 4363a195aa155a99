// Writes the charge record of a mechanics-only DEM run (charge_record.hpp):
// every charge transfer of the commits, the commits' totals, the samples.
//
// The Simulation owns one while it records (Simulation::SetChargeRecord) and
// calls it from its contact loops (the wall contacts' area history) and from
// its charge commit (ChargeCommit: each transfer with the fields it met).
// What the writer reads of the bed it is handed per call (Bed), so it holds
// no reference into the Simulation.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <unordered_map>
#include <vector>

#include "tribo/dem/charge_record.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/container.hpp"
#include "tribo/dem/contact_field.hpp"
#include "tribo/dem/particles.hpp"
#include "tribo/dem/types.hpp"
#include "tribo/dem/wall_charge.hpp"
#include "tribo/dem/wall_zones.hpp"

namespace tribo::dem {

class ChargeRecordWriter {
 public:
  // What the writer reads of the bed, borrowed for one call.
  struct Bed {
    const ParticleArrays& particles;
    const WallChargeMesh& wall_charge;
    const ContactField* contact_field;  // the Simulation's (nullptr when it has none)
    double vibration_time_s;            // now
  };
  // The constants of the run the record keeps.
  struct Run {
    const ChargingOptions& charging;
    const CylinderContainer& container;
    double gravity_m_per_s2;
    double wall_area_correction;  // c_A of the particle-wall pair
    double initial_charge_C;      // the ledger's so far
    int threads = 1;              // the run's, for the events' fields (PrepareEvents)
  };
  // Where an event of a commit is and what its fields leave out: spheres i
  // and j (kNoSource for a wall event's partner) and wall patch own_patch
  // (SIZE_MAX for a pair's).
  struct EventPlace {
    Vec3 contact = Vec3::Zero(), outward = Vec3::Zero();
    std::size_t i = 0, j = 0, own_patch = 0;
  };
  // A wall contact's transfer at a commit: particle index i, its contact
  // slot (kNumWalls i + w) and patch, where and along which normal (outward
  // from i), c_A alpha dA, and the external field along the normal.
  struct WallTransfer {
    std::size_t i = 0, slot = 0, patch = 0;
    Vec3 contact = Vec3::Zero(), outward = Vec3::Zero();
    double transfer_m2 = 0.0;
    double external_n_V_per_m = 0.0;
    bool new_impact = false;  // the contact's first commit
  };
  // A pair contact's transfer at a commit (particle indices i, j; the normal outward from i).
  struct PairTransfer {
    std::size_t i = 0, j = 0;
    Vec3 contact = Vec3::Zero(), outward = Vec3::Zero();
    double transfer_m2 = 0.0;
    double external_n_V_per_m = 0.0;
  };

  // Starts `record` (not owned; it must outlive the writer): the spheres'
  // masses and radii, the run's constants, the wall zones. The wall
  // contacts' areas now (by slot) start their largest areas.
  ChargeRecordWriter(ChargeRecord& record, const Bed& bed, const Run& run,
                     std::span<const double> wall_contact_area_m2);

  // The wall contact in `slot` has grown from `previous_area_m2` to `area_m2`
  // by a loading increment `increment_m2` (0 when not loading);
  // `pending_area_m2` is the slot's area pending before this increment.
  // Called from the contact loop for every touching wall contact.
  void WallGrowth(std::size_t slot, double previous_area_m2, double area_m2, double increment_m2, bool vibrating,
                  double pending_area_m2) {
    double& largest = max_area_m2_[slot];
    const bool beyond = area_m2 > largest;
    if (beyond && vibrating) pending_new_area_m2_[slot] += area_m2 - largest;
    if (beyond) largest = area_m2;
    if (increment_m2 > 0.0 && vibrating) {
      if (pending_area_m2 == 0.0) {
        low_area_m2_[slot] = previous_area_m2;
        high_area_m2_[slot] = area_m2;
      } else {
        high_area_m2_[slot] = std::max(high_area_m2_[slot], area_m2);
      }
    }
  }
  // The wall contact in `slot` has ended.
  void WallContactEnded(std::size_t slot) { max_area_m2_[slot] = 0.0; }
  // The spheres were renumbered (new k is old old_index[k]): each wall
  // contact keeps its largest area and its pending interval.
  void Renumber(std::span<const std::uint32_t> old_index) {
    for (auto* slots : {&max_area_m2_, &pending_new_area_m2_, &low_area_m2_, &high_area_m2_})
      PermuteWallSlots(*slots, old_index);
  }

  // A commit's time and the particles' and wall's totals at its start.
  void CommitStart(const Bed& bed);
  // The charge-independent part of the fields of the commit's wall events,
  // in the order Wall will take them (layers, groups, wall zones and the
  // near spheres; those depend on the positions only, which a commit does
  // not move), computed on the run's threads. Called after CommitStart.
  void PrepareWallEvents(const Bed& bed, std::span<const EventPlace> events);
  // One wall transfer of the commit, before it changes any charge (its
  // fields prepared by PrepareWallEvents, else computed here).
  void Wall(const Bed& bed, const WallTransfer& t);
  // One pair transfer of the commit, before it changes any charge: summed
  // per pair until the next flush.
  void Pair(const Bed& bed, const PairTransfer& t);
  // The commit's end; flushes the summed pairs every kPairSumCommits commits.
  void CommitEnd(const Bed& bed);
  // Appends a sample: the vibration time, the commits so far and the
  // spheres touching a wall (wall_contact_mask by particle index).
  void Sample(const Bed& bed, std::span<const std::uint8_t> wall_contact_mask);
  // The initial charge given since the start (the ledger's).
  void SetInitialCharge(double initial_charge_C) { record_->initial_charge_C = initial_charge_C; }

 private:
  struct SummedPair {  // a pair's transfers since the last flush
    double transfer_m2 = 0.0, particle_field_m2_V_per_m = 0.0, wall_field_m2_V_per_m = 0.0;
    double commit_m2 = 0.0;  // sum of transfer x commit index
  };
  // The wall charge's field along `outward` at `contact` (0 without the wall charge field).
  double WallFieldAlong(const Bed& bed, std::size_t i, const Vec3& contact, const Vec3& outward) const;
  // The pairs summed since the last flush, as one commit of the record
  // (ChargeRecord::kPairSumCommits).
  void FlushPairs(const Bed& bed);
  // An event's fields that do not depend on the charges: the layer fields
  // and far group fields per coulomb per kg, the wall zones' per coulomb,
  // and its near spheres (their indices and fields per coulomb, in
  // `near_of_thread_[thread]` from near_begin).
  struct PreparedEvent {
    float layer[ChargeRecord::kLayers];
    float group[ChargeRecord::kGroups];
    float zone[ChargeRecord::kWallZones];
    int thread = 0;
    std::uint32_t near_begin = 0, near_end = 0;
  };
  struct NearSphere {
    std::uint32_t index;
    float field_V_per_m_per_C;
  };
  // Prepares `events` into prepared_ (on the run's threads when the work is large).
  void Prepare(const Bed& bed, std::span<const EventPlace> events);
  // One event's fields, on thread `thread`'s scratch.
  void PrepareOne(const Bed& bed, const EventPlace& e, int thread, PreparedEvent& out);
  // Appends a prepared event's fields to the record, the near spheres'
  // field summed with their charges now.
  void AppendEventFields(const Bed& bed, const PreparedEvent& e);
  // The record's group (ChargeRecord::kGroups) of a sphere at x.
  std::uint8_t GroupOf(const Vec3& x) const;

  ChargeRecord* record_;  // not owned
  // The run's settings the record's fields depend on.
  bool particle_field_, wall_charge_field_, direct_contact_field_;
  double acceleration_, wall_area_correction_, container_radius_m_;
  std::unordered_map<std::uint64_t, SummedPair> pairs_;
  std::uint64_t pairs_first_commit_ = 0;  // the first commit they were summed over
  std::vector<std::uint8_t> layer_of_, group_of_;  // by id, as of the last sample
  // The spheres as the commit started (they do not move during a commit),
  // by index, for the event fields: coordinates, masses, layers and groups.
  std::vector<double> x_, y_, z_, mass_;
  std::vector<std::uint8_t> layer_now_, group_now_;
  // Per thread: the scratch per sphere (the field per coulomb along the
  // normal, the squared distance, 0 for the event's own spheres) and the
  // near spheres of the events it prepared.
  struct ThreadScratch {
    std::vector<double> per_charge, distance2;
    std::vector<NearSphere> near;
  };
  std::vector<ThreadScratch> thread_;
  int threads_ = 1;
  std::vector<PreparedEvent> prepared_;  // the commit's wall events, in order
  std::size_t next_prepared_ = 0;
  std::unique_ptr<WallZones> wall_zones_;
  // Per wall-contact slot: the largest area of the contact, the new area
  // pending, and the pending interval's first and largest area.
  std::vector<double> max_area_m2_, pending_new_area_m2_, low_area_m2_, high_area_m2_;
};

}  // namespace tribo::dem
