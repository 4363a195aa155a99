#include "tribo/calibration/experiment_table.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <tuple>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    fields.push_back(Trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

std::string AllowedColumns() {
  std::string out;
  for (auto c : kRequiredColumns) out += (out.empty() ? "" : ", ") + std::string(c);
  out += " (required); ";
  bool first = true;
  for (auto c : kOptionalColumns) {
    out += (first ? "" : ", ") + std::string(c);
    first = false;
  }
  return out + " (optional)";
}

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

class RowReader {
 public:
  RowReader(const std::string& source, int line) : source_(source), line_(line) {}

  [[noreturn]] void Fail(std::string_view field, const std::string& rule, std::string_view value) const {
    std::ostringstream out;
    out << source_ << ":" << line_ << ": field '" << field << "': " << rule << ", got '" << value << "'";
    throw InputError(out.str());
  }

  double Number(std::string_view field, std::string_view text) const {
    if (text.empty()) Fail(field, "a number is required", text);
    double value = 0.0;
    const char* end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data() + (text.front() == '+' ? 1 : 0), end, value);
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
  const std::string& source_;
  int line_;
};

constexpr double kInf = HUGE_VAL;

}  // namespace

std::vector<double> ExperimentTable::RelativeHumidities() const {
  std::vector<double> v;
  for (const auto& r : rows) v.push_back(r.rh_percent);
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

std::vector<double> ExperimentTable::MassLoadings() const {
  std::vector<double> v;
  for (const auto& r : rows) v.push_back(r.mass_loading_g);
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

std::vector<Measurement> ExperimentTable::AtHumidity(double rh_percent) const {
  std::vector<Measurement> out;
  for (const auto& r : rows)
    if (r.rh_percent == rh_percent) out.push_back(r);
  return out;
}

ExperimentTable ParseExperimentTable(std::string_view text, const std::string& source) {
  ExperimentTable table;
  table.source = source;
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // UTF-8 byte-order mark

  std::vector<std::string> columns;
  std::map<std::string, std::size_t> column_index;
  // Conditions seen so far, for duplicates: everything but the reading itself.
  using Key = std::tuple<double, double, double, double, double, double, std::int64_t>;
  std::map<Key, int> seen;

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
    const auto fields = SplitFields(line);
    if (columns.empty()) {  // the header
      for (std::size_t k = 0; k < fields.size(); ++k) {
        const std::string name(fields[k]);
        const bool known = std::find(std::begin(kRequiredColumns), std::end(kRequiredColumns), name) !=
                               std::end(kRequiredColumns) ||
                           std::find(std::begin(kOptionalColumns), std::end(kOptionalColumns), name) !=
                               std::end(kOptionalColumns);
        if (name.empty())
          throw InputError(source + ":" + std::to_string(line_number) + ": header column " +
                           std::to_string(k + 1) + " has no name");
        if (!known) throw InputError(source + ":" + std::to_string(line_number) + ": " + UnknownColumnMessage(name));
        if (!column_index.emplace(name, k).second)
          throw InputError(source + ":" + std::to_string(line_number) + ": column '" + name + "' appears twice");
        columns.push_back(name);
      }
      for (auto required : kRequiredColumns)
        if (!column_index.count(std::string(required)))
          throw InputError(source + ":" + std::to_string(line_number) + ": missing column '" +
                           std::string(required) + "'; required: rh_percent, mass_loading_g, time_s, "
                           "q_per_m_uC_per_kg, sigma_uC_per_kg");
      continue;
    }
    if (fields.size() != columns.size())
      throw InputError(source + ":" + std::to_string(line_number) + ": " + std::to_string(fields.size()) +
                       " fields, the header has " +
                       std::to_string(columns.size()));
    const RowReader r(source, line_number);
    auto field = [&](const char* name) { return fields[column_index.at(name)]; };
    auto optional = [&](const char* name) -> std::optional<std::string_view> {
      const auto it = column_index.find(name);
      if (it == column_index.end() || fields[it->second].empty()) return std::nullopt;
      return fields[it->second];
    };
    Measurement m;
    m.line = line_number;
    m.rh_percent = r.InRange("rh_percent", field("rh_percent"), 0.0, false, 100.0, false, "[0, 100] %");
    m.mass_loading_g = r.InRange("mass_loading_g", field("mass_loading_g"), 0.0, true, kInf, true, "(0, inf) g");
    m.time_s = r.InRange("time_s", field("time_s"), 0.0, false, kInf, true, "[0, inf) s");
    m.q_per_m_uC_per_kg = r.Number("q_per_m_uC_per_kg", field("q_per_m_uC_per_kg"));
    m.sigma_uC_per_kg = r.InRange("sigma_uC_per_kg", field("sigma_uC_per_kg"), 0.0, true, kInf, true, "(0, inf) uC/kg");
    if (auto v = optional("frequency_hz")) m.frequency_hz = r.InRange("frequency_hz", *v, 0.0, true, kInf, true, "(0, inf) Hz");
    if (auto v = optional("amplitude_mm")) m.amplitude_mm = r.InRange("amplitude_mm", *v, 0.0, true, kInf, true, "(0, inf) mm");
    if (auto v = optional("temperature_C"))
      m.temperature_C = r.InRange("temperature_C", *v, -273.15, true, kInf, true, "(-273.15, inf) C");
    if (auto v = optional("collected_fraction"))
      m.collected_fraction = r.InRange("collected_fraction", *v, 0.0, true, 1.0, false, "(0, 1]");
    if (auto v = optional("replicate")) m.replicate = r.Count("replicate", *v);

    const Key key{m.rh_percent, m.mass_loading_g, m.time_s, m.frequency_hz.value_or(-1.0),
                  m.amplitude_mm.value_or(-1.0), m.temperature_C.value_or(-1000.0), m.replicate.value_or(-1)};
    const auto [it, fresh] = seen.emplace(key, line_number);
    if (!fresh) {
      std::ostringstream out;
      out << source << ":" << line_number << ": duplicated condition (rh_percent " << m.rh_percent
          << ", mass_loading_g " << m.mass_loading_g << ", time_s " << m.time_s
          << ", and the same optional columns), first on line " << it->second
          << "; number repeated readings in a 'replicate' column";
      throw InputError(out.str());
    }
    table.rows.push_back(m);
  }
  if (columns.empty()) throw InputError(source + ": no header line (the first line that is not a '#' comment)");
  if (table.rows.empty()) throw InputError(source + ": the table has a header but no rows");
  return table;
}

ExperimentTable ReadExperimentTable(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the experiment table");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(path + ": cannot read the experiment table");
  return ParseExperimentTable(text.str(), path);
}

}  // namespace tribo::calibration
