// A laboratory's errors drawn on a clean q/m series (DESIGN.md, "Laboratory
// data and the decision"): the noise, sigma quoted off by a common factor,
// bad readings, replicates without a sigma column. The diagnosis's error
// rates are measured on many such draws of the same clean DEM curves.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"

namespace tribo::calibration {

struct LaboratoryNoise {
  // The true sigma of a reading: max(relative |q/m|, floor), as synthesize draws it.
  double relative = 0.03;             // >= 0
  double floor_uC_per_kg = 0.05;      // > 0
  // The sigma the table quotes over the true one (1 / 1.5: quoted 1.5x too
  // small). In (0, 100].
  double quoted_sigma_factor = 1.0;
  // Readings moved by bad_reading_sigma of their true sigma (sign at
  // random), at distinct random rows. In [0, rows].
  int bad_readings = 0;
  double bad_reading_sigma = 8.0;     // > 0
  // 1: one reading per condition with its sigma. k >= 2: k readings per
  // condition and no sigma column, pooled into their mean and standard
  // error as a table read from a file is. In [1, 100].
  int replicates = 1;

  // Empty when valid; else "laboratory noise: <field> must be in [a, b]; got v".
  std::string Validate() const;
};

struct LaboratoryTable {
  ExperimentTable table;
  // The table's rows that hold a bad reading (with replicates: the
  // condition whose mean holds one), ascending.
  std::vector<std::size_t> bad_rows;
};

// One draw of `noise` on the clean readings (their q/m the truth; sigma and
// line ignored; a vibration of their own, frequency_hz and amplitude_mm,
// kept). The same clean rows, noise and seed give the same table. Throws
// tribo::InputError for invalid noise, or when only some rows give a
// vibration of their own.
LaboratoryTable DrawLaboratoryTable(std::span<const Measurement> clean, const LaboratoryNoise& noise,
                                    std::uint64_t seed);

}  // namespace tribo::calibration
