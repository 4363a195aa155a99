// Numbers as text in messages, keys and tables: the shortest form that reads
// back as the same double (std::to_chars).
#pragma once

#include <charconv>
#include <string>

namespace tribo::calibration {

inline std::string RoundTripText(double value) {
  char text[32];
  const auto result = std::to_chars(text, text + sizeof(text), value);
  return std::string(text, result.ptr);
}

}  // namespace tribo::calibration
