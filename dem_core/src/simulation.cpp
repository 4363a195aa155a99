// Time stepping of one vibrated bed: velocity Verlet, half-list pair forces
// with per-thread accumulators, wall contacts, container-frame body force.
#include "tribo/dem/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "tribo/dem/errors.hpp"
#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/hertz_mindlin.hpp"
#include "parallel.hpp"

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
        vibration.Validate("vibration"), charging.Validate(), wall_mesh.Validate()}) {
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
  if (sort_every_builds < 0) return Message("run.sort_every_builds", ">= 0", sort_every_builds);
  if (capillary.enabled) {
    if (std::string m = capillary.Validate(); !m.empty()) return m;
    if (!(relative_humidity_percent >= 0.0 && relative_humidity_percent <= 100.0))
      return Message("contact.capillary.relative_humidity_percent", "in [0, 100]", relative_humidity_percent);
  }
  if (charging.enabled &&
      !(charging.near_field_margin_m >= 2.0 * skin_m && std::isfinite(charging.near_field_margin_m))) {
    std::ostringstream out;
    out << "charging.near_field_margin_m must be >= 2 run.skin_m (" << 2.0 * skin_m << " m); got "
        << charging.near_field_margin_m;
    return out.str();
  }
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
  {
    const auto& q = particles_;
    const std::size_t n = q.size();
    for (const std::size_t size :
         {q.velocity_m_per_s.size(), q.angular_velocity_rad_per_s.size(), q.force_N.size(), q.torque_N_m.size(),
          q.radius_m.size(), q.mass_kg.size(), q.moment_of_inertia_kg_m2.size(), q.charge_C.size(), q.id.size()}) {
      if (size != n) {
        std::ostringstream out;
        out << "particles: every ParticleArrays vector must hold " << n
            << " entries (as many as position_m); one holds " << size;
        throw ConfigError(out.str());
      }
    }
  }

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
  const std::size_t n = particles_.size();
  wall_contact_mask_.assign(n, 0);
  wall_tangential_displacement_m_.assign(kNumWalls * n, Vec3::Zero());
  if (options_.capillary.enabled) wall_bridge_mask_.assign(n, 0);
  CacheInverseMasses();
  if (options_.charging.enabled) {
    const auto& ch = options_.charging;
    wall_contact_area_m2_.assign(kNumWalls * n, 0.0);
    wall_max_contact_area_m2_.assign(kNumWalls * n, 0.0);
    wall_pending_area_m2_.assign(kNumWalls * n, 0.0);
    wall_charge_ = std::make_unique<WallChargeMesh>(options_.container, options_.wall_mesh);
    // c_A = (Y*_sim / Y*_real)^exponent per material pair (DESIGN.md 2.1).
    Material particle_real = options_.particle_material, wall_real = options_.wall_material;
    particle_real.young_modulus_Pa = ch.particle_real_young_modulus_Pa;
    wall_real.young_modulus_Pa = ch.wall_real_young_modulus_Pa;
    area_correction_pw_ = AreaCorrection(pw_.effective_young_modulus_Pa,
                                         EffectiveYoungModulus(particle_real, wall_real), ch.area_exponent);
    area_correction_pp_ = AreaCorrection(pp_.effective_young_modulus_Pa,
                                         EffectiveYoungModulus(particle_real, particle_real), ch.area_exponent);
    charge_commit_ = ChargeCommit(ch, options_.container, options_.num_threads,
                                  ChargeCommit::AreaCorrections{area_correction_pw_, area_correction_pp_}, n,
                                  wall_charge_->size());
    area_law_ = charge_commit_.mechanisms().area_law();
    if (ch.electrostatic_forces) electrostatic_force_N_.assign(n, Vec3::Zero());
    // The direct-summation reference needs the contact field only for forces.
    if ((!ch.direct_contact_field && (ch.particle_field || ch.wall_charge_field)) || ch.electrostatic_forces) {
      ContactFieldOptions field;
      field.near_margin_m = ch.near_field_margin_m;
      field.particle_solver = ch.field_solver;
      field.centre_fields = ch.electrostatic_forces;
      contact_field_ = std::make_unique<ContactField>(options_.container, field);
    }
  }
  scratch_.resize(static_cast<std::size_t>(options_.num_threads));
  // Forces at t = 0, so that the first step can kick (the build refreshes
  // the contact field and the electrostatic forces).
  RebuildNeighbors();
  const double body = BodyAcceleration_m_per_s2();
  for (std::size_t i = 0; i < n; ++i) BodyAndWallForces(i, body, scratch_[0].collisions, &scratch_[0].charge_events);
  PairForcesAndKick(false);
  CommitChargeTransfers();
  CollectCounters();
}

ChargeCommit::Bed Simulation::CommitBed() {
  return ChargeCommit::Bed{particles_,
                           *wall_charge_,
                           contact_field_.get(),
                           neighbors_.pending_area_m2(),
                           wall_pending_area_m2_,
                           vibration_time_s_};
}

void Simulation::CommitChargeTransfers() {
  if (!wall_charge_) return;
  ChargeCommit::Bed bed = CommitBed();
  // The continuous processes run on the vibration clock.
  if (vibrating_) charge_commit_.Relax(bed);
  // The contacts with area to commit: the threads' events in thread order.
  for (auto& s : scratch_) charge_commit_.Gather(bed, s.charge_events);
  charge_commit_.Commit(bed, record_writer_.get());
}

