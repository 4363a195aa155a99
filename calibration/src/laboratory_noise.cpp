// Draws of laboratory_noise.hpp: seeded Gaussian noise, the quoted sigma's
// factor, bad readings, and replicate tables pooled by the table reader.
#include "tribo/calibration/laboratory_noise.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

std::string OutOfRange(const char* field, const char* range, double value) {
  return std::string("laboratory noise: ") + field + " must be in " + range + "; got " + RoundTripText(value);
}

}  // namespace

std::string LaboratoryNoise::Validate() const {
  if (!(relative >= 0.0) || !std::isfinite(relative)) return OutOfRange("relative", "[0, inf)", relative);
  if (!(floor_uC_per_kg > 0.0) || !std::isfinite(floor_uC_per_kg))
    return OutOfRange("floor_uC_per_kg", "(0, inf)", floor_uC_per_kg);
  if (!(quoted_sigma_factor > 0.0 && quoted_sigma_factor <= 100.0))
    return OutOfRange("quoted_sigma_factor", "(0, 100]", quoted_sigma_factor);
  if (bad_readings < 0) return OutOfRange("bad_readings", "[0, rows]", bad_readings);
  if (!(bad_reading_sigma > 0.0) || !std::isfinite(bad_reading_sigma))
    return OutOfRange("bad_reading_sigma", "(0, inf)", bad_reading_sigma);
  if (replicates < 1 || replicates > 100) return OutOfRange("replicates", "[1, 100]", replicates);
  return {};
}

LaboratoryTable DrawLaboratoryTable(std::span<const Measurement> clean, const LaboratoryNoise& noise,
                                    std::uint64_t seed) {
  if (const std::string m = noise.Validate(); !m.empty()) throw InputError(m);
  if (static_cast<std::size_t>(noise.bad_readings) > clean.size())
    throw InputError(OutOfRange("bad_readings", "[0, rows]", noise.bad_readings));
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  // Which rows (conditions) carry a bad reading, and its sign.
  std::vector<std::size_t> order(clean.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<double> bad_shift(clean.size(), 0.0);
  LaboratoryTable out;
  for (int b = 0; b < noise.bad_readings; ++b) {
    const std::size_t row = order[static_cast<std::size_t>(b)];
    bad_shift[row] = (rng() & 1u) ? noise.bad_reading_sigma : -noise.bad_reading_sigma;
    out.bad_rows.push_back(row);
  }
  std::sort(out.bad_rows.begin(), out.bad_rows.end());
  const bool pooled = noise.replicates >= 2;
  // A vibration of its own is part of a row's condition: kept when every
  // clean row gives it.
  const auto every = [&](auto has) {
    const auto n = std::count_if(clean.begin(), clean.end(), has);
    if (n != 0 && static_cast<std::size_t>(n) != clean.size())
      throw InputError("laboratory noise: the clean rows give frequency_hz and amplitude_mm all or none");
    return n != 0;
  };
  const bool frequency = every([](const Measurement& m) { return m.frequency_hz.has_value(); });
  const bool amplitude = every([](const Measurement& m) { return m.amplitude_mm.has_value(); });
  std::ostringstream csv;
  csv << "# laboratory noise drawn on a clean series (seed " << seed << ")\n";
  csv << "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg," << (pooled ? "replicate" : "sigma_uC_per_kg")
      << (frequency ? ",frequency_hz" : "") << (amplitude ? ",amplitude_mm" : "") << "\n";
  for (std::size_t i = 0; i < clean.size(); ++i) {
    const Measurement& m = clean[i];
    const double truth = m.q_per_m_uC_per_kg;
    const double sigma = std::max(noise.relative * std::abs(truth), noise.floor_uC_per_kg);
    for (int k = 0; k < noise.replicates; ++k) {
      // One replicate of a bad condition is the bad reading.
      const double shift = k == 0 ? bad_shift[i] : 0.0;
      const double value = truth + sigma * (normal(rng) + shift);
      csv << RoundTripText(m.rh_percent) << "," << RoundTripText(m.mass_loading_g) << "," << RoundTripText(m.time_s)
          << "," << RoundTripText(value) << ",";
      if (pooled)
        csv << k;
      else
        csv << RoundTripText(noise.quoted_sigma_factor * sigma);
      if (frequency) csv << "," << RoundTripText(*m.frequency_hz);
      if (amplitude) csv << "," << RoundTripText(*m.amplitude_mm);
      csv << "\n";
    }
  }
  out.table = ParseExperimentTable(csv.str(), "laboratory draw");
  // Pooled rows keep the clean rows' order (one per condition, in the order met).
  if (pooled && noise.quoted_sigma_factor != 1.0)
    for (Measurement& m : out.table.rows) m.sigma_uC_per_kg *= noise.quoted_sigma_factor;
  return out;
}

}  // namespace tribo::calibration
