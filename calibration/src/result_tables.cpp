// Result tables as CSV and as HDF5 results files, written and read back
// (result_tables.hpp).
#include "tribo/calibration/result_tables.hpp"

#include <H5Cpp.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/isolated_read.hpp"

namespace tribo::calibration {
namespace {

std::string NumberText(double value) { return std::isnan(value) ? std::string() : RoundTripText(value); }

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

const ResultColumn* ResultTable::Column(const std::string& name) const {
  for (const auto& c : columns)
    if (c.name == name) return &c;
  return nullptr;
}

const ResultTable* ResultsFile::Table(const std::string& name) const {
  for (const auto& t : tables)
    if (t.name == name) return &t;
  return nullptr;
}

const std::string* ResultsFile::Attribute(const std::string& name) const {
  for (const auto& [key, value] : attributes)
    if (key == name) return &value;
  return nullptr;
}

namespace {

std::string ReadStringAttribute(const H5::Attribute& a) {
  const H5::DataType type = a.getDataType();
  if (type.getClass() != H5T_STRING) return "";
  std::string value;
  a.read(a.getStrType(), value);
  return value;
}

ResultColumn ReadColumn(const H5::Group& group, const std::string& name, const std::string& where) {
  const H5::DataSet d = group.openDataSet(name);
  const H5::DataSpace space = d.getSpace();
  if (space.getSimpleExtentNdims() != 1) throw InputError(where + ": not a one-dimensional dataset");
  hsize_t n = 0;
  space.getSimpleExtentDims(&n);
  // A damaged file may claim any length: no table of tribocal's is longer.
  constexpr hsize_t kMaxRows = 10'000'000;
  if (n > kMaxRows)
    throw InputError(where + ": " + std::to_string(n) + " rows, more than the " + std::to_string(kMaxRows) +
                     " a results table holds (a damaged file?)");
  ResultColumn c;
  c.name = name;
  if (d.attrExists("units")) c.units = ReadStringAttribute(d.openAttribute("units"));
  const H5T_class_t cls = d.getTypeClass();
  if (cls == H5T_FLOAT || cls == H5T_INTEGER) {
    c.numbers.resize(n);
    if (n > 0) d.read(c.numbers.data(), H5::PredType::NATIVE_DOUBLE);
    return c;
  }
  if (cls != H5T_STRING) throw InputError(where + ": neither numbers nor strings");
  const H5::StrType type = d.getStrType();
  if (type.isVariableStr()) {
    std::vector<char*> pointers(n, nullptr);
    const H5::StrType memory(H5::PredType::C_S1, H5T_VARIABLE);
    try {
      if (n > 0) d.read(pointers.data(), memory);
    } catch (const H5::Exception&) {
      // A read that failed part-way has allocated some strings already.
      H5Dvlen_reclaim(memory.getId(), space.getId(), H5P_DEFAULT, pointers.data());
      throw;
    }
    for (char* p : pointers) c.texts.emplace_back(p ? p : "");
    if (n > 0) H5Dvlen_reclaim(memory.getId(), space.getId(), H5P_DEFAULT, pointers.data());
  } else {
    const std::size_t width = type.getSize();
    std::vector<char> buffer(n * width);
    if (n > 0) d.read(buffer.data(), type);
    for (hsize_t r = 0; r < n; ++r) {
      std::string t(buffer.data() + r * width, width);
      t.erase(std::find(t.begin(), t.end(), '\0'), t.end());
      c.texts.push_back(t);
    }
  }
  return c;
}

// The read itself, in whichever process runs it.
ResultsFile ReadResultsHere(const std::string& path) {
  ResultsFile out;
  try {
    H5::Exception::dontPrint();
    if (H5::H5File::isHdf5(path) <= 0) throw InputError(path + ": not an HDF5 file");
    const H5::H5File file(path, H5F_ACC_RDONLY);
    for (int k = 0; k < file.getNumAttrs(); ++k) {
      const H5::Attribute a = file.openAttribute(static_cast<unsigned>(k));
      out.attributes.emplace_back(a.getName(), ReadStringAttribute(a));
    }
    for (hsize_t k = 0; k < file.getNumObjs(); ++k) {
      const std::string name = file.getObjnameByIdx(k);
      if (file.getObjTypeByIdx(k) != H5G_GROUP) continue;
      const H5::Group group = file.openGroup(name);
      ResultTable table{name, {}};
      for (hsize_t j = 0; j < group.getNumObjs(); ++j) {
        if (group.getObjTypeByIdx(j) != H5G_DATASET) continue;
        const std::string column = group.getObjnameByIdx(j);
        table.columns.push_back(ReadColumn(group, column, path + ": /" + name + "/" + column));
      }
      out.tables.push_back(std::move(table));
    }
  } catch (const H5::Exception& e) {
    throw InputError(path + ": cannot read the results file (" + e.getDetailMsg() + ")");
  }
  return out;
}

}  // namespace

ResultsFile ReadResultsHdf5(const std::string& path) {
  const std::string bytes = dem::ReadInChildProcess(path, "results file", [&] {
    const ResultsFile file = ReadResultsHere(path);
    dem::ByteWriter w;
    w.Count(file.attributes.size());
    for (const auto& [key, value] : file.attributes) {
      w.String(key);
      w.String(value);
    }
    w.Count(file.tables.size());
    for (const auto& table : file.tables) {
      w.String(table.name);
      w.Count(table.columns.size());
      for (const auto& c : table.columns) {
        w.String(c.name);
        w.String(c.units);
        w.Array(c.numbers);
        w.Strings(c.texts);
      }
    }
    return w.Take();
  });
  dem::ByteReader r(bytes, path);
  ResultsFile out;
  for (std::uint64_t n = r.Count(), k = 0; k < n; ++k) {
    std::string key = r.String();
    out.attributes.emplace_back(std::move(key), r.String());
  }
  for (std::uint64_t n = r.Count(), k = 0; k < n; ++k) {
    ResultTable table{r.String(), {}};
    for (std::uint64_t m = r.Count(), j = 0; j < m; ++j) {
      ResultColumn c;
      c.name = r.String();
      c.units = r.String();
      c.numbers = r.Array<double>();
      c.texts = r.Strings();
      table.columns.push_back(std::move(c));
    }
    out.tables.push_back(std::move(table));
  }
  return out;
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
