// dem::ReadBedConfig (tribo/dem/bed_config.hpp): every bad config is one tribo::ConfigError whose text
// names the file, the line (when the key is in the file), the key, the
// allowed range and the value received. Exact texts are checked here; the
// exit codes and the absence of output are checked in simulate_cli_test.cc.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "../apps/simulate_test_support.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/bed_config.hpp"

namespace tribo::app::testing {
namespace {

using dem::BedConfig;
using dem::ReadBedConfig;

// The ConfigError text for `config`, or "" (and a test failure) when it reads.
std::string ErrorOf(const TempFolder& tmp, const ConfigText& config) {
  WriteText(tmp.config(), config.Render());
  try {
    ReadBedConfig(tmp.config().string());
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected tribo::ConfigError, got another exception: " << e.what();
    return "";
  }
  ADD_FAILURE() << "the config was accepted:\n" << config.Render();
  return "";
}

std::string At(const TempFolder& tmp, int line) { return tmp.config().string() + ":" + std::to_string(line) + ": "; }

TEST(ReadBedConfig, ReadsTheSmallConfig) {
  TempFolder tmp;
  WriteText(tmp.config(), ConfigText::Small().Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_EQ(c.source_path, tmp.config().string());
  EXPECT_EQ(c.insertion.count, 30);
  EXPECT_DOUBLE_EQ(c.radius_m, 0.5e-3);
  EXPECT_DOUBLE_EQ(c.insertion.radius_min_m, 0.5e-3);
  EXPECT_DOUBLE_EQ(c.insertion.radius_max_m, 0.5e-3);
  EXPECT_DOUBLE_EQ(c.simulation.particle_material.density_kg_per_m3, 950.0);
  EXPECT_DOUBLE_EQ(c.simulation.particle_material.poisson_ratio, 0.4);
  EXPECT_DOUBLE_EQ(c.simulation.wall_material.young_modulus_Pa, 6.3e10);
  EXPECT_DOUBLE_EQ(c.simulation.particle_wall.friction, 0.3);
  EXPECT_DOUBLE_EQ(c.simulation.container.height_m, 0.015);
  EXPECT_DOUBLE_EQ(c.simulation.vibration.frequency_Hz, 20.0);
  EXPECT_DOUBLE_EQ(c.simulation.time_step_s, 2.0e-6);
  EXPECT_DOUBLE_EQ(c.settle_time_s, 0.001);
  EXPECT_DOUBLE_EQ(c.vibration_time_s, 0.002);
  EXPECT_EQ(c.simulation.num_threads, 1);
  EXPECT_EQ(c.insertion_method, "random");
  EXPECT_EQ(c.insertion.seed, 1u);
  EXPECT_DOUBLE_EQ(c.output.sample_interval_s, 1.0e-4);
  EXPECT_FALSE(c.output.plot);
  // Relative to the config's folder, not to the working directory.
  EXPECT_EQ(fs::path(c.output.directory), tmp.case_dir() / "out");
}

TEST(ReadBedConfig, RelativeParticleFileIsRelativeToTheConfigFolder) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("insertion", "method", "\"file\"").Set("insertion", "file", "\"../packings/p.txt\"");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_EQ(c.insertion_method, "file");
  EXPECT_EQ(fs::path(c.particle_file), tmp.root() / "packings" / "p.txt");
}

TEST(ReadBedConfig, AbsoluteOutputDirectoryIsKept) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  const fs::path out = tmp.root() / "elsewhere";
  config.Set("output", "directory", TomlString(out.string()));
  WriteText(tmp.config(), config.Render());
  EXPECT_EQ(fs::path(ReadBedConfig(tmp.config().string()).output.directory), out);
}

TEST(ReadBedConfig, UnknownKeyNamesTheKeyTheTableAndTheAllowedKeys) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "colour", "1");
  EXPECT_EQ(ErrorOf(tmp, config),
            At(tmp, config.LineOf("particles", "colour")) +
                "unknown key 'colour' in [particles]; allowed: count, density_kg_per_m3, mass_loading_g, "
                "poisson_ratio, radius_m, radius_max_m, radius_min_m, young_modulus_Pa");
}

TEST(ReadBedConfig, UnknownKeyInASubTable) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("wall", "density_kg_per_m3", "2500.0");  // the wall's density is not an input
  EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf("wall", "density_kg_per_m3")) +
                                      "unknown key 'density_kg_per_m3' in [wall]; allowed: poisson_ratio, "
                                      "young_modulus_Pa");
  auto contact = ConfigText::Small();
  contact.Set("contact.particle_wall", "rolling_friction", "0.1");
  EXPECT_EQ(ErrorOf(tmp, contact), At(tmp, contact.LineOf("contact.particle_wall", "rolling_friction")) +
                                       "unknown key 'rolling_friction' in [contact.particle_wall]; allowed: "
                                       "friction, restitution");
}

TEST(ReadBedConfig, UnknownTableNamesTheTableAndTheAllowedTables) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("foo", "x", "1");
  EXPECT_EQ(ErrorOf(tmp, config),
            At(tmp, config.LineOf("foo")) +
                "unknown table [foo]; allowed: charging, contact.capillary, contact.particle_particle, "
                "contact.particle_wall, container, insertion, output, particles, run, vibration, wall");
  auto contact = ConfigText::Small();
  contact.Set("contact.particle_lid", "friction", "0.3");
  EXPECT_NE(ErrorOf(tmp, contact).find("unknown table [contact.particle_lid]; allowed: "), std::string::npos);
}