void Simulation::SetChargeRecord(ChargeRecord* record) {
  if (record && !wall_charge_) throw ConfigError("a charge record needs charging.enabled = true");
  if (record && options_.charging.electrostatic_forces)
    throw ConfigError("a charge record needs charging.electrostatic_forces = false: with the forces on, the "
                      "mechanics depends on the charges and the record would not hold for another charge model");
  record_writer_.reset();
  if (!record) return;
  const ChargeRecordWriter::Bed bed{particles_, *wall_charge_, contact_field_.get(), vibration_time_s_};
  const ChargeRecordWriter::Run run{options_.charging, options_.container, options_.gravity_m_per_s2,
                                    area_correction_pw_, charge_commit_.ledger().initial_C, options_.num_threads};
  record_writer_ = std::make_unique<ChargeRecordWriter>(*record, bed, run, wall_contact_area_m2_);
  charge_commit_.TrackNewImpacts(particles_.size());
}

void Simulation::RecordSample() {
  if (!record_writer_) return;
  record_writer_->Sample(ChargeRecordWriter::Bed{particles_, *wall_charge_, contact_field_.get(), vibration_time_s_},
                         wall_contact_mask_);
}

void Simulation::FollowChargeGrowth() {
  double particles = 0.0, wall = 0.0;
  for (const double q : particles_.charge_C) particles += q;
  for (const double q : wall_charge_->charge_C()) wall += q;
  ContactField::Parts stale =
      contact_field_->SetChargeScales(particles, wall, options_.charging.field_refresh_charge_ratio,
                                      options_.charging.field_refresh_tolerance *
                                          std::abs(options_.charging.ContactField_V_per_m()));
  // The charges changed, not the near sets: RebuildNeighbors checks those
  // at every list build, and until the next the particles move less than
  // the slack it checks them with.
  stale.keep_particle_near_sets = true;
  if (stale.any()) {
    field_refresh_counts_.particle_charge += stale.particles ? 1 : 0;
    field_refresh_counts_.wall_charge += stale.wall ? 1 : 0;
    RefreshField(stale);
  }
  else if (!electrostatic_force_N_.empty())
    UpdateElectrostaticForces();
}
void Simulation::RefreshField(ContactField::Parts parts) {
  contact_field_->Refresh(particles_, wall_charge_.get(), options_.num_threads, parts);
  ++field_refreshes_;
  if (!electrostatic_force_N_.empty()) UpdateElectrostaticForces();
}

void Simulation::CacheInverseMasses() {
  const std::size_t n = particles_.size();
  inverse_mass_per_kg_.resize(n);
  inverse_moment_of_inertia_per_kg_m2_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    inverse_mass_per_kg_[i] = 1.0 / particles_.mass_kg[i];
    inverse_moment_of_inertia_per_kg_m2_[i] = 1.0 / particles_.moment_of_inertia_kg_m2[i];
  }
  if (!options_.capillary.enabled) return;
  // Sphere-wall bridges: R* = r_i (the wall is a half-space).
  const auto& cap = options_.capillary;
  bridge_of_particle_.resize(n);
  for (std::size_t i = 0; i < n; ++i)
    bridge_of_particle_[i] = FormCapillaryBridge(particles_.radius_m[i], options_.relative_humidity_percent,
                                                 cap.contact_angle_particle_deg * kPi / 180.0,
                                                 cap.contact_angle_wall_deg * kPi / 180.0, cap);
}

void Simulation::SetVibration(bool on) {
  if (on && !vibrating_) {
    vibration_time_s_ = 0.0;
    charge_commit_.RestartRelaxation();
    vibration_start_step_ = step_count_;
  }
  vibrating_ = on;
  // InitialCharge: the charge from handling, when the vibration first starts.
  if (on && wall_charge_ && charge_commit_.GiveInitialCharge(particles_)) {
    if (record_writer_) record_writer_->SetInitialCharge(charge_commit_.ledger().initial_C);
    if (contact_field_) RefreshField();  // the scaled far field cannot grow from zero charge
  }
}

double Simulation::BodyAcceleration_m_per_s2() const {
  return -options_.gravity_m_per_s2 +
         (vibrating_ ? options_.vibration.FrameAcceleration_m_per_s2(vibration_time_s_) : 0.0);
}

