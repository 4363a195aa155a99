// Small helpers shared by the DEM physics tests: standard options, single
// impacts measured step by step, and the elastic energy stored in contacts.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <random>

#include "tribo/dem/hertz_mindlin.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/material.hpp"
#include "tribo/dem/particles.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem::test_support {

// Three square-lattice layers of spheres of radius r (about 230) in a
// cylinder of radius 6 mm, the lowest 0.1 mm above the base.
inline ParticleArrays ThreeLayerLattice(double radius_m, double density_kg_per_m3) {
  ParticleArrays p;
  for (int iz = 0; iz < 3; ++iz)
    for (int ix = -4; ix <= 4; ++ix)
      for (int iy = -4; iy <= 4; ++iy) {
        const Vec3 x(ix * 1.1e-3 + 1e-5 * iz, iy * 1.1e-3, 0.6e-3 + iz * 1.1e-3);
        if (std::hypot(x.x(), x.y()) > 0.0048) continue;
        p.Add(x, radius_m, density_kg_per_m3);
      }
  return p;
}

// `count` spheres (radii 0.4-0.5 mm) packed above the base of `container`
// to solid fraction ~0.3 (300 in the 6 mm x 12 mm cylinder) and thrown at
// random: velocities up to 0.8 m/s, spins up to 80 rad/s per axis.
inline ParticleArrays ThrownBed(const CylinderContainer& container, double density_kg_per_m3, std::uint64_t seed,
                                long count = 300) {
  InsertionOptions ins;
  ins.count = count;
  ins.radius_min_m = 0.4e-3;
  ins.radius_max_m = 0.5e-3;
  ins.z_max_m = 0.0045;
  ins.min_gap_m = 5e-6;
  ins.seed = seed;
  ParticleArrays p = InsertRandomPacking(ins, container, density_kg_per_m3);
  std::mt19937_64 rng(seed + 1);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.velocity_m_per_s[i] = Vec3(u(rng), u(rng), u(rng));
    p.angular_velocity_rad_per_s[i] = 100.0 * Vec3(u(rng), u(rng), u(rng));
  }
  return p;
}

inline double SphereMass_kg(double radius_m, double density_kg_per_m3) {
  return density_kg_per_m3 * 4.0 / 3.0 * kPi * radius_m * radius_m * radius_m;
}

// The project's default bed (polyethylene-like spheres, glass walls) with no
// gravity, no friction and perfectly elastic contacts: a clean Hertz problem.
inline SimulationOptions ElasticFrictionlessOptions() {
  SimulationOptions o;
  o.gravity_m_per_s2 = 0.0;
  o.particle_particle = ContactLaw{1.0, 0.0};
  o.particle_wall = ContactLaw{1.0, 0.0};
  return o;
}

// What one binary impact looked like, measured from the simulation steps.
struct ImpactMeasurement {
  bool separated = false;        // the contact ended within the step budget
  long contact_steps = 0;        // first step with contact .. first step without
  double contact_time_s = 0.0;   // contact_steps * dt
  double max_overlap_m = 0.0;    // largest overlap seen at the end of a step
  double restitution = 0.0;      // separation speed / approach speed
};

// A single sphere of radius r at the container axis, moving along -n towards
// the given wall at normal speed v from a gap of `gap_m`. Returns the impact.
// Wall::kBase: falls onto z = 0; kLid: rises to z = H; kSide: moves along +x.
inline ImpactMeasurement MeasureWallImpact(SimulationOptions o, Wall wall, double radius_m,
                                           double speed_m_per_s, double gap_m, long max_steps) {
  ParticleArrays p;
  const auto& c = o.container;
  Vec3 x, v;
  switch (wall) {
    case Wall::kBase:
      x = Vec3(0.0, 0.0, radius_m + gap_m);
      v = Vec3(0.0, 0.0, -speed_m_per_s);
      break;
    case Wall::kLid:
      x = Vec3(0.0, 0.0, c.height_m - radius_m - gap_m);
      v = Vec3(0.0, 0.0, speed_m_per_s);
      break;
    case Wall::kSide:
      x = Vec3(c.radius_m - radius_m - gap_m, 0.0, 0.5 * c.height_m);
      v = Vec3(speed_m_per_s, 0.0, 0.0);
      break;
  }
  p.Add(x, radius_m, o.particle_material.density_kg_per_m3);
  p.velocity_m_per_s[0] = v;
  Simulation sim(o, std::move(p));
  const int w = static_cast<int>(wall);
  const Vec3 inward = -v.normalized();  // wall normal into the container
  ImpactMeasurement m;
  long first_contact = -1;
  for (long s = 1; s <= max_steps; ++s) {
    sim.Step();
    const bool touching = sim.Diagnostics().wall_contacts[w] != 0;
    const Vec3& xi = sim.particles().position_m[0];
    double overlap = 0.0;
    switch (wall) {
      case Wall::kBase: overlap = radius_m - xi.z(); break;
      case Wall::kLid: overlap = xi.z() + radius_m - c.height_m; break;
      case Wall::kSide: overlap = std::hypot(xi.x(), xi.y()) + radius_m - c.radius_m; break;
    }
    m.max_overlap_m = std::max(m.max_overlap_m, overlap);
    if (touching && first_contact < 0) first_contact = s;
    if (!touching && first_contact >= 0) {
      m.separated = true;
      m.contact_steps = s - first_contact;
      m.contact_time_s = m.contact_steps * o.time_step_s;
      m.restitution = sim.particles().velocity_m_per_s[0].dot(inward) / speed_m_per_s;
      return m;
    }
  }
  return m;
}

