// The state of a simulation as named arrays, for checkpoints: a run that is
// stopped resumes from it bit for bit. Every class with state lists its
// members once, in a template VisitState(visitor); StateSaver copies them
// into a StateArchive and StateLoader copies them back, so the two can
// never disagree about what is saved. WriteStateArchive/ReadStateArchive
// move an archive to and from an HDF5 file (one dataset per entry).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tribo/dem/errors.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

struct StateArchive {
  std::map<std::string, std::vector<double>> doubles;
  std::map<std::string, std::vector<std::int64_t>> integers;
  std::map<std::string, std::vector<std::uint32_t>> indices;
  std::map<std::string, std::vector<std::uint8_t>> bytes;
  // The file the archive was read from (for messages; empty when made in memory).
  std::string source;
};

// Writes `archive` to `path` (created or overwritten; written to path +
// ".tmp" and renamed, so a crash never leaves a torn file). `attributes` go
// on the root group as strings. Throws InputError naming the file and
// `kind` (what the file is, for the message) when it cannot write.
void WriteStateArchive(const std::string& path, const StateArchive& archive,
                       const std::vector<std::pair<std::string, std::string>>& attributes,
                       const std::string& kind = "checkpoint");
// Reads an archive written by WriteStateArchive, and its string attributes.
// Throws InputError naming the file and `kind` when it cannot be read. The
// file is read by HDF5 in a child process (ReadInChildProcess,
// isolated_read.hpp), so a damaged checkpoint cannot crash or hang the caller.
StateArchive ReadStateArchive(const std::string& path,
                              std::vector<std::pair<std::string, std::string>>* attributes = nullptr,
                              const std::string& kind = "checkpoint");
// The same read in this process, for the files a run wrote itself moments
// before (its frames), where a child process per file would only cost time.
StateArchive ReadOwnStateArchive(const std::string& path,
                                 std::vector<std::pair<std::string, std::string>>* attributes = nullptr,
                                 const std::string& kind = "frame");

namespace detail {
template <int Rows, int Cols>
void Flatten(const std::vector<Eigen::Matrix<double, Rows, Cols>>& values, std::vector<double>& out) {
  out.resize(values.size() * Rows * Cols);
  for (std::size_t i = 0; i < values.size(); ++i)
    for (int k = 0; k < Rows * Cols; ++k) out[i * Rows * Cols + k] = values[i](k);
}
}  // namespace detail

// Copies visited members into an archive under prefix + name.
class StateSaver {
 public:
  StateSaver(StateArchive& archive, std::string prefix) : archive_(archive), prefix_(std::move(prefix)) {}
  static constexpr bool kLoading = false;
  StateSaver Nested(const std::string& name) const { return StateSaver(archive_, prefix_ + name + "/"); }

  void operator()(const std::string& name, const std::vector<double>& v) { archive_.doubles[prefix_ + name] = v; }
  void operator()(const std::string& name, const std::vector<std::uint32_t>& v) {
    archive_.indices[prefix_ + name] = v;
  }
  void operator()(const std::string& name, const std::vector<std::uint8_t>& v) { archive_.bytes[prefix_ + name] = v; }
  void operator()(const std::string& name, const std::vector<std::int64_t>& v) {
    archive_.integers[prefix_ + name] = v;
  }
  template <int Rows, int Cols>
  void operator()(const std::string& name, const std::vector<Eigen::Matrix<double, Rows, Cols>>& v) {
    detail::Flatten(v, archive_.doubles[prefix_ + name]);
  }
  void operator()(const std::string& name, const double& x) { archive_.doubles[prefix_ + name] = {x}; }
  void operator()(const std::string& name, const Vec3& x) {
    archive_.doubles[prefix_ + name] = {x.x(), x.y(), x.z()};
  }
  void operator()(const std::string& name, const std::int64_t& x) { archive_.integers[prefix_ + name] = {x}; }
  void operator()(const std::string& name, const int& x) { archive_.integers[prefix_ + name] = {x}; }
  void operator()(const std::string& name, const std::uint32_t& x) { archive_.integers[prefix_ + name] = {x}; }
  void operator()(const std::string& name, const bool& x) { archive_.integers[prefix_ + name] = {x ? 1 : 0}; }
  template <std::size_t N>
  void operator()(const std::string& name, const std::array<std::int64_t, N>& x) {
    archive_.integers[prefix_ + name].assign(x.begin(), x.end());
  }
  template <typename T>
  void Sized(const std::string& name, const std::vector<T>& values) {
    (*this)(name, values);
  }

 private:
  StateArchive& archive_;
  std::string prefix_;
};

// Copies an archive's entries back into the visited members. A missing
// entry or one of the wrong length is an InputError naming the entry.
class StateLoader {
 public:
  StateLoader(const StateArchive& archive, std::string prefix) : archive_(archive), prefix_(std::move(prefix)) {}
  static constexpr bool kLoading = true;
  StateLoader Nested(const std::string& name) const { return StateLoader(archive_, prefix_ + name + "/"); }

