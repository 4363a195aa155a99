// Helpers shared by the `tribocal simulate` integration tests: a small valid
// config that can be edited key by key (and knows each key's line), a fresh
// temporary folder per test, and a runner for the built tribocal binary.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace tribo::app::testing {

namespace fs = std::filesystem;

// A TOML config as ordered tables of `key = value` lines. Values are TOML
// literals ("0.4", "\"out\"", "true"); a value may also be broken on purpose.
class ConfigText {
 public:
  // 30 spheres in a 5 mm x 15 mm cylinder, 500 settling + 1000 vibration steps.
  static ConfigText Small() {
    ConfigText c;
    c.Set("particles", "count", "30")
        .Set("particles", "radius_m", "0.5e-3")
        .Set("particles", "density_kg_per_m3", "950.0")
        .Set("particles", "young_modulus_Pa", "5.0e7")
        .Set("particles", "poisson_ratio", "0.4")
        .Set("wall", "young_modulus_Pa", "6.3e10")
        .Set("wall", "poisson_ratio", "0.22")
        .Set("contact.particle_particle", "restitution", "0.8")
        .Set("contact.particle_particle", "friction", "0.3")
        .Set("contact.particle_wall", "restitution", "0.8")
        .Set("contact.particle_wall", "friction", "0.3")
        .Set("container", "radius_m", "0.005")
        .Set("container", "height_m", "0.015")
        .Set("vibration", "amplitude_m", "1.5e-3")
        .Set("vibration", "frequency_Hz", "20.0")
        .Set("run", "time_step_s", "2.0e-6")
        .Set("run", "settle_time_s", "0.001")
        .Set("run", "vibration_time_s", "0.002")
        .Set("run", "threads", "1")
        .Set("insertion", "method", "\"random\"")
        .Set("insertion", "z_max_m", "0.008")
        .Set("insertion", "seed", "1")
        .Set("output", "directory", "\"out\"")
        .Set("output", "sample_interval_s", "1.0e-4")
        .Set("output", "snapshot_interval_s", "1.0e-3")
        .Set("output", "plot", "false");
    return c;
  }

  // Small() given by mass (about 100 spheres, 0.05 g) and charging at
  // alpha = 100 with a Delta phi(RH) curve: the bed of the calibration tests
  // (0.01 s of vibration stand for 1 s of experiment time).
  static ConfigText SmallCalibrationBed() {
    ConfigText c = Small();
    c.Remove("particles", "count")
        .Set("particles", "mass_loading_g", "0.05")
        .Set("insertion", "z_max_m", "0.012")
        .Set("run", "settle_time_s", "0.01")
        .Set("charging", "enabled", "true")
        .Set("charging", "acceleration", "100.0")
        .Set("charging", "relative_humidity_percent", "40.0")
        .Set("charging.humidity_curve", "rh_percent", "[0.0, 100.0]")
        .Set("charging.humidity_curve", "work_function_difference_eV", "[0.9, 0.1]")
        .Set("output", "sample_interval_s", "5.0e-4");
    return c;
  }

  // Replaces the value of table.key, or appends the key (and the table).
  ConfigText& Set(const std::string& table, const std::string& key, const std::string& value) {
    auto& entries = TableEntries(table);
    for (auto& [k, v] : entries)
      if (k == key) {
        v = value;
        return *this;
      }
    entries.emplace_back(key, value);
    return *this;
  }

  ConfigText& Remove(const std::string& table, const std::string& key) {
    auto& entries = TableEntries(table);
    std::erase_if(entries, [&](const auto& e) { return e.first == key; });
    return *this;
  }

  std::string Render() const {
    std::ostringstream out;
    out << "# written by the tribocal integration tests\n";
    for (const auto& [name, entries] : tables_) {
      out << "\n[" << name << "]\n";
      for (const auto& [k, v] : entries) out << k << " = " << v << "\n";
    }
    return out.str();
  }

  // 1-based line of `key = ...` in Render(); of the "[table]" header for an empty key.
  int LineOf(const std::string& table, const std::string& key = "") const {
    int line = 1;  // the comment
    for (const auto& [name, entries] : tables_) {
      line += 2;  // blank line, header
      if (name == table && key.empty()) return line;
      for (const auto& [k, v] : entries) {
        ++line;
        if (name == table && k == key) return line;
      }
    }
    ADD_FAILURE() << "no key " << table << "." << key << " in the config";
    return -1;
  }