TEST(ReadBedConfig, MissingKeyNamesTheKeyAndWhatItIs) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Remove("particles", "count");
  EXPECT_EQ(ErrorOf(tmp, config), tmp.config().string() +
                                      ": missing key particles.count (number of spheres, integer >= 1; or "
                                      "particles.mass_loading_g, bed mass in g, > 0)");
}

// Every key without a default is required.
TEST(ReadBedConfig, EveryRequiredKeyIsReportedWhenMissing) {
  const std::vector<std::pair<std::string, std::string>> required = {
      {"particles", "count"},
      {"particles", "density_kg_per_m3"},
      {"particles", "young_modulus_Pa"},
      {"particles", "poisson_ratio"},
      {"wall", "young_modulus_Pa"},
      {"wall", "poisson_ratio"},
      {"contact.particle_particle", "restitution"},
      {"contact.particle_particle", "friction"},
      {"contact.particle_wall", "restitution"},
      {"contact.particle_wall", "friction"},
      {"container", "radius_m"},
      {"container", "height_m"},
      {"vibration", "amplitude_m"},
      {"vibration", "frequency_Hz"},
      {"run", "time_step_s"},
      {"run", "vibration_time_s"},
      {"output", "directory"},
  };
  TempFolder tmp;
  for (const auto& [table, key] : required) {
    auto config = ConfigText::Small();
    config.Remove(table, key);
    const std::string message = ErrorOf(tmp, config);
    EXPECT_EQ(message.rfind(tmp.config().string() + ": missing key " + table + "." + key + " (", 0), 0u)
        << message;
  }
  auto no_radius = ConfigText::Small();
  no_radius.Remove("particles", "radius_m");
  EXPECT_NE(ErrorOf(tmp, no_radius).find(": missing key particles.radius_m (sphere radius in m, > 0"),
            std::string::npos);
}

// A key set to a bad value, and the message expected after "file:line: ".
struct BadValueCase {
  std::string table, key, value;
  std::string expected;
};
using RangeCase = BadValueCase;
using TypeCase = BadValueCase;

void PrintTo(const BadValueCase& c, std::ostream* os) { *os << c.table << "." << c.key << " = " << c.value; }

class BadValue : public ::testing::TestWithParam<BadValueCase> {};

TEST_P(BadValue, NamesFileLineKeyAndWhatIsAllowed) {
  const BadValueCase& p = GetParam();
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set(p.table, p.key, p.value);
  EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf(p.table, p.key)) + p.expected);
}

INSTANTIATE_TEST_SUITE_P(
    OutOfRange, BadValue,
    ::testing::Values(
        RangeCase{"particles", "poisson_ratio", "0.7", "particles.poisson_ratio must be in [0, 0.5); got 0.7"},
        RangeCase{"particles", "poisson_ratio", "-0.1", "particles.poisson_ratio must be in [0, 0.5); got -0.1"},
        RangeCase{"particles", "young_modulus_Pa", "0.0", "particles.young_modulus_Pa must be > 0; got 0"},
        RangeCase{"particles", "density_kg_per_m3", "-950.0", "particles.density_kg_per_m3 must be > 0; got -950"},
        RangeCase{"particles", "count", "0", "particles.count must be >= 1; got 0"},
        RangeCase{"wall", "poisson_ratio", "0.5", "wall.poisson_ratio must be in [0, 0.5); got 0.5"},
        RangeCase{"wall", "young_modulus_Pa", "-1.0", "wall.young_modulus_Pa must be > 0; got -1"},
        RangeCase{"contact.particle_particle", "restitution", "0.0",
                  "contact.particle_particle.restitution must be in (0, 1]; got 0"},
        RangeCase{"contact.particle_wall", "restitution", "1.5",
                  "contact.particle_wall.restitution must be in (0, 1]; got 1.5"},
        RangeCase{"contact.particle_wall", "friction", "-0.1", "contact.particle_wall.friction must be >= 0; got -0.1"},
        RangeCase{"container", "radius_m", "0.0", "container.radius_m must be > 0; got 0"},
        RangeCase{"container", "height_m", "-0.015", "container.height_m must be > 0; got -0.015"},
        RangeCase{"vibration", "amplitude_m", "-1.5e-3", "vibration.amplitude_m must be >= 0; got -0.0015"},
        RangeCase{"vibration", "frequency_Hz", "0.0", "vibration.frequency_Hz must be > 0; got 0"},
        RangeCase{"run", "time_step_s", "0.0", "run.time_step_s must be > 0; got 0"},
        RangeCase{"run", "gravity_m_per_s2", "-9.81", "run.gravity_m_per_s2 must be >= 0; got -9.81"},
        RangeCase{"run", "max_time_step_fraction", "1.5", "run.max_time_step_fraction must be in (0, 1]; got 1.5"},
        RangeCase{"run", "max_impact_speed_m_per_s", "0.0", "run.max_impact_speed_m_per_s must be > 0; got 0"},
        RangeCase{"run", "skin_m", "0.0", "run.skin_m must be > 0; got 0"},
        RangeCase{"run", "threads", "-1", "run.threads must be >= 0 (0: all cores); got -1"},
        RangeCase{"run", "settle_time_s", "-0.001", "run.settle_time_s must be finite, >= 0 and at most 1e12 time steps; got -0.001"},
        RangeCase{"run", "vibration_time_s", "-1.0", "run.vibration_time_s must be finite, >= 0 and at most 1e12 time steps; got -1"},
        RangeCase{"insertion", "method", "\"grid\"", "insertion.method must be \"random\" or \"file\"; got \"grid\""},
        RangeCase{"insertion", "seed", "-1", "insertion.seed must be >= 0; got -1"},
        RangeCase{"insertion", "wall_clearance_m", "-1e-5", "insertion.wall_clearance_m must be >= 0; got -1e-05"},
        RangeCase{"insertion", "min_gap_m", "-1e-5", "insertion.min_gap_m must be >= 0; got -1e-05"},
        RangeCase{"insertion", "z_max_m", "0.02",
                  "insertion.z_max_m must be above insertion.z_min_m (0 m) and at most container.height_m - "
                  "radius_max_m (0.0145 m); got 0.02"},
        RangeCase{"insertion", "max_attempts", "10", "insertion.max_attempts must be >= particles.count (30); got 10"},
        RangeCase{"output", "sample_interval_s", "1e-7", "output.sample_interval_s must be finite and >= run.time_step_s; got 1e-07"},
        RangeCase{"output", "snapshot_interval_s", "1e-7",
                  "output.snapshot_interval_s must be 0 (none) or finite and >= run.time_step_s; got 1e-07"},
        RangeCase{"charging", "field_update_interval_steps", "0",
                  "charging.field_update_interval_steps must be >= 1; got 0"},
        RangeCase{"charging", "charge_update_interval_steps", "0",
                  "charging.charge_update_interval_steps must be >= 1; got 0"},
        RangeCase{"charging", "field_refresh_charge_ratio", "1.0",
                  "charging.field_refresh_charge_ratio must be > 1; got 1"},
        RangeCase{"charging", "field_refresh_tolerance", "-0.1",
                  "charging.field_refresh_tolerance must be >= 0; got -0.1"},
        RangeCase{"charging", "field_solver", "\"fmm\"",
                  "charging.field_solver must be \"barnes_hut\" or \"p3m\"; got \"fmm\""}),
    [](const auto& info) {
      std::string name = info.param.table + "_" + info.param.key + "_" + std::to_string(info.index);
      for (char& ch : name)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return name;
    });

