// Initial packings: random sequential addition in the cylinder (geometry,
// reproducibility, failure message) and the plain-text particle file reader.
#include "tribo/dem/insertion.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {
namespace {

namespace fs = std::filesystem;

// Placement tests are geometric comparisons of the stored doubles; allow
// only rounding of the sqrt / cos / sin in the placement (~1e-18 m here).
constexpr double kGeometryTol_m = 1e-15;

const CylinderContainer kContainer{0.010, 0.030};

InsertionOptions SmallBed(std::int64_t count, std::uint64_t seed) {
  InsertionOptions o;
  o.count = count;
  o.radius_min_m = o.radius_max_m = 0.5e-3;
  o.z_max_m = 0.008;
  o.seed = seed;
  return o;
}

void ExpectValidPacking(const ParticleArrays& p, const InsertionOptions& o, const CylinderContainer& c) {
  ASSERT_EQ(p.size(), static_cast<std::size_t>(o.count));
  const double z_lo = o.z_min_m > 0.0 ? o.z_min_m : o.radius_max_m + o.wall_clearance_m;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position_m[i];
    const double r = p.radius_m[i];
    EXPECT_GE(r, o.radius_min_m);
    EXPECT_LE(r, o.radius_max_m);
    EXPECT_LE(std::hypot(x.x(), x.y()) + r + o.wall_clearance_m, c.radius_m + kGeometryTol_m)
        << "sphere " << i << " too close to the side wall";
    EXPECT_GE(x.z() - r - o.wall_clearance_m, -kGeometryTol_m) << "sphere " << i << " in the base";
    EXPECT_GE(x.z(), z_lo - kGeometryTol_m) << "sphere " << i;
    EXPECT_LE(x.z(), o.z_max_m + kGeometryTol_m) << "sphere " << i;
    EXPECT_LE(x.z() + r, c.height_m) << "sphere " << i << " in the lid";
    EXPECT_NEAR(p.mass_kg[i], 950.0 * 4.0 / 3.0 * kPi * r * r * r, 1e-12 * p.mass_kg[i]);
    EXPECT_EQ(p.velocity_m_per_s[i], Vec3::Zero());
  }
  // All pairs: no overlap, and at least the requested gap.
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double gap = (p.position_m[i] - p.position_m[j]).norm() - p.radius_m[i] - p.radius_m[j];
      ASSERT_GE(gap, o.min_gap_m - kGeometryTol_m) << "spheres " << i << " and " << j;
    }
}

TEST(InsertRandomPacking, MonodisperseFitsTheContainerWithoutOverlaps) {
  const InsertionOptions o = SmallBed(800, 1);
  const ParticleArrays p = InsertRandomPacking(o, kContainer, 950.0);
  ExpectValidPacking(p, o, kContainer);
}

InsertionOptions PolydisperseBed(std::int64_t count, double z_max_m) {
  InsertionOptions o = SmallBed(count, 2);
  o.radius_min_m = 0.3e-3;
  o.radius_max_m = 0.7e-3;
  o.z_min_m = 2e-3;
  o.z_max_m = z_max_m;
  o.wall_clearance_m = 1e-4;
  o.min_gap_m = 2e-5;
  return o;
}

double MeanRadius_m(const ParticleArrays& p) {
  double mean = 0.0;
  for (double r : p.radius_m) mean += r / static_cast<double>(p.size());
  return mean;
}

TEST(InsertRandomPacking, PolydisperseRadiiSpanTheRange) {
  // Dilute (solid fraction 0.03): rejections hardly depend on the radius,
  // so the radii are uniform in [min, max] by number. 3 sigma of the mean
  // of 300 uniform radii: 3 * 0.4 mm / sqrt(12 * 300) = 0.02 mm.
  constexpr double kMeanTol_m = 2.0e-5;
  const InsertionOptions o = PolydisperseBed(300, 0.025);
  const ParticleArrays p = InsertRandomPacking(o, kContainer, 950.0);
  ExpectValidPacking(p, o, kContainer);
  std::printf("[measured] dilute polydisperse: mean radius %.4f mm (uniform: 0.5000), min %.4f, max %.4f mm\n",
              MeanRadius_m(p) * 1e3, p.MinRadius_m() * 1e3, p.MaxRadius_m() * 1e3);
  EXPECT_LT(p.MinRadius_m(), 0.31e-3);
  EXPECT_GT(p.MaxRadius_m(), 0.69e-3);
  EXPECT_NEAR(MeanRadius_m(p), 0.5e-3, kMeanTol_m);
}

