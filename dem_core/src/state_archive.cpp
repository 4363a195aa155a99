// A StateArchive in an HDF5 file: each entry one rank-1 dataset at its name
// (the '/' in names make groups), typed double, int64, uint32 or uint8.
#include "tribo/dem/state_archive.hpp"

#include "tribo/dem/isolated_read.hpp"

#include <hdf5.h>

#include <cstdio>
#include <filesystem>

namespace tribo::dem {

namespace {

// Closes an HDF5 handle when it leaves scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }
  hid_t release() {
    const hid_t id = id_;
    id_ = -1;
    return id;
  }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

template <typename T>
bool WriteEntry(hid_t file, hid_t lcpl, const std::string& name, const std::vector<T>& values, hid_t type) {
  const hsize_t dims[1] = {values.size()};
  Handle space(H5Screate_simple(1, dims, nullptr), H5Sclose);
  if (!space.ok()) return false;
  Handle set(H5Dcreate2(file, name.c_str(), type, space.get(), lcpl, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (!set.ok()) return false;
  return values.empty() || H5Dwrite(set.get(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) >= 0;
}

struct ReadContext {
  StateArchive* archive;
  std::string error;
  std::uintmax_t file_bytes = 0;  // archives are written uncompressed: no entry is larger
};

template <typename T>
bool ReadEntry(hid_t set, hid_t type, std::vector<T>& out, std::uintmax_t file_bytes) {
  Handle space(H5Dget_space(set), H5Sclose);
  if (!space.ok() || H5Sget_simple_extent_ndims(space.get()) != 1) return false;
  hsize_t dims[1] = {0};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (dims[0] > file_bytes / sizeof(T)) return false;  // a damaged file claiming more than it holds
  out.resize(dims[0]);
  return out.empty() || H5Dread(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) >= 0;
}

herr_t VisitObject(hid_t root, const char* name, const H5O_info_t* info, void* data) {
  auto& context = *static_cast<ReadContext*>(data);
  if (info->type != H5O_TYPE_DATASET) return 0;
  Handle set(H5Dopen2(root, name, H5P_DEFAULT), H5Dclose);
  Handle type(set.ok() ? H5Dget_type(set.get()) : -1, H5Tclose);
  bool ok = set.ok() && type.ok();
  if (ok) {
    const H5T_class_t kind = H5Tget_class(type.get());
    const std::size_t size = H5Tget_size(type.get());
    StateArchive& a = *context.archive;
    if (kind == H5T_FLOAT && size == 8) ok = ReadEntry(set.get(), H5T_NATIVE_DOUBLE, a.doubles[name], context.file_bytes);
    else if (kind == H5T_INTEGER && size == 8) ok = ReadEntry(set.get(), H5T_NATIVE_INT64, a.integers[name], context.file_bytes);
    else if (kind == H5T_INTEGER && size == 4) ok = ReadEntry(set.get(), H5T_NATIVE_UINT32, a.indices[name], context.file_bytes);
    else if (kind == H5T_INTEGER && size == 1) ok = ReadEntry(set.get(), H5T_NATIVE_UINT8, a.bytes[name], context.file_bytes);
    else ok = false;
  }
  if (!ok) {
    context.error = std::string("dataset '") + name + "' cannot be read as a checkpoint entry";
    return -1;
  }
  return 0;
}

herr_t CollectAttribute(hid_t location, const char* name, const H5A_info_t*, void* data) {
  auto& out = *static_cast<std::vector<std::pair<std::string, std::string>>*>(data);
  Handle attribute(H5Aopen(location, name, H5P_DEFAULT), H5Aclose);
  Handle type(attribute.ok() ? H5Aget_type(attribute.get()) : -1, H5Tclose);
  if (!type.ok() || H5Tget_class(type.get()) != H5T_STRING) return 0;
  std::string value(H5Tget_size(type.get()), '\0');
  if (H5Aread(attribute.get(), type.get(), value.data()) < 0) return 0;
  if (const auto end = value.find('\0'); end != std::string::npos) value.resize(end);
  out.emplace_back(name, value);
  return 0;
}

}  // namespace

void WriteStateArchive(const std::string& path, const StateArchive& archive,
                       const std::vector<std::pair<std::string, std::string>>& attributes, const std::string& kind) {
  const std::string temporary = path + ".tmp";
  bool ok = true;
  // HDF5's own error stack would print to stderr; the message below says it.
  H5E_auto2_t handler = nullptr;
  void* handler_data = nullptr;
  H5Eget_auto2(H5E_DEFAULT, &handler, &handler_data);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  {
    Handle file(H5Fcreate(temporary.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
    ok = file.ok() && lcpl.ok() && H5Pset_create_intermediate_group(lcpl.get(), 1) >= 0;
    for (const auto& [name, values] : archive.doubles)
      ok = ok && WriteEntry(file.get(), lcpl.get(), name, values, H5T_NATIVE_DOUBLE);
    for (const auto& [name, values] : archive.integers)
      ok = ok && WriteEntry(file.get(), lcpl.get(), name, values, H5T_NATIVE_INT64);
    for (const auto& [name, values] : archive.indices)
      ok = ok && WriteEntry(file.get(), lcpl.get(), name, values, H5T_NATIVE_UINT32);
    for (const auto& [name, values] : archive.bytes)
      ok = ok && WriteEntry(file.get(), lcpl.get(), name, values, H5T_NATIVE_UINT8);
    for (const auto& [key, value] : attributes) {
      if (!ok) break;
      Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
      ok = type.ok() && H5Tset_size(type.get(), std::max<std::size_t>(1, value.size())) >= 0;
      Handle space(H5Screate(H5S_SCALAR), H5Sclose);
      Handle attribute(ok ? H5Acreate2(file.get(), key.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT) : -1,
                       H5Aclose);
      ok = attribute.ok() && H5Awrite(attribute.get(), type.get(), value.empty() ? " " : value.c_str()) >= 0;
    }
    ok = ok && H5Fflush(file.get(), H5F_SCOPE_GLOBAL) >= 0;
    ok = ok && H5Fclose(file.release()) >= 0;
  }
  H5Eset_auto2(H5E_DEFAULT, handler, handler_data);
  std::error_code ec;
  if (ok) std::filesystem::rename(temporary, path, ec);
  if (!ok || ec) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    throw InputError(path + ": cannot write the " + kind + " (" +
                     (ec ? ec.message() : std::string("HDF5 could not write ") + temporary + "; disk full?") + ")");
  }
}

namespace {

using Attributes = std::vector<std::pair<std::string, std::string>>;

// The read itself, in whichever process runs it; `attributes` may be null.
StateArchive ReadArchiveHere(const std::string& path, Attributes* attributes, const std::string& kind) {
  StateArchive archive;
  archive.source = path;
  // HDF5's own error stack would print to stderr; the message below says it.
  H5E_auto2_t handler = nullptr;
  void* handler_data = nullptr;
  H5Eget_auto2(H5E_DEFAULT, &handler, &handler_data);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  ReadContext context{&archive, {}, 0};
  {
    std::error_code ec;
    context.file_bytes = std::filesystem::file_size(path, ec);
    if (ec) context.file_bytes = 0;
  }
  bool ok;
  {
    Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    ok = file.ok();
    if (!ok) context.error = "it is missing, not an HDF5 file, or cannot be opened";
    ok = ok && H5Ovisit2(file.get(), H5_INDEX_NAME, H5_ITER_INC, VisitObject, &context, H5O_INFO_BASIC) >= 0;
    if (ok && attributes) {
      attributes->clear();
      hsize_t index = 0;
      H5Aiterate2(file.get(), H5_INDEX_NAME, H5_ITER_INC, &index, CollectAttribute, attributes);
    }
  }
  H5Eset_auto2(H5E_DEFAULT, handler, handler_data);
  if (!ok) throw InputError(path + ": cannot read the " + kind + ": " + context.error);
  return archive;
}

template <typename T>
void EncodeEntries(ByteWriter& w, const std::map<std::string, std::vector<T>>& entries) {
  w.Count(entries.size());
  for (const auto& [name, values] : entries) {
    w.String(name);
    w.Array(values);
  }
}

template <typename T>
void DecodeEntries(ByteReader& r, std::map<std::string, std::vector<T>>& entries) {
  for (std::uint64_t n = r.Count(), k = 0; k < n; ++k) {
    std::string name = r.String();
    entries[std::move(name)] = r.Array<T>();
  }
}

}  // namespace

StateArchive ReadStateArchive(const std::string& path, Attributes* attributes, const std::string& kind) {
  const std::string bytes = ReadInChildProcess(path, kind, [&] {
    Attributes found;
    const StateArchive archive = ReadArchiveHere(path, attributes ? &found : nullptr, kind);
    ByteWriter w;
    EncodeEntries(w, archive.doubles);
    EncodeEntries(w, archive.integers);
    EncodeEntries(w, archive.indices);
    EncodeEntries(w, archive.bytes);
    w.Count(found.size());
    for (const auto& [key, value] : found) {
      w.String(key);
      w.String(value);
    }
    return w.Take();
  });
  ByteReader r(bytes, path);
  StateArchive archive;
  archive.source = path;
  DecodeEntries(r, archive.doubles);
  DecodeEntries(r, archive.integers);
  DecodeEntries(r, archive.indices);
  DecodeEntries(r, archive.bytes);
  Attributes found;
  for (std::uint64_t n = r.Count(), k = 0; k < n; ++k) {
    std::string key = r.String();
    found.emplace_back(std::move(key), r.String());
  }
  if (attributes) *attributes = std::move(found);
  return archive;
}

StateArchive ReadOwnStateArchive(const std::string& path, Attributes* attributes, const std::string& kind) {
  return ReadArchiveHere(path, attributes, kind);
}

}  // namespace tribo::dem
