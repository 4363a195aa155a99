// `tribocal simulate CONFIG.toml` as a user runs it: a tiny bed runs to the
// end and writes every result file; the same config gives the same time
// series; every bad input is exit code 2, one message on stderr, and no
// result files.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "../dem_core/hdf5_test_support.hpp"
#include "simulate_test_support.hpp"

namespace tribo::app::testing {
namespace {

const std::vector<std::string> kResultFiles = {"snapshots.h5", "snapshots.xmf", "summary.json", "timeseries.csv",
                                               "timeseries.h5"};

bool GnuplotInstalled() { return std::system("command -v gnuplot > /dev/null 2>&1") == 0; }

void ExpectNoStagingFolder(const fs::path& dir) {
  for (const auto& name : Entries(dir)) EXPECT_NE(name.rfind(".staging-", 0), 0u) << "left behind: " << dir / name;
}

bool StartsWith(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

std::vector<std::string> Split(const std::string& line, char sep) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, sep)) fields.push_back(field);
  return fields;
}

// Runs a config that must succeed; returns the output folder.
fs::path RunOk(const TempFolder& tmp, const ConfigText& config, std::vector<std::string> extra = {"--no-plot"}) {
  WriteText(tmp.config(), config.Render());
  std::vector<std::string> args = {"-q"};
  args.insert(args.end(), extra.begin(), extra.end());
  args.push_back(tmp.config().string());
  const RunResult r = RunTribocal(tmp, args);
  EXPECT_EQ(r.exit_code, 0) << "stderr: " << r.err << "\nstdout: " << r.out;
  return tmp.case_dir() / "out";
}

TEST(SimulateCommand, SmallBedWritesEveryResultFile) {
  TempFolder tmp;
  WriteText(tmp.config(), ConfigText::Small().Render());
  const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_NE(r.out.find("simulate: 30 particles, 500 + 1000 steps"), std::string::npos) << r.out;

  // Relative to the config's folder (the binary ran from the log folder).
  const fs::path out = tmp.case_dir() / "out";
  ASSERT_TRUE(fs::is_directory(out));
  EXPECT_EQ(JoinNames(Entries(out)), JoinNames(kResultFiles));
  EXPECT_FALSE(fs::exists(out / "charge.h5")) << "a mechanics-only run writes no charge maps";
  for (const auto& name : kResultFiles) EXPECT_GT(fs::file_size(out / name), 0u) << name;
  EXPECT_TRUE(Entries(tmp.log_dir()).size() == 2u) << "results written to the working directory? "
                                                   << JoinNames(Entries(tmp.log_dir()));
  EXPECT_EQ(JoinNames(Entries(tmp.case_dir())), "config.toml, out");

  for (const char* h5 : {"timeseries.h5", "snapshots.h5"})
    EXPECT_EQ(ReadText(out / h5).substr(0, 8), std::string("\x89HDF\r\n\x1a\n", 8)) << h5;
  const std::string xmf = ReadText(out / "snapshots.xmf");
  EXPECT_NE(xmf.find("<Xdmf"), std::string::npos);
  EXPECT_NE(xmf.find("snapshots.h5:/snapshots/000000/position_m"), std::string::npos);
  // Snapshots at t = 0, 1, 2, 3 ms (every 500 steps).
  EXPECT_NE(xmf.find("snapshots.h5:/snapshots/000003/position_m"), std::string::npos);
  EXPECT_EQ(xmf.find("snapshots.h5:/snapshots/000004/"), std::string::npos);
}

