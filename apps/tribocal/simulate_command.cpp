// The simulate subcommand: build the packing, settle, vibrate, sample, and
// write every result file atomically (staging folder, then rename).
#include "simulate_command.hpp"

#include <omp.h>
#include <sys/resource.h>
#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "progress.hpp"
#include "tribo/dem/charge_histogram.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/hdf5_output.hpp"
#include "tribo/dem/insertion.hpp"

namespace tribo::app {

namespace fs = std::filesystem;

namespace {

// A hidden folder inside the output folder that is removed unless committed.
class StagingFolder {
 public:
  explicit StagingFolder(const fs::path& target) : target_(target) {
    std::error_code ec;
    fs::create_directories(target_, ec);
    if (ec) Unwritable(ec.message());
    path_ = target_ / (".staging-" + std::to_string(getpid()));
    fs::remove_all(path_, ec);
    if (!fs::create_directory(path_, ec) || ec) Unwritable(ec ? ec.message() : "cannot create a folder in it");
    std::ofstream probe(path_ / "probe");
    if (!probe) {
      fs::remove_all(path_, ec);
      Unwritable("cannot create files in it");
    }
    probe.close();
    fs::remove(path_ / "probe", ec);
  }
  ~StagingFolder() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  fs::path File(const std::string& name) const { return path_ / name; }
  // Moves every staged file into the target folder (same file system: rename),
  // after removing `stale`: results of an earlier run that this run does not
  // replace and that would not match the new ones.
  void Commit(const std::vector<std::string>& stale = {}) {
    for (const auto& name : stale) {
      std::error_code ec;
      if (!fs::exists(path_ / name, ec)) fs::remove(target_ / name, ec);
    }
    for (const auto& entry : fs::directory_iterator(path_)) {
      fs::rename(entry.path(), target_ / entry.path().filename());
    }
  }

 private:
  [[noreturn]] void Unwritable(const std::string& why) const {
    throw InputError("output.directory '" + target_.string() + "' is not writable: " + why);
  }
  fs::path target_, path_;
};

long PeakRssKiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;
}

std::int64_t Steps(double time_s, double dt) { return std::llround(time_s / dt); }

// The shortest text that reads back as the same double, for the attributes.
std::string RoundTripText(double value) {
  char text[32];
  const auto result = std::to_chars(text, text + sizeof(text), value);
  return std::string(text, result.ptr);
}

void WritePlot(const StagingFolder& staging, bool charging) {
  const fs::path script = staging.File("bed.gnuplot");
  {
    std::ofstream g(script);
    // Columns by name, so the plot follows the CSV header.
    g << "set terminal pngcairo size 900,700 noenhanced\n"
      << "set output '" << staging.File("bed.png").string() << "'\n"
      << "set datafile separator ','\nset datafile columnheaders\n"
      << "set multiplot layout " << (charging ? 3 : 2)
      << ",1 title 'tribocal simulate: vibrated bed (container frame)'\n"
      << "set xlabel 'time t [s]'\nset grid\n"
      << "set ylabel 'centre-of-mass height [mm]'\n"
      << "plot '" << staging.File("timeseries.csv").string()
      << "' using 'time_s':(column('centre_of_mass_height_m')*1e3) with lines lw 1.5 title 'z_cm'\n"
      << "set ylabel 'kinetic energy (total) [J]'\nset logscale y\n"
      << "plot '" << staging.File("timeseries.csv").string()
      << "' using 'time_s':'translational_kinetic_energy_J' with lines lw 1.5 title 'translational', '' using 'time_s':'rotational_kinetic_energy_J' with lines lw 1.5 title 'rotational'\n";
    if (charging) {
      g << "unset logscale y\nset xlabel 'experiment time t_exp = alpha t_vib [s]'\n"
        << "set ylabel 'q/m [uC/kg]'\n"
        << "plot '" << staging.File("timeseries.csv").string()
        << "' using 'experiment_time_s':'q_per_m_uC_per_kg' with lines lw 1.5 title 'Faraday cup q/m'\n";
    }
    g << "unset multiplot\n";
  }
  const std::string command = "gnuplot '" + script.string() + "' > /dev/null 2>&1";
  const int status = std::system(command.c_str());
  std::error_code ec;
  fs::remove(script, ec);
  if (status != 0) {
    fs::remove(staging.File("bed.png"), ec);
    std::cerr << "tribocal: warning: gnuplot failed or is missing; bed.png not written\n";
  }
}

}  // namespace

