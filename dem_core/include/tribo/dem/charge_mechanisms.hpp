// Physics the baseline charging model leaves out (DESIGN.md sec. 2.6), as
// charge sub-models by role: each is written once here and called by the
// DEM's charge commit (Simulation) and by the calibration's reduced model.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace tribo::dem {

// How the contact area that moves charge follows the overlap (the area role).
// Evaluated inline in the contact loops, so it is a plain struct, not a
// virtual sub-model; the "new_area_only" and "rough_contact" mechanisms set it.
struct ContactAreaLaw {
  // Move charge only on area beyond the largest reached so far in the
  // contact (DESIGN.md 2.2) instead of on every growth (the paper's form).
  bool only_new_area = false;
  // A = pi r* delta_r (delta_r / reference_overlap_m)^(overlap_exponent - 1)
  // with delta_r the real overlap (c_A times the softened one): 1 is Hertz's
  // A = pi r* delta; 3/2 is a rough contact whose real area is proportional
  // to the load (Greenwood-Williamson: F ~ delta^(3/2)). In [0.5, 3].
  double overlap_exponent = 1.0;
  double reference_overlap_m = 1.0e-6;  // where the law meets Hertz, > 0

  bool IsHertz() const { return overlap_exponent == 1.0; }
  // The charging area of a contact of effective radius r and softened
  // overlap delta, in softened units (the commit multiplies by c_A):
  // pi r delta (c_A delta / reference)^(exponent - 1).
  double Area_m2(double effective_radius_m, double overlap_m, double area_correction) const {
    const double hertz = 3.14159265358979323846 * effective_radius_m * overlap_m;
    if (IsHertz() || overlap_m <= 0.0) return hertz;
    return hertz * std::pow(area_correction * overlap_m / reference_overlap_m, overlap_exponent - 1.0);
  }
};

// Times are experiment times: a process with time constant tau runs with
// tau / alpha in simulated time, because every charge process is
// accelerated by alpha alike (DESIGN.md 2.2; dem::ChargeRelaxation).

// A charge sub-model: the hooks the charge commit calls. Each mechanism
// overrides the hooks of its role and leaves the rest neutral. Sub-models are
// immutable and shared (std::shared_ptr<const ChargeSubModel>), so options
// structs that hold them stay cheap to copy.
class ChargeSubModel {
 public:
  virtual ~ChargeSubModel() = default;
  virtual std::string_view keyword() const = 0;

  // Rate 1/tau_p (per second of experiment time) at which every particle's
  // charge decays: dq_i/dt = -q_i / tau_p. 0: none.
  virtual double ParticleDecayRate_per_s() const { return 0.0; }
  // Rate 1/tau_w at which every wall patch's charge decays to the grounded mount.
  virtual double WallDecayRate_per_s() const { return 0.0; }
  // The largest |q| a particle of radius r may carry (its own surface field
  // with its wall image, (1 + beta) |q| / (4 pi eps0 r^2), at the cap).
  virtual double ParticleChargeLimit_C(double /*radius_m*/, double /*image_factor*/) const {
    return std::numeric_limits<double>::infinity();
  }
  // Factor on Delta phi of a wall contact on a patch that has taken
  // `patch_impacts` impacts of experiment time before it (alpha times the
  // simulated impacts: each simulated impact stands for alpha real ones).
  virtual double WallPotentialFactor(double /*patch_impacts*/) const { return 1.0; }
  // Charge of particle `id` (of mass m) when the vibration starts; a pure
  // function of the id, so the DEM and a replay agree whatever the order.
  virtual double InitialCharge_C(std::uint64_t /*id*/, double /*mass_kg*/) const { return 0.0; }
  // Whether a particle touching a wall at the measurement stays there
  // instead of reaching the Faraday cup.
  virtual bool HeldOnWall(double /*charge_C*/, double /*radius_m*/, double /*mass_kg*/, double /*gravity_m_per_s2*/,
                          double /*image_factor*/) const {
    return false;
  }
  // Changes the contact-area law (the area role).
  virtual void ApplyAreaLaw(ContactAreaLaw& /*law*/) const {}
};

using ChargeSubModels = std::vector<std::shared_ptr<const ChargeSubModel>>;