TEST(SimulateCommand, TimeSeriesCsvHasUnitCarryingColumns) {
  TempFolder tmp;
  const fs::path out = RunOk(tmp, ConfigText::Small());
  const auto lines = Lines(ReadText(out / "timeseries.csv"));
  ASSERT_GE(lines.size(), 2u);
  const auto header = Split(lines[0], ',');
  for (const char* column :
       {"time_s", "vibration_time_s", "centre_of_mass_height_m", "translational_kinetic_energy_J",
        "rotational_kinetic_energy_J", "particle_contacts", "particle_impacts_total", "max_impact_speed_m_per_s",
        "base_contacts", "lid_contacts", "side_contacts"})
    EXPECT_NE(std::find(header.begin(), header.end(), column), header.end()) << column << " not in " << lines[0];
  EXPECT_EQ(header[0], "time_s");

  // One sample at t = 0, then every 50 steps (1e-4 s) to 3 ms.
  EXPECT_EQ(lines.size(), 1u + 31u);
  double previous_t = -1.0;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const auto fields = Split(lines[i], ',');
    ASSERT_EQ(fields.size(), header.size()) << lines[i];
    for (const auto& f : fields) EXPECT_TRUE(std::isfinite(std::stod(f))) << lines[i];
    const double t = std::stod(fields[0]);
    EXPECT_GT(t, previous_t);
    previous_t = t;
    const double z = std::stod(fields[2]);
    EXPECT_GT(z, 0.0);
    EXPECT_LT(z, 0.015);
  }
  EXPECT_DOUBLE_EQ(std::stod(Split(lines[1], ',')[0]), 0.0);
  EXPECT_NEAR(previous_t, 0.003, 1e-9);
}

TEST(SimulateCommand, SummaryJsonParses) {
  TempFolder tmp;
  const fs::path out = RunOk(tmp, ConfigText::Small());
  const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
  ASSERT_TRUE(summary.is_object());
  EXPECT_EQ(summary.at("num_particles").get<long>(), 30);
  EXPECT_EQ(summary.at("threads").get<int>(), 1);
  EXPECT_EQ(summary.at("settle_steps").get<long>(), 500);
  EXPECT_EQ(summary.at("vibration_steps").get<long>(), 1000);
  EXPECT_DOUBLE_EQ(summary.at("time_step_s").get<double>(), 2.0e-6);
  // Gamma = A (2 pi f)^2 / g = 1.5e-3 (40 pi)^2 / 9.80665
  EXPECT_NEAR(summary.at("vibration_intensity_Gamma").get<double>(), 2.4155, 1e-3);
  EXPECT_EQ(summary.at("config").get<std::string>(), tmp.config().string());
  EXPECT_NEAR(summary.at("final").at("time_s").get<double>(), 0.003, 1e-9);
  EXPECT_TRUE(summary.at("final").contains("centre_of_mass_height_m"));
}

