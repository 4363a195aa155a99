// One vibrated bed: spheres in the closed cylinder, Hertz-Mindlin contacts,
// velocity-Verlet steps in the container frame (paper eqs. 1-7).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <memory>
#include <span>

#include "tribo/dem/capillary_bridge.hpp"
#include "tribo/dem/charge_commit.hpp"
#include "tribo/dem/charge_record.hpp"
#include "tribo/dem/charge_record_writer.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/contact_field.hpp"
#include "tribo/dem/container.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/neighbor_list.hpp"
#include "tribo/dem/particles.hpp"
#include "tribo/dem/state_archive.hpp"
#include "tribo/dem/vibration.hpp"
#include "tribo/dem/wall_charge.hpp"

namespace tribo::dem {

struct SimulationOptions {
  Material particle_material;                                    // the spheres (softened Y)
  Material wall_material{6.3e10, 0.22, 2500.0};                  // glass
  ContactLaw particle_particle;                                  // e, mu between spheres
  ContactLaw particle_wall;                                      // e, mu sphere-glass
  CylinderContainer container;
  Vibration vibration;
  double gravity_m_per_s2 = kStandardGravity_m_per_s2;           // g >= 0, along -z
  double time_step_s = 2.0e-6;                                   // dt > 0
  // The time step must be at most this fraction of the Hertz contact time of
  // the stiffest contact at max_impact_speed_m_per_s; in (0, 1].
  double max_time_step_fraction = 0.1;
  double max_impact_speed_m_per_s = 1.0;                         // > 0
  double skin_m = 1.0e-4;                                        // Verlet skin, > 0
  int num_threads = 1;                                           // OpenMP threads, >= 1
  // Reorder the particle arrays along the cell grid every this many
  // neighbour builds, for memory locality (0: never). ParticleArrays::id
  // keeps each particle's identity.
  int sort_every_builds = 10;
  // One pass per step instead of two where the neighbour list stays valid
  // (see Simulation::Step), on one thread for beds of at least
  // pipelined_step_min_particles and on 2 .. pipelined_step_max_threads
  // threads at every size:
  // the first kick, drift and wall forces run ahead of the pair forces by the
  // list's largest partner offset, and each particle gets its second kick as
  // soon as its force is complete, so its data is read from memory once per
  // step. The same trajectory bit for bit; false is the plain two-pass step.
  // The defaults follow the gain measured with bench/mechanics_bench --ab 0
  // (docs/benchmarks.md): none for small beds on one thread, a few per cent
  // on two threads (each writing its own block) at every size.
  bool pipelined_step = true;
  int pipelined_step_min_particles = 10000;  // for one thread
  int pipelined_step_max_threads = 2;
  ChargingOptions charging;                                      // tribocharging (off by default)
  WallMeshOptions wall_mesh;                                     // patches holding the wall charge
  // Liquid bridges between the spheres and the walls ([contact.capillary],
  // off by default), and the air's humidity (%, in [0, 100]) they form at.
  CapillaryOptions capillary;
  double relative_humidity_percent = 0.0;