  void operator()(const std::string& name, std::vector<double>& v) { v = Find(archive_.doubles, name); }
  void operator()(const std::string& name, std::vector<std::uint32_t>& v) { v = Find(archive_.indices, name); }
  void operator()(const std::string& name, std::vector<std::uint8_t>& v) { v = Find(archive_.bytes, name); }
  void operator()(const std::string& name, std::vector<std::int64_t>& v) { v = Find(archive_.integers, name); }
  template <int Rows, int Cols>
  void operator()(const std::string& name, std::vector<Eigen::Matrix<double, Rows, Cols>>& v) {
    const std::vector<double>& flat = Find(archive_.doubles, name);
    if (flat.size() % (Rows * Cols) != 0) Wrong(name, flat.size(), "a multiple of " + std::to_string(Rows * Cols));
    v.resize(flat.size() / (Rows * Cols));
    for (std::size_t i = 0; i < v.size(); ++i)
      for (int k = 0; k < Rows * Cols; ++k) v[i](k) = flat[i * Rows * Cols + k];
  }
  void operator()(const std::string& name, double& x) { x = Scalar(archive_.doubles, name, 1)[0]; }
  void operator()(const std::string& name, Vec3& x) {
    const auto& v = Scalar(archive_.doubles, name, 3);
    x = Vec3(v[0], v[1], v[2]);
  }
  void operator()(const std::string& name, std::int64_t& x) { x = Scalar(archive_.integers, name, 1)[0]; }
  void operator()(const std::string& name, int& x) { x = static_cast<int>(Scalar(archive_.integers, name, 1)[0]); }
  void operator()(const std::string& name, std::uint32_t& x) {
    x = static_cast<std::uint32_t>(Scalar(archive_.integers, name, 1)[0]);
  }
  void operator()(const std::string& name, bool& x) { x = Scalar(archive_.integers, name, 1)[0] != 0; }
  template <std::size_t N>
  void operator()(const std::string& name, std::array<std::int64_t, N>& x) {
    const auto& v = Scalar(archive_.integers, name, N);
    for (std::size_t k = 0; k < N; ++k) x[k] = v[k];
  }

  // Throws InputError when `value` is not `expected` (a size or setting the
  // simulation fixes), naming the entry.
  void Expect(const std::string& name, std::size_t value, std::size_t expected) const {
    if (value != expected)
      throw InputError(Where() + "entry '" + prefix_ + name + "' is " + std::to_string(value) +
                       " where this simulation has " + std::to_string(expected) +
                       " (a checkpoint of another run?)");
  }
  // An array whose length the simulation fixes: loaded, it must keep the
  // length it had.
  template <typename T>
  void Sized(const std::string& name, std::vector<T>& values) {
    const std::size_t before = values.size();
    (*this)(name, values);
    Expect(name, values.size(), before);
  }
  // A list of rows as begin offsets into a payload: `begin` has rows + 1
  // entries (or none, with no payload), starts at 0, never decreases and ends
  // at payload_size.
  void ExpectRows(const std::string& name, const std::vector<std::uint32_t>& begin, std::size_t payload_size) const {
    if (begin.empty() && payload_size == 0) return;
    bool ok = !begin.empty() && begin.front() == 0 && begin.back() == payload_size;
    for (std::size_t k = 1; ok && k < begin.size(); ++k) ok = begin[k - 1] <= begin[k];
    if (!ok)
      throw InputError(Where() + "entry '" + prefix_ + name + "' is not a list of row offsets into " +
                       std::to_string(payload_size) + " entries (a damaged checkpoint?)");
  }
  // Every entry of `indices` is below `bound`.
  void ExpectIndices(const std::string& name, const std::vector<std::uint32_t>& indices, std::size_t bound) const {
    for (const std::uint32_t i : indices)
      if (i >= bound)
        throw InputError(Where() + "entry '" + prefix_ + name + "' holds index " + std::to_string(i) +
                         ", not below " + std::to_string(bound) + " (a damaged checkpoint?)");
  }
  [[noreturn]] void Fail(const std::string& name, const std::string& why) const {
    throw InputError(Where() + "entry '" + prefix_ + name + "': " + why);
  }

 private:
  template <typename T>
  const std::vector<T>& Find(const std::map<std::string, std::vector<T>>& entries, const std::string& name) const {
    const auto it = entries.find(prefix_ + name);
    if (it == entries.end())
      throw InputError(Where() + "entry '" + prefix_ + name + "' is missing (not a checkpoint of this simulation?)");
    return it->second;
  }
  template <typename T>
  const std::vector<T>& Scalar(const std::map<std::string, std::vector<T>>& entries, const std::string& name,
                               std::size_t count) const {
    const std::vector<T>& v = Find(entries, name);
    if (v.size() != count) Wrong(name, v.size(), std::to_string(count));
    return v;
  }
  [[noreturn]] void Wrong(const std::string& name, std::size_t got, const std::string& expected) const {
    throw InputError(Where() + "entry '" + prefix_ + name + "' holds " + std::to_string(got) + " values, expected " +
                     expected + " (not a checkpoint of this simulation?)");
  }
  std::string Where() const { return archive_.source.empty() ? "checkpoint: " : archive_.source + ": "; }

  const StateArchive& archive_;
  std::string prefix_;
};

}  // namespace tribo::dem
