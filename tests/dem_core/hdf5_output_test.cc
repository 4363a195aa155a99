// The charge map file of a charging run, read back: the patch geometry, the
// patch charges and sigma per frame (their total is the mesh's total), the
// histogram counts (they add up to N), and a "units" attribute everywhere.
#include "tribo/dem/hdf5_output.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <numeric>
#include <string>
#include <vector>

#include "hdf5_test_support.hpp"
#include "tribo/dem/charge_histogram.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::dem {
namespace {

namespace fs = std::filesystem;
using test_support::ReadDataset;
using test_support::UnitsOf;

// Twelve spheres thrown at the base and the side of a small cylinder with
// charging on: after 1500 steps the particles and the wall hold charge.
Simulation ChargedBed() {
  SimulationOptions o;
  o.container = {0.004, 0.006};
  o.vibration = {0.0, 20.0};  // charge moves on the vibration clock; no shaking needed
  o.time_step_s = 2e-6;
  o.charging.enabled = true;
  o.charging.work_function_difference_eV = 0.5;
  o.charging.acceleration = 50.0;
  o.wall_mesh.patch_size_m = 1e-3;
  ParticleArrays p;
  for (int k = 0; k < 12; ++k) {
    const double phi = 2.0 * kPi * k / 12.0;
    p.Add(Vec3(2.5e-3 * std::cos(phi), 2.5e-3 * std::sin(phi), 0.6e-3 + 1.2e-3 * (k % 3)), 0.5e-3, 950.0);
    p.velocity_m_per_s.back() = Vec3(0.2 * std::cos(phi), 0.2 * std::sin(phi), -0.3);
  }
  Simulation sim(o, std::move(p));
  sim.SetVibration(true);
  return sim;
}

class ChargeMapFile : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = fs::temp_directory_path() / ("tribocal_charge_maps_" + std::to_string(getpid()) + ".h5");
  }
  void TearDown() override { fs::remove(path_); }
  fs::path path_;
};

