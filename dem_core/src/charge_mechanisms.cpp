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

const std::vector<MechanismSpec>& MechanismRegistry() {
  static const std::vector<MechanismSpec> registry = [] {
    std::vector<MechanismSpec> r;
    r.push_back({"leakage",
                 "particle charge leakage",
                 {{"time_constant_s", 100.0, 0.1, 1e7, true, true,
                   "tau_p, experiment time: dq_i/dt = -q_i / tau_p"}},
                 [](std::span<const double> v) {
                   return std::make_shared<const ChargeLeakage>(ChargeLeakage::Options{v[0]});
                 }});
    r.push_back({"wall_relaxation",
                 "wall-charge relaxation",
                 {{"time_constant_s", 100.0, 0.1, 1e7, true, true,
                   "tau_w, experiment time: each wall patch's charge decays as exp(-t / tau_w)"}},
                 [](std::span<const double> v) {
                   return std::make_shared<const WallChargeRelaxation>(WallChargeRelaxation::Options{v[0]});
                 }});
    r.push_back({"breakdown",
                 "air breakdown",
                 {{"breakdown_field_V_per_m", 3.0e6, 1e4, 3e7, true, true,
                   "E_bd: cap on a particle's surface field (own charge and image)"}},
                 [](std::span<const double> v) {
                   return std::make_shared<const AirBreakdown>(AirBreakdown::Options{v[0]});
                 }});
    r.push_back({"initial_charge",
                 "initial charge from handling",
                 {{"q_per_m_uC_per_kg", 0.0, -1000.0, 1000.0, false, false,
                   "(q/m)_0, the particles' mean charge per mass when the vibration starts"},
                  {"relative_spread", 0.0, 0.0, 10.0, false, false,
                   "standard deviation of q_i / (m_i (q/m)_0) between particles", false},
                  {"seed", 1.0, 0.0, 9007199254740992.0, false, false, "seed of the spread (an integer)", false}},
                 [](std::span<const double> v) {
                   return std::make_shared<const InitialCharge>(
                       InitialCharge::Options{v[0], v[1], static_cast<std::uint64_t>(v[2])});
                 }});
    r.push_back({"wall_adhesion",
                 "wall adhesion",
                 {{"hold_force_ratio", 1.0, 0.0, 1e6, false, true,
                   "a particle touching a wall is held when its image force is at least this many times its weight"}},
                 [](std::span<const double> v) {
                   return std::make_shared<const WallAdhesion>(WallAdhesion::Options{v[0]});
                 }});
    r.push_back({"new_area_only",
                 "charge on new contact area only",
                 {},
                 [](std::span<const double>) { return std::make_shared<const NewAreaOnly>(); }});
    r.push_back({"rough_contact",
                 "rough-contact area law",
                 {{"overlap_exponent", 1.5, 0.5, 3.0, false, false,
                   "gamma: A = pi r delta (delta / delta_ref)^(gamma - 1), 1 is Hertz, 3/2 area proportional to load"},
                  {"reference_overlap_m", 1.0e-6, 1e-9, 1e-3, false, true,
                   "delta_ref: the real overlap where the law meets Hertz", false}},
                 [](std::span<const double> v) {
                   return std::make_shared<const RoughContactArea>(RoughContactArea::Options{v[0], v[1]});
                 }});
    r.push_back({"wall_contamination",
                 "wall contamination by polymer transfer",
                 {{"coated_fraction", 0.5, 0.0, 1.0, false, false,
                   "f_c: Delta phi of a fully coated wall patch is (1 - f_c) Delta phi"},
                  {"impacts_scale", 1e4, 1.0, 1e12, false, true,
                   "n_c: experiment impacts on a patch that coat it by 1 - 1/e of f_c"}},
                 [](std::span<const double> v) {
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