  // Empty when valid; else one message naming the field, range and value.
  std::string Validate() const;
};

// The smallest Hertz contact time of the bed (sphere-wall or sphere-sphere,
// smallest spheres) at the given impact speed.
double ShortestContactTime_s(const SimulationOptions& options, double min_radius_m);

// Impacts (contacts that began) since the start, split by partner.
struct CollisionCounters {
  std::int64_t particle_impacts = 0;
  std::array<std::int64_t, kNumWalls> wall_impacts = {0, 0, 0};
  double wall_impact_speed_sum_m_per_s = 0.0;  // normal approach speeds at first touch
  double max_impact_speed_m_per_s = 0.0;       // over all impacts
  void Add(const CollisionCounters& other);
};

// Instantaneous figures of the bed (container frame).
struct BedDiagnostics {
  double time_s = 0.0;             // since the start of the run (settling included)
  double vibration_time_s = 0.0;   // since vibration began (0 while settling)
  double centre_of_mass_height_m = 0.0;
  double translational_kinetic_energy_J = 0.0;
  double rotational_kinetic_energy_J = 0.0;
  std::array<int, kNumWalls> wall_contacts = {0, 0, 0};  // spheres touching base, lid, side
  int particle_contacts = 0;                              // touching pairs
  CollisionCounters collisions;                           // cumulative
  // Charging (zero when off). Experiment time t_exp = alpha t_vib.
  double experiment_time_s = 0.0;
  double particle_charge_C = 0.0;        // sum over all particles
  double wall_charge_C = 0.0;            // sum over the wall patches
  double collected_charge_C = 0.0;       // Faraday cup: particles collected
  double collected_mass_kg = 0.0;
  double charge_per_mass_uC_per_kg = 0.0;  // collected_charge / collected_mass, in uC/kg
  std::int64_t charge_transfers = 0;     // loading increments that moved charge (cumulative)
  // Where charge went besides particles and wall (charge_mechanisms.hpp):
  // particle_charge + wall_charge + ledger.Lost_C() = ledger.initial_C.
  ChargeLedger charge_ledger;
  int held_on_wall = 0;                  // particles a WallAdhesion holds back from the cup
  // Spheres holding a liquid bridge to a wall (contact.capillary), and of
  // those the ones no longer touching it (the bridge stretched, not broken).
  int wall_bridges = 0;
  int stretched_wall_bridges = 0;
};

class Simulation {
 public:
  // Takes the particles by value; throws ConfigError for invalid options
  // (including a time step too large for the contact time).
  Simulation(const SimulationOptions& options, ParticleArrays particles);

  // Advances one time step of options().time_step_s.
  void Step();
  // Steps, then commits the pending charge transfers.
  void Run(std::int64_t steps) {
    for (std::int64_t s = 0; s < steps; ++s) Step();
    CommitChargeTransfers();
  }
  // Turns the area increments summed since the last commit into charge
  // (charging.charge_update_interval_steps; ChargeCommit). Step() does this
  // on its own schedule; call it before reading charges after single Step()s.
  void CommitChargeTransfers();

  // Vibration off: settling under gravity. Turning it on starts the
  // vibration clock at 0 (z_c = A sin(omega t_vib)).
  void SetVibration(bool on);
  bool vibrating() const { return vibrating_; }

  BedDiagnostics Diagnostics() const;

  const SimulationOptions& options() const { return options_; }
  const ParticleArrays& particles() const { return particles_; }
  // For changing particle state between steps; the derived per-particle
  // caches (1/m, 1/I) are refreshed before the next step.
  ParticleArrays& mutable_particles() {
    derived_state_stale_ = true;
    next_drift_keeps_list_ = false;
    return particles_;
  }
  const NeighborList& neighbor_list() const { return neighbors_; }
  // Electrostatic force on particle i as last computed (zero when off).
  Vec3 ElectrostaticForce_N(std::size_t i) const {
    return electrostatic_force_N_.empty() ? Vec3::Zero() : electrostatic_force_N_[i];
  }
  // The wall charge mesh, or nullptr when charging is off.
  const WallChargeMesh* wall_charge() const { return wall_charge_.get(); }
  // The active charge mechanisms, folded (charging.mechanisms).
  const ChargeMechanisms& charge_mechanisms() const { return charge_commit_.mechanisms(); }
  const ChargeLedger& charge_ledger() const { return charge_commit_.ledger(); }
  // Experiment impacts each wall patch has taken (a WallContamination's n;
  // empty unless one is active).
  std::span<const double> patch_impacts() const { return charge_commit_.patch_impacts(); }
  // Refreshes of the contact field so far (of either part), and why.
  struct FieldRefreshCounts {
    std::int64_t interval = 0;            // field_update_interval_steps (both parts)
    std::int64_t particle_motion = 0;     // particle part: relative motion (and the first refresh)
    std::int64_t wall_motion = 0;         // wall part: a particle at a wall moved a margin
    std::int64_t particle_charge = 0;     // particle part: total particle charge changed
    std::int64_t wall_charge = 0;         // wall part: total wall charge changed
  };
  std::int64_t field_refreshes() const { return field_refreshes_; }
  // Steps taken by PipelinedStep (the rest took the two-pass path).
  std::int64_t pipelined_steps() const { return pipelined_steps_; }
  const FieldRefreshCounts& field_refresh_counts() const { return field_refresh_counts_; }
  double time_s() const { return time_s_; }
  double vibration_time_s() const { return vibration_time_s_; }
  std::int64_t step_count() const { return step_count_; }
  // Heap bytes of the particle, neighbour, contact, charging and contact-field arrays.
  std::size_t MemoryBytes() const;

