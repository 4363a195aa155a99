// `tribocal fit TABLE.csv --config BED.toml` and `tribocal validate ...`:
// Delta phi at each humidity of an experiment table, with the coupled DEM
// as forward model, then the Delta phi(RH) curve forms ranked by AICc and
// the one chosen (calibration::ChooseCurve); and
// the same fit on some mass loadings, predicting the held-out others.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "tribo/calibration/calibration_inputs.hpp"

namespace tribo::app {

struct FitRequest {
  // The table, the bed config (a `tribocal simulate` config), --threads,
  // --forward-model, --realizations and the sigma options; its cache folder
  // comes from cache_directory below.
  calibration::CalibrationRequest calibration;
  std::string output_directory = "results/fit";
  // Simulated responses are kept here and reused (default OUTPUT/responses);
  // "none" keeps none.
  std::optional<std::string> cache_directory;
  bool progress = true;
  bool plot = true;
  std::vector<double> holdout_mass_g;     // validate: the mass loadings predicted, not fitted
  // fit: run the coupled DEM at the fitted Delta phi for every humidity and
  // bed condition and report the forward model's difference in sigma.
  bool fidelity = false;
};

struct FitReport {
  std::string output_directory;
  int humidities = 0;
  int measurements = 0;
  int simulated = 0;                      // responses simulated by this run
  int from_cache = 0;                     // responses found in the cache
  std::string selected_curve;             // fit only: the chosen curve's form ("" when none could be tested)
  std::string choice_criterion;           // fit only: what chose it (calibration::CurveChoice::criterion)
  int curves = 0;                         // fit only: forms fitted
  bool no_form_passes = false;            // fit only: no form passes its goodness-of-fit test (monotone curve used)
  double validation_rms_uC_per_kg = 0.0;  // validate only: over all held-out readings
  int ranks = 1;                          // MPI ranks that shared the simulations
  double fidelity_rms_sigma = -1.0;       // fit --fidelity: RMS of (model - DEM) / sigma (-1: not run)
  bool fidelity_flagged = false;          // above 0.5 sigma RMS
  bool wrote_results = true;              // false on the ranks other than 0
};

// Both read and check every input before any simulation, and write their
// results only when they succeed (into OUTPUT/.partial-fit first). Under
// mpirun the bed simulations are shared out over the ranks
// (calibration::RunGroup) and rank 0 writes the results; with one process
// it does everything.
FitReport RunFit(const FitRequest& request);
FitReport RunValidate(const FitRequest& request);

}  // namespace tribo::app