TEST(SimulateCommand, PlotIsWrittenWhenAskedFor) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("output", "plot", "true");
  WriteText(tmp.config(), config.Render());
  const RunResult r = RunTribocal(tmp, {"-q", tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const fs::path out = tmp.case_dir() / "out";
  for (const auto& name : kResultFiles) EXPECT_TRUE(fs::exists(out / name)) << name;
  EXPECT_FALSE(fs::exists(out / "bed.gnuplot")) << "the gnuplot script is a temporary";
  ExpectNoStagingFolder(out);
  if (GnuplotInstalled()) {
    EXPECT_EQ(r.err, "");
    ASSERT_TRUE(fs::exists(out / "bed.png"));
    EXPECT_EQ(ReadText(out / "bed.png").substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  } else {
    EXPECT_FALSE(fs::exists(out / "bed.png"));
    EXPECT_NE(r.err.find("gnuplot failed or is missing"), std::string::npos) << r.err;
  }
}

TEST(SimulateCommand, NoPlotFlagAndPlotFalseSkipThePlot) {
  {
    TempFolder tmp;
    auto config = ConfigText::Small();
    config.Set("output", "plot", "true");
    const fs::path out = RunOk(tmp, config, {"--no-plot"});
    EXPECT_FALSE(fs::exists(out / "bed.png"));
  }
  {
    TempFolder tmp;
    auto config = ConfigText::Small();
    config.Set("output", "plot", "false");
    const fs::path out = RunOk(tmp, config, {});
    EXPECT_FALSE(fs::exists(out / "bed.png"));
    EXPECT_EQ(JoinNames(Entries(out)), JoinNames(kResultFiles));
  }
}

TEST(SimulateCommand, OutputOptionOverridesTheConfigFolder) {
  TempFolder tmp;
  WriteText(tmp.config(), ConfigText::Small().Render());
  const fs::path other = tmp.root() / "other" / "nested";
  const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", "-o", other.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(JoinNames(Entries(other)), JoinNames(kResultFiles));
  EXPECT_FALSE(fs::exists(tmp.case_dir() / "out"));
}

TEST(SimulateCommand, SecondRunReplacesTheResults) {
  TempFolder tmp;
  const fs::path out = RunOk(tmp, ConfigText::Small());
  const std::string first = ReadText(out / "timeseries.csv");
  auto longer = ConfigText::Small();
  longer.Set("run", "vibration_time_s", "0.003");
  RunOk(tmp, longer);
  EXPECT_EQ(JoinNames(Entries(out)), JoinNames(kResultFiles));
  const std::string second = ReadText(out / "timeseries.csv");
  EXPECT_NE(first, second);
  EXPECT_EQ(Lines(second).size(), 1u + 41u);
}

TEST(SimulateCommand, ParticleFileRelativeToTheConfig) {
  TempFolder tmp;
  WriteText(tmp.case_dir() / "packing.txt",
            "# id x y z [radius]\n"
            "1 0.0 0.0 0.002\n"
            "2 0.0015 0.0 0.002 0.4e-3  # own radius\n"
            "3 -0.0015 0.0 0.002\n");
  auto config = ConfigText::Small();
  config.Set("insertion", "method", "\"file\"").Set("insertion", "file", "\"packing.txt\"");
  const fs::path out = RunOk(tmp, config);
  const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
  EXPECT_EQ(summary.at("num_particles").get<long>(), 3);
}

// The same config and thread count give a byte-identical time series. This
// bed is denser and runs longer than Small() so that spheres collide.
class Determinism : public ::testing::TestWithParam<int> {};

TEST_P(Determinism, SameConfigSameTimeSeries) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "count", "50")
      .Set("container", "radius_m", "0.004")
      .Set("insertion", "z_max_m", "0.003")
      .Set("insertion", "wall_clearance_m", "0.0")
      .Set("insertion", "min_gap_m", "0.0")
      .Set("run", "settle_time_s", "0.008")
      .Set("run", "vibration_time_s", "0.004")
      .Set("run", "threads", std::to_string(GetParam()))
      .Set("output", "snapshot_interval_s", "0.0");
  WriteText(tmp.config(), config.Render());
  std::vector<std::string> csv;
  for (int run = 0; run < 2; ++run) {
    const fs::path out = tmp.root() / ("run" + std::to_string(run));
    const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", "-o", out.string(), tmp.config().string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    csv.push_back(ReadText(out / "timeseries.csv"));
    const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
    EXPECT_EQ(summary.at("threads").get<int>(), GetParam());
    // Otherwise the test would compare free fall only.
    EXPECT_GT(summary.at("final").at("particle_impacts_total").get<long>(), 0);
    EXPECT_GT(summary.at("final").at("wall_impacts_total").get<long>(), 0);
  }
  ASSERT_FALSE(csv[0].empty());
  EXPECT_TRUE(csv[0] == csv[1]) << "timeseries.csv differs between two runs with " << GetParam() << " thread(s)";
}

INSTANTIATE_TEST_SUITE_P(Threads, Determinism, ::testing::Values(1, 2),
                         [](const auto& info) { return std::to_string(info.param) + "thread"; });

// ---------------------------------------------------------------------------
// Charging runs: Delta phi from the RH curve, the bed by mass, charge.h5.

