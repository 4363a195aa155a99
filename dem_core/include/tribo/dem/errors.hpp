// The few exception types thrown at tribocal's API boundaries.
// Each message names the file, line, field, allowed range and value received.
#pragma once

#include <stdexcept>
#include <string>

namespace tribo {

// A configuration value is missing, unknown or outside its allowed range.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An input file (table, particle file) cannot be read or holds bad data.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A computation left its domain of validity (time step too large, NaN, ...).
class NumericalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace tribo
