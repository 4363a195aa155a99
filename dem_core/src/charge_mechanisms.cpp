// The charge sub-models of DESIGN.md sec. 2.6, their registry and the
// humidity laws of their parameters.
#include "tribo/dem/charge_mechanisms.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::dem {

namespace {

// splitmix64: a well-mixed 64-bit hash, so each particle's draw depends on
// (seed, id) alone.
std::uint64_t Mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

double UnitInterval(std::uint64_t bits) {  // in (0, 1)
  return (static_cast<double>(bits >> 11) + 0.5) * 0x1.0p-53;
}

std::string Number(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

}  // namespace

double AirBreakdown::ParticleChargeLimit_C(double radius_m, double image_factor) const {
  return options_.breakdown_field_V_per_m * 4.0 * kPi * kVacuumPermittivity_F_per_m * radius_m * radius_m /
         (1.0 + image_factor);
}

double InitialCharge::InitialCharge_C(std::uint64_t id, double mass_kg) const {
  const double mean = 1e-6 * options_.q_per_m_uC_per_kg * mass_kg;
  if (options_.relative_spread == 0.0) return mean;
  const std::uint64_t a = Mix(options_.seed * 0xd1b54a32d192ed03ull ^ Mix(id));
  const double u1 = UnitInterval(a), u2 = UnitInterval(Mix(a));
  const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);  // Box-Muller
  return mean * (1.0 + options_.relative_spread * z);
}

bool WallAdhesion::HeldOnWall(double q, double r, double m, double g, double beta) const {
  const double image_force_N = beta * q * q / (16.0 * kPi * kVacuumPermittivity_F_per_m * r * r);
  return image_force_N >= options_.hold_force_ratio * m * g;
}

double WallContamination::WallPotentialFactor(double n) const {
  return 1.0 - options_.coated_fraction * (1.0 - std::exp(-n / options_.impacts_scale));
}

ChargeMechanisms::ChargeMechanisms(ChargeSubModels models) : models_(std::move(models)) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (const auto& m : models_) {
    particle_decay_rate_ += m->ParticleDecayRate_per_s();
    wall_decay_rate_ += m->WallDecayRate_per_s();
    // Probes for the hooks a sub-model overrides (pure functions whose
    // neutral values are known), so the commit skips the others.
    has_limit_ = has_limit_ || m->ParticleChargeLimit_C(1e-3, 0.5) < kInf;
    has_potential_factor_ = has_potential_factor_ || m->WallPotentialFactor(1e300) != 1.0;
    has_initial_charge_ = has_initial_charge_ || m->InitialCharge_C(0, 1.0) != 0.0 || m->InitialCharge_C(1, 1.0) != 0.0;
    has_hold_ = has_hold_ || m->HeldOnWall(1.0, 1e-3, 1e-9, 9.81, 1.0);
    m->ApplyAreaLaw(area_law_);
  }
}

double ChargeMechanisms::ParticleChargeLimit_C(double radius_m, double image_factor) const {
  double limit = std::numeric_limits<double>::infinity();
  for (const auto& m : models_) limit = std::min(limit, m->ParticleChargeLimit_C(radius_m, image_factor));
  return limit;
}

double ChargeMechanisms::WallPotentialFactor(double patch_impacts) const {
  double f = 1.0;
  for (const auto& m : models_) f *= m->WallPotentialFactor(patch_impacts);
  return f;
}

double ChargeMechanisms::InitialCharge_C(std::uint64_t id, double mass_kg) const {
  double q = 0.0;
  for (const auto& m : models_) q += m->InitialCharge_C(id, mass_kg);
  return q;
}

bool ChargeMechanisms::HeldOnWall(double q, double r, double m, double g, double beta) const {
  for (const auto& model : models_)
    if (model->HeldOnWall(q, r, m, g, beta)) return true;
  return false;
}

// ----- Registry ---------------------------------------------------------------

