// The bed runs a calibration's forward model is built from (DESIGN.md sec. 3):
// for every bed condition of the table and every realization (packing), the
// coupled DEM's response at 1 eV and, for the reduced model, the run's charge
// record and the record of an initial charge's relaxation. Each is taken from
// the cache when it holds the run long enough, else simulated and stored; the
// runs are shared out over the MPI ranks (RunGroup) and every rank gets all.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "tribo/calibration/calibration_inputs.hpp"
#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/progress.hpp"
#include "tribo/calibration/run_group.hpp"

namespace tribo::calibration {

// A cache key: what makes a run, not how long it ran. `kind` names the run and
// its format's version ("tribocal charging response 1"), then the simulator's
// build, the thread count (it fixes the order of the force sums, hence the
// bits), `details` (the condition, the seed, ...; none when empty) and the
// bed config as written.
std::string RunKey(const std::string& kind, const std::string& build_id, int threads, const std::string& details,
                   const std::string& config_text);

// One bed run of the forward model, as the results record it.
struct ForwardRunRecord {
  BedCondition condition;
  std::int64_t spheres = 0;
  std::uint64_t insertion_seed = 0;
  double simulated_to_experiment_time_s = 0.0;
  bool from_cache = false;
  int rank = 0;                          // the MPI rank that ran it (k % ranks)
  std::string cache_file;                // "" without a cache
  std::string record_file, relaxation_record_file;  // reduced model with a cache only
};

struct ForwardModelRuns {
  std::unique_ptr<ForwardModel> model;   // of request.forward_model
  // q/m per eV of the forward model (the mean over the realizations), and
  // its variance over them (empty for one realization).
  std::map<BedCondition, ChargingResponse> responses, variance;
  std::vector<ForwardRunRecord> runs;    // per condition, then realization
  int simulated = 0;                     // responses simulated by this run
  int from_cache = 0;                    // responses found in the cache
};

// Collective over `group`. Progress tasks are labelled "fit: bed k/n (...)".
// Throws what the runs throw (on every rank, as RunGroup::Share does).
ForwardModelRuns RunForwardModel(const CalibrationInputs& inputs, const CalibrationRequest& request,
                                 const RunGroup& group, Progress& progress);

// A calibration run up to its forward model: the request, its checked inputs
// and the bed runs. What fit, validate and diagnose each start from.
struct PreparedCalibration {
  CalibrationRequest request;
  CalibrationInputs inputs;
  ForwardModelRuns forward;
  int mpi_ranks = 1;
};

// Collective over `group`: every rank reads and checks the inputs
// (ReadCalibrationInputs), calls `before_runs` with them (the caller's own
// checks, and where it makes its output folder; may throw), and checks that
// the cache folder can be written; an error on any rank is thrown on every
// rank (RunGroup::Check) before any bed runs. Then RunForwardModel.
PreparedCalibration PrepareCalibration(const CalibrationRequest& request, const RunGroup& group, Progress& progress,
                                       const std::function<void(const CalibrationInputs&)>& before_runs = {});

}  // namespace tribo::calibration
