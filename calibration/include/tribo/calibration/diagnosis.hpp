// The diagnosis (DESIGN.md sec. 1.3, 2.6): where the baseline charging model
// and an experiment table disagree, and which physics of the mechanism
// library (tribo/dem/charge_mechanisms.hpp) the baseline left out.
//
// Diagnose() fits the baseline (Delta phi per humidity), judges it against
// the readings' uncertainties, maps its standardized residuals over RH x
// mass loading x part of the charging curve, then fits every mechanism of
// the registry (and the best one paired with each other) with the reduced
// forward model and scores them by chi^2, AICc, BIC, a likelihood-ratio test
// against the baseline and the error on held-out mass loadings. Its verdict comes from
// those statistics alone: nothing of a table but its readings is read.
//
// How a candidate is fitted. A mechanism's parameter that the registry marks
// humidity dependent is fitted per humidity, the others once for the table;
// Delta phi is always per humidity. When every mechanism of a candidate is
// linear in Delta phi (MechanismSpec::linearity: all but a cap or a
// threshold on the charge), the replay is linear in Delta phi and in a
// linear_response parameter (the initial charge), so those are solved in
// closed form for every value of the other parameters (variable
// projection), and the search runs over the rest: a grid (one, on a
// candidate linear in Delta phi) or NLopt's DIRECT-L over the parameters
// shared by all humidities, a grid per humidity for the
// per-humidity ones, then Ceres (bounded Levenberg-Marquardt, derivatives by
// forward differences of the projected residuals) from the two best starts.
// Log-scale parameters are searched in log10. Standard errors come from the
// Jacobian of the weighted residuals at the optimum over all parameters;
// a parameter on a bound of its range has none (its effect is below what the
// readings resolve, or beyond the range). Nothing here branches on a
// mechanism's keyword: what a mechanism says about itself (linearity,
// ranges searched, prose, exclusive groups) is on its registry entry.
//
// The pieces (internal, tribo/calibration/detail/): diagnosis_layout (the
// table's readings indexed), diagnosis_candidate (a candidate's coordinates
// and replays), candidate_fit (its fit, scores, errors and profiles),
// residual_map (the map and the structure tests), mechanism_detectability
// (what a table could not reveal), diagnosis_verdict (the decision) and
// diagnosis_report (the words and diagnosis.txt).
#pragma once

#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "tribo/calibration/error_model.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/mechanics_candidates.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/statistics.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration {

// How the diagnosis weighs the readings: each one's sigma as used (the
// table's, or the pooled variance law's for a table of replicates without
// sigma) and which are set aside as bad readings. Diagnose makes it and
// returns it in the report; a refit of the same table (the DEM correction)
// takes it back through DiagnosisOptions::weights, so that it weighs the
// readings the same way.
struct ReadingWeights {
  std::vector<double> sigma_uC_per_kg;  // per reading, table order
  std::vector<char> weighed;            // per reading: 0 when set aside as a bad reading
  // The sigma come from this law, fitted to the replicates' scatter; then a
  // chi^2 is judged against F with the law's degrees of freedom.
  std::optional<PooledVariance> pooled;
  // The packings' scatter of the model's q/m at each reading (the standard
  // deviation over the realizations at the baseline's Delta phi), added in
  // quadrature to sigma: the laboratory's bed is one packing, the model the
  // mean of `realizations`. Empty with one realization.
  std::vector<double> packing_sigma_uC_per_kg;
  // The correlation of a packing's deviation between two times of one bed
  // condition (over the realizations; 0 with one): a packing that charges
  // faster early stays ahead. The mechanics candidates' errors use it.
  double packing_series_correlation = 0.0;
  int realizations = 1;
  std::size_t set_aside() const;
};