// Every field of an entry is filled in (MechanismSpec, MechanismParameter):
// the diagnosis reads its linearity, no-effect limits, search ranges and
// prose from here, and the registry test checks that none is left out.
const std::vector<MechanismSpec>& MechanismRegistry() {
  static const std::vector<MechanismSpec> registry = [] {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    std::vector<MechanismSpec> r;
    r.push_back({.keyword = "leakage",
                 .title = "particle charge leakage",
                 .linearity = Linearity::kLinear,
                 .signature = "charge leaks off the particles in proportion to their charge (surface conduction of "
                              "adsorbed water), so |q/m| levels off below the baseline's plateau by a fraction that "
                              "changes little with mass loading, and faster where the air is wetter",
                 .physics = "surface conduction through adsorbed water carries each particle's charge away: "
                            "dq_i/dt = -q_i / tau_p(RH)",
                 .parameters = {{.name = "time_constant_s",
                                 .default_value = 100.0,
                                 .min_value = 0.1,
                                 .max_value = 1e7,
                                 .humidity_dependent = true,
                                 .log_scale = true,
                                 .meaning = "tau_p, experiment time: dq_i/dt = -q_i / tau_p",
                                 .no_effect_value = kInf}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const ChargeLeakage>(ChargeLeakage::Options{v[0]});
                 }});
    r.push_back({.keyword = "wall_relaxation",
                 .title = "wall-charge relaxation",
                 .linearity = Linearity::kLinear,
                 .signature = "the glass loses its charge to the mount, which weakens the counter-field that slows "
                              "the charging: the late |q/m| grows above the baseline's plateau",
                 .physics = "the glass's surface conduction carries each wall patch's charge to the grounded mount: "
                            "it decays as exp(-t / tau_w)",
                 .parameters = {{.name = "time_constant_s",
                                 .default_value = 100.0,
                                 .min_value = 0.1,
                                 .max_value = 1e7,
                                 .humidity_dependent = true,
                                 .log_scale = true,
                                 .meaning = "tau_w, experiment time: each wall patch's charge decays as exp(-t / tau_w)",
                                 .no_effect_value = kInf}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const WallChargeRelaxation>(WallChargeRelaxation::Options{v[0]});
                 }});
    r.push_back({.keyword = "breakdown",
                 .title = "air breakdown",
                 .linearity = Linearity::kNonlinear,  // the cap does not scale with Delta phi
                 .signature = "the gas breaks down at the surface of a strongly charged sphere, which caps its "
                              "charge: the strongest charging (dry air, small beds) is flattened most",
                 .physics = "the gas breaks down where a sphere's surface field (own charge with its wall image) "
                            "reaches E_bd: |q_i| <= 4 pi eps0 r_i^2 E_bd / (1 + beta)",
                 .parameters = {{.name = "breakdown_field_V_per_m",
                                 .default_value = 3.0e6,
                                 .min_value = 1e4,
                                 .max_value = 3e7,
                                 .humidity_dependent = true,
                                 .log_scale = true,
                                 .meaning = "E_bd: cap on a particle's surface field (own charge and image)",
                                 .no_effect_value = kInf}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const AirBreakdown>(AirBreakdown::Options{v[0]});
                 }});
    r.push_back({.keyword = "initial_charge",
                 .title = "initial charge from handling",
                 .linearity = Linearity::kLinear,  // affine: Delta phi's response plus (q/m)_0's
                 .signature = "the particles carried charge from handling when the vibration started: the readings "
                              "differ from the baseline most at the start, and the difference fades as the contacts "
                              "charge them",
                 .physics = "charge from handling before the vibration: q_i = m_i (q/m)_0 (1 + s z_i), z_i a "
                            "standard normal per particle",
                 .parameters = {{.name = "q_per_m_uC_per_kg",
                                 .default_value = 0.0,
                                 .min_value = -1000.0,
                                 .max_value = 1000.0,
                                 .meaning = "(q/m)_0, the particles' mean charge per mass when the vibration starts",
                                 .no_effect_value = 0.0,
                                 .linear_response = true,
                                 .typical_fraction_of_largest_reading = 0.1},
                                {.name = "relative_spread",
                                 .default_value = 0.0,
                                 .min_value = 0.0,
                                 .max_value = 10.0,
                                 .meaning = "standard deviation of q_i / (m_i (q/m)_0) between particles",
                                 .fitted = false,
                                 .no_effect_value = 0.0},
                                {.name = "seed",
                                 .default_value = 1.0,
                                 .min_value = 0.0,
                                 .max_value = 9007199254740992.0,
                                 .meaning = "seed of the spread (an integer)",
                                 .fitted = false,
                                 .no_effect_value = 1.0}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const InitialCharge>(
                       InitialCharge::Options{v[0], v[1], static_cast<std::uint64_t>(v[2])});
                 }});
    r.push_back({.keyword = "wall_adhesion",
                 .title = "wall adhesion",
                 .linearity = Linearity::kNonlinear,  // a sphere is held or not: a threshold on its charge
                 .signature = "spheres held on the glass by their image force are not collected by the Faraday cup, "
                              "so the collected |q/m| falls below the bed's, most where many spheres touch the wall",
                 .physics = "a sphere touching a wall at the measurement is held by its image force "
                            "beta q^2 / (16 pi eps0 r^2) when that reaches hold_force_ratio m g, and is not collected",
                 .parameters = {{.name = "hold_force_ratio",
                                 .default_value = 1.0,
                                 .min_value = 0.0,
                                 .max_value = 1e6,
                                 .log_scale = true,
                                 .meaning = "a particle touching a wall is held when its image force is at least "
                                            "this many times its weight",
                                 .no_effect_value = kInf,
                                 // below 1e-3 of the weight every touching sphere is held alike
                                 .diagnosis_min_value = 1e-3}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const WallAdhesion>(WallAdhesion::Options{v[0]});
                 }});
    r.push_back({.keyword = "new_area_only",
                 .title = "charge on new contact area only",
                 .linearity = Linearity::kLinear,
                 .signature = "a contact charges only on area beyond the largest it had, so repeated loading of the "
                              "same contact adds nothing: the charging slows where contacts breathe",
                 .physics = "a contact moves charge only on area beyond the largest it has reached, not on every "
                            "growth (the paper's form); no parameter, so no limit short of leaving it out",
                 .exclusive_group = "area law",
                 .parameters = {},
                 .make = [](std::span<const double>) { return std::make_shared<const NewAreaOnly>(); }});
    r.push_back({.keyword = "rough_contact",
                 .title = "rough-contact area law",
                 .linearity = Linearity::kLinear,
                 .signature = "the charging area grows with the overlap faster than Hertz's (area in proportion to "
                              "load), so hard impacts charge more than soft ones: q/m scales differently between mass "
                              "loadings",
                 .physics = "a rough or plastic contact's charging area grows as pi r delta (delta / delta_ref)^(gamma "
                            "- 1) instead of Hertz's pi r delta",
                 .exclusive_group = "area law",
                 .parameters = {{.name = "overlap_exponent",
                                 .default_value = 1.5,
                                 .min_value = 0.5,
                                 .max_value = 3.0,
                                 .meaning = "gamma: A = pi r delta (delta / delta_ref)^(gamma - 1), 1 is Hertz, 3/2 "
                                            "area proportional to load",
                                 .no_effect_value = 1.0},
                                {.name = "reference_overlap_m",
                                 .default_value = 1.0e-6,
                                 .min_value = 1e-9,
                                 .max_value = 1e-3,
                                 .log_scale = true,
                                 .meaning = "delta_ref: the real overlap where the law meets Hertz",
                                 .fitted = false,
                                 .no_effect_value = 1.0e-6}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const RoughContactArea>(RoughContactArea::Options{v[0], v[1]});
                 }});
    r.push_back({.keyword = "wall_contamination",
                 .title = "wall contamination by polymer transfer",
                 .linearity = Linearity::kLinear,  // a factor on Delta phi set by the impact counts alone
                 .signature = "polymer transferred to the glass lowers the wall's effective Delta phi as it is struck, "
                              "so the charging slows with the impacts: the plateau falls below the baseline, more in "
                              "beds that strike the wall more often",
                 .physics = "polymer transferred to the glass coats it where it is struck: Delta phi_eff = Delta phi "
                            "(1 - f_c (1 - exp(-n / n_c))), n the impacts a wall patch has taken",
                 .parameters = {{.name = "coated_fraction",
                                 .default_value = 0.5,
                                 .min_value = 0.0,
                                 .max_value = 1.0,
                                 .meaning = "f_c: Delta phi of a fully coated wall patch is (1 - f_c) Delta phi",
                                 .no_effect_value = 0.0},
                                {.name = "impacts_scale",
                                 .default_value = 1e4,
                                 .min_value = 1.0,
                                 .max_value = 1e12,
                                 .log_scale = true,
                                 .meaning = "n_c: experiment impacts on a patch that coat it by 1 - 1/e of f_c",
                                 .no_effect_value = kInf}},
                 .make = [](std::span<const double> v) {
                   return std::make_shared<const WallContamination>(WallContamination::Options{v[0], v[1]});
                 }});
    return r;
  }();
  return registry;
}

