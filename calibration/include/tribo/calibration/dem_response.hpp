// The coupled-DEM forward model's runs (DESIGN.md sec. 3): for one bed
// condition (mass loading, vibration) the full simulation of dem_core is
// settled and vibrated at Delta phi = 1 eV, and q/m is sampled against
// experiment time (alpha times the vibration time). LinearResponseModel then
// scales it to any Delta phi; CheckLinearity says when that is exact.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "tribo/calibration/forward_model.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::calibration {

// The bed every condition starts from: a `tribocal simulate` config as read,
// with its mass loading, Delta phi and vibration time replaced per run.
struct DemBed {
  dem::SimulationOptions simulation;  // charging must be enabled
  dem::InsertionOptions insertion;    // count replaced from the mass loading (random insertion)
  double mean_sphere_mass_kg = 0.0;   // of the radius distribution, > 0
  double settle_time_s = 0.05;        // vibration off, >= 0
  double sample_interval_s = 4.0e-4;  // simulation time between q/m samples, > 0
  // Charge mechanisms beyond the baseline with their humidity laws
  // (charge_mechanisms.hpp), resolved at each run's humidity; they replace
  // simulation.charging.mechanisms. Only runs at a humidity (synthesize,
  // the fidelity check) take them: the linear response is the baseline's.
  std::vector<dem::MechanismSetting> mechanisms;
};

// The bed of a bed config (dem::ReadBedConfig) as the calibration runs it;
// `threads` replaces run.threads (0: all cores; in [0, 1024]). Throws
// tribo::ConfigError for threads outside that range.
DemBed BedFromConfig(const dem::BedConfig& config, std::optional<int> threads);

// Empty when q/m(t) of the bed is exactly proportional to Delta phi: charging
// on, no electrostatic force on the mechanics (it would make the trajectory
// depend on the charges), spheres inserted neutral and no charge mechanism
// beyond the baseline. Else the reason.
std::string CheckLinearity(const DemBed& bed);

// Number of spheres of `mass_loading_g` (the nearest integer, >= 1).
std::int64_t SpheresForMass(const DemBed& bed, double mass_loading_g);

// The simulation and insertion options of the run for `condition`: Delta
// phi 1 eV, the condition's vibration, the sphere count of its mass. Throws
// tribo::ConfigError, prefixed with the condition, when the bed cannot run
// it (so a caller can check every condition before simulating any).
struct ResponseRun {
  dem::SimulationOptions simulation;
  dem::InsertionOptions insertion;
};
// With a humidity, the run of a bed at that humidity instead: its mechanisms
// resolved there, and no linearity required.
ResponseRun PlanResponseRun(const DemBed& bed, const BedCondition& condition,
                            std::optional<double> rh_percent = std::nullopt);
// Everything a run can refuse, before it runs: PlanResponseRun, the number
// of steps experiment_time_s needs (at most 1e12), and the insertion of the
// spheres (random sequential addition; a bed too full for the insertion
// region fails here, not after other beds were simulated). Throws
// tribo::ConfigError prefixed with the condition.
void CheckResponseRun(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                      std::optional<double> rh_percent = std::nullopt);

// q/m against experiment time of one simulated bed.
struct ChargeSeries {
  std::vector<double> time_s;             // experiment time, ascending from 0
  std::vector<double> q_per_m_uC_per_kg;
};

// Settles and vibrates the bed of `condition` at `work_function_difference_eV`
// long enough to reach experiment_time_s, sampling q/m every
// bed.sample_interval_s of simulation time. progress(done, total) is called
// now and then with the steps done. Throws what PlanResponseRun throws, and
// tribo::ConfigError for a bed the simulation refuses (prefixed with the
// condition).
// At a humidity (rh_percent given) the bed's mechanisms act, resolved there.
// With `record`, the run also records its charge transfers and samples into
// it (Simulation::SetChargeRecord), for the reduced forward model.
ChargeSeries SimulateChargeSeries(const DemBed& bed, const BedCondition& condition, double work_function_difference_eV,
                                  double experiment_time_s, std::optional<double> rh_percent = std::nullopt,
                                  const std::function<void(std::int64_t, std::int64_t)>& progress = {},
                                  dem::ChargeRecord* record = nullptr);

// The run whose record is the initial charge's relaxation on the bed of
// `condition` (ReducedChargingModel): the bed's baseline run at Delta phi = 0
// with a uniform initial charge of kRelaxationCharge_uC_per_kg (no spread)
// and no other mechanism. With no electrostatic force the mechanics is the
// baseline run's, so the two records hold the same contacts; the charge
// dynamics is linear, so the charge's size is only a reference.
inline constexpr double kRelaxationCharge_uC_per_kg = -10.0;
ChargeSeries SimulateRelaxationRecord(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                                      const std::function<void(std::int64_t, std::int64_t)>& progress,
                                      dem::ChargeRecord* record);

// The same at 1 eV: the response LinearResponseModel scales.
ChargingResponse SimulateChargingResponse(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                                          const std::function<void(std::int64_t, std::int64_t)>& progress = {});

}  // namespace tribo::calibration
