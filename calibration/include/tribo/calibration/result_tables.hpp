// Result tables of the calibration commands, written both as CSV (one file
// per table) and into one HDF5 file per run (DESIGN.md sec. 4: a group per
// table, a dataset per column with its "units" attribute, and every input as
// a string attribute of the root, so a result can be reproduced from the
// file alone).
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace tribo::calibration {

struct ResultColumn {
  std::string name;                // with its unit, as in CSV headers (e.g. "time_s")
  std::string units;               // the "units" attribute ("1" for pure numbers, "" for text)
  std::vector<double> numbers;     // a numeric column ...
  std::vector<std::string> texts;  // ... or a text column (then numbers is empty)
};

struct ResultTable {
  std::string name;                // CSV file stem and HDF5 group
  std::vector<ResultColumn> columns;

  ResultTable& Number(const std::string& column, const std::string& units, std::vector<double> values) {
    columns.push_back({column, units, std::move(values), {}});
    return *this;
  }
  ResultTable& Text(const std::string& column, std::vector<std::string> values) {
    columns.push_back({column, "", {}, std::move(values)});
    return *this;
  }
  std::size_t rows() const;
  // CSV with a header of the column names; numbers in shortest round-trip
  // form (NaN written empty), texts quoted when they hold a comma or quote.
  std::string FormatCsv() const;
};

using ResultAttributes = std::vector<std::pair<std::string, std::string>>;

// Writes every table to `path` (created or overwritten). Throws
// tribo::InputError when the file cannot be written.
void WriteResultsHdf5(const std::string& path, const ResultAttributes& inputs, const std::vector<ResultTable>& tables);

}  // namespace tribo::calibration
