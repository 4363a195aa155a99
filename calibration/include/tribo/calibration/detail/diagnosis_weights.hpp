// The error model of the diagnosis (DESIGN.md, "Laboratory data and the
// decision"): each reading's sigma as weighed (a pooled variance law for a
// table of replicates), the scores of a fit under it, whether residuals
// carry structure, and the readings too far off to belong to the noise.
#pragma once

#include <string>
#include <vector>

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::calibration::detail {

// The readings' weights for a first diagnosis of `table`: the table's sigma
// and every reading weighed, or, for a table whose rows are each pooled
// from 2 or more replicates (no sigma column) when options.pool_replicates,
// sigma of the mean from the PooledVariance law fitted to the replicates'
// scatter. `weighed` (one per reading) sets readings aside, and the law is
// then fitted to the weighed ones. options.weights, when set, is returned
// as it is.
ReadingWeights WeighReadings(const ExperimentTable& table, const DiagnosisOptions& options,
                             const std::vector<char>& weighed = {});

// With 2 or more realizations per bed condition: each reading's sigma^2
// gains the variance of q/m over the realizations (replays at 1 eV, scaled
// by the square of the baseline's Delta phi at its humidity, solved in
// closed form on the mean), as `fit --realizations` does.
void AddPackingScatter(const Layout& L, const ReducedChargingModel& model, ReadingWeights& weights);

// p_value, lrt_p_value and f_p_value of `fit` (against `baseline`; none for
// the baseline itself) under the weights: chi^2 against chi^2 with exact
// sigma, against F with the pooled law's degrees of freedom otherwise.
void Score(CandidateFit& fit, const CandidateFit* baseline, const ReadingWeights& weights);

// The p-value a detection rests on: the likelihood-ratio test with trusted
// sigma, the scale-free F-test otherwise.
double ImprovementPValue(const CandidateFit& fit, const DiagnosisOptions& options);

// Whether any of the structure tests passes its level
// (options.structure_significance over the number of tests).
bool Structured(const std::vector<StructureTest>& tests, const DiagnosisOptions& options);

// Whether a cell of the residual map departs beyond chance once the
// residuals are divided by `scale` (the Birge ratio, at least 1): |z| /
// scale beyond the two-sided normal quantile at
// options.structure_significance over the number of cells. A mismatch in
// a few readings of one humidity, which the runs and trends miss, shows
// here.
bool CellsDepart(const std::vector<ResidualCell>& cells, double scale, const DiagnosisOptions& options);

// The weighed readings whose standardized residual under `predicted` is
// beyond BadReadingThreshold (FindBadReadings, masked passes), worst first.
// With the sigma scale free the residuals are divided by their robust
// scale first (1.4826 x the median |z|), so that a common error in sigma
// does not make every reading an outlier. They are bad readings to set
// aside only when isolated: each at least 3 (in those units) beyond its
// neighbours in time in its series, which if of its sign are under half of
// it, and no more than one in 25 readings (1
// at least); else why_not says why they look like a departure with a
// shape instead.
struct BadReadingSearch {
  std::vector<BadReadingEntry> found;
  std::string why_not;  // "" when `found` may be set aside
};
BadReadingSearch SearchBadReadings(const ExperimentTable& table, const Layout& L, const std::vector<double>& predicted,
                                   const DiagnosisOptions& options);

}  // namespace tribo::calibration::detail
