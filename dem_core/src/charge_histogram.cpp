// Fixed-edge charge histograms with under- and overflow counts.
#include "tribo/dem/charge_histogram.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {

std::int64_t ChargeHistogram::Total() const {
  return std::accumulate(counts.begin(), counts.end(), std::int64_t{0}) + underflow + overflow;
}

std::vector<double> SymmetricChargeBinEdges_C(double limit_C, int bins) {
  if (!(limit_C > 0.0) || !std::isfinite(limit_C) || bins < 1) {
    std::ostringstream out;
    out << "charge histogram: the limit must be > 0 and finite and the bin count >= 1; got limit " << limit_C
        << " C and " << bins << " bins";
    throw ConfigError(out.str());
  }
  std::vector<double> edges(static_cast<std::size_t>(bins) + 1);
  // (2k - bins) is an exact integer, so the edges are antisymmetric to the bit.
  for (int k = 0; k <= bins; ++k) edges[static_cast<std::size_t>(k)] = limit_C * (2.0 * k - bins) / bins;
  edges.front() = -limit_C;
  edges.back() = limit_C;
  return edges;
}

double DefaultChargeHistogramLimit_C(const ChargingOptions& charging, double max_radius_m) {
  ChargingOptions scale = charging;
  if (scale.work_function_difference_eV == 0.0) scale.work_function_difference_eV = 1.0;
  return 2.0 * std::abs(SaturationCharge_C(scale, max_radius_m));
}

std::string ValidateChargeBinEdges(std::span<const double> edges) {
  std::ostringstream out;
  if (edges.size() < 2) {
    out << "charge histogram: needs at least 2 bin edges; got " << edges.size();
    return out.str();
  }
  for (std::size_t k = 0; k < edges.size(); ++k) {
    if (!std::isfinite(edges[k]) || (k > 0 && !(edges[k] > edges[k - 1]))) {
      out << "charge histogram: bin edges must be finite and strictly increasing; got " << edges[k]
          << " at edge " << k;
      return out.str();
    }
  }
  return {};
}

ChargeHistogram HistogramOfCharges(std::span<const double> charges, std::span<const double> edges) {
  ChargeHistogram h;
  const std::size_t bins = edges.size() - 1;
  h.counts.assign(bins, 0);
  for (const double q : charges) {
    if (!(q >= edges.front())) {
      ++h.underflow;
      continue;
    }
    // The first edge above q ends q's bin; searching the stored edges (rather
    // than dividing by the bin width) keeps the binning exact at every edge.
    const auto upper = std::upper_bound(edges.begin(), edges.end(), q);
    if (upper == edges.end()) {
      ++h.overflow;
    } else {
      ++h.counts[static_cast<std::size_t>(upper - edges.begin()) - 1];
    }
  }
  return h;
}

}  // namespace tribo::dem