// 50 spheres given by mass, packed low in a narrow cylinder so that they hit
// the walls within the 2000 vibration steps; Delta phi from RH = 40 % (0.7 eV).
ConfigText ChargingBed() {
  auto config = ConfigText::Small();
  config.Remove("particles", "count")
      .Set("particles", "mass_loading_g", "0.0249")  // 50.06 spheres of 4.974e-4 g
      .Set("container", "radius_m", "0.004")
      .Set("insertion", "z_max_m", "0.003")
      .Set("insertion", "wall_clearance_m", "0.0")
      .Set("insertion", "min_gap_m", "0.0")
      .Set("run", "settle_time_s", "0.002")
      .Set("run", "vibration_time_s", "0.004")
      .Set("output", "snapshot_interval_s", "0.002")
      .Set("charging", "enabled", "true")
      .Set("charging", "acceleration", "100.0")
      .Set("charging", "relative_humidity_percent", "40.0")
      .Set("charging.humidity_curve", "rh_percent", "[20.0, 50.0, 80.0]")
      .Set("charging.humidity_curve", "work_function_difference_eV", "[0.9, 0.6, 0.2]");
  return config;
}

TEST(SimulateCommand, ChargingRunWritesChargeMapsWithUnits) {
  using test_support::ReadDataset;
  using test_support::UnitsOf;
  TempFolder tmp;
  const fs::path out = RunOk(tmp, ChargingBed());
  std::vector<std::string> expected = kResultFiles;
  expected.push_back("charge.h5");
  std::sort(expected.begin(), expected.end());
  EXPECT_EQ(JoinNames(Entries(out)), JoinNames(expected));

  const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
  const long n = summary.at("num_particles").get<long>();
  EXPECT_EQ(n, 50);
  // Delta phi = 0.9 + (40 - 20) / 30 x (0.6 - 0.9) = 0.7 eV.
  const auto& charging = summary.at("charging");
  EXPECT_EQ(charging.at("relative_humidity_percent").get<double>(), 40.0);
  EXPECT_NEAR(charging.at("work_function_difference_eV").get<double>(), 0.7, 1e-12);
  EXPECT_EQ(charging.at("work_function_difference_source").get<std::string>(), "charging.humidity_curve");
  EXPECT_EQ(charging.at("charge_histogram_bins").get<int>(), 64);
  EXPECT_NEAR(charging.at("charge_histogram_limit_C").get<double>(),
              -2.0 * charging.at("saturation_charge_C").get<double>(), 1e-25);
  // Mass: 50 spheres of rho 4/3 pi r^3 (nominal and loaded agree for one radius).
  const auto& particles = summary.at("particles");
  const double sphere_g = 1e3 * 950.0 * 4.0 / 3.0 * 3.141592653589793 * 1.25e-10;
  EXPECT_EQ(particles.at("count").get<long>(), 50);
  EXPECT_EQ(particles.at("mass_loading_g").get<double>(), 0.0249);
  EXPECT_NEAR(particles.at("nominal_mass_g").get<double>(), 50 * sphere_g, 1e-12 * sphere_g);
  EXPECT_NEAR(particles.at("loaded_mass_g").get<double>(), 50 * sphere_g, 1e-12 * sphere_g);

  H5::H5File file((out / "charge.h5").string(), H5F_ACC_RDONLY);
  // Frames: the snapshots at t = 0, 2, 4, 6 ms.
  const auto time = ReadDataset<double>(file, "/time_s");
  ASSERT_EQ(time.values.size(), 4u);
  EXPECT_NEAR(time.values.back(), 0.006, 1e-12);
  EXPECT_EQ(charging.at("charge_map_frames").get<int>(), 4);
  const auto counts = ReadDataset<std::int64_t>(file, "/charge_histogram/counts");
  const auto under = ReadDataset<std::int64_t>(file, "/charge_histogram/underflow");
  const auto over = ReadDataset<std::int64_t>(file, "/charge_histogram/overflow");
  ASSERT_EQ(counts.dims, (std::vector<hsize_t>{4, 64}));
  for (std::size_t f = 0; f < 4; ++f) {
    std::int64_t total = under.values[f] + over.values[f];
    for (std::size_t b = 0; b < 64; ++b) total += counts.values[f * 64 + b];
    EXPECT_EQ(total, n) << "frame " << f;
  }
  // The wall map's last total is the time series' final wall charge, and not zero.
  const auto patch_charge = ReadDataset<double>(file, "/wall_charge/patch_charge_C");
  const auto total = ReadDataset<double>(file, "/wall_charge/total_charge_C");
  const std::size_t patches = patch_charge.dims.at(1);
  double sum = 0.0;
  for (std::size_t k = 0; k < patches; ++k) sum += patch_charge.values[3 * patches + k];
  const double final_wall_C = summary.at("final").at("wall_charge_C").get<double>();
  std::printf("[measured] charging bed: wall charge %.4e C, particle charge %.4e C, q/m %.4g uC/kg\n", final_wall_C,
              summary.at("final").at("particle_charge_C").get<double>(),
              summary.at("final").at("q_per_m_uC_per_kg").get<double>());
  EXPECT_NE(final_wall_C, 0.0) << "no charge moved: the test bed does not touch the walls";
  EXPECT_EQ(total.values.back(), final_wall_C);
  EXPECT_EQ(sum, final_wall_C);
  EXPECT_EQ(ReadDataset<double>(file, "/wall_charge/patch_area_m2").values.size(), patches);

  for (const char* d : test_support::kChargeFileDatasets)
    EXPECT_NE(UnitsOf(file, d), "") << d << " has no units attribute";
  EXPECT_EQ(test_support::StringAttribute(file.openDataSet("/wall_charge/patch_wall"), "wall_names"),
            "0=base, 1=lid, 2=side");
  // The run's inputs and what they became are root attributes.
  const H5::Group root = file.openGroup("/");
  EXPECT_EQ(test_support::StringAttribute(root, "config.charging.relative_humidity_percent"), "40.0");
  EXPECT_NEAR(std::stod(test_support::StringAttribute(root, "tribocal.work_function_difference_eV")), 0.7, 1e-12);
  EXPECT_EQ(test_support::StringAttribute(root, "tribocal.particle_count"), "50");
  H5::H5File timeseries((out / "timeseries.h5").string(), H5F_ACC_RDONLY);
  EXPECT_EQ(test_support::StringAttribute(timeseries.openGroup("/"), "tribocal.relative_humidity_percent"), "40");
}

