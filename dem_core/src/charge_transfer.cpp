// Validation of the charging options.
#include "tribo/dem/charge_transfer.hpp"

#include <sstream>

namespace tribo::dem {

std::string ChargingOptions::Validate() const {
  std::ostringstream out;
  if (!std::isfinite(work_function_difference_eV))
    out << "charging.work_function_difference_eV must be finite; got " << work_function_difference_eV;
  else if (!(cutoff_distance_m > 0.0) || !std::isfinite(cutoff_distance_m))
    out << "charging.cutoff_distance_m must be > 0; got " << cutoff_distance_m;
  else if (!(acceleration >= 1.0) || !std::isfinite(acceleration))
    out << "charging.acceleration must be >= 1; got " << acceleration;
  else if (!(wall_relative_permittivity >= 1.0) || !std::isfinite(wall_relative_permittivity))
    out << "charging.wall_relative_permittivity must be >= 1; got " << wall_relative_permittivity;
  else if (!(particle_real_young_modulus_Pa > 0.0) || !std::isfinite(particle_real_young_modulus_Pa))
    out << "charging.particle_real_young_modulus_Pa must be > 0; got " << particle_real_young_modulus_Pa;
  else if (!(wall_real_young_modulus_Pa > 0.0) || !std::isfinite(wall_real_young_modulus_Pa))
    out << "charging.wall_real_young_modulus_Pa must be > 0; got " << wall_real_young_modulus_Pa;
  else if (!(area_exponent > 0.0 && area_exponent <= 1.0))
    out << "charging.area_exponent must be in (0, 1]; got " << area_exponent;
  else if (field_update_interval_steps < 1)
    out << "charging.field_update_interval_steps must be >= 1; got " << field_update_interval_steps;
  else if (!(field_refresh_charge_ratio > 1.0) || !std::isfinite(field_refresh_charge_ratio))
    out << "charging.field_refresh_charge_ratio must be > 1; got " << field_refresh_charge_ratio;
  else if (!(field_refresh_tolerance >= 0.0) || !std::isfinite(field_refresh_tolerance))
    out << "charging.field_refresh_tolerance must be >= 0; got " << field_refresh_tolerance;
  else if (charge_update_interval_steps < 1)
    out << "charging.charge_update_interval_steps must be >= 1; got " << charge_update_interval_steps;
  if (out.tellp() > 0) return out.str();
  for (std::size_t a = 0; a < mechanisms.size(); ++a) {
    if (!mechanisms[a]) return "charging.mechanisms: entry " + std::to_string(a + 1) + " is empty";
    for (std::size_t b = 0; b < a; ++b)
      if (mechanisms[b]->keyword() == mechanisms[a]->keyword())
        return "charging." + std::string(mechanisms[a]->keyword()) + " is given twice";
  }
  return {};
}

}  // namespace tribo::dem
