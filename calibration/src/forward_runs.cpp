// The forward model's bed runs: cache keys, the response and record caches,
// the runs shared over the MPI ranks, and the model built from them
// (forward_runs.hpp).
#include "tribo/calibration/forward_runs.hpp"

#include <array>
#include <exception>
#include <memory>
#include <optional>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/model_variance.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

std::string RunKey(const std::string& kind, const std::string& build_id, int threads, const std::string& details,
                   const std::string& config_text) {
  return kind + "\nbuild " + build_id + "\nthreads " + std::to_string(threads) +
         (details.empty() ? std::string() : "\n" + details) + "\nconfig:\n" + config_text;
}

ForwardModelRuns RunForwardModel(const CalibrationInputs& in, const CalibrationRequest& request,
                                 const RunGroup& group, Progress& progress) {
  const ResponseCache cache(request.cache_directory);
  const RecordCache records(request.cache_directory);
  const bool reduced = request.forward_model == "reduced";
  const std::vector<std::pair<BedCondition, double>> conditions(in.longest_time_s.begin(), in.longest_time_s.end());
  const auto k_runs = static_cast<std::size_t>(request.realizations);
  // Realization r packs the bed with insertion seed (the config's) + r.
  auto bed_of = [&](std::size_t r) {
    DemBed bed = in.bed;
    bed.insertion.seed += r;
    return bed;
  };
  auto key_of = [&](const BedCondition& condition, std::size_t r) {
    return RunKey("tribocal charging response 1", request.build_id, in.bed.simulation.num_threads,
                  condition.Describe() +
                      (r > 0 ? "\ninsertion.seed " + std::to_string(bed_of(r).insertion.seed) : std::string()),
                  in.config.source_text);
  };
  auto record_key = [&](const BedCondition& condition, std::size_t r) {
    return "tribocal charge record 6\n" + key_of(condition, r);
  };
  auto relaxation_key = [&](const BedCondition& condition, std::size_t r) {
    return "tribocal initial-charge relaxation record 4\n" + key_of(condition, r);
  };
  // Does a record reach the response's last time?
  auto covers = [](const std::optional<dem::ChargeRecord>& record, const ChargingResponse& response) {
    return record && !record->sample_vibration_time_s.empty() &&
           record->acceleration * record->sample_vibration_time_s.back() >= response.time_s.back();
  };
  // Each result travels as [from_cache, packed response]; the reduced model's
  // two records per run stay on the rank that read or made them (held), and
  // go to the other ranks as bytes after.
  using RecordPair = std::array<std::shared_ptr<const dem::ChargeRecord>, 2>;
  std::vector<RecordPair> held(conditions.size() * k_runs);
  const auto shared = group.Share(conditions.size() * k_runs, [&](std::size_t k) {
    const auto& [condition, time] = conditions[k / k_runs];
    const std::size_t r = k % k_runs;
    const std::string key = key_of(condition, r);
    std::optional<ChargingResponse> response = cache.Load(key);
    std::optional<dem::ChargeRecord> charge_record, relaxation_record;
    bool cached = response && response->Covers(time);
    if (cached && reduced) {
      charge_record = records.Load(record_key(condition, r));
      relaxation_record = records.Load(relaxation_key(condition, r));
      cached = covers(charge_record, *response) && covers(relaxation_record, *response);
    }
    if (!cached) {
      std::string label = "fit: bed " + std::to_string(k / k_runs + 1) + "/" + std::to_string(conditions.size()) + " (" +
                          condition.Describe() + (k_runs > 1 ? ", packing " + std::to_string(r + 1) : "") + ")";
      if (group.size() > 1) label += " on rank " + std::to_string(group.rank());
      const DemBed bed = bed_of(r);
      dem::ChargeRecord fresh;
      const ChargeSeries series = WithProgress(progress, label, [&](const auto& on_steps) {
        return SimulateChargeSeries(bed, condition, 1.0, time, std::nullopt, on_steps, reduced ? &fresh : nullptr);
      });
      response = ChargingResponse{series.time_s, series.q_per_m_uC_per_kg};
      cache.Store(key, *response);
      if (reduced) {
        dem::ChargeRecord relaxed;
        WithProgress(progress, label + ", initial-charge relaxation", [&](const auto& on_steps) {
          return SimulateRelaxationRecord(bed, condition, time, on_steps, &relaxed);
        });
        records.Store(record_key(condition, r), fresh);
        records.Store(relaxation_key(condition, r), relaxed);
        charge_record = std::move(fresh);
        relaxation_record = std::move(relaxed);
      }
    }
    std::vector<double> packed{cached ? 1.0 : 0.0};
    const std::vector<double> p = response->Packed();
    packed.insert(packed.end(), p.begin(), p.end());
    if (reduced)
      held[k] = {std::make_shared<const dem::ChargeRecord>(std::move(*charge_record)),
                 std::make_shared<const dem::ChargeRecord>(std::move(*relaxation_record))};
    return packed;
  });
  if (reduced && group.size() > 1) {
    // Every rank takes part in every broadcast, also after a failure of its
    // own (an owner that cannot serialize sends nothing, which its receivers
    // refuse); the failures are told once all are done (RunGroup::Check).
    std::exception_ptr error;
    for (std::size_t k = 0; k < held.size(); ++k) {
      const int owner = static_cast<int>(k % static_cast<std::size_t>(group.size()));
      for (std::size_t which = 0; which < 2; ++which) {
        std::vector<std::uint8_t> bytes;
        if (owner == group.rank()) {
          try {
            bytes = SerializeRecord(*held[k][which]);
          } catch (...) {
            bytes.clear();
            if (!error) error = std::current_exception();
          }
        }
        group.Broadcast(bytes, owner);
        if (owner == group.rank()) continue;
        try {
          held[k][which] = std::make_shared<const dem::ChargeRecord>(DeserializeRecord(bytes.data(), bytes.size()));
        } catch (const InputError& e) {
          if (!error)
            error = std::make_exception_ptr(InputError("a charge record arrived damaged from rank " +
                                                       std::to_string(owner) + ": " + e.what()));
        }
      }
    }
    group.Check(error);
  }
  ForwardModelRuns out;
  std::map<BedCondition, std::vector<ChargingResponse>> responses;
  ReducedChargingModel::Records charge_records, relaxation;
  for (std::size_t k = 0; k < shared.size(); ++k) {
    const auto& condition = conditions[k / k_runs].first;
    const std::size_t r = k % k_runs;
    const std::vector<double>& p = shared[k];
    // [from_cache, n, n times, n values]
    const double n = p.size() >= 2 ? p[1] : -1.0;
    if (!(n >= 0.0 && n <= static_cast<double>(p.size())) || p.size() != 2 + 2 * static_cast<std::size_t>(n))
      throw InputError("a charging response arrived damaged from its rank");
    const bool cached = p[0] != 0.0;
    ChargingResponse response = ChargingResponse::Unpacked(p.data() + 1);
    if (reduced) {
      charge_records[condition].push_back(std::move(held[k][0]));
      relaxation[condition].push_back(std::move(held[k][1]));
    }
    ++(cached ? out.from_cache : out.simulated);
    ForwardRunRecord run;
    run.condition = condition;
    run.spheres = SpheresForMass(in.bed, condition.mass_loading_g);
    run.insertion_seed = bed_of(r).insertion.seed;
    run.simulated_to_experiment_time_s = response.time_s.back();
    run.from_cache = cached;
    run.rank = static_cast<int>(k % static_cast<std::size_t>(group.size()));
    if (cache.enabled()) run.cache_file = cache.PathFor(key_of(condition, r));
    if (reduced && records.enabled()) {
      run.record_file = records.PathFor(record_key(condition, r));
      run.relaxation_record_file = records.PathFor(relaxation_key(condition, r));
    }
    out.runs.push_back(std::move(run));
    responses[condition].push_back(std::move(response));
  }
  MeanAndVariance(responses, out.responses, out.variance);
  if (reduced)
    out.model = std::make_unique<ReducedChargingModel>(std::move(charge_records), std::move(relaxation));
  else
    out.model = std::make_unique<LinearResponseModel>(out.responses);
  return out;
}

PreparedCalibration PrepareCalibration(const CalibrationRequest& request, const RunGroup& group, Progress& progress,
                                       const std::function<void(const CalibrationInputs&)>& before_runs) {
  PreparedCalibration run;
  run.request = request;
  run.mpi_ranks = group.size();
  std::exception_ptr error;
  try {
    run.inputs = ReadCalibrationInputs(request);
    if (before_runs) before_runs(run.inputs);
    ProbeWritableFolder(request.cache_directory, "the response cache", group.rank());
  } catch (...) {
    error = std::current_exception();
  }
  group.Check(error);
  run.forward = RunForwardModel(run.inputs, request, group, progress);
  return run;
}

}  // namespace tribo::calibration
