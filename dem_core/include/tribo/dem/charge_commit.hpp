// The DEM's charge commit (DESIGN.md 2.2): the contact-area increments
// summed since the last commit turned into charge, contact by contact in a
// fixed order, with the charge sub-models that act there and their ledger.
//
// The Simulation owns one ChargeCommit and calls it between its force passes;
// the contact loops only sum area increments (AreaIncrement_m2) and note the
// contacts that have some pending (ChargeEvent). What a commit reads and
// changes of the bed it is handed per call (Bed), so it holds no reference
// into the Simulation. The reduced replay (calibration/reduced_kinetics)
// applies the same model to a record, through the same pieces
// (charge_transfer.hpp, charge_relaxation.hpp, wall_impact_count.hpp).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/charge_record_writer.hpp"
#include "tribo/dem/charge_relaxation.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/container.hpp"
#include "tribo/dem/contact_field.hpp"
#include "tribo/dem/particles.hpp"
#include "tribo/dem/types.hpp"
#include "tribo/dem/wall_charge.hpp"

namespace tribo::dem {

// dA of a contact whose charging area is now `area_m2`, for the area law's
// choice of growth (every growth, or only beyond the contact's largest
// area); updates the contact's history (last and largest area). 0 when the
// contact is not loading.
inline double AreaIncrement_m2(const ContactAreaLaw& law, double area_m2, double& last_area_m2,
                               double& max_area_m2) {
  double increment;
  if (law.only_new_area) {
    increment = area_m2 - max_area_m2;
    max_area_m2 = std::max(max_area_m2, area_m2);
  } else {
    increment = area_m2 - last_area_m2;
  }
  last_area_m2 = area_m2;
  return increment > 0.0 ? increment : 0.0;
}

// A charging contact with area increments pending: noted during the force
// passes when its first increment since the last commit arrives, and
// committed in a fixed order (deterministic, and the field it needs is not
// changing under it). The increments sum in the contact's pending slot.
struct ChargeEvent {
  std::uint32_t i = 0;
  std::uint32_t partner = 0;  // particle j, or the wall index
  bool with_wall = false;
  std::uint32_t slot = 0;     // pair index in the neighbour list, or kNumWalls i + w
};

class ChargeCommit {
 public:
  // What a commit reads and changes of the bed, borrowed for one call.
  struct Bed {
    ParticleArrays& particles;
    WallChargeMesh& wall_charge;
    const ContactField* contact_field;       // the Simulation's (nullptr when it has none)
    std::span<double> pair_pending_area_m2;  // by neighbour-list pair slot (zeroed as taken)
    std::span<double> wall_pending_area_m2;  // by wall-contact slot kNumWalls i + w (zeroed as taken)
    double vibration_time_s;                 // now
  };
  // c_A of each material pair (DESIGN.md 2.1).
  struct AreaCorrections {
    double particle_wall = 1.0;
    double particle_particle = 1.0;
  };

  // Charging off: commits nothing.
  ChargeCommit() = default;
  // For a bed of `particles` spheres and `patches` wall patches, committing
  // on `num_threads` threads (the result does not depend on their number).
  ChargeCommit(const ChargingOptions& charging, const CylinderContainer& container, int num_threads,
               AreaCorrections area_corrections, std::size_t particles, std::size_t patches);

  // The continuous processes (leakage, wall relaxation) from the time they
  // were last applied to bed.vibration_time_s, exactly (ChargeRelaxation).
  void Relax(Bed& bed);
  // Takes the contacts of one thread's `events` whose pending area is
  // positive into the next commit (with their contact points and normals),
  // zeroes their pending areas and clears `events`. Called for each thread's
  // events in thread order.
  void Gather(Bed& bed, std::vector<ChargeEvent>& events);
  // Turns the gathered contacts' areas into charge, in order, each in the
  // field of the charges as the earlier ones have left them; each transfer
  // also into `record` when given.
  void Commit(Bed& bed, ChargeRecordWriter* record);

