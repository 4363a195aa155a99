// Reading the result files back in the tests: a dataset's values and shape,
// and its string attributes (HDF5 C++ API).
#pragma once

#include <H5Cpp.h>

#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

namespace tribo::test_support {

// Every dataset of charge.h5 (each must carry a "units" attribute).
inline constexpr const char* kChargeFileDatasets[] = {
    "/time_s", "/vibration_time_s", "/experiment_time_s", "/charge_histogram/bin_edges_C",
    "/charge_histogram/counts", "/charge_histogram/underflow", "/charge_histogram/overflow",
    "/wall_charge/patch_centre_m", "/wall_charge/patch_normal", "/wall_charge/patch_area_m2",
    "/wall_charge/patch_wall", "/wall_charge/patch_charge_C",
    "/wall_charge/patch_surface_charge_density_C_per_m2", "/wall_charge/total_charge_C"};

// Values of a dataset (converted to T) and its dimensions.
template <typename T>
struct DatasetValues {
  std::vector<T> values;
  std::vector<hsize_t> dims;
};

template <typename T>
const H5::PredType& NativeType() {
  if constexpr (std::is_same_v<T, double>) return H5::PredType::NATIVE_DOUBLE;
  else if constexpr (std::is_same_v<T, std::int64_t>) return H5::PredType::NATIVE_INT64;
  else return H5::PredType::NATIVE_UINT8;
}

template <typename T>
DatasetValues<T> ReadDataset(const H5::H5File& file, const std::string& path) {
  const H5::DataSet d = file.openDataSet(path);
  const H5::DataSpace space = d.getSpace();
  DatasetValues<T> out;
  out.dims.resize(static_cast<std::size_t>(space.getSimpleExtentNdims()));
  space.getSimpleExtentDims(out.dims.data());
  hsize_t n = 1;
  for (const hsize_t k : out.dims) n *= k;
  out.values.resize(n);
  if (n > 0) d.read(out.values.data(), NativeType<T>());
  return out;
}

// A string attribute of a dataset or group ("" when there is none).
inline std::string StringAttribute(const H5::H5Object& object, const std::string& name) {
  if (!object.attrExists(name)) return "";
  const H5::Attribute a = object.openAttribute(name);
  std::string value;
  a.read(a.getStrType(), value);
  return value;
}

inline std::string UnitsOf(const H5::H5File& file, const std::string& dataset) {
  return StringAttribute(file.openDataSet(dataset), "units");
}

}  // namespace tribo::test_support