// Without snapshots the charge maps hold one frame: the end of the run.
TEST(SimulateCommand, ChargingRunWithoutSnapshotsWritesTheEndFrame) {
  TempFolder tmp;
  auto config = ChargingBed();
  config.Set("output", "snapshot_interval_s", "0.0")
      .Set("run", "vibration_time_s", "0.001")
      .Set("output", "charge_histogram_bins", "16")
      .Set("output", "charge_histogram_limit_C", "1e-11");
  const fs::path out = RunOk(tmp, config);
  H5::H5File file((out / "charge.h5").string(), H5F_ACC_RDONLY);
  const auto time = test_support::ReadDataset<double>(file, "/time_s");
  ASSERT_EQ(time.values.size(), 1u);
  EXPECT_NEAR(time.values[0], 0.003, 1e-12);
  const auto edges = test_support::ReadDataset<double>(file, "/charge_histogram/bin_edges_C");
  ASSERT_EQ(edges.values.size(), 17u);
  EXPECT_EQ(edges.values.front(), -1e-11);
  EXPECT_EQ(edges.values.back(), 1e-11);
}

// A mechanics-only run into the folder of a charging run removes the old
// charge maps, which would not belong to the new time series.
TEST(SimulateCommand, MechanicsRunRemovesAnEarlierRunsChargeMaps) {
  TempFolder tmp;
  auto charging = ChargingBed();
  charging.Set("run", "vibration_time_s", "0.0").Set("run", "settle_time_s", "0.0002");
  const fs::path out = RunOk(tmp, charging);
  ASSERT_TRUE(fs::exists(out / "charge.h5"));
  RunOk(tmp, ConfigText::Small());
  EXPECT_EQ(JoinNames(Entries(out)), JoinNames(kResultFiles));
}

