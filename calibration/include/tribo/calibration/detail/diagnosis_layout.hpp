// The readings of an experiment table as the diagnosis indexes them (its
// humidities, bed conditions and times); internal to the diagnosis.
#pragma once

#include <cstddef>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/forward_model.hpp"

namespace tribo::calibration::detail {

struct Layout {
  std::vector<double> rh;                  // ascending
  std::vector<BedCondition> conditions;    // ascending
  std::vector<std::vector<double>> times;  // per condition: the distinct times of its readings
  std::vector<int> h, c, t;                // per reading: humidity, condition, time index
  std::vector<double> time, y, sigma, mass;
  std::vector<int> line;
  // 1 for a reading the fits weigh, 0 for one set aside (a bad reading):
  // its prediction is made, its residual is not counted.
  std::vector<char> active;
  std::size_t n() const { return y.size(); }
  std::size_t weighed() const;
};

// The readings of `table`; `sigma` (one per reading) replaces the table's
// sigma and `active` sets readings aside, when given (a reading count other
// than the table's throws tribo::InputError).
Layout MakeLayout(const ExperimentTable& table, const std::vector<double>& sigma = {},
                  const std::vector<char>& active = {});
// The table's layout, with a correction of one value per reading checked
// against it (throws tribo::InputError when the counts differ).
Layout LayoutWithCorrection(const ExperimentTable& table, const std::vector<double>& correction_uC_per_kg,
                            const std::vector<double>& sigma = {}, const std::vector<char>& active = {});

}  // namespace tribo::calibration::detail
