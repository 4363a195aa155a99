// Tests of the charge record's writer (charge_record_writer.hpp): the run's
// constants, a wall contact's area history into its event, the pair sums
// flushed at a sample, and a record that validates.
#include "tribo/dem/charge_record_writer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace tribo::dem {
namespace {

struct TwoSpheres {
  TwoSpheres() {
    charging.enabled = true;
    charging.acceleration = 50.0;
    charging.particle_field = false;
    charging.wall_charge_field = false;
    particles.Add(Vec3(0.0, 0.0, 0.4999e-3), 0.5e-3, 950.0);
    particles.Add(Vec3(0.0, 0.0, 1.4998e-3), 0.5e-3, 950.0);
    particles.id = {1, 0};  // identities differ from the indices
  }
  ChargeRecordWriter::Bed Bed(double vibration_time_s) const { return {particles, mesh, nullptr, vibration_time_s}; }
  ChargeRecordWriter Writer(ChargeRecord& record) const {
    const ChargeRecordWriter::Run run{charging, container, 9.81, 0.3, 0.0};
    return ChargeRecordWriter(record, Bed(0.0), run, std::vector<double>(kNumWalls * particles.size(), 0.0));
  }
  ChargingOptions charging;
  CylinderContainer container{0.010, 0.030};
  WallChargeMesh mesh{container, WallMeshOptions{}};
  ParticleArrays particles;
};

TEST(ChargeRecordWriter, KeepsTheRunsConstantsBySphereIdentity) {
  TwoSpheres s;
  s.particles.mass_kg[0] = 2e-7;
  ChargeRecord record;
  ChargeRecordWriter writer = s.Writer(record);
  EXPECT_EQ(record.mass_kg[1], 2e-7);  // sphere index 0 is id 1
  EXPECT_EQ(record.acceleration, 50.0);
  EXPECT_EQ(record.image_factor, s.charging.ImageFactor());
  EXPECT_EQ(record.wall_area_correction, 0.3);
  EXPECT_EQ(record.layer_height_m, 4.0 * 0.5e-3);
  EXPECT_EQ(record.patch_wall.size(), s.mesh.size());
}

TEST(ChargeRecordWriter, AWallEventCarriesItsIntervalsAreasAndNewArea) {
  TwoSpheres s;
  ChargeRecord record;
  ChargeRecordWriter writer = s.Writer(record);
  // Slot 0 (sphere 0, base): loads to 1, then 3, unloads to 2, reloads to 2.5 (x 1e-9 m^2).
  writer.WallGrowth(0, 0.0, 1e-9, 1e-9, true, 0.0);
  writer.WallGrowth(0, 1e-9, 3e-9, 2e-9, true, 1e-9);
  writer.WallGrowth(0, 3e-9, 2e-9, 0.0, true, 3e-9);
  writer.WallGrowth(0, 2e-9, 2.5e-9, 0.5e-9, true, 3e-9);
  const ChargeRecordWriter::Bed bed = s.Bed(0.01);
  writer.CommitStart(bed);
  ChargeRecordWriter::WallTransfer t;
  t.i = 0;
  t.slot = 0;
  t.contact = Vec3(0.0, 0.0, 0.0);
  t.patch = s.mesh.PatchAt(Wall::kBase, t.contact);
  t.outward = -Vec3::UnitZ();
  t.transfer_m2 = 0.3 * 50.0 * 3.5e-9;
  t.new_impact = true;
  writer.Wall(bed, t);
  writer.CommitEnd(bed);
  ASSERT_EQ(record.events(), 1u);
  ASSERT_EQ(record.commits(), 1u);
  EXPECT_EQ(record.particle[0], 1u);
  EXPECT_EQ(record.flags[0], ChargeRecord::kWall | ChargeRecord::kNewImpact);
  EXPECT_EQ(record.new_area_transfer_m2[0], 0.3 * 50.0 * (1e-9 + (3e-9 - 1e-9)));  // only the area beyond the largest
  EXPECT_EQ(record.area_low_m2[0], 0.0);   // the interval's first area
  EXPECT_EQ(record.area_high_m2[0], 3e-9);  // and its largest
  EXPECT_EQ(record.commit_vibration_time_s[0], 0.01);
}

TEST(ChargeRecordWriter, PairsAreSummedUntilTheSample) {
  TwoSpheres s;
  ChargeRecord record;
  ChargeRecordWriter writer = s.Writer(record);
  const ChargeRecordWriter::Bed bed = s.Bed(0.01);
  for (int commit = 0; commit < 2; ++commit) {
    writer.CommitStart(bed);
    ChargeRecordWriter::PairTransfer t;
    t.i = 0;
    t.j = 1;
    t.contact = Vec3(0.0, 0.0, 0.9999e-3);
    t.outward = Vec3::UnitZ();
    t.transfer_m2 = 1e-9;
    writer.Pair(bed, t);
    writer.CommitEnd(bed);
  }
  EXPECT_EQ(record.events(), 0u);  // summed, not yet written
  const std::vector<std::uint8_t> touching{1, 0};
  writer.Sample(bed, touching);
  ASSERT_EQ(record.events(), 1u);  // one sum, as a commit of its own
  EXPECT_EQ(record.commits(), 3u);
  EXPECT_EQ(record.transfer_m2[0], 2e-9);
  EXPECT_EQ(record.particle[0], 0u);  // the lower id first
  EXPECT_EQ(record.partner[0], 1u);
  EXPECT_EQ(record.touching, std::vector<std::uint32_t>{1});
  EXPECT_EQ(record.Validate(), "");
}

// The wall events' fields prepared on two threads (PrepareWallEvents) are
// those prepared on one and those computed event by event in Wall: 2000
// spheres at random, 300 base events in one commit, a sphere's charge
// changed after each event (the near spheres' sum takes the charges as the
// earlier transfers left them).
TEST(ChargeRecordWriter, WallEventsPreparedOnTwoThreadsAreThoseOfOne) {
  ChargingOptions charging;
  charging.enabled = true;
  charging.acceleration = 50.0;
  charging.wall_charge_field = false;
  const CylinderContainer container{0.010, 0.030};
  const WallChargeMesh mesh{container, WallMeshOptions{}};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  ParticleArrays start;
  for (int k = 0; k < 2000; ++k) {
    const double r = 0.009 * std::sqrt(unit(rng)), a = 2.0 * kPi * unit(rng);
    start.Add(Vec3(r * std::cos(a), r * std::sin(a), 0.0005 + 0.02 * unit(rng)), 0.5e-3, 950.0);
    start.charge_C[static_cast<std::size_t>(k)] = 1e-12 * (unit(rng) - 0.5);
  }
  auto record_of = [&](int threads, bool prepare, bool transfer = true) {
    ParticleArrays p = start;
    ChargeRecord record;
    const ChargeRecordWriter::Run run{charging, container, 9.81, 0.3, 0.0, threads};
    const ChargeRecordWriter::Bed bed{p, mesh, nullptr, 0.01};
    ChargeRecordWriter writer(record, bed, run, std::vector<double>(kNumWalls * p.size(), 0.0));
    writer.CommitStart(bed);
    std::vector<ChargeRecordWriter::EventPlace> places;
    for (std::size_t i = 0; i < 300; ++i) {
      const Vec3 contact(p.position_m[i].x(), p.position_m[i].y(), 0.0);
      places.push_back({contact, -Vec3::UnitZ(), i, kNoSource, mesh.PatchAt(Wall::kBase, contact)});
    }
    if (prepare) writer.PrepareWallEvents(bed, places);
    for (std::size_t k = 0; k < places.size(); ++k) {
      ChargeRecordWriter::WallTransfer t;
      t.i = places[k].i;
      t.slot = kNumWalls * t.i;
      t.patch = places[k].own_patch;
      t.contact = places[k].contact;
      t.outward = places[k].outward;
      t.transfer_m2 = 1e-9;
      writer.Wall(bed, t);
      if (transfer) p.charge_C[(7 * k) % p.size()] += 1e-13;  // the transfer this event made
    }
    writer.CommitEnd(bed);
    return record;
  };
  const ChargeRecord serial = record_of(1, true), threaded = record_of(2, true), unprepared = record_of(2, false);
  ASSERT_EQ(serial.events(), 300u);
  EXPECT_GT(serial.near_source.size(), 300u);  // near spheres were found
  for (const ChargeRecord* other : {&threaded, &unprepared}) {
    EXPECT_EQ(other->layer_field_V_per_m_per_C_per_kg, serial.layer_field_V_per_m_per_C_per_kg);
    EXPECT_EQ(other->far_group_field_V_per_m_per_C_per_kg, serial.far_group_field_V_per_m_per_C_per_kg);
    EXPECT_EQ(other->wall_zone_field_V_per_m_per_C, serial.wall_zone_field_V_per_m_per_C);
    EXPECT_EQ(other->near_source, serial.near_source);
    EXPECT_EQ(other->near_field_V_per_m_per_C, serial.near_field_V_per_m_per_C);
    EXPECT_EQ(other->near_particle_field_V_per_m, serial.near_particle_field_V_per_m);
    EXPECT_EQ(other->event_first_near, serial.event_first_near);
  }
  // The near sums took the charges as the earlier events left them: with
  // the starting charges throughout they differ.
  EXPECT_NE(record_of(2, true, false).near_particle_field_V_per_m, serial.near_particle_field_V_per_m);
}

}  // namespace
}  // namespace tribo::dem