// ---------------------------------------------------------------------------
// Bad inputs: exit code 2, exactly one line on stderr, no result files.

struct BadInput {
  std::string name;
  // Edits the config; may put files next to it. Returns false to skip.
  std::function<bool(ConfigText&, const TempFolder&)> mutate;
  std::vector<std::string> expected;  // substrings of the message
  // The key whose line the message must give ("table", "key"); empty: none.
  std::pair<std::string, std::string> line_of;
  // Whether the message names the config file (false for command-line
  // options, which are not in the file).
  bool names_config_file = true;
  std::vector<std::string> extra_args = {};  // before the config path
};

ConfigText& Output(ConfigText& c, const std::string& dir) { return c.Set("output", "directory", TomlString(dir)); }

std::vector<BadInput> BadInputs() {
  return {
      {"UnknownKey", [](ConfigText& c, const TempFolder&) { c.Set("particles", "colour", "1"); return true; },
       {"tribocal: config error: ", "unknown key 'colour' in [particles]",
        "allowed: count, density_kg_per_m3, mass_loading_g, poisson_ratio, radius_m, radius_max_m, radius_min_m, "
        "young_modulus_Pa"},
       {"particles", "colour"}},
      {"UnknownTable", [](ConfigText& c, const TempFolder&) { c.Set("foo", "x", "1"); return true; },
       {"unknown table [foo]; allowed: charging, contact.capillary, contact.particle_particle"}, {"foo", ""}},
      {"MissingCount", [](ConfigText& c, const TempFolder&) { c.Remove("particles", "count"); return true; },
       {"missing key particles.count", "integer >= 1"}, {}},
      {"PoissonRatioOutOfRange",
       [](ConfigText& c, const TempFolder&) { c.Set("particles", "poisson_ratio", "0.7"); return true; },
       {"particles.poisson_ratio must be in [0, 0.5); got 0.7"}, {"particles", "poisson_ratio"}},
      {"StringForANumber",
       [](ConfigText& c, const TempFolder&) { c.Set("particles", "density_kg_per_m3", "\"heavy\""); return true; },
       {"particles.density_kg_per_m3 must be a number; got 'heavy'"}, {"particles", "density_kg_per_m3"}},
      {"InvalidToml",
       [](ConfigText& c, const TempFolder&) { c.Set("contact.particle_particle", "friction", "= 0.3"); return true; },
       {"not valid TOML"}, {"contact.particle_particle", "friction"}},
      {"NegativeSettleTime", [](ConfigText& c, const TempFolder&) { c.Set("run", "settle_time_s", "-0.001"); return true; },
       {"run.settle_time_s must be finite, >= 0 and at most 1e12 time steps; got -0.001"}, {"run", "settle_time_s"}},
      {"TimeStepAboveHertzLimit",
       [](ConfigText& c, const TempFolder&) { c.Set("run", "time_step_s", "1.0e-4"); return true; },
       {"tribocal: config error: ", "run.time_step_s must be at most 0.1 of the Hertz contact time", "got 0.0001"},
       {"run", "time_step_s"}},
      {"InsertionImpossible",
       [](ConfigText& c, const TempFolder&) {
         // max_attempts keeps the failure fast (the default 5e7 takes seconds).
         c.Set("particles", "count", "5000").Set("insertion", "max_attempts", "100000");
         return true;
       },
       {"particles.count = 5000 spheres do not fit", "insertion.z_max_m = 0.008 m",
        "raise insertion.z_max_m or lower particles.count"},
       {"particles", "count"}},
      {"OutputUnderARegularFile",
       [](ConfigText& c, const TempFolder& t) {
         WriteText(t.case_dir() / "blocker", "not a folder\n");
         Output(c, "blocker/out");
         return true;
       },
       {"tribocal: input error: ", "output.directory", "blocker/out", "not writable"}, {"output", "directory"}},
      {"OutputIsARegularFile",
       [](ConfigText& c, const TempFolder& t) {
         WriteText(t.case_dir() / "blocker", "not a folder\n");
         Output(c, "blocker");
         return true;
       },
       {"output.directory", "blocker", "not writable"}, {"output", "directory"}},
      {"OutputInProc", [](ConfigText& c, const TempFolder&) { Output(c, "/proc/x"); return true; },
       {"output.directory '/proc/x' is not writable"}, {"output", "directory"}},
      {"OutputReadOnly",
       [](ConfigText& c, const TempFolder& t) {
         const fs::path ro = t.case_dir() / "readonly";
         fs::create_directory(ro);
         fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
         if (access(ro.c_str(), W_OK) == 0) return false;  // root ignores the mode
         Output(c, "readonly/out");
         return true;
       },
       {"output.directory", "readonly/out", "not writable"}, {"output", "directory"}},
      {"MissingParticleFile",
       [](ConfigText& c, const TempFolder&) {
         c.Set("insertion", "method", "\"file\"").Set("insertion", "file", "\"missing.txt\"");
         return true;
       },
       {"tribocal: input error: ", "missing.txt", "cannot open the particle file"}, {"insertion", "file"}},
      {"RelativeHumidityOutsideTheCurve",
       [](ConfigText& c, const TempFolder&) {
         c.Set("charging", "enabled", "true")
             .Set("charging", "relative_humidity_percent", "85.0")
             .Set("charging.humidity_curve", "rh_percent", "[20.0, 80.0]")
             .Set("charging.humidity_curve", "work_function_difference_eV", "[0.9, 0.2]");
         return true;
       },
       {"tribocal: config error: ", "charging.relative_humidity_percent must be within the range of "
        "charging.humidity_curve.rh_percent, [20, 80]; got 85"},
       {"charging", "relative_humidity_percent"}},
      {"CountAndMassLoading",
       [](ConfigText& c, const TempFolder&) { c.Set("particles", "mass_loading_g", "0.015"); return true; },
       {"give either particles.count (number of spheres) or particles.mass_loading_g (bed mass), not both"},
       {"particles", "count"}},
      {"NegativeCheckpointInterval",
       [](ConfigText& c, const TempFolder&) { c.Set("output", "checkpoint_interval_s", "-5"); return true; },
       {"tribocal: config error: ", "output.checkpoint_interval_s must be 0 (none) or finite and > 0 (seconds of "
        "wall time); got -5"},
       {"output", "checkpoint_interval_s"}},
      {"ThreadsOverrideNegative",
       [](ConfigText&, const TempFolder&) { return true; },
       {"--threads must be >= 0 (0: all cores); got -1"}, {}, false, {"-t", "-1"}},
  };
}

