// Validation of the charging options and the direct-summation field of the
// particle charges (the reference solver).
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
  return out.str();
}

Vec3 PointChargeField_V_per_m(std::span<const Vec3> position_m, std::span<const double> charge_C,
                              const Vec3& x, std::size_t skip_a, std::size_t skip_b) {
  Vec3 e = Vec3::Zero();
  for (std::size_t k = 0; k < position_m.size(); ++k) {
    if (k == skip_a || k == skip_b || charge_C[k] == 0.0) continue;
    const Vec3 d = x - position_m[k];
    const double r2 = d.squaredNorm();
    e += (charge_C[k] / (r2 * std::sqrt(r2))) * d;
  }
  return e / (4.0 * kPi * kVacuumPermittivity_F_per_m);
}

}  // namespace tribo::dem