void Simulation::SortParticlesSpatially() {
  auto& p = particles_;
  const auto n = static_cast<std::uint32_t>(p.size());
  const auto& c = options_.container;
  const double cell = 2.0 * p.MaxRadius_m() + options_.skin_m;
  const auto cells_across = static_cast<std::int64_t>(std::ceil(2.0 * c.radius_m / cell)) + 3;
  std::vector<std::int64_t> key(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    const Vec3& x = p.position_m[i];
    const auto cx = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor((x.x() + c.radius_m) / cell)) + 1, 0, cells_across - 1);
    const auto cy = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor((x.y() + c.radius_m) / cell)) + 1, 0, cells_across - 1);
    const auto cz = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::floor(x.z() / cell)) + 1);
    // x slowest: the threads' contiguous row blocks are then slabs across x,
    // which see the same share of base contacts (z-major blocks would not).
    key[i] = (cx * cells_across + cy) * (cells_across * 64) + cz;
  }
  std::vector<std::uint32_t> old_index(n);
  for (std::uint32_t i = 0; i < n; ++i) old_index[i] = i;
  std::stable_sort(old_index.begin(), old_index.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  p.Permute(old_index);
  std::vector<std::uint8_t> mask(n), bridges(wall_bridge_mask_.size());
  for (std::uint32_t k = 0; k < n; ++k) mask[k] = wall_contact_mask_[old_index[k]];
  for (std::uint32_t k = 0; k < bridges.size(); ++k) bridges[k] = wall_bridge_mask_[old_index[k]];
  wall_contact_mask_.swap(mask);
  wall_bridge_mask_.swap(bridges);
  PermuteWallSlots(wall_tangential_displacement_m_, old_index);
  PermuteWallSlots(wall_contact_area_m2_, old_index);
  PermuteWallSlots(wall_max_contact_area_m2_, old_index);
  PermuteWallSlots(wall_pending_area_m2_, old_index);
  // The charge commit's and the record's per-contact state follow too.
  charge_commit_.Renumber(old_index);
  if (record_writer_) record_writer_->Renumber(old_index);
  if (!electrostatic_force_N_.empty()) {
    std::vector<Vec3> f(n);
    for (std::uint32_t k = 0; k < n; ++k) f[k] = electrostatic_force_N_[old_index[k]];
    electrostatic_force_N_.swap(f);
  }
  CacheInverseMasses();
  if (neighbors_.built()) neighbors_.Renumber(old_index);
  if (contact_field_) contact_field_->Renumber(old_index);
}

