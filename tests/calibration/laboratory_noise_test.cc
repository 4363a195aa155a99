// Laboratory draws (tribo/calibration/laboratory_noise.hpp): the noise has
// the sigma it claims, the quoted sigma carries its factor, a bad reading
// sits where the draw says, and replicates are pooled as a file's are.
#include "tribo/calibration/laboratory_noise.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

std::vector<Measurement> Clean() {
  std::vector<Measurement> rows;
  for (const double rh : {20.0, 50.0, 80.0})
    for (const double mass : {0.25, 1.0})
      for (const double t : {10.0, 30.0, 60.0}) {
        Measurement m;
        m.rh_percent = rh, m.mass_loading_g = mass, m.time_s = t;
        m.q_per_m_uC_per_kg = -(20.0 - 0.2 * rh) * (1.0 - std::exp(-t / 25.0)) / std::sqrt(mass);
        rows.push_back(m);
      }
  return rows;
}

double TrueSigma(const Measurement& m, const LaboratoryNoise& n) {
  return std::max(n.relative * std::abs(m.q_per_m_uC_per_kg), n.floor_uC_per_kg);
}

TEST(LaboratoryNoise, TheNoiseHasTheSigmaItClaims) {
  const auto clean = Clean();
  LaboratoryNoise n;
  double sum2 = 0.0;
  int count = 0;
  for (std::uint64_t seed = 1; seed <= 400; ++seed) {
    const LaboratoryTable t = DrawLaboratoryTable(clean, n, seed);
    ASSERT_EQ(t.table.rows.size(), clean.size());
    for (std::size_t i = 0; i < clean.size(); ++i) {
      const double z = (t.table.rows[i].q_per_m_uC_per_kg - clean[i].q_per_m_uC_per_kg) / TrueSigma(clean[i], n);
      EXPECT_DOUBLE_EQ(t.table.rows[i].sigma_uC_per_kg, TrueSigma(clean[i], n));
      sum2 += z * z;
      ++count;
    }
  }
  // chi^2 / n over 7200 readings: 1 within 5 SD (SD sqrt(2 / 7200) = 0.017).
  EXPECT_NEAR(sum2 / count, 1.0, 0.085);
  // Seeded.
  const auto a = DrawLaboratoryTable(clean, n, 9), b = DrawLaboratoryTable(clean, n, 9);
  for (std::size_t i = 0; i < clean.size(); ++i)
    EXPECT_EQ(a.table.rows[i].q_per_m_uC_per_kg, b.table.rows[i].q_per_m_uC_per_kg);
}

TEST(LaboratoryNoise, QuotedSigmaAndABadReading) {
  const auto clean = Clean();
  LaboratoryNoise n;
  n.quoted_sigma_factor = 1.0 / 1.5;
  n.bad_readings = 1;
  const LaboratoryTable t = DrawLaboratoryTable(clean, n, 3);
  ASSERT_EQ(t.bad_rows.size(), 1u);
  for (std::size_t i = 0; i < clean.size(); ++i) {
    EXPECT_NEAR(t.table.rows[i].sigma_uC_per_kg, TrueSigma(clean[i], n) / 1.5, 1e-12);
    const double z = (t.table.rows[i].q_per_m_uC_per_kg - clean[i].q_per_m_uC_per_kg) / TrueSigma(clean[i], n);
    if (i == t.bad_rows.front())
      EXPECT_GT(std::abs(z), 8.0 - 4.5) << "the bad reading: 8 sigma plus the noise";
    else
      EXPECT_LT(std::abs(z), 4.5);
  }
}

TEST(LaboratoryNoise, ReplicatesArePooledAsATableWithoutSigma) {
  const auto clean = Clean();
  LaboratoryNoise n;
  n.replicates = 3;
  const LaboratoryTable t = DrawLaboratoryTable(clean, n, 5);
  ASSERT_EQ(t.table.rows.size(), clean.size());
  for (std::size_t i = 0; i < clean.size(); ++i) {
    EXPECT_EQ(t.table.rows[i].readings, 3);
    EXPECT_EQ(t.table.rows[i].time_s, clean[i].time_s);
  }
  EXPECT_NE(t.table.sigma_source.find("standard error of the mean of the replicates"), std::string::npos)
      << t.table.sigma_source;
}

TEST(LaboratoryNoise, AVibrationOfItsOwnStaysPartOfTheCondition) {
  // The same (RH, mass, time) at two frequencies: two conditions, never
  // pooled as replicates of one.
  std::vector<Measurement> clean = Clean();
  const std::size_t n = clean.size();
  for (std::size_t i = 0; i < n; ++i) {
    clean[i].frequency_hz = 20.0;
    clean[i].amplitude_mm = 1.5;
    Measurement other = clean[i];
    other.frequency_hz = 30.0;
    clean.push_back(other);
  }
  LaboratoryNoise noise;
  noise.replicates = 2;
  const LaboratoryTable t = DrawLaboratoryTable(clean, noise, 4);
  ASSERT_EQ(t.table.rows.size(), clean.size());
  for (std::size_t i = 0; i < clean.size(); ++i) {
    EXPECT_EQ(t.table.rows[i].frequency_hz, clean[i].frequency_hz);
    EXPECT_EQ(t.table.rows[i].amplitude_mm, 1.5);
    EXPECT_EQ(t.table.rows[i].readings, 2);
  }
  clean.back().amplitude_mm.reset();
  EXPECT_THROW(DrawLaboratoryTable(clean, noise, 4), InputError);
}

TEST(LaboratoryNoise, BadNoiseIsNamed) {
  LaboratoryNoise n;
  n.replicates = 0;
  try {
    DrawLaboratoryTable(Clean(), n, 1);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "laboratory noise: replicates must be in [1, 100]; got 0");
  }
}

}  // namespace
}  // namespace tribo::calibration
