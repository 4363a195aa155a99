// Reading and checking experiment tables (CSV and HDF5) into measurements
// (experiment_table.hpp).
#include "tribo/calibration/experiment_table.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <tuple>

#include <H5Cpp.h>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/isolated_read.hpp"

namespace tribo::calibration {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> SplitFields(std::string_view line, char separator) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(separator, start);
    fields.push_back(Trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

std::string RequiredColumnList() {
  std::string out;
  for (auto c : kRequiredColumns) out += (out.empty() ? "" : ", ") + std::string(c);
  return out;
}

std::string AllowedColumns() {
  std::string optional;
  for (auto c : kOptionalColumns) optional += (optional.empty() ? "" : ", ") + std::string(c);
  return RequiredColumnList() + " (required; sigma_uC_per_kg may be left out for replicate readings or with "
         "--sigma-rel); " + optional + " (optional)";
}

// The required columns a table must have (sigma can be made otherwise).
bool MustHave(std::string_view column) { return column != "sigma_uC_per_kg"; }

// A header name that is a known quantity with another or no unit gets a
// message that names the unit the table must use.
std::string UnknownColumnMessage(std::string_view name) {
  static const std::pair<std::string_view, std::string_view> stems[] = {
      {"rh", "rh_percent"},         {"mass_loading", "mass_loading_g"}, {"mass", "mass_loading_g"},
      {"time", "time_s"},           {"q_per_m", "q_per_m_uC_per_kg"},   {"qm", "q_per_m_uC_per_kg"},
      {"sigma", "sigma_uC_per_kg"}, {"frequency", "frequency_hz"},      {"amplitude", "amplitude_mm"},
      {"temperature", "temperature_C"}};
  const std::string n(name);
  for (const auto& [stem, column] : stems) {
    if (n == stem) return "column '" + n + "' has no unit in its name: write " + std::string(column);
    if (n.rfind(std::string(stem) + "_", 0) == 0)
      return "column '" + n + "': this quantity is read in the unit of " + std::string(column) +
             " only (convert the values and name the column " + std::string(column) + ")";
  }
  return "unknown column '" + n + "'; allowed: " + AllowedColumns();
}

// Checks the fields of one row; `where` is "file:line" (CSV) or "file: row k" (HDF5).
class RowReader {
 public:
  explicit RowReader(std::string where) : where_(std::move(where)) {}

  [[noreturn]] void Fail(std::string_view field, const std::string& rule, std::string_view value) const {
    std::ostringstream out;
    out << where_ << ": field '" << field << "': " << rule << ", got '" << value << "'";
    throw InputError(out.str());
  }

  double Number(std::string_view field, std::string_view text) const {
    if (text.empty()) Fail(field, "a number is required", text);
    double value = 0.0;
    const char* end = text.data() + text.size();
    // A leading '+' is allowed once ("+-1" is not a number).
    const bool plus = text.front() == '+';
    if (plus && (text.size() == 1 || text[1] == '+' || text[1] == '-')) Fail(field, "not a number", text);
    const auto [ptr, ec] = std::from_chars(text.data() + (plus ? 1 : 0), end, value);
    if (ec != std::errc() || ptr != end) Fail(field, "not a number", text);
    if (!std::isfinite(value)) Fail(field, "must be a finite number", text);
    return value;
  }

  double InRange(std::string_view field, std::string_view text, double lo, bool lo_open, double hi, bool hi_open,
                 const std::string& range) const {
    const double v = Number(field, text);
    if (lo_open ? !(v > lo) : !(v >= lo)) Fail(field, "must be in " + range, text);
    if (hi_open ? !(v < hi) : !(v <= hi)) Fail(field, "must be in " + range, text);
    return v;
  }

  std::int64_t Count(std::string_view field, std::string_view text) const {
    std::int64_t value = 0;
    const char* end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, value);
    if (text.empty() || ec != std::errc() || ptr != end || value < 0)
      Fail(field, "must be an integer >= 0", text);
    return value;
  }

 private:
  std::string where_;
};

constexpr double kInf = HUGE_VAL;

bool KnownColumn(const std::string& name) {
  return std::find(std::begin(kRequiredColumns), std::end(kRequiredColumns), name) != std::end(kRequiredColumns) ||
         std::find(std::begin(kOptionalColumns), std::end(kOptionalColumns), name) != std::end(kOptionalColumns);
}

// Rows from their field texts, checked, with duplicated conditions refused.
class TableBuilder {
 public:
  explicit TableBuilder(ExperimentTable& table) : table_(table) {}