void Simulation::RebuildNeighbors() {
  CheckFinite();
  // Pending charge sits in slots of the old list and the old particle order.
  CommitChargeTransfers();
  if (options_.sort_every_builds > 0 && neighbors_.builds() % options_.sort_every_builds == 0)
    SortParticlesSpatially();
  const auto& c = options_.container;
  const double margin = particles_.MaxRadius_m();
  neighbors_.Build(particles_.position_m, particles_.radius_m,
                   Vec3(-c.radius_m - margin, -c.radius_m - margin, -margin),
                   Vec3(c.radius_m + margin, c.radius_m + margin, c.height_m + margin),
                   options_.skin_m, options_.num_threads, wall_charge_ != nullptr);
  if (contact_field_) {
    // Until the next build each particle moves less than skin/2 beyond
    // where it is now.
    const ContactField::Parts stale = contact_field_->refreshed()
                                          ? contact_field_->StaleParts(particles_, 0.5 * options_.skin_m)
                                          : ContactField::Parts{};
    if (stale.any()) {
      field_refresh_counts_.particle_motion += stale.particles ? 1 : 0;
      field_refresh_counts_.wall_motion += stale.wall ? 1 : 0;
      RefreshField(stale);
    }
  }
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

void Simulation::CollectCounters() {
  for (auto& s : scratch_) {
    collisions_.Add(s.collisions);
    s.collisions = CollisionCounters{};
  }
}

// Velocity Verlet (kick-drift-kick), as LAMMPS/LIGGGHTS nve/sphere:
// v(t+dt/2) = v(t) + dt/2 F(t)/m, x(t+dt) = x(t) + dt v(t+dt/2),
// F(t+dt) from x(t+dt) and v(t+dt/2), v(t+dt) = v(t+dt/2) + dt/2 F(t+dt)/m.
// Two passes: kick, drift, body and wall forces, displacement check in
// one; pair forces and the second kick in the other. When the previous
// second kick has found that this drift keeps the neighbour list valid,
// PipelinedStep does both in one pass instead (same result, bit for bit).
void Simulation::Step() {
  const double dt = options_.time_step_s;
  const auto n = static_cast<std::uint32_t>(particles_.size());
  if (derived_state_stale_) {
    CacheInverseMasses();
    derived_state_stale_ = false;
  }
  ++step_count_;
  // Times from step counts, so they carry no accumulated rounding.
  time_s_ = static_cast<double>(step_count_) * dt;
  if (vibrating_) vibration_time_s_ = static_cast<double>(step_count_ - vibration_start_step_) * dt;
  const double body = BodyAcceleration_m_per_s2();
  const int threads = options_.num_threads;
  if (contact_field_ && step_count_ % options_.charging.field_update_interval_steps == 0) {
    ++field_refresh_counts_.interval;
    RefreshField();
  }

  if (PipelinedStepApplies() && next_drift_keeps_list_ && neighbors_.built()) {
    PipelinedStep(body);
  } else {
    detail::RunOnThreads(threads, n, [&](int t, int num) {
      ThreadScratch& mine = scratch_[static_cast<std::size_t>(t)];
      const auto [first, last] = RowBlock(n, t, num);
      double max_d2 = 0.0;
      for (std::uint32_t i = first; i < last; ++i) KickDriftAndWallForces(i, body, mine, max_d2);
      mine.max_displacement_m2 = max_d2;
    });
    double max_d2 = 0.0;
    for (const auto& s : scratch_) max_d2 = std::max(max_d2, s.max_displacement_m2);
    if (!(max_d2 <= neighbors_.RebuildThreshold_m2())) RebuildNeighbors();  // NaN rebuilds (and throws)
    PairForcesAndKick(true);
  }
  if (wall_charge_ && step_count_ % options_.charging.charge_update_interval_steps == 0) {
    CommitChargeTransfers();
    if (contact_field_) FollowChargeGrowth();
  }
  CollectCounters();
}

void Simulation::KickDriftAndWallForces(std::uint32_t i, double body_acceleration, ThreadScratch& scratch,
                                        double& max_d2) {
  auto& p = particles_;
  const double dt = options_.time_step_s;
  const double half = 0.5 * dt;
  p.velocity_m_per_s[i] += (half * inverse_mass_per_kg_[i]) * p.force_N[i];
  p.angular_velocity_rad_per_s[i] += (half * inverse_moment_of_inertia_per_kg_m2_[i]) * p.torque_N_m[i];
  p.position_m[i] += dt * p.velocity_m_per_s[i];
  BodyAndWallForces(i, body_acceleration, scratch.collisions, &scratch.charge_events);
  const double d2 = neighbors_.DisplacementSinceBuild_m2(i, p.position_m[i]);
  if (!(d2 <= max_d2)) max_d2 = std::isnan(d2) ? HUGE_VAL : d2;  // NaN forces a rebuild, which reports it
}

void Simulation::AddThreadForces(std::uint32_t i, int num_threads) {
  auto& p = particles_;
  const auto n = static_cast<std::uint32_t>(p.size());
  // Threads before i's own one whose boundary zone reaches i, in thread order.
  for (int u = 0; u + 1 < num_threads; ++u) {
    const std::uint32_t boundary = RowBlock(n, u, num_threads).second;
    if (i < boundary) break;
    const ThreadScratch& s = scratch_[static_cast<std::size_t>(u)];
    if (i - boundary < s.force_N.size()) {
      p.force_N[i] += s.force_N[i - boundary];
      p.torque_N_m[i] += s.torque_N_m[i - boundary];
    }
  }
}

void Simulation::ClearBoundaryZone(ThreadScratch& s, std::uint32_t boundary) const {
  const auto n = static_cast<std::uint64_t>(particles_.size());
  const auto end = std::min<std::uint64_t>(n, boundary + std::uint64_t{neighbors_.max_partner_offset()});
  const std::size_t size = end > boundary ? static_cast<std::size_t>(end - boundary) : 0;
  s.force_N.assign(size, Vec3::Zero());
  s.torque_N_m.assign(size, Vec3::Zero());
}

void Simulation::SecondKick(std::uint32_t i, double* next_d2) {
  auto& p = particles_;
  const double dt = options_.time_step_s;
  const double half = 0.5 * dt;
  const Vec3 dv = (half * inverse_mass_per_kg_[i]) * p.force_N[i];
  p.velocity_m_per_s[i] += dv;
  p.angular_velocity_rad_per_s[i] += (half * inverse_moment_of_inertia_per_kg_m2_[i]) * p.torque_N_m[i];
  if (next_d2 == nullptr) return;
  // The next drift, x + dt (v + dt/2 F/m): the next first kick adds the same
  // dv (F is unchanged until then) and drifts with the same operations as
  // KickDriftAndWallForces, so the prediction is exact.
  const Vec3 x = p.position_m[i] + dt * (p.velocity_m_per_s[i] + dv);
  const double d2 = neighbors_.DisplacementSinceBuild_m2(i, x);
  if (!(d2 <= *next_d2)) *next_d2 = std::isnan(d2) ? HUGE_VAL : d2;
}

// One pass over the particles in list order, for a step that needs no list
// build (the previous second kick predicted the drift exactly). Row i's
// partners lie in (i, i + D], D = max_partner_offset(), so particle j gets
// its first kick, drift and wall forces (KickDriftAndWallForces) before row
// j - D; particle i's force is complete after row i (rows after it never
// name it), so it gets its second kick right after its chunk of rows, while
// its data is still in cache. With several threads, thread t's first
// D particles ("head") may be partners of thread t-1's rows: their first
// pass runs before a barrier, their force sums and second kicks after the
// last one, in the same thread order as PairForcesAndKick. The forces, the
// charge events and the trajectory are bit for bit those of the two-pass step.
namespace {
// Rows per chunk of the pipelined step: long enough that the pair loop runs
// undisturbed, short against the list's partner offset (208 in the 1500-sphere
// bed of pipelined_step_test.cc, more in wider beds).
constexpr std::uint32_t kPipelineChunk = 64;
}  // namespace

void Simulation::PipelinedStep(double body_acceleration) {
  auto& p = particles_;
  const auto n = static_cast<std::uint32_t>(p.size());
  const std::uint64_t reach = neighbors_.max_partner_offset();
  ++pipelined_steps_;
  detail::RunOnThreads(options_.num_threads, n, [&](int t, int num) {
    ThreadScratch& mine = scratch_[static_cast<std::size_t>(t)];
    const auto [first, last] = RowBlock(n, t, num);
    const auto head_end = t == 0 ? first : static_cast<std::uint32_t>(std::min<std::uint64_t>(last, first + reach));
    // Thread 0 has no head; with other threads it does as much first-pass
    // work before the barrier and leaves as many second kicks (its last
    // particles) until after the last one, so that no thread waits there.
    const bool balance = t == 0 && num > 1;
    const auto early_end = balance ? static_cast<std::uint32_t>(std::min<std::uint64_t>(last, first + reach)) : head_end;
    const auto tail_begin = balance ? static_cast<std::uint32_t>(last - std::min<std::uint64_t>(last - first, reach)) : last;
    double max_d2 = 0.0, next_d2 = 0.0;
    std::uint32_t done = first;  // particles [first, done) have had their first pass
    while (done < early_end) KickDriftAndWallForces(done++, body_acceleration, mine, max_d2);
    // Partners beyond the thread's own block go to its boundary zone (as in
    // PairForcesAndKick, whose force sums AddThreadForces also does here).
    ClearBoundaryZone(mine, last);
    detail::ThreadBarrier(num);
    // Rows in chunks of kPipelineChunk: first passes up to the chunk's reach,
    // the chunk's rows, then the second kicks of its particles.
    for (std::uint32_t lo = first; lo < last; lo += kPipelineChunk) {
      const std::uint32_t hi = std::min(last, lo + kPipelineChunk);
      const auto need = static_cast<std::uint32_t>(std::min<std::uint64_t>(last, hi + reach));
      while (done < need) KickDriftAndWallForces(done++, body_acceleration, mine, max_d2);
      PairRows(lo, hi, mine, last, mine.pair_events);
      for (std::uint32_t i = std::max(lo, head_end); i < std::min(hi, tail_begin); ++i)
        SecondKick(i, &next_d2);  // past the head only thread t has written to i
    }
    mine.max_displacement_m2 = max_d2;
    detail::ThreadBarrier(num);
    for (std::uint32_t i = tail_begin; i < last; ++i) SecondKick(i, &next_d2);  // thread 0 only
    for (std::uint32_t i = first; i < head_end; ++i) {
      AddThreadForces(i, num);
      SecondKick(i, &next_d2);
    }
    mine.next_displacement_m2 = next_d2;
    mine.charge_events.insert(mine.charge_events.end(), mine.pair_events.begin(), mine.pair_events.end());
    mine.pair_events.clear();
  });
  double max_d2 = 0.0, next_d2 = 0.0;
  for (const auto& s : scratch_) {
    max_d2 = std::max(max_d2, s.max_displacement_m2);
    next_d2 = std::max(next_d2, s.next_displacement_m2);
  }
  const double limit = neighbors_.RebuildThreshold_m2();
  // The prediction is exact, so max_d2 <= limit here; were it not, the next
  // step takes the two-pass path, which rebuilds.
  next_drift_keeps_list_ = max_d2 <= limit && next_d2 <= limit;
}

void Simulation::BodyAndWallForces(std::size_t i, double body_acceleration,
                                   CollisionCounters& counters, std::vector<ChargeEvent>* events) {
  auto& p = particles_;
  p.force_N[i] = Vec3(0.0, 0.0, p.mass_kg[i] * body_acceleration);
  p.torque_N_m[i].setZero();
  const Vec3& x = p.position_m[i];
  const double r = p.radius_m[i];
  const auto& box = options_.container;
  const double base = BaseGap(x, r).overlap_m;
  const double lid = LidGap(box, x, r).overlap_m;
  const double inner = box.radius_m - r;
  const bool near_side = x.x() * x.x() + x.y() * x.y() > inner * inner;
  if (!electrostatic_force_N_.empty()) p.force_N[i] += electrostatic_force_N_[i];
  if (base > 0.0 || lid > 0.0 || near_side || wall_contact_mask_[i] != 0 ||
      (!wall_bridge_mask_.empty() && wall_bridge_mask_[i] != 0))
    WallContacts(i, base, lid, counters, events);
}

void Simulation::WallContacts(std::size_t i, double base_overlap_m, double lid_overlap_m,
                              CollisionCounters& counters, std::vector<ChargeEvent>* events) {
  auto& p = particles_;
  const double dt = options_.time_step_s;
  const Vec3& x = p.position_m[i];
  const double r = p.radius_m[i];
  // Wall contacts: r* = r_i, m* = m_i (the wall is a rigid half-space).
  const WallGap gaps[kNumWalls] = {{base_overlap_m, Vec3::UnitZ()},
                                   {lid_overlap_m, -Vec3::UnitZ()},
                                   SideGap(options_.container, x, r)};
  Vec3 force = Vec3::Zero();
  Vec3 torque = Vec3::Zero();
  std::uint8_t mask = wall_contact_mask_[i];
  const bool capillary = !wall_bridge_mask_.empty();
  std::uint8_t bridges = capillary ? wall_bridge_mask_[i] : 0;
  for (int w = 0; w < kNumWalls; ++w) {
    const std::uint8_t bit = static_cast<std::uint8_t>(1u << w);
    Vec3& xi = wall_tangential_displacement_m_[kNumWalls * i + static_cast<std::size_t>(w)];
    const std::size_t slot = kNumWalls * i + static_cast<std::size_t>(w);
    if (gaps[w].overlap_m <= 0.0) {
      if (mask & bit) {
        mask = static_cast<std::uint8_t>(mask & ~bit);
        xi.setZero();
        if (wall_charge_) wall_contact_area_m2_[slot] = wall_max_contact_area_m2_[slot] = 0.0;
        if (record_writer_) record_writer_->WallContactEnded(slot);
      }
      if (bridges & bit) {
        // The side's gap is not computed away from it (SideGap gives -1).
        if (w == 2) {
          const double rho = std::sqrt(x.x() * x.x() + x.y() * x.y());
          const double gap = options_.container.radius_m - r - rho;
          if (rho > 0.0) StretchedBridge(i, w, gap, Vec3(-x.x() / rho, -x.y() / rho, 0.0), bridges, force);
          else bridges = static_cast<std::uint8_t>(bridges & ~bit);
        } else {
          StretchedBridge(i, w, -gaps[w].overlap_m, gaps[w].normal, bridges, force);
        }
      }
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
    if (!(mask & bit)) {
      mask |= bit;
      if (vibrating_) charge_commit_.BeginWallContact(slot);
      const double speed = -kin.relative_velocity_m_per_s.dot(kin.normal);
      ++counters.wall_impacts[w];
      counters.wall_impact_speed_sum_m_per_s += speed;
      counters.max_impact_speed_m_per_s = std::max(counters.max_impact_speed_m_per_s, speed);
      // A bridge forms at first touch if the humidity allows one (and one
      // still stretched from an earlier touch is kept).
      if (capillary && bridge_of_particle_[i].exists()) bridges |= bit;
    }
    // While touching, a bridge pulls with its force at contact, F_0; it also
    // loads the contact, so it raises the Coulomb limit.
    const double pull = (bridges & bit) ? bridge_of_particle_[i].force_at_contact_N : 0.0;
    const ContactForce f = HertzMindlinForce(pw_, kin, dt, xi, pull);
    force += (f.normal_force_N - pull) * kin.normal + f.tangential_force_N;
    torque += lever * (-kin.normal.cross(f.tangential_force_N));
    if (wall_charge_) {
      const double area = area_law_.Area_m2(r, kin.overlap_m, area_correction_pw_);
      const double previous = wall_contact_area_m2_[slot];
      const double increment =
          AreaIncrement_m2(area_law_, area, wall_contact_area_m2_[slot], wall_max_contact_area_m2_[slot]);
      if (record_writer_)
        record_writer_->WallGrowth(slot, previous, area, increment, vibrating_, wall_pending_area_m2_[slot]);
      if (increment > 0.0 && vibrating_) {  // settling only prepares the bed
        if (wall_pending_area_m2_[slot] == 0.0)
          events->push_back(ChargeEvent{static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(w), true,
                                        static_cast<std::uint32_t>(slot)});
        wall_pending_area_m2_[slot] += increment;
      }
    }
  }
  wall_contact_mask_[i] = mask;
  if (capillary) wall_bridge_mask_[i] = bridges;
  p.force_N[i] += force;
  p.torque_N_m[i] += torque;
}

void Simulation::StretchedBridge(std::size_t i, int w, double gap_m, const Vec3& normal, std::uint8_t& bridges,
                                 Vec3& force) {
  const CapillaryBridge& b = bridge_of_particle_[i];
  if (gap_m > b.rupture_distance_m) {
    bridges = static_cast<std::uint8_t>(bridges & ~(1u << w));
    return;
  }
  force -= b.Force_N(std::max(gap_m, 0.0)) * normal;  // towards the wall; through the centre, so no torque
}

void Simulation::PairRows(std::uint32_t first, std::uint32_t last, ThreadScratch& s, std::uint32_t boundary,
                          std::vector<ChargeEvent>& events) {
  auto& p = particles_;
  const double dt = options_.time_step_s;
  const auto row = neighbors_.row_begin();
  const auto nbr = neighbors_.neighbor();
  const auto touching = neighbors_.in_contact();
  const auto history = neighbors_.tangential_displacement_m();
  const bool charging = wall_charge_ != nullptr;
  const auto area = neighbors_.contact_area_m2();
  const auto max_area = neighbors_.max_contact_area_m2();
  const auto pending = neighbors_.pending_area_m2();
  // Particles below `boundary` are the thread's own; partners at or beyond
  // it go to its boundary zone (index j - boundary).
  Vec3* const force = p.force_N.data();
  Vec3* const torque = p.torque_N_m.data();
  Vec3* const zone_force = s.force_N.data();
  Vec3* const zone_torque = s.torque_N_m.data();
  for (std::uint32_t i = first; i < last; ++i) {
    const Vec3 xi = p.position_m[i];
    const double ri = p.radius_m[i];
    for (std::uint32_t k = row[i]; k < row[i + 1]; ++k) {
      const std::uint32_t j = nbr[k];
      const Vec3 d = xi - p.position_m[j];
      const double rsum = ri + p.radius_m[j];
      const double dist2 = d.squaredNorm();
      if (dist2 >= rsum * rsum) {
        if (touching[k]) {
          touching[k] = 0;
          history[k].setZero();
          if (charging) area[k] = max_area[k] = 0.0;
        }
        continue;
      }
      const double rj = p.radius_m[j];
      const double dist = std::sqrt(dist2);
      ContactKinematics kin;
      kin.overlap_m = rsum - dist;
      kin.normal = d * (1.0 / dist);
      const double lever_i = ri - 0.5 * kin.overlap_m;
      const double lever_j = rj - 0.5 * kin.overlap_m;
      kin.relative_velocity_m_per_s =
          p.velocity_m_per_s[i] - p.velocity_m_per_s[j] -
          (lever_i * p.angular_velocity_rad_per_s[i] + lever_j * p.angular_velocity_rad_per_s[j])
              .cross(kin.normal);
      kin.effective_radius_m = ri * rj / rsum;
      const double mi = p.mass_kg[i], mj = p.mass_kg[j];
      kin.effective_mass_kg = mi * mj / (mi + mj);
      if (!touching[k]) {
        touching[k] = 1;
        ++s.collisions.particle_impacts;
        const double speed = -kin.relative_velocity_m_per_s.dot(kin.normal);
        s.collisions.max_impact_speed_m_per_s = std::max(s.collisions.max_impact_speed_m_per_s, speed);
      }
      const ContactForce f = HertzMindlinForce(pp_, kin, dt, history[k]);
      const Vec3 fij = f.normal_force_N * kin.normal + f.tangential_force_N;
      const Vec3 lever_torque = -kin.normal.cross(f.tangential_force_N);  // T = R x F_t, R = -lever n
      force[i] += fij;
      torque[i] += lever_i * lever_torque;
      if (j < boundary) {
        force[j] -= fij;
        torque[j] += lever_j * lever_torque;
      } else {
        zone_force[j - boundary] -= fij;
        zone_torque[j - boundary] += lever_j * lever_torque;
      }
      if (charging) {
        const double increment = AreaIncrement_m2(
            area_law_, area_law_.Area_m2(kin.effective_radius_m, kin.overlap_m, area_correction_pp_), area[k],
            max_area[k]);
        if (increment > 0.0 && vibrating_) {  // settling only prepares the bed
          if (pending[k] == 0.0) events.push_back(ChargeEvent{i, j, false, k});
          pending[k] += increment;
        }
      }
    }
  }
}

void Simulation::PairForcesAndKick(bool kick) {
  auto& p = particles_;
  const auto n = static_cast<std::uint32_t>(p.size());
  const int threads = options_.num_threads;
  // The next drift's displacements, for the next step's choice of path.
  const bool predict = kick && PipelinedStepApplies();
  detail::RunOnThreads(threads, n, [&](int t, int num) {
    ThreadScratch& mine = scratch_[static_cast<std::size_t>(t)];
    const auto [first, last] = RowBlock(n, t, num);
    // Partners j > i beyond the own block go to the boundary zone.
    ClearBoundaryZone(mine, last);
    PairRows(first, last, mine, last, mine.charge_events);
    detail::ThreadBarrier(num);
    double next_d2 = 0.0;
    for (std::uint32_t i = first; i < last; ++i) {
      AddThreadForces(i, num);
      if (kick) SecondKick(i, predict ? &next_d2 : nullptr);
    }
    mine.next_displacement_m2 = next_d2;
  });
  double next_d2 = 0.0;
  for (const auto& s : scratch_) next_d2 = std::max(next_d2, s.next_displacement_m2);
  next_drift_keeps_list_ = predict && next_d2 <= neighbors_.RebuildThreshold_m2();
}

void Simulation::UpdateElectrostaticForces() {
  const auto& p = particles_;
  const auto n = static_cast<std::uint32_t>(p.size());
  const double beta = options_.charging.ImageFactor();
  const auto& box = options_.container;
  const double k_coulomb = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m);
  detail::RunOnThreads(options_.num_threads, n, [&](int t, int num) {
    const auto [first, last] = RowBlock(n, t, num);
    for (std::uint32_t i = first; i < last; ++i) {
      const double q = p.charge_C[i];
      if (q == 0.0) {
        electrostatic_force_N_[i].setZero();
        continue;
      }
      const Vec3& x = p.position_m[i];
      Vec3 f = q * contact_field_->CentreField_V_per_m(i);
      // Image attraction to the nearest wall: charge -beta q at the mirror
      // point, F = beta q^2 / (4 pi eps0 (2h)^2) towards the wall.
      const double rho = std::hypot(x.x(), x.y());
      const double h_base = x.z(), h_lid = box.height_m - x.z(), h_side = box.radius_m - rho;
      double h = h_base;
      Vec3 towards = -Vec3::UnitZ();
      if (h_lid < h) {
        h = h_lid;
        towards = Vec3::UnitZ();
      }
      if (h_side < h && rho > 0.0) {
        h = h_side;
        towards = Vec3(x.x() / rho, x.y() / rho, 0.0);
      }
      if (h > 0.0) f += (beta * k_coulomb * q * q / (4.0 * h * h)) * towards;
      electrostatic_force_N_[i] = f;
    }
  });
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
    for (int w = 0; w < kNumWalls; ++w) d.wall_contacts[w] += (wall_contact_mask_[i] >> w) & 1;
    if (!wall_bridge_mask_.empty() && wall_bridge_mask_[i] != 0) {
      ++d.wall_bridges;
      if ((wall_bridge_mask_[i] & ~wall_contact_mask_[i]) != 0) ++d.stretched_wall_bridges;
    }
  }
  d.centre_of_mass_height_m = mz / mass;
  d.experiment_time_s = options_.charging.acceleration * d.vibration_time_s;
  d.charge_transfers = charge_commit_.charge_transfers();
  const double beta = options_.charging.ImageFactor();
  for (std::size_t i = 0; i < p.size(); ++i) {
    d.particle_charge_C += p.charge_C[i];
    if (wall_contact_mask_[i] != 0 && charge_commit_.mechanisms().has_wall_hold() &&
        charge_commit_.mechanisms().HeldOnWall(p.charge_C[i], p.radius_m[i], p.mass_kg[i], options_.gravity_m_per_s2, beta)) {
      ++d.held_on_wall;
      continue;
    }
    d.collected_charge_C += p.charge_C[i];
    d.collected_mass_kg += p.mass_kg[i];
  }
  if (d.collected_mass_kg > 0.0) d.charge_per_mass_uC_per_kg = 1e6 * d.collected_charge_C / d.collected_mass_kg;
  if (wall_charge_) d.wall_charge_C = wall_charge_->TotalCharge_C();
  d.charge_ledger = charge_commit_.ledger();
  for (const std::uint8_t touching : neighbors_.in_contact()) d.particle_contacts += touching;
  d.collisions = collisions_;
  return d;
}

