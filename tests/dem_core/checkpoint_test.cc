// Checkpoints (Simulation::SaveState / RestoreState, state_archive.hpp): a
// bed restored from a checkpoint takes the steps the saved one would have
// taken, bit for bit, through contacts, list builds and sorting, the
// pipelined step, charging, the contact field (Barnes-Hut and P3M) and
// electrostatic forces; a checkpoint survives the HDF5 file; one that does
// not fit the bed is refused with a message naming the entry.
#include <gtest/gtest.h>

#include <H5Cpp.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <algorithm>
#include <sstream>
#include <filesystem>
#include <random>
#include <vector>

#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"
#include "tribo/dem/state_archive.hpp"
#include "dem_test_support.hpp"

namespace tribo::dem {
namespace {

constexpr double kRadius = 0.5e-3;
constexpr double kDensity = 950.0;

// The exact state that later steps depend on, compared bit for bit.
struct Snapshot {
  std::vector<Vec3> x, v, w, f;
  std::vector<double> q, wall_q;
  std::vector<std::uint32_t> id;
  BedDiagnostics d;
  long builds = 0;
  std::int64_t refreshes = 0;
};

Snapshot Take(const Simulation& sim) {
  Snapshot s;
  s.x = sim.particles().position_m;
  s.v = sim.particles().velocity_m_per_s;
  s.w = sim.particles().angular_velocity_rad_per_s;
  s.f = sim.particles().force_N;
  s.q = sim.particles().charge_C;
  if (sim.wall_charge()) s.wall_q.assign(sim.wall_charge()->charge_C().begin(), sim.wall_charge()->charge_C().end());
  s.id = sim.particles().id;
  s.d = sim.Diagnostics();
  s.builds = sim.neighbor_list().builds();
  s.refreshes = sim.field_refreshes();
  return s;
}

template <typename T>
bool SameBits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

void ExpectSame(const Snapshot& a, const Snapshot& b) {
  EXPECT_TRUE(SameBits(a.x, b.x)) << "positions";
  EXPECT_TRUE(SameBits(a.v, b.v)) << "velocities";
  EXPECT_TRUE(SameBits(a.w, b.w)) << "angular velocities";
  EXPECT_TRUE(SameBits(a.f, b.f)) << "forces";
  EXPECT_TRUE(SameBits(a.q, b.q)) << "particle charges";
  EXPECT_TRUE(SameBits(a.wall_q, b.wall_q)) << "wall charges";
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.builds, b.builds);
  EXPECT_EQ(a.refreshes, b.refreshes);
  EXPECT_EQ(a.d.time_s, b.d.time_s);
  EXPECT_EQ(a.d.vibration_time_s, b.d.vibration_time_s);
  EXPECT_EQ(a.d.particle_contacts, b.d.particle_contacts);
  EXPECT_EQ(a.d.wall_contacts, b.d.wall_contacts);
  EXPECT_EQ(a.d.collisions.particle_impacts, b.d.collisions.particle_impacts);
  EXPECT_EQ(a.d.collisions.wall_impacts, b.d.collisions.wall_impacts);
  EXPECT_EQ(a.d.collisions.max_impact_speed_m_per_s, b.d.collisions.max_impact_speed_m_per_s);
  EXPECT_EQ(a.d.charge_transfers, b.d.charge_transfers);
  EXPECT_EQ(a.d.charge_per_mass_uC_per_kg, b.d.charge_per_mass_uC_per_kg);
}

// Runs `before` steps, saves, runs `after` more (the reference); a second
// Simulation made from the same inputs restores the checkpoint (through
// the HDF5 file when `file` is given) and runs `after` steps.
// Returns the reference's diagnostics at the checkpoint and at the end, so
// that a test can check that what it means to exercise happened on both sides.
std::pair<BedDiagnostics, BedDiagnostics> ExpectResumeBitForBit(const SimulationOptions& o,
                                                                const ParticleArrays& start, long settle,
                                                                long before, long after,
                                                                const std::string& file = {}) {
  Simulation reference(o, start);
  reference.Run(settle);
  reference.SetVibration(true);
  reference.Run(before);
  StateArchive archive;
  reference.SaveState(archive);
  const BedDiagnostics at_checkpoint = reference.Diagnostics();
  if (!file.empty()) {
    WriteStateArchive(file, archive, {{"note", "test"}});
    archive = ReadStateArchive(file);
  }
  reference.Run(after);

  Simulation resumed(o, start);
  resumed.RestoreState(archive);
  EXPECT_TRUE(resumed.vibrating());
  resumed.Run(after);
  ExpectSame(Take(reference), Take(resumed));
  return {at_checkpoint, reference.Diagnostics()};
}

// Charge moved before the checkpoint and after it (the lattice bed: 244
// transfers by the checkpoint, 427 at the end).
void ExpectChargingOnBothSides(const std::pair<BedDiagnostics, BedDiagnostics>& d) {
  EXPECT_GT(d.first.charge_transfers, 100);
  EXPECT_GT(d.second.charge_transfers, d.first.charge_transfers + 100);
}

// ~300 spheres thrown at random in a small vibrated cylinder (the
// determinism test's bed): hundreds of frictional impacts, list builds and
// a sort every 10 builds.
ParticleArrays ThrownBed(const SimulationOptions& o, std::uint64_t seed, long count = 300) {
  return test_support::ThrownBed(o.container, o.particle_material.density_kg_per_m3, seed, count);
}

SimulationOptions ThrownBedOptions(int threads) {
  SimulationOptions o;
  o.container = CylinderContainer{0.006, 0.012};
  o.vibration = Vibration{1.5e-3, 20.0};
  o.num_threads = threads;
  return o;
}

TEST(Checkpoint, AMechanicalBedResumesBitForBit) {
  const SimulationOptions o = ThrownBedOptions(1);
  const auto d = ExpectResumeBitForBit(o, ThrownBed(o, 7), 0, 400, 400);
  EXPECT_GT(d.second.collisions.particle_impacts, d.first.collisions.particle_impacts + 100);
}

TEST(Checkpoint, ThePipelinedStepResumesBitForBit) {
  SimulationOptions o = ThrownBedOptions(1);
  o.pipelined_step_min_particles = 0;  // the one-pass step at 300 spheres
  o.sort_every_builds = 3;
  ExpectResumeBitForBit(o, ThrownBed(o, 11), 0, 300, 500);
}

TEST(Checkpoint, TwoThreadsResumeBitForBit) {
  const SimulationOptions o = ThrownBedOptions(2);
  ExpectResumeBitForBit(o, ThrownBed(o, 13), 0, 200, 200);
}

// Three square-lattice layers (about 230 spheres) in a vibrated R = 6 mm
// cylinder with charging at alpha = 100 and a refresh of the contact field
// every 400 steps, so refreshes fall before and after the checkpoint.
ParticleArrays LatticeBed() { return test_support::ThreeLayerLattice(kRadius, kDensity); }

SimulationOptions ChargingBedOptions(ParticleFieldSolver solver, bool forces) {
  SimulationOptions o;
  o.container = {0.006, 0.02};
  o.vibration = {1.5e-3, 20.0};
  o.charging.enabled = true;
  o.charging.acceleration = 100.0;
  o.charging.field_solver = solver;
  o.charging.field_update_interval_steps = 400;
  o.charging.electrostatic_forces = forces;
  return o;
}

TEST(Checkpoint, AChargingBedWithTheBarnesHutFieldResumesBitForBit) {
  ExpectChargingOnBothSides(
      ExpectResumeBitForBit(ChargingBedOptions(ParticleFieldSolver::kBarnesHut, false), LatticeBed(), 3000, 1000, 2000));
}

TEST(Checkpoint, AChargingBedWithTheP3MFieldAndForcesResumesBitForBit) {
  ExpectChargingOnBothSides(
      ExpectResumeBitForBit(ChargingBedOptions(ParticleFieldSolver::kP3M, true), LatticeBed(), 3000, 1000, 2000));
}

TEST(Checkpoint, AChargingBedWithEveryMechanismResumesBitForBit) {
  // The mechanisms' state: the ledger, the relaxation clock, the initial
  // charge given once, the patches' impact counts and the contacts' factors.
  SimulationOptions o = ChargingBedOptions(ParticleFieldSolver::kBarnesHut, false);
  o.charging.acceleration = 300.0;
  o.charging.work_function_difference_eV = 2.0;
  ChargeSubModels all;
  for (const auto& [keyword, values] : std::vector<std::pair<std::string, std::vector<double>>>{
           {"initial_charge", {2.0, 0.5, 3.0}}, {"leakage", {20.0}}, {"wall_relaxation", {10.0}},
           {"breakdown", {2e5}}, {"wall_adhesion", {1.0}}, {"rough_contact", {1.3, 1e-6}},
           {"wall_contamination", {0.5, 300.0}}})
    all.push_back(FindMechanism(keyword)->make(values));
  o.charging.mechanisms = all;
  const auto d = ExpectResumeBitForBit(o, LatticeBed(), 3000, 1000, 2000);
  ExpectChargingOnBothSides(d);
  EXPECT_NE(d.second.charge_ledger.discharged_C, d.first.charge_ledger.discharged_C);
  // The ledger and the held spheres of the resumed run are compared by
  // ExpectResumeBitForBit's diagnostics (the charges, bit for bit); here the
  // ledger itself, by a second resumed run.
  Simulation reference(o, LatticeBed());
  reference.Run(3000);
  reference.SetVibration(true);
  reference.Run(1000);
  StateArchive archive;
  reference.SaveState(archive);
  reference.Run(500);
  Simulation resumed(o, LatticeBed());
  resumed.RestoreState(archive);
  resumed.SetVibration(true);  // already vibrating: no second initial charge
  resumed.Run(500);
  const auto a = reference.Diagnostics().charge_ledger, b = resumed.Diagnostics().charge_ledger;
  EXPECT_EQ(a.initial_C, b.initial_C);
  EXPECT_EQ(a.leaked_C, b.leaked_C);
  EXPECT_EQ(a.wall_relaxed_C, b.wall_relaxed_C);
  EXPECT_EQ(a.discharged_C, b.discharged_C);
  EXPECT_EQ(reference.Diagnostics().held_on_wall, resumed.Diagnostics().held_on_wall);
  EXPECT_TRUE(std::equal(reference.patch_impacts().begin(), reference.patch_impacts().end(),
                         resumed.patch_impacts().begin(), resumed.patch_impacts().end()));
}

TEST(Checkpoint, ResumesBitForBitThroughTheHdf5File) {
  const std::string file = (std::filesystem::temp_directory_path() / "tribocal_checkpoint_test.h5").string();
  ExpectChargingOnBothSides(
      ExpectResumeBitForBit(ChargingBedOptions(ParticleFieldSolver::kP3M, false), LatticeBed(), 3000, 1000, 2000, file));
  std::vector<std::pair<std::string, std::string>> attributes;
  const StateArchive read = ReadStateArchive(file, &attributes);
  ASSERT_EQ(attributes.size(), 1u);
  EXPECT_EQ(attributes[0].first, "note");
  EXPECT_EQ(attributes[0].second, "test");
  EXPECT_FALSE(std::filesystem::exists(file + ".tmp"));
  std::filesystem::remove(file);
}

TEST(Checkpoint, TheFileKeepsEveryEntryAndEmptyOnes) {
  StateArchive a;
  a.doubles["x/y"] = {1.0, -0.0, 1e-300, std::nextafter(1.0, 2.0)};
  a.doubles["empty"] = {};
  a.integers["n"] = {-3, std::int64_t{1} << 62};
  a.indices["i"] = {0u, 4294967295u};
  a.bytes["b"] = {0, 255};
  const std::string file = (std::filesystem::temp_directory_path() / "tribocal_archive_test.h5").string();
  WriteStateArchive(file, a, {});
  const StateArchive b = ReadStateArchive(file);
  std::filesystem::remove(file);
  EXPECT_EQ(b.doubles.size(), 2u);
  EXPECT_TRUE(SameBits(a.doubles.at("x/y"), b.doubles.at("x/y")));
  EXPECT_TRUE(b.doubles.at("empty").empty());
  EXPECT_EQ(a.integers.at("n"), b.integers.at("n"));
  EXPECT_EQ(a.indices.at("i"), b.indices.at("i"));
  EXPECT_EQ(a.bytes.at("b"), b.bytes.at("b"));
  EXPECT_EQ(b.source, file);
}

TEST(Checkpoint, AFileThatIsNotACheckpointIsAnInputErrorNamingIt) {
  const std::string file = (std::filesystem::temp_directory_path() / "tribocal_not_a_checkpoint.h5").string();
  { std::ofstream(file) << "not hdf5\n"; }
  try {
    ReadStateArchive(file);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
  }
  std::filesystem::remove(file);
  EXPECT_THROW(ReadStateArchive(file), InputError);  // missing
}

TEST(Checkpoint, ACheckpointOfAnotherBedIsRefusedNamingTheEntry) {
  const SimulationOptions o = ThrownBedOptions(1);
  Simulation saved(o, ThrownBed(o, 7));
  saved.Run(10);
  StateArchive archive;
  saved.SaveState(archive);

  Simulation other(o, ThrownBed(o, 7, 299));
  try {
    other.RestoreState(archive);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("options/particle_count"), std::string::npos) << e.what();
  }
  SimulationOptions two = o;
  two.num_threads = 2;
  Simulation threads(two, ThrownBed(o, 7));
  EXPECT_THROW(threads.RestoreState(archive), InputError);
  SimulationOptions charging = o;
  charging.charging.enabled = true;
  Simulation charged(charging, ThrownBed(o, 7));
  EXPECT_THROW(charged.RestoreState(archive), InputError);

