// What `tribocal fit`, `validate` and `diagnose` share (fit_command.cpp):
// the inputs read and checked before any run, the staging folder that
// makes a command's results appear all at once, and the forward model built
// from the bed runs (simulated, shared over the MPI ranks, or from the cache).
#pragma once

#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "fit_command.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/result_tables.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::app {

// Everything a fit reads, checked before any simulation starts.
struct FitInputs {
  calibration::ExperimentTable table;
  dem::BedConfig config;
  std::string config_text;
  calibration::DemBed bed;
  std::map<calibration::BedCondition, double> longest_time_s;  // per bed condition of the table
};

// Results are written here and moved into the output folder only at the
// end. `outputs` are all the names the command may write: those a run does
// not write are removed from the folder when it commits, so that no file of
// an earlier run sits beside the new ones. A failed run leaves the folder as
// it was (an output folder it made, it removes again when nothing but the
// response cache came into it).
class Staging {
 public:
  Staging(const std::filesystem::path& target, std::vector<std::string> outputs)
      : target_(target), path_(target / ".partial-fit"), outputs_(std::move(outputs)) {
    std::error_code ec;
    made_target_ = !std::filesystem::exists(target_, ec);
    std::filesystem::create_directories(target_, ec);
    if (!ec) std::filesystem::remove_all(path_, ec);
    if (!ec) std::filesystem::create_directories(path_, ec);
    std::ofstream probe(path_ / "probe");
    if (ec || !probe)
      throw InputError("output folder '" + target_.string() + "' is not writable" + (ec ? " (" + ec.message() + ")" : ""));
    probe.close();
    std::filesystem::remove(path_ / "probe", ec);
  }
  Staging(const Staging&) = delete;  // its destructor removes the folder: one owner
  Staging& operator=(const Staging&) = delete;
  ~Staging() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
    if (!committed_ && made_target_) std::filesystem::remove(target_, ec);  // only when empty
  }
  std::filesystem::path File(const std::string& name) {
    names_.push_back(name);
    return path_ / name;
  }
  void Commit() {
    std::error_code ec;
    for (const auto& name : outputs_)
      if (!std::filesystem::exists(path_ / name, ec)) std::filesystem::remove(target_ / name, ec);  // an earlier run's
    for (const auto& name : names_) {
      if (!std::filesystem::exists(path_ / name, ec)) continue;  // e.g. a plot gnuplot did not make
      std::filesystem::rename(path_ / name, target_ / name, ec);
      if (ec) throw InputError("cannot move " + name + " into '" + target_.string() + "': " + ec.message());
    }
    committed_ = true;
  }

 private:
  std::filesystem::path target_, path_;
  std::vector<std::string> outputs_, names_;
  bool made_target_ = false, committed_ = false;
};

struct PreparedRun {
  FitInputs inputs;
  std::unique_ptr<Staging> staging;
  std::unique_ptr<calibration::ForwardModel> model;
  // q/m per eV of the forward model (the mean over the realizations), and
  // its variance over them (empty for one realization).
  std::map<calibration::BedCondition, calibration::ChargingResponse> responses, variance;
  FitReport report;
  nlohmann::json record;
};

// What fit, validate and diagnose share: every rank reads and checks the
// inputs (plus `extra_check`), the root makes the staging folder for
// `outputs`, every rank can write the response cache, the beds are
// simulated (shared out over the ranks) or read from the cache, and the
// forward model of request.forward_model is built. Returns nothing on the
// ranks other than 0, which write no results.
std::optional<PreparedRun> Prepare(const FitRequest& request, const char* command,
                                   const std::vector<std::string>& outputs,
                                   void (*extra_check)(const FitInputs&, const FitRequest&));
void WriteText(const std::filesystem::path& path, const std::string& text);
// nlohmann::json's dump with invalid UTF-8 replaced.
std::string JsonText(const nlohmann::json& j);
// The inputs record as HDF5 root attributes (tables left out).
calibration::ResultAttributes InputAttributes(const nlohmann::json& record);
// Runs a gnuplot script (removed after), warning when no plot came of it.
void RunGnuplot(const std::filesystem::path& script, const std::filesystem::path& png, const char* what);

}  // namespace tribo::app
