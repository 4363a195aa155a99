// Elastic materials and the effective contact coefficients of a material pair
// (paper eqs. 5-7: Y*, G*, damping ratio beta from the restitution coefficient).
#pragma once

#include <string>

namespace tribo::dem {

struct Material {
  double young_modulus_Pa = 5.0e7;      // Y, > 0; DEM usually runs it softened
  double poisson_ratio = 0.4;           // nu, in [0, 0.5)
  double density_kg_per_m3 = 950.0;     // rho, > 0 (walls ignore it)

  // Empty when valid, else a message naming `name`.field, the range and value.
  std::string Validate(const std::string& name) const;
};

// How two materials interact at a contact, beyond their elastic constants.
struct ContactLaw {
  double restitution = 0.8;  // normal coefficient of restitution e, in (0, 1]
  double friction = 0.3;     // Coulomb sliding friction mu_s, >= 0

  std::string Validate(const std::string& name) const;
};

// Coefficients of the Hertz-Mindlin law for one material pair, fixed for a run.
struct PairCoefficients {
  double effective_young_modulus_Pa = 0.0;  // Y*, eq. 5
  double effective_shear_modulus_Pa = 0.0;  // G*, eq. 7
  // 2 sqrt(5/6) |beta| with beta = ln e / sqrt(ln^2 e + pi^2) (eq. 6); the
  // damping coefficient is this times sqrt(S m*).
  double damping_prefactor = 0.0;
  double friction = 0.0;                    // mu_s
  // sqrt(S_t / S_n) = sqrt(4 G* / Y*): gamma_t = tangential_damping_ratio * gamma_n.
  double tangential_damping_ratio = 0.0;
};

// Y* from 1/Y* = (1-nu_i^2)/Y_i + (1-nu_j^2)/Y_j (eq. 5).
double EffectiveYoungModulus(const Material& a, const Material& b);

// G* from 1/G* = 2(2-nu_i)(1+nu_i)/Y_i + 2(2-nu_j)(1+nu_j)/Y_j, i.e.
// sum of (2-nu)/G. The paper prints eq. 7 with (2+nu)(1-nu); we use the
// Mindlin form (G = Y/(2(1+nu))) that LIGGGHTS and LAMMPS use.
double EffectiveShearModulus(const Material& a, const Material& b);

// beta(e) = ln e / sqrt(ln^2 e + pi^2) (eq. 6); 0 for e = 1.
double DampingRatio(double restitution);

PairCoefficients MakePairCoefficients(const Material& a, const Material& b,
                                      const ContactLaw& law);

}  // namespace tribo::dem