const MechanismSpec* FindMechanism(std::string_view keyword) {
  for (const auto& spec : MechanismRegistry())
    if (spec.keyword == keyword) return &spec;
  return nullptr;
}

// ----- Humidity laws ------------------------------------------------------------

HumidityDependent HumidityDependent::Constant(double value) {
  HumidityDependent h;
  h.value_ = value;
  return h;
}

HumidityDependent HumidityDependent::Exponential(double value_at_0, double rh_scale_percent) {
  HumidityDependent h;
  h.kind_ = Kind::kExponential;
  h.value_ = value_at_0;
  h.rh_scale_percent_ = rh_scale_percent;
  return h;
}

HumidityDependent HumidityDependent::Table(std::vector<double> rh_percent, std::vector<double> values) {
  HumidityDependent h;
  h.kind_ = Kind::kTable;
  h.rh_percent_ = std::move(rh_percent);
  h.values_ = std::move(values);
  return h;
}

double HumidityDependent::At(double rh) const {
  switch (kind_) {
    case Kind::kConstant:
      return value_;
    case Kind::kExponential:
      return value_ * std::exp(-rh / rh_scale_percent_);
    case Kind::kTable: {
      const auto& x = rh_percent_;
      if (x.size() == 1 && rh == x[0]) return values_[0];
      if (x.empty() || rh < x.front() || rh > x.back())
        throw ConfigError("a mechanism parameter's table covers RH " + Number(x.empty() ? 0 : x.front()) + "-" +
                          Number(x.empty() ? 0 : x.back()) + " %; the run is at " + Number(rh) + " %");
      const auto it = std::upper_bound(x.begin(), x.end(), rh);
      if (it == x.end()) return values_.back();
      const std::size_t k = static_cast<std::size_t>(it - x.begin());
      const double w = (rh - x[k - 1]) / (x[k] - x[k - 1]);
      return (1.0 - w) * values_[k - 1] + w * values_[k];
    }
  }
  return value_;
}

