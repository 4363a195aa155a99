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
  std::size_t n() const { return y.size(); }
};

Layout MakeLayout(const ExperimentTable& table);
// The table's layout, with a correction of one value per reading checked
// against it (throws tribo::InputError when the counts differ).
Layout LayoutWithCorrection(const ExperimentTable& table, const std::vector<double>& correction_uC_per_kg);

}  // namespace tribo::calibration::detail
