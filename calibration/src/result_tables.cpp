#include "tribo/calibration/result_tables.hpp"

#include <H5Cpp.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <sstream>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

std::string NumberText(double value) {
  if (std::isnan(value)) return "";
  char text[32];
  const auto result = std::to_chars(text, text + sizeof(text), value);
  return std::string(text, result.ptr);
}

std::string Quoted(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

void StringAttribute(H5::H5Object& object, const std::string& name, const std::string& value) {
  H5::StrType type(H5::PredType::C_S1, std::max<std::size_t>(1, value.size()));
  H5::Attribute a = object.createAttribute(name, type, H5::DataSpace(H5S_SCALAR));
  a.write(type, value.empty() ? std::string(" ") : value);
}

}  // namespace

std::size_t ResultTable::rows() const {
  std::size_t n = 0;
  for (const auto& c : columns) n = std::max(n, c.texts.empty() ? c.numbers.size() : c.texts.size());
  return n;
}

std::string ResultTable::FormatCsv() const {
  std::ostringstream out;
  for (std::size_t k = 0; k < columns.size(); ++k) out << (k ? "," : "") << columns[k].name;
  out << "\n";
  for (std::size_t r = 0; r < rows(); ++r) {
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const auto& c = columns[k];
      if (k) out << ",";
      if (!c.texts.empty()) out << (r < c.texts.size() ? Quoted(c.texts[r]) : "");
      else out << (r < c.numbers.size() ? NumberText(c.numbers[r]) : "");
    }
    out << "\n";
  }
  return out.str();
}

void WriteResultsHdf5(const std::string& path, const ResultAttributes& inputs, const std::vector<ResultTable>& tables) {
  try {
    H5::Exception::dontPrint();
    H5::H5File file(path, H5F_ACC_TRUNC);
    for (const auto& [name, value] : inputs) StringAttribute(file, name, value);
    for (const auto& table : tables) {
      H5::Group group = file.createGroup("/" + table.name);
      for (const auto& c : table.columns) {
        if (!c.texts.empty()) {
          // Variable-length strings, one per row.
          std::vector<const char*> pointers;
          for (const auto& t : c.texts) pointers.push_back(t.c_str());
          const hsize_t dims[1] = {pointers.size()};
          H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
          H5::DataSet d = group.createDataSet(c.name, type, H5::DataSpace(1, dims));
          d.write(pointers.data(), type);
          StringAttribute(d, "units", "text");
          continue;
        }
        const hsize_t dims[1] = {c.numbers.size()};
        H5::DataSet d = group.createDataSet(c.name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(1, dims));
        if (!c.numbers.empty()) d.write(c.numbers.data(), H5::PredType::NATIVE_DOUBLE);
        StringAttribute(d, "units", c.units);
      }
    }
  } catch (const H5::Exception& e) {
    throw InputError(path + ": cannot write the results file (" + e.getDetailMsg() + ")");
  }
}

}  // namespace tribo::calibration
