// The coupled-DEM runs of the forward model: the bed of a config, the run per
// bed condition, and its q/m series and charge records (dem_response.hpp).
#include "tribo/calibration/dem_response.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

std::string CheckLinearity(const DemBed& bed) {
  const auto& c = bed.simulation.charging;
  if (!c.enabled) return "charging.enabled is false: the bed moves no charge";
  if (c.electrostatic_forces)
    return "charging.electrostatic_forces is true: charges then act on the motion, and q/m is no longer "
           "proportional to Delta phi";
  if (bed.simulation.capillary.enabled)
    return "contact.capillary is on: the bed's mechanics then depend on the humidity, and one record of its "
           "contacts cannot serve every humidity";
  if (!bed.mechanisms.empty() || !c.mechanisms.empty())
    return "the bed has charge mechanisms beyond the baseline ([charging." +
           (bed.mechanisms.empty() ? std::string(c.mechanisms[0]->keyword()) : bed.mechanisms[0].keyword) +
           "]): the linear response in Delta phi is the baseline's";
  return "";
}

std::int64_t SpheresForMass(const DemBed& bed, double mass_loading_g) {
  return std::max<std::int64_t>(1, std::llround(1e-3 * mass_loading_g / bed.mean_sphere_mass_kg));
}

namespace {
std::string Describe(const BedCondition& condition) { return "bed of " + condition.Describe(); }
}  // namespace

namespace {
// Bed runs longer than this many steps are refused before they start.
constexpr double kMaxSteps = 1e12;

std::int64_t SamplesFor(const DemBed& bed, const dem::SimulationOptions& options, double experiment_time_s,
                        const std::string& where) {
  const double dt = options.time_step_s;
  const auto sample_every = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::llround(bed.sample_interval_s / dt)));
  const double alpha = options.charging.acceleration;
  const double steps = experiment_time_s / alpha / dt;
  if (!(steps <= kMaxSteps))
    throw ConfigError(where + ": an experiment time of " + RoundTripText(experiment_time_s) + " s needs " +
                      RoundTripText(steps) + " steps of " + RoundTripText(dt) + " s at alpha = " + RoundTripText(alpha) +
                      "; at most 1e12");
  auto time_of = [&](std::int64_t samples) {
    return alpha * (static_cast<double>(samples * sample_every) * dt);
  };
  auto samples = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil(steps / static_cast<double>(sample_every))));
  while (samples > 1 && time_of(samples - 1) >= experiment_time_s) --samples;
  while (time_of(samples) < experiment_time_s) ++samples;
  return samples;
}
}  // namespace

ResponseRun PlanResponseRun(const DemBed& bed, const BedCondition& condition, std::optional<double> rh_percent) {
  const std::string where = Describe(condition);
  if (!rh_percent) {
    if (const std::string why = CheckLinearity(bed); !why.empty()) throw ConfigError(where + ": " + why);
  } else if (!bed.simulation.charging.enabled) {
    throw ConfigError(where + ": charging.enabled is false: the bed moves no charge");
  }
  if (!(bed.mean_sphere_mass_kg > 0.0) || !(bed.sample_interval_s > 0.0) || !(bed.settle_time_s >= 0.0))
    throw ConfigError(where + ": the bed needs a sphere mass > 0, a sample interval > 0 and a settling time >= 0");
  ResponseRun run{bed.simulation, bed.insertion};
  run.simulation.charging.work_function_difference_eV = 1.0;
  if (rh_percent) {
    run.simulation.relative_humidity_percent = *rh_percent;  // the humidity the capillary bridges see
    try {
      run.simulation.charging.mechanisms = dem::MakeSubModels(bed.mechanisms, *rh_percent);
    } catch (const ConfigError& e) {
      throw ConfigError(where + " at RH " + RoundTripText(*rh_percent) + " %: " + e.what());
    }
  }
  if (condition.frequency_hz > 0.0) run.simulation.vibration.frequency_Hz = condition.frequency_hz;
  if (condition.amplitude_mm > 0.0) run.simulation.vibration.amplitude_m = 1e-3 * condition.amplitude_mm;
  run.insertion.count = SpheresForMass(bed, condition.mass_loading_g);
  run.insertion.max_attempts = std::max(run.insertion.max_attempts, run.insertion.count);
  std::string invalid = run.simulation.Validate();
  if (invalid.empty()) invalid = run.insertion.Validate(run.simulation.container);
  if (!invalid.empty())
    throw ConfigError(where + " (" + std::to_string(run.insertion.count) + " spheres): " + invalid);
  return run;
}

void CheckResponseRun(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                      std::optional<double> rh_percent) {
  const ResponseRun run = PlanResponseRun(bed, condition, rh_percent);
  SamplesFor(bed, run.simulation, experiment_time_s, Describe(condition));
  try {
    dem::InsertRandomPacking(run.insertion, run.simulation.container, run.simulation.particle_material.density_kg_per_m3);
  } catch (const std::runtime_error& e) {
    throw ConfigError(Describe(condition) + " (" + std::to_string(run.insertion.count) + " spheres): " + e.what());
  }
}