  // Checkpoints. SaveState puts into `archive` everything a later
  // RestoreState needs to go on bit for bit: particles, neighbour list and
  // contact histories, wall contacts, wall charge, contact field, counters
  // and clocks. Call it between steps, after CommitChargeTransfers
  // (std::logic_error while charge transfers are pending). RestoreState
  // loads such an archive into a Simulation made with the same options and
  // as many particles (InputError naming the entry that does not fit); the
  // steps after it are those the saved simulation would have taken.
  void SaveState(StateArchive& archive) const;
  void RestoreState(const StateArchive& archive);

  // Records every charge transfer from now on into `record` (not owned; it
  // must outlive the recording; nullptr stops). Call it before the
  // vibration starts. Only a bed whose mechanics ignores the charges can be
  // replayed: ConfigError when charging is off or electrostatic forces are
  // on. A record is not part of a checkpoint. (ChargeRecordWriter writes it.)
  void SetChargeRecord(ChargeRecord* record);
  // Appends a sample to the record: the vibration time, the commits so far
  // and the spheres touching a wall (call after CommitChargeTransfers).
  void RecordSample();

 private:
  template <class Visitor>
  void VisitState(Visitor& v);
  // Per-thread scratch: pair forces on partners beyond the thread's own
  // block (its boundary zone, the list's partner offset long), counters,
  // the largest displacement since the last neighbour build, and the
  // charging contacts whose first increment since the last commit came in
  // this thread (ChargeEvent).
  struct ThreadScratch {
    std::vector<Vec3> force_N;     // boundary zone: entry k is particle (block end) + k
    std::vector<Vec3> torque_N_m;
    CollisionCounters collisions;
    double max_displacement_m2 = 0.0;
    // Largest squared displacement since the list build that the next
    // step's drift will give (from the second kick; see Step).
    double next_displacement_m2 = 0.0;
    std::vector<ChargeEvent> charge_events;
    std::vector<ChargeEvent> pair_events;  // of the pipelined step, appended after its wall events
  };

  double BodyAcceleration_m_per_s2() const;
  // Sets force_N[i] and torque_N_m[i] to gravity, the frame force and the
  // wall contacts; the common case (no wall near, none touched before) is
  // handled inline, WallContacts does the rest.
  void BodyAndWallForces(std::size_t i, double body_acceleration, CollisionCounters& counters,
                         std::vector<ChargeEvent>* events);
  void WallContacts(std::size_t i, double base_overlap_m, double lid_overlap_m,
                    CollisionCounters& counters, std::vector<ChargeEvent>* events);
  // First half-kick, drift, body and wall forces of particle i; raises
  // max_d2 to its squared displacement since the list build.
  void KickDriftAndWallForces(std::uint32_t i, double body_acceleration, ThreadScratch& scratch, double& max_d2);
  // Adds to particle i's force and torque what the threads before its own
  // wrote to their boundary zones for it, in thread order (each thread
  // writes its own block's forces into the particle arrays directly).
  void AddThreadForces(std::uint32_t i, int num_threads);
  // Sizes and zeroes the boundary zone of a thread whose block ends at `boundary`:
  // particles [boundary, boundary + max_partner_offset) that its rows may name.
  void ClearBoundaryZone(ThreadScratch& scratch, std::uint32_t boundary) const;
  // Second half-kick of particle i (its force complete); when next_d2 is
  // given, raises it to the squared displacement the next drift will give i.
  void SecondKick(std::uint32_t i, double* next_d2);
  bool PipelinedStepApplies() const {
    return options_.pipelined_step && options_.num_threads <= options_.pipelined_step_max_threads &&
           (options_.num_threads > 1 ||
            particles_.size() >= static_cast<std::size_t>(std::max(0, options_.pipelined_step_min_particles)));
  }
  // Adds the pair forces of rows [first, last): into the particle arrays for
  // particles below `boundary` (the thread's own block), into the scratch's
  // boundary zone for partners at or beyond it; new pair charge events go to `events`.
  void PairRows(std::uint32_t first, std::uint32_t last, ThreadScratch& scratch, std::uint32_t boundary,
                std::vector<ChargeEvent>& events);
  // Pair forces of all rows, summed in thread order; then, if `kick`, the
  // second half-kick of velocity Verlet.
  void PairForcesAndKick(bool kick);
  // The step in one pass (SimulationOptions::pipelined_step), for a step
  // whose drift keeps the neighbour list valid.
  void PipelinedStep(double body_acceleration);
  void RebuildNeighbors();
  void SortParticlesSpatially();
  void CheckFinite() const;
  void CollectCounters();
  // What the charge commit works on, now (charging on).
  ChargeCommit::Bed CommitBed();
  // q_i E(x_i) + image force for every particle (charging.electrostatic_forces),
  // from the contact field's centre fields.
  void UpdateElectrostaticForces();
  // Refreshes the given parts of the contact field (and the electrostatic forces).
  void RefreshField(ContactField::Parts parts = ContactField::Parts{});
  // Updates the contact field's charge scales after a commit; refreshes
  // when they leave the allowed range (and updates the forces).
  void FollowChargeGrowth();

