// The reduced forward model (DESIGN.md sec. 3, "Reduced charging kinetics"):
// a charge model, the baseline or with any mechanisms of
// tribo/dem/charge_mechanisms.hpp, replayed on the record of a mechanics-only
// DEM run (dem::ChargeRecord) instead of running the DEM again.
//
// What it assumes, and where that fails:
// - The mechanics does not depend on the charges (no electrostatic force),
//   so every contact, its area growth and its time are those of the record.
//   Wall adhesion holds spheres by their image force only at the
//   measurement (the spheres the record saw touching a wall); a bed in which
//   that force moves the spheres during the run is not replayed.
// - The charge model is the DEM's, step for step: the same implicit update,
//   the same sub-models (relaxation, breakdown cap, contamination factor,
//   initial charge), in the recorded order. Both call the same dem_core
//   pieces: dem::WallIncrement with dem::SelfFieldPerCharge, dem::PairIncrement,
//   dem::ChargeRelaxation with dem::Decay, dem::CountWallImpact and
//   dem::ChargeKeptUnderCap_C.
// - The field at a contact is the one approximation. Its own patch's part
//   and the sphere's self and image field are exact; the rest, from the
//   other particles and from the other patches, is the field the DEM found
//   there in the recorded run, scaled by the ratio of the replay's total
//   particle (wall) charge to the recorded one at that commit. That is exact
//   for the baseline (the replay then reproduces the DEM to rounding) and
//   for mechanisms that scale every charge alike; it misplaces the field
//   where a mechanism reshapes the charge distribution (breakdown caps the
//   strongly charged spheres, contamination the struck patches). The
//   particles' part is corrected layer by layer (eight height layers): the
//   recorded field of each layer's spheres per C/kg times the difference
//   between the replay's charge per kg there and the scaled record's. An
//   initial charge is not part of the ratio and enters through that
//   correction alone, unless the model has the record of an initial
//   charge's relaxation (a DEM run at 0 eV with a uniform initial charge on
//   the same mechanics): the part of q/m that the initial charge makes is
//   then replayed on that record, whose fields hold the relaxing charge's
//   own distribution (exact for a uniform initial charge without another
//   mechanism; with a breakdown cap, which makes the two parts interact,
//   the charge record serves alone).
// - With a breakdown cap, which clamps each sphere and so reshapes the charge
//   distribution most, the particles' part is split instead: the spheres
//   within 3 radii of the contact point are summed from the replay's own
//   charges (exact), and the far ones' recorded field is scaled and
//   corrected per group (4 height bands times 4 rings from the side wall).
//   The wall's part is corrected likewise per wall zone (3 base rings, 4
//   side bands, the lid; dem::WallZones): the cap makes the wall charge
//   until its field stops the transfer where it is struck most, which one
//   scale for the whole wall misplaces. (A zone's charge includes the
//   contact's own patch, counted exactly apart: its difference from the
//   scaled record is spread over the zone too, about a patch's share of the
//   zone's area, 1 % in the calibration bed.) The cap alone is read from a
//   table of such replays in Delta phi / E_bd (CapTable: exact scaling,
//   cubic interpolation between nodes 1.8 % apart).
// - Pair contacts are summed per pair over 8 commits (or until a sample);
//   each sum is applied after the commit of its transfer-weighted mean, not
//   in the DEM's order among the wall contacts (a second-order error in q/m,
//   which a breakdown cap feels: pairs spread the charge a wall contact
//   gives a capped sphere).
// - Area laws: new_area_only uses the recorded new area of each wall
//   contact (exact); rough_contact rescales each wall event's area by the
//   law between the interval's first and largest Hertz area (exact for one
//   loading per commit interval). Pair contacts keep their recorded areas.
#pragma once

#include <climits>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "tribo/calibration/forward_model.hpp"
#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/charge_record.hpp"

namespace tribo::calibration {

// q/m at the record's samples (experiment time, ascending from 0).
struct ReplayedSeries {
  std::vector<double> time_s;
  std::vector<double> q_per_m_uC_per_kg;
  dem::ChargeLedger ledger;  // at the last sample
  std::vector<double> particle_charge_C;  // all particles' charge at each sample
  // With keep_touching: the charge of each sphere the record lists as
  // touching a wall at a sample (aligned with ChargeRecord::touching).
  std::vector<double> touching_charge_C;
  ChargingResponse AsResponse() const { return {time_s, q_per_m_uC_per_kg}; }
};

// Replays the charge model at `work_function_difference_eV` with the given
// mechanisms on `record` (which must be valid: ChargeRecord::Validate).
ReplayedSeries ReplayCharging(const dem::ChargeRecord& record, double work_function_difference_eV,
                              const dem::ChargeMechanisms& mechanisms, bool keep_touching = false);

// The same at several Delta phi side by side, reading the record once;
// replay k's initial charge is initial_scale[k] times the mechanisms' (all
// 1 when empty).
std::vector<ReplayedSeries> ReplayBatch(const dem::ChargeRecord& record, std::span<const double> work_function_differences_eV,
                                        const dem::ChargeMechanisms& mechanisms, bool keep_touching = false,
                                        std::span<const double> initial_scale = {});

// One replay of ReplayLanes: its Delta phi, its mechanisms (kept alive by
// the caller) and the scale on their initial charge.
struct ReplayLane {
  double work_function_difference_eV = 0.0;
  const dem::ChargeMechanisms* mechanisms = nullptr;
  double initial_scale = 1.0;
};

// Replays side by side, each with its own Delta phi and mechanisms, reading
// the record once per 8 (a pass costs far less than 8 passes: the record's
// arrays are read once). Either every lane has a breakdown cap or none
// (InputError otherwise: the cap's replay computes its fields otherwise).
// Each lane gives what its own replay gives, to rounding.
std::vector<ReplayedSeries> ReplayLanes(const dem::ChargeRecord& record, std::span<const ReplayLane> lanes,
                                        bool keep_touching = false);

// The reduced model of a table's bed conditions: one record per condition
// and realization (packing); a prediction is the mean over the
// realizations. As a ForwardModel it is the baseline (linear in Delta phi:
// the replay at 1 eV, scaled); PredictWith adds mechanisms.
class ReducedChargingModel : public ForwardModel {
 public:
  using Records = std::map<BedCondition, std::vector<std::shared_ptr<const dem::ChargeRecord>>>;
  // Nodes per decade of Delta phi / E_bd of the breakdown table (CapTable).
  static constexpr int kCapNodesPerDecade = 128;
  // `records`: per condition and realization, the record of the baseline run
  // (any Delta phi). `relaxation` (optional, per condition): for each of those
  // realizations the record of an initial charge's relaxation at 0 eV
  // (RelaxationRun). Throws InputError for an invalid record, realizations
  // whose samples differ, or a relaxation record of other mechanics.
  explicit ReducedChargingModel(Records records, Records relaxation = {});

