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
// the contact force of eqs. 3-4. `adhesive_load_N` (>= 0) is an attraction
// that presses the surfaces together besides the returned force (a liquid
// bridge's): it adds to the normal load that sets the Coulomb limit.
//   F_n = 4/3 Y* sqrt(r*) delta^{3/2} - gamma_n v_n,  gamma_n = 2 sqrt(5/6)|beta| sqrt(S_n m*), S_n = 2 Y* a
//   F_t = -S_t xi - gamma_t v_t,  S_t = 8 G* a;  |F_t| is capped at mu |F_n| (eq. 4), along -xi
// with a = sqrt(r* delta). Before the increment, xi is rotated onto the
// current tangent plane with its length kept.
#if defined(__GNUC__)
#define TRIBO_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define TRIBO_ALWAYS_INLINE inline
#endif

TRIBO_ALWAYS_INLINE ContactForce HertzMindlinForce(const PairCoefficients& c,
                                                   const ContactKinematics& k, double time_step_s,
                                                   Vec3& tangential_displacement_m,
                                                   double adhesive_load_N = 0.0) {
  const double a = std::sqrt(k.effective_radius_m * k.overlap_m);  // contact radius
  const double normal_stiffness = 2.0 * c.effective_young_modulus_Pa * a;     // S_n
  const double tangential_stiffness = 8.0 * c.effective_shear_modulus_Pa * a; // S_t
  const double v_n = k.relative_velocity_m_per_s.dot(k.normal);
  const Vec3 v_t = k.relative_velocity_m_per_s - v_n * k.normal;
  // gamma_n; gamma_t = gamma_n sqrt(S_t / S_n) with the ratio fixed per pair.
  const double gamma_n = c.damping_prefactor * std::sqrt(normal_stiffness * k.effective_mass_kg);

  ContactForce f;
  f.normal_force_N = (4.0 / 3.0) * c.effective_young_modulus_Pa * a * k.overlap_m - gamma_n * v_n;

  Vec3& xi = tangential_displacement_m;
  const double xi_norm2 = xi.squaredNorm();
  if (xi_norm2 > 0.0) {
    // Rotate xi onto the tangent plane: project out the normal part, then
    // restore the length, |xi| / |xi_t| = 1 / sqrt(1 - s), s = (xi.n)^2/|xi|^2.
    const double xi_n = xi.dot(k.normal);
    const double s = xi_n * xi_n / xi_norm2;
    xi -= xi_n * k.normal;
    // For small s the series 1 + s/2 + 3s^2/8 is exact to rounding (error ~ s^3).
    if (s < 1e-6) xi *= 1.0 + s * (0.5 + 0.375 * s);
    else if (s < 1.0) xi *= 1.0 / std::sqrt(1.0 - s);
  }
  xi += v_t * time_step_s;

  // Eq. 4: spring plus damping while |F_t| < mu |F_n|; at the limit the
  // force is mu |F_n| along -xi, and xi is shortened so the spring alone
  // carries it (the damping is dropped while sliding).
  const Vec3 spring = -tangential_stiffness * xi;
  const Vec3 trial = spring - (c.tangential_damping_ratio * gamma_n) * v_t;
  const double coulomb_limit = c.friction * std::abs(f.normal_force_N + adhesive_load_N);
  if (trial.squaredNorm() > coulomb_limit * coulomb_limit) {
    f.sliding = true;
    const double spring_norm = spring.norm();
    const Vec3 direction = spring_norm > 0.0 ? Vec3(spring / spring_norm) : Vec3(-v_t.normalized());
    f.tangential_force_N = coulomb_limit * direction;
    xi = -f.tangential_force_N / tangential_stiffness;
  } else {
    f.tangential_force_N = trial;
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
