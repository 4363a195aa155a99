// Initial packings: random sequential addition of non-overlapping spheres in
// the cylinder (seeded, reproducible), or positions read from a file.
#pragma once

#include <cstdint>
#include <string>

#include "tribo/dem/container.hpp"
#include "tribo/dem/particles.hpp"

namespace tribo::dem {

struct InsertionOptions {
  std::int64_t count = 4000;        // number of spheres, >= 1
  double radius_min_m = 0.5e-3;     // radii uniform in [min, max] (by number), > 0
  double radius_max_m = 0.5e-3;     // >= radius_min_m; equal for a monodisperse bed
  double z_min_m = 0.0;             // lowest centre height; 0: r_max + wall_clearance
  double z_max_m = 0.010;           // highest centre height, > z_min
  double wall_clearance_m = 5.0e-5; // free gap to base and side wall at placement, >= 0
  double min_gap_m = 1.0e-5;        // free gap between spheres at placement, >= 0
  std::uint64_t seed = 20261213;    // the same seed gives the same packing
  std::int64_t max_attempts = 50'000'000;  // tries before giving up, >= count

  std::string Validate(const CylinderContainer& container) const;
};

// Mean mass of one sphere of the radius distribution InsertRandomPacking
// draws (radii uniform by number in [r_min, r_max]):
//   <m> = rho 4/3 pi <r^3>,  <r^3> = (r_max^4 - r_min^4) / (4 (r_max - r_min))
//                                  = (r_min + r_max)(r_min^2 + r_max^2) / 4,
// which is r^3 for a monodisperse bed (r_min = r_max).
double MeanSphereMass_kg(double radius_min_m, double radius_max_m, double density_kg_per_m3);

// Places options.count spheres one by one at uniform random positions,
// rejecting overlaps. Throws ConfigError when they do not fit.
ParticleArrays InsertRandomPacking(const InsertionOptions& options,
                                   const CylinderContainer& container, double density_kg_per_m3);

// Reads "id x y z [radius]" lines (metres; '#' starts a comment) as written by
// ../shared/peers/liggghts/gen_init.py. Without a radius column every sphere
// gets default_radius_m. With a container, every sphere must lie inside it.
// Throws InputError naming the file and line.
ParticleArrays ReadParticleFile(const std::string& path, double default_radius_m,
                                double density_kg_per_m3,
                                const CylinderContainer* container = nullptr);

}  // namespace tribo::dem