// particles.mass_loading_g divides by this mean; it must be the mean of the
// distribution InsertRandomPacking draws from.
TEST(MeanSphereMass, IsTheMeanOfTheUniformRadiusDistribution) {
  const double rho = 950.0;
  // Monodisperse: rho 4/3 pi r^3, to rounding.
  const double r = 0.5e-3;
  EXPECT_NEAR(MeanSphereMass_kg(r, r, rho), rho * 4.0 / 3.0 * kPi * r * r * r, 1e-15 * rho * r * r * r);
  // Polydisperse: <r^3> = int_a^b r^3 dr / (b - a) = (b^4 - a^4) / (4 (b - a)),
  // against a 10^5-point midpoint rule (error ~1e-11 relative).
  const double a = 0.3e-3, b = 0.7e-3;
  double mean_r3 = 0.0;
  constexpr int kPoints = 100000;
  for (int k = 0; k < kPoints; ++k) mean_r3 += std::pow(a + (b - a) * (k + 0.5) / kPoints, 3) / kPoints;
  const double expected = rho * 4.0 / 3.0 * kPi * mean_r3;
  EXPECT_NEAR(MeanSphereMass_kg(a, b, rho), expected, 1e-9 * expected);
  EXPECT_NEAR(MeanSphereMass_kg(a, b, rho), rho * 4.0 / 3.0 * kPi * (b * b * b * b - a * a * a * a) / (4.0 * (b - a)),
              1e-12 * expected);
  // A sampled dilute bed: 3 sigma of the mean of 300 masses (sd of r^3 over
  // its mean = 0.63, so 3 x 0.63 / sqrt(300) = 11 %).
  const InsertionOptions o = PolydisperseBed(300, 0.025);
  const ParticleArrays p = InsertRandomPacking(o, kContainer, rho);
  const double sampled = p.TotalMass_kg() / static_cast<double>(p.size());
  std::printf("[measured] mean sphere mass of 300 drawn: %.4e kg, of the distribution %.4e kg\n", sampled,
              MeanSphereMass_kg(a, b, rho));
  EXPECT_NEAR(sampled, MeanSphereMass_kg(a, b, rho), 0.11 * MeanSphereMass_kg(a, b, rho));
}

TEST(InsertRandomPacking, DensePolydispersePackingIsStillValid) {
  const InsertionOptions o = PolydisperseBed(600, 0.008);  // solid fraction 0.18
  ExpectValidPacking(InsertRandomPacking(o, kContainer, 950.0), o, kContainer);
}

// The configured distribution is "uniform in [min, max] (by number)".
// Regression: when the radius was redrawn at every attempt, large spheres
// (more often rejected) were under-represented in a dense bed: at solid
// fraction 0.18 the mean radius was 0.466 mm instead of 0.5 mm.
TEST(InsertRandomPacking, DensePolydisperseRadiiAreStillUniform) {
  constexpr double kMeanRelTol = 0.02;  // 3 sigma of the mean of 600 radii is 0.014 mm (2.8 %)
  double mean = 0.0;
  for (std::uint64_t seed : {1, 2, 3}) {
    InsertionOptions o = PolydisperseBed(600, 0.008);
    o.seed = seed;
    mean += MeanRadius_m(InsertRandomPacking(o, kContainer, 950.0)) / 3.0;
  }
  std::printf("[measured] dense polydisperse (3 seeds x 600): mean radius %.4f mm (uniform: 0.5000)\n", mean * 1e3);
  EXPECT_NEAR(mean, 0.5e-3, kMeanRelTol * 0.5e-3);
}

TEST(InsertRandomPacking, SameSeedSamePackingOtherSeedOtherPacking) {
  const InsertionOptions a = SmallBed(300, 123);
  const ParticleArrays p1 = InsertRandomPacking(a, kContainer, 950.0);
  const ParticleArrays p2 = InsertRandomPacking(a, kContainer, 950.0);
  ASSERT_EQ(p1.size(), p2.size());
  EXPECT_EQ(0, std::memcmp(p1.position_m.data(), p2.position_m.data(), p1.size() * sizeof(Vec3)));
  EXPECT_TRUE(p1.radius_m == p2.radius_m);
  const ParticleArrays p3 = InsertRandomPacking(SmallBed(300, 124), kContainer, 950.0);
  std::size_t same = 0;
  for (std::size_t i = 0; i < p1.size(); ++i) same += p1.position_m[i] == p3.position_m[i];
  EXPECT_EQ(same, 0u) << "a different seed should move every sphere";
}

