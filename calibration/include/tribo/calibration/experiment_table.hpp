// Experiment tables (DESIGN.md sec. 4): q/m measured after vibrating for some
// time, at several relative humidities and mass loadings. A CSV file whose
// header names carry their units (lines starting with '#' before the header
// say how the table was made), or an HDF5 file with the same columns as
// datasets. Every value is checked before any work starts
// (sec. 5): each error names the file, the line, the field, the allowed range
// and the value received.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace tribo::calibration {

// One row of the table: a Faraday-cup reading of q/m at time_s of vibration.
struct Measurement {
  double rh_percent = 0.0;           // relative humidity, [0, 100]
  double mass_loading_g = 0.0;       // mass of particles in the container, > 0
  double time_s = 0.0;               // vibration time (experiment time), >= 0
  double q_per_m_uC_per_kg = 0.0;    // measured charge per mass, finite
  double sigma_uC_per_kg = 0.0;      // its standard uncertainty, > 0
  std::optional<double> frequency_hz;        // vibration frequency, > 0
  std::optional<double> amplitude_mm;        // vibration amplitude, > 0
  std::optional<double> temperature_C;       // > -273.15
  std::optional<double> collected_fraction;  // of the particles, (0, 1]
  std::optional<std::int64_t> replicate;     // integer >= 0; tells repeated readings apart
  int line = 0;                      // line of the row in its file (1-based; the row number in HDF5)
  int readings = 1;                  // readings pooled into this row (replicates of a table without sigma)
};

// Where the readings' sigma comes from when a table has no sigma_uC_per_kg
// column: by default the replicates (rows of one condition, pooled into
// their mean with the standard error of the mean; at least 2 each), or,
// with `relative`, sigma = max(relative |q/m|, floor) for every reading (an
// instrument's relative uncertainty). A table with a sigma column takes
// neither.
struct SigmaOptions {
  std::optional<double> relative;    // > 0
  double floor_uC_per_kg = 0.0;      // >= 0; with `relative` only
};

struct ExperimentTable {
  std::string source;                // file the table was read from
  std::vector<std::string> comments; // the '#' lines before the header, without the '#'
  std::vector<Measurement> rows;     // in file order
  // Where sigma came from, in words ("the table's sigma_uC_per_kg column",
  // "the standard error of 2-3 replicates per condition", ...).
  std::string sigma_source;
  // Columns read and checked but not used by the models (temperature_C,
  // collected_fraction), when the table has them.
  std::vector<std::string> unused_columns;
  // How the text was read when it was not plain comma-separated ("';'-separated,
  // decimal commas"); empty otherwise.
  std::string dialect;

  // The distinct values, ascending.
  std::vector<double> RelativeHumidities() const;
  std::vector<double> MassLoadings() const;
  // The rows at one relative humidity, in file order.
  std::vector<Measurement> AtHumidity(double rh_percent) const;
};

// The column names a table may carry: the first four are required, and
// sigma_uC_per_kg unless the readings are replicates or SigmaOptions says
// how to make it.
inline constexpr std::string_view kRequiredColumns[] = {"rh_percent", "mass_loading_g", "time_s",
                                                        "q_per_m_uC_per_kg", "sigma_uC_per_kg"};
inline constexpr std::string_view kOptionalColumns[] = {"frequency_hz", "amplitude_mm", "temperature_C",
                                                        "collected_fraction", "replicate"};

// Reads a table: HDF5 when the name ends in .h5 or .hdf5 (any case), else CSV. Throws
// tribo::InputError. CSV as spreadsheets write it is read too: a UTF-8
// byte-order mark, CRLF line ends, and ';' separators with decimal commas
// (a header with ';' sets that dialect; a number with a thousands separator
// is refused, naming it).
ExperimentTable ReadExperimentTable(const std::string& path, const SigmaOptions& sigma = {});
// HDF5: one 1-D numeric dataset per column in the root group, named as the
// CSV columns, all of one length; an optional string attribute "comments"
// on the root (lines) says how the table was made. Messages name the row
// ("t.h5: row 3: field 'rh_percent': ..."). HDF5 reads the file in a child
// process (tribo/dem/isolated_read.hpp): a damaged file cannot crash or
// hang the caller.
ExperimentTable ReadExperimentTableHdf5(const std::string& path, const SigmaOptions& sigma = {});
// The same from text; `source` names it in messages.
ExperimentTable ParseExperimentTable(std::string_view text, const std::string& source,
                                     const SigmaOptions& sigma = {});

}  // namespace tribo::calibration
