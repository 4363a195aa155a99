// The DEM's charge commit: gathering the contacts with area pending, their
// fields along the contact normals, the transfers in order, the sub-models.
#include "tribo/dem/charge_commit.hpp"

#include <cmath>

#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/wall_impact_count.hpp"
#include "parallel.hpp"

namespace tribo::dem {

ChargeCommit::ChargeCommit(const ChargingOptions& charging, const CylinderContainer& container, int num_threads,
                           AreaCorrections area_corrections, std::size_t particles, std::size_t patches)
    : charging_(charging),
      container_(container),
      num_threads_(num_threads),
      area_corrections_(area_corrections),
      image_factor_(charging.ImageFactor()),
      mechanisms_(charging.mechanisms),
      relaxation_(charging.acceleration, mechanisms_),
      terms_(static_cast<std::size_t>(num_threads)) {
  if (mechanisms_.has_wall_potential_factor()) {
    patch_impacts_.assign(patches, 0.0);
    wall_contact_potential_factor_.assign(kNumWalls * particles, 1.0);
  }
}

void ChargeCommit::Relax(Bed& bed) {
  const ChargeDecay decay = relaxation_.AdvanceTo(bed.vibration_time_s);
  if (decay.particles_decay)
    for (double& q : bed.particles.charge_C) ledger_.leaked_C += Decay(q, decay.particle_factor);
  if (decay.wall_decays)
    for (double& q : bed.wall_charge.mutable_charge_C()) ledger_.wall_relaxed_C += Decay(q, decay.wall_factor);
}

void ChargeCommit::Gather(Bed& bed, std::vector<ChargeEvent>& events) {
  const ParticleArrays& p = bed.particles;
  for (const ChargeEvent& e : events) {
    const std::size_t i = e.i;
    const Vec3& x = p.position_m[i];
    const double r = p.radius_m[i];
    Pending c;
    c.event = e;
    if (e.with_wall) {
      c.area_m2 = bed.wall_pending_area_m2[e.slot];
      bed.wall_pending_area_m2[e.slot] = 0.0;
      // The point of the wall nearest to the centre (also for a contact
      // that has ended since its last increment).
      const auto wall = static_cast<Wall>(e.partner);
      if (wall == Wall::kSide) {
        const double rho = std::hypot(x.x(), x.y());
        const Vec3 radial = rho > 0.0 ? Vec3(x.x() / rho, x.y() / rho, 0.0) : Vec3::UnitX();
        c.contact = Vec3(container_.radius_m * radial.x(), container_.radius_m * radial.y(), x.z());
        c.outward = radial;
      } else {
        c.contact = Vec3(x.x(), x.y(), wall == Wall::kBase ? 0.0 : container_.height_m);
        c.outward = wall == Wall::kBase ? Vec3(-Vec3::UnitZ()) : Vec3(Vec3::UnitZ());
      }
    } else {
      c.area_m2 = bed.pair_pending_area_m2[e.slot];
      bed.pair_pending_area_m2[e.slot] = 0.0;
      const Vec3 d = p.position_m[e.partner] - x;
      const double dist = d.norm();
      c.outward = dist > 0.0 ? Vec3(d / dist) : Vec3::UnitZ();
      const double overlap = r + p.radius_m[e.partner] - dist;
      c.contact = x + (r - 0.5 * overlap) * c.outward;
    }
    if (c.area_m2 > 0.0) pending_.push_back(c);
  }
  events.clear();
}

// The condenser model (DESIGN.md 2.2) for every contact with pending area:
// wall contacts dq_i = -eps0 c_A alpha dA (V_c/delta_c + E_n) with the wall
// receiving -dq_i at the contact point; particle pairs exchange charge driven
// by the field alone. dA is the sum of the increments since the last commit;
// the contact point, the normal and E_n (other particles and wall charge, from
// the contact field) are taken at the commit, from the current positions.
void ChargeCommit::Commit(Bed& bed, ChargeRecordWriter* record) {
  const ChargingOptions& ch = charging_;
  ParticleArrays& p = bed.particles;
  WallChargeMesh& wall_charge = bed.wall_charge;
  const ContactField* field = bed.contact_field;
  const double beta = image_factor_;
  auto& commits = pending_;
  // The external field along each contact normal, split into the far parts
  // and per-coulomb terms of the near sources (the costly part: independent
  // per contact, so spread over the threads; the result does not depend on
  // their number). The reference direct summation is done below.
  const auto num_commits = static_cast<std::uint32_t>(commits.size());
  if (field && !ch.direct_contact_field) {
    detail::RunOnThreads(num_threads_, num_commits, [&](int t, int num) {
      const auto [first, last] = RowBlock(num_commits, t, num);
      ThreadTerms& mine = terms_[static_cast<std::size_t>(t)];
      mine.particle.clear();
      mine.patch.clear();
      for (std::uint32_t m = first; m < last; ++m) {
        Pending& c = commits[m];
        const ChargeEvent& e = c.event;
        c.thread = t;
        c.particle_terms_begin = static_cast<std::uint32_t>(mine.particle.size());
        c.patch_terms_begin = static_cast<std::uint32_t>(mine.patch.size());
        c.far_n_V_per_m = field->FieldAlongTerms(p, &wall_charge, e.i, c.contact, e.with_wall ? kNoSource : e.partner,
                                                 c.outward, ch.particle_field, ch.wall_charge_field, mine.particle,
                                                 mine.patch);
        c.particle_terms_end = static_cast<std::uint32_t>(mine.particle.size());
        c.patch_terms_end = static_cast<std::uint32_t>(mine.patch.size());
      }
    });
  }
  // The charge transfers, in order, each in the field of the charges as the
  // earlier ones have left them.
  const auto patch_charge = wall_charge.charge_C();
  const ChargeRecordWriter::Bed record_bed{p, wall_charge, field, bed.vibration_time_s};
  if (record && !commits.empty()) {
    record->CommitStart(record_bed);
    // The wall events' fields that only the positions set, on the threads.
    record_places_.clear();
    for (const Pending& c : commits)
      if (c.event.with_wall)
        record_places_.push_back({c.contact, c.outward, c.event.i, kNoSource,
                                  wall_charge.PatchAt(static_cast<Wall>(c.event.partner), c.contact)});
    record->PrepareWallEvents(record_bed, record_places_);
  }
  for (const Pending& c : commits) {
    const ChargeEvent& e = c.event;
    const std::size_t i = e.i;
    const double r = p.radius_m[i];
    double external_n = 0.0;
    if (ch.direct_contact_field) {
      Vec3 external = Vec3::Zero();
      if (ch.particle_field)
        external += DirectField_V_per_m(p.position_m, p.charge_C, c.contact, i, e.with_wall ? kNoSource : e.partner);
      if (ch.wall_charge_field) external += wall_charge.Field_V_per_m(c.contact);
      external_n = external.dot(c.outward);
    } else if (field) {
      const ThreadTerms& terms = terms_[static_cast<std::size_t>(c.thread)];
      external_n = c.far_n_V_per_m;
      for (std::uint32_t s = c.particle_terms_begin; s < c.particle_terms_end; ++s) {
        const ContactField::SourceTerm& term = terms.particle[s];
        external_n += p.charge_C[term.source] * term.per_charge;
      }
      for (std::uint32_t s = c.patch_terms_begin; s < c.patch_terms_end; ++s) {
        const ContactField::SourceTerm& term = terms.patch[s];
        external_n += patch_charge[term.source] * term.per_charge;
      }
    }
    if (e.with_wall) {
      const double transfer = area_corrections_.particle_wall * ch.acceleration * c.area_m2;
      const std::size_t patch = wall_charge.PatchAt(static_cast<Wall>(e.partner), c.contact);
      // WallContamination: a contact's Delta phi is set when it begins, by
      // the impacts its patch took before (CountWallImpact).
      double contact_field = ch.ContactField_V_per_m();
      bool new_impact = false;
      if (!wall_contact_potential_factor_.empty()) {
        double& factor = wall_contact_potential_factor_[e.slot];
        if (factor < 0.0) {
          new_impact = true;
          factor = 1.0;
          if (!patch_impacts_.empty()) factor = CountWallImpact(mechanisms_, patch_impacts_[patch], ch.acceleration);
        }
        contact_field *= factor;
      }
      if (record)
        record->Wall(record_bed, ChargeRecordWriter::WallTransfer{i, e.slot, patch, c.contact, c.outward, transfer,
                                                                  external_n, new_impact});
      const double q_old = p.charge_C[i];
      const double q_new = ImplicitChargeUpdate(q_old, transfer, contact_field + external_n, SelfFieldPerCharge(r, beta));
      p.charge_C[i] = q_new;
      if (ch.grounded_wall)
        ledger_.grounded_C += q_old - q_new;
      else
        wall_charge.Deposit(patch, q_old - q_new);
      if (mechanisms_.has_charge_limit()) LimitCharge(p, i);
    } else {
      const std::size_t j = e.partner;
      const double transfer = area_corrections_.particle_particle * ch.acceleration * c.area_m2;
      if (record)
        record->Pair(record_bed, ChargeRecordWriter::PairTransfer{i, j, c.contact, c.outward, transfer, external_n});
      const double dq = PairChargeTransfer_C(p.charge_C[i], p.charge_C[j], r, p.radius_m[j], transfer, external_n);
      p.charge_C[i] += dq;
      p.charge_C[j] -= dq;
      if (mechanisms_.has_charge_limit()) {
        LimitCharge(p, i);
        LimitCharge(p, j);
      }
    }
    ++charge_transfers_;
  }
  if (record && !commits.empty()) record->CommitEnd(record_bed);
  commits.clear();
}

void ChargeCommit::LimitCharge(ParticleArrays& particles, std::size_t i) {
  double& q = particles.charge_C[i];
  const double kept = ChargeKeptUnderCap_C(q, mechanisms_.ParticleChargeLimit_C(particles.radius_m[i], image_factor_));
  ledger_.discharged_C += q - kept;
  q = kept;
}

bool ChargeCommit::GiveInitialCharge(ParticleArrays& particles) {
  if (!mechanisms_.has_initial_charge() || initial_charge_given_) return false;
  initial_charge_given_ = true;
  for (std::size_t i = 0; i < particles.size(); ++i) {
    const double q = mechanisms_.InitialCharge_C(particles.id[i], particles.mass_kg[i]);
    particles.charge_C[i] += q;
    ledger_.initial_C += q;
  }
  if (mechanisms_.has_charge_limit())
    for (std::size_t i = 0; i < particles.size(); ++i) LimitCharge(particles, i);
  return true;
}

}  // namespace tribo::dem
