// Liquid bridges that humidity condenses at a contact (DESIGN.md sec. 2.6):
// a meniscus forms where the Kelvin radius lets water span the gap left by
// the surfaces' roughness, pulls the two bodies together while they touch
// and after they part, and breaks at a rupture distance. A stateless kernel
// (the bridge's constants are computed when it forms, the force per step
// from the gap); docs/physics.md gives the derivation and its sources.
#pragma once

#include <cmath>
#include <string>

#include "tribo/dem/types.hpp"

namespace tribo::dem {

inline constexpr double kGasConstant_J_per_mol_K = 8.314462618;

// The liquid (water by default) and the surfaces it wets. Polyethylene is
// hydrophobic (about 95 degrees) and clean glass hydrophilic (about 20
// degrees): a bridge forms between a sphere and the glass when
// cos(theta_particle) + cos(theta_wall) > 0, and between two spheres when
// 2 cos(theta_particle) > 0, which polyethylene never meets. Only the bridges
// to the walls are modelled, so a sphere surface that would bridge to its
// neighbours (theta_particle < 90 degrees) is refused.
struct CapillaryOptions {
  bool enabled = false;                        // off: no bridge anywhere
  double surface_tension_N_per_m = 0.072;      // gamma, in (0, 1]
  double molar_volume_m3_per_mol = 1.805e-5;   // V_m of the liquid, in (0, 1e-3]
  double temperature_K = 298.15;               // in (0, 1000]
  double contact_angle_particle_deg = 95.0;    // theta of the spheres' surface, in [90, 180]
  double contact_angle_wall_deg = 20.0;        // theta of the container's, in [0, 180]
  // The gap the roughness keeps between two touching surfaces, which a
  // meniscus must span to form: it sets the onset humidity (about 60 % RH
  // for 1 nm on polyethylene-glass). In [0, 1e-6].
  double asperity_height_m = 1.0e-9;

  // Empty when valid; else "contact.capillary.<field> must be in [a, b]; got v".
  std::string Validate() const;
};

// gamma V_m / (R T): the Kelvin radius at RH = 1/e (0.52 nm for water at 25 C).
double KelvinLength_m(const CapillaryOptions& options);
// The meniscus curvature radius in equilibrium with the vapour,
// r_K = KelvinLength / ln(100 / RH) for RH in (0, 100) % (infinite at 100 %, 0 at 0 %).
double KelvinRadius_m(double rh_percent, const CapillaryOptions& options);
// The humidity above which a meniscus spans the asperity gap between
// surfaces of contact angles theta_1, theta_2:
// r_K (cos theta_1 + cos theta_2) = asperity_height. 100 when it never does.
double CapillaryOnsetHumidity_percent(double theta1_rad, double theta2_rad, const CapillaryOptions& options);

// One bridge's constants, fixed when it forms (its liquid does not
// evaporate or grow on the time scale of a collision).
//   F(D) = F_0 / (1 + D / (2 d)),  F_0 = 2 pi R* gamma (cos theta_1 + cos theta_2),
//   d = (D / 2) (sqrt(1 + V / (pi R* D^2)) - 1),
// the Laplace-pressure force of a meniscus of volume V at surface gap D in
// the Derjaguin approximation (the form of Rabinovich et al. 2005), F_0 at
// contact (D <= 0), and 0 beyond the rupture distance
// D_r = (1 + theta/2) V^(1/3) (Lian et al. 1993; theta the mean contact
// angle in radians).
struct CapillaryBridge {
  double volume_m3 = 0.0;             // 0: no bridge
  double reduced_radius_m = 0.0;      // R*: r_i for a wall, r_i r_j / (r_i + r_j) for two spheres
  double force_at_contact_N = 0.0;    // F_0
  double rupture_distance_m = 0.0;    // D_r

  bool exists() const { return volume_m3 > 0.0; }
  // The attraction (N, >= 0) at surface gap `gap_m` (< 0 while overlapping).
  double Force_N(double gap_m) const {
    if (!exists() || gap_m > rupture_distance_m) return 0.0;
    if (gap_m <= 0.0) return force_at_contact_N;
    const double d = 0.5 * gap_m * (std::sqrt(1.0 + volume_m3 / (kPi * reduced_radius_m * gap_m * gap_m)) - 1.0);
    return force_at_contact_N / (1.0 + gap_m / (2.0 * d));
  }
};

// The bridge that forms at contact at this humidity: the liquid that fills
// the gap between the asperity height h_a and the Kelvin gap
// h_K = r_K (cos theta_1 + cos theta_2), V = pi R* (h_K^2 - h_a^2) (the
// Derjaguin volume of the annulus); none (volume 0) when h_K <= h_a or the
// options are off.
CapillaryBridge FormCapillaryBridge(double reduced_radius_m, double rh_percent, double theta1_rad, double theta2_rad,
                                    const CapillaryOptions& options);

}  // namespace tribo::dem