std::string HumidityDependent::Describe() const {
  switch (kind_) {
    case Kind::kConstant:
      return Number(value_);
    case Kind::kExponential:
      return Number(value_) + " exp(-RH/" + Number(rh_scale_percent_) + " %)";
    case Kind::kTable:
      return "table over RH " + Number(rh_percent_.front()) + "-" + Number(rh_percent_.back()) + " %";
  }
  return {};
}

double HumidityDependent::Min() const {
  switch (kind_) {
    case Kind::kConstant:
      return value_;
    case Kind::kExponential:
      return std::min(value_, At(100.0));
    case Kind::kTable:
      return *std::min_element(values_.begin(), values_.end());
  }
  return value_;
}

double HumidityDependent::Max() const {
  switch (kind_) {
    case Kind::kConstant:
      return value_;
    case Kind::kExponential:
      return std::max(value_, At(100.0));
    case Kind::kTable:
      return *std::max_element(values_.begin(), values_.end());
  }
  return value_;
}

std::string ValidateMechanismSetting(const MechanismSetting& s) {
  const MechanismSpec* spec = FindMechanism(s.keyword);
  if (!spec) {
    std::string known;
    for (const auto& m : MechanismRegistry()) known += (known.empty() ? "" : ", ") + m.keyword;
    return "unknown charge mechanism '" + s.keyword + "'; known: " + known;
  }
  if (s.parameters.size() != spec->parameters.size())
    return "charging." + s.keyword + " needs " + std::to_string(spec->parameters.size()) + " parameters; got " +
           std::to_string(s.parameters.size());
  for (std::size_t k = 0; k < spec->parameters.size(); ++k) {
    const MechanismParameter& p = spec->parameters[k];
    const HumidityDependent& law = s.parameters[k];
    if (!p.humidity_dependent && !law.is_constant())
      return "charging." + s.keyword + "." + p.name + " must be one number (it does not depend on humidity); got " +
             law.Describe();
    for (const double v : {law.Min(), law.Max()}) {
      if (!(v >= p.min_value && v <= p.max_value)) {
        std::ostringstream out;
        out << "charging." << s.keyword << "." << p.name << " must be in [" << p.min_value << ", " << p.max_value
            << "] (" << p.meaning << "); got " << v;
        if (!law.is_constant()) out << " (from " << law.Describe() << ")";
        return out.str();
      }
    }
  }
  return {};
}

ChargeSubModels MakeSubModels(std::span<const MechanismSetting> settings, double rh_percent) {
  ChargeSubModels models;
  for (const MechanismSetting& s : settings) {
    if (const std::string m = ValidateMechanismSetting(s); !m.empty()) throw ConfigError(m);
    std::vector<double> values;
    for (const auto& law : s.parameters) values.push_back(law.At(rh_percent));
    models.push_back(FindMechanism(s.keyword)->make(values));
  }
  return models;
}

}  // namespace tribo::dem