 private:
  std::vector<std::pair<std::string, std::string>>& TableEntries(const std::string& table) {
    for (auto& [name, entries] : tables_)
      if (name == table) return entries;
    tables_.emplace_back(table, std::vector<std::pair<std::string, std::string>>{});
    return tables_.back().second;
  }

  std::vector<std::pair<std::string, std::vector<std::pair<std::string, std::string>>>> tables_;
};

// A TOML basic string literal (no escapes needed for the paths used here).
inline std::string TomlString(const std::string& s) {
  std::string q = "\"";
  q += s;
  q += '"';
  return q;
}

inline void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  ASSERT_TRUE(out.good()) << "cannot write " << path;
}

inline std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) lines.push_back(line);
  return lines;
}

// A fresh folder under the system temporary folder, removed at the end of
// the test: root/case holds the config (and whatever the test puts next to
// it), root/logs the captured output of the binary.
class TempFolder {
 public:
  TempFolder() {
    static std::atomic<int> counter{0};
    std::string name = "tribocal_it_" + std::to_string(getpid()) + "_" + std::to_string(counter++);
    if (const auto* info = ::testing::UnitTest::GetInstance()->current_test_info()) {
      name += "_";
      for (char ch : std::string(info->name())) name += std::isalnum(static_cast<unsigned char>(ch)) ? ch : '_';
    }
    root_ = fs::temp_directory_path() / name;
    fs::remove_all(root_);
    fs::create_directories(case_dir());
    fs::create_directories(log_dir());
  }
  ~TempFolder() {
    std::error_code ec;
    // Undo any chmod a test made, then remove everything.
    for (auto it = fs::recursive_directory_iterator(root_, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec)) {
      if (it->is_directory(ec)) fs::permissions(it->path(), fs::perms::owner_all, fs::perm_options::add, ec);
    }
    fs::remove_all(root_, ec);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;

  const fs::path& root() const { return root_; }
  fs::path case_dir() const { return root_ / "case"; }
  fs::path log_dir() const { return root_ / "logs"; }
  fs::path config() const { return case_dir() / "config.toml"; }

 private:
  fs::path root_;
};

inline std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char ch : s) {
    if (ch == '\'') q += "'\\''";
    else q += ch;
  }
  q += "'";
  return q;
}

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs `tribocal COMMAND ARGS...` from the log folder (not the config folder,
// so relative paths in the config must resolve against the config's folder).
inline RunResult RunTribocalCommand(const TempFolder& tmp, const std::string& subcommand,
                                    const std::vector<std::string>& args) {
  static std::atomic<int> run{0};
  const int n = run++;
  const fs::path out = tmp.log_dir() / ("stdout_" + std::to_string(n) + ".txt");
  const fs::path err = tmp.log_dir() / ("stderr_" + std::to_string(n) + ".txt");
  std::ostringstream command;
  command << "cd " << ShellQuote(tmp.log_dir().string()) << " && " << ShellQuote(TRIBOCAL_BINARY) << " " << subcommand;
  for (const auto& a : args) command << " " << ShellQuote(a);
  command << " > " << ShellQuote(out.string()) << " 2> " << ShellQuote(err.string()) << " < /dev/null";
  const int status = std::system(command.str().c_str());
  RunResult r;
  r.exit_code = (status != -1 && WIFEXITED(status)) ? WEXITSTATUS(status) : -1;
  r.out = ReadText(out);
  r.err = ReadText(err);
  return r;
}

// `tribocal simulate ARGS...`.
inline RunResult RunTribocal(const TempFolder& tmp, const std::vector<std::string>& args) {
  return RunTribocalCommand(tmp, "simulate", args);
}

// Starts `tribocal COMMAND ARGS...` as a child process, its output to
// stdout_TAG.txt / stderr_TAG.txt in the log folder.
inline pid_t StartTribocal(const TempFolder& tmp, const std::string& subcommand, const std::vector<std::string>& args,
                           const std::string& tag) {
  std::vector<std::string> all = {TRIBOCAL_BINARY, subcommand};
  all.insert(all.end(), args.begin(), args.end());
  const std::string out = (tmp.log_dir() / ("stdout_" + tag + ".txt")).string();
  const std::string err = (tmp.log_dir() / ("stderr_" + tag + ".txt")).string();
  const pid_t pid = fork();
  if (pid == 0) {
    if (!freopen(out.c_str(), "w", stdout) || !freopen(err.c_str(), "w", stderr)) _exit(126);
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// The exit code, or 128 + the signal that ended the process.
inline int Wait(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

inline std::vector<std::string> Entries(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

inline std::string JoinNames(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

}  // namespace tribo::app::testing