void PrintTo(const BadInput& b, std::ostream* os) { *os << b.name; }

class BadInputTest : public ::testing::TestWithParam<BadInput> {};

TEST_P(BadInputTest, ExitCode2OneMessageNoResults) {
  const BadInput& p = GetParam();
  TempFolder tmp;
  auto config = ConfigText::Small();
  if (!p.mutate(config, tmp)) GTEST_SKIP() << "cannot set up this case here (running as root?)";
  WriteText(tmp.config(), config.Render());
  const auto before = Entries(tmp.case_dir());
  std::vector<std::string> args = {"-q", "--no-plot"};
  args.insert(args.end(), p.extra_args.begin(), p.extra_args.end());
  args.push_back(tmp.config().string());
  const RunResult r = RunTribocal(tmp, args);

  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(r.out, "");
  const auto lines = Lines(r.err);
  ASSERT_EQ(lines.size(), 1u) << "stderr:\n" << r.err;
  const std::string& message = lines[0];
  EXPECT_TRUE(StartsWith(message, "tribocal: ")) << message;
  for (const auto& s : p.expected) EXPECT_NE(message.find(s), std::string::npos) << "'" << s << "' not in: " << message;
  if (p.names_config_file) {
    EXPECT_NE(message.find(tmp.config().string()), std::string::npos) << message;
    if (!p.line_of.first.empty()) {
      const std::string where =
          tmp.config().string() + ":" + std::to_string(config.LineOf(p.line_of.first, p.line_of.second)) + ": ";
      EXPECT_NE(message.find(where), std::string::npos) << message;
    }
  }

  // No result files anywhere: the config folder is as it was, and the output
  // folder, if it was created at all, is empty.
  EXPECT_EQ(JoinNames(Entries(tmp.case_dir())), JoinNames(before)) << "the run left files next to the config";
  const fs::path out = tmp.case_dir() / "out";
  if (fs::exists(out)) {
    EXPECT_EQ(JoinNames(Entries(out)), "");
  }
  for (const auto& name : kResultFiles) EXPECT_FALSE(fs::exists(tmp.log_dir() / name)) << name;
}

