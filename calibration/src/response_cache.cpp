#include "tribo/calibration/response_cache.hpp"

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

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
constexpr const char* kColumns = "experiment_time_s,q_per_m_uC_per_kg_per_eV";

}  // namespace

std::string ResponseCache::PathFor(const std::string& key) const {
  char name[64];
  std::snprintf(name, sizeof name, "response_%016" PRIx64 ".csv", Fnv1a64(key));
  return (fs::path(directory_) / name).string();
}

std::optional<ChargingResponse> ResponseCache::Load(const std::string& key) const {
  if (!enabled()) return std::nullopt;
  std::ifstream in(PathFor(key));
  if (!in) return std::nullopt;
  std::string line;
  bool key_matches = false, columns_seen = false;
  ChargingResponse r;
  while (std::getline(in, line)) {
    if (line.rfind("#", 0) == 0) {
      if (line.rfind(kKeyPrefix, 0) == 0) key_matches = line.substr(std::string(kKeyPrefix).size()) == OneLine(key);
      continue;
    }
    if (!columns_seen) {
      if (line != kColumns) return std::nullopt;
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
  if (!key_matches || r.time_s.empty()) return std::nullopt;
  return r;
}

void ResponseCache::Store(const std::string& key, const ChargingResponse& response) const {
  if (!enabled()) return;
  std::error_code ec;
  fs::create_directories(directory_, ec);
  const std::string path = PathFor(key);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) throw InputError(directory_ + ": cannot write to the response cache (" + tmp + ")");
    out << "# tribocal charging response: q/m per eV of Delta phi against experiment time\n";
    out << kKeyPrefix << OneLine(key) << "\n" << kColumns << "\n";
    char buffer[80];
    for (std::size_t k = 0; k < response.time_s.size(); ++k) {
      std::snprintf(buffer, sizeof buffer, "%.17g,%.17g\n", response.time_s[k], response.q_per_m_uC_per_kg_per_eV[k]);
      out << buffer;
    }
    out.flush();
    if (!out) throw InputError(directory_ + ": cannot write to the response cache (" + tmp + ")");
  }
  fs::rename(tmp, path, ec);
  if (ec) throw InputError(directory_ + ": cannot write to the response cache (" + ec.message() + ")");
}

}  // namespace tribo::calibration
