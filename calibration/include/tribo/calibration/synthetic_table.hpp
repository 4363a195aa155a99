// Experiment tables made by the full simulator (DESIGN.md sec. 2.6, "the
// proof is data ..."): at every (RH, mass loading) one coupled DEM run at the
// Delta phi that a known Delta phi(RH) curve gives there, q/m read at the
// requested times, plus seeded Gaussian noise. The answer key (the true Delta
// phi at each RH) is returned apart from the table, for a separate file.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/run_group.hpp"
#include "tribo/dem/humidity_curve.hpp"

namespace tribo::calibration {

struct SyntheticTableOptions {
  std::vector<double> rh_percent;        // each in the curve's range
  std::vector<double> mass_loading_g;    // each > 0
  std::vector<double> time_s;            // experiment times, each > 0
  double relative_noise = 0.03;          // sigma = max(relative_noise |q/m|, noise_floor), >= 0
  double noise_floor_uC_per_kg = 0.05;   // > 0
  std::uint64_t seed = 1;
  std::string Validate() const;          // empty when valid, else one message naming the option
};

struct SyntheticTable {
  ExperimentTable table;                       // rows in (RH, mass, time) order
  std::vector<double> true_rh_percent;         // the answer key
  std::vector<double> true_work_function_difference_eV;
};

// Where finished runs are kept, so that a killed synthesize goes on without
// redoing them: a cache of q/m curves (ResponseCache with value column
// q_per_m_uC_per_kg) and the part of the key that names everything but the
// run (the build, the config, the threads); the run's bed condition and
// Delta phi are added to it.
struct SyntheticRunCache {
  const ResponseCache* cache = nullptr;  // null: no cache
  std::string key_base;
};

// Runs rh x mass simulations, shared out over the group's ranks (every rank
// returns the whole table; the noise is drawn after, in table order, so the
// table does not depend on the number of ranks). progress(run, runs, done,
// total) tells the run under way and its steps; `from_cache` (when given)
// counts the runs found in the cache. Throws tribo::ConfigError.
SyntheticTable SynthesizeTable(const DemBed& bed, const dem::HumidityCurve& truth, const SyntheticTableOptions& options,
                               const RunGroup& group,
                               const std::function<void(int, int, std::int64_t, std::int64_t)>& progress = {},
                               const SyntheticRunCache& runs = {}, int* from_cache = nullptr);

// The table as CSV with the five required columns (optional ones are not
// written), each comment a
// '#' line before the header; values round-trip exactly.
std::string FormatExperimentTable(const ExperimentTable& table);

}  // namespace tribo::calibration
