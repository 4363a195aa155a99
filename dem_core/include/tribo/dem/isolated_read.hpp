// Reading files from untrusted sources in a child process. HDF5's parsers
// are not hardened against damaged or crafted files: on some they read
// freed memory, copy overlapping buffers, ask for gigabytes or never return
// (docs/fuzzing.md). ReadInChildProcess runs such a read in a forked child
// that hands back what it read as bytes (ByteWriter), so the fault of a
// damaged file stays in the child and the caller gets one InputError that
// names the file. The caller decodes the bytes (ByteReader) and never
// passes the file itself to the library.
#pragma once

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {

// Runs `read` in a forked child process and returns the bytes it returned.
// A tribo::InputError thrown by `read` is rethrown here with its message;
// a child that dies (a signal, a sanitizer's report), runs out of memory
// (the child's address space is limited to its size at the fork plus
// 4 GiB plus 16 times the file's size) or does not finish within
// `timeout_s` seconds (0: 30 s plus 1 s per 5 MB of the file) throws an
// InputError naming `path` and `kind` (what the file is, for the message).
// Other exceptions of `read` become an InputError with their message.
// With the environment variable TRIBOCAL_ISOLATED_READ=off the read runs in
// this process (for a debugger); it does the same where fork() fails.
std::string ReadInChildProcess(const std::string& path, const std::string& kind,
                               const std::function<std::string()>& read, double timeout_s = 0);

// Appends counts, strings and arrays of numbers to a byte string, each with
// its length first; ByteReader takes them back in the same order.
class ByteWriter {
 public:
  void Count(std::uint64_t n) { Raw(&n, sizeof n); }
  void String(std::string_view s) {
    Count(s.size());
    bytes_.append(s);
  }
  template <typename T>
  void Array(const std::vector<T>& values) {
    static_assert(std::is_arithmetic_v<T>);
    Count(values.size());
    if (!values.empty()) Raw(values.data(), values.size() * sizeof(T));
  }
  void Strings(const std::vector<std::string>& values) {
    Count(values.size());
    for (const auto& s : values) String(s);
  }
  std::string Take() { return std::move(bytes_); }

 private:
  void Raw(const void* data, std::size_t size) { bytes_.append(static_cast<const char*>(data), size); }
  std::string bytes_;
};

// Reads what a ByteWriter wrote. Every length is checked against the bytes
// left, so a child that wrote garbage gives an InputError naming `source`,
// never an out-of-bounds read.
class ByteReader {
 public:
  ByteReader(std::string_view bytes, std::string source) : bytes_(bytes), source_(std::move(source)) {}
  std::uint64_t Count() {
    std::uint64_t n = 0;
    Raw(&n, sizeof n);
    return n;
  }
  std::string String() {
    const std::uint64_t n = Count();
    Need(n);
    std::string s(bytes_.substr(at_, n));
    at_ += n;
    return s;
  }
  template <typename T>
  std::vector<T> Array() {
    static_assert(std::is_arithmetic_v<T>);
    const std::uint64_t n = Count();
    if (n > (bytes_.size() - at_) / sizeof(T)) Fail();
    std::vector<T> values(n);
    if (n) Raw(values.data(), n * sizeof(T));
    return values;
  }
  std::vector<std::string> Strings() {
    const std::uint64_t n = Count();
    if (n > (bytes_.size() - at_) / sizeof(std::uint64_t)) Fail();  // each string takes at least its length
    std::vector<std::string> values;
    values.reserve(n);
    for (std::uint64_t k = 0; k < n; ++k) values.push_back(String());
    return values;
  }
  bool AtEnd() const { return at_ == bytes_.size(); }

 private:
  void Need(std::uint64_t n) const {
    if (n > bytes_.size() - at_) Fail();
  }
  void Raw(void* out, std::size_t size) {
    Need(size);
    std::memcpy(out, bytes_.data() + at_, size);
    at_ += size;
  }
  [[noreturn]] void Fail() const {
    throw InputError(source_ + ": the child process that read the file handed back damaged data");
  }
  std::string_view bytes_;
  std::string source_;
  std::size_t at_ = 0;
};

}  // namespace tribo::dem