ChargeSeries SimulateRelaxationRecord(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                                      const std::function<void(std::int64_t, std::int64_t)>& progress,
                                      dem::ChargeRecord* record) {
  if (const std::string why = CheckLinearity(bed); !why.empty()) throw ConfigError(Describe(condition) + ": " + why);
  DemBed relaxing = bed;
  relaxing.mechanisms = {dem::MechanismSetting{"initial_charge",
                                               {dem::HumidityDependent::Constant(kRelaxationCharge_uC_per_kg),
                                                dem::HumidityDependent::Constant(0.0), dem::HumidityDependent::Constant(1.0)}}};
  // The humidity only resolves the (constant) setting.
  return SimulateChargeSeries(relaxing, condition, 0.0, experiment_time_s, 50.0, progress, record);
}

ChargeSeries SimulateChargeSeries(const DemBed& bed, const BedCondition& condition, double work_function_difference_eV,
                                  double experiment_time_s, std::optional<double> rh_percent,
                                  const std::function<void(std::int64_t, std::int64_t)>& progress,
                                  dem::ChargeRecord* record) {
  ResponseRun run = PlanResponseRun(bed, condition, rh_percent);
  run.simulation.charging.work_function_difference_eV = work_function_difference_eV;
  const dem::SimulationOptions& options = run.simulation;
  if (!(experiment_time_s >= 0.0) || !std::isfinite(experiment_time_s))
    throw ConfigError(Describe(condition) + ": the experiment time must be finite and >= 0; got " +
                      std::to_string(experiment_time_s));
  const double dt = options.time_step_s;
  auto steps = [dt](double t) { return static_cast<std::int64_t>(std::llround(t / dt)); };
  const std::int64_t settle_steps = steps(bed.settle_time_s);
  const std::int64_t sample_every = std::max<std::int64_t>(1, steps(bed.sample_interval_s));
  // Whole samples, the last at or beyond experiment_time_s, with the time
  // computed as Simulation::Diagnostics computes it (alpha (n dt)).
  const std::int64_t samples = SamplesFor(bed, options, experiment_time_s, Describe(condition));
  const std::int64_t vibration_steps = samples * sample_every;

  std::unique_ptr<dem::Simulation> sim;
  try {
    sim = std::make_unique<dem::Simulation>(
        options, dem::InsertRandomPacking(run.insertion, options.container, options.particle_material.density_kg_per_m3));
  } catch (const ConfigError& e) {
    throw ConfigError(Describe(condition) + " (" + std::to_string(run.insertion.count) + " spheres): " + e.what());
  }
  if (record) {
    *record = dem::ChargeRecord{};
    sim->SetChargeRecord(record);
  }
  // Stepped as `tribocal simulate` steps: charges committed at the samples.
  const std::int64_t total = settle_steps + vibration_steps;
  const std::int64_t tell_every = std::max<std::int64_t>(1, total / 50);
  ChargeSeries response;
  for (std::int64_t step = 1; step <= total; ++step) {
    if (step == settle_steps + 1) {
      sim->SetVibration(true);
      const dem::BedDiagnostics start = sim->Diagnostics();
      sim->RecordSample();
      response.time_s.push_back(start.experiment_time_s);
      response.q_per_m_uC_per_kg.push_back(start.charge_per_mass_uC_per_kg);
    }
    sim->Step();
    if (step > settle_steps && (step - settle_steps) % sample_every == 0) {
      sim->CommitChargeTransfers();
      sim->RecordSample();
      const dem::BedDiagnostics d = sim->Diagnostics();
      response.time_s.push_back(d.experiment_time_s);
      response.q_per_m_uC_per_kg.push_back(d.charge_per_mass_uC_per_kg);
    }
    if (progress && (step % tell_every == 0 || step == total)) progress(step, total);
  }
  return response;
}

ChargingResponse SimulateChargingResponse(const DemBed& bed, const BedCondition& condition, double experiment_time_s,
                                          const std::function<void(std::int64_t, std::int64_t)>& progress) {
  ChargeSeries at_1_eV = SimulateChargeSeries(bed, condition, 1.0, experiment_time_s, std::nullopt, progress);
  return {std::move(at_1_eV.time_s), std::move(at_1_eV.q_per_m_uC_per_kg)};
}

DemBed BedFromConfig(const dem::BedConfig& config, std::optional<int> threads) {
  DemBed bed;
  bed.simulation = config.simulation;
  if (threads) {
    if (*threads < 0 || *threads > 1024)
      throw ConfigError("--threads must be in [0, 1024] (0: all cores); got " + std::to_string(*threads));
    bed.simulation.num_threads = *threads == 0 ? omp_get_max_threads() : *threads;
  }
  bed.insertion = config.insertion;
  bed.mean_sphere_mass_kg = config.mean_sphere_mass_kg;
  bed.settle_time_s = config.settle_time_s;
  bed.sample_interval_s = config.output.sample_interval_s;
  // The mechanisms travel with their humidity laws, resolved per run.
  bed.mechanisms = config.mechanisms;
  bed.simulation.charging.mechanisms.clear();
  return bed;
}

}  // namespace tribo::calibration
