// Random sequential addition in a cylinder, and the plain-text particle reader.
#include "tribo/dem/insertion.hpp"

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {

namespace {

// Uniform double in [0, 1) from the raw 64-bit output; std::mt19937_64's
// sequence is fixed by the standard, unlike the standard distributions.
double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

}  // namespace

std::string InsertionOptions::Validate(const CylinderContainer& c) const {
  std::ostringstream out;
  if (count < 1) out << "particles.count must be >= 1; got " << count;
  else if (!(radius_min_m > 0.0)) out << "particles.radius_min_m must be > 0; got " << radius_min_m;
  else if (!(radius_max_m >= radius_min_m))
    out << "particles.radius_max_m must be >= radius_min_m (" << radius_min_m << "); got "
        << radius_max_m;
  else if (!(2.0 * radius_max_m < c.radius_m))
    out << "particles.radius_max_m must be below half the container radius (" << 0.5 * c.radius_m
        << " m); got " << radius_max_m;
  else if (!(wall_clearance_m >= 0.0))
    out << "insertion.wall_clearance_m must be >= 0; got " << wall_clearance_m;
  else if (!(min_gap_m >= 0.0)) out << "insertion.min_gap_m must be >= 0; got " << min_gap_m;
  else if (!(z_max_m > z_min_m) || z_max_m + radius_max_m > c.height_m)
    out << "insertion.z_max_m must be above insertion.z_min_m (" << z_min_m
        << " m) and at most container.height_m - radius_max_m (" << c.height_m - radius_max_m
        << " m); got " << z_max_m;
  else if (max_attempts < count)
    out << "insertion.max_attempts must be >= particles.count (" << count << "); got "
        << max_attempts;
  return out.str();
}

double MeanSphereMass_kg(double radius_min_m, double radius_max_m, double density_kg_per_m3) {
  // The factored form has no 0/0 when r_min = r_max.
  const double a = radius_min_m, b = radius_max_m;
  const double mean_r3 = 0.25 * (a + b) * (a * a + b * b);
  return density_kg_per_m3 * 4.0 / 3.0 * kPi * mean_r3;
}

ParticleArrays InsertRandomPacking(const InsertionOptions& o, const CylinderContainer& c,
                                   double density) {
  if (const std::string m = o.Validate(c); !m.empty()) throw ConfigError(m);
  std::mt19937_64 rng(o.seed);
  const double z_lo = o.z_min_m > 0.0 ? o.z_min_m : o.radius_max_m + o.wall_clearance_m;
  const double cell = 2.0 * o.radius_max_m + o.min_gap_m;
  // Linked cells over the insertion region: head[cell] -> first sphere,
  // next[sphere] -> the next one in the same cell (-1 ends a list).
  const int nxy = static_cast<int>(std::ceil(2.0 * c.radius_m / cell)) + 1;
  const int nz = static_cast<int>(std::ceil((o.z_max_m + o.radius_max_m) / cell)) + 1;
  std::vector<std::int32_t> head(static_cast<std::size_t>(nxy) * nxy * nz, -1);
  std::vector<std::int32_t> next;
  next.reserve(static_cast<std::size_t>(o.count));
  ParticleArrays p;
  p.position_m.reserve(static_cast<std::size_t>(o.count));
  auto cell_of = [&](const Vec3& x, int axis) {
    const double u = axis == 2 ? x.z() / cell : (x[axis] + c.radius_m) / cell;
    return static_cast<int>(std::floor(u));
  };
  auto cell_index = [&](int cx, int cy, int cz) -> std::int64_t {
    if (cx < 0 || cy < 0 || cz < 0 || cx >= nxy || cy >= nxy || cz >= nz) return -1;
    return (static_cast<std::int64_t>(cz) * nxy + cy) * nxy + cx;
  };
  std::int64_t attempts = 0;
  while (static_cast<std::int64_t>(p.size()) < o.count) {
    // The radius is drawn once per sphere (then positions are tried), so
    // large spheres are not rejected more often than small ones.
    const double r = o.radius_min_m + (o.radius_max_m - o.radius_min_m) * Uniform(rng);
    const double rho_max = c.radius_m - r - o.wall_clearance_m;
    const double z_low = std::max(z_lo, r + o.wall_clearance_m);
    bool placed = false;
    while (!placed) {
      if (++attempts > o.max_attempts) {
        std::ostringstream out;
        out << "particles.count = " << o.count << " spheres do not fit: placed " << p.size()
            << " after insertion.max_attempts = " << o.max_attempts << " attempts between z = " << z_lo
            << " m and insertion.z_max_m = " << o.z_max_m
            << " m; raise insertion.z_max_m or lower particles.count";
        throw ConfigError(out.str());
      }
      const double rho = rho_max * std::sqrt(Uniform(rng));
      const double phi = 2.0 * kPi * Uniform(rng);
      const Vec3 x(rho * std::cos(phi), rho * std::sin(phi), z_low + (o.z_max_m - z_low) * Uniform(rng));
      bool free = true;
      const int cx = cell_of(x, 0), cy = cell_of(x, 1), cz = cell_of(x, 2);
      for (int dz = -1; dz <= 1 && free; ++dz)
        for (int dy = -1; dy <= 1 && free; ++dy)
          for (int dx = -1; dx <= 1 && free; ++dx) {
            const std::int64_t cell_k = cell_index(cx + dx, cy + dy, cz + dz);
            if (cell_k < 0) continue;
            for (std::int32_t j = head[static_cast<std::size_t>(cell_k)]; j >= 0 && free;
                 j = next[static_cast<std::size_t>(j)]) {
              const double min_dist = r + p.radius_m[static_cast<std::size_t>(j)] + o.min_gap_m;
              if ((x - p.position_m[static_cast<std::size_t>(j)]).squaredNorm() < min_dist * min_dist) free = false;
            }
          }
      if (!free) continue;
      const auto own = static_cast<std::size_t>(cell_index(cx, cy, cz));
      next.push_back(head[own]);
      head[own] = static_cast<std::int32_t>(p.size());
      p.Add(x, r, density);
      placed = true;
    }
  }
  return p;
}

ParticleArrays ReadParticleFile(const std::string& path, double default_radius_m, double density,
                                const CylinderContainer* container) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open the particle file");
  ParticleArrays p;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    std::istringstream fields(line);
    std::string first;
    if (!(fields >> first)) continue;
    double x, y, z;
    if (!(fields >> x >> y >> z) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      std::ostringstream out;
      out << path << ":" << line_number << ": expected 'id x_m y_m z_m [radius_m]' with finite numbers; got '"
          << line << "'";
      throw InputError(out.str());
    }
    double r = default_radius_m;
    std::string radius_text, extra;
    if (fields >> radius_text) {
      std::size_t used = 0;
      try {
        r = std::stod(radius_text, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != radius_text.size() || (fields >> extra)) {
        std::ostringstream out;
        out << path << ":" << line_number
            << ": expected 'id x_m y_m z_m [radius_m]'; got '" << line << "'";
        throw InputError(out.str());
      }
    }
    if (!(r > 0.0) || !std::isfinite(r)) {
      std::ostringstream out;
      out << path << ":" << line_number << ": radius_m must be > 0; got " << r;
      throw InputError(out.str());
    }
    if (container) {
      const double rho = std::hypot(x, y);
      if (z - r < 0.0 || z + r > container->height_m || rho + r > container->radius_m) {
        std::ostringstream out;
        out << path << ":" << line_number << ": the sphere at (" << x << ", " << y << ", " << z
            << ") m with radius " << r << " m is not inside the container (radius_m = "
            << container->radius_m << ", height_m = " << container->height_m << ")";
        throw InputError(out.str());
      }
    }
    p.Add(Vec3(x, y, z), r, density);
  }
  if (p.size() == 0) throw InputError(path + ": no particles in the file");
  return p;
}

}  // namespace tribo::dem