  // field(name): the row's text of a column, nullopt when the table has no
  // such column. `where` prefixes messages ("t.csv:3"), `place` names the
  // row in another row's message ("line 3"), `line` is stored.
  template <typename Field>
  void Add(const std::string& where, const std::string& place, int line, Field&& field) {
    const RowReader r(where);
    auto required = [&](const char* name) { return field(name).value_or(std::string_view{}); };
    auto optional = [&](const char* name) -> std::optional<std::string_view> {
      const auto v = field(name);
      if (!v || v->empty()) return std::nullopt;
      return v;
    };
    Measurement m;
    m.line = line;
    m.rh_percent = r.InRange("rh_percent", required("rh_percent"), 0.0, false, 100.0, false, "[0, 100] %");
    m.mass_loading_g = r.InRange("mass_loading_g", required("mass_loading_g"), 0.0, true, kInf, true, "(0, inf) g");
    m.time_s = r.InRange("time_s", required("time_s"), 0.0, false, kInf, true, "[0, inf) s");
    m.q_per_m_uC_per_kg = r.Number("q_per_m_uC_per_kg", required("q_per_m_uC_per_kg"));
    if (const auto sigma = field("sigma_uC_per_kg")) {
      m.sigma_uC_per_kg = r.InRange("sigma_uC_per_kg", *sigma, 0.0, true, kInf, true, "(0, inf) uC/kg");
    } else {
      m.sigma_uC_per_kg = std::numeric_limits<double>::quiet_NaN();  // made in Finish
      has_sigma_ = false;
    }
    if (auto v = optional("frequency_hz")) m.frequency_hz = r.InRange("frequency_hz", *v, 0.0, true, kInf, true, "(0, inf) Hz");
    if (auto v = optional("amplitude_mm")) m.amplitude_mm = r.InRange("amplitude_mm", *v, 0.0, true, kInf, true, "(0, inf) mm");
    if (auto v = optional("temperature_C"))
      m.temperature_C = r.InRange("temperature_C", *v, -273.15, true, kInf, true, "(-273.15, inf) C");
    if (auto v = optional("collected_fraction"))
      m.collected_fraction = r.InRange("collected_fraction", *v, 0.0, true, 1.0, false, "(0, 1]");
    if (auto v = optional("replicate")) m.replicate = r.Count("replicate", *v);

    const Key key{m.rh_percent, m.mass_loading_g, m.time_s, m.frequency_hz.value_or(-1.0),
                  m.amplitude_mm.value_or(-1.0), m.temperature_C.value_or(-1000.0), m.replicate.value_or(-1)};
    wheres_.push_back(where);
    // Without a sigma column, rows of one condition are the replicates that make it.
    const auto [it, fresh] = seen_.emplace(key, place);
    if (!fresh && has_sigma_) {
      std::ostringstream out;
      out << where << ": duplicated condition (rh_percent " << m.rh_percent << ", mass_loading_g "
          << m.mass_loading_g << ", time_s " << m.time_s << ", and the same optional columns), first on "
          << it->second << "; number repeated readings in a 'replicate' column";
      throw InputError(out.str());
    }
    table_.rows.push_back(m);
  }

