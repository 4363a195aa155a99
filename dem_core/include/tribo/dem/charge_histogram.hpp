// Histograms of the particle charges on fixed bin edges, so that the charge
// distributions of one run (and of runs sharing the edges) compare bin by bin.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tribo/dem/charge_transfer.hpp"

namespace tribo::dem {

// Counts per bin: bin k holds edges[k] <= q < edges[k+1]. Charges below the
// first edge go to underflow, charges at or above the last edge to overflow
// (a NaN charge counts as underflow), so every particle is counted once:
// sum(counts) + underflow + overflow = number of charges.
struct ChargeHistogram {
  std::vector<std::int64_t> counts;
  std::int64_t underflow = 0;
  std::int64_t overflow = 0;

  std::int64_t Total() const;
};

// `bins` equal bins over [-limit_C, +limit_C]: edge k = limit (2k - bins) / bins,
// exactly antisymmetric (edge[bins - k] = -edge[k]); for an even count, 0 is
// an edge, so bins [0, bins/2) hold exactly the negative charges.
// Throws ConfigError unless limit_C > 0 (finite) and bins >= 1.
std::vector<double> SymmetricChargeBinEdges_C(double limit_C, int bins);

// The default half-width of the histogram: 2 |q_sat| of the largest sphere,
// q_sat = SaturationCharge_C(charging, max_radius_m), the self-limited charge
// (field feedback keeps bed charges below it, up to what neighbours add). A
// Delta phi of 0 has no charge scale: the limit is then the one of 1 eV.
double DefaultChargeHistogramLimit_C(const ChargingOptions& charging, double max_radius_m);

// Empty when `edges_C` holds >= 2 finite, strictly increasing edges.
std::string ValidateChargeBinEdges(std::span<const double> edges_C);

// Bins `charges_C` on `edges_C` (which must pass ValidateChargeBinEdges).
ChargeHistogram HistogramOfCharges(std::span<const double> charges_C, std::span<const double> edges_C);

}  // namespace tribo::dem
