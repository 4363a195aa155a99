// Time stepping of one vibrated bed: velocity Verlet, half-list pair forces
// with per-thread accumulators, wall contacts, container-frame body force.
#include "tribo/dem/simulation.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/dem/errors.hpp"
#include "tribo/dem/hertz_mindlin.hpp"

namespace tribo::dem {

namespace {

template <typename T>
std::string Message(const std::string& field, const char* range, T value) {
  std::ostringstream out;
  out << field << " must be " << range << "; got " << value;
  return out.str();
}

}  // namespace

std::string SimulationOptions::Validate() const {
  for (const std::string& m :
       {particle_material.Validate("particles"), wall_material.Validate("wall"),
        particle_particle.Validate("contact.particle_particle"),
        particle_wall.Validate("contact.particle_wall"), container.Validate("container"),
        vibration.Validate("vibration")}) {
    if (!m.empty()) return m;
  }
  if (!(gravity_m_per_s2 >= 0.0) || !std::isfinite(gravity_m_per_s2))
    return Message("run.gravity_m_per_s2", ">= 0", gravity_m_per_s2);
  if (!(time_step_s > 0.0) || !std::isfinite(time_step_s))
    return Message("run.time_step_s", "> 0", time_step_s);
  if (!(max_time_step_fraction > 0.0 && max_time_step_fraction <= 1.0))
    return Message("run.max_time_step_fraction", "in (0, 1]", max_time_step_fraction);
  if (!(max_impact_speed_m_per_s > 0.0) || !std::isfinite(max_impact_speed_m_per_s))
    return Message("run.max_impact_speed_m_per_s", "> 0", max_impact_speed_m_per_s);
  if (!(skin_m > 0.0) || !std::isfinite(skin_m)) return Message("run.skin_m", "> 0", skin_m);
  if (num_threads < 1) return Message("run.threads", ">= 1", num_threads);
  return {};
}

double ShortestContactTime_s(const SimulationOptions& o, double r) {
  const double m = o.particle_material.density_kg_per_m3 * 4.0 / 3.0 * kPi * r * r * r;
  const double v = o.max_impact_speed_m_per_s;
  const double wall = HertzContactTime(EffectiveYoungModulus(o.particle_material, o.wall_material),
                                       r, m, v);
  const double pair = HertzContactTime(
      EffectiveYoungModulus(o.particle_material, o.particle_material), 0.5 * r, 0.5 * m, v);
  return std::min(wall, pair);
}

void CollisionCounters::Add(const CollisionCounters& other) {
  particle_impacts += other.particle_impacts;
  for (int w = 0; w < kNumWalls; ++w) wall_impacts[w] += other.wall_impacts[w];
  wall_impact_speed_sum_m_per_s += other.wall_impact_speed_sum_m_per_s;
  max_impact_speed_m_per_s = std::max(max_impact_speed_m_per_s, other.max_impact_speed_m_per_s);
}

Simulation::Simulation(const SimulationOptions& options, ParticleArrays particles)
    : options_(options), particles_(std::move(particles)) {
  if (const std::string m = options_.Validate(); !m.empty()) throw ConfigError(m);
  if (particles_.size() == 0) throw ConfigError("particles.count must be >= 1; got 0");
  if (particles_.size() >= (std::size_t{1} << 32))
    throw ConfigError(Message("particles.count", "< 2^32", particles_.size()));

  const double contact_time = ShortestContactTime_s(options_, particles_.MinRadius_m());
  const double limit = options_.max_time_step_fraction * contact_time;
  if (options_.time_step_s > limit) {
    std::ostringstream out;
    out << "run.time_step_s must be at most " << options_.max_time_step_fraction
        << " of the Hertz contact time (" << contact_time << " s at run.max_impact_speed_m_per_s = "
        << options_.max_impact_speed_m_per_s << "), i.e. <= " << limit << " s; got "
        << options_.time_step_s;
    throw ConfigError(out.str());
  }

  pp_ = MakePairCoefficients(options_.particle_material, options_.particle_material,
                             options_.particle_particle);
  pw_ = MakePairCoefficients(options_.particle_material, options_.wall_material,
                             options_.particle_wall);
  wall_state_.assign(particles_.size(), {});
  scratch_.resize(static_cast<std::size_t>(options_.num_threads));
  for (auto& s : scratch_) {
    s.force_N.assign(particles_.size(), Vec3::Zero());
    s.torque_N_m.assign(particles_.size(), Vec3::Zero());
  }
  RebuildNeighborsIfNeeded();
  ComputeForces();
}

void Simulation::SetVibration(bool on) {
  if (on && !vibrating_) vibration_time_s_ = 0.0;
  vibrating_ = on;
}

void Simulation::RebuildNeighborsIfNeeded() {
  if (!neighbors_.NeedsRebuild(particles_.position_m)) return;
  CheckFinite();
  const auto& c = options_.container;
  const double margin = particles_.MaxRadius_m();
  neighbors_.Build(particles_.position_m, particles_.radius_m,
                   Vec3(-c.radius_m - margin, -c.radius_m - margin, -margin),
                   Vec3(c.radius_m + margin, c.radius_m + margin, c.height_m + margin),
                   options_.skin_m, options_.num_threads);
}

void Simulation::CheckFinite() const {
  for (std::size_t i = 0; i < particles_.size(); ++i) {
    if (!particles_.position_m[i].allFinite() || !particles_.velocity_m_per_s[i].allFinite()) {
      std::ostringstream out;
      out << "particle " << i << " has a non-finite position or velocity at t = " << time_s_
          << " s; reduce run.time_step_s (" << options_.time_step_s << " s)";
      throw NumericalError(out.str());
    }
  }
}

// Velocity Verlet (kick-drift-kick), as LAMMPS/LIGGGHTS nve/sphere:
// v(t+dt/2) = v(t) + dt/2 F(t)/m, x(t+dt) = x(t) + dt v(t+dt/2),
// F(t+dt) from x(t+dt) and v(t+dt/2), v(t+dt) = v(t+dt/2) + dt/2 F(t+dt)/m.
void Simulation::Step() {
  const double dt = options_.time_step_s;
  const double half = 0.5 * dt;
  const auto n = static_cast<std::int64_t>(particles_.size());
  auto& p = particles_;
#pragma omp parallel for schedule(static) num_threads(options_.num_threads)
  for (std::int64_t i = 0; i < n; ++i) {
    p.velocity_m_per_s[i] += (half / p.mass_kg[i]) * p.force_N[i];
    p.angular_velocity_rad_per_s[i] += (half / p.moment_of_inertia_kg_m2[i]) * p.torque_N_m[i];
    p.position_m[i] += dt * p.velocity_m_per_s[i];
  }
  time_s_ += dt;
  if (vibrating_) vibration_time_s_ += dt;
  ++step_count_;
  RebuildNeighborsIfNeeded();
  ComputeForces();
#pragma omp parallel for schedule(static) num_threads(options_.num_threads)
  for (std::int64_t i = 0; i < n; ++i) {
    p.velocity_m_per_s[i] += (half / p.mass_kg[i]) * p.force_N[i];
    p.angular_velocity_rad_per_s[i] += (half / p.moment_of_inertia_kg_m2[i]) * p.torque_N_m[i];
  }
}

void Simulation::PairForces(ThreadScratch& s) {
  const auto& p = particles_;
  const double dt = options_.time_step_s;
  const auto row = neighbors_.row_begin();
  const auto nbr = neighbors_.neighbor();
  const auto state = neighbors_.state();
  const auto n = static_cast<std::int64_t>(p.size());
#pragma omp for schedule(static)
  for (std::int64_t ii = 0; ii < n; ++ii) {
    const auto i = static_cast<std::uint32_t>(ii);
    const Vec3 xi = p.position_m[i];
    const double ri = p.radius_m[i];
    for (std::uint32_t k = row[i]; k < row[i + 1]; ++k) {
      const std::uint32_t j = nbr[k];
      const Vec3 d = xi - p.position_m[j];
      const double rsum = ri + p.radius_m[j];
      const double dist2 = d.squaredNorm();
      PairContactState& st = state[k];
      if (dist2 >= rsum * rsum) {
        if (st.in_contact) st = PairContactState{};
        continue;
      }
      const double rj = p.radius_m[j];
      const double dist = std::sqrt(dist2);
      ContactKinematics kin;
      kin.overlap_m = rsum - dist;
      kin.normal = d / dist;
      const double lever_i = ri - 0.5 * kin.overlap_m;
      const double lever_j = rj - 0.5 * kin.overlap_m;
      kin.relative_velocity_m_per_s =
          p.velocity_m_per_s[i] - p.velocity_m_per_s[j] -
          (lever_i * p.angular_velocity_rad_per_s[i] + lever_j * p.angular_velocity_rad_per_s[j])
              .cross(kin.normal);
      kin.effective_radius_m = ri * rj / rsum;
      const double mi = p.mass_kg[i], mj = p.mass_kg[j];
      kin.effective_mass_kg = mi * mj / (mi + mj);
      if (!st.in_contact) {
        st.in_contact = 1;
        ++s.collisions.particle_impacts;
        const double speed = -kin.relative_velocity_m_per_s.dot(kin.normal);
        s.collisions.max_impact_speed_m_per_s = std::max(s.collisions.max_impact_speed_m_per_s, speed);
      }
      const ContactForce f = HertzMindlinForce(pp_, kin, dt, st.tangential_displacement_m);
      const Vec3 force = f.normal_force_N * kin.normal + f.tangential_force_N;
      const Vec3 lever_torque = -kin.normal.cross(f.tangential_force_N);  // T = R x F_t, R = -lever n
      s.force_N[i] += force;
      s.force_N[j] -= force;
      s.torque_N_m[i] += lever_i * lever_torque;
      s.torque_N_m[j] += lever_j * lever_torque;
    }
  }
}

void Simulation::ComputeForces() {
  auto& p = particles_;
  const auto n = static_cast<std::int64_t>(p.size());
  const double dt = options_.time_step_s;
  const double body_acceleration =
      -options_.gravity_m_per_s2 +
      (vibrating_ ? options_.vibration.FrameAcceleration_m_per_s2(vibration_time_s_) : 0.0);
  const auto& box = options_.container;
  const int threads = options_.num_threads;

#pragma omp parallel num_threads(threads)
  {
    ThreadScratch& mine = scratch_[static_cast<std::size_t>(omp_get_thread_num())];
    std::fill(mine.force_N.begin(), mine.force_N.end(), Vec3::Zero());
    std::fill(mine.torque_N_m.begin(), mine.torque_N_m.end(), Vec3::Zero());
    PairForces(mine);  // ends with the implicit barrier of its omp for

#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < n; ++i) {
      Vec3 force = Vec3(0.0, 0.0, p.mass_kg[i] * body_acceleration);
      Vec3 torque = Vec3::Zero();
      for (const ThreadScratch& s : scratch_) {
        force += s.force_N[i];
        torque += s.torque_N_m[i];
      }
      // Wall contacts: r* = r_i, m* = m_i (the wall is a rigid half-space).
      const Vec3& x = p.position_m[i];
      const double r = p.radius_m[i];
      const WallGap gaps[kNumWalls] = {BaseGap(x, r), LidGap(box, x, r), SideGap(box, x, r)};
      for (int w = 0; w < kNumWalls; ++w) {
        WallContactState& st = wall_state_[i][w];
        if (gaps[w].overlap_m <= 0.0) {
          if (st.in_contact) st = WallContactState{};
          continue;
        }
        ContactKinematics kin;
        kin.overlap_m = gaps[w].overlap_m;
        kin.normal = gaps[w].normal;
        const double lever = r - kin.overlap_m;
        kin.relative_velocity_m_per_s =
            p.velocity_m_per_s[i] - lever * p.angular_velocity_rad_per_s[i].cross(kin.normal);
        kin.effective_radius_m = r;
        kin.effective_mass_kg = p.mass_kg[i];
        if (!st.in_contact) {
          st.in_contact = 1;
          const double speed = -kin.relative_velocity_m_per_s.dot(kin.normal);
          ++mine.collisions.wall_impacts[w];
          mine.collisions.wall_impact_speed_sum_m_per_s += speed;
          mine.collisions.max_impact_speed_m_per_s =
              std::max(mine.collisions.max_impact_speed_m_per_s, speed);
        }
        const ContactForce f = HertzMindlinForce(pw_, kin, dt, st.tangential_displacement_m);
        force += f.normal_force_N * kin.normal + f.tangential_force_N;
        torque += lever * (-kin.normal.cross(f.tangential_force_N));
      }
      p.force_N[i] = force;
      p.torque_N_m[i] = torque;
    }
  }
  for (auto& s : scratch_) {
    collisions_.Add(s.collisions);
    s.collisions = CollisionCounters{};
  }
}