  // Gives every reading its sigma (see SigmaOptions) and notes the columns
  // read but not used.
  void Finish(const SigmaOptions& options) {
    auto& rows = table_.rows;
    for (const Measurement& m : rows) {
      if (m.temperature_C) Note("temperature_C");
      if (m.collected_fraction) Note("collected_fraction");
    }
    if (!options.relative && options.floor_uC_per_kg != 0.0)
      throw InputError(table_.source + ": --sigma-floor is used with --sigma-rel only");
    if (has_sigma_) {
      if (options.relative)
        throw InputError(table_.source + ": the table has a sigma_uC_per_kg column; --sigma-rel is for tables "
                         "without one");
      table_.sigma_source = "the table's sigma_uC_per_kg column";
      return;
    }
    if (options.relative) {
      const double r = *options.relative, floor = options.floor_uC_per_kg;
      if (!(r > 0.0) || !std::isfinite(r))
        throw InputError("--sigma-rel must be a relative uncertainty > 0; got " + std::to_string(r));
      if (!(floor >= 0.0) || !std::isfinite(floor))
        throw InputError("--sigma-floor must be >= 0 uC/kg; got " + std::to_string(floor));
      for (std::size_t i = 0; i < rows.size(); ++i) {
        rows[i].sigma_uC_per_kg = std::max(r * std::abs(rows[i].q_per_m_uC_per_kg), floor);
        if (!(rows[i].sigma_uC_per_kg > 0.0))
          throw InputError(wheres_[i] + ": q/m is 0 and --sigma-floor is 0, so sigma would be 0; give --sigma-floor");
      }
      std::ostringstream out;
      out << "max(" << r << " |q/m|, " << floor << " uC/kg) for every reading (--sigma-rel, --sigma-floor)";
      table_.sigma_source = out.str();
      return;
    }
    // Pool the replicates of each condition: mean, standard error of the mean.
    std::map<Key, std::vector<std::size_t>> groups;
    std::vector<Key> order;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const Measurement& m = rows[i];
      const Key key{m.rh_percent, m.mass_loading_g, m.time_s, m.frequency_hz.value_or(-1.0),
                    m.amplitude_mm.value_or(-1.0), m.temperature_C.value_or(-1000.0), -1};
      auto& g = groups[key];
      if (g.empty()) order.push_back(key);
      g.push_back(i);
    }
    std::vector<Measurement> pooled;
    std::size_t fewest = rows.size(), most = 0;
    for (const Key& key : order) {
      const auto& g = groups[key];
      const Measurement& first = rows[g.front()];
      std::ostringstream condition;
      condition << "rh_percent " << first.rh_percent << ", mass_loading_g " << first.mass_loading_g << ", time_s "
                << first.time_s;
      if (g.size() < 2)
        throw InputError(wheres_[g.front()] + ": the table has no sigma_uC_per_kg column and the reading at " +
                         condition.str() +
                         " has no replicate; add a sigma_uC_per_kg column, or give --sigma-rel R (the instrument's "
                         "relative uncertainty) with --sigma-floor F (uC/kg)");
      double mean = 0.0;
      for (const std::size_t i : g) mean += rows[i].q_per_m_uC_per_kg;
      mean /= static_cast<double>(g.size());
      double ss = 0.0;
      for (const std::size_t i : g) ss += (rows[i].q_per_m_uC_per_kg - mean) * (rows[i].q_per_m_uC_per_kg - mean);
      const double n = static_cast<double>(g.size());
      const double se = std::sqrt(ss / (n - 1.0) / n);
      if (!(se > 0.0))
        throw InputError(wheres_[g.front()] + ": the " + std::to_string(g.size()) + " replicates at " +
                         condition.str() +
                         " agree exactly, so their standard error is 0; add a sigma_uC_per_kg column, or give "
                         "--sigma-rel R with --sigma-floor F (uC/kg)");
      Measurement m = first;
      m.q_per_m_uC_per_kg = mean;
      m.sigma_uC_per_kg = se;
      m.replicate.reset();
      m.readings = static_cast<int>(g.size());
      pooled.push_back(m);
      fewest = std::min(fewest, g.size());
      most = std::max(most, g.size());
    }
    std::ostringstream out;
    out << "the standard error of the mean of the replicates (" << rows.size() << " readings pooled into "
        << pooled.size() << " conditions, " << fewest << (most > fewest ? "-" + std::to_string(most) : "")
        << " each)";
    table_.sigma_source = out.str();
    rows = std::move(pooled);
  }

