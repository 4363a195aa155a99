// Hertz normal force with Mindlin tangential spring, Coulomb limit and the
// Di Renzo & Di Maio damping (paper eqs. 3-7), as a stateless kernel.
#pragma once

#include <cmath>

#include "tribo/dem/material.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

// Geometry and kinematics of one contact, as seen from particle i.
struct ContactKinematics {
  double overlap_m = 0.0;            // delta_n > 0
  Vec3 normal = Vec3::UnitZ();       // unit vector from j (or the wall) to i
  Vec3 relative_velocity_m_per_s = Vec3::Zero();  // of i w.r.t. j at the contact point
  double effective_radius_m = 0.0;   // r* (eq. 5); r_i for a wall
  double effective_mass_kg = 0.0;    // m*; m_i for a wall
};

// Force on particle i; j (or the wall) feels the opposite.
struct ContactForce {
  double normal_force_N = 0.0;  // along `normal`, elastic plus damping (may be < 0 at the end of unloading)
  Vec3 tangential_force_N = Vec3::Zero();
  bool sliding = false;         // the Coulomb limit was reached this step
};

// Advances the tangential displacement `tangential_displacement_m` (the
// contact's history, in/out) by one step of length `time_step_s` and returns
// the contact force of eqs. 3-4.
//   F_n = 4/3 Y* sqrt(r*) delta^{3/2} - gamma_n v_n,  gamma_n = 2 sqrt(5/6)|beta| sqrt(S_n m*), S_n = 2 Y* a
//   F_t = -S_t xi - gamma_t v_t,  S_t = 8 G* a,  capped at mu |F_n| (spring only, no damping, while sliding)
// with a = sqrt(r* delta). Before the increment, xi is rotated onto the
// current tangent plane with its length kept.
inline ContactForce HertzMindlinForce(const PairCoefficients& c, const ContactKinematics& k,
                                      double time_step_s, Vec3& tangential_displacement_m) {
  const double a = std::sqrt(k.effective_radius_m * k.overlap_m);  // contact radius
  const double normal_stiffness = 2.0 * c.effective_young_modulus_Pa * a;     // S_n
  const double tangential_stiffness = 8.0 * c.effective_shear_modulus_Pa * a; // S_t
  const double v_n = k.relative_velocity_m_per_s.dot(k.normal);
  const Vec3 v_t = k.relative_velocity_m_per_s - v_n * k.normal;

  ContactForce f;
  f.normal_force_N = (4.0 / 3.0) * c.effective_young_modulus_Pa * a * k.overlap_m -
                     c.damping_prefactor * std::sqrt(normal_stiffness * k.effective_mass_kg) * v_n;

  Vec3& xi = tangential_displacement_m;
  const double xi_norm2_before = xi.squaredNorm();
  if (xi_norm2_before > 0.0) {
    xi -= xi.dot(k.normal) * k.normal;
    const double xi_norm2_after = xi.squaredNorm();
    if (xi_norm2_after > 0.0) xi *= std::sqrt(xi_norm2_before / xi_norm2_after);
  }
  xi += v_t * time_step_s;

  const Vec3 spring = -tangential_stiffness * xi;
  const double spring_norm = spring.norm();
  const double coulomb_limit = c.friction * std::abs(f.normal_force_N);
  if (spring_norm > coulomb_limit) {
    f.sliding = true;
    if (spring_norm > 0.0) {
      f.tangential_force_N = spring * (coulomb_limit / spring_norm);
      xi = -f.tangential_force_N / tangential_stiffness;
    }
  } else {
    f.tangential_force_N =
        spring - c.damping_prefactor * std::sqrt(tangential_stiffness * k.effective_mass_kg) * v_t;
  }
  return f;
}

// Elastic Hertz impact at normal speed v (Johnson 1985, sec. 11.4):
// delta_max = (15 m* v^2 / (16 Y* sqrt(r*)))^{2/5}.
inline double HertzMaxOverlap(double effective_young_modulus_Pa, double effective_radius_m,
                              double effective_mass_kg, double impact_speed_m_per_s) {
  return std::pow(15.0 * effective_mass_kg * impact_speed_m_per_s * impact_speed_m_per_s /
                      (16.0 * effective_young_modulus_Pa * std::sqrt(effective_radius_m)),
                  0.4);
}

// Duration of an elastic Hertz impact: t_c = 2.943275 delta_max / v, where
// 2.943275 = 2 * integral_0^1 dx / sqrt(1 - x^{5/2}) = (4/5) B(2/5, 1/2).
inline double HertzContactTime(double effective_young_modulus_Pa, double effective_radius_m,
                               double effective_mass_kg, double impact_speed_m_per_s) {
  return 2.9432751843 *
         HertzMaxOverlap(effective_young_modulus_Pa, effective_radius_m, effective_mass_kg,
                         impact_speed_m_per_s) /
         impact_speed_m_per_s;
}

}  // namespace tribo::dem