struct DiagnosisOptions {
  // The baseline explains the table when the p-value of its chi^2 is at
  // least this, and no candidate's likelihood-ratio test passes
  // `lrt_significance` divided by the number of single mechanisms tried
  // (Bonferroni).
  double significance = 0.01;
  double lrt_significance = 1e-3;
  // A candidate explains the table when its chi^2 p-value is at least this.
  double acceptable_p_value = 1e-3;
  // Two candidates within this AICc of each other explain it about equally.
  double ambiguity_aicc = 2.0;
  // A candidate explains the table only with an AICc at least this much
  // below the baseline's (a margin, not any improvement).
  double explained_margin_aicc = 2.0;
  // Also fit the best single mechanism paired with each of the others, when
  // a mismatch is detected and it leaves chi^2 with a p-value below this.
  bool pairs = true;
  double pairs_below_p_value = 0.05;
  // The mechanisms tried (registry keywords); empty: every one.
  std::vector<std::string> mechanisms;
  // Candidates of the bed's mechanics (mechanics_candidates.hpp), each with
  // its grid's responses filled: fitted and ranked with the mechanisms, and
  // counted among the singles of the detection's Bonferroni. Empty: the
  // bed's mechanics is taken as the config's.
  std::vector<MechanicsGrid> mechanics;
  // The quoted sigma are taken as exact (--sigma trusted): the baseline's
  // chi^2 alone detects a mismatch and improvements are likelihood-ratio
  // tests. By default their common scale is a nuisance: a mechanism is named
  // only when its improvement passes the F-test (which a wrong scale leaves
  // unchanged), and a baseline that misfits with residuals that carry no
  // structure reads "the uncertainties look underestimated", not physics.
  bool sigma_trusted = false;
  // The residual structure tests flag structure below this p-value, divided
  // by the number of tests (Bonferroni).
  double structure_significance = 0.01;
  // With the scale free, a candidate whose residuals carry no structure
  // explains the table although its chi^2 misfits, as long as the quoted
  // sigma would be too small by at most this factor (its Birge ratio).
  double max_sigma_scale = 3.0;
  // Readings whose standardized residual under the chosen model (the
  // baseline when nothing is found) is beyond the Bonferroni-normal
  // threshold at this family significance are listed as bad readings, and
  // the verdict is given without them; keep_all (--keep-all) keeps them in.
  double bad_reading_significance = 0.05;
  bool keep_all = false;
  // A table of replicates without a sigma column (rows pooled from 2 or
  // more readings each): sigma from a variance law pooled over every
  // condition instead of each condition's standard error.
  bool pool_replicates = true;
  // With one realization, warn when the readings' sigma are a median below
  // this fraction of |q/m|: within a few times the packing scatter measured
  // on the calibration bed (0.6 % of q/m RMS between two packings;
  // docs/validation.md), which one packing cannot measure.
  double packing_warning_relative_sigma = 0.02;
  // The readings weighed as an earlier Diagnose of the same table did
  // (DiagnosisReport::weights); refits of the DEM correction take them.
  std::optional<ReadingWeights> weights;
  bool held_out = true;   // the held-out-mass-loading error of the baseline and the best candidates
  // How many of the best candidates by AICc get the held-out error (-1: every
  // one); the others carry NaN. It refits each candidate once per mass
  // loading, which the verdict does not use.
  int held_out_candidates = 4;
  int threads = 0;        // OpenMP threads for the fits and the replays (0: all)
  // Called with a line of progress ("leakage: fitted", ...) when set.
  std::function<void(int done, int total, const std::string& what)> progress;
};

// One fitted mechanism parameter, at one humidity or shared by all (rh NaN).
struct FittedParameter {
  std::string mechanism;             // keyword
  std::string name;                  // the registry's, with its unit
  double rh_percent = std::numeric_limits<double>::quiet_NaN();
  double value = 0.0;
  double standard_error = std::numeric_limits<double>::quiet_NaN();  // NaN: at a bound, or not resolved
  bool log_scale = false;
  double log10_standard_error = std::numeric_limits<double>::quiet_NaN();  // of log10(value), log-scale ones
  double lower = 0.0, upper = 0.0;   // the range searched
  bool at_bound = false;
  bool no_effect = false;            // moves no reading at its value: not resolved, not counted
  bool from_profile = false;         // its effect comes in steps: the error from the chi^2 profile (+-1)
  bool closed_form = false;          // solved in closed form (q/m is linear in it): no search coordinate
  // The two-standard-error range from the profile of chi^2 (every other
  // quantity refitted, chi^2 within 4 of its minimum): value +- 2 SE for a
  // parameter whose chi^2 is a parabola, asymmetric where it is not (a
  // leakage time far beyond the vibration time, whose effect fades as it
  // grows). An end that reaches the range searched is open there. NaN:
  // not profiled (only the chosen model's parameters are).
  double range_2se_lower = std::numeric_limits<double>::quiet_NaN();
  double range_2se_upper = std::numeric_limits<double>::quiet_NaN();
  bool range_open_lower = false, range_open_upper = false;
  // A mechanics candidate's profile rises by 4 times this at its range's
  // ends: the constant's variance with its grid's error over that of sigma
  // alone (FitMechanics). 1 for every other parameter.
  double profile_widening = 1.0;
};