TEST(ReadBedConfig, FieldSolverIsBarnesHutUnlessP3MIsAsked) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  WriteText(tmp.config(), config.Render());
  EXPECT_EQ(ReadBedConfig(tmp.config().string()).simulation.charging.field_solver,
            dem::ParticleFieldSolver::kBarnesHut);
  config.Set("charging", "field_solver", "\"p3m\"");
  WriteText(tmp.config(), config.Render());
  EXPECT_EQ(ReadBedConfig(tmp.config().string()).simulation.charging.field_solver,
            dem::ParticleFieldSolver::kP3M);
}

TEST(ReadBedConfig, NearFieldMarginBelowTwoSkinsIsRefused) {
  // Checked where the skin is known (the whole run's options), for charging runs.
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("charging", "enabled", "true")
      .Set("charging", "work_function_difference_eV", "0.5")
      .Set("charging", "near_field_margin_m", "1e-4");
  EXPECT_NE(ErrorOf(tmp, config).find(At(tmp, config.LineOf("charging", "near_field_margin_m")) +
                                      "charging.near_field_margin_m must be >= 2 run.skin_m"),
            std::string::npos)
      << ErrorOf(tmp, config);
}

TEST(ReadBedConfig, SnapshotIntervalZeroMeansNoSnapshots) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("output", "snapshot_interval_s", "0.0");
  WriteText(tmp.config(), config.Render());
  EXPECT_EQ(ReadBedConfig(tmp.config().string()).output.snapshot_interval_s, 0.0);
}

INSTANTIATE_TEST_SUITE_P(
    WrongType, BadValue,
    ::testing::Values(
        TypeCase{"particles", "density_kg_per_m3", "\"heavy\"", "particles.density_kg_per_m3 must be a number; got 'heavy'"},
        TypeCase{"particles", "count", "\"30\"", "particles.count must be an integer; got '30'"},
        TypeCase{"particles", "count", "30.5", "particles.count must be an integer; got 30.5"},
        TypeCase{"run", "threads", "true", "run.threads must be an integer; got true"},
        TypeCase{"run", "time_step_s", "[1, 2]", "run.time_step_s must be a number; got [ 1, 2 ]"},
        TypeCase{"output", "plot", "1", "output.plot must be true or false"},
        TypeCase{"output", "directory", "5", "output.directory must be a string"},
        TypeCase{"insertion", "method", "1", "insertion.method must be a string"}),
    [](const auto& info) { return info.param.key + "_" + std::to_string(info.index); });

TEST(ReadBedConfig, IntegersAreAcceptedForNumbers) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "density_kg_per_m3", "950");
  WriteText(tmp.config(), config.Render());
  EXPECT_DOUBLE_EQ(ReadBedConfig(tmp.config().string()).simulation.particle_material.density_kg_per_m3, 950.0);
}