BedDiagnostics Simulation::Diagnostics() const {
  const auto& p = particles_;
  BedDiagnostics d;
  d.time_s = time_s_;
  d.vibration_time_s = vibrating_ ? vibration_time_s_ : 0.0;
  double mass = 0.0, mz = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    mass += p.mass_kg[i];
    mz += p.mass_kg[i] * p.position_m[i].z();
    d.translational_kinetic_energy_J += 0.5 * p.mass_kg[i] * p.velocity_m_per_s[i].squaredNorm();
    d.rotational_kinetic_energy_J +=
        0.5 * p.moment_of_inertia_kg_m2[i] * p.angular_velocity_rad_per_s[i].squaredNorm();
    for (int w = 0; w < kNumWalls; ++w) d.wall_contacts[w] += wall_state_[i][w].in_contact;
  }
  d.centre_of_mass_height_m = mz / mass;
  for (const auto& st : neighbors_.state()) d.particle_contacts += st.in_contact;
  d.collisions = collisions_;
  return d;
}

std::size_t Simulation::MemoryBytes() const {
  std::size_t bytes = particles_.MemoryBytes() + neighbors_.MemoryBytes() +
                      wall_state_.capacity() * sizeof(wall_state_[0]);
  for (const auto& s : scratch_)
    bytes += (s.force_N.capacity() + s.torque_N_m.capacity()) * sizeof(Vec3);
  return bytes;
}

}  // namespace tribo::dem
