// Timing helpers shared by the benchmark programs.
#pragma once

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <type_traits>
#include <vector>

namespace tribo::bench {

using Clock = std::chrono::steady_clock;

inline double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Median of the samples (the mean of the middle two for an even count; NaN
// for none, e.g. the ratios of a run with --only).
inline double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The value of a command-line option as a number; anything else (trailing
// characters included) ends the program with one message and exit code 2.
template <typename T>
T ParseNumber(const char* program, const std::string& option, const std::string& text) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || text.empty()) {
    std::fprintf(stderr, "%s: %s needs %s; got '%s'\n", program, option.c_str(),
                 std::is_integral_v<T> ? "an integer" : "a number", text.c_str());
    std::exit(2);
  }
  return value;
}

}  // namespace tribo::bench