TEST(ReadBedConfig, InvalidTomlNamesFileAndLine) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("contact.particle_particle", "friction", "= 0.3");
  const std::string message = ErrorOf(tmp, config);
  EXPECT_EQ(message.rfind(At(tmp, config.LineOf("contact.particle_particle", "friction")) + "not valid TOML: ", 0), 0u)
      << message;

  auto unterminated = ConfigText::Small();
  unterminated.Set("output", "directory", "\"out");
  const std::string message2 = ErrorOf(tmp, unterminated);
  EXPECT_EQ(message2.rfind(At(tmp, unterminated.LineOf("output", "directory")) + "not valid TOML: ", 0), 0u)
      << message2;
}

TEST(ReadBedConfig, DuplicateKeyIsInvalidToml) {
  TempFolder tmp;
  WriteText(tmp.config(), ConfigText::Small().Render() + "[particles]\ncount = 40\n");
  try {
    ReadBedConfig(tmp.config().string());
    FAIL() << "accepted a config with [particles] twice";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(tmp.config().string() + ":"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not valid TOML"), std::string::npos) << e.what();
  }
}

TEST(ReadBedConfig, MissingConfigFileNamesThePath) {
  TempFolder tmp;
  const fs::path missing = tmp.case_dir() / "no_such.toml";
  try {
    ReadBedConfig(missing.string());
    FAIL() << "read a missing file";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(missing.string() + ": ", 0), 0u) << e.what();
  }
}

TEST(ReadBedConfig, RadiusAndRadiusRangeAreExclusive) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "radius_min_m", "0.4e-3").Set("particles", "radius_max_m", "0.6e-3");
  EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf("particles", "radius_m")) +
                                      "give either particles.radius_m (monodisperse) or particles.radius_min_m and "
                                      "particles.radius_max_m (polydisperse), not both");
}

TEST(ReadBedConfig, PolydisperseRange) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Remove("particles", "radius_m").Set("particles", "radius_min_m", "0.4e-3").Set("particles", "radius_max_m", "0.6e-3");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_DOUBLE_EQ(c.insertion.radius_min_m, 0.4e-3);
  EXPECT_DOUBLE_EQ(c.insertion.radius_max_m, 0.6e-3);

  auto reversed = ConfigText::Small();
  reversed.Remove("particles", "radius_m").Set("particles", "radius_min_m", "0.6e-3").Set("particles", "radius_max_m", "0.4e-3");
  EXPECT_EQ(ErrorOf(tmp, reversed), At(tmp, reversed.LineOf("particles", "radius_max_m")) +
                                        "particles.radius_max_m must be >= radius_min_m (0.0006); got 0.0004");
}

TEST(ReadBedConfig, FileMethodNeedsAFileAndAMonodisperseRadius) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("insertion", "method", "\"file\"");
  EXPECT_EQ(ErrorOf(tmp, config),
            At(tmp, config.LineOf("insertion", "method")) + "insertion.method = \"file\" needs insertion.file");
}

// Regression: particles.radius_m = 0 was reported as
// "particles.radius_min_m must be > 0; got 0" without a line number, because
// InsertionOptions::Validate runs before the radius_m check and names the
// derived key radius_min_m, which is not in the file.
TEST(ReadBedConfig, ZeroRadiusNamesTheKeyInTheFile) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "radius_m", "0.0");
  EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf("particles", "radius_m")) + "particles.radius_m must be > 0; got 0");
}

// Regression: the same for a radius too large for the container:
// "particles.radius_max_m must be below half the container radius" without a line.
TEST(ReadBedConfig, TooLargeRadiusNamesTheKeyInTheFile) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("particles", "radius_m", "0.003");
  const std::string message = ErrorOf(tmp, config);
  EXPECT_NE(message.find(At(tmp, config.LineOf("particles", "radius_m")) + "particles.radius_m must be"),
            std::string::npos)
      << message;
}

// Regression: infinite (or overflowing) durations and intervals were
// accepted; RunSimulate then turned them into std::llround(inf) =
// INT64_MIN steps and "succeeded" with negative step counts.
TEST(ReadBedConfig, InfiniteTimesAreRejected) {
  TempFolder tmp;
  for (const auto& [key, expected] : std::vector<std::pair<std::string, std::string>>{
           {"settle_time_s", "run.settle_time_s must be"},
           {"vibration_time_s", "run.vibration_time_s must be"}}) {
    auto config = ConfigText::Small();
    config.Set("run", key, "inf");
    const std::string message = ErrorOf(tmp, config);
    EXPECT_NE(message.find(At(tmp, config.LineOf("run", key)) + expected), std::string::npos) << message;
  }
  for (const auto& key : {"sample_interval_s", "snapshot_interval_s"}) {
    auto config = ConfigText::Small();
    config.Set("output", key, "inf");
    const std::string message = ErrorOf(tmp, config);
    EXPECT_NE(message.find(At(tmp, config.LineOf("output", key)) + "output." + key + " must be"), std::string::npos)
        << message;
  }
}

// ---------------------------------------------------------------------------
// Delta phi from the relative humidity through [charging.humidity_curve].

// Charging on, Delta phi from RH = 40 % on a three-point curve.
ConfigText HumidityConfig() {
  auto config = ConfigText::Small();
  config.Set("charging", "enabled", "true")
      .Set("charging", "relative_humidity_percent", "40.0")
      .Set("charging.humidity_curve", "rh_percent", "[20.0, 50.0, 80.0]")
      .Set("charging.humidity_curve", "work_function_difference_eV", "[0.9, 0.6, 0.2]");
  return config;
}