  Prediction Predict(double work_function_difference_eV, const Measurement& condition) const override;
  // q/m at the measurement's condition and time with these mechanisms.
  double PredictWith(double work_function_difference_eV, const dem::ChargeMechanisms& mechanisms,
                     const Measurement& condition) const;
  // The whole series of one condition (the mean over its realizations).
  ReplayedSeries Series(const BedCondition& condition, double work_function_difference_eV,
                        const dem::ChargeMechanisms& mechanisms) const;
  // The series at several Delta phi at once (each the mean over the
  // realizations of q/m, the particles' charge and the ledger). Without a breakdown cap the
  // replay is linear in Delta phi and the initial charge together, so two
  // replays serve every Delta phi (one at 1 eV without the initial charge,
  // one at 0 eV with it; adhesion then sorts the spheres of their sum; one
  // replay without an initial charge); with the cap alone, from each
  // record's table (CapTable); with the cap and another mechanism, one
  // replay each, side by side in one pass.
  std::vector<ReplayedSeries> SeriesAt(const BedCondition& condition, std::span<const double> work_function_differences_eV,
                                       const dem::ChargeMechanisms& mechanisms) const;
  // SeriesAt for several mechanisms at once on one condition: the replays of
  // every request side by side (ReplayLanes), so that a search's points and
  // a Jacobian's columns read each record once per 8 replays. Each request
  // gives what SeriesAt gives, to rounding.
  struct SeriesRequest {
    std::span<const double> work_function_differences_eV;
    const dem::ChargeMechanisms* mechanisms = nullptr;
  };
  std::vector<std::vector<ReplayedSeries>> SeriesAtMany(const BedCondition& condition,
                                                        std::span<const SeriesRequest> requests) const;
  const Records& records() const { return records_; }
  const Records& relaxation_records() const { return relaxation_; }
  // The baseline replays at 1 eV (mean over realizations): q/m per eV.
  const std::map<BedCondition, ChargingResponse>& responses() const { return baseline_; }

 private:
  // The breakdown cap alone: every charge of a replay scales with the drive
  // and the cap together, so the replay at (Delta phi, E_bd) is E_bd / E_ref
  // times the one at (Delta phi E_ref / E_bd, E_ref). One table per record
  // of replays at E_ref = 1 MV/m, on a grid of Delta phi (128 nodes per
  // decade, made when first needed, cubic in log Delta phi between them),
  // serves every Delta phi and E_bd. At and below the highest node at which
  // the cap never acted the replay is the linear one, exactly.
  struct CapTable {
    std::mutex mutex;  // held while nodes are made: threads on one record wait
    std::map<int, ReplayedSeries> nodes;  // by j: Delta phi = 10^(j/128) eV
    // The highest node made so far at which no charge was discharged: at and
    // below it the replay is the linear one.
    int linear_up_to = INT_MIN;
    std::vector<ReplayedSeries> SeriesAt(const dem::ChargeRecord& record, std::span<const double> phis_eV,
                                         double field_V_per_m, const dem::ChargeMechanisms& reference);
  };
  const std::vector<std::shared_ptr<const dem::ChargeRecord>>& RecordsOf(const BedCondition& condition) const;
  Records records_, relaxation_;
  dem::ChargeMechanisms cap_reference_;  // the cap at E_ref alone
  std::map<const dem::ChargeRecord*, std::shared_ptr<CapTable>> cap_tables_;  // one per record, fixed at construction
  std::map<BedCondition, ChargingResponse> baseline_;
};

// A record as bytes (for sending between MPI ranks: the scalars, then each
// array's length and raw contents), and back (InputError for damaged bytes).
std::vector<std::uint8_t> SerializeRecord(const dem::ChargeRecord& record);
dem::ChargeRecord DeserializeRecord(const std::uint8_t* bytes, std::size_t size);

// Records kept on disk (HDF5, one file per record named by a hash of its
// key; the key and a hash of the data are stored in the file and compared on
// reading, so a collision or a damaged file is a miss).
class RecordCache {
 public:
  explicit RecordCache(std::string directory) : directory_(std::move(directory)) {}
  std::optional<dem::ChargeRecord> Load(const std::string& key) const;
  // Temporary file, then rename. Throws tribo::InputError when it cannot write.
  void Store(const std::string& key, const dem::ChargeRecord& record) const;
  std::string PathFor(const std::string& key) const;
  bool enabled() const { return !directory_.empty(); }

 private:
  std::string directory_;
};

}  // namespace tribo::calibration