template <class Visitor>
void Simulation::VisitState(Visitor& v) {
  // What the saved run was made with; a different choice would not go on
  // as it would have.
  std::int64_t count = static_cast<std::int64_t>(particles_.size()), threads = options_.num_threads;
  double dt = options_.time_step_s;
  bool charging = options_.charging.enabled, field = contact_field_ != nullptr;
  v("options/particle_count", count);
  v("options/threads", threads);
  v("options/time_step_s", dt);
  v("options/charging", charging);
  v("options/contact_field", field);
  if constexpr (Visitor::kLoading) {
    v.Expect("options/particle_count", static_cast<std::size_t>(count), particles_.size());
    v.Expect("options/threads", static_cast<std::size_t>(threads), static_cast<std::size_t>(options_.num_threads));
    if (dt != options_.time_step_s) {
      std::ostringstream out;
      out << std::setprecision(17) << "checkpoint: it was made with run.time_step_s = " << dt << " s, this run has "
          << options_.time_step_s << " s";
      throw InputError(out.str());
    }
    v.Expect("options/charging", charging ? 1 : 0, options_.charging.enabled ? 1 : 0);
    v.Expect("options/contact_field", field ? 1 : 0, contact_field_ ? 1 : 0);
  }
  auto particles = v.Nested("particles");
  particles_.VisitState(particles);
  auto neighbors = v.Nested("neighbors");
  neighbors_.VisitState(neighbors, wall_charge_ != nullptr);
  v.Sized("wall_contact_mask", wall_contact_mask_);
  v.Sized("wall_tangential_displacement_m", wall_tangential_displacement_m_);
  // Only runs with liquid bridges have (and need) this entry.
  if (options_.capillary.enabled) v.Sized("wall_bridge_mask", wall_bridge_mask_);
  v.Sized("wall_contact_area_m2", wall_contact_area_m2_);
  v.Sized("wall_max_contact_area_m2", wall_max_contact_area_m2_);
  v.Sized("wall_pending_area_m2", wall_pending_area_m2_);
  v.Sized("electrostatic_force_N", electrostatic_force_N_);
  if (wall_charge_) {
    auto wall = v.Nested("wall_charge");
    wall_charge_->VisitState(wall);
  }
  if (contact_field_) {
    auto field_state = v.Nested("contact_field");
    contact_field_->VisitState(field_state, wall_charge_.get(), options_.num_threads);
  }
  v("field_refreshes", field_refreshes_);
  v("field_refresh_counts/interval", field_refresh_counts_.interval);
  v("field_refresh_counts/particle_motion", field_refresh_counts_.particle_motion);
  v("field_refresh_counts/wall_motion", field_refresh_counts_.wall_motion);
  v("field_refresh_counts/particle_charge", field_refresh_counts_.particle_charge);
  v("field_refresh_counts/wall_charge", field_refresh_counts_.wall_charge);
  charge_commit_.VisitState(v);
  v("collisions/particle_impacts", collisions_.particle_impacts);
  v("collisions/wall_impacts", collisions_.wall_impacts);
  v("collisions/wall_impact_speed_sum_m_per_s", collisions_.wall_impact_speed_sum_m_per_s);
  v("collisions/max_impact_speed_m_per_s", collisions_.max_impact_speed_m_per_s);
  v("time_s", time_s_);
  v("vibration_time_s", vibration_time_s_);
  v("vibrating", vibrating_);
  v("step_count", step_count_);
  v("vibration_start_step", vibration_start_step_);
  v("next_drift_keeps_list", next_drift_keeps_list_);
  v("pipelined_steps", pipelined_steps_);
}

