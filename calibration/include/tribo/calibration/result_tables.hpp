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
  // The column of that name; nullptr when the table has none.
  const ResultColumn* Column(const std::string& name) const;
  // CSV with a header of the column names; numbers in shortest round-trip
  // form (NaN written empty), texts quoted when they hold a comma or quote.
  std::string FormatCsv() const;
};

using ResultAttributes = std::vector<std::pair<std::string, std::string>>;

// Writes every table to `path` (created or overwritten). Throws
// tribo::InputError when the file cannot be written.
void WriteResultsHdf5(const std::string& path, const ResultAttributes& inputs, const std::vector<ResultTable>& tables);

// A results file read back: the root's string attributes and every group
// of one-dimensional datasets as a table (numbers as doubles, strings as
// texts, columns in the file's name order, units from their attributes).
struct ResultsFile {
  ResultAttributes attributes;
  std::vector<ResultTable> tables;
  const ResultTable* Table(const std::string& name) const;
  const std::string* Attribute(const std::string& name) const;
};
// Throws tribo::InputError ("PATH: ...") for a file that is not HDF5 or a
// dataset that is neither 1-D numbers nor 1-D strings. HDF5 reads the file
// in a child process (tribo/dem/isolated_read.hpp): a damaged file cannot
// crash or hang the caller.
ResultsFile ReadResultsHdf5(const std::string& path);

}  // namespace tribo::calibration
