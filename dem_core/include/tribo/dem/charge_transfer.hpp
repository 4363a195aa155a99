// Condenser model of contact charging with field feedback (Laurentie et al.
// 2013; DESIGN.md sec. 2.2): charge moves only while the contact area grows.
#pragma once

#include <cmath>
#include <cstddef>
#include <span>
#include <string>

#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/types.hpp"

namespace tribo::dem {

inline constexpr double kVacuumPermittivity_F_per_m = 8.8541878128e-12;  // epsilon_0
inline constexpr double kElementaryCharge_C = 1.602176634e-19;           // e

// Charge moves only while the bed vibrates: settling prepares the packing.
struct ChargingOptions {
  bool enabled = false;                       // off: mechanics only
  // Delta phi = phi_particle - phi_wall in eV; > 0 charges the particle
  // negatively (polyethylene against glass). Any finite value.
  double work_function_difference_eV = 0.5;
  double cutoff_distance_m = 500e-9;          // delta_c, > 0 (fixed: only V_c/delta_c is identifiable)
  double acceleration = 1.0;                  // alpha >= 1; t_exp = alpha t_sim
  double wall_relative_permittivity = 4.0;    // eps_r of the glass, >= 1 (beta = (eps_r-1)/(eps_r+1))
  bool grounded_wall = false;                 // conductor: beta = 1, deposited charge carried away
  double particle_real_young_modulus_Pa = 1.0e9;  // real Y of the particles, for c_A; > 0
  double wall_real_young_modulus_Pa = 6.3e10;     // real Y of the wall, for c_A; > 0
  // Exponent of c_A = (Y*_sim / Y*_real)^exponent: 2/5 for impacts at a
  // given speed (delta_max ~ Y*^(-2/5)), 2/3 for lasting contacts under a
  // given force (a^3 ~ F r / Y*). In (0, 1].
  double area_exponent = 0.4;
  // Physics beyond the baseline (charge_mechanisms.hpp): the active charge
  // sub-models, with their parameters at the run's humidity. Empty: the
  // baseline condenser model. At most one of each keyword.
  ChargeSubModels mechanisms;
  bool wall_charge_field = true;              // deposited wall charge acts on later contacts
  bool particle_field = true;                 // other particles' charges act on contacts
  // Electrostatic forces on the particles: q_i E(x_i) (other particles and
  // the wall charge, the contact field's solvers) plus the image attraction to the nearest
  // wall. From the contact field's centre fields: recomputed at every
  // refresh and at every charge commit (with the charge scales).
  bool electrostatic_forces = false;
  // The field at contacts (ContactField): sources within near_field_margin_m
  // of a particle are summed exactly at every use; the far part comes from
  // Barnes-Hut trees (for the particles P3M instead with field_solver)
  // refreshed every field_update_interval_steps steps, and
  // sooner when the bed has moved so far that a near set could miss a
  // contact (ContactField::StaleParts). The margin must be at least
  // 2 run.skin_m.
  int field_update_interval_steps = 10000;    // >= 1
  // The far particle field's solver: Barnes-Hut (faster at the beds of the
  // bench, up to some 16k particles) or P3M (cost growing as N).
  ParticleFieldSolver field_solver = ParticleFieldSolver::kBarnesHut;
  // Between refreshes the far field holds the charges of the refresh,
  // scaled by the growth of the particles' (and the wall's) total charge
  // since; it is refreshed when a total has grown or shrunk by more than
  // this factor. > 1. A larger factor refreshes less often at a small cost
  // in q/m against direct summation (docs/benchmarks.md).
  double field_refresh_charge_ratio = 1.3;
  // ... but only when the change that the scaling could misplace matters:
  // |scale - 1| times the largest far field at the refresh must exceed this
  // fraction of V_c/delta_c, the field that drives a wall contact (an
  // error dE in E_n moves a contact's charge by dE / (V_c/delta_c) of the
  // charge it would move on a neutral particle). While the bed is still
  // weakly charged its far field is small, and doubling it changes no
  // contact by much. 0: every ratio crossing refreshes. >= 0.
  double field_refresh_tolerance = 2.0e-3;
  // The reference instead: direct summation over all particles and patches
  // at every commit (O(N) per contact; for tests and checks).
  bool direct_contact_field = false;
  double near_field_margin_m = 1.0e-3;        // finite, >= 2 run.skin_m (SimulationOptions checks)
  // Area increments are summed per contact and turned into charge every
  // charge_update_interval_steps steps (and before each neighbour build, and
  // at the end of Simulation::Run). One implicit update over the summed
  // increment equals the step-by-step updates to first order in
  // eps0 c_A alpha dA (1 + beta) / (4 pi eps0 r^2), about 0.1 for a whole
  // impact of a 1 mm sphere (Y = 50 MPa softened, 1 GPa real) at alpha = 100;
  // the difference is second order in it. The field is the one at the commit.
  int charge_update_interval_steps = 50;      // >= 1

  std::string Validate() const;