// 1. Particle charge leakage by surface conduction through adsorbed water.
class ChargeLeakage final : public ChargeSubModel {
 public:
  struct Options {
    double time_constant_s = 100.0;  // tau_p, experiment time, in [0.1, 1e7]
  };
  explicit ChargeLeakage(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "leakage"; }
  double ParticleDecayRate_per_s() const override { return 1.0 / options_.time_constant_s; }

 private:
  Options options_;
};

// 2. Wall-charge relaxation: the glass's surface conduction carries each
// patch's charge to the grounded mount.
class WallChargeRelaxation final : public ChargeSubModel {
 public:
  struct Options {
    double time_constant_s = 100.0;  // tau_w, experiment time, in [0.1, 1e7]
  };
  explicit WallChargeRelaxation(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "wall_relaxation"; }
  double WallDecayRate_per_s() const override { return 1.0 / options_.time_constant_s; }

 private:
  Options options_;
};

// 3. Air breakdown: a particle's surface field (own charge with its image)
// is capped at E_bd; the charge beyond the cap is lost to the gas.
class AirBreakdown final : public ChargeSubModel {
 public:
  struct Options {
    double breakdown_field_V_per_m = 3.0e6;  // E_bd, in [1e4, 3e7]
  };
  explicit AirBreakdown(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "breakdown"; }
  // q_max = E_bd 4 pi eps0 r^2 / (1 + beta).
  double ParticleChargeLimit_C(double radius_m, double image_factor) const override;

 private:
  Options options_;
};

// The breakdown cap applied to one sphere's charge q: the charge it keeps,
// |kept| <= limit_C (ChargeMechanisms::ParticleChargeLimit_C); q - kept is
// lost to the gas (ChargeLedger::discharged_C). Branch-free, so that the
// reduced model's side-by-side replays vectorize.
inline double ChargeKeptUnderCap_C(double q_C, double limit_C) { return std::clamp(q_C, -limit_C, limit_C); }

// 4. Charge from handling before the vibration: q_i = m_i (q/m)_0 (1 + s z_i)
// with z_i a standard normal drawn from (seed, id).
class InitialCharge final : public ChargeSubModel {
 public:
  struct Options {
    double q_per_m_uC_per_kg = 0.0;  // (q/m)_0, mean over particles, in [-1000, 1000]
    double relative_spread = 0.0;    // s, standard deviation over the mean, in [0, 10]
    std::uint64_t seed = 1;
  };
  explicit InitialCharge(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "initial_charge"; }
  double InitialCharge_C(std::uint64_t id, double mass_kg) const override;

 private:
  Options options_;
};

// 5. Wall adhesion: a particle touching a wall at the measurement is held by
// its image force beta q^2 / (16 pi eps0 r^2) when that is at least
// hold_force_ratio times its weight m g, and is then not collected. Ratio 0
// holds every particle touching a wall.
class WallAdhesion final : public ChargeSubModel {
 public:
  struct Options {
    double hold_force_ratio = 1.0;  // in [0, 1e6]
  };
  explicit WallAdhesion(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "wall_adhesion"; }
  bool HeldOnWall(double charge_C, double radius_m, double mass_kg, double gravity_m_per_s2,
                  double image_factor) const override;

 private:
  Options options_;
};

// 6a. Charge only on new contact area (the area role).
class NewAreaOnly final : public ChargeSubModel {
 public:
  std::string_view keyword() const override { return "new_area_only"; }
  void ApplyAreaLaw(ContactAreaLaw& law) const override { law.only_new_area = true; }
};

// 6b. A rough (or plastic) contact whose charging area grows as a power of
// the overlap other than Hertz's (ContactAreaLaw::overlap_exponent).
class RoughContactArea final : public ChargeSubModel {
 public:
  struct Options {
    double overlap_exponent = 1.5;        // gamma, in [0.5, 3]
    double reference_overlap_m = 1.0e-6;  // in [1e-9, 1e-3]
  };
  explicit RoughContactArea(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "rough_contact"; }
  void ApplyAreaLaw(ContactAreaLaw& law) const override {
    law.overlap_exponent = options_.overlap_exponent;
    law.reference_overlap_m = options_.reference_overlap_m;
  }

