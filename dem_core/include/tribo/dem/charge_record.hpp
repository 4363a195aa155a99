// What a mechanics-only charging run records so that a charge model can be
// replayed on it with other parameters (the reduced forward model,
// DESIGN.md sec. 3): every committed charge transfer with its area, partner
// and the external field it met, the commit times and totals, and at each
// sample which spheres touch a wall. With no electrostatic force the
// mechanics does not depend on the charges, so the record holds for any
// charge model on the same bed.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace tribo::dem {

struct ChargeRecord {
  // ----- The bed (by particle id, the index at creation) -----
  std::vector<double> mass_kg;
  std::vector<double> radius_m;
  std::vector<std::uint8_t> patch_wall;  // the Wall (base, lid, side) of each wall patch
  double acceleration = 1.0;             // alpha of the run
  double image_factor = 0.0;             // beta
  double work_function_difference_eV = 1.0;  // Delta phi of the run: the recorded fields scale with it
  double contact_field_V_per_m = 0.0;    // V_c / delta_c of the run
  double gravity_m_per_s2 = 0.0;
  // Height layers of the bed (z / layer_height_m, the last open above): the
  // replay corrects the scaled particle field by the difference between its
  // charge per kg in each layer and the record's.
  static constexpr int kLayers = 8;
  double layer_height_m = 2.0e-3;
  // The near field of a replay with the breakdown cap, which reshapes the
  // charge distribution where the recorded run's scaled fields cannot follow
  // it: the spheres within near_radius_m of a contact point are summed from
  // the replay's own charges, and the far ones are corrected per group
  // (kGroups: 4 height bands of layer_height_m, the last open above, times 4
  // rings bounded at these distances from the side wall).
  static constexpr int kHeightBands = 4, kRings = 4, kGroups = kHeightBands * kRings;
  // In units of the largest sphere radius: near within 3 radii (about 10
  // spheres in the calibration bed), rings at 2, 6 and 12 from the side wall.
  static constexpr double kNearRadii = 3.0;
  static constexpr double kRingEdgeRadii[kRings - 1] = {2.0, 6.0, 12.0};
  double near_radius_m = 0.0;
  double ring_edge_m[kRings - 1] = {0.0, 0.0, 0.0};
  // The breakdown replay's wall field likewise: beside the contact's own
  // patch (exact), the wall charge's recorded field is scaled and corrected
  // per wall zone (kWallZones: the base in kBaseRings rings of equal area,
  // the side in bands bounded at these multiples of layer_height_m, the lid).
  // The cap changes where the wall charges (it charges until its field stops
  // the transfer), which one scale for the whole wall misses.
  static constexpr int kBaseRings = 3, kSideBands = 4, kWallZones = kBaseRings + kSideBands + 1;
  static constexpr double kSideBandEdgeLayers[kSideBands - 1] = {1.0, 2.0, 4.0};
  std::vector<std::uint8_t> patch_zone;  // the wall zone of each patch
  double wall_area_correction = 1.0;     // c_A of sphere-wall contacts
  bool grounded_wall = false;
  // The initial charge the run gave its particles (InitialCharge; 0 for a
  // baseline record). When not 0 the recorded fields and totals include it:
  // the record of an initial charge's relaxation, which the reduced model
  // replays at Delta phi = 0 with its own field ratio.
  double initial_charge_C = 0.0;

  // ----- Commits that moved charge, in order -----
  // Wall events are those of each DEM commit; pair events (field-driven
  // exchange between spheres, a second-order effect on q/m) are summed per
  // pair over kPairSumCommits commits, or until a sample if that comes
  // first, and recorded as one commit after them (a "sum commit"), with the
  // transfer-weighted fields. Each such pair event is applied after the
  // commit of its transfer-weighted mean (apply_after_commit): the midpoint
  // of its transfers rather than their end, which a breakdown cap feels.
  static constexpr std::uint64_t kPairSumCommits = 8;
  std::vector<double> commit_vibration_time_s;  // simulated time since the vibration began
  std::vector<double> commit_particle_charge_C;  // sum over the particles at the commit's start
  std::vector<double> commit_wall_charge_C;      // sum over the patches at the commit's start
  // Charge per kg of each layer at the commit's start (kLayers per commit),
  // the spheres in the layers of the last sample.
  std::vector<double> commit_layer_charge_C_per_kg;
  std::vector<double> commit_group_charge_C_per_kg;  // the same per group (kGroups per commit)
  std::vector<double> commit_wall_zone_charge_C;     // each wall zone's charge at the start (kWallZones per commit)
  std::vector<std::uint64_t> commit_first_event; // events [first[k], first[k+1]); one more entry than commits