TEST(ReadBedConfig, RelativeHumidityGivesDeltaPhiOnTheCurve) {
  // Tolerance 1e-12 eV: one linear interpolation in doubles.
  constexpr double kTol_eV = 1e-12;
  TempFolder tmp;
  WriteText(tmp.config(), HumidityConfig().Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  // 0.9 + (40 - 20) / (50 - 20) x (0.6 - 0.9) = 0.7
  EXPECT_NEAR(c.simulation.charging.work_function_difference_eV, 0.7, kTol_eV);
  ASSERT_TRUE(c.relative_humidity_percent.has_value());
  EXPECT_EQ(*c.relative_humidity_percent, 40.0);
  ASSERT_TRUE(c.humidity_curve.has_value());
  EXPECT_EQ(c.humidity_curve->max_rh_percent(), 80.0);

  // Second segment, integers in the arrays, the curve as an inline table.
  auto inline_curve = ConfigText::Small();
  inline_curve.Set("charging", "enabled", "true")
      .Set("charging", "relative_humidity_percent", "65")
      .Set("charging", "humidity_curve", "{ rh_percent = [20, 50, 80], work_function_difference_eV = [0.9, 0.6, 0.2] }");
  WriteText(tmp.config(), inline_curve.Render());
  // 0.6 + (65 - 50) / 30 x (0.2 - 0.6) = 0.4
  EXPECT_NEAR(ReadBedConfig(tmp.config().string()).simulation.charging.work_function_difference_eV, 0.4, kTol_eV);

  // At the end points of the table, exactly the tabulated values.
  for (const auto& [rh, dphi] : std::vector<std::pair<std::string, double>>{{"20.0", 0.9}, {"80.0", 0.2}}) {
    auto edge = HumidityConfig();
    edge.Set("charging", "relative_humidity_percent", rh);
    WriteText(tmp.config(), edge.Render());
    EXPECT_EQ(ReadBedConfig(tmp.config().string()).simulation.charging.work_function_difference_eV, dphi) << rh;
  }
  // The inputs are recorded for the result files.
  bool recorded = false;
  for (const auto& [key, value] : ReadBedConfig(tmp.config().string()).attributes)
    if (key == "config.charging.humidity_curve.rh_percent") recorded = true;
  EXPECT_TRUE(recorded);
}

TEST(ReadBedConfig, CapillaryBridgesTakeTheRunsHumidity) {
  TempFolder tmp;
  // From the charging's humidity, with the contact angles given.
  auto config = HumidityConfig();
  config.Set("contact.capillary", "enabled", "true").Set("contact.capillary", "contact_angle_wall_deg", "30.0");
  WriteText(tmp.config(), config.Render());
  BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_TRUE(c.simulation.capillary.enabled);
  EXPECT_EQ(c.simulation.relative_humidity_percent, 40.0);
  EXPECT_EQ(c.simulation.capillary.contact_angle_wall_deg, 30.0);
  EXPECT_EQ(c.simulation.capillary.contact_angle_particle_deg, 95.0);
  // Its own humidity on a mechanics-only bed.
  auto own = ConfigText::Small();
  own.Set("contact.capillary", "enabled", "true").Set("contact.capillary", "relative_humidity_percent", "75.0");
  WriteText(tmp.config(), own.Render());
  EXPECT_EQ(ReadBedConfig(tmp.config().string()).simulation.relative_humidity_percent, 75.0);
  // None at all: refused, at the enabled line.
  auto none = ConfigText::Small();
  none.Set("contact.capillary", "enabled", "true");
  EXPECT_EQ(ErrorOf(tmp, none), At(tmp, none.LineOf("contact.capillary", "enabled")) +
                                    "contact.capillary.enabled = true needs the air's humidity: "
                                    "contact.capillary.relative_humidity_percent or charging.relative_humidity_percent "
                                    "(in %, [0, 100])");
  // Two humidities that differ: refused.
  auto both = HumidityConfig();
  both.Set("contact.capillary", "enabled", "true").Set("contact.capillary", "relative_humidity_percent", "70.0");
  EXPECT_EQ(ErrorOf(tmp, both), At(tmp, both.LineOf("contact.capillary", "relative_humidity_percent")) +
                                    "contact.capillary.relative_humidity_percent differs from "
                                    "charging.relative_humidity_percent; the bed has one humidity (give it once)");
  // A value out of range names its line.
  auto wet = ConfigText::Small();
  wet.Set("contact.capillary", "enabled", "true")
      .Set("contact.capillary", "relative_humidity_percent", "75.0")
      .Set("contact.capillary", "surface_tension_N_per_m", "-0.07");
  EXPECT_EQ(ErrorOf(tmp, wet), At(tmp, wet.LineOf("contact.capillary", "surface_tension_N_per_m")) +
                                   "contact.capillary.surface_tension_N_per_m must be in (0, 1]; got -0.07");
}

TEST(ReadBedConfig, DeltaPhiGivenDirectlyHasNoHumidity) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("charging", "enabled", "true").Set("charging", "work_function_difference_eV", "0.35");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_EQ(c.simulation.charging.work_function_difference_eV, 0.35);
  EXPECT_FALSE(c.relative_humidity_percent.has_value());
  EXPECT_FALSE(c.humidity_curve.has_value());
  // Mechanics only: neither is needed.
  WriteText(tmp.config(), ConfigText::Small().Render());
  EXPECT_FALSE(ReadBedConfig(tmp.config().string()).simulation.charging.enabled);
}

