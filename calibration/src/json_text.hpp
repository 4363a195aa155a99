// The JSON text of the result records (result_schema.cpp, curve_export.cpp):
// nlohmann::json's dump, with invalid UTF-8 (a table's comment in Latin-1,
// say) replaced rather than fatal. Internal to the calibration library.
#pragma once

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

namespace tribo::calibration::detail {

inline std::string JsonText(const nlohmann::json& j) {
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

// A number, or null when it is not finite.
inline nlohmann::json NumberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace tribo::calibration::detail