SimulateReport RunSimulate(const SimulateConfig& config, const SimulateOverrides& overrides) {
  dem::SimulationOptions options = config.simulation;
  if (overrides.threads) {
    if (*overrides.threads < 0)
      throw ConfigError("--threads must be >= 0 (0: all cores); got " + std::to_string(*overrides.threads));
    options.num_threads = *overrides.threads == 0 ? omp_get_max_threads() : *overrides.threads;
  }
  const fs::path out_dir = overrides.output_directory.value_or(config.output.directory);

  // All inputs first: packing, then the simulation (which checks the time
  // step), then the output folder. Nothing is written before they pass.
  // Errors found here are located in the config by the key they name.
  dem::ParticleArrays particles;
  std::unique_ptr<dem::Simulation> simulation;
  try {
    if (config.insertion_method == "file") {
      try {
        particles = dem::ReadParticleFile(config.particle_file, config.radius_m,
                                          options.particle_material.density_kg_per_m3, &options.container);
      } catch (const InputError& e) {
        throw InputError(config.Where("insertion.file") + ": insertion.file: " + e.what());
      }
    } else {
      particles = dem::InsertRandomPacking(config.insertion, options.container,
                                           options.particle_material.density_kg_per_m3);
    }
    simulation = std::make_unique<dem::Simulation>(options, std::move(particles));
  } catch (const ConfigError& e) {
    throw ConfigError(config.Locate(e.what()));
  }
  dem::Simulation& sim = *simulation;
  std::optional<StagingFolder> staging_holder;
  try {
    staging_holder.emplace(out_dir);
  } catch (const InputError& e) {
    throw InputError(overrides.output_directory ? std::string("--output: ") + e.what() : config.Locate(e.what()));
  }
  StagingFolder& staging = *staging_holder;

  const double dt = options.time_step_s;
  const std::int64_t settle_steps = Steps(config.settle_time_s, dt);
  const std::int64_t vibration_steps = Steps(config.vibration_time_s, dt);
  const std::int64_t sample_every = std::max<std::int64_t>(1, Steps(config.output.sample_interval_s, dt));
  const std::int64_t snapshot_every =
      config.output.snapshot_interval_s > 0 ? std::max<std::int64_t>(1, Steps(config.output.snapshot_interval_s, dt)) : 0;
  const std::int64_t total_steps = settle_steps + vibration_steps;

  // What the inputs became: the bed's mass, and Delta phi (from the RH curve
  // when the config gives a relative humidity).
  const std::size_t num_particles = sim.particles().size();
  const double loaded_mass_kg = sim.particles().TotalMass_kg();
  const double mean_sphere_mass_kg =
      config.insertion_method == "random" ? config.mean_sphere_mass_kg : loaded_mass_kg / num_particles;
  const auto& charging = options.charging;
  dem::RunAttributes attributes = config.attributes;
  attributes.emplace_back("tribocal.threads", std::to_string(options.num_threads));
  attributes.emplace_back("tribocal.frame", "container frame; z_c(t) = A sin(omega t_vib), t_vib from the end of settling");
  attributes.emplace_back("tribocal.particle_count", std::to_string(num_particles));
  attributes.emplace_back("tribocal.mean_sphere_mass_kg", RoundTripText(mean_sphere_mass_kg));
  attributes.emplace_back("tribocal.loaded_mass_g", RoundTripText(1e3 * loaded_mass_kg));
  if (charging.enabled) {
    attributes.emplace_back("tribocal.work_function_difference_eV", RoundTripText(charging.work_function_difference_eV));
    if (config.relative_humidity_percent)
      attributes.emplace_back("tribocal.relative_humidity_percent", RoundTripText(*config.relative_humidity_percent));
    attributes.emplace_back("tribocal.work_function_difference_source",
                            config.relative_humidity_percent
                                ? "charging.humidity_curve at charging.relative_humidity_percent (piecewise linear)"
                                : "charging.work_function_difference_eV");
  }
  // Charge histogram edges (charging runs): fixed for the whole run, so the
  // frames compare bin by bin.
  double saturation_charge_C = 0.0, histogram_limit_C = 0.0;
  if (charging.enabled) {
    const double max_radius_m = sim.particles().MaxRadius_m();
    saturation_charge_C = dem::SaturationCharge_C(charging, max_radius_m);
    histogram_limit_C = config.output.charge_histogram_limit_C > 0.0
                            ? config.output.charge_histogram_limit_C
                            : dem::DefaultChargeHistogramLimit_C(charging, max_radius_m);
  }

  std::vector<dem::BedDiagnostics> samples;
  samples.push_back(sim.Diagnostics());
  dem::SnapshotWriter snapshots(staging.File("snapshots.h5").string(), staging.File("snapshots.xmf").string(),
                                attributes);
  std::optional<dem::ChargeMapWriter> charge_maps;
  if (charging.enabled)
    charge_maps.emplace(staging.File("charge.h5").string(), attributes, sim,
                        dem::SymmetricChargeBinEdges_C(histogram_limit_C, config.output.charge_histogram_bins));
  // Charge maps go with every snapshot, and at the end of a run without snapshots.
  auto write_frame = [&](bool last_step) {
    if (snapshot_every) snapshots.Write(sim);
    if (charge_maps && (snapshot_every || last_step)) charge_maps->Write(sim);
  };
  if (snapshot_every || total_steps == 0) write_frame(total_steps == 0);

  ProgressBar bar("simulate", static_cast<double>(total_steps), overrides.progress);
  SimulateReport report;
  long builds_before_vibration = 0;
  using Clock = std::chrono::steady_clock;
  auto phase_start = Clock::now();
  for (std::int64_t step = 1; step <= total_steps; ++step) {
    if (step == settle_steps + 1) {
      report.settle_wall_s = std::chrono::duration<double>(Clock::now() - phase_start).count();
      builds_before_vibration = sim.neighbor_list().builds();
      sim.SetVibration(true);
      phase_start = Clock::now();
    }
    sim.Step();
    const bool sample = step % sample_every == 0 || step == total_steps;
    const bool frame = step == total_steps || (snapshot_every && step % snapshot_every == 0);
    if (sample || frame) sim.CommitChargeTransfers();  // charges as of this step
    if (sample) samples.push_back(sim.Diagnostics());
    if (frame) write_frame(step == total_steps);
    if (step % 500 == 0) bar.Update(static_cast<double>(step));
  }
  if (settle_steps == total_steps) {
    report.settle_wall_s = std::chrono::duration<double>(Clock::now() - phase_start).count();
    builds_before_vibration = sim.neighbor_list().builds();
  } else {
    report.vibration_wall_s = std::chrono::duration<double>(Clock::now() - phase_start).count();
  }
  bar.Update(static_cast<double>(total_steps));
  bar.Finish();
  snapshots.Close();
  if (charge_maps) charge_maps->Close();

  report.output_directory = out_dir.string();
  report.num_particles = static_cast<long>(sim.particles().size());
  report.settle_steps = settle_steps;
  report.vibration_steps = vibration_steps;
  report.particle_steps_per_s =
      report.vibration_wall_s > 0 ? static_cast<double>(report.num_particles) * vibration_steps / report.vibration_wall_s : 0.0;
  report.neighbor_builds_vibration = sim.neighbor_list().builds() - builds_before_vibration;
  report.memory_bytes = sim.MemoryBytes();
  report.peak_rss_kib = PeakRssKiB();

  dem::WriteTimeSeriesHdf5(staging.File("timeseries.h5").string(), samples, sim.particles().size(), attributes);
  dem::WriteTimeSeriesCsv(staging.File("timeseries.csv").string(), samples);

  const dem::BedDiagnostics last = samples.back();
  for (const auto& d : samples) {
    if (!std::isfinite(d.centre_of_mass_height_m) || !std::isfinite(d.translational_kinetic_energy_J) ||
        !std::isfinite(d.rotational_kinetic_energy_J) || !std::isfinite(d.particle_charge_C) ||
        !std::isfinite(d.wall_charge_C)) {
      throw NumericalError("the bed state became non-finite by t = " + std::to_string(d.time_s) +
                           " s (overlapping or escaping spheres?); no results written");
    }
  }
  nlohmann::json summary = {
      {"config", config.source_path},
      {"num_particles", report.num_particles},
      {"threads", options.num_threads},
      {"time_step_s", dt},
      {"settle_steps", settle_steps},
      {"vibration_steps", vibration_steps},
      {"settle_wall_s", report.settle_wall_s},
      {"vibration_wall_s", report.vibration_wall_s},
      {"particle_steps_per_s", report.particle_steps_per_s},
      {"neighbor_builds_vibration", report.neighbor_builds_vibration},
      {"memory_bytes", report.memory_bytes},
      {"peak_rss_kib", report.peak_rss_kib},
      {"vibration_intensity_Gamma", options.vibration.Intensity(options.gravity_m_per_s2)},
      // nominal = count x mean sphere mass of the radius distribution; loaded =
      // the sum of the inserted spheres' masses (equal for a monodisperse bed).
      {"particles",
       {{"count", report.num_particles},
        {"mass_loading_g", config.mass_loading_g ? nlohmann::json(*config.mass_loading_g) : nlohmann::json()},
        {"mean_sphere_mass_kg", mean_sphere_mass_kg},
        {"nominal_mass_g", 1e3 * mean_sphere_mass_kg * static_cast<double>(num_particles)},
        {"loaded_mass_g", 1e3 * loaded_mass_kg}}},
      {"final",
       {{"time_s", last.time_s},
        {"centre_of_mass_height_m", last.centre_of_mass_height_m},
        {"translational_kinetic_energy_J", last.translational_kinetic_energy_J},
        {"rotational_kinetic_energy_J", last.rotational_kinetic_energy_J},
        {"base_contacts", last.wall_contacts[0]},
        {"lid_contacts", last.wall_contacts[1]},
        {"side_contacts", last.wall_contacts[2]},
        {"particle_contacts", last.particle_contacts},
        {"particle_impacts_total", last.collisions.particle_impacts},
        {"wall_impacts_total", last.collisions.wall_impacts[0] + last.collisions.wall_impacts[1] +
                                   last.collisions.wall_impacts[2]},
        {"max_impact_speed_m_per_s", last.collisions.max_impact_speed_m_per_s},
        {"experiment_time_s", last.experiment_time_s},
        {"q_per_m_uC_per_kg", last.charge_per_mass_uC_per_kg},
        {"particle_charge_C", last.particle_charge_C},
        {"wall_charge_C", last.wall_charge_C}}},
  };
  if (charging.enabled) {
    summary["charging"] = {
        {"relative_humidity_percent",
         config.relative_humidity_percent ? nlohmann::json(*config.relative_humidity_percent) : nlohmann::json()},
        {"work_function_difference_eV", charging.work_function_difference_eV},
        {"work_function_difference_source",
         config.relative_humidity_percent ? "charging.humidity_curve" : "charging.work_function_difference_eV"},
        {"saturation_charge_C", saturation_charge_C},
        {"charge_histogram_bins", config.output.charge_histogram_bins},
        {"charge_histogram_limit_C", histogram_limit_C},
        {"charge_map_frames", charge_maps ? charge_maps->count() : 0},
    };
  }
  {
    std::ofstream j(staging.File("summary.json"));
    j << summary.dump(2) << "\n";
    if (!j) throw InputError(staging.File("summary.json").string() + ": write failed");
  }
  if (config.output.plot && overrides.plot) WritePlot(staging, options.charging.enabled);
  if (last.collisions.max_impact_speed_m_per_s > options.max_impact_speed_m_per_s) {
    std::cerr << "tribocal: warning: an impact at " << last.collisions.max_impact_speed_m_per_s
              << " m/s exceeded run.max_impact_speed_m_per_s = " << options.max_impact_speed_m_per_s
              << "; the time-step check assumed the lower speed\n";
  }
  // A mechanics-only run in the folder of an earlier charging run: that run's
  // charge maps would sit beside time series they do not belong to.
  staging.Commit({"charge.h5"});
  return report;
}

}  // namespace tribo::app