  archive.doubles.erase("simulation/particles/velocity_m_per_s");
  Simulation same(o, ThrownBed(o, 7));
  try {
    same.RestoreState(archive);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("particles/velocity_m_per_s"), std::string::npos) << e.what();
  }
}

// The bed itself can come from the checkpoint (mechanics_bench --state-dir
// does this): empty ParticleArrays filled from it, a Simulation made from
// them, then restored whole.
TEST(Checkpoint, TheParticlesOfACheckpointMakeTheSimulationThatRestoresIt) {
  const SimulationOptions o = ThrownBedOptions(1);
  Simulation reference(o, ThrownBed(o, 5));
  reference.SetVibration(true);
  reference.Run(300);
  StateArchive archive;
  reference.SaveState(archive);
  reference.Run(300);

  ParticleArrays particles;
  StateLoader loader(archive, "simulation/particles/");
  particles.VisitState(loader);
  ASSERT_EQ(particles.size(), reference.particles().size());
  Simulation resumed(o, std::move(particles));
  resumed.RestoreState(archive);
  resumed.Run(300);
  ExpectSame(Take(reference), Take(resumed));

  archive.doubles.at("simulation/particles/radius_m").pop_back();
  ParticleArrays damaged;
  StateLoader damaged_loader(archive, "simulation/particles/");
  EXPECT_THROW(damaged.VisitState(damaged_loader), InputError);
}

