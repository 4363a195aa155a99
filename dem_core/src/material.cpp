// Effective contact coefficients of a material pair (paper eqs. 5-7).
#include "tribo/dem/material.hpp"

#include <cmath>
#include <sstream>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

namespace {
std::string RangeMessage(const std::string& field, const char* range, double value) {
  std::ostringstream out;
  out << field << " must be " << range << "; got " << value;
  return out.str();
}
}  // namespace

std::string Material::Validate(const std::string& name) const {
  if (!(young_modulus_Pa > 0.0) || !std::isfinite(young_modulus_Pa))
    return RangeMessage(name + ".young_modulus_Pa", "> 0", young_modulus_Pa);
  if (!(poisson_ratio >= 0.0 && poisson_ratio < 0.5))
    return RangeMessage(name + ".poisson_ratio", "in [0, 0.5)", poisson_ratio);
  if (!(density_kg_per_m3 > 0.0) || !std::isfinite(density_kg_per_m3))
    return RangeMessage(name + ".density_kg_per_m3", "> 0", density_kg_per_m3);
  return {};
}

std::string ContactLaw::Validate(const std::string& name) const {
  if (!(restitution > 0.0 && restitution <= 1.0))
    return RangeMessage(name + ".restitution", "in (0, 1]", restitution);
  if (!(friction >= 0.0) || !std::isfinite(friction))
    return RangeMessage(name + ".friction", ">= 0", friction);
  return {};
}

double EffectiveYoungModulus(const Material& a, const Material& b) {
  return 1.0 / ((1.0 - a.poisson_ratio * a.poisson_ratio) / a.young_modulus_Pa +
                (1.0 - b.poisson_ratio * b.poisson_ratio) / b.young_modulus_Pa);
}

double EffectiveShearModulus(const Material& a, const Material& b) {
  return 1.0 / (2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.young_modulus_Pa +
                2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.young_modulus_Pa);
}

double DampingRatio(double restitution) {
  if (restitution >= 1.0) return 0.0;
  const double log_e = std::log(restitution);
  return log_e / std::sqrt(log_e * log_e + kPi * kPi);
}

PairCoefficients MakePairCoefficients(const Material& a, const Material& b,
                                      const ContactLaw& law) {
  PairCoefficients c;
  c.effective_young_modulus_Pa = EffectiveYoungModulus(a, b);
  c.effective_shear_modulus_Pa = EffectiveShearModulus(a, b);
  c.damping_prefactor = 2.0 * std::sqrt(5.0 / 6.0) * std::abs(DampingRatio(law.restitution));
  c.friction = law.friction;
  c.tangential_damping_ratio =
      std::sqrt(4.0 * c.effective_shear_modulus_Pa / c.effective_young_modulus_Pa);
  return c;
}

}  // namespace tribo::dem