 private:
  Options options_;
};

// 7. Wall contamination by polymer transfer: the glass is coated where it
// is struck, Delta phi_eff = Delta phi (1 - f_c (1 - exp(-n / n_c))) with n
// the impacts the patch has taken (experiment impacts).
class WallContamination final : public ChargeSubModel {
 public:
  struct Options {
    double coated_fraction = 0.5;  // f_c, in [0, 1]
    double impacts_scale = 1e4;    // n_c, experiment impacts per patch, in [1, 1e12]
  };
  explicit WallContamination(const Options& o) : options_(o) {}
  std::string_view keyword() const override { return "wall_contamination"; }
  double WallPotentialFactor(double patch_impacts) const override;

 private:
  Options options_;
};

// The active sub-models of a run, folded into the values the charge commit
// uses (sums of rates, the smallest cap, the product of potential factors).
class ChargeMechanisms {
 public:
  ChargeMechanisms() = default;
  explicit ChargeMechanisms(ChargeSubModels models);

  bool empty() const { return models_.empty(); }
  const ChargeSubModels& models() const { return models_; }
  double particle_decay_rate_per_s() const { return particle_decay_rate_; }
  double wall_decay_rate_per_s() const { return wall_decay_rate_; }
  bool has_charge_limit() const { return has_limit_; }
  bool has_wall_potential_factor() const { return has_potential_factor_; }
  bool has_initial_charge() const { return has_initial_charge_; }
  bool has_wall_hold() const { return has_hold_; }
  const ContactAreaLaw& area_law() const { return area_law_; }

  double ParticleChargeLimit_C(double radius_m, double image_factor) const;
  double WallPotentialFactor(double patch_impacts) const;
  double InitialCharge_C(std::uint64_t id, double mass_kg) const;
  bool HeldOnWall(double charge_C, double radius_m, double mass_kg, double gravity_m_per_s2,
                  double image_factor) const;

 private:
  ChargeSubModels models_;
  double particle_decay_rate_ = 0.0, wall_decay_rate_ = 0.0;
  bool has_limit_ = false, has_potential_factor_ = false, has_initial_charge_ = false, has_hold_ = false;
  ContactAreaLaw area_law_;
};

// Where the charge has gone: Sigma particle + Sigma wall + the losses =
// initial (the charges handed to the particles when the vibration started).
struct ChargeLedger {
  double initial_C = 0.0;     // from InitialCharge
  double leaked_C = 0.0;      // particle charge conducted away (ChargeLeakage)
  double wall_relaxed_C = 0.0;  // wall charge conducted to the mount (WallChargeRelaxation)
  double discharged_C = 0.0;  // lost to the gas beyond the breakdown cap (AirBreakdown)
  double grounded_C = 0.0;    // deposited on a grounded wall (ChargingOptions::grounded_wall)
  double Lost_C() const { return leaked_C + wall_relaxed_C + discharged_C + grounded_C; }
};

// ----- The registry: config keywords, parameters with units and bounds ------
//
// One table maps each mechanism's keyword to its parameters, a factory and
// everything else a user of the mechanism needs to know about it: whether a
// replay is linear in Delta phi, its no-effect limit, its prose. To add a
// mechanism: write its ChargeSubModel above, then add an entry to
// MechanismRegistry() in charge_mechanisms.cpp, filling in every field
// (the registry test fails on one left unstated); the config reader, the
// reduced model and the diagnosis take all they need from it and do not
// branch on its keyword.

