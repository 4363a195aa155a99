// Fitting a mechanics candidate of the diagnosis (mechanics_candidates.hpp):
// its responses at a table's readings, the fit of the constant with Delta
// phi per humidity in closed form, its standard errors and profile ranges,
// and the held-out-mass-loading error.
#pragma once

#include <cstddef>
#include <vector>

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/mechanics_candidates.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::calibration::detail {

// A mechanics candidate on a table's layout: per reading, the reduced
// model's baseline response and the grid's shift at every node. Throws
// tribo::InputError when the grid lacks a response a reading needs.
class MechanicsCandidate {
 public:
  MechanicsCandidate(const Layout& L, const ReducedChargingModel& model, const MechanicsGrid& grid);

  const MechanicsSpec& spec() const { return *spec_; }
  const MechanicsGrid& grid() const { return grid_; }
  // The constant's range the grid covers, in the search's coordinate
  // (log10 for a log-scale one): the nodes' span within the spec's range.
  double lower() const { return lower_; }
  double upper() const { return upper_; }
  // q/m per eV at reading i with the constant at u (the search's coordinate).
  double Response(std::size_t i, double u) const;
  // Its derivative in u.
  double Slope(std::size_t i, double u) const;
  // For an onset: q/m per eV at reading i with bridges at the humidities
  // from index `first_bridged` up (rh().size(): none, the baseline).
  double OnsetResponse(std::size_t i, std::size_t first_bridged) const;
  // The grid's own scatter at reading i, q/m per eV: the DEM's trajectory
  // at a nearby constant is another chaotic trajectory, so the responses
  // between nodes carry noise of the order of a packing's that no
  // interpolant removes. Estimated by leaving each interior node out and
  // predicting it from the others (divided by sqrt(1.5): the error of the
  // prediction from two neighbours each as noisy as the node); 0 for an
  // onset, whose nodes are not interpolated.
  double GridScatter(std::size_t i) const { return scatter_.empty() ? 0.0 : scatter_[i]; }
  // The correlation of that scatter between two times of one bed
  // condition: a trajectory that charges faster early stays ahead, so a
  // node's error is shared along its series (and, the grid being run per eV,
  // by every humidity). Measured from the leave-one-out errors (their mean
  // product over pairs of times, over their mean square), within
  // [0, kMaxSeriesCorrelation].
  double SeriesCorrelation() const { return series_correlation_; }
  static constexpr double kMaxSeriesCorrelation = 0.95;

 private:
  const MechanicsSpec* spec_ = nullptr;
  const MechanicsGrid& grid_;
  const Layout& L_;
  std::vector<double> base_;                // per reading
  std::vector<std::vector<double>> shift_;  // [node][reading]; for an onset [node == humidity][reading]
  std::vector<double> x_;                   // the nodes in the search's coordinate
  // Per reading, the interpolant's node values and slopes (not for an onset).
  std::vector<std::vector<double>> node_shift_, node_slope_;
  std::vector<double> scatter_;             // per reading (GridScatter)
  double series_correlation_ = 0.0;
  double lower_ = 0.0, upper_ = 0.0;
};

// The candidate fitted to the active readings and described as a
// CandidateFit (kind "mechanics"; scored by the caller, as every candidate).
// Its errors and ranges hold the grid's error and, with several
// realizations (`weights` given, its packing scatter not empty), the
// packings' deviation with the same structure (shared by a bed condition's
// humidities, correlated between its times).
CandidateFit FitMechanics(const MechanicsCandidate& candidate, const Layout& L, const std::vector<char>& active,
                          const ReadingWeights* weights = nullptr);

// The RMS of (prediction - reading) / sigma over every held-out reading,
// each mass loading held out in turn (NaN for one mass loading).
double MechanicsHeldOutError(const MechanicsCandidate& candidate, const Layout& L);

}  // namespace tribo::calibration::detail