TEST(ReadBedConfig, RelativeHumidityOutsideTheCurveNamesTheRange) {
  TempFolder tmp;
  for (const char* rh : {"90.0", "10"}) {
    auto config = HumidityConfig();
    config.Set("charging", "relative_humidity_percent", rh);
    EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf("charging", "relative_humidity_percent")) +
                                        "charging.relative_humidity_percent must be within the range of "
                                        "charging.humidity_curve.rh_percent, [20, 80]; got " +
                                        std::string(rh == std::string("10") ? "10" : "90"));
  }
  auto above_100 = HumidityConfig();
  above_100.Set("charging", "relative_humidity_percent", "120.0");
  EXPECT_EQ(ErrorOf(tmp, above_100), At(tmp, above_100.LineOf("charging", "relative_humidity_percent")) +
                                         "charging.relative_humidity_percent must be in [0, 100]; got 120");
}

TEST(ReadBedConfig, InvalidHumidityCurveNamesTheArrayAndTheEntry) {
  TempFolder tmp;
  const std::string curve = "charging.humidity_curve";
  struct Case {
    std::string key, value, expected;
  };
  for (const Case& c : std::vector<Case>{
           {"rh_percent", "[20.0, 50.0, 50.0]",
            "charging.humidity_curve.rh_percent must be strictly increasing; got 50 after 50 (entries 2 and 3)"},
           {"rh_percent", "[20.0, 80.0, 50.0]",
            "charging.humidity_curve.rh_percent must be strictly increasing; got 50 after 80 (entries 2 and 3)"},
           {"rh_percent", "[-10.0, 50.0, 80.0]",
            "charging.humidity_curve.rh_percent must be in [0, 100]; got -10 (entry 1)"},
           {"rh_percent", "[20.0, 50.0, 101.0]",
            "charging.humidity_curve.rh_percent must be in [0, 100]; got 101 (entry 3)"},
           {"work_function_difference_eV", "[0.9, 0.6]",
            "charging.humidity_curve.work_function_difference_eV must hold as many points as "
            "charging.humidity_curve.rh_percent (3); got 2"},
           {"work_function_difference_eV", "[0.9, 0.6, 0.2, 0.1]",
            "charging.humidity_curve.work_function_difference_eV must hold as many points as "
            "charging.humidity_curve.rh_percent (3); got 4"},
           {"rh_percent", "[40.0]", "charging.humidity_curve.rh_percent must hold at least 2 points; got 1"},
           {"rh_percent", "[20.0, \"wet\", 80.0]",
            "charging.humidity_curve.rh_percent must be an array of numbers; got 'wet' (entry 2)"},
           {"rh_percent", "40.0", "charging.humidity_curve.rh_percent must be an array of numbers; got 40.0"},
       }) {
    auto config = HumidityConfig();
    config.Set(curve, c.key, c.value);
    if (c.value == "[40.0]") config.Set(curve, "work_function_difference_eV", "[0.5]");
    EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf(curve, c.key)) + c.expected) << c.key << " = " << c.value;
  }
}

TEST(ReadBedConfig, DeltaPhiAndRelativeHumidityAreExclusive) {
  TempFolder tmp;
  auto both = HumidityConfig();
  both.Set("charging", "work_function_difference_eV", "0.5");
  EXPECT_EQ(ErrorOf(tmp, both), At(tmp, both.LineOf("charging", "work_function_difference_eV")) +
                                    "give either charging.work_function_difference_eV (Delta phi in eV) or "
                                    "charging.relative_humidity_percent with a [charging.humidity_curve], not both");

  auto neither = ConfigText::Small();
  neither.Set("charging", "enabled", "true");
  EXPECT_EQ(ErrorOf(tmp, neither), At(tmp, neither.LineOf("charging", "enabled")) +
                                       "charging.enabled = true needs charging.work_function_difference_eV (Delta "
                                       "phi in eV) or charging.relative_humidity_percent with a "
                                       "[charging.humidity_curve]");

  auto no_curve = ConfigText::Small();
  no_curve.Set("charging", "enabled", "true").Set("charging", "relative_humidity_percent", "40.0");
  EXPECT_EQ(ErrorOf(tmp, no_curve), At(tmp, no_curve.LineOf("charging", "relative_humidity_percent")) +
                                        "charging.relative_humidity_percent needs a [charging.humidity_curve] table "
                                        "with rh_percent and work_function_difference_eV");

  auto no_rh = HumidityConfig();
  no_rh.Remove("charging", "relative_humidity_percent").Set("charging", "work_function_difference_eV", "0.5");
  EXPECT_EQ(ErrorOf(tmp, no_rh), At(tmp, no_rh.LineOf("charging.humidity_curve")) +
                                     "[charging.humidity_curve] is used only with charging.relative_humidity_percent; "
                                     "give the relative humidity or remove the curve");

  auto half_curve = HumidityConfig();
  half_curve.Remove("charging.humidity_curve", "rh_percent");
  EXPECT_EQ(ErrorOf(tmp, half_curve), At(tmp, half_curve.LineOf("charging.humidity_curve")) +
                                          "missing key charging.humidity_curve.rh_percent (RH points in %, strictly "
                                          "increasing in [0, 100])");

  auto unknown = HumidityConfig();
  unknown.Set("charging.humidity_curve", "temperature_C", "[20, 20, 20]");
  EXPECT_EQ(ErrorOf(tmp, unknown), At(tmp, unknown.LineOf("charging.humidity_curve", "temperature_C")) +
                                       "unknown key 'temperature_C' in [charging.humidity_curve]; allowed: "
                                       "rh_percent, work_function_difference_eV");
}