// Two spheres (radii r1, r2) meeting head-on along x at mid-height of the
// container with relative speed v and zero total momentum.
inline ImpactMeasurement MeasurePairImpact(SimulationOptions o, double r1_m, double r2_m,
                                           double speed_m_per_s, double gap_m, long max_steps) {
  ParticleArrays p;
  const double z = 0.5 * o.container.height_m;
  const double rho = o.particle_material.density_kg_per_m3;
  p.Add(Vec3(-r1_m - 0.5 * gap_m, 0.0, z), r1_m, rho);
  p.Add(Vec3(r2_m + 0.5 * gap_m, 0.0, z), r2_m, rho);
  const double m1 = p.mass_kg[0], m2 = p.mass_kg[1];
  p.velocity_m_per_s[0] = Vec3(speed_m_per_s * m2 / (m1 + m2), 0.0, 0.0);
  p.velocity_m_per_s[1] = Vec3(-speed_m_per_s * m1 / (m1 + m2), 0.0, 0.0);
  Simulation sim(o, std::move(p));
  ImpactMeasurement m;
  long first_contact = -1;
  for (long s = 1; s <= max_steps; ++s) {
    sim.Step();
    const bool touching = sim.Diagnostics().particle_contacts != 0;
    const auto& q = sim.particles();
    m.max_overlap_m = std::max(m.max_overlap_m, r1_m + r2_m - (q.position_m[1] - q.position_m[0]).norm());
    if (touching && first_contact < 0) first_contact = s;
    if (!touching && first_contact >= 0) {
      m.separated = true;
      m.contact_steps = s - first_contact;
      m.contact_time_s = m.contact_steps * o.time_step_s;
      m.restitution = (q.velocity_m_per_s[1].x() - q.velocity_m_per_s[0].x()) / speed_m_per_s;
      return m;
    }
  }
  return m;
}

// Elastic energy of a Hertz contact, the integral of 4/3 Y* sqrt(r*) d^{3/2}:
// 8/15 Y* sqrt(r*) delta^{5/2}.
inline double HertzElasticEnergy_J(double effective_young_modulus_Pa, double effective_radius_m,
                                   double overlap_m) {
  if (overlap_m <= 0.0) return 0.0;
  return 8.0 / 15.0 * effective_young_modulus_Pa * std::sqrt(effective_radius_m) *
         std::pow(overlap_m, 2.5);
}

// Total mechanical energy of the bed in the container frame without vibration:
// kinetic (translational + rotational) + m g z + elastic energy of every
// overlapping pair (all pairs checked) and wall contact.
inline double TotalMechanicalEnergy_J(const Simulation& sim) {
  const auto& o = sim.options();
  const auto& p = sim.particles();
  const double y_pp = EffectiveYoungModulus(o.particle_material, o.particle_material);
  const double y_pw = EffectiveYoungModulus(o.particle_material, o.wall_material);
  double e = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position_m[i];
    const double r = p.radius_m[i];
    e += 0.5 * p.mass_kg[i] * p.velocity_m_per_s[i].squaredNorm();
    e += 0.5 * p.moment_of_inertia_kg_m2[i] * p.angular_velocity_rad_per_s[i].squaredNorm();
    e += p.mass_kg[i] * o.gravity_m_per_s2 * x.z();
    e += HertzElasticEnergy_J(y_pw, r, BaseGap(x, r).overlap_m);
    e += HertzElasticEnergy_J(y_pw, r, LidGap(o.container, x, r).overlap_m);
    e += HertzElasticEnergy_J(y_pw, r, SideGap(o.container, x, r).overlap_m);
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double overlap = r + p.radius_m[j] - (x - p.position_m[j]).norm();
      e += HertzElasticEnergy_J(y_pp, r * p.radius_m[j] / (r + p.radius_m[j]), overlap);
    }
  }
  return e;
}

}  // namespace tribo::dem::test_support
