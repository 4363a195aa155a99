// The simulate subcommand: build the packing, settle, vibrate, sample, and
// write every result file atomically (run folder OUT/.partial, then rename), with checkpoints and resume.
#include "simulate_command.hpp"

#include <fcntl.h>
#include <omp.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <unistd.h>

#include <csignal>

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
#include <sstream>
#include <type_traits>
#include <vector>

#include "output_folder.hpp"
#include "plots.hpp"
#include "progress.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/charge_histogram.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/hdf5_output.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/state_archive.hpp"

namespace tribo::app {

namespace fs = std::filesystem;

namespace {

// OUT/.partial, the run folder: the checkpoint, the frames written so far
// (one small file each, so a killed run never leaves a torn one behind that
// a checkpoint counts) and, in the output folder's staging folder out/, the
// result files before Commit moves them into OUT. A lock file keeps a second
// run out; the "committing" marker of a Commit under way is finished by the
// next run into OUT before anything else. Removed by the destructor after
// Commit, and without it unless Keep() was called (an interrupted run, or a
// failure after a checkpoint) or the folder holds the checkpoint being resumed.
class RunFolder {
 public:
  // `outputs`: the result names an earlier run may have left that this one
  // might not write (OutputFolder::Commit removes those it did not).
  RunFolder(const fs::path& target, bool resume, std::vector<std::string> outputs)
      : target_(target), path_(target / ".partial") {
    std::error_code ec;
    fs::create_directories(path_, ec);
    if (ec) Unwritable(ec.message());
    lock_fd_ = ::open((path_ / "lock").c_str(), O_CREAT | O_RDWR, 0644);
    if (lock_fd_ < 0) Unwritable("cannot create files in it");
    if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(lock_fd_);
      lock_fd_ = -1;
      throw InputError("output.directory '" + target_.string() + "' is in use by another tribocal run (" +
                       (path_ / "lock").string() + " is locked)");
    }
    if (OutputFolder::FinishInterruptedCommit(target_, kResults, [&] { RunDone(); })) {
      finished_earlier_commit_ = true;
      std::cerr << "tribocal: note: finished moving the results of a run into " << target_.string()
                << " that was stopped while moving them\n";
    }
    const bool had_checkpoint = fs::exists(path_ / kCheckpoint, ec);
    if (had_checkpoint && !resume)  // an interrupted run's work: never removed here
      throw InputError("output.directory '" + target_.string() + "' holds the checkpoint of an interrupted run (" +
                       (path_ / kCheckpoint).string() +
                       "): continue it with --resume, or delete that folder to start afresh");
    resuming_ = resume && had_checkpoint;
    // The frames of a run without a checkpoint are made anew, as the staged
    // results always are (a killed run's half-written ones).
    if (!resuming_) {
      fs::remove_all(path_ / "frames", ec);
      fs::create_directories(path_ / "frames", ec);
      if (ec) Unwritable(ec.message());
    }
    try {
      results_.emplace(target_, std::move(outputs), kResults);
    } catch (const InputError&) {
      Unwritable("cannot create files in it");
    }
  }
  ~RunFolder() {
    if (lock_fd_ >= 0) ::close(lock_fd_);
    std::error_code ec;
    if (committed_ || !(keep_ || resuming_)) fs::remove_all(path_, ec);
  }
  RunFolder(const RunFolder&) = delete;
  RunFolder& operator=(const RunFolder&) = delete;

  bool resuming() const { return resuming_; }
  // This run found a Commit of an earlier one under way and finished it.
  bool finished_earlier_commit() const { return finished_earlier_commit_; }
  void Keep() { keep_ = true; }
  fs::path path() const { return path_; }
  fs::path File(const std::string& name) const { return results_->File(name); }
  fs::path Checkpoint() const { return path_ / kCheckpoint; }
  fs::path Frame(const char* kind, long k) const {
    char name[64];
    std::snprintf(name, sizeof(name), "%s_%06ld.h5", kind, k);
    return path_ / "frames" / name;
  }
  // Moves every result file into the target folder; the checkpoint and the
  // frames are done with once they are in place.
  void Commit() {
    results_->Commit([&] { RunDone(); });
    committed_ = true;
  }

