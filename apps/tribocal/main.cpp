// tribocal: command-line entry point. Parses arguments and hands plain
// structs to the libraries; every failure is one message and exit code 2.
#include <CLI/CLI.hpp>
#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>

#include "diagnose_command.hpp"
#include "export_command.hpp"
#include "fit_command.hpp"
#include "simulate_command.hpp"
#include "synthesize_command.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/run_group.hpp"
#include "tribo/dem/errors.hpp"

int main(int argc, char** argv) {
  CLI::App app{"tribocal: DEM-based calibration of tribocharging in vibrated granular beds"};
  app.require_subcommand(1);

  std::string config_path;
  tribo::app::SimulateOverrides overrides;
  int threads = 0;
  bool quiet = false, no_plot = false, resume = false;
  std::string output;
  CLI::App* simulate = app.add_subcommand("simulate", "Settle and vibrate one bed; write time series, snapshots and a plot");
  simulate->add_option("config", config_path, "TOML config (see data/configs/default_bed.toml)")->required();
  simulate->add_option("-o,--output", output, "output folder (overrides output.directory)");
  simulate->add_option("-t,--threads", threads, "OpenMP threads (overrides run.threads)");
  simulate->add_flag("-q,--quiet", quiet, "no progress bar");
  simulate->add_flag("--no-plot", no_plot, "do not write bed.png");
  simulate->add_flag("--resume", resume,
                     "continue the interrupted run whose checkpoint is in the output folder (from the start if none)");

  // fit and validate share their options.
  tribo::app::FitRequest fit_request;
  int fit_threads = 0;
  bool fit_quiet = false, fit_no_plot = false;
  std::string cache;
  double sigma_rel = 0.0;
  auto add_fit_options = [&](CLI::App* command, const char* default_output) {
    fit_request.output_directory = default_output;
    command->add_option("table", fit_request.calibration.table_path,
                        "experiment table, CSV (see data/tables/default_experiment.csv)")->required();
    command->add_option("-c,--config", fit_request.calibration.config_path,
                        "the bed: a `tribocal simulate` config (see data/configs/calibration_bed.toml)")->required();
    command->add_option("-o,--output", fit_request.output_directory, "output folder")->capture_default_str();
    command->add_option("--cache", cache, "folder of simulated responses to reuse (default OUTPUT/responses; 'none': no cache)");
    command->add_option("-t,--threads", fit_threads, "OpenMP threads per simulation (overrides run.threads)");
    command->add_flag("-q,--quiet", fit_quiet, "no progress bars");
    command->add_flag("--no-plot", fit_no_plot, "do not write the PNG plot");
    command->add_option("--forward-model", fit_request.calibration.forward_model,
                        "coupled (the DEM's response at 1 eV, scaled) or reduced (the charge model replayed on the "
                        "run's record)")
        ->capture_default_str();
    command->add_option("--sigma-rel", sigma_rel,
                        "a table without a sigma column: sigma = max(R |q/m|, floor) (default: from the replicates)");
    command->add_option("--sigma-floor", fit_request.calibration.sigma.floor_uC_per_kg, "the smallest sigma with --sigma-rel, uC/kg");
    command->add_option("--realizations", fit_request.calibration.realizations,
                        "packings per bed condition (seeds seed, seed+1, ...): their mean is the model, their "
                        "variance is added to sigma^2")
        ->capture_default_str();
  };
  CLI::App* fit = app.add_subcommand("fit", "Fit Delta phi at each humidity of a table, then Delta phi(RH) curve forms");
  add_fit_options(fit, "results/fit");
  fit->add_flag("--fidelity", fit_request.fidelity,
                "run the coupled DEM at the fitted Delta phi and report the forward model's difference in sigma");
  CLI::App* validate =
      app.add_subcommand("validate", "Fit Delta phi without some mass loadings and predict their readings");
  add_fit_options(validate, "results/validate");
  validate->add_option("--holdout-mass", fit_request.holdout_mass_g, "a mass loading in g to hold out (repeatable)")
      ->required();

  tribo::app::SynthesizeRequest synth;
  bool synth_quiet = false;
  CLI::App* synthesize = app.add_subcommand(
      "synthesize", "Make an experiment table with the full simulator from a known Delta phi(RH), plus noise");
  synthesize->add_option("-c,--config", synth.config_path,
                         "the bed and the true curve: a `tribocal simulate` config with [charging.humidity_curve]")
      ->required();
  synthesize->add_option("--rh", synth.table.rh_percent, "relative humidities in %")->delimiter(',')->required();
  synthesize->add_option("--mass", synth.table.mass_loading_g, "mass loadings in g")->delimiter(',')->required();
  synthesize->add_option("--time", synth.table.time_s, "experiment times in s")->delimiter(',')->required();
  synthesize->add_option("--noise", synth.table.relative_noise, "relative noise sigma / |q/m|")->capture_default_str();
  synthesize->add_option("--noise-floor", synth.table.noise_floor_uC_per_kg, "smallest sigma in uC/kg")->capture_default_str();
  synthesize->add_option("--seed", synth.table.seed, "seed of the noise")->capture_default_str();
  synthesize->add_option("-o,--output", synth.table_path, "the table (CSV) to write")->required();
  synthesize->add_option("--answer-key", synth.answer_key_path, "the JSON answer key to write")->required();
  synthesize->add_flag("-q,--quiet", synth_quiet, "no progress bars");
  int synth_threads = 0;
  std::string synth_cache;
  synthesize->add_option("--cache", synth_cache,
                         "folder of finished runs, kept (default: .TABLE.runs beside the table, removed at the end)");
  synthesize->add_option("-t,--threads", synth_threads, "OpenMP threads per simulation (overrides run.threads)");

  tribo::app::DiagnoseRequest diag;
  std::string diag_cache;
  int diag_threads = 0;
  bool diag_quiet = false, diag_no_plot = false, diag_no_fidelity = false, diag_no_pairs = false;
  CLI::App* diagnose = app.add_subcommand(
      "diagnose", "Locate where the baseline and a table differ, and name the physics the baseline left out");
  diagnose->add_option("table", diag.calibration.table_path, "experiment table (CSV or HDF5)")->required();
  diagnose->add_option("-c,--config", diag.calibration.config_path, "the bed: a `tribocal simulate` config without mechanisms")
      ->required();
  diagnose->add_option("-o,--output", diag.output_directory, "output folder")->capture_default_str();
  diagnose->add_option("--cache", diag_cache, "folder of bed records and runs to reuse (default OUTPUT/responses; 'none')");
  diagnose->add_option("-t,--threads", diag_threads, "OpenMP threads (overrides run.threads)");
  diagnose->add_flag("-q,--quiet", diag_quiet, "no progress bars");
  diagnose->add_flag("--no-plot", diag_no_plot, "do not write the PNG plots");
  diagnose->add_flag("--no-fidelity", diag_no_fidelity,
                     "skip the coupled-DEM check of the chosen model (it runs one bed per humidity and mass loading)");
  diagnose->add_flag("--no-pairs", diag_no_pairs, "fit single mechanisms only");
  double diag_sigma_rel = 0.0;
  diagnose->add_option("--sigma-rel", diag_sigma_rel,
                       "a table without a sigma column: sigma = max(R |q/m|, floor) (default: from the replicates)");
  diagnose->add_option("--sigma-floor", diag.calibration.sigma.floor_uC_per_kg, "the smallest sigma with --sigma-rel, uC/kg");
  diagnose->add_option("--mechanisms", diag.mechanisms, "the mechanisms to try (comma-separated keywords; default: all)")
      ->delimiter(',');
  std::string diag_sigma = "free";
  diagnose
      ->add_option("--sigma", diag_sigma,
                   "free: the sigma's common scale is a nuisance (a misfit with white residuals blames the sigma); "
                   "trusted: the quoted sigma are exact")
      ->check(CLI::IsMember({"free", "trusted"}))
      ->capture_default_str();
  diagnose->add_flag("--keep-all", diag.keep_all, "set no reading aside as bad (they are still listed)");
  diagnose
      ->add_option("--bed-mechanics", diag.bed_mechanics,
                   "the bed's constants tried as candidates: wall_restitution, particle_restitution, friction, "
                   "capillary_bridges, all or none (each runs the coupled DEM on a grid of the constant, cached)")
      ->delimiter(',')
      ->capture_default_str();
  diagnose->add_option("--realizations", diag.realizations, "packings per bed condition (insertion seeds seed..seed+K-1), their mean replayed")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();

  tribo::app::ExportRequest exp;
  std::string exp_form;
  CLI::App* export_cmd = app.add_subcommand(
      "export", "Write a fitted Delta phi(RH) curve on a humidity grid with its 1- and 2-sigma bands");
  export_cmd->add_option("fit", exp.fit_path, "a `tribocal fit` output folder or its fit.h5")->required();
  export_cmd->add_option("--form", exp_form, "the curve form (default: the one the fit selected)");
  export_cmd->add_option("--rh", exp.rh_grid, "humidity grid in %: LO:HI:STEP or a,b,c (default: the fitted range, 1 % steps)");
  export_cmd->add_option("--format", exp.format, "csv, json or toml (default: from -o's extension, else csv)");
  export_cmd->add_option("-o,--output", exp.output_path, "the file to write (default: standard output)");
  export_cmd->add_flag("--extrapolate", exp.extrapolate, "allow humidities outside the fitted range (marked in the output)");

  // A command line CLI11 refuses (an unknown option, a value outside its
  // set or range) is bad input like any other: its one message, exit code 2.
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  // fit, validate and synthesize share their simulations over MPI ranks
  // when an MPI launcher (mpirun, mpiexec, srun with PMI/PMIx) started
  // them. Alone they do not initialise MPI: a group of one needs none, and
  // OpenMPI's singleton start costs about half a second.
  // TRIBOCAL_MPI=1 forces MPI on (a launcher not recognised here), 0 off.
  auto launched_by_mpi = [] {
    if (const char* forced = std::getenv("TRIBOCAL_MPI")) return std::string(forced) != "0";
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE", "MV2_COMM_WORLD_SIZE",
                          "MPI_LOCALNRANKS"})
      if (std::getenv(v) != nullptr) return true;
    const char* slurm_tasks = std::getenv("SLURM_NTASKS");  // srun of several tasks
    return slurm_tasks != nullptr && std::atoi(slurm_tasks) > 1 && std::getenv("SLURM_PROCID") != nullptr;
  };
  struct MpiSession {
    bool on = false;
    MpiSession(bool wanted, int* argc, char*** argv) : on(wanted) {
      int provided = 0;
      if (on) MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
    }
    ~MpiSession() {
      if (on) MPI_Finalize();
    }
  } mpi((fit->parsed() || validate->parsed() || synthesize->parsed() || diagnose->parsed()) && launched_by_mpi(), &argc, &argv);
  try {
    if (fit->parsed() || validate->parsed()) {
      if (!cache.empty()) fit_request.cache_directory = cache;
      if (fit->count("--threads") || validate->count("--threads")) fit_request.calibration.threads = fit_threads;
      if (fit->count("--sigma-rel") || validate->count("--sigma-rel")) fit_request.calibration.sigma.relative = sigma_rel;
      fit_request.progress = !fit_quiet;
      fit_request.plot = !fit_no_plot;
      if (fit->parsed()) {
        const auto report = tribo::app::RunFit(fit_request);
        if (!report.wrote_results) return 0;
        if (report.ranks > 1) std::printf("fit: simulations shared over %d MPI ranks\n", report.ranks);
        const std::string curve =
            report.no_form_passes            ? "no form passes its goodness-of-fit test: the monotone curve is used"
            : !report.selected_curve.empty() ? "curve " + report.selected_curve + " (" + report.choice_criterion + ")"
            : report.curves == 0             ? "no curve (one humidity)"
                                             : "no curve selected (no converged form can be tested with " +
                                       std::to_string(report.humidities) + " humidities)";
        std::printf("fit: %d readings at %d humidities; %d bed(s) simulated, %d from the cache; %s\n",
                    report.measurements, report.humidities, report.simulated, report.from_cache, curve.c_str());
        if (report.fidelity_rms_sigma >= 0.0)
          std::printf("fit: fidelity check: the forward model is %.3g sigma RMS from the coupled DEM at the fitted "
                      "Delta phi%s\n",
                      report.fidelity_rms_sigma, report.fidelity_flagged ? " (above 0.5: flagged)" : "");
        std::printf("fit: results in %s\n", report.output_directory.c_str());
      } else {
        const auto report = tribo::app::RunValidate(fit_request);
        if (!report.wrote_results) return 0;
        if (report.ranks > 1) std::printf("validate: simulations shared over %d MPI ranks\n", report.ranks);
        std::printf("validate: %d humidities; %d bed(s) simulated, %d from the cache; held-out rms error %.4g uC/kg\n",
                    report.humidities, report.simulated, report.from_cache, report.validation_rms_uC_per_kg);
        std::printf("validate: results in %s\n", report.output_directory.c_str());
      }
    }
    if (diagnose->parsed()) {
      if (!diag_cache.empty()) diag.cache_directory = diag_cache;
      if (diagnose->count("--threads")) diag.calibration.threads = diag_threads;
      if (diagnose->count("--sigma-rel")) diag.calibration.sigma.relative = diag_sigma_rel;
      diag.progress = !diag_quiet;
      diag.plot = !diag_no_plot;
      diag.fidelity = !diag_no_fidelity;
      diag.pairs = !diag_no_pairs;
      diag.sigma_trusted = diag_sigma == "trusted";
      const auto report = tribo::app::RunDiagnose(diag);
      if (!report.wrote_results) return 0;
      std::printf("diagnose: %s.\n", report.headline.c_str());
      if (report.ranks > 1) std::printf("diagnose: bed records and grid runs shared over %d MPI ranks\n", report.ranks);
      std::printf("diagnose: %d candidates fitted; %d bed record(s) simulated, %d from the cache\n", report.candidates,
                  report.simulated, report.from_cache);
      if (report.mechanics_simulated + report.mechanics_from_cache > 0)
        std::printf("diagnose: bed mechanics: %d grid run(s) simulated, %d from the cache\n", report.mechanics_simulated,
                    report.mechanics_from_cache);
      if (report.fidelity_rms_sigma >= 0.0 && report.fidelity_expected_rms_sigma > 0.0)
        std::printf("diagnose: fidelity check: the coupled DEM at %s's fitted values is %.3g sigma RMS from its grid's "
                    "interpolation (its trajectory noise predicts %.3g)%s\n",
                    report.chosen.c_str(), report.fidelity_rms_sigma, report.fidelity_expected_rms_sigma,
                    report.fidelity_flagged ? " (flagged)" : "");
      else if (report.fidelity_rms_sigma >= 0.0 && report.fidelity_expected_rms_sigma == 0.0)
        std::printf("diagnose: fidelity check: the coupled DEM at %s's fitted values is %.3g sigma RMS from its grid's "
                    "responses%s\n",
                    report.chosen.c_str(), report.fidelity_rms_sigma, report.fidelity_flagged ? " (flagged)" : "");
      else if (report.fidelity_rms_sigma >= 0.0)
        std::printf("diagnose: fidelity check: the reduced model is %.3g sigma RMS from the coupled DEM at %s's "
                    "parameters%s\n",
                    report.fidelity_rms_sigma, report.chosen.c_str(), report.fidelity_flagged ? " (above 0.5: flagged)" : "");
      std::printf("diagnose: results in %s (read diagnosis.txt first)\n", report.output_directory.c_str());
    }
    if (export_cmd->parsed()) {
      if (!exp_form.empty()) exp.form = exp_form;
      const auto report = tribo::app::RunExport(exp);
      if (!exp.output_path.empty())
        std::printf("export: the %s curve at %zu humidities%s in %s\n", report.form.c_str(), report.points,
                    report.extrapolated ? " (some extrapolated beyond the fitted range)" : "", exp.output_path.c_str());
    }
    if (synthesize->parsed()) {
      synth.progress = !synth_quiet;
      if (synthesize->count("--threads")) synth.threads = synth_threads;
      if (!synth_cache.empty()) synth.cache_directory = synth_cache;
      const auto report = tribo::app::RunSynthesize(synth);
      if (!report.wrote_files) return 0;
      std::printf("synthesize: %d run(s), %d simulated, %d from the folder of finished runs\n", report.runs,
                  report.runs - report.from_cache, report.from_cache);
      std::printf("synthesize: %zu readings in %s; answer key in %s\n",
                  synth.table.rh_percent.size() * synth.table.mass_loading_g.size() * synth.table.time_s.size(),
                  synth.table_path.c_str(), synth.answer_key_path.c_str());
    }
    if (simulate->parsed()) {
      const auto config = tribo::dem::ReadBedConfig(config_path);
      if (!output.empty()) overrides.output_directory = output;
      if (simulate->count("--threads")) overrides.threads = threads;
      overrides.progress = !quiet;
      overrides.plot = !no_plot;
      overrides.resume = resume;
      const auto report = tribo::app::RunSimulate(config, overrides);
      if (report.already_complete) {
        std::printf("simulate: the run had ended; its results are in %s\n", report.output_directory.c_str());
        return 0;
      }
      std::printf("simulate: %ld particles, %ld + %ld steps; vibration phase %.3f s wall, %.4g particle-steps/s\n",
                  report.num_particles, report.settle_steps, report.vibration_steps, report.vibration_wall_s,
                  report.particle_steps_per_s);
      if (report.resumed_from_step >= 0)
        std::printf("simulate: resumed from the checkpoint at step %ld\n", report.resumed_from_step);
      std::printf("simulate: results in %s\n", report.output_directory.c_str());
    }
  } catch (const tribo::calibration::PeerFailure&) {
    return 2;  // the rank that failed has said why
  } catch (const tribo::app::RunInterrupted& e) {
    std::cerr << "tribocal: " << e.what() << "\n";
    return 128 + e.signal();
  } catch (const tribo::ConfigError& e) {
    std::cerr << "tribocal: config error: " << e.what() << "\n";
    return 2;
  } catch (const tribo::InputError& e) {
    std::cerr << "tribocal: input error: " << e.what() << "\n";
    return 2;
  } catch (const tribo::NumericalError& e) {
    std::cerr << "tribocal: numerical error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {  // e.g. out of memory, or a filesystem error
    std::cerr << "tribocal: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
