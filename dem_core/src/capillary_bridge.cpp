// The liquid bridge of capillary_bridge.hpp: Kelvin radius, onset humidity,
// and the constants of a bridge formed at contact.
#include "tribo/dem/capillary_bridge.hpp"

#include <limits>
#include <sstream>

namespace tribo::dem {
namespace {

std::string OutOfRange(const char* field, const char* range, double value) {
  std::ostringstream s;
  s << "contact.capillary." << field << " must be in " << range << "; got " << value;
  return s.str();
}

}  // namespace

std::string CapillaryOptions::Validate() const {
  if (!(surface_tension_N_per_m > 0.0 && surface_tension_N_per_m <= 1.0))
    return OutOfRange("surface_tension_N_per_m", "(0, 1]", surface_tension_N_per_m);
  if (!(molar_volume_m3_per_mol > 0.0 && molar_volume_m3_per_mol <= 1e-3))
    return OutOfRange("molar_volume_m3_per_mol", "(0, 1e-3]", molar_volume_m3_per_mol);
  if (!(temperature_K > 0.0 && temperature_K <= 1000.0)) return OutOfRange("temperature_K", "(0, 1000]", temperature_K);
  // Below 90 degrees two spheres would bridge too, which is not modelled.
  if (!(contact_angle_particle_deg >= 90.0 && contact_angle_particle_deg <= 180.0))
    return OutOfRange("contact_angle_particle_deg",
                      "[90, 180] (below 90 the spheres would bridge to each other, which is not modelled)",
                      contact_angle_particle_deg);
  if (!(contact_angle_wall_deg >= 0.0 && contact_angle_wall_deg <= 180.0))
    return OutOfRange("contact_angle_wall_deg", "[0, 180]", contact_angle_wall_deg);
  if (!(asperity_height_m >= 0.0 && asperity_height_m <= 1e-6))
    return OutOfRange("asperity_height_m", "[0, 1e-6]", asperity_height_m);
  return {};
}

double KelvinLength_m(const CapillaryOptions& o) {
  return o.surface_tension_N_per_m * o.molar_volume_m3_per_mol / (kGasConstant_J_per_mol_K * o.temperature_K);
}

double KelvinRadius_m(double rh_percent, const CapillaryOptions& o) {
  if (!(rh_percent > 0.0)) return 0.0;
  if (rh_percent >= 100.0) return std::numeric_limits<double>::infinity();
  return KelvinLength_m(o) / std::log(100.0 / rh_percent);
}

double CapillaryOnsetHumidity_percent(double theta1_rad, double theta2_rad, const CapillaryOptions& o) {
  const double wetting = std::cos(theta1_rad) + std::cos(theta2_rad);
  if (!(wetting > 0.0)) return 100.0;
  if (o.asperity_height_m <= 0.0) return 0.0;
  // r_K wetting = h_a  <=>  ln(100 / RH) = KelvinLength wetting / h_a.
  return 100.0 * std::exp(-KelvinLength_m(o) * wetting / o.asperity_height_m);
}

CapillaryBridge FormCapillaryBridge(double reduced_radius_m, double rh_percent, double theta1_rad, double theta2_rad,
                                    const CapillaryOptions& o) {
  CapillaryBridge b;
  const double wetting = std::cos(theta1_rad) + std::cos(theta2_rad);
  if (!o.enabled || !(wetting > 0.0) || !(reduced_radius_m > 0.0) || rh_percent >= 100.0) return b;
  const double kelvin_gap = KelvinRadius_m(rh_percent, o) * wetting;
  if (!(kelvin_gap > o.asperity_height_m)) return b;
  b.reduced_radius_m = reduced_radius_m;
  b.volume_m3 = kPi * reduced_radius_m * (kelvin_gap * kelvin_gap - o.asperity_height_m * o.asperity_height_m);
  b.force_at_contact_N = 2.0 * kPi * reduced_radius_m * o.surface_tension_N_per_m * wetting;
  b.rupture_distance_m = (1.0 + 0.25 * (theta1_rad + theta2_rad)) * std::cbrt(b.volume_m3);
  return b;
}

}  // namespace tribo::dem