struct MechanismParameter {
  std::string name;           // config key, its unit in the name: "time_constant_s"
  double default_value = 0.0;
  double min_value = 0.0;     // allowed range, inclusive
  double max_value = 0.0;
  bool humidity_dependent = false;  // may be given per humidity (a law or a table)
  bool log_scale = false;     // spans decades: fitted in log
  std::string meaning;        // one line for messages and the README
  // The diagnosis fits it; else it holds it at its default (a seed, a spread
  // that leaves the mean q/m alone, a scale the fit cannot tell from another).
  bool fitted = true;
  // Its no-effect limit: the value at which the sub-model does nothing (the
  // other parameters at theirs), so that a fit reaching it says "absent".
  // May be +-infinity (a time constant or a field beyond reach); a parameter
  // that does not matter there (a seed, a reference overlap) gives its
  // default. NaN: not stated, which the registry test rejects.
  double no_effect_value = std::numeric_limits<double>::quiet_NaN();
  // q/m is linear in it through a response of its own, added to that of
  // Delta phi (a charge per mass at the start): where the mechanism is linear
  // in Delta phi, the diagnosis solves it in closed form together with
  // Delta phi (variable projection) instead of searching it. At most one per
  // candidate is so solved; with more, the candidate is searched in full.
  bool linear_response = false;
  // The smallest value the diagnosis searches (the range is
  // [max(min_value, this), max_value]): below it the readings cannot tell
  // values apart. -infinity: from min_value.
  double diagnosis_min_value = -std::numeric_limits<double>::infinity();
  // The typical setting at which the diagnosis asks whether a table could
  // have revealed the mechanism at all: when not 0, this fraction of the
  // table's largest reading, with its sign (a charge per mass); else
  // default_value.
  double typical_fraction_of_largest_reading = 0.0;
};

// Whether q/m of a replay on frozen mechanics (DESIGN.md sec. 3, the
// reduced model) is linear in Delta phi with the mechanism on.
enum class Linearity {
  kUnstated,   // not filled in: the registry test rejects it
  kLinear,     // linear (affine with a linear_response parameter)
  kNonlinear,  // a cap or a threshold on the charge: Delta phi is searched
};

struct MechanismSpec {
  std::string keyword;  // "leakage": the config table [charging.leakage]
  std::string title;    // "particle charge leakage"
  Linearity linearity = Linearity::kUnstated;
  // What it does to q/m(t), the sentence the diagnosis's reasoning gives for
  // choosing it: starts in lower case, no final stop.
  std::string signature;
  // Its physical basis in one line, with the law it adds.
  std::string physics;
  // Mechanisms of one non-empty group replace the same law ("area law": the
  // contact-area law), so the diagnosis never pairs two of them.
  std::string exclusive_group = {};
  std::vector<MechanismParameter> parameters;
  // Builds the sub-model from one value per parameter (in the order above, checked).
  std::function<std::shared_ptr<const ChargeSubModel>(std::span<const double>)> make;
};

const std::vector<MechanismSpec>& MechanismRegistry();
// nullptr when no mechanism has this keyword.
const MechanismSpec* FindMechanism(std::string_view keyword);

// A parameter that may depend on the relative humidity: a constant, the law
// value_0 exp(-RH / RH_0), or a table interpolated linearly in RH between
// its points (At throws ConfigError for an RH beyond its ends).
class HumidityDependent {
 public:
  HumidityDependent() = default;
  static HumidityDependent Constant(double value);
  static HumidityDependent Exponential(double value_at_0, double rh_scale_percent);
  static HumidityDependent Table(std::vector<double> rh_percent, std::vector<double> values);
  double At(double rh_percent) const;
  bool is_constant() const { return kind_ == Kind::kConstant; }
  // "100", "500 exp(-RH/30 %)" or "table over RH 10-90 %".
  std::string Describe() const;
  // The extreme values it takes over RH in [0, 100] (for bound checks).
  double Min() const;
  double Max() const;

 private:
  enum class Kind { kConstant, kExponential, kTable };
  Kind kind_ = Kind::kConstant;
  double value_ = 0.0, rh_scale_percent_ = 0.0;
  std::vector<double> rh_percent_, values_;
};

// A mechanism as a config gives it: its keyword and a law per parameter.
struct MechanismSetting {
  std::string keyword;
  std::vector<HumidityDependent> parameters;  // one per MechanismSpec::parameters
};

// Empty when every value the setting can take over RH 0-100 % lies in its
// parameter's range; else "charging.<keyword>.<name> must be in [a, b]; got v".
std::string ValidateMechanismSetting(const MechanismSetting& setting);
// The sub-models of these settings at one relative humidity (throws
// ConfigError for an unknown keyword or a value out of range).
ChargeSubModels MakeSubModels(std::span<const MechanismSetting> settings, double rh_percent);

}  // namespace tribo::dem