  SimulationOptions options_;
  ParticleArrays particles_;
  PairCoefficients pp_, pw_;
  NeighborList neighbors_;
  // Bit w of wall_contact_mask_[i] is set while sphere i touches wall w;
  // wall_tangential_displacement_m_[kNumWalls i + w] is that contact's xi.
  std::vector<std::uint8_t> wall_contact_mask_;
  // 1/m and 1/I per particle (kept in step with the particle order), so the
  // kicks multiply instead of divide.
  std::vector<double> inverse_mass_per_kg_;
  std::vector<double> inverse_moment_of_inertia_per_kg_m2_;
  void CacheInverseMasses();
  std::vector<Vec3> wall_tangential_displacement_m_;
  // Liquid bridges to the walls (empty unless contact.capillary is on): bit w
  // of wall_bridge_mask_[i] is set from the contact with wall w that formed
  // a bridge until the gap passes its rupture distance. A bridge's constants
  // depend only on the sphere's radius at the run's humidity, so they are
  // cached per particle (bridge_of_particle_, in step with the particle order).
  std::vector<std::uint8_t> wall_bridge_mask_;
  std::vector<CapillaryBridge> bridge_of_particle_;
  // Adds sphere i's pull towards wall w through its bridge at surface gap
  // `gap_m` (>= 0) to `force`, or breaks the bridge beyond its rupture distance.
  void StretchedBridge(std::size_t i, int w, double gap_m, const Vec3& normal, std::uint8_t& bridges, Vec3& force);
  // Charging history of the wall contacts (index kNumWalls i + w).
  std::vector<double> wall_contact_area_m2_, wall_max_contact_area_m2_, wall_pending_area_m2_;
  std::unique_ptr<WallChargeMesh> wall_charge_;
  // The charge commit: the charge model at the contacts, its sub-models
  // and ledger (default: charging off).
  ChargeCommit charge_commit_;
  ContactAreaLaw area_law_;  // the mechanisms' area law, read in the contact loops
  // The charge record's writer while one is recorded (SetChargeRecord).
  std::unique_ptr<ChargeRecordWriter> record_writer_;
  std::unique_ptr<ContactField> contact_field_;
  std::int64_t field_refreshes_ = 0;
  FieldRefreshCounts field_refresh_counts_;
  double area_correction_pw_ = 1.0, area_correction_pp_ = 1.0;  // c_A per material pair
  std::vector<Vec3> electrostatic_force_N_;  // empty unless electrostatic forces are on
  std::vector<ThreadScratch> scratch_;
  CollisionCounters collisions_;
  double time_s_ = 0.0;
  double vibration_time_s_ = 0.0;
  bool vibrating_ = false;
  std::int64_t step_count_ = 0;
  std::int64_t vibration_start_step_ = 0;
  bool derived_state_stale_ = false;
  // Set by the second kick: the next step's drift moves no particle beyond
  // the list's skin/2 (computed with the drift's own arithmetic, so exact).
  bool next_drift_keeps_list_ = false;
  std::int64_t pipelined_steps_ = 0;
};

}  // namespace tribo::dem