TEST(InsertRandomPacking, FixedSeedGivesAKnownFirstSphere) {
  // The generator (mt19937_64 raw output, no std:: distributions) is fixed
  // by the standard, so a packing is reproducible across compilers and
  // standard libraries. Pin the first sphere of seed 20261213.
  InsertionOptions o = SmallBed(1, 20261213);
  const ParticleArrays p = InsertRandomPacking(o, kContainer, 950.0);
  const ParticleArrays q = InsertRandomPacking(o, kContainer, 950.0);
  EXPECT_EQ(p.position_m[0], q.position_m[0]);
  // Values from the implementation as of this test; a change means every
  // seeded packing (and result) in the project changes.
  constexpr double kLibmTol_m = 1e-15;  // cos/sin may differ by an ulp between libm versions
  EXPECT_NEAR(p.position_m[0].x(), -0.0046821834880321307, kLibmTol_m);
  EXPECT_NEAR(p.position_m[0].y(), -0.0068021471313281442, kLibmTol_m);
  EXPECT_NEAR(p.position_m[0].z(), 0.0067055393514603408, kLibmTol_m);
}

TEST(InsertRandomPacking, ImpossibleRequestNamesParticlesCount) {
  InsertionOptions o = SmallBed(3000, 5);  // ~3x what fits below z = 8 mm
  o.max_attempts = 200'000;
  try {
    InsertRandomPacking(o, kContainer, 950.0);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("particles.count"), std::string::npos) << m;
    EXPECT_NE(m.find("3000"), std::string::npos) << m;
    EXPECT_NE(m.find("insertion.z_max_m"), std::string::npos) << m;
  }
}

TEST(InsertRandomPacking, InvalidOptionsNameTheField) {
  struct Case {
    void (*edit)(InsertionOptions&);
    const char* expected;
  };
  const Case cases[] = {
      {[](InsertionOptions& o) { o.count = 0; }, "particles.count must be >= 1; got 0"},
      {[](InsertionOptions& o) { o.radius_min_m = -1e-3; }, "particles.radius_min_m must be > 0"},
      {[](InsertionOptions& o) { o.radius_max_m = 0.1e-3; }, "particles.radius_max_m must be >= radius_min_m"},
      {[](InsertionOptions& o) { o.radius_min_m = o.radius_max_m = 6e-3; },
       "particles.radius_max_m must be below half the container radius"},
      {[](InsertionOptions& o) { o.min_gap_m = -1.0; }, "insertion.min_gap_m must be >= 0"},
      {[](InsertionOptions& o) { o.z_max_m = 0.0299; }, "insertion.z_max_m must be above"},
      {[](InsertionOptions& o) { o.max_attempts = 10; }, "insertion.max_attempts must be >= particles.count"},
  };
  for (const Case& c : cases) {
    InsertionOptions o = SmallBed(100, 1);
    c.edit(o);
    EXPECT_NE(o.Validate(kContainer).find(c.expected), std::string::npos) << o.Validate(kContainer);
    EXPECT_THROW(InsertRandomPacking(o, kContainer, 950.0), ConfigError) << c.expected;
  }
  EXPECT_EQ(SmallBed(100, 1).Validate(kContainer), "");
}

// ---- ReadParticleFile -------------------------------------------------------

class ParticleFile : public ::testing::Test {
 protected:
  fs::path Write(const std::string& text) {
    const fs::path path = fs::temp_directory_path() /
                          ("tribocal_particles_" + std::to_string(::getpid()) + "_" +
                           ::testing::UnitTest::GetInstance()->current_test_info()->name() + "_" +
                           std::to_string(paths_.size()) + ".xyz");
    std::ofstream(path) << text;
    paths_.push_back(path);
    return path;
  }
  void TearDown() override {
    for (const auto& p : paths_) fs::remove(p);
  }
  std::vector<fs::path> paths_;
};