// ---------------------------------------------------------------------------
// The bed by mass: particles.mass_loading_g instead of particles.count.

double SphereMass_g(double radius_m) { return 1e3 * 950.0 * 4.0 / 3.0 * dem::kPi * radius_m * radius_m * radius_m; }

TEST(ReadBedConfig, MassLoadingGivesTheNearestCount) {
  TempFolder tmp;
  // 0.5 mm spheres of 950 kg/m^3 weigh 4.974e-4 g each.
  for (const auto& [spheres, expected] :
       std::vector<std::pair<double, std::int64_t>>{{30.2, 30}, {30.6, 31}, {12.0, 12}, {0.2, 1}, {0.6, 1}}) {
    auto config = ConfigText::Small();
    config.Remove("particles", "count");
    std::ostringstream mass;
    mass.precision(17);
    mass << spheres * SphereMass_g(0.5e-3);
    config.Set("particles", "mass_loading_g", mass.str());
    WriteText(tmp.config(), config.Render());
    const BedConfig c = ReadBedConfig(tmp.config().string());
    EXPECT_EQ(c.insertion.count, expected) << spheres << " spheres' mass";
    ASSERT_TRUE(c.mass_loading_g.has_value());
    EXPECT_NEAR(c.mean_sphere_mass_kg, 1e-3 * SphereMass_g(0.5e-3), 1e-12 * c.mean_sphere_mass_kg);
  }
}

TEST(ReadBedConfig, MassLoadingOfAPolydisperseBedUsesTheMeanSphereMass) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Remove("particles", "count")
      .Remove("particles", "radius_m")
      .Set("particles", "radius_min_m", "0.3e-3")
      .Set("particles", "radius_max_m", "0.7e-3")
      .Set("particles", "mass_loading_g", "0.02");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  // <r^3> = (b^4 - a^4) / (4 (b - a)) = 1.45e-10 m^3 for radii uniform in [0.3, 0.7] mm,
  // so <m> = 950 x 4/3 pi x 1.45e-10 = 5.770e-7 kg and 0.02 g is 34.66 spheres.
  const double mean_mass = 950.0 * 4.0 / 3.0 * dem::kPi * 1.45e-10;
  EXPECT_NEAR(c.mean_sphere_mass_kg, mean_mass, 1e-9 * mean_mass);
  EXPECT_EQ(c.insertion.count, 35);
}

TEST(ReadBedConfig, CountAndMassLoadingAreExclusiveAndChecked) {
  TempFolder tmp;
  auto both = ConfigText::Small();
  both.Set("particles", "mass_loading_g", "0.015");
  EXPECT_EQ(ErrorOf(tmp, both), At(tmp, both.LineOf("particles", "count")) +
                                    "give either particles.count (number of spheres) or particles.mass_loading_g "
                                    "(bed mass), not both");
  for (const char* bad : {"0.0", "-0.5", "inf", "nan"}) {
    auto config = ConfigText::Small();
    config.Remove("particles", "count").Set("particles", "mass_loading_g", bad);
    const std::string got = std::string(bad) == "inf" ? "inf" : std::string(bad) == "nan" ? "nan" : std::string(bad) == "0.0" ? "0" : "-0.5";
    EXPECT_EQ(ErrorOf(tmp, config), At(tmp, config.LineOf("particles", "mass_loading_g")) +
                                        "particles.mass_loading_g must be > 0 and finite; got " + got);
  }
  auto huge = ConfigText::Small();
  huge.Remove("particles", "count").Set("particles", "mass_loading_g", "1e9");
  EXPECT_NE(ErrorOf(tmp, huge).find(At(tmp, huge.LineOf("particles", "mass_loading_g")) +
                                    "particles.mass_loading_g must be at most "),
            std::string::npos);
  auto file = ConfigText::Small();
  file.Remove("particles", "count")
      .Set("particles", "mass_loading_g", "0.015")
      .Set("insertion", "method", "\"file\"")
      .Set("insertion", "file", "\"p.txt\"");
  EXPECT_EQ(ErrorOf(tmp, file), At(tmp, file.LineOf("particles", "mass_loading_g")) +
                                    "particles.mass_loading_g needs insertion.method = \"random\" (a particle file "
                                    "sets the spheres itself; give particles.count)");
  // A count from the mass that does not fit is reported like a count.
  auto crowded = ConfigText::Small();
  crowded.Remove("particles", "count").Set("particles", "mass_loading_g", "2.5").Set("insertion", "max_attempts", "1000");
  EXPECT_NE(ErrorOf(tmp, crowded).find("insertion.max_attempts must be >= particles.count (5026)"), std::string::npos);
}

