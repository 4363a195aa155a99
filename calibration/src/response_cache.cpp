// Simulated charging responses kept on disk, keyed by what made them
// (response_cache.hpp).
#include "tribo/calibration/response_cache.hpp"

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace fs = std::filesystem;
namespace {

std::uint64_t Fnv1a64(const std::string& text) {
  std::uint64_t h = 14695981039346656037ull;
  for (const unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

// The key on one line: newlines and backslashes escaped.
std::string OneLine(const std::string& key) {
  std::string out;
  for (const char c : key) {
    if (c == '\\') out += "\\\\";
    else if (c == '\n') out += "\\n";
    else if (c == '\r') out += "\\r";
    else out += c;
  }
  return out;
}

constexpr const char* kKeyPrefix = "# key: ";
constexpr const char* kDataPrefix = "# data_fnv1a: ";

std::string Hex(std::uint64_t h) {
  char text[20];
  std::snprintf(text, sizeof text, "%016" PRIx64, h);
  return text;
}

}  // namespace

std::string ResponseCache::PathFor(const std::string& key) const {
  return (fs::path(directory_) / ("response_" + Hex(Fnv1a64(key)) + ".csv")).string();
}

std::optional<ChargingResponse> ResponseCache::Load(const std::string& key) const {
  if (!enabled()) return std::nullopt;
  std::ifstream in(PathFor(key));
  if (!in) return std::nullopt;
  std::string line, data, data_hash;
  bool key_matches = false, columns_seen = false;
  ChargingResponse r;
  while (std::getline(in, line)) {
    if (line.rfind("#", 0) == 0) {
      if (line.rfind(kKeyPrefix, 0) == 0) key_matches = line.substr(std::string(kKeyPrefix).size()) == OneLine(key);
      if (line.rfind(kDataPrefix, 0) == 0) data_hash = line.substr(std::string(kDataPrefix).size());
      continue;
    }
    if (columns_seen) data += line + "\n";
    if (!columns_seen) {
      if (line != columns_) return std::nullopt;
      columns_seen = true;
      continue;
    }
    std::istringstream fields(line);
    double t = 0.0, q = 0.0;
    char comma = 0;
    if (!(fields >> t >> comma >> q) || comma != ',') return std::nullopt;
    if (!r.time_s.empty() && !(t > r.time_s.back())) return std::nullopt;
    r.time_s.push_back(t);
    r.q_per_m_uC_per_kg_per_eV.push_back(q);
  }
  // The data must be the data stored: an edited or truncated file is a miss.
  if (!key_matches || r.time_s.empty() || data_hash != Hex(Fnv1a64(data))) return std::nullopt;
  return r;
}

void ResponseCache::Store(const std::string& key, const ChargingResponse& response) const {
  if (!enabled()) return;
  std::error_code ec;
  fs::create_directories(directory_, ec);
  const std::string path = PathFor(key);
  // Processes sharing a cache folder write their own temporary files.
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp);
    if (!out) throw InputError(directory_ + ": cannot write to the response cache (" + tmp + ")");
    std::string data;
    char buffer[80];
    for (std::size_t k = 0; k < response.time_s.size(); ++k) {
      std::snprintf(buffer, sizeof buffer, "%.17g,%.17g\n", response.time_s[k], response.q_per_m_uC_per_kg_per_eV[k]);
      data += buffer;
    }
    out << "# tribocal charging response: q/m per eV of Delta phi against experiment time\n";
    out << kKeyPrefix << OneLine(key) << "\n" << kDataPrefix << Hex(Fnv1a64(data)) << "\n" << columns_ << "\n" << data;
    out.flush();
    if (!out) throw InputError(directory_ + ": cannot write to the response cache (" + tmp + ")");
  }
  fs::rename(tmp, path, ec);
  if (ec) throw InputError(directory_ + ": cannot write to the response cache (" + ec.message() + ")");
}

}  // namespace tribo::calibration