 private:
  void Note(const char* column) {
    auto& u = table_.unused_columns;
    if (std::find(u.begin(), u.end(), column) == u.end()) u.emplace_back(column);
  }

  // Conditions seen so far, for duplicates: everything but the reading itself.
  using Key = std::tuple<double, double, double, double, double, double, std::int64_t>;
  ExperimentTable& table_;
  std::map<Key, std::string> seen_;
  std::vector<std::string> wheres_;  // per row, for messages
  bool has_sigma_ = true;
};

}  // namespace

namespace {
// The distinct values of one field over the rows, ascending.
std::vector<double> Distinct(const std::vector<Measurement>& rows, double Measurement::*field) {
  std::vector<double> v;
  for (const auto& r : rows) v.push_back(r.*field);
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}
}  // namespace

std::vector<double> ExperimentTable::RelativeHumidities() const { return Distinct(rows, &Measurement::rh_percent); }

std::vector<double> ExperimentTable::MassLoadings() const { return Distinct(rows, &Measurement::mass_loading_g); }

std::vector<Measurement> ExperimentTable::AtHumidity(double rh_percent) const {
  std::vector<Measurement> out;
  for (const auto& r : rows)
    if (r.rh_percent == rh_percent) out.push_back(r);
  return out;
}

// A field of a ';'-separated table with a decimal comma, as a number's text
// ("1,5" -> "1.5"); a thousands separator is refused.
std::string DecimalPoint(std::string_view field, const std::string& where, std::string_view name) {
  std::string t(field);
  const auto commas = std::count(t.begin(), t.end(), ',');
  if (commas > 1 || (commas == 1 && t.find('.') != std::string::npos))
    throw InputError(where + ": field '" + std::string(name) + "': '" + t +
                     "' has a thousands separator; write the number without it (a ';'-separated table is read with "
                     "decimal commas)");
  std::replace(t.begin(), t.end(), ',', '.');
  return t;
}