TEST(ReadBedConfig, ChargeHistogramOptions) {
  TempFolder tmp;
  auto config = ConfigText::Small();
  config.Set("output", "charge_histogram_bins", "32").Set("output", "charge_histogram_limit_C", "5e-11");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  EXPECT_EQ(c.output.charge_histogram_bins, 32);
  EXPECT_EQ(c.output.charge_histogram_limit_C, 5e-11);
  for (const auto& [key, value, expected] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"charge_histogram_bins", "0", "output.charge_histogram_bins must be in [1, 100000]; got 0"},
           {"charge_histogram_limit_C", "-1e-11",
            "output.charge_histogram_limit_C must be 0 (automatic: 2 |q_sat| of the largest sphere) or finite and "
            "> 0; got -1e-11"}}) {
    auto bad = ConfigText::Small();
    bad.Set("output", key, value);
    EXPECT_EQ(ErrorOf(tmp, bad), At(tmp, bad.LineOf("output", key)) + expected);
  }
}

}  // namespace
}  // namespace tribo::app::testing

// ---------------------------------------------------------------------------
// Charge mechanisms: [charging.<keyword>] tables from the registry.

namespace tribo::app::testing {
namespace {

TEST(ReadBedConfig, MechanismTablesBecomeSubModelsAtTheRunsHumidity) {
  TempFolder tmp;
  auto config = HumidityConfig();  // RH 40 %
  config.Set("charging.leakage", "time_constant_s", "500.0")
      .Set("charging.leakage", "time_constant_s_rh_scale_percent", "20.0")
      .Set("charging.breakdown", "rh_percent", "[20.0, 60.0]")
      .Set("charging.breakdown", "breakdown_field_V_per_m", "[3.0e6, 1.0e6]")
      .Set("charging.initial_charge", "q_per_m_uC_per_kg", "-2.0")
      .Set("charging.wall_adhesion", "enabled", "false");
  WriteText(tmp.config(), config.Render());
  const BedConfig c = ReadBedConfig(tmp.config().string());
  ASSERT_EQ(c.mechanisms.size(), 3u);  // the disabled one is left out
  const auto& models = c.simulation.charging.mechanisms;
  ASSERT_EQ(models.size(), 3u);
  EXPECT_EQ(models[0]->keyword(), "leakage");
  EXPECT_NEAR(models[0]->ParticleDecayRate_per_s(), 1.0 / (500.0 * std::exp(-2.0)), 1e-15);
  EXPECT_EQ(models[1]->keyword(), "breakdown");
  EXPECT_NEAR(models[1]->ParticleChargeLimit_C(1.0, 0.0), 2.0e6 * 4.0 * M_PI * 8.8541878128e-12, 1e-16);
  EXPECT_EQ(models[2]->keyword(), "initial_charge");
  EXPECT_NEAR(models[2]->InitialCharge_C(3, 1.0), -2.0e-6, 1e-18);
}

TEST(ReadBedConfig, MechanismErrorsNameTheKeyAndTheRange) {
  TempFolder tmp;
  auto out_of_range = HumidityConfig();
  out_of_range.Set("charging.leakage", "time_constant_s", "0.01");
  EXPECT_EQ(ErrorOf(tmp, out_of_range),
            At(tmp, out_of_range.LineOf("charging.leakage", "time_constant_s")) +
                "charging.leakage.time_constant_s must be in [0.1, 1e+07] (tau_p, experiment time: dq_i/dt = -q_i / "
                "tau_p); got 0.01");
  auto unknown = HumidityConfig();
  unknown.Set("charging.leakage", "tau", "10.0");
  EXPECT_NE(ErrorOf(tmp, unknown).find("unknown key 'tau' in [charging.leakage]; allowed: enabled, rh_percent, "
                                       "time_constant_s, time_constant_s_rh_scale_percent"),
            std::string::npos);
  auto no_rh = HumidityConfig();
  no_rh.Set("charging.wall_relaxation", "time_constant_s", "[10.0, 20.0]");
  EXPECT_EQ(ErrorOf(tmp, no_rh), At(tmp, no_rh.LineOf("charging.wall_relaxation", "time_constant_s")) +
                                     "charging.wall_relaxation.time_constant_s is an array: it needs "
                                     "charging.wall_relaxation.rh_percent, the humidities of its values");
  auto not_per_rh = HumidityConfig();
  not_per_rh.Set("charging.wall_contamination", "coated_fraction", "[0.1, 0.2]");
  EXPECT_NE(ErrorOf(tmp, not_per_rh)
                .find("charging.wall_contamination.coated_fraction must be one number (it does not depend on humidity)"),
            std::string::npos);
  auto charging_off = ConfigText::Small();
  charging_off.Set("charging.breakdown", "breakdown_field_V_per_m", "1e6");
  EXPECT_EQ(ErrorOf(tmp, charging_off), At(tmp, charging_off.LineOf("charging.breakdown")) +
                                            "[charging.breakdown] (air breakdown) needs charging.enabled = true");
  auto law_needs_rh = ConfigText::Small();
  law_needs_rh.Set("charging", "enabled", "true")
      .Set("charging", "work_function_difference_eV", "0.5")
      .Set("charging.leakage", "time_constant_s", "100.0")
      .Set("charging.leakage", "time_constant_s_rh_scale_percent", "30.0");
  EXPECT_NE(ErrorOf(tmp, law_needs_rh).find("it needs charging.relative_humidity_percent"), std::string::npos);
}

}  // namespace
}  // namespace tribo::app::testing