 private:
  static constexpr const char* kCheckpoint = "checkpoint.h5";
  // The results are staged in .partial/out, which goes (or stays) with .partial.
  static inline const OutputFolder::Layout kResults{".partial/out", ".partial/committing", true, false, false};
  void RunDone() {
    std::error_code ec;
    fs::remove(path_ / kCheckpoint, ec);
    fs::remove_all(path_ / "frames", ec);
  }
  [[noreturn]] void Unwritable(const std::string& why) {
    throw InputError("output.directory '" + target_.string() + "' is not writable: " + why);
  }
  fs::path target_, path_;
  int lock_fd_ = -1;
  bool keep_ = false, resuming_ = false, committed_ = false, finished_earlier_commit_ = false;
  std::optional<OutputFolder> results_;  // OUT/.partial/out
};

// SIGINT / SIGTERM during the steps: the loop checkpoints at the next sample.
volatile std::sig_atomic_t g_stop_signal = 0;
// A second one ends the process at once (no checkpoint), as without the handler.
extern "C" void OnStopSignal(int signal) {
  if (g_stop_signal != 0) {
    std::signal(signal, SIG_DFL);
    std::raise(signal);
    return;
  }
  g_stop_signal = signal;
}

// Installs OnStopSignal for SIGINT and SIGTERM while it lives.
class StopSignals {
 public:
  StopSignals() {
    g_stop_signal = 0;
    struct sigaction action {};
    action.sa_handler = OnStopSignal;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &old_int_);
    sigaction(SIGTERM, &action, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {}, old_term_ {};
};

// The time series so far, as columns (checkpoints).
template <class Visitor>
void VisitSamples(Visitor& v, std::vector<dem::BedDiagnostics>& samples) {
  using D = dem::BedDiagnostics;
  const std::pair<const char*, double D::*> reals[] = {
      {"time_s", &D::time_s},
      {"vibration_time_s", &D::vibration_time_s},
      {"centre_of_mass_height_m", &D::centre_of_mass_height_m},
      {"translational_kinetic_energy_J", &D::translational_kinetic_energy_J},
      {"rotational_kinetic_energy_J", &D::rotational_kinetic_energy_J},
      {"experiment_time_s", &D::experiment_time_s},
      {"particle_charge_C", &D::particle_charge_C},
      {"wall_charge_C", &D::wall_charge_C},
      {"collected_charge_C", &D::collected_charge_C},
      {"collected_mass_kg", &D::collected_mass_kg},
      {"charge_per_mass_uC_per_kg", &D::charge_per_mass_uC_per_kg}};
  std::int64_t count = static_cast<std::int64_t>(samples.size());
  v("count", count);
  if constexpr (Visitor::kLoading) samples.assign(static_cast<std::size_t>(count), D{});
  const std::size_t n = samples.size();
  auto column = [&](const std::string& name, auto get, auto set) {
    std::vector<std::remove_cvref_t<decltype(get(samples[0]))>> values;
    if constexpr (!Visitor::kLoading)
      for (const D& d : samples) values.push_back(get(d));
    v(name, values);
    if constexpr (Visitor::kLoading) {
      v.Expect(name, values.size(), n);
      for (std::size_t k = 0; k < n; ++k) set(samples[k], values[k]);
    }
  };
  if (n == 0 && Visitor::kLoading) return;
  for (const auto& [name, member] : reals)
    column(name, [m = member](const D& d) { return d.*m; }, [m = member](D& d, double x) { d.*m = x; });
  {
    using L = dem::ChargeLedger;
    const std::pair<const char*, double L::*> ledger[] = {{"ledger_initial_C", &L::initial_C},
                                                         {"ledger_leaked_C", &L::leaked_C},
                                                         {"ledger_wall_relaxed_C", &L::wall_relaxed_C},
                                                         {"ledger_discharged_C", &L::discharged_C},
                                                         {"ledger_grounded_C", &L::grounded_C}};
    for (const auto& [name, member] : ledger)
      column(name, [m = member](const D& d) { return d.charge_ledger.*m; },
             [m = member](D& d, double x) { d.charge_ledger.*m = x; });
  }
  column("held_on_wall", [](const D& d) { return std::int64_t{d.held_on_wall}; },
         [](D& d, std::int64_t x) { d.held_on_wall = static_cast<int>(x); });
  column("wall_bridges", [](const D& d) { return std::int64_t{d.wall_bridges}; },
         [](D& d, std::int64_t x) { d.wall_bridges = static_cast<int>(x); });
  column("stretched_wall_bridges", [](const D& d) { return std::int64_t{d.stretched_wall_bridges}; },
         [](D& d, std::int64_t x) { d.stretched_wall_bridges = static_cast<int>(x); });
  column("particle_contacts", [](const D& d) { return std::int64_t{d.particle_contacts}; },
         [](D& d, std::int64_t x) { d.particle_contacts = static_cast<int>(x); });
  column("charge_transfers", [](const D& d) { return d.charge_transfers; },
         [](D& d, std::int64_t x) { d.charge_transfers = x; });
  column("particle_impacts", [](const D& d) { return d.collisions.particle_impacts; },
         [](D& d, std::int64_t x) { d.collisions.particle_impacts = x; });
  column("wall_impact_speed_sum_m_per_s", [](const D& d) { return d.collisions.wall_impact_speed_sum_m_per_s; },
         [](D& d, double x) { d.collisions.wall_impact_speed_sum_m_per_s = x; });
  column("max_impact_speed_m_per_s", [](const D& d) { return d.collisions.max_impact_speed_m_per_s; },
         [](D& d, double x) { d.collisions.max_impact_speed_m_per_s = x; });
  for (int w = 0; w < dem::kNumWalls; ++w) {
    column("wall_contacts_" + std::to_string(w), [w](const D& d) { return std::int64_t{d.wall_contacts[w]}; },
           [w](D& d, std::int64_t x) { d.wall_contacts[w] = static_cast<int>(x); });
    column("wall_impacts_" + std::to_string(w), [w](const D& d) { return d.collisions.wall_impacts[w]; },
           [w](D& d, std::int64_t x) { d.collisions.wall_impacts[w] = x; });
  }
}

// What a checkpoint holds besides the simulation.
struct RunProgress {
  std::int64_t step = 0;                 // steps done
  double settle_wall_s = 0.0;            // wall time of the settling so far
  double vibration_wall_s = 0.0;         // of the vibration phase so far
  std::int64_t builds_before_vibration = 0;
  std::int64_t snapshot_frames = 0, charge_map_frames = 0;
  template <class Visitor>
  void VisitState(Visitor& v) {
    v("step", step);
    v("settle_wall_s", settle_wall_s);
    v("vibration_wall_s", vibration_wall_s);
    v("builds_before_vibration", builds_before_vibration);
    v("snapshot_frames", snapshot_frames);
    v("charge_map_frames", charge_map_frames);
  }
};

long PeakRssKiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;
}

std::int64_t Steps(double time_s, double dt) { return std::llround(time_s / dt); }

void WritePlot(const RunFolder& staging, bool charging) {
  const fs::path script = staging.File("bed.gnuplot");
  {
    std::ofstream g(script);
    // Columns by name, so the plot follows the CSV header.
    g << "set terminal pngcairo size 900,700 noenhanced\n"
      << "set output '" << staging.File("bed.png").string() << "'\n"
      << "set datafile separator ','\nset datafile columnheaders\n"
      << "set multiplot layout " << (charging ? 3 : 2)
      << ",1 title 'tribocal simulate: vibrated bed (container frame)'\n"
      << "set xlabel 'simulated time t [s]'\nset grid\n"
      // Legends beside the panels, not over the curves; the time axis ends where the run ends.
      << "set key outside right top\nset autoscale xfix\nset offsets 0, 0, graph 0.05, graph 0.05\n"
      << "set lmargin at screen 0.11\nset rmargin at screen 0.76\n"  // the panels' axes aligned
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
  RunGnuplot(script, staging.File("bed.png"), "bed.png");
}

}  // namespace

SimulateReport RunSimulate(const dem::BedConfig& config, const SimulateOverrides& overrides) {
  // From here on SIGINT/SIGTERM stop the run at its next sample, with a checkpoint.
  StopSignals stop_signals;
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
  std::optional<RunFolder> staging_holder;
  try {
    staging_holder.emplace(out_dir, overrides.resume, std::vector<std::string>{"charge.h5"});
  } catch (const InputError& e) {
    throw InputError(overrides.output_directory ? std::string("--output: ") + e.what() : config.Locate(e.what()));
  }
  RunFolder& staging = *staging_holder;
  SimulateReport report;
  if (staging.finished_earlier_commit() && overrides.resume) {
    // The run to resume had ended; only the moving of its results was left.
    report.output_directory = out_dir.string();
    report.already_complete = true;
    return report;
  }
  // A run that fails once a checkpoint exists keeps it (and says so): the
  // failure may be the machine's, not the run's.
  bool interrupted = false;
  struct KeepOnFailure {
    RunFolder& folder;
    const SimulateReport& report;
    const bool& interrupted;
    int exceptions = std::uncaught_exceptions();
    ~KeepOnFailure() {
      if (std::uncaught_exceptions() <= exceptions || interrupted) return;
      if (!folder.resuming() && report.checkpoints_written == 0) return;
      folder.Keep();
      std::cerr << "tribocal: note: the run folder " << folder.path().string()
                << " keeps its checkpoint: --resume goes on from it, or delete the folder to start afresh\n";
    }
  } keep_on_failure{staging, report, interrupted};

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
  attributes.emplace_back("tribocal.mean_sphere_mass_kg", calibration::RoundTripText(mean_sphere_mass_kg));
  attributes.emplace_back("tribocal.loaded_mass_g", calibration::RoundTripText(1e3 * loaded_mass_kg));
  if (charging.enabled) {
    attributes.emplace_back("tribocal.work_function_difference_eV", calibration::RoundTripText(charging.work_function_difference_eV));
    if (config.relative_humidity_percent)
      attributes.emplace_back("tribocal.relative_humidity_percent", calibration::RoundTripText(*config.relative_humidity_percent));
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

  // The checkpoint names what it belongs to: the config as written and the
  // thread count (the force sums' order, hence the bits, depend on it).
  const std::string& config_text = config.source_text;
  std::vector<dem::BedDiagnostics> samples;
  RunProgress progress;
  if (staging.resuming()) {
    const fs::path file = staging.Checkpoint();
    std::vector<std::pair<std::string, std::string>> saved_attributes;
    const dem::StateArchive archive = dem::ReadStateArchive(file.string(), &saved_attributes, "checkpoint");
    auto saved = [&](const std::string& key) {
      for (const auto& [k, v] : saved_attributes)
        if (k == key) return v;
      return std::string();
    };
    if (saved("tribocal.config_text") != config_text)
      throw InputError(file.string() + ": the checkpoint was made with another text of " + config.source_path +
                       "; resume with the config as it was, or delete " + file.parent_path().string() +
                       " to start afresh");
    if (saved("tribocal.threads") != std::to_string(options.num_threads))
      throw InputError(file.string() + ": the checkpoint was made with " + saved("tribocal.threads") +
                       " thread(s) and this run has " + std::to_string(options.num_threads) +
                       "; resume with --threads " + saved("tribocal.threads") + " (the bits depend on it)");
    sim.RestoreState(archive);
    dem::StateLoader run(archive, "run/");
    progress.VisitState(run);
    auto series = run.Nested("samples");
    VisitSamples(series, samples);
    if (progress.step < 0 || progress.step > total_steps || samples.empty())
      throw InputError(file.string() + ": run/step is " + std::to_string(progress.step) + ", outside [0, " +
                       std::to_string(total_steps) + "] of this config (or no samples)");
    // The frames the checkpoint counts must all be there (they are read only at the end).
    for (const auto& [kind, count] : {std::pair{"snapshot", progress.snapshot_frames},
                                      std::pair{"charge", progress.charge_map_frames}})
      for (long k = 0; k < count; ++k)
        if (std::error_code ec; !fs::exists(staging.Frame(kind, k), ec))
          throw InputError(file.string() + ": the run folder lacks " + staging.Frame(kind, k).string() +
                           ", one of the " + std::to_string(count) + " " + kind +
                           " frames the checkpoint counts; delete " + staging.path().string() + " to start afresh");
    report.resumed_from_step = static_cast<long>(progress.step);
  } else {
    samples.push_back(sim.Diagnostics());
  }
  auto write_checkpoint = [&]() {
    dem::StateArchive archive;
    sim.SaveState(archive);
    dem::StateSaver run(archive, "run/");
    progress.VisitState(run);
    auto series = run.Nested("samples");
    VisitSamples(series, samples);
    dem::WriteStateArchive(staging.Checkpoint().string(), archive,
                           {{"tribocal.config_text", config_text},
                            {"tribocal.config", config.source_path},
                            {"tribocal.threads", std::to_string(options.num_threads)},
                            {"tribocal.note", "checkpoint of tribocal simulate; continue with --resume"}},
                           "checkpoint");
    ++report.checkpoints_written;
  };

  // Frames go to their own files as they are made; the snapshot and charge
  // files are assembled from them at the end.
  std::optional<dem::ChargeMapWriter> charge_maps;  // for its histogram edges now, its file at the end
  const std::vector<double> charge_edges =
      charging.enabled ? dem::SymmetricChargeBinEdges_C(histogram_limit_C, config.output.charge_histogram_bins)
                       : std::vector<double>{};
  if (charging.enabled) charge_maps.emplace(staging.File("charge.h5").string(), attributes, sim, charge_edges);
  auto write_frame = [&](bool last_step) {
    auto save = [&](const char* kind, auto frame, std::int64_t& count) {
      dem::StateArchive archive;
      dem::StateSaver saver(archive, "");
      frame.VisitState(saver);
      dem::WriteStateArchive(staging.Frame(kind, count).string(), archive, {}, "frame");
      ++count;
    };
    if (snapshot_every) save("snapshot", dem::SnapshotFrame::Of(sim), progress.snapshot_frames);
    if (charge_maps && (snapshot_every || last_step)) save("charge", charge_maps->FrameOf(sim), progress.charge_map_frames);
  };
  if (!staging.resuming() && (snapshot_every || total_steps == 0)) write_frame(total_steps == 0);

  const auto checkpoint_every = std::chrono::duration<double>(config.output.checkpoint_interval_s);
  ProgressBar bar("simulate", static_cast<double>(total_steps), overrides.progress,
                  static_cast<double>(progress.step));
  using Clock = std::chrono::steady_clock;
  // Wall time per phase, summed over the processes of a resumed run: the
  // time since `mark` goes to the phase of the steps it covered.
  auto mark = Clock::now();
  auto last_checkpoint = mark;
  auto account = [&](bool settling) {
    const auto now = Clock::now();
    (settling ? progress.settle_wall_s : progress.vibration_wall_s) += std::chrono::duration<double>(now - mark).count();
    mark = now;
  };
  for (std::int64_t step = progress.step + 1; step <= total_steps; ++step) {
    if (step == settle_steps + 1) {
      account(true);
      progress.builds_before_vibration = sim.neighbor_list().builds();
      sim.SetVibration(true);
    }
    sim.Step();
    const bool sample = step % sample_every == 0 || step == total_steps;
    const bool frame = step == total_steps || (snapshot_every && step % snapshot_every == 0);
    if (sample || frame) sim.CommitChargeTransfers();  // charges as of this step
    if (sample) samples.push_back(sim.Diagnostics());
    if (frame) write_frame(step == total_steps);
    progress.step = step;
    if (sample && step < total_steps) {
      const int stop = g_stop_signal;
      const bool due = config.output.checkpoint_interval_s > 0.0 && Clock::now() - last_checkpoint >= checkpoint_every;
      if (stop || due) {
        account(step <= settle_steps);
        try {
          write_checkpoint();
        } catch (const InputError& e) {
          if (stop) throw;  // the run cannot stop without one
          // A periodic one: the last good checkpoint stays; the run goes on.
          std::cerr << "tribocal: warning: " << e.what() << "; the run goes on (the last checkpoint is kept)\n";
        }
        last_checkpoint = Clock::now();
      }
      if (stop) {
        bar.Finish();
        staging.Keep();
        interrupted = true;
        std::ostringstream what;
        what << "interrupted (signal " << stop << ") at step " << step << " of " << total_steps << " (t = "
             << sim.time_s() << " s); the checkpoint is in " << staging.Checkpoint().string()
             << "; continue with: tribocal simulate " << config.source_path << " --resume"
             << (overrides.output_directory ? " --output " + *overrides.output_directory : std::string())
             << (overrides.threads ? " --threads " + std::to_string(options.num_threads) : std::string());
        throw RunInterrupted(what.str(), stop);
      }
    }
    if (step % 500 == 0) bar.Update(static_cast<double>(step));
  }
  account(total_steps <= settle_steps);
  if (settle_steps == total_steps) progress.builds_before_vibration = sim.neighbor_list().builds();
  report.settle_wall_s = progress.settle_wall_s;
  report.vibration_wall_s = progress.vibration_wall_s;
  const long builds_before_vibration = static_cast<long>(progress.builds_before_vibration);
  bar.Update(static_cast<double>(total_steps));
  bar.Finish();

  // The snapshot and charge files from the frames.
  auto assemble = [&]<typename Frame>(const char* kind, long count, auto& writer) {
    for (long k = 0; k < count; ++k) {
      const dem::StateArchive archive = dem::ReadOwnStateArchive(staging.Frame(kind, k).string(), nullptr, "frame");
      dem::StateLoader loader(archive, "");
      Frame frame;
      frame.VisitState(loader);
      writer.Write(frame);
    }
    writer.Close();
  };
  {
    dem::SnapshotWriter snapshots(staging.File("snapshots.h5").string(), staging.File("snapshots.xmf").string(),
                                  attributes);
    assemble.operator()<dem::SnapshotFrame>("snapshot", progress.snapshot_frames, snapshots);
  }
  if (charge_maps) assemble.operator()<dem::ChargeMapFrame>("charge", progress.charge_map_frames, *charge_maps);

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
      {"resumed_from_step", report.resumed_from_step >= 0 ? nlohmann::json(report.resumed_from_step) : nlohmann::json()},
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
  // charge maps (charge.h5, the folder's stale output) would sit beside time
  // series they do not belong to.
  staging.Commit();
  return report;
}

}  // namespace tribo::app