  // ----- Events (one per contact with area to commit), in commit order -----
  enum Flags : std::uint8_t { kWall = 1, kNewImpact = 2 };
  std::vector<std::uint32_t> particle;        // id of sphere i
  std::vector<std::uint32_t> partner;         // id of sphere j, or the wall patch
  std::vector<std::uint8_t> flags;            // kWall; kNewImpact: a wall contact's first commit
  std::vector<double> transfer_m2;            // c_A alpha dA (the paper's rule: every growth)
  // Wall events: c_A alpha dA beyond the largest area of the contact so far
  // (new_area_only), and the Hertz area before the interval's first growth
  // and the largest it reached (softened units; the rough-contact law).
  std::vector<double> new_area_transfer_m2;
  std::vector<double> area_low_m2, area_high_m2;
  // The external field along the contact normal (outward from sphere i) at
  // the commit, split: from the other particles, and from the wall charge
  // without the contact's own patch (wall events) or all of it (pairs).
  std::vector<double> particle_field_V_per_m;
  std::vector<double> wall_field_V_per_m;
  // Wall events: the own patch's field along the normal per coulomb on it.
  std::vector<double> own_patch_field_V_per_m_C;
  // The field along the normal of the other particles (not i, nor a pair's
  // partner) of each layer if each carried 1 C per kg of its mass (kLayers
  // per event; direct summation at the commit's positions): their sum is
  // what a charge spread in proportion to mass, as an initial charge is,
  // adds there per C/kg.
  std::vector<float> layer_field_V_per_m_per_C_per_kg;
  // For the breakdown replay: the part of particle_field_V_per_m from the
  // spheres within near_radius_m of the contact point (for a summed pair, at
  // the positions and charges of its sum commit); each of those with
  // its field along the normal per coulomb on it (events [first[e],
  // first[e+1]) of near_source, one more entry than events); and the far
  // spheres' fields per group at 1 C/kg, as the layer fields (kGroups per event).
  std::vector<double> near_particle_field_V_per_m;
  std::vector<std::uint64_t> event_first_near;
  std::vector<std::uint32_t> near_source;
  std::vector<float> near_field_V_per_m_per_C;
  std::vector<float> far_group_field_V_per_m_per_C_per_kg;
  // For the breakdown replay: the field along the normal of each wall zone's
  // charge, per coulomb spread evenly over the zone's area, without the
  // contact's own patch (kWallZones per event).
  std::vector<float> wall_zone_field_V_per_m_per_C;
  // The commit after whose events each event is applied: its own, or for a
  // summed pair the one of its transfer-weighted mean, a commit after the
  // sum commit before (and after the sample before), in ascending order.
  std::vector<std::uint32_t> apply_after_commit;

  // ----- Samples (taken by the caller after a commit) -----
  std::vector<double> sample_vibration_time_s;
  std::vector<std::uint64_t> sample_commits;          // commits recorded before the sample
  std::vector<std::uint64_t> sample_first_touching;   // touching [first[s], first[s+1]); one more entry
  std::vector<std::uint32_t> touching;                // ids of the spheres touching a wall
  std::vector<std::uint8_t> sample_layer;             // the layer of each sphere (by id) at each sample
  std::vector<std::uint8_t> sample_group;             // its group at each sample

  std::size_t events() const { return particle.size(); }
  std::size_t commits() const { return commit_vibration_time_s.size(); }
  std::size_t samples() const { return sample_vibration_time_s.size(); }
  std::size_t patches() const { return patch_wall.size(); }
  std::size_t MemoryBytes() const;
  // Empty when the arrays agree in length and every index and offset is in
  // range (a record read from a file is checked before a replay); else why not.
  std::string Validate() const;
};

}  // namespace tribo::dem
