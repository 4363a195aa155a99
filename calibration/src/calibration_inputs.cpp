// Reading and checking the inputs of a calibration run (calibration_inputs.hpp).
#include "tribo/calibration/calibration_inputs.hpp"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace fs = std::filesystem;

namespace {

std::string FileText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

CalibrationInputs ReadCalibrationInputs(const CalibrationRequest& request) {
  CalibrationInputs in;
  in.table = ReadExperimentTable(request.table_path, request.sigma);
  in.table_text = FileText(request.table_path);
  in.config = dem::ReadBedConfig(request.config_path);
  const dem::BedConfig& c = in.config;
  if (c.insertion_method != "random")
    throw ConfigError(c.Where("insertion.method") + ": insertion.method must be \"random\" for a fit (the bed is "
                      "built anew for each mass loading of the table); got \"" + c.insertion_method + "\"");
  if (!c.simulation.charging.enabled)
    throw ConfigError(c.Where("charging.enabled") + ": charging.enabled must be true for a fit; got false");
  if (c.simulation.charging.electrostatic_forces)
    throw ConfigError(c.Where("charging.electrostatic_forces") +
                      ": charging.electrostatic_forces must be false for a fit (with forces, q/m is not "
                      "proportional to Delta phi, which the fit's forward model uses); got true");
  if (request.forward_model != "coupled" && request.forward_model != "reduced")
    throw ConfigError("--forward-model must be \"coupled\" or \"reduced\"; got \"" + request.forward_model + "\"");
  if (request.realizations < 1 || request.realizations > 100)
    throw ConfigError("--realizations must be in [1, 100]; got " + std::to_string(request.realizations));
  in.bed = BedFromConfig(c, request.threads);
  // A humidity whose readings are all at time 0 says nothing of Delta phi
  // (no charge has moved yet).
  for (const double rh : in.table.RelativeHumidities()) {
    const auto rows = in.table.AtHumidity(rh);
    if (std::none_of(rows.begin(), rows.end(), [](const Measurement& m) { return m.time_s > 0.0; }))
      throw InputError(request.table_path + ":" + std::to_string(rows.front().line) + ": every reading at rh_percent " +
                       RoundTripText(rh) + " is at time_s 0, before any charge moves: Delta phi cannot be fitted there");
  }
  std::map<BedCondition, int> first_line;
  for (const Measurement& m : in.table.rows) {
    double& t = in.longest_time_s[BedCondition::Of(m)];
    t = std::max(t, m.time_s);
    first_line.emplace(BedCondition::Of(m), m.line);
  }
  // Every bed is checked (and its spheres inserted once) before any runs.
  for (const auto& [condition, time] : in.longest_time_s) {
    try {
      CheckResponseRun(in.bed, condition, time);
    } catch (const ConfigError& e) {
      throw ConfigError(request.table_path + ":" + std::to_string(first_line.at(condition)) + " with " +
                        request.config_path + ": " + e.what());
    }
  }
  return in;
}

std::string CacheDirectory(const std::optional<std::string>& requested, const std::string& output_directory) {
  const std::string dir = requested.value_or((fs::path(output_directory) / "responses").string());
  return dir == "none" ? "" : dir;
}

void ProbeWritableFolder(const std::string& dir, const std::string& what, int rank) {
  if (dir.empty()) return;
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path probe = fs::path(dir) / (".probe_" + std::to_string(::getpid()) + "_" + std::to_string(rank));
  std::ofstream out(probe);
  if (ec || !out) throw InputError("--cache '" + dir + "': " + what + " cannot be written there");
  out.close();
  fs::remove(probe, ec);
}

}  // namespace tribo::calibration
