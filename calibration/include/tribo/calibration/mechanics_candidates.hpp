// The bed as a suspect (DESIGN.md sec. 2.6): candidates of the diagnosis in
// which a constant of the bed's mechanics differs from the config's
// (restitution, friction) or humidity condenses liquid bridges at the glass
// (contact.capillary), while the charging stays the baseline's.
//
// How such a candidate predicts. The baseline charging is linear in Delta
// phi whatever the mechanics, so a bed at another mechanics is known by its
// q/m per eV, R(t; theta). The coupled DEM runs the bed at a small grid of
// the constant (MechanicsSpec::nodes, the config's value among them) on one
// packing, the config's insertion seed; the candidate's response at a
// reading is the reduced model's baseline response B there (the mean over
// its packings) plus the grid's shift R(theta) - R(theta_config) of that one
// packing, interpolated in theta between the nodes (piecewise-cubic
// Hermite, monotone between nodes). The shift is taken on one packing so
// that the packing's own scatter cancels in it, and it is zero at the
// config's value, so the baseline is the candidate at theta_config.
//
// Capillary bridges come in steps: below the onset humidity no bridge
// forms and the bed is the baseline's. The candidate's parameter is the
// onset, fitted by trying it between each pair of the table's humidities;
// above it, each humidity's readings take the bridged bed's shift at that
// humidity (simulated with the asperity height that puts the onset just
// below it; the bridge force at contact does not depend on it, its volume
// and rupture distance do, weakly).
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/forward_model.hpp"

namespace tribo::calibration {

// A constant of the bed's mechanics that the diagnosis may refit.
struct MechanicsSpec {
  std::string keyword;    // "wall_restitution"
  std::string name;       // the fitted parameter ("restitution", "factor", "onset_rh_percent")
  std::string config_key; // what it replaces in the config ("contact.particle_wall.restitution")
  bool per_rh = false;    // fitted at each humidity (water changes it) or once for the table
  bool log_scale = false; // interpolated and searched in log10
  // The bed's mechanics depends on the humidity (liquid bridges): its grid
  // is run at each of the table's humidities, and the parameter is an onset
  // humidity, fitted in steps between them.
  bool onset = false;
  double lower = 0.0, upper = 0.0;  // the range searched
  std::vector<double> grid;         // the nodes besides the config's value (not used for an onset)
  // What it does to the readings, for the reasoning ("a lower particle-wall
  // restitution ...").
  std::string signature;
  // The config's value on a bed, and the bed with the constant set to v.
  double (*value_of)(const DemBed& bed) = nullptr;
  void (*apply)(DemBed& bed, double v) = nullptr;
};

// wall_restitution (per humidity), particle_restitution, friction (a factor
// on both frictions) and capillary_bridges (the onset humidity).
const std::vector<MechanicsSpec>& MechanicsRegistry();
const MechanicsSpec* FindMechanics(std::string_view keyword);
// Throws tribo::ConfigError naming the registry for an unknown keyword.
void CheckMechanicsKeywords(const std::vector<std::string>& keywords, const std::string& what);

// One coupled DEM response a mechanics candidate needs: the bed of one bed
// condition at one node (and, for an onset, one humidity), at 1 eV.
struct MechanicsRun {
  std::size_t spec = 0;      // into MechanicsRegistry()
  std::size_t node = 0;      // into MechanicsGrid::nodes
  std::size_t humidity = 0;  // into MechanicsGrid::rh_percent (0 unless onset)
  BedCondition condition;
  double experiment_time_s = 0.0;
  DemBed bed;                // the config's bed with the constant set
  // For an onset: the humidity the bridges form at; else NaN (the run is
  // the humidity-independent baseline bed's).
  double rh_percent = std::numeric_limits<double>::quiet_NaN();
  std::string details;       // what makes the run, for its cache key ("mechanics wall_restitution 0.6")
};

// What one candidate needs: its nodes (the config's value among them for a
// constant; the onset humidities tried for an onset) and the responses per
// node, humidity and condition, filled by the caller from the runs.
struct MechanicsGrid {
  std::string keyword;
  double config_value = 0.0;          // the bed's own value (not used for an onset)
  std::vector<double> nodes;          // ascending
  std::size_t config_node = 0;        // the node of the config's value
  std::vector<double> rh_percent;     // for an onset: the table's humidities; else empty
  // response[node][humidity][condition]: q/m per eV of the config's packing
  // (humidity index 0 unless onset; for an onset node k, humidity h is the
  // bridged bed at h when h >= k).
  std::vector<std::vector<std::map<BedCondition, ChargingResponse>>> response;
  // The config's bed on the same packing (the baseline's node of an onset).
  std::map<BedCondition, ChargingResponse> config_response;
};

// The grid and the runs to fill it for one spec, for a table of these
// humidities and conditions (with the longest experiment time of each).
// The config's node is not among the runs: its response, the shift's
// reference, is the forward model's own run of the config's packing, which
// the caller puts in config_response. Throws ConfigError when the bed cannot take the constant (a capillary
// onset on a bed whose [contact.capillary] is already on, say).
MechanicsGrid PlanMechanicsGrid(const DemBed& bed, const MechanicsSpec& spec, const std::vector<double>& table_rh,
                                const std::map<BedCondition, double>& longest_time_s, std::vector<MechanicsRun>& runs);

// Puts the response of every run (from `respond`: the coupled DEM at 1 eV
// of run.bed, or the cache's copy) into its grid (the one of its keyword),
// and `config` (the config's bed on the same packing, per condition) into
// every grid's config_response. Throws InputError for a run no grid holds.
void FillMechanicsGrids(std::vector<MechanicsGrid>& grids, const std::vector<MechanicsRun>& runs,
                        const std::function<ChargingResponse(const MechanicsRun&)>& respond,
                        const std::map<BedCondition, ChargingResponse>& config);

// The coupled DEM's q/m per eV of one run (SimulateChargeSeries at 1 eV, at
// the run's humidity when it has one).
ChargingResponse SimulateMechanicsRun(const MechanicsRun& run,
                                      const std::function<void(std::int64_t, std::int64_t)>& progress = {});

// The capillary asperity height that puts the bridges' onset at rh_percent
// with the bed's other capillary constants (DESIGN.md 2.6: the Kelvin gap
// r_K (cos theta_1 + cos theta_2) equals it there).
double AsperityHeightForOnset_m(const dem::CapillaryOptions& options, double rh_percent);

}  // namespace tribo::calibration