ExperimentTable ParseExperimentTable(std::string_view text, const std::string& source, const SigmaOptions& sigma) {
  ExperimentTable table;
  table.source = source;
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // UTF-8 byte-order mark
  char separator = ',';
  std::vector<std::string> converted;  // the current row's fields with decimal points

  std::vector<std::string> columns;
  std::map<std::string, std::size_t> column_index;
  TableBuilder builder(table);

  int line_number = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t eol = text.find('\n', pos);
    const std::string_view raw = text.substr(pos, eol == std::string_view::npos ? std::string_view::npos : eol - pos);
    pos = eol == std::string_view::npos ? text.size() + 1 : eol + 1;
    ++line_number;
    const std::string_view line = Trim(raw);
    if (line.empty()) continue;
    if (line.front() == '#') {
      if (columns.empty()) table.comments.emplace_back(Trim(line.substr(1)));
      continue;
    }
    if (columns.empty()) {  // the header sets the separator
      const bool semicolon = line.find(';') != std::string_view::npos, comma = line.find(',') != std::string_view::npos;
      if (semicolon && comma)
        throw InputError(source + ":" + std::to_string(line_number) +
                         ": the header mixes ',' and ';'; separate the columns by one of them");
      if (semicolon) {
        separator = ';';
        table.dialect = "';'-separated, decimal commas";
      }
    } else if (separator == ',' && line.find(';') != std::string_view::npos) {
      throw InputError(source + ":" + std::to_string(line_number) +
                       ": ';' in a table whose header is comma-separated; use one separator throughout");
    }
    auto fields = SplitFields(line, separator);
    if (separator == ';' && !columns.empty() && fields.size() == columns.size()) {
      converted.clear();
      for (std::size_t k = 0; k < fields.size(); ++k)
        converted.push_back(DecimalPoint(fields[k], source + ":" + std::to_string(line_number), columns[k]));
      for (std::size_t k = 0; k < fields.size(); ++k) fields[k] = converted[k];
    }
    if (columns.empty()) {  // the header
      for (std::size_t k = 0; k < fields.size(); ++k) {
        const std::string name(fields[k]);
        const bool known = KnownColumn(name);
        if (name.empty())
          throw InputError(source + ":" + std::to_string(line_number) + ": header column " +
                           std::to_string(k + 1) + " has no name");
        if (!known) throw InputError(source + ":" + std::to_string(line_number) + ": " + UnknownColumnMessage(name));
        if (!column_index.emplace(name, k).second)
          throw InputError(source + ":" + std::to_string(line_number) + ": column '" + name + "' appears twice");
        columns.push_back(name);
      }
      for (auto required : kRequiredColumns)
        if (MustHave(required) && !column_index.count(std::string(required)))
          throw InputError(source + ":" + std::to_string(line_number) + ": missing column '" +
                           std::string(required) + "'; required: " + RequiredColumnList());
      continue;
    }
    if (fields.size() != columns.size())
      throw InputError(source + ":" + std::to_string(line_number) + ": " + std::to_string(fields.size()) +
                       " fields, the header has " +
                       std::to_string(columns.size()));
    builder.Add(source + ":" + std::to_string(line_number), "line " + std::to_string(line_number), line_number,
                [&](const char* name) -> std::optional<std::string_view> {
                  const auto it = column_index.find(name);
                  if (it == column_index.end()) return std::nullopt;
                  return fields[it->second];
                });
  }
  if (columns.empty()) throw InputError(source + ": no header line (the first line that is not a '#' comment)");
  if (table.rows.empty()) throw InputError(source + ": the table has a header but no rows");
  builder.Finish(sigma);
  return table;
}

namespace {

// What an HDF5 experiment table holds before the row checks: every value as
// text, the comment lines, and the number of rows.
struct Hdf5Columns {
  std::vector<std::string> comments;
  std::map<std::string, std::vector<std::string>> columns;
  std::size_t rows = 0;
};

// The HDF5 part of the read, in whichever process runs it.
Hdf5Columns ReadHdf5Columns(const std::string& path) {
  Hdf5Columns out;
  std::vector<std::string>& comments = out.comments;
  H5::Exception::dontPrint();
  auto& columns = out.columns;
  std::size_t& rows = out.rows;
  std::string first_column;
  try {
    H5::H5File file;
    try {
      file.openFile(path, H5F_ACC_RDONLY);
    } catch (const H5::Exception&) {
      throw InputError(path + ": cannot open the experiment table as HDF5");
    }
    if (file.attrExists("comments")) {
      const H5::Attribute a = file.openAttribute("comments");
      std::string text;
      a.read(a.getStrType(), text);
      std::istringstream lines(text);
      for (std::string line; std::getline(lines, line);) comments.emplace_back(Trim(line));
    }
    for (hsize_t k = 0; k < file.getNumObjs(); ++k) {
      const std::string name = file.getObjnameByIdx(k);
      if (file.childObjType(name) != H5O_TYPE_DATASET) continue;
      if (!KnownColumn(name)) throw InputError(path + ": dataset /" + name + ": " + UnknownColumnMessage(name));
      const H5::DataSet d = file.openDataSet(name);
      const H5::DataSpace space = d.getSpace();
      if (space.getSimpleExtentNdims() != 1)
        throw InputError(path + ": dataset /" + name + " must be one-dimensional (one value per row)");
      hsize_t n = 0;
      space.getSimpleExtentDims(&n);
      constexpr hsize_t kMaxRows = 1'000'000;  // a damaged file may claim any length
      if (n > kMaxRows)
        throw InputError(path + ": dataset /" + name + " has " + std::to_string(n) + " rows; an experiment table "
                         "has at most " + std::to_string(kMaxRows));
      const H5T_class_t type = d.getTypeClass();
      std::vector<std::string> text(n);
      if (type == H5T_INTEGER) {
        std::vector<std::int64_t> v(n);
        if (n) d.read(v.data(), H5::PredType::NATIVE_INT64);
        for (hsize_t j = 0; j < n; ++j) text[j] = std::to_string(v[j]);
      } else if (type == H5T_FLOAT) {
        std::vector<double> v(n);
        if (n) d.read(v.data(), H5::PredType::NATIVE_DOUBLE);
        for (hsize_t j = 0; j < n; ++j) text[j] = RoundTripText(v[j]);
      } else {
        throw InputError(path + ": dataset /" + name + " must hold numbers (integers or floating point)");
      }
      if (first_column.empty()) {
        first_column = name;
        rows = n;
      } else if (n != rows) {
        throw InputError(path + ": dataset /" + name + " has " + std::to_string(n) + " rows, /" + first_column +
                         " has " + std::to_string(rows));
      }
      columns.emplace(name, std::move(text));
    }
  } catch (const H5::Exception& e) {
    throw InputError(path + ": cannot read the experiment table (" + e.getDetailMsg() + ")");
  }
  return out;
}

}  // namespace