void Simulation::SaveState(StateArchive& archive) const {
  for (const auto& s : scratch_)
    if (!s.charge_events.empty() || !s.pair_events.empty())
      throw std::logic_error("Simulation::SaveState: charge transfers are pending; call CommitChargeTransfers first");
  if (derived_state_stale_)
    throw std::logic_error("Simulation::SaveState: the particles were changed since the last step");
  StateSaver saver(archive, "simulation/");
  const_cast<Simulation*>(this)->VisitState(saver);  // the saver only reads
}

void Simulation::RestoreState(const StateArchive& archive) {
  StateLoader loader(archive, "simulation/");
  VisitState(loader);
  // The visitors have checked every array's length against the bed and
  // every index against what it indexes.
  CacheInverseMasses();
  derived_state_stale_ = false;
  for (auto& s : scratch_) {
    s.charge_events.clear();
    s.pair_events.clear();
    s.collisions = CollisionCounters{};
  }
}

std::size_t Simulation::MemoryBytes() const {
  std::size_t bytes = particles_.MemoryBytes() + neighbors_.MemoryBytes() +
                      wall_contact_mask_.capacity() + wall_bridge_mask_.capacity() +
                      bridge_of_particle_.capacity() * sizeof(CapillaryBridge) +
                      wall_tangential_displacement_m_.capacity() * sizeof(Vec3);
  for (const auto& s : scratch_)
    bytes += (s.force_N.capacity() + s.torque_N_m.capacity()) * sizeof(Vec3) +
             s.charge_events.capacity() * sizeof(ChargeEvent);
  bytes += (wall_contact_area_m2_.capacity() + wall_max_contact_area_m2_.capacity() +
            wall_pending_area_m2_.capacity()) * sizeof(double) +
           electrostatic_force_N_.capacity() * sizeof(Vec3);
  if (wall_charge_) bytes += wall_charge_->size() * (sizeof(WallPatch) + sizeof(double));
  if (contact_field_) bytes += contact_field_->MemoryBytes();
  return bytes;
}

}  // namespace tribo::dem