TEST_F(ChargeMapFile, FramesHoldTheWallChargeAndTheHistogram) {
  Simulation sim = ChargedBed();
  const auto edges = SymmetricChargeBinEdges_C(
      DefaultChargeHistogramLimit_C(sim.options().charging, sim.particles().MaxRadius_m()), 64);
  std::vector<double> totals;
  std::vector<ChargeHistogram> histograms;
  {
    ChargeMapWriter writer(path_.string(), RunAttributes{{"config.test", "charge maps"}}, sim, edges);
    for (int frame = 0; frame < 3; ++frame) {
      if (frame > 0) sim.Run(750);
      writer.Write(sim);
      totals.push_back(sim.wall_charge()->TotalCharge_C());
      histograms.push_back(HistogramOfCharges(sim.particles().charge_C, edges));
    }
    EXPECT_EQ(writer.count(), 3);
  }
  const WallChargeMesh& mesh = *sim.wall_charge();
  const std::size_t n = sim.particles().size(), patches = mesh.size();
  // Otherwise the test would compare zeros.
  ASSERT_NE(totals.back(), 0.0) << "no charge reached the wall";
  std::printf("[measured] wall charge after 1500 steps: %.4e C on %zu patches\n", totals.back(), patches);

  H5::H5File file(path_.string(), H5F_ACC_RDONLY);
  EXPECT_EQ(test_support::StringAttribute(file.openGroup("/"), "config.test"), "charge maps");
  const auto time = ReadDataset<double>(file, "/time_s");
  ASSERT_EQ(time.values.size(), 3u);
  EXPECT_EQ(time.values[2], sim.time_s());
  const auto t_exp = ReadDataset<double>(file, "/experiment_time_s");
  EXPECT_DOUBLE_EQ(t_exp.values[2], 50.0 * sim.vibration_time_s());

  // Geometry, once.
  const auto centre = ReadDataset<double>(file, "/wall_charge/patch_centre_m");
  const auto normal = ReadDataset<double>(file, "/wall_charge/patch_normal");
  const auto area = ReadDataset<double>(file, "/wall_charge/patch_area_m2");
  const auto wall = ReadDataset<std::uint8_t>(file, "/wall_charge/patch_wall");
  ASSERT_EQ(centre.dims, (std::vector<hsize_t>{patches, 3}));
  ASSERT_EQ(normal.dims, (std::vector<hsize_t>{patches, 3}));
  ASSERT_EQ(area.values.size(), patches);
  ASSERT_EQ(wall.values.size(), patches);
  for (std::size_t k = 0; k < patches; ++k) {
    const WallPatch& p = mesh.patches()[k];
    for (int d = 0; d < 3; ++d) {
      EXPECT_EQ(centre.values[3 * k + d], p.centre_m[d]);
      EXPECT_EQ(normal.values[3 * k + d], p.normal[d]);
    }
    EXPECT_EQ(area.values[k], p.area_m2);
    EXPECT_EQ(wall.values[k], static_cast<std::uint8_t>(p.wall));
  }
  EXPECT_EQ(test_support::StringAttribute(file.openDataSet("/wall_charge/patch_wall"), "wall_names"),
            "0=base, 1=lid, 2=side");

  // Per frame: patch charges, sigma = q / A, and the total.
  const auto charge = ReadDataset<double>(file, "/wall_charge/patch_charge_C");
  const auto sigma = ReadDataset<double>(file, "/wall_charge/patch_surface_charge_density_C_per_m2");
  const auto total = ReadDataset<double>(file, "/wall_charge/total_charge_C");
  ASSERT_EQ(charge.dims, (std::vector<hsize_t>{3, patches}));
  ASSERT_EQ(sigma.dims, (std::vector<hsize_t>{3, patches}));
  for (std::size_t f = 0; f < 3; ++f) {
    // The same patches summed in the same order as TotalCharge_C: equal to the bit.
    const double sum = std::accumulate(charge.values.begin() + f * patches, charge.values.begin() + (f + 1) * patches, 0.0);
    EXPECT_EQ(sum, totals[f]) << "frame " << f;
    EXPECT_EQ(total.values[f], totals[f]) << "frame " << f;
    for (std::size_t k = 0; k < patches; ++k)
      EXPECT_DOUBLE_EQ(sigma.values[f * patches + k], charge.values[f * patches + k] / area.values[k]);
  }
  for (std::size_t k = 0; k < patches; ++k) EXPECT_EQ(charge.values[2 * patches + k], mesh.charge_C()[k]);
  EXPECT_EQ(totals[0], 0.0);  // nothing had moved yet

  // Histograms: the edges, and counts + underflow + overflow = N at every frame.
  const auto stored_edges = ReadDataset<double>(file, "/charge_histogram/bin_edges_C");
  EXPECT_EQ(stored_edges.values, edges);
  const auto counts = ReadDataset<std::int64_t>(file, "/charge_histogram/counts");
  const auto under = ReadDataset<std::int64_t>(file, "/charge_histogram/underflow");
  const auto over = ReadDataset<std::int64_t>(file, "/charge_histogram/overflow");
  ASSERT_EQ(counts.dims, (std::vector<hsize_t>{3, 64}));
  for (std::size_t f = 0; f < 3; ++f) {
    const std::vector<std::int64_t> row(counts.values.begin() + f * 64, counts.values.begin() + (f + 1) * 64);
    EXPECT_EQ(row, histograms[f].counts) << "frame " << f;
    EXPECT_EQ(std::accumulate(row.begin(), row.end(), std::int64_t{0}) + under.values[f] + over.values[f],
              static_cast<std::int64_t>(n));
  }
  // At t = 0 every sphere is neutral: all in the bin [0, w).
  EXPECT_EQ(counts.values[32], static_cast<std::int64_t>(n));
  // Charged spheres went negative (Delta phi > 0): into the lower half.
  const auto last = counts.values.begin() + 2 * 64;
  EXPECT_GT(std::accumulate(last, last + 32, std::int64_t{0}), 0);

  for (const char* d : test_support::kChargeFileDatasets)
    EXPECT_NE(UnitsOf(file, d), "") << d << " has no units attribute";
  EXPECT_EQ(UnitsOf(file, "/wall_charge/patch_surface_charge_density_C_per_m2"), "C/m^2");
  EXPECT_EQ(UnitsOf(file, "/wall_charge/patch_charge_C"), "C");
  EXPECT_EQ(UnitsOf(file, "/charge_histogram/bin_edges_C"), "C");
}

TEST_F(ChargeMapFile, MechanicsOnlySimulationIsRefused) {
  SimulationOptions o;
  o.container = {0.004, 0.006};
  ParticleArrays p;
  p.Add(Vec3(0.0, 0.0, 1e-3), 0.5e-3, 950.0);
  const Simulation sim(o, std::move(p));
  EXPECT_THROW(ChargeMapWriter(path_.string(), {}, sim, SymmetricChargeBinEdges_C(1e-11, 64)), ConfigError);
  EXPECT_FALSE(fs::exists(path_));
}

}  // namespace
}  // namespace tribo::dem