  // The vibration (re)starts at vibration time 0: the continuous processes
  // run from there.
  void RestartRelaxation() { relaxation_.Restart(); }
  // InitialCharge: gives the particles the charge from handling, once
  // (later calls do nothing); true when it did.
  bool GiveInitialCharge(ParticleArrays& particles);
  // A wall contact in `slot` begins (while vibrating): with a potential
  // factor per contact, its impact is counted at its first commit.
  void BeginWallContact(std::size_t slot) {
    if (!wall_contact_potential_factor_.empty()) wall_contact_potential_factor_[slot] = -1.0;
  }
  // Keeps a potential factor per wall contact even without WallContamination,
  // so that a charge record sees each contact's first commit (kNewImpact).
  void TrackNewImpacts(std::size_t particles) {
    if (wall_contact_potential_factor_.empty()) wall_contact_potential_factor_.assign(kNumWalls * particles, 1.0);
  }

  // The spheres were renumbered (new k is old old_index[k]): each wall
  // contact keeps its own potential factor. Called between commits.
  void Renumber(std::span<const std::uint32_t> old_index) {
    PermuteWallSlots(wall_contact_potential_factor_, old_index);
  }

  const ChargeMechanisms& mechanisms() const { return mechanisms_; }
  const ChargeLedger& ledger() const { return ledger_; }
  std::int64_t charge_transfers() const { return charge_transfers_; }
  // Experiment impacts each wall patch has taken (empty unless a WallContamination is active).
  std::span<const double> patch_impacts() const { return patch_impacts_; }

  // For a checkpoint: the commit's state, under the Simulation's names.
  template <class Visitor>
  void VisitState(Visitor& v) {
    v("charge_transfers", charge_transfers_);
    v.Sized("patch_impacts", patch_impacts_);
    v.Sized("wall_contact_potential_factor", wall_contact_potential_factor_);
    v("ledger/initial_C", ledger_.initial_C);
    v("ledger/leaked_C", ledger_.leaked_C);
    v("ledger/wall_relaxed_C", ledger_.wall_relaxed_C);
    v("ledger/discharged_C", ledger_.discharged_C);
    v("ledger/grounded_C", ledger_.grounded_C);
    relaxation_.VisitState(v, "relaxed_until_s");
    v("initial_charge_given", initial_charge_given_);
  }

 private:
  // A gathered contact: where, along which normal (outward from particle
  // i), over which area; the far part of the external field along the
  // normal and where the near sources' terms are (ContactField::FieldAlongTerms;
  // in terms_[thread]).
  struct Pending {
    ChargeEvent event;
    Vec3 contact = Vec3::Zero(), outward = Vec3::Zero();
    double area_m2 = 0.0;
    double far_n_V_per_m = 0.0;
    int thread = 0;
    std::uint32_t particle_terms_begin = 0, particle_terms_end = 0, patch_terms_begin = 0, patch_terms_end = 0;
  };
  // One thread's near-source terms of its contacts (a cache line of its own).
  struct alignas(64) ThreadTerms {
    std::vector<ContactField::SourceTerm> particle, patch;
  };
  // Caps particle i's charge at the breakdown limit, the excess to the ledger.
  void LimitCharge(ParticleArrays& particles, std::size_t i);

  ChargingOptions charging_;
  CylinderContainer container_;
  int num_threads_ = 1;
  AreaCorrections area_corrections_;
  double image_factor_ = 0.0;  // beta
  ChargeMechanisms mechanisms_;
  ChargeLedger ledger_;
  ChargeRelaxation relaxation_;
  bool initial_charge_given_ = false;
  std::int64_t charge_transfers_ = 0;
  // WallContamination: experiment impacts per patch, and per wall-contact
  // slot the factor on Delta phi fixed when the contact began (-1: begun,
  // not yet committed, so its impact is still to be counted).
  std::vector<double> patch_impacts_;
  std::vector<double> wall_contact_potential_factor_;
  std::vector<Pending> pending_;  // the gathered contacts, in order
  std::vector<ChargeRecordWriter::EventPlace> record_places_;  // a recorded commit's wall events (scratch)
  std::vector<ThreadTerms> terms_;
};

}  // namespace tribo::dem
