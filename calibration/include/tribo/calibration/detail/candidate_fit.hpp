// Fitting a candidate of the diagnosis: the global search and Ceres, its
// scores and standard errors, the held-out error and the chi^2 profiles.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <map>
#include <span>
#include <vector>

#include "tribo/calibration/detail/diagnosis_candidate.hpp"
#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/diagnosis.hpp"

namespace tribo::calibration::detail {

// A point of a candidate's search and the linear coefficients solved there.
struct Solution {
  std::vector<double> u, coef;
  double chi2 = 0.0;
};

double Chi2(const std::vector<double>& r);
double Sum(const std::vector<double>& v);

// Ceres from u (bounded), the slot `held` kept where it is; returns the
// chi^2 reached.
double Polish(const Candidate& candidate, std::vector<double>& u, const std::vector<char>& active, int iterations,
              int held = -1);

// For a candidate not linear in Delta phi: chi^2 per humidity after scaling
// the predictions at u by the best factor per humidity (a quick stand-in
// for refitting Delta phi during the global search); scale receives the
// factors. For a linear candidate: chi^2 per humidity at u.
std::vector<double> ScaledChi2PerHumidity(const Candidate& candidate, const Layout& L, std::span<const double> u,
                                          const std::vector<char>& active, std::vector<double>* scale = nullptr);

// The global stage over the shared parameters: for one of them on a
// candidate linear in Delta phi a grid replayed side by side, else NLopt's
// DIRECT-L; then a grid per humidity for each per-humidity parameter; for
// candidates not linear in Delta phi, Delta phi rescaled at the end.
// Returns the starts for Ceres.
std::vector<std::vector<double>> GlobalStarts(const Candidate& candidate, const Layout& L,
                                              const std::vector<double>& baseline_delta_phi,
                                              const std::vector<char>& active);

// A start from earlier fits: each mechanism's parameters from the fit that
// holds it (a pair's from its mechanisms alone), Delta phi from `phi_from`.
std::vector<double> StartFromSingles(const Candidate& candidate, const std::vector<const CandidateFit*>& singles,
                                     const CandidateFit& phi_from);

// The best of Ceres from each start (from GlobalStarts when none are given).
Solution FitCandidate(const Candidate& candidate, const Layout& L, const std::vector<double>& baseline_delta_phi,
                      const std::vector<char>& active, std::vector<std::vector<double>> starts = {});

// The solution at a fit's own values (every reading active): the candidate
// rebuilt for that fit, at the point it reached.
Solution SolutionOf(const Candidate& candidate, const Layout& L, const CandidateFit& fit);

// The scores and standard errors of a fitted candidate; `columns_of`
// replaces the Jacobian's column of a slot by another (the coupled DEM's,
// weighted).
CandidateFit DescribeFit(const Candidate& candidate, const Layout& L, const Solution& sol,
                         const std::map<std::size_t, Eigen::VectorXd>& columns_of = {});

// The held-out-mass-loading error: the candidate fitted without each mass
// loading in turn (from the whole table's optimum) predicts it; the RMS of
// (prediction - reading) / sigma over every held-out reading. NaN for one
// mass loading.
double HeldOutError(const Candidate& candidate, const Layout& L, const Solution& sol);

// The two-standard-error ranges of a fitted candidate's mechanism
// parameters from the profile of chi^2: each parameter resolved by the
// Jacobian is moved away from its optimum in steps of its standard error,
// every other quantity refitted at each step (from the step before), until
// chi^2 rises by 4; the crossing is interpolated in sqrt(Delta chi^2), which
// is linear where chi^2 is a parabola.
void ProfileRanges(const Candidate& candidate, const Solution& sol, const Layout& L, CandidateFit& fit);

}  // namespace tribo::calibration::detail