TEST_F(ParticleFile, ReadsPositionsAndOptionalRadii) {
  const fs::path path = Write(
      "# id x y z [m], optional radius\n"
      "1 -1.5e-03 2.0e-03 5.5e-03\n"
      "\n"
      "   # indented comment\n"
      "2 1.0e-03 -1.0e-03 1.0e-03 0.4e-3   # trailing comment\n"
      "3\t0\t0\t2.5e-3\n");
  const ParticleArrays p = ReadParticleFile(path.string(), 0.5e-3, 950.0);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p.position_m[0], Vec3(-1.5e-3, 2.0e-3, 5.5e-3));
  EXPECT_EQ(p.position_m[1], Vec3(1.0e-3, -1.0e-3, 1.0e-3));
  EXPECT_EQ(p.position_m[2], Vec3(0.0, 0.0, 2.5e-3));
  EXPECT_EQ(p.radius_m[0], 0.5e-3);
  EXPECT_EQ(p.radius_m[1], 0.4e-3);
  EXPECT_EQ(p.radius_m[2], 0.5e-3);
  EXPECT_NEAR(p.mass_kg[1], 950.0 * 4.0 / 3.0 * kPi * std::pow(0.4e-3, 3), 1e-12 * p.mass_kg[1]);
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_EQ(p.velocity_m_per_s[i], Vec3::Zero());
    EXPECT_EQ(p.angular_velocity_rad_per_s[i], Vec3::Zero());
  }
}

void ExpectInputError(const std::string& path, const std::string& needle) {
  try {
    ReadParticleFile(path, 0.5e-3, 950.0);
    ADD_FAILURE() << "expected InputError containing '" << needle << "'";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST_F(ParticleFile, BadLineNamesFileAndLine) {
  const fs::path path = Write("# header\n1 0 0 1e-3\n2 0 abc 1e-3\n");
  ExpectInputError(path.string(), path.string() + ":3:");
  const fs::path short_line = Write("1 0 0 1e-3\n2 0 0\n");
  ExpectInputError(short_line.string(), short_line.string() + ":2:");
  const fs::path not_finite = Write("1 0 0 nan\n");
  ExpectInputError(not_finite.string(), not_finite.string() + ":1:");
  const fs::path bad_radius = Write("1 0 0 1e-3\n2 0 0 3e-3 -1e-3\n");
  ExpectInputError(bad_radius.string(), bad_radius.string() + ":2: radius_m must be > 0");
}

TEST_F(ParticleFile, MissingOrEmptyFileIsAnInputError) {
  ExpectInputError("/nonexistent/dir/particles.xyz", "/nonexistent/dir/particles.xyz");
  const fs::path empty = Write("# only a comment\n\n");
  ExpectInputError(empty.string(), "no particles");
}

// A fifth column that is not a number must not silently become the default
// radius: "1 0 0 1e-3 r=0.4e-3" or a sixth column is a malformed line.
TEST_F(ParticleFile, MalformedRadiusColumnIsAnInputError) {
  const fs::path path = Write("1 0 0 1e-3 r=0.4e-3\n");
  ExpectInputError(path.string(), path.string() + ":1:");
  const fs::path trailing = Write("1 0 0 1e-3 0.4e-3 extra\n");
  ExpectInputError(trailing.string(), trailing.string() + ":1:");
}

TEST_F(ParticleFile, WithAContainerEverySphereMustBeInside) {
  const CylinderContainer c{0.010, 0.030};
  const fs::path inside = Write("1 0 0 0.5e-3\n2 9.5e-3 0 29.5e-3\n");
  EXPECT_EQ(ReadParticleFile(inside.string(), 0.5e-3, 950.0, &c).size(), 2u);
  for (const char* line : {"1 0 0 0.4e-3\n", "1 0 0 29.6e-3\n", "1 0 9.6e-3 5e-3\n", "1 7e-3 7e-3 5e-3\n"}) {
    const fs::path outside = Write(std::string("# a sphere poking through a wall\n") + line);
    try {
      ReadParticleFile(outside.string(), 0.5e-3, 950.0, &c);
      ADD_FAILURE() << "accepted " << line;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(outside.string() + ":2:"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("not inside the container"), std::string::npos) << e.what();
    }
    // Without a container the same file is accepted.
    EXPECT_EQ(ReadParticleFile(outside.string(), 0.5e-3, 950.0).size(), 1u);
  }
}

TEST(ReadParticleFile, ReadsTheLiggghtsStartingPacking) {
  const std::string path = "/work/shared/peers/liggghts/init_4000.xyz";
  if (!fs::exists(path)) GTEST_SKIP() << path << " not present";
  const ParticleArrays p = ReadParticleFile(path, 0.5e-3, 950.0);
  ASSERT_EQ(p.size(), 4000u);
  // gen_init.py: centres in r <= 14.45 mm and 0.55 <= z <= 10 mm, no overlaps.
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position_m[i];
    EXPECT_LE(std::hypot(x.x(), x.y()), 14.45e-3 + 1e-12);
    EXPECT_GE(x.z(), 0.55e-3 - 1e-12);
    EXPECT_LE(x.z(), 10e-3 + 1e-12);
  }
}

}  // namespace
}  // namespace tribo::dem
