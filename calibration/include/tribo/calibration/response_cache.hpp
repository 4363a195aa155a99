// Simulated charging responses kept on disk, keyed by everything that made
// them (DESIGN.md sec. 3: "results cached on disk keyed by the inputs"), so a
// fit that is run again, or resumed after being killed, does not redo a
// finished simulation. One CSV file per response, named by a hash of its
// key; the key itself and a hash of the data lines are stored in the file
// and compared on reading, so a hash collision or an edited or truncated
// file is a miss, never a wrong answer.
#pragma once

#include <optional>
#include <string>

#include "tribo/calibration/forward_model.hpp"

namespace tribo::calibration {

class ResponseCache {
 public:
  // An empty directory disables the cache. `value_column` names what the
  // stored curves hold (q/m per eV for the fit's responses, q/m itself for
  // synthesize's runs); a file with another is a miss.
  explicit ResponseCache(std::string directory, std::string value_column = "q_per_m_uC_per_kg_per_eV")
      : directory_(std::move(directory)), columns_("experiment_time_s," + std::move(value_column)) {}

  // The response stored under `key`, if there is one whose key matches.
  std::optional<ChargingResponse> Load(const std::string& key) const;
  // Stores it (temporary file, then rename). Throws tribo::InputError when
  // the directory cannot be written.
  void Store(const std::string& key, const ChargingResponse& response) const;
  // The file a key maps to.
  std::string PathFor(const std::string& key) const;
  bool enabled() const { return !directory_.empty(); }

 private:
  std::string directory_;
  std::string columns_;  // the CSV header
};

}  // namespace tribo::calibration