struct CandidateFit {
  std::string name;                  // "baseline", "leakage", "leakage+initial_charge", "wall_restitution"
  // "charging": the baseline bed with mechanisms of the charge registry;
  // "mechanics": the baseline charging on a bed whose mechanics differs
  // (mechanics_candidates.hpp; `mechanisms` then holds its keyword).
  std::string kind = "charging";
  std::vector<std::string> mechanisms;
  std::vector<double> rh_percent;    // the table's humidities, ascending
  std::vector<double> delta_phi_eV, delta_phi_se_eV;  // per humidity
  std::vector<FittedParameter> parameters;
  // Every fitted quantity's name and their covariance (row-major), Delta
  // phi first; parameters on a bound are left out.
  std::vector<std::string> covariance_names;
  std::vector<double> covariance;
  std::vector<double> predicted_uC_per_kg;  // at every reading, table order
  // A mechanics candidate's grid scatter at every reading, at the fitted
  // Delta phi (MechanicsCandidate::GridScatter): the DEM trajectory noise of
  // one grid run, which its fidelity check is judged against. Empty for a
  // charging candidate.
  std::vector<double> grid_scatter_uC_per_kg;
  double chi2 = 0.0;
  int readings = 0;
  int fitted = 0;                    // k: Delta phi values plus mechanism parameters (not on a bound, with an effect)
  // Every quantity the candidate fits, wherever it ended: the degrees of
  // freedom of its tests against the baseline, which must not jump when a
  // parameter reaches a bound (there the chi^2 reference with the nominal
  // count is conservative: the null distribution is a mixture with fewer).
  int nominal_fitted = 0;
  double aicc = 0.0, bic = 0.0;
  double p_value = 0.0;              // of chi^2 with readings - k degrees of freedom
  double lrt_p_value = 1.0;          // against the baseline (1 for the baseline)
  // The F-test of the improvement over the baseline, free of the sigma's
  // common scale (ScaleFreeImprovementPValue); 1 for the baseline.
  double f_p_value = 1.0;
  double held_out_rms_sigma = std::numeric_limits<double>::quiet_NaN();  // NaN: one mass loading only
  bool errors_from_dem = false;      // standard errors from the coupled DEM's sensitivities (ErrorsFromDemSensitivities)
  double reduced_chi2() const { return readings > fitted ? chi2 / (readings - fitted) : std::numeric_limits<double>::quiet_NaN(); }
  // The mechanisms as sub-model settings at humidity k (what the coupled DEM
  // runs in the fidelity check), each parameter a constant there.
  std::vector<dem::MechanismSetting> SettingsAt(std::size_t humidity) const;
  std::vector<std::vector<std::vector<double>>> values;  // [humidity][mechanism][parameter], natural units
};

// A cell of the residual map: the baseline's standardized residuals
// (model - reading) / sigma at one humidity, mass loading and part of the
// charging curve.
struct ResidualCell {
  double rh_percent = 0.0;
  double mass_loading_g = 0.0;
  std::string phase;                 // "start", "rise", "plateau"
  int readings = 0;
  double mean_sigma = 0.0;           // mean standardized residual
  double mean_relative = 0.0;        // mean (|model| - |reading|) / the series' largest |reading|
  double z = 0.0;                    // mean_sigma * sqrt(readings): significance of the cell
};

struct StructureTest {
  std::string name;                  // "runs in time", "trend with time", ...
  double statistic = 0.0;
  double p_value = 1.0;
  std::string meaning;
};

// A reading set aside: its standardized residual under the model the
// verdict rests on is beyond the threshold for this many readings.
struct BadReadingEntry {
  std::size_t row = 0;               // into the table's rows
  int line = 0;                      // in its file
  double rh_percent = 0.0, mass_loading_g = 0.0, time_s = 0.0;
  double q_per_m_uC_per_kg = 0.0, predicted_uC_per_kg = 0.0;
  double z = 0.0;                    // (model - reading) / (sigma x the robust scale of the residuals)
};

enum class Verdict {
  kNoMissingPhysics,  // the baseline fits within the uncertainties
  kExplained,         // a candidate is chosen (possibly with a runner-up within the AICc margin)
  kNotExplained,      // the mismatch is real, and no candidate fits within the uncertainties
};