  // V_c / delta_c = (Delta phi / e) / delta_c in V/m.
  double ContactField_V_per_m() const { return work_function_difference_eV / cutoff_distance_m; }
  // beta of the particle's image in the wall.
  double ImageFactor() const {
    return grounded_wall ? 1.0 : (wall_relative_permittivity - 1.0) / (wall_relative_permittivity + 1.0);
  }
};

// c_A = (Y*_sim / Y*_real)^exponent: converts a softened-contact area
// increment into the real one.
inline double AreaCorrection(double effective_young_modulus_sim_Pa,
                             double effective_young_modulus_real_Pa, double exponent) {
  return std::pow(effective_young_modulus_sim_Pa / effective_young_modulus_real_Pa, exponent);
}

// Hertz contact area A = pi r* delta_n.
inline double HertzContactArea_m2(double effective_radius_m, double overlap_m) {
  return kPi * effective_radius_m * overlap_m;
}

// s = (1 + beta) / (4 pi eps0 r^2): a sphere's own surface field per coulomb
// with its wall image (beta = ChargingOptions::ImageFactor), the self term of
// WallIncrement. The DEM's wall contacts and the reduced replay both use it.
inline double SelfFieldPerCharge(double radius_m, double image_factor) {
  const double k = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  return (1.0 + image_factor) * k / (radius_m * radius_m);
}

// One loading increment of particle i's charge against a wall, solved
// implicitly in q:
//   q_new = q_old - eps0 c_A alpha dA (V_c/delta_c + E_ext,n + s q_new),
// with s = (1 + beta) / (4 pi eps0 r^2) the particle's own surface field
// (with its wall image) per coulomb, along the outward normal at the contact.
// The constants of one increment are computed once, so that a caller can
// apply the increment to many charge states (the reduced model's replays
// side by side) with a multiplication each.
struct WallIncrement {
  WallIncrement() = default;  // no transfer
  // transfer_m2 = c_A alpha dA (>= 0); self_field = s.
  WallIncrement(double transfer_m2, double self_field_V_per_m_per_C)
      : c(kVacuumPermittivity_F_per_m * transfer_m2), inverse(1.0 / (1.0 + c * self_field_V_per_m_per_C)) {}
  // q_new for the particle's charge q_old and driving_field = V_c/delta_c + E_ext,n.
  double operator()(double q_old_C, double driving_field_V_per_m) const {
    return (q_old_C - c * driving_field_V_per_m) * inverse;
  }
  double c = 0.0;        // eps0 c_A alpha dA
  double inverse = 1.0;  // 1 / (1 + c s)
};

inline double ImplicitChargeUpdate(double q_old_C, double transfer_m2, double driving_field_V_per_m,
                                   double self_field_V_per_m_per_C) {
  return WallIncrement(transfer_m2, self_field_V_per_m_per_C)(q_old_C, driving_field_V_per_m);
}

// Charge moved from j to i at one loading increment of a contact between two
// spheres of the same material (V_c = 0, driven by the field alone), solved
// implicitly: with n the unit vector from i's centre to the contact point,
//   E_n = E_ext . n + k_i q_i' - k_j q_j',  q_i' = q_i + dq, q_j' = q_j - dq,
//   k = 1 / (4 pi eps0 r^2),  dq = -eps0 c_A alpha dA E_n,
// so dq = gain (E_ext . n + k_i q_i - k_j q_j) with gain = -c / (1 + c (k_i + k_j)).
// Constants once per increment, as WallIncrement.
struct PairIncrement {
  // k = 1 / (4 pi eps0 r^2): a sphere's own surface field per coulomb (no image).
  static double SurfaceFieldPerCharge(double radius_m) {
    return 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m * radius_m * radius_m);
  }
  struct SurfaceFields {  // k_i and k_j, when known (a replay computes them once per sphere)
    double k_i, k_j;
  };
  PairIncrement(double r_i_m, double r_j_m, double transfer_m2)
      : PairIncrement(transfer_m2, SurfaceFields{SurfaceFieldPerCharge(r_i_m), SurfaceFieldPerCharge(r_j_m)}) {}
  PairIncrement(double transfer_m2, SurfaceFields k)
      : k_i(k.k_i), k_j(k.k_j),
        gain(-kVacuumPermittivity_F_per_m * transfer_m2 /
             (1.0 + kVacuumPermittivity_F_per_m * transfer_m2 * (k_i + k_j))) {}
  // dq (added to i, taken from j) for the charges q_i, q_j and the external field along n.
  double operator()(double q_i_C, double q_j_C, double external_field_n_V_per_m) const {
    return gain * (external_field_n_V_per_m + k_i * q_i_C - k_j * q_j_C);
  }
  double k_i, k_j;  // SurfaceFieldPerCharge of each sphere
  double gain;      // -c / (1 + c (k_i + k_j))
};

inline double PairChargeTransfer_C(double q_i_C, double q_j_C, double r_i_m, double r_j_m,
                                   double transfer_m2, double external_field_n_V_per_m) {
  return PairIncrement(r_i_m, r_j_m, transfer_m2)(q_i_C, q_j_C, external_field_n_V_per_m);
}

// Saturation charge of the self-limited model (no external field):
// q_sat = -(V_c/delta_c) 4 pi eps0 r^2 / (1 + beta).
inline double SaturationCharge_C(const ChargingOptions& o, double radius_m) {
  return -o.ContactField_V_per_m() * 4.0 * kPi * kVacuumPermittivity_F_per_m * radius_m * radius_m /
         (1.0 + o.ImageFactor());
}

}  // namespace tribo::dem
