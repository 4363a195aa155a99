// `tribocal diagnose TABLE -c BED.toml`: where the baseline and the readings
// differ, and which physics the baseline left out (calibration::Diagnose on
// the reduced forward model), checked against the coupled DEM at the chosen
// model's fitted parameters. Writes diagnosis.txt, diagnosis.json,
// diagnosis.h5 and the plots, all at once when it succeeds.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "tribo/calibration/calibration_inputs.hpp"

namespace tribo::app {

struct DiagnoseRequest {
  // The table, the bed (as for `tribocal fit`; no mechanisms: the baseline),
  // --threads and the sigma options; the forward model is the reduced one.
  calibration::CalibrationRequest calibration;
  std::string output_directory = "results/diagnose";
  std::optional<std::string> cache_directory;  // records and fidelity runs (default OUTPUT/responses; "none")
  bool progress = true;
  bool plot = true;
  bool fidelity = true;                    // the coupled DEM at the chosen model's parameters
  bool pairs = true;                       // also the best mechanism paired with each other
  std::vector<std::string> mechanisms;     // the mechanisms tried (empty: every one of the library)
  bool sigma_trusted = false;              // --sigma trusted: the quoted sigma are exact (no free scale)
  bool keep_all = false;                   // --keep-all: no reading is set aside as bad
  int realizations = 1;                    // --realizations K: packings per bed condition, their mean replayed
  // --bed-mechanics: the bed's constants tried as candidates
  // (calibration::MechanicsRegistry keywords; "all"; empty or "none": none).
  // Each runs the coupled DEM on a grid of the constant (cached).
  std::vector<std::string> bed_mechanics = {"all"};
};

struct DiagnoseReport {
  std::string output_directory;
  std::string verdict;                     // calibration::VerdictName
  std::string headline;
  std::string chosen;                      // the chosen candidate's name ("" when none)
  int candidates = 0;
  int simulated = 0, from_cache = 0;       // bed records
  int mechanics_simulated = 0, mechanics_from_cache = 0;  // the mechanics candidates' grid runs, over every rank
  int ranks = 1;                           // MPI ranks the bed records and grid runs were shared over
  double fidelity_rms_sigma = -1.0;        // -1: not run
  bool fidelity_flagged = false;
  // A mechanics candidate chosen: its check is against the interpolation of
  // its grid, and this is the RMS the grid's trajectory noise predicts.
  double fidelity_expected_rms_sigma = -1.0;
  bool wrote_results = true;
};

DiagnoseReport RunDiagnose(const DiagnoseRequest& request);

}  // namespace tribo::app