ExperimentTable ReadExperimentTableHdf5(const std::string& path, const SigmaOptions& sigma) {
  ExperimentTable table;
  table.source = path;
  const std::string bytes = dem::ReadInChildProcess(path, "experiment table", [&] {
    const Hdf5Columns read = ReadHdf5Columns(path);
    dem::ByteWriter w;
    w.Strings(read.comments);
    w.Count(read.rows);
    w.Count(read.columns.size());
    for (const auto& [name, values] : read.columns) {
      w.String(name);
      w.Strings(values);
    }
    return w.Take();
  });
  dem::ByteReader r(bytes, path);
  table.comments = r.Strings();
  const std::size_t rows = r.Count();
  std::map<std::string, std::vector<std::string>> columns;
  for (std::uint64_t n = r.Count(), k = 0; k < n; ++k) {
    std::string name = r.String();
    std::vector<std::string> values = r.Strings();
    if (values.size() != rows) throw InputError(path + ": the child process that read the file handed back damaged data");
    columns.emplace(std::move(name), std::move(values));
  }
  for (auto required : kRequiredColumns)
    if (MustHave(required) && !columns.count(std::string(required)))
      throw InputError(path + ": missing dataset /" + std::string(required) +
                       "; required: " + RequiredColumnList());
  TableBuilder builder(table);
  for (std::size_t k = 0; k < rows; ++k) {
    const std::string row = "row " + std::to_string(k + 1);
    builder.Add(path + ": " + row, row, static_cast<int>(k + 1), [&](const char* name) -> std::optional<std::string_view> {
      const auto it = columns.find(name);
      if (it == columns.end()) return std::nullopt;
      return std::string_view(it->second[k]);
    });
  }
  if (table.rows.empty()) throw InputError(path + ": the table has no rows");
  builder.Finish(sigma);
  return table;
}

ExperimentTable ReadExperimentTable(const std::string& path, const SigmaOptions& sigma) {
  const auto dot = path.find_last_of('.');
  std::string extension = dot == std::string::npos ? "" : path.substr(dot);
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (extension == ".h5" || extension == ".hdf5") return ReadExperimentTableHdf5(path, sigma);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the experiment table");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(path + ": cannot read the experiment table");
  return ParseExperimentTable(text.str(), path, sigma);
}

}  // namespace tribo::calibration