INSTANTIATE_TEST_SUITE_P(Cases, BadInputTest, ::testing::ValuesIn(BadInputs()),
                         [](const auto& info) { return info.param.name; });

// Regression: a particle file with spheres outside the cylinder was accepted
// and the run then failed with a misleading "numerical error".
TEST(SimulateCommand, ParticleOutsideTheContainerIsAnInputError) {
  TempFolder tmp;
  WriteText(tmp.case_dir() / "packing.txt", "1 0.0 0.0 0.002\n2 0.0 0.0 1.0\n");
  auto config = ConfigText::Small();
  config.Set("insertion", "method", "\"file\"").Set("insertion", "file", "\"packing.txt\"");
  WriteText(tmp.config(), config.Render());
  const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", tmp.config().string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("packing.txt:2"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("numerical error"), std::string::npos) << r.err;
}

// Regression: a non-finite state went undetected. Two coincident
// spheres make every position NaN after the first step; NeighborList::
// NeedsRebuild compared NaN > threshold (false), so Simulation::CheckFinite
// never ran, and the run exited 0 with "nan" in timeseries.csv and null in
// summary.json.
TEST(SimulateCommand, NonFiniteStateIsANumericalError) {
  TempFolder tmp;
  WriteText(tmp.case_dir() / "packing.txt", "1 0.0 0.0 0.002\n2 0.0 0.0 0.002\n");
  auto config = ConfigText::Small();
  config.Set("insertion", "method", "\"file\"").Set("insertion", "file", "\"packing.txt\"");
  WriteText(tmp.config(), config.Render());
  const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", tmp.config().string()});
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.err.find("tribocal: numerical error: "), std::string::npos) << r.err;
  const fs::path csv = tmp.case_dir() / "out" / "timeseries.csv";
  EXPECT_FALSE(fs::exists(csv)) << ReadText(csv).substr(0, 2000);
}

// Regression: run.vibration_time_s = inf was accepted and the run
// "succeeded" with -9223372036854775808 vibration steps.
TEST(SimulateCommand, InfiniteVibrationTimeIsRejected) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("run", "vibration_time_s", "inf");
  WriteText(tmp.config(), config.Render());
  const RunResult r = RunTribocal(tmp, {"-q", "--no-plot", tmp.config().string()});
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_FALSE(fs::exists(tmp.case_dir() / "out" / "summary.json"));
}

}  // namespace
}  // namespace tribo::app::testing