// Shortened arrays, an index out of range and an impossible P3M grid: each
// refused with the entry's name instead of stepping out of bounds.
TEST(Checkpoint, ADamagedCheckpointIsRefusedNamingTheEntry) {
  const SimulationOptions o = ChargingBedOptions(ParticleFieldSolver::kP3M, true);
  Simulation saved(o, LatticeBed());
  saved.Run(3000);
  saved.SetVibration(true);
  saved.Run(500);
  StateArchive good;
  saved.SaveState(good);
  ASSERT_GT(saved.neighbor_list().num_pairs(), 3u);
  auto expect_refused = [&](const StateArchive& bad, const std::string& entry) {
    Simulation sim(o, LatticeBed());
    try {
      sim.RestoreState(bad);
      ADD_FAILURE() << "accepted a damaged " << entry;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(entry), std::string::npos) << e.what();
    }
  };
  const std::string prefix = "simulation/";
  for (const char* entry : {"neighbors/tangential_displacement_m", "wall_contact_area_m2",
                            "contact_field/far_particle_field_V_per_m", "particles/position_m"}) {
    StateArchive bad = good;
    bad.doubles.at(prefix + entry).resize(3);
    expect_refused(bad, entry);
  }
  {
    StateArchive bad = good;
    bad.bytes.at(prefix + "neighbors/in_contact").resize(3);
    expect_refused(bad, "neighbors/in_contact");
  }
  for (const char* entry : {"contact_field/near_particle_begin", "neighbors/row_begin"}) {
    StateArchive bad = good;
    bad.indices.at(prefix + entry).resize(3);
    expect_refused(bad, entry);
  }
  {
    StateArchive bad = good;
    bad.indices.at(prefix + "neighbors/neighbor").back() = static_cast<std::uint32_t>(saved.particles().size());
    expect_refused(bad, "neighbors/neighbor");
  }
  {
    StateArchive bad = good;
    bad.integers.at(prefix + "contact_field/p3m_kept_kernel_grids") = {4000, 4000, 4000};
    expect_refused(bad, "contact_field/p3m_kept_kernel_grids");
  }
  {
    SimulationOptions other = o;
    other.time_step_s = 0.75 * o.time_step_s;
    Simulation sim(other, LatticeBed());
    try {
      sim.RestoreState(good);
      ADD_FAILURE() << "accepted another time step";
    } catch (const InputError& e) {
      std::ostringstream both;
      both << std::setprecision(17) << o.time_step_s << " s, this run has " << other.time_step_s << " s";
      EXPECT_NE(std::string(e.what()).find(both.str()), std::string::npos) << e.what();
    }
  }
}

TEST(Checkpoint, SavingWithChargeTransfersPendingIsALogicError) {
  SimulationOptions o = ChargingBedOptions(ParticleFieldSolver::kBarnesHut, false);
  o.charging.charge_update_interval_steps = 100000;
  Simulation sim(o, LatticeBed());
  sim.Run(3000);
  sim.SetVibration(true);
  for (int s = 0; s < 1000; ++s) sim.Step();
  ASSERT_GT(sim.Diagnostics().collisions.wall_impacts[0], 0);
  StateArchive archive;
  EXPECT_THROW(sim.SaveState(archive), std::logic_error);
  sim.CommitChargeTransfers();
  EXPECT_NO_THROW(sim.SaveState(archive));
}

}  // namespace
}  // namespace tribo::dem
