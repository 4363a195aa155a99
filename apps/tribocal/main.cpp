// tribocal: command-line entry point. Parses arguments and hands plain
// structs to the libraries; every failure is one message and exit code 2.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>

#include "simulate_command.hpp"
#include "simulate_config.hpp"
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

  CLI11_PARSE(app, argc, argv);
  try {
    if (simulate->parsed()) {
      const auto config = tribo::app::ReadSimulateConfig(config_path);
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