struct DiagnosisReport {
  Verdict verdict = Verdict::kNoMissingPhysics;
  std::string headline;              // the one line a person reads first
  CandidateFit baseline;
  std::vector<CandidateFit> candidates;  // ranked by AICc, best first
  int chosen = -1;                   // into candidates (kExplained), else -1
  int attempt = -1;                  // the candidate the verdict rests on (the chosen, or the best attempt of kNotExplained)
  std::vector<int> equally_good;     // other candidates within the AICc margin of the chosen
  std::string distinguishing_measurement;  // what would tell the chosen and the equally good apart
  bool pairs_tried = false;
  std::vector<ResidualCell> residual_map;
  std::vector<StructureTest> structure;
  std::string location;              // the mismatch in words ("" when none)
  std::string reasoning;             // why the chosen model (or none)
  // Mechanisms this table could not have revealed at a typical setting:
  // their effect there, after refitting Delta phi, within the noise.
  std::vector<std::string> undetectable;
  std::vector<std::string> undetectable_reason;
  // Mechanisms the baseline would show but that could hide under the chosen
  // model (ListMaskedByChosen): its parameters would absorb them.
  std::vector<std::string> masked;
  std::vector<std::string> masked_reason;
  std::vector<std::string> lines;    // diagnosis.txt
  // How the readings were weighed (sigma per reading, those set aside).
  ReadingWeights weights;
  bool sigma_trusted = false;        // DiagnosisOptions::sigma_trusted, as run
  // The Birge ratio of the model the verdict rests on (the chosen model, or
  // the baseline) with its 95 % interval, and what it says of the quoted
  // sigma ("" when they look right).
  SigmaScale sigma_scale;
  std::string sigma_note;
  // The baseline's residuals carry structure: a structure test passed, a
  // cell of the map departs beyond chance at the Birge ratio's scale, or
  // the Birge ratio is beyond options.max_sigma_scale.
  bool baseline_structured = false;
  // Readings set aside as bad (empty with keep_all, or when they are too
  // many or neighbours in one series: then listed in bad_readings_kept),
  // and the headline the diagnosis gives with
  // every reading weighed ("" when none was set aside).
  std::vector<BadReadingEntry> bad_readings;
  std::vector<BadReadingEntry> bad_readings_kept;
  std::string bad_readings_note;     // why bad_readings_kept were kept in
  std::string with_every_reading;
  // With one packing per bed condition and sigma a median below
  // DiagnosisOptions::packing_warning_relative_sigma of |q/m|: the packings'
  // scatter, which is not in sigma, may matter ("" otherwise).
  std::string packing_warning;
};

// Throws tribo::InputError when the model has no record of one of the
// table's bed conditions.
DiagnosisReport Diagnose(const ExperimentTable& table, const ReducedChargingModel& model,
                         const DiagnosisOptions& options = {});

// The fit of `fit`'s mechanisms again, from its parameters, with
// `correction_uC_per_kg` (one per reading, table order) added to the reduced
// model's predictions: the coupled DEM's difference from the reduced model
// at `fit`'s parameters (the fidelity check's), so that the parameters come
// out as the coupled DEM's to first order (a defect correction). Scores
// against `baseline` as in Diagnose.
CandidateFit RefitWithCorrection(const ExperimentTable& table, const ReducedChargingModel& model,
                                 const CandidateFit& fit, const CandidateFit& baseline,
                                 const std::vector<double>& correction_uC_per_kg, const DiagnosisOptions& options = {});

// The coupled DEM's response to one fitted mechanism parameter of a
// corrected fit: q/m at every reading (table order) with the parameter
// moved by `step` in the fit's coordinate (log10 of the value for
// log-scale parameters), everything else held, and at the fit itself.
// Readings the parameter cannot reach (other humidities, for a parameter
// per humidity) carry the same value in both.
struct DemSensitivity {
  std::size_t parameter = 0;  // index into CandidateFit::parameters
  double step = 0.0;
  std::vector<double> shifted_uC_per_kg, at_fit_uC_per_kg;
};

// The standard errors (and two-standard-error profile ranges) of a fit
// corrected by the coupled DEM (RefitWithCorrection's result, with the
// correction it was fitted with), from the DEM's own sensitivities: the
// reduced model's Jacobian with the columns of the given parameters
// replaced by the DEM's differences. Where the reduced model is more (or
// less) sensitive to a parameter than the DEM, its errors would be too
// small (large); the profile ranges are stretched about the value by the
// same ratio of errors.
void ErrorsFromDemSensitivities(const ExperimentTable& table, const ReducedChargingModel& model,
                                const std::vector<double>& correction_uC_per_kg,
                                const std::vector<DemSensitivity>& sensitivities, CandidateFit& fit,
                                const DiagnosisOptions& options = {});

// Throws tribo::ConfigError ("WHAT: no mechanism 'x'; the library has ...")
// for a keyword no mechanism of the registry has.
void CheckMechanismKeywords(const std::vector<std::string>& keywords, const std::string& what);

// A fit's mechanism parameters ("leakage.time_constant_s at RH 50 % = 120
// +- 15; ...") and its Delta phi per humidity, in words.
std::string DescribeParameters(const CandidateFit& fit);
std::string DescribeDeltaPhi(const CandidateFit& fit);

// "no missing physics detected", "explained", "not explained by the library".
const char* VerdictName(Verdict verdict);

}  // namespace tribo::calibration
