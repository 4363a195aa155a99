// The reduced forward model: the DEM's charge commit replayed on a charge record (the field
// approximation is stated in reduced_kinetics.hpp), and the records' HDF5 cache.
#include "tribo/calibration/reduced_kinetics.hpp"

#include <H5Cpp.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cinttypes>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>

#include "tribo/dem/charge_relaxation.hpp"
#include "tribo/dem/charge_transfer.hpp"
#include "tribo/dem/container.hpp"
#include "tribo/dem/errors.hpp"
#include "tribo/dem/wall_impact_count.hpp"

namespace tribo::calibration {
namespace fs = std::filesystem;

namespace {

// Hertz area a = pi r delta of a wall contact under the area law, in the
// softened units of the record (c_A converts the overlap to the real one).
double LawArea(const dem::ContactAreaLaw& law, double hertz_area_m2, double radius_m, double area_correction) {
  return law.Area_m2(radius_m, hertz_area_m2 / (dem::kPi * radius_m), area_correction);
}

// Two area laws that give every contact the same area.
bool SameAreaLaw(const dem::ContactAreaLaw& a, const dem::ContactAreaLaw& b) {
  return a.only_new_area == b.only_new_area && a.overlap_exponent == b.overlap_exponent &&
         (a.IsHertz() || a.reference_overlap_m == b.reference_overlap_m);
}

// ReplayLanes with the number of side-by-side replays, lanes.size(), fixed
// at compile time: the loops over them unroll and their running sums stay in
// registers. Each lane has its own Delta phi, mechanisms and initial-charge
// scale. Near (every lane has a breakdown cap): the fields of the breakdown
// replay (the near spheres from the replay's charges, the far ones corrected
// per group, the wall's field corrected per wall zone) instead of the scaled
// field corrected per height layer.
template <std::size_t Width, bool Near>
std::vector<ReplayedSeries> ReplayLanesOfWidth(const dem::ChargeRecord& r, std::span<const ReplayLane> lanes,
                                               bool keep_touching) {
  const std::size_t n = r.mass_kg.size(), patches = r.patches();
  constexpr std::size_t K = Width;
  using PerReplay = std::array<double, Width>;
  const double alpha = r.acceleration, beta = r.image_factor;
  // The record's fields were met at its own Delta phi; the baseline scales
  // them. A record made at Delta phi = 0 (an initial charge's relaxation)
  // has no contact field to scale: it replays Delta phi = 0 alone.
  PerReplay drive;
  std::array<const dem::ChargeMechanisms*, Width> mech;
  for (std::size_t k = 0; k < K; ++k) {
    const double phi = lanes[k].work_function_difference_eV;
    if (phi != 0.0 && r.work_function_difference_eV == 0.0)
      throw InputError("a charge record made at Delta phi = 0 replays only Delta phi = 0; asked for " +
                       std::to_string(phi) + " eV");
    drive[k] = phi == 0.0 ? 0.0 : phi / r.work_function_difference_eV * r.contact_field_V_per_m;
    mech[k] = lanes[k].mechanisms;
  }
  // The area law once when every lane has the same (the division of a wall
  // increment is then made once per event), else per lane.
  bool one_law = true, contamination = false, initial_charge = false, hold = false;
  for (std::size_t k = 0; k < K; ++k) {
    one_law = one_law && SameAreaLaw(mech[k]->area_law(), mech[0]->area_law());
    contamination = contamination || mech[k]->has_wall_potential_factor();
    initial_charge = initial_charge || mech[k]->has_initial_charge();
    hold = hold || mech[k]->has_wall_hold();
  }
  const dem::ContactAreaLaw& law = mech[0]->area_law();
  constexpr bool limit = Near;

  // State of the K replays side by side (entry K x + k), so that the record
  // is read once for all. Charges are stored divided by a common factor
  // (particles' and wall's), so that a relaxation, which scales every
  // charge alike, costs O(1): q = stored * scale. Renormalized before the
  // factor underflows.
  std::vector<double> q(n * K, 0.0), patch(patches * K, 0.0), impacts, factor, bound;
  PerReplay scale_p, scale_w;
  scale_p.fill(1.0);
  scale_w.fill(1.0);
  auto renormalize = [](std::vector<double>& v, std::size_t k, double& s) {
    for (std::size_t x = k; x < v.size(); x += K) v[x] *= s;
    s = 1.0;
  };
  if (contamination) {
    impacts.assign(patches, 0.0);
    factor.assign(dem::kNumWalls * n * K, 1.0);
  }
  if (limit) {
    bound.resize(n * K);
    for (std::uint32_t i = 0; i < n; ++i)
      for (std::size_t k = 0; k < K; ++k) bound[K * i + k] = mech[k]->ParticleChargeLimit_C(r.radius_m[i], beta);
  }
  // Per sphere: its own surface field per coulomb, 1 / (4 pi eps0 r^2), and with its wall image (the DEM's).
  std::vector<double> own_field(n), self(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    own_field[i] = dem::PairIncrement::SurfaceFieldPerCharge(r.radius_m[i]);
    self[i] = dem::SelfFieldPerCharge(r.radius_m[i], beta);
  }
  // Layer correction: the particle field is the recorded one scaled, plus,
  // per height layer, the layer field times the difference between the
  // replay's charge per kg there and the scaled record's. Spheres are in the
  // layers of the last sample (all in layer 0 before the first); a sphere
  // that changes layer at a sample carries its mass and charge along.
  // With Near the "layers" are the record's groups of the far spheres.
  constexpr int L = Near ? dem::ChargeRecord::kGroups : dem::ChargeRecord::kLayers;
  const std::vector<std::uint8_t>& sample_zone = Near ? r.sample_group : r.sample_layer;
  const std::vector<double>& commit_zone_charge = Near ? r.commit_group_charge_C_per_kg : r.commit_layer_charge_C_per_kg;
  const std::vector<float>& zone_field = Near ? r.far_group_field_V_per_m_per_C_per_kg : r.layer_field_V_per_m_per_C_per_kg;
  std::vector<std::uint8_t> layer_of(n, 0);
  // layer_charge: L x K, each layer's charge in each replay; correction: per layer and replay.
  std::vector<double> layer_mass(L, 0.0), layer_charge(K * L, 0.0);
  std::array<PerReplay, L> correction;
  std::vector<std::uint32_t> layer_count(L, 0);
  layer_count[0] = static_cast<std::uint32_t>(n);
  auto assign_layers = [&](std::size_t sample) {
    const std::uint8_t* next = &sample_zone[sample * n];
    for (std::uint32_t i = 0; i < n; ++i) {
      if (i % 8 == 0 && i + 8 <= n && std::memcmp(next + i, &layer_of[i], 8) == 0) {  // most spheres stay
        i += 7;
        continue;
      }
      const std::uint8_t from = layer_of[i], to = next[i];
      if (from == to) continue;
      layer_mass[to] += r.mass_kg[i];
      ++layer_count[to];
      for (std::size_t k = 0; k < K; ++k) layer_charge[K * to + k] += q[K * i + k] * scale_p[k];
      if (--layer_count[from] == 0) {  // empty: exactly nothing, not a rounding residue
        layer_mass[from] = 0.0;
        std::fill_n(&layer_charge[K * from], K, 0.0);
      } else {
        layer_mass[from] -= r.mass_kg[i];
        for (std::size_t k = 0; k < K; ++k) layer_charge[K * from + k] -= q[K * i + k] * scale_p[k];
      }
      layer_of[i] = to;
    }
  };
  // With Near, the wall field likewise: each wall zone's charge in each
  // replay (Z x K), and per zone and replay its difference from the scaled record's.
  constexpr int Z = Near ? dem::ChargeRecord::kWallZones : 0;
  std::vector<double> zone_charge(Z * K, 0.0);
  std::array<PerReplay, Z> wall_correction;
  std::vector<dem::ChargeLedger> ledger(K);
  PerReplay particles{}, wall{};  // running totals
  // Per replay: the charge lost to the gas, and scratch for one event.
  PerReplay discharged{}, external, moved;
  // The breakdown cap on sphere i, whose charge in replay k is now `value`
  // (not yet counted in the particles' total); returns the charge kept.
  auto cap = [&](std::uint32_t i, std::size_t k, double value) {
    const double kept = dem::ChargeKeptUnderCap_C(value, bound[K * i + k]);
    discharged[k] += value - kept;
    return kept;
  };
  // The initial charge still on the particles: on a baseline record not part
  // of the field ratio, its field is that of a charge in proportion to mass
  // (the layer correction); on the record of an initial charge's relaxation
  // (initial_charge_C != 0) the recorded fields hold it, and the ratio is of
  // all the particles' charge.
  const bool initial_in_record = r.initial_charge_C != 0.0;
  PerReplay initial{};
  double total_mass = 0.0;
  for (const double m : r.mass_kg) total_mass += m;
  if (initial_charge) {
    for (std::size_t k = 0; k < K; ++k) {
      if (!mech[k]->has_initial_charge()) continue;
      for (std::uint32_t i = 0; i < n; ++i) {
        double& x = q[K * i + k];
        x = mech[k]->InitialCharge_C(i, r.mass_kg[i]) * lanes[k].initial_scale;
        ledger[k].initial_C += x;
        if (limit) x = cap(i, k, x);
        particles[k] += x;
      }
      if (!initial_in_record) initial[k] = particles[k];
      layer_charge[k] = particles[k];  // every sphere in layer 0
    }
  }
  layer_mass[0] = total_mass;
  // Leakage and wall relaxation, exact between any two times (the DEM's
  // clock and decay, dem::ChargeRelaxation), on the common factors and the
  // running totals.
  std::array<dem::ChargeRelaxation, Width> relaxation;
  for (std::size_t k = 0; k < K; ++k) relaxation[k] = dem::ChargeRelaxation(alpha, *mech[k]);
  auto relax = [&](double vibration_time_s) {
    for (std::size_t k = 0; k < K; ++k) {
      const dem::ChargeDecay decay = relaxation[k].AdvanceTo(vibration_time_s);
      if (decay.particles_decay) {
        const double f = decay.particle_factor;
        scale_p[k] *= f;
        if (scale_p[k] < 1e-150) renormalize(q, k, scale_p[k]);
        ledger[k].leaked_C += dem::Decay(particles[k], f);
        initial[k] *= f;
        for (int c = 0; c < L; ++c) layer_charge[K * c + k] *= f;
      }
      if (decay.wall_decays) {
        const double f = decay.wall_factor;
        scale_w[k] *= f;
        if (scale_w[k] < 1e-150) renormalize(patch, k, scale_w[k]);
        ledger[k].wall_relaxed_C += dem::Decay(wall[k], f);
        for (int z = 0; z < Z; ++z) zone_charge[K * z + k] *= f;
      }
    }
  };

  std::vector<ReplayedSeries> out(K);
  PerReplay ratio_p, ratio_w;
  // The next sum commit (ChargeRecord::kPairSumCommits) from commit `from`
  // on, and the range of its events: summed pairs, each applied after the
  // earlier commit it names (ChargeRecord::apply_after_commit).
  std::size_t holder = 0;
  std::uint64_t deferred = 0, deferred_end = 0;
  auto find_holder = [&](std::size_t from) {
    for (holder = from; holder < r.commits(); ++holder) {
      const std::uint64_t begin = r.commit_first_event[holder], end = r.commit_first_event[holder + 1];
      if (begin < end && r.apply_after_commit[begin] != holder) {
        deferred = begin;
        deferred_end = end;
        return;
      }
    }
    deferred = deferred_end = 0;
  };
  find_holder(0);
  std::size_t commit = 0;
  for (std::size_t s = 0; s < r.samples(); ++s) {
    for (; commit < r.sample_commits[s]; ++commit) {
      if (commit == holder) {  // its summed pairs were applied after the commits they name
        find_holder(commit + 1);
        continue;
      }
      relax(r.commit_vibration_time_s[commit]);
      // The far field's ratio: the replay's charge moved by contacts over the record's.
      const double rec_p = r.commit_particle_charge_C[commit], rec_w = r.commit_wall_charge_C[commit];
      for (std::size_t k = 0; k < K; ++k) {
        ratio_p[k] = rec_p != 0.0 ? (particles[k] - initial[k]) / rec_p : 0.0;
        ratio_w[k] = rec_w != 0.0 ? wall[k] / rec_w : 0.0;
        for (int c = 0; c < L; ++c)
          correction[c][k] = (layer_mass[c] > 0.0 ? layer_charge[K * c + k] / layer_mass[c] : 0.0) -
                                  ratio_p[k] * commit_zone_charge[L * commit + c];
        for (int z = 0; z < Z; ++z)
          wall_correction[z][k] = zone_charge[K * z + k] - ratio_w[k] * r.commit_wall_zone_charge_C[Z * commit + z];
      }
      PerReplay inv_p, inv_w;
      for (std::size_t k = 0; k < K; ++k) {
        inv_p[k] = 1.0 / scale_p[k];
        inv_w[k] = 1.0 / scale_w[k];
      }
      const std::uint64_t first = r.commit_first_event[commit], last = r.commit_first_event[commit + 1];
      // The commit's events, then the summed pairs applied after it.
      std::uint64_t run_end = deferred;
      while (run_end < deferred_end && r.apply_after_commit[run_end] == commit) ++run_end;
      for (int part = 0; part < 2; ++part)
      for (std::uint64_t e = part == 0 ? first : deferred, end = part == 0 ? last : run_end; e < end; ++e) {
        const std::uint32_t i = r.particle[e];
        const double pf = r.particle_field_V_per_m[e] - (Near ? r.near_particle_field_V_per_m[e] : 0.0);
        const double wf = r.wall_field_V_per_m[e];
        // The external field of each replay: the recorded far fields scaled,
        // plus the layer correction.
        const float* g = &zone_field[L * e];
        for (std::size_t k = 0; k < K; ++k) external[k] = pf * ratio_p[k] + wf * ratio_w[k];
        for (int c = 0; c < L; ++c) {
          const double gc = g[c];
          for (std::size_t k = 0; k < K; ++k) external[k] += gc * correction[c][k];
        }
        // The near spheres' field, from the replay's own charges.
        if constexpr (Near) {
          PerReplay near{};
          for (std::uint64_t t = r.event_first_near[e]; t < r.event_first_near[e + 1]; ++t) {
            const double f_t = r.near_field_V_per_m_per_C[t];
            const double* q_t = &q[K * r.near_source[t]];
            for (std::size_t k = 0; k < K; ++k) near[k] += f_t * q_t[k];
          }
          for (std::size_t k = 0; k < K; ++k) external[k] += near[k] * scale_p[k];
          const float* w = &r.wall_zone_field_V_per_m_per_C[Z * e];
          for (int z = 0; z < Z; ++z) {
            const double wz = w[z];
            for (std::size_t k = 0; k < K; ++k) external[k] += wz * wall_correction[z][k];
          }
        }
        if (r.flags[e] & dem::ChargeRecord::kWall) {
          const std::uint32_t p = r.partner[e];
          PerReplay f;
          f.fill(1.0);
          if (contamination) {
            double* slot = &factor[K * (dem::kNumWalls * i + r.patch_wall[p])];
            if (r.flags[e] & dem::ChargeRecord::kNewImpact) {
              // Each lane's factor from the patch's count before this impact; the impact counted once.
              const double before = impacts[p];
              for (std::size_t k = 0; k < K; ++k) {
                impacts[p] = before;
                slot[k] = dem::CountWallImpact(*mech[k], impacts[p], alpha);
              }
            }
            for (std::size_t k = 0; k < K; ++k) f[k] = slot[k];
          }
          // The increment of each lane's area law (one when the lanes share it).
          auto transfer_of = [&](const dem::ContactAreaLaw& lane_law) {
            double transfer = lane_law.only_new_area ? r.new_area_transfer_m2[e] : r.transfer_m2[e];
            if (!lane_law.IsHertz()) {
              const double radius = r.radius_m[i], low = r.area_low_m2[e], high = r.area_high_m2[e];
              const double c_a = r.wall_area_correction;
              transfer *= high > low ? (LawArea(lane_law, high, radius, c_a) - LawArea(lane_law, low, radius, c_a)) /
                                           (high - low)
                                     : LawArea(lane_law, high, radius, c_a) / high;
            }
            return dem::WallIncrement(transfer, self[i]);
          };
          std::array<dem::WallIncrement, Width> update{};
          if (one_law) update.fill(transfer_of(law));
          else
            for (std::size_t k = 0; k < K; ++k) update[k] = transfer_of(mech[k]->area_law());
          const double own = r.own_patch_field_V_per_m_C[e];
          double* qi = &q[K * i];
          double* pk = &patch[K * p];
          double* layer_i = &layer_charge[K * layer_of[i]];
          for (std::size_t k = 0; k < K; ++k) {
            const double q_old = qi[k] * scale_p[k];
            const double q_new = update[k](q_old, f[k] * drive[k] + external[k] + own * scale_w[k] * pk[k]);
            moved[k] = q_old - q_new;
            const double kept = limit ? cap(i, k, q_new) : q_new;
            particles[k] += kept - q_old;
            layer_i[k] += kept - q_old;
            qi[k] = kept * inv_p[k];
          }
          if (r.grounded_wall) {
            for (std::size_t k = 0; k < K; ++k) ledger[k].grounded_C += moved[k];
          } else {
            for (std::size_t k = 0; k < K; ++k) {
              pk[k] += moved[k] * inv_w[k];
              wall[k] += moved[k];
            }
            if constexpr (Near)
              for (std::size_t k = 0; k < K; ++k) zone_charge[K * r.patch_zone[p] + k] += moved[k];
          }
        } else {
          const std::uint32_t j = r.partner[e];
          const dem::PairIncrement update(r.transfer_m2[e], {own_field[i], own_field[j]});
          double* qi = &q[K * i];
          double* qj = &q[K * j];
          PerReplay to_i, to_j;  // what each sphere gained
          for (std::size_t k = 0; k < K; ++k) {
            const double a = qi[k] * scale_p[k], b = qj[k] * scale_p[k];
            const double dq = update(a, b, external[k]);
            double a_new = a + dq, b_new = b - dq;
            if (limit) {
              const double a_kept = cap(i, k, a_new), b_kept = cap(j, k, b_new);
              particles[k] += (a_kept - a_new) + (b_kept - b_new);
              a_new = a_kept;
              b_new = b_kept;
            }
            to_i[k] = a_new - a;
            to_j[k] = b_new - b;
            qi[k] = a_new * inv_p[k];
            qj[k] = b_new * inv_p[k];
          }
          double* layer_i = &layer_charge[K * layer_of[i]];
          double* layer_j = &layer_charge[K * layer_of[j]];
          if (layer_i == layer_j) {
            for (std::size_t k = 0; k < K; ++k) layer_i[k] += to_i[k] + to_j[k];
          } else {
            for (std::size_t k = 0; k < K; ++k) {
              layer_i[k] += to_i[k];
              layer_j[k] += to_j[k];
            }
          }
        }
      }
      deferred = run_end;
    }
    relax(r.sample_vibration_time_s[s]);
    for (std::size_t k = 0; k < K; ++k) {
      double charge = particles[k], mass = total_mass;  // the running total
      out[k].particle_charge_C.push_back(charge);
      if (keep_touching)
        for (std::uint64_t t = r.sample_first_touching[s]; t < r.sample_first_touching[s + 1]; ++t)
          out[k].touching_charge_C.push_back(q[K * r.touching[t] + k] * scale_p[k]);
      if (hold && mech[k]->has_wall_hold()) {
        for (std::uint64_t t = r.sample_first_touching[s]; t < r.sample_first_touching[s + 1]; ++t) {
          const std::uint32_t i = r.touching[t];
          const double qi = q[K * i + k] * scale_p[k];
          if (mech[k]->HeldOnWall(qi, r.radius_m[i], r.mass_kg[i], r.gravity_m_per_s2, beta)) {
            charge -= qi;
            mass -= r.mass_kg[i];
          }
        }
      }
      out[k].time_s.push_back(alpha * r.sample_vibration_time_s[s]);
      out[k].q_per_m_uC_per_kg.push_back(mass > 0.0 ? 1e6 * charge / mass : 0.0);
    }
    assign_layers(s);
  }
  for (std::size_t k = 0; k < K; ++k) {
    out[k].ledger = ledger[k];
    out[k].ledger.discharged_C = discharged[k];
  }
  return out;
}

// The breakdown cap replays with the near field (ReplayLanesOfWidth's Near).
template <std::size_t Width>
std::vector<ReplayedSeries> ReplayOfWidth(const dem::ChargeRecord& r, std::span<const ReplayLane> lanes,
                                          bool keep_touching) {
  if (lanes.front().mechanisms->has_charge_limit()) return ReplayLanesOfWidth<Width, true>(r, lanes, keep_touching);
  return ReplayLanesOfWidth<Width, false>(r, lanes, keep_touching);
}

// The breakdown table (ReducedChargingModel::CapTable): nodes at
// y_j = 10^(j / kCapNodesPerDecade) eV with the cap at kCapReferenceField.
constexpr double kCapReferenceField_V_per_m = 1.0e6;
constexpr int kCapNodesPerDecade = ReducedChargingModel::kCapNodesPerDecade;
constexpr int kCapNodesAhead = 1;

double CapNode_eV(int j) { return std::pow(10.0, static_cast<double>(j) / kCapNodesPerDecade); }

// E_bd when the breakdown cap is all that a replay reads of `mechanisms`
// beyond the baseline (Hertz areas on every growth, no relaxation,
// contamination, initial charge or adhesion) and it is a surface field
// (the limit goes as r^2); else 0.
double ScalingCapField_V_per_m(const dem::ChargeMechanisms& m, double image_factor) {
  if (!m.has_charge_limit() || m.has_wall_potential_factor() || m.has_initial_charge() || m.has_wall_hold() ||
      !m.area_law().IsHertz() || m.area_law().only_new_area || m.particle_decay_rate_per_s() != 0.0 ||
      m.wall_decay_rate_per_s() != 0.0)
    return 0.0;
  auto field = [&](double radius_m) {
    return m.ParticleChargeLimit_C(radius_m, image_factor) * (1.0 + image_factor) *
           dem::PairIncrement::SurfaceFieldPerCharge(radius_m);
  };
  const double a = field(1e-3), b = field(2e-4);
  return std::isfinite(a) && a > 0.0 && std::fabs(a - b) <= 1e-12 * a ? a : 0.0;
}

// out += w * s over what a series carries (q/m, the particles' charge, the ledger).
void AddScaled(ReplayedSeries& out, const ReplayedSeries& s, double w) {
  if (out.time_s.empty()) {
    out.time_s = s.time_s;
    out.q_per_m_uC_per_kg.assign(s.q_per_m_uC_per_kg.size(), 0.0);
    out.particle_charge_C.assign(s.particle_charge_C.size(), 0.0);
  }
  for (std::size_t k = 0; k < s.q_per_m_uC_per_kg.size(); ++k) out.q_per_m_uC_per_kg[k] += w * s.q_per_m_uC_per_kg[k];
  for (std::size_t k = 0; k < s.particle_charge_C.size(); ++k) out.particle_charge_C[k] += w * s.particle_charge_C[k];
  dem::ChargeLedger& l = out.ledger;
  l.initial_C += w * s.ledger.initial_C;
  l.leaked_C += w * s.ledger.leaked_C;
  l.wall_relaxed_C += w * s.ledger.wall_relaxed_C;
  l.discharged_C += w * s.ledger.discharged_C;
  l.grounded_C += w * s.ledger.grounded_C;
}

}  // namespace

std::vector<ReplayedSeries> ReplayLanes(const dem::ChargeRecord& r, std::span<const ReplayLane> lanes,
                                        bool keep_touching) {
  if (lanes.empty()) return {};
  for (const ReplayLane& lane : lanes)
    if (lane.mechanisms->has_charge_limit() != lanes.front().mechanisms->has_charge_limit())
      throw InputError("replays side by side either all have a breakdown cap or none has (their fields differ)");
  // Up to 8 replays in one pass over the record; more in passes of 8.
  constexpr std::size_t kMaxWidth = 8;
  if (lanes.size() > kMaxWidth) {
    std::vector<ReplayedSeries> out;
    for (std::size_t first = 0; first < lanes.size(); first += kMaxWidth) {
      std::vector<ReplayedSeries> part =
          ReplayLanes(r, lanes.subspan(first, std::min(kMaxWidth, lanes.size() - first)), keep_touching);
      for (auto& series : part) out.push_back(std::move(series));
    }
    return out;
  }
  switch (lanes.size()) {
    case 1: return ReplayOfWidth<1>(r, lanes, keep_touching);
    case 2: return ReplayOfWidth<2>(r, lanes, keep_touching);
    case 3: return ReplayOfWidth<3>(r, lanes, keep_touching);
    case 4: return ReplayOfWidth<4>(r, lanes, keep_touching);
    case 5: return ReplayOfWidth<5>(r, lanes, keep_touching);
    case 6: return ReplayOfWidth<6>(r, lanes, keep_touching);
    case 7: return ReplayOfWidth<7>(r, lanes, keep_touching);
    default: return ReplayOfWidth<8>(r, lanes, keep_touching);
  }
}

std::vector<ReplayedSeries> ReplayBatch(const dem::ChargeRecord& r, std::span<const double> phis,
                                        const dem::ChargeMechanisms& mechanisms, bool keep_touching,
                                        std::span<const double> initial_scale) {
  std::vector<ReplayLane> lanes(phis.size());
  for (std::size_t k = 0; k < phis.size(); ++k)
    lanes[k] = {phis[k], &mechanisms, initial_scale.empty() ? 1.0 : initial_scale[k]};
  return ReplayLanes(r, lanes, keep_touching);
}

ReplayedSeries ReplayCharging(const dem::ChargeRecord& r, double work_function_difference_eV,
                              const dem::ChargeMechanisms& mechanisms, bool keep_touching) {
  return std::move(ReplayBatch(r, std::span(&work_function_difference_eV, 1), mechanisms, keep_touching, {}).front());
}

ReducedChargingModel::ReducedChargingModel(Records records, Records relaxation)
    : records_(std::move(records)),
      relaxation_(std::move(relaxation)),
      cap_reference_(dem::ChargeSubModels{std::make_shared<dem::AirBreakdown>(
          dem::AirBreakdown::Options{kCapReferenceField_V_per_m})}) {
  for (const auto& [condition, list] : relaxation_) {
    const auto base = records_.find(condition);
    if (base == records_.end() || base->second.size() != list.size())
      throw InputError("the initial-charge relaxation records of the bed of " + condition.Describe() +
                       " do not match its charge records (one per realization)");
    for (std::size_t k = 0; k < list.size(); ++k) {
      const dem::ChargeRecord& a = *base->second[k];
      const dem::ChargeRecord& b = *list[k];
      if (const std::string why = b.Validate(); !why.empty())
        throw InputError("initial-charge relaxation record of the bed of " + condition.Describe() + ": " + why);
      // The same mechanics: the same samples and the same spheres touching a wall at each.
      if (b.initial_charge_C == 0.0 || b.work_function_difference_eV != 0.0 ||
          b.sample_vibration_time_s != a.sample_vibration_time_s || b.touching != a.touching ||
          b.sample_first_touching != a.sample_first_touching || b.mass_kg != a.mass_kg)
        throw InputError("the initial-charge relaxation record of the bed of " + condition.Describe() +
                         " is not a run at 0 eV with an initial charge on the same mechanics as its charge record");
    }
  }
  for (const auto& [condition, list] : records_) {
    if (list.empty()) throw InputError("the reduced model has no record of the bed of " + condition.Describe());
    for (const auto& record : list) {
      if (const std::string why = record->Validate(); !why.empty())
        throw InputError("charge record of the bed of " + condition.Describe() + ": " + why);
      if (record->samples() < 2)
        throw InputError("charge record of the bed of " + condition.Describe() + ": fewer than 2 samples");
      if (record->sample_vibration_time_s != list.front()->sample_vibration_time_s)
        throw InputError("charge records of the bed of " + condition.Describe() +
                         ": the realizations were sampled at different times");
    }
    for (const auto& record : list) cap_tables_.emplace(record.get(), std::make_shared<CapTable>());
    baseline_.emplace(condition, Series(condition, 1.0, dem::ChargeMechanisms{}).AsResponse());
  }
}

const std::vector<std::shared_ptr<const dem::ChargeRecord>>& ReducedChargingModel::RecordsOf(
    const BedCondition& condition) const {
  const auto it = records_.find(condition);
  if (it == records_.end())
    throw InputError("the reduced model has no record of the bed of " + condition.Describe());
  return it->second;
}

Prediction ReducedChargingModel::Predict(double work_function_difference_eV, const Measurement& m) const {
  const auto it = baseline_.find(BedCondition::Of(m));
  if (it == baseline_.end())
    throw InputError("the reduced model has no record of the bed of " + BedCondition::Of(m).Describe());
  const double per_eV = it->second.At(m.time_s);
  return {work_function_difference_eV * per_eV, per_eV};
}

double ReducedChargingModel::PredictWith(double work_function_difference_eV, const dem::ChargeMechanisms& mechanisms,
                                         const Measurement& m) const {
  return Series(BedCondition::Of(m), work_function_difference_eV, mechanisms).AsResponse().At(m.time_s);
}

std::vector<ReplayedSeries> ReducedChargingModel::SeriesAt(const BedCondition& condition,
                                                           std::span<const double> work_function_differences_eV,
                                                           const dem::ChargeMechanisms& mechanisms) const {
  const SeriesRequest one{work_function_differences_eV, &mechanisms};
  return std::move(SeriesAtMany(condition, std::span(&one, 1)).front());
}

std::vector<std::vector<ReplayedSeries>> ReducedChargingModel::SeriesAtMany(
    const BedCondition& condition, std::span<const SeriesRequest> requests) const {
  // Every path returns the mean over the realizations (AddScaled).
  const auto& records = RecordsOf(condition);
  const double share = 1.0 / static_cast<double>(records.size());
  std::vector<std::vector<ReplayedSeries>> out(requests.size());
  const auto relaxation = relaxation_.find(condition);
  // How each request is replayed: from the cap's table, one lane per Delta
  // phi with the cap (nonlinear), or linear (1 eV without the initial
  // charge, and 0 eV with it: on the record of the initial charge's
  // relaxation when there is one, else beside it on the charge record).
  enum class Path { kCapTable, kCapped, kLinear };
  std::vector<Path> path(requests.size());
  std::vector<double> cap_field(requests.size());  // E_bd of a cap alone (kCapTable)
  bool hold_any = false;
  for (std::size_t q = 0; q < requests.size(); ++q) {
    const dem::ChargeMechanisms& m = *requests[q].mechanisms;
    out[q].resize(requests[q].work_function_differences_eV.size());
    cap_field[q] = ScalingCapField_V_per_m(m, records.front()->image_factor);
    path[q] = cap_field[q] > 0.0 ? Path::kCapTable : m.has_charge_limit() ? Path::kCapped : Path::kLinear;
    hold_any = hold_any || (path[q] == Path::kLinear && m.has_wall_hold());
  }
  for (std::size_t realization = 0; realization < records.size(); ++realization) {
    const dem::ChargeRecord& r = *records[realization];
    const dem::ChargeRecord* relaxed =
        relaxation != relaxation_.end() ? relaxation->second[realization].get() : nullptr;
    // The lanes of every request side by side: capped ones on the charge
    // record, linear ones on it and on the relaxation record.
    std::vector<ReplayLane> capped, linear, on_relaxed;
    struct Where {
      std::size_t capped = 0, linear = 0;
      int initial_linear = -1, initial_relaxed = -1;  // the 0-eV lane in `linear` or `on_relaxed`, if any
    };
    std::vector<Where> where(requests.size());
    for (std::size_t q = 0; q < requests.size(); ++q) {
      const dem::ChargeMechanisms* m = requests[q].mechanisms;
      Where& w = where[q];
      if (path[q] == Path::kCapped) {
        w.capped = capped.size();
        for (const double phi : requests[q].work_function_differences_eV) capped.push_back({phi, m, 1.0});
      } else if (path[q] == Path::kLinear) {
        w.linear = linear.size();
        linear.push_back({1.0, m, 0.0});
        if (m->has_initial_charge()) {
          if (relaxed) {
            w.initial_relaxed = static_cast<int>(on_relaxed.size());
            on_relaxed.push_back({0.0, m, 1.0});
          } else {
            w.initial_linear = static_cast<int>(linear.size());
            linear.push_back({0.0, m, 1.0});
          }
        }
      }
    }
    const std::vector<ReplayedSeries> capped_series = ReplayLanes(r, capped, false);
    const std::vector<ReplayedSeries> linear_series = ReplayLanes(r, linear, hold_any);
    const std::vector<ReplayedSeries> relaxed_series =
        relaxed ? ReplayLanes(*relaxed, on_relaxed, hold_any) : std::vector<ReplayedSeries>{};
    double total_mass = 0.0;
    for (const double m : r.mass_kg) total_mass += m;
    for (std::size_t q = 0; q < requests.size(); ++q) {
      const dem::ChargeMechanisms& mechanisms = *requests[q].mechanisms;
      const std::span<const double> phis = requests[q].work_function_differences_eV;
      if (path[q] == Path::kCapTable) {  // the cap alone: from each record's table
        const std::vector<ReplayedSeries> one = cap_tables_.at(&r)->SeriesAt(r, phis, cap_field[q], cap_reference_);
        for (std::size_t k = 0; k < one.size(); ++k) AddScaled(out[q][k], one[k], share);
        continue;
      }
      if (path[q] == Path::kCapped) {
        for (std::size_t k = 0; k < phis.size(); ++k) AddScaled(out[q][k], capped_series[where[q].capped + k], share);
        continue;
      }
      const bool hold = mechanisms.has_wall_hold();
      const ReplayedSeries& a = linear_series[where[q].linear];
      const Where& w = where[q];
      const ReplayedSeries* b = w.initial_linear >= 0    ? &linear_series[static_cast<std::size_t>(w.initial_linear)]
                                : w.initial_relaxed >= 0 ? &relaxed_series[static_cast<std::size_t>(w.initial_relaxed)]
                                                         : nullptr;
      for (std::size_t k = 0; k < phis.size(); ++k) {
        const double phi = phis[k];
        ReplayedSeries one;
        one.time_s = a.time_s;
        for (std::size_t s = 0; s < a.time_s.size(); ++s) {
          double charge = phi * a.particle_charge_C[s] + (b ? b->particle_charge_C[s] : 0.0), mass = total_mass;
          if (hold) {
            for (std::uint64_t t = r.sample_first_touching[s]; t < r.sample_first_touching[s + 1]; ++t) {
              const std::uint32_t i = r.touching[t];
              const double qt = phi * a.touching_charge_C[t] + (b ? b->touching_charge_C[t] : 0.0);
              if (mechanisms.HeldOnWall(qt, r.radius_m[i], r.mass_kg[i], r.gravity_m_per_s2, r.image_factor)) {
                charge -= qt;
                mass -= r.mass_kg[i];
              }
            }
          }
          one.particle_charge_C.push_back(charge);
          one.q_per_m_uC_per_kg.push_back(mass > 0.0 ? 1e6 * charge / mass : 0.0);
        }
        const dem::ChargeLedger& la = a.ledger;
        const dem::ChargeLedger lb = b ? b->ledger : dem::ChargeLedger{};
        one.ledger = {lb.initial_C, phi * la.leaked_C + lb.leaked_C, phi * la.wall_relaxed_C + lb.wall_relaxed_C,
                      0.0, phi * la.grounded_C + lb.grounded_C};
        AddScaled(out[q][k], one, share);
      }
    }
  }
  return out;
}

ReplayedSeries ReducedChargingModel::Series(const BedCondition& condition, double work_function_difference_eV,
                                            const dem::ChargeMechanisms& mechanisms) const {
  return std::move(SeriesAt(condition, std::span(&work_function_difference_eV, 1), mechanisms).front());
}

std::vector<ReplayedSeries> ReducedChargingModel::CapTable::SeriesAt(const dem::ChargeRecord& record,
                                                                     std::span<const double> phis_eV,
                                                                     double field_V_per_m,
                                                                     const dem::ChargeMechanisms& reference) {
  // The replay at (Delta phi, E_bd) is Delta phi h(y) with y = |Delta phi|
  // E_ref / E_bd and h the reference replay at y divided by y (every charge
  // scales with the drive and the cap together; a sign change flips every
  // charge). h is cubic in log y between the four nodes around y.
  std::lock_guard<std::mutex> lock(mutex);
  std::vector<double> ys(phis_eV.size());
  std::vector<int> missing;
  for (std::size_t k = 0; k < phis_eV.size(); ++k) {
    ys[k] = std::fabs(phis_eV[k]) * kCapReferenceField_V_per_m / field_V_per_m;
    if (!std::isfinite(ys[k]) ||  // a search's NaN gives NaN, as a replay would (no throw: OpenMP callers)
        ys[k] == 0.0 || (linear_up_to != INT_MIN && ys[k] <= CapNode_eV(linear_up_to))) continue;
    const int j = static_cast<int>(std::floor(std::log10(ys[k]) * kCapNodesPerDecade));
    auto lacks = [&](int m) { return !nodes.count(m) && (linear_up_to == INT_MIN || m > linear_up_to); };
    bool stencil_complete = true;
    for (int m = j - 1; m <= j + 2; ++m) stencil_complete = stencil_complete && !lacks(m);
    if (stencil_complete) continue;
    // The stencil and kCapNodesAhead nodes on either side: a search moving
    // through Delta phi / E_bd then finds its next stencils made (the nodes
    // are made side by side, in passes of up to 8 replays).
    for (int m = j - 1 - kCapNodesAhead; m <= j + 2 + kCapNodesAhead; ++m)
      if (lacks(m) && std::find(missing.begin(), missing.end(), m) == missing.end()) missing.push_back(m);
  }
  if (!missing.empty()) {
    std::vector<double> at;
    for (const int m : missing) at.push_back(CapNode_eV(m));
    std::vector<ReplayedSeries> made = ReplayBatch(record, at, reference, false, {});
    for (std::size_t k = 0; k < missing.size(); ++k) {
      // A node whose cap never acted is the linear replay: so is every y below it.
      if (made[k].ledger.discharged_C == 0.0 && (linear_up_to == INT_MIN || missing[k] > linear_up_to))
        linear_up_to = missing[k];
      nodes.emplace(missing[k], std::move(made[k]));
    }
  }
  // Node m's series divided by its y; below linear_up_to, that node's. (Between
  // linear_up_to and the next node the cap may not act yet either; there the
  // cubic through capped nodes is used, within the interpolation's error.)
  auto h = [&](int m) -> std::pair<const ReplayedSeries*, double> {
    const int at = linear_up_to != INT_MIN && m < linear_up_to ? linear_up_to : m;
    return {&nodes.at(at), 1.0 / CapNode_eV(at)};
  };
  std::vector<ReplayedSeries> out(phis_eV.size());
  for (std::size_t k = 0; k < phis_eV.size(); ++k) {
    const double phi = phis_eV[k];
    if (ys[k] == 0.0 || !std::isfinite(ys[k])) {  // no drive, no charge: the record's times, zeros (or NaN)
      const double value = ys[k] == 0.0 ? 0.0 : std::numeric_limits<double>::quiet_NaN();
      for (const double t : record.sample_vibration_time_s) out[k].time_s.push_back(record.acceleration * t);
      out[k].q_per_m_uC_per_kg.assign(record.samples(), value);
      out[k].particle_charge_C.assign(record.samples(), value);
      continue;
    }
    if (linear_up_to != INT_MIN && ys[k] <= CapNode_eV(linear_up_to)) {
      const auto [node, per_y] = h(linear_up_to);
      AddScaled(out[k], *node, phi * per_y);
      continue;
    }
    const double u = std::log10(ys[k]) * kCapNodesPerDecade;
    const int j = static_cast<int>(std::floor(u));
    const double t = u - j;
    const double w[4] = {-t * (t - 1.0) * (t - 2.0) / 6.0, (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
                         -(t + 1.0) * t * (t - 2.0) / 2.0, (t + 1.0) * t * (t - 1.0) / 6.0};
    for (int a = 0; a < 4; ++a) {
      const auto [node, per_y] = h(j - 1 + a);
      AddScaled(out[k], *node, w[a] * phi * per_y);
    }
  }
  return out;
}

// ----- The HDF5 cache of records ---------------------------------------------------

namespace {

std::uint64_t Fnv1a64(const void* data, std::size_t bytes, std::uint64_t h = 14695981039346656037ull) {
  const auto* c = static_cast<const unsigned char*>(data);
  for (std::size_t k = 0; k < bytes; ++k) {
    h ^= c[k];
    h *= 1099511628211ull;
  }
  return h;
}

std::string Hex(std::uint64_t h) {
  char text[20];
  std::snprintf(text, sizeof text, "%016" PRIx64, h);
  return text;
}

template <typename T>
const H5::PredType& TypeOf() {
  if constexpr (std::is_same_v<T, double>) return H5::PredType::NATIVE_DOUBLE;
  else if constexpr (std::is_same_v<T, float>) return H5::PredType::NATIVE_FLOAT;
  else if constexpr (std::is_same_v<T, std::uint64_t>) return H5::PredType::NATIVE_UINT64;
  else if constexpr (std::is_same_v<T, std::uint32_t>) return H5::PredType::NATIVE_UINT32;
  else return H5::PredType::NATIVE_UINT8;
}

// Visits every array of a record (const or not) with its dataset name.
template <class Record, class F>
void VisitRecord(Record& r, F&& f) {
  f("mass_kg", r.mass_kg);
  f("radius_m", r.radius_m);
  f("patch_wall", r.patch_wall);
  f("commit_vibration_time_s", r.commit_vibration_time_s);
  f("commit_particle_charge_C", r.commit_particle_charge_C);
  f("commit_wall_charge_C", r.commit_wall_charge_C);
  f("commit_first_event", r.commit_first_event);
  f("particle", r.particle);
  f("partner", r.partner);
  f("flags", r.flags);
  f("transfer_m2", r.transfer_m2);
  f("new_area_transfer_m2", r.new_area_transfer_m2);
  f("area_low_m2", r.area_low_m2);
  f("area_high_m2", r.area_high_m2);
  f("particle_field_V_per_m", r.particle_field_V_per_m);
  f("wall_field_V_per_m", r.wall_field_V_per_m);
  f("own_patch_field_V_per_m_C", r.own_patch_field_V_per_m_C);
  f("layer_field_V_per_m_per_C_per_kg", r.layer_field_V_per_m_per_C_per_kg);
  f("near_particle_field_V_per_m", r.near_particle_field_V_per_m);
  f("event_first_near", r.event_first_near);
  f("near_source", r.near_source);
  f("near_field_V_per_m_per_C", r.near_field_V_per_m_per_C);
  f("far_group_field_V_per_m_per_C_per_kg", r.far_group_field_V_per_m_per_C_per_kg);
  f("wall_zone_field_V_per_m_per_C", r.wall_zone_field_V_per_m_per_C);
  f("patch_zone", r.patch_zone);
  f("commit_wall_zone_charge_C", r.commit_wall_zone_charge_C);
  f("apply_after_commit", r.apply_after_commit);
  f("commit_group_charge_C_per_kg", r.commit_group_charge_C_per_kg);
  f("sample_group", r.sample_group);
  f("commit_layer_charge_C_per_kg", r.commit_layer_charge_C_per_kg);
  f("sample_layer", r.sample_layer);
  f("sample_vibration_time_s", r.sample_vibration_time_s);
  f("sample_commits", r.sample_commits);
  f("sample_first_touching", r.sample_first_touching);
  f("touching", r.touching);
}

std::vector<double> Scalars(const dem::ChargeRecord& r) {
  return {r.acceleration,     r.image_factor,         r.work_function_difference_eV, r.contact_field_V_per_m,
          r.gravity_m_per_s2, r.wall_area_correction, r.grounded_wall ? 1.0 : 0.0,   r.layer_height_m,
          r.initial_charge_C, r.near_radius_m,    r.ring_edge_m[0],       r.ring_edge_m[1],
          r.ring_edge_m[2]};
}

void SetScalars(dem::ChargeRecord& r, const std::vector<double>& s) {
  r.acceleration = s.at(0);
  r.image_factor = s.at(1);
  r.work_function_difference_eV = s.at(2);
  r.contact_field_V_per_m = s.at(3);
  r.gravity_m_per_s2 = s.at(4);
  r.wall_area_correction = s.at(5);
  r.grounded_wall = s.at(6) != 0.0;
  r.layer_height_m = s.at(7);
  r.initial_charge_C = s.at(8);
  r.near_radius_m = s.at(9);
  for (int k = 0; k < 3; ++k) r.ring_edge_m[k] = s.at(10 + k);
}

// FNV-1a over 8-byte words (the tail byte by byte), each round's product
// folded down (h ^= h >> 32) so that a change in a word's high bits reaches
// the low bits of the hash too: a check against damage, not against
// tampering, at a multiplication per word rather than per byte.
std::uint64_t Fnv1aWords(const void* data, std::size_t bytes, std::uint64_t h) {
  const auto* c = static_cast<const unsigned char*>(data);
  std::size_t k = 0;
  for (; k + 8 <= bytes; k += 8) {
    std::uint64_t word;
    std::memcpy(&word, c + k, 8);
    h ^= word;
    h *= 1099511628211ull;
    h ^= h >> 32;
  }
  return Fnv1a64(c + k, bytes - k, h);
}

std::uint64_t DataHash(const dem::ChargeRecord& r) {
  std::uint64_t h = 14695981039346656037ull;
  VisitRecord(r, [&](const char*, auto& v) { h = Fnv1aWords(v.data(), v.size() * sizeof(v[0]), h); });
  const std::vector<double> s = Scalars(r);
  return Fnv1aWords(s.data(), s.size() * sizeof(double), h);
}

void WriteString(H5::H5File& file, const char* name, const std::string& value) {
  H5::StrType type(H5::PredType::C_S1, std::max<std::size_t>(1, value.size()));
  H5::Attribute a = file.createAttribute(name, type, H5::DataSpace(H5S_SCALAR));
  a.write(type, value);
}

std::string ReadString(H5::H5File& file, const char* name) {
  H5::Attribute a = file.openAttribute(name);
  std::string value;
  a.read(a.getStrType(), value);
  return value;
}

}  // namespace

std::string RecordCache::PathFor(const std::string& key) const {
  return (fs::path(directory_) / ("record_" + Hex(Fnv1a64(key.data(), key.size())) + ".h5")).string();
}

std::optional<dem::ChargeRecord> RecordCache::Load(const std::string& key) const {
  if (!enabled()) return std::nullopt;
  const std::string path = PathFor(key);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return std::nullopt;
  H5::Exception::dontPrint();
  try {
    H5::H5File file(path, H5F_ACC_RDONLY);
    if (ReadString(file, "key") != key) return std::nullopt;
    dem::ChargeRecord r;
    VisitRecord(r, [&](const char* name, auto& v) {
      using T = typename std::remove_reference_t<decltype(v)>::value_type;
      H5::DataSet d = file.openDataSet(name);
      hsize_t dims[1] = {0};
      if (d.getSpace().getSimpleExtentNdims() != 1) throw H5::Exception("rank", name);
      d.getSpace().getSimpleExtentDims(dims);
      v.resize(dims[0]);
      if (dims[0] > 0) d.read(v.data(), TypeOf<T>());
    });
    std::vector<double> scalars(Scalars(r).size());
    H5::DataSet d = file.openDataSet("scalars");
    hsize_t dims[1] = {0};
    d.getSpace().getSimpleExtentDims(dims);
    if (dims[0] != scalars.size()) return std::nullopt;
    d.read(scalars.data(), H5::PredType::NATIVE_DOUBLE);
    SetScalars(r, scalars);
    if (ReadString(file, "data_fnv1a_words") != Hex(DataHash(r)) || !r.Validate().empty()) return std::nullopt;
    return r;
  } catch (const H5::Exception&) {
    return std::nullopt;
  }
}

void RecordCache::Store(const std::string& key, const dem::ChargeRecord& record) const {
  if (!enabled()) return;
  std::error_code ec;
  fs::create_directories(directory_, ec);
  const std::string path = PathFor(key);
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  const dem::ChargeRecord& r = record;
  H5::Exception::dontPrint();
  try {
    H5::H5File file(tmp, H5F_ACC_TRUNC);
    VisitRecord(r, [&](const char* name, auto& v) {
      using T = typename std::remove_reference_t<decltype(v)>::value_type;
      hsize_t dims[1] = {v.size()};
      H5::DataSet d = file.createDataSet(name, TypeOf<T>(), H5::DataSpace(1, dims));
      if (!v.empty()) d.write(v.data(), TypeOf<T>());
    });
    const std::vector<double> scalars = Scalars(r);
    hsize_t dims[1] = {scalars.size()};
    file.createDataSet("scalars", H5::PredType::NATIVE_DOUBLE, H5::DataSpace(1, dims))
        .write(scalars.data(), H5::PredType::NATIVE_DOUBLE);
    WriteString(file, "key", key);
    WriteString(file, "data_fnv1a_words", Hex(DataHash(r)));
    WriteString(file, "contents",
                "tribocal charge record: every charge transfer of a mechanics-only DEM run (reduced_kinetics.hpp); "
                "scalars = alpha, beta, Delta phi (eV), V_c/delta_c (V/m), g (m/s^2), c_A wall, grounded, layer height (m), "
                "the run's initial charge (C), near radius (m), the 3 ring edges from the side wall (m)");
  } catch (const H5::Exception& e) {
    fs::remove(tmp, ec);
    throw InputError(directory_ + ": cannot write the charge record (" + e.getDetailMsg() + ")");
  }
  fs::rename(tmp, path, ec);
  if (ec) throw InputError(directory_ + ": cannot write the charge record (" + ec.message() + ")");
}

std::vector<std::uint8_t> SerializeRecord(const dem::ChargeRecord& record) {
  const dem::ChargeRecord& r = record;
  const std::vector<double> scalars = Scalars(r);
  std::size_t bytes = scalars.size() * sizeof(double);
  VisitRecord(r, [&](const char*, auto& v) { bytes += sizeof(std::uint64_t) + v.size() * sizeof(v[0]); });
  std::vector<std::uint8_t> out(bytes);
  std::uint8_t* at = out.data();
  auto put = [&](const void* data, std::size_t n) {
    if (n > 0) std::memcpy(at, data, n);
    at += n;
  };
  put(scalars.data(), scalars.size() * sizeof(double));
  VisitRecord(r, [&](const char*, auto& v) {
    const std::uint64_t n = v.size();
    put(&n, sizeof n);
    put(v.data(), v.size() * sizeof(v[0]));
  });
  return out;
}

dem::ChargeRecord DeserializeRecord(const std::uint8_t* bytes, std::size_t size) {
  dem::ChargeRecord r;
  std::vector<double> scalars = Scalars(r);
  const std::size_t head = scalars.size() * sizeof(double);
  if (size < head) throw InputError("a serialized charge record is too short");
  std::memcpy(scalars.data(), bytes, head);
  SetScalars(r, scalars);
  std::size_t at = head;
  VisitRecord(r, [&](const char* name, auto& v) {
    using T = typename std::remove_reference_t<decltype(v)>::value_type;
    std::uint64_t n = 0;
    if (size - at < sizeof n) throw InputError(std::string("a serialized charge record ends before ") + name);
    std::memcpy(&n, bytes + at, sizeof n);
    at += sizeof n;
    if (n > (size - at) / sizeof(T)) throw InputError(std::string("a serialized charge record ends within ") + name);
    v.resize(n);
    if (n > 0) std::memcpy(v.data(), bytes + at, n * sizeof(T));
    at += n * sizeof(T);
  });
  if (at != size) throw InputError("a serialized charge record has bytes beyond its last array");
  if (const std::string why = r.Validate(); !why.empty()) throw InputError("a serialized charge record: " + why);
  return r;
}

}  // namespace tribo::calibration
