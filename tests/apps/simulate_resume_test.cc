// `tribocal simulate --resume`: a run killed (SIGKILL) or interrupted
// (SIGINT) goes on from its last checkpoint and ends with the same results
// as a run that was never stopped: the time series byte for byte, the
// summary's figures, every snapshot and charge-map frame. An interrupted
// run is neither overwritten by a fresh one nor resumed with another config.
#include <gtest/gtest.h>
#include <H5Cpp.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <thread>

#include "simulate_test_support.hpp"

namespace tribo::app::testing {
namespace {

// 120 spheres charging in a narrow vibrated cylinder, sampled every 50 steps
// with a checkpoint at every sample (checkpoint_interval_s tiny), snapshots
// and charge maps every 1000 steps: long enough (9000 steps) to be stopped
// in the middle.
ConfigText ResumableBed() {
  auto config = ConfigText::Small();
  config.Set("particles", "count", "120")
      .Set("container", "radius_m", "0.004")
      .Set("insertion", "z_max_m", "0.006")
      .Set("insertion", "wall_clearance_m", "0.0")
      .Set("insertion", "min_gap_m", "0.0")
      .Set("run", "settle_time_s", "0.006")
      .Set("run", "vibration_time_s", "0.012")
      .Set("output", "sample_interval_s", "1.0e-4")
      .Set("output", "snapshot_interval_s", "0.002")
      .Set("output", "checkpoint_interval_s", "1.0e-9")
      .Set("charging", "enabled", "true")
      .Set("charging", "acceleration", "100.0")
      .Set("charging", "work_function_difference_eV", "0.6")
      .Set("charging", "field_update_interval_steps", "1500");
  return config;
}

// Starts `tribocal simulate ARGS...` as a child process (output to the log folder).
pid_t Start(const TempFolder& tmp, const std::vector<std::string>& args, const std::string& tag) {
  return StartTribocal(tmp, "simulate", args, tag);
}

// Waits (up to 60 s) until `path` exists; false if the process ended first.
bool WaitForFile(pid_t pid, const fs::path& path) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    std::error_code ec;
    if (fs::exists(path, ec)) return true;
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return false;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  return false;
}

std::vector<double> ReadDoubles(const fs::path& file, const std::string& dataset) {
  H5::H5File h5(file.string(), H5F_ACC_RDONLY);
  H5::DataSet d = h5.openDataSet(dataset);
  const hssize_t n = d.getSpace().getSimpleExtentNpoints();
  std::vector<double> values(static_cast<std::size_t>(n));
  if (n > 0) d.read(values.data(), H5::PredType::NATIVE_DOUBLE);
  return values;
}

// The figures of two runs' results that must agree to the bit (not the
// wall times, the peak memory or resumed_from_step).
void ExpectSameResults(const fs::path& a, const fs::path& b) {
  EXPECT_EQ(ReadText(a / "timeseries.csv"), ReadText(b / "timeseries.csv"));
  const auto sa = nlohmann::json::parse(ReadText(a / "summary.json"));
  const auto sb = nlohmann::json::parse(ReadText(b / "summary.json"));
  EXPECT_EQ(sa.at("final"), sb.at("final"));
  EXPECT_EQ(sa.at("neighbor_builds_vibration"), sb.at("neighbor_builds_vibration"));
  EXPECT_EQ(sa.at("charging"), sb.at("charging"));
  for (const char* set : {"/snapshots/000000/position_m", "/snapshots/000004/position_m",
                          "/snapshots/000009/velocity_m_per_s", "/snapshots/000009/charge_C"})
    EXPECT_EQ(ReadDoubles(a / "snapshots.h5", set), ReadDoubles(b / "snapshots.h5", set)) << set;
  for (const char* set : {"/time_s", "/wall_charge/patch_charge_C", "/wall_charge/total_charge_C"})
    EXPECT_EQ(ReadDoubles(a / "charge.h5", set), ReadDoubles(b / "charge.h5", set)) << set;
  EXPECT_EQ(ReadText(a / "snapshots.xmf"), ReadText(b / "snapshots.xmf"));
}

// The uninterrupted reference run.
fs::path Reference(const TempFolder& tmp) {
  const fs::path out = tmp.root() / "reference";
  const RunResult r = RunTribocal(tmp, {"-q", "-o", out.string(), tmp.config().string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
  EXPECT_GT(summary.at("final").at("particle_impacts_total").get<long>(), 50) << "the bed must collide";
  EXPECT_NE(summary.at("final").at("wall_charge_C").get<double>(), 0.0) << "and charge";
  EXPECT_TRUE(summary.at("resumed_from_step").is_null());
  EXPECT_FALSE(fs::exists(out / ".partial")) << "the run folder goes when the run ends";
  return out;
}

TEST(SimulateResume, AKilledRunResumesToTheResultsOfAnUninterruptedOne) {
  TempFolder tmp;
  WriteText(tmp.config(), ResumableBed().Render());
  const fs::path reference = Reference(tmp);

  const fs::path out = tmp.root() / "killed";
  const pid_t pid = Start(tmp, {"-q", "-o", out.string(), tmp.config().string()}, "killed");
  ASSERT_TRUE(WaitForFile(pid, out / ".partial" / "checkpoint.h5")) << "no checkpoint before the run ended";
  std::this_thread::sleep_for(std::chrono::milliseconds(30));  // a few checkpoints later
  kill(pid, SIGKILL);
  ASSERT_EQ(Wait(pid), 128 + SIGKILL) << "the run ended before it was killed";
  EXPECT_FALSE(fs::exists(out / "timeseries.csv")) << "no results from a killed run";

  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("resumed from the checkpoint at step"), std::string::npos) << r.out;
  const auto summary = nlohmann::json::parse(ReadText(out / "summary.json"));
  EXPECT_GT(summary.at("resumed_from_step").get<long>(), 0);
  EXPECT_FALSE(fs::exists(out / ".partial"));
  ExpectSameResults(reference, out);
}

TEST(SimulateResume, SigintWritesACheckpointAndTheResumedRunEndsAsAnUninterruptedOne) {
  TempFolder tmp;
  auto config = ResumableBed();
  config.Set("output", "checkpoint_interval_s", "0");  // only the one SIGINT asks for
  WriteText(tmp.config(), config.Render());
  const fs::path reference = Reference(tmp);

  const fs::path out = tmp.root() / "interrupted";
  const pid_t pid = Start(tmp, {"-q", "-o", out.string(), tmp.config().string()}, "interrupted");
  ASSERT_TRUE(WaitForFile(pid, out / ".partial" / "frames" / "snapshot_000001.h5")) << "the run ended too soon";
  kill(pid, SIGINT);
  ASSERT_EQ(Wait(pid), 128 + SIGINT);
  const std::string err = ReadText(tmp.log_dir() / "stderr_interrupted.txt");
  EXPECT_NE(err.find("interrupted (signal 2) at step"), std::string::npos) << err;
  EXPECT_NE(err.find("--resume"), std::string::npos) << err;
  EXPECT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5"));
  EXPECT_FALSE(fs::exists(out / "timeseries.csv"));

  // A fresh run into the folder would throw that work away: refused.
  const RunResult fresh = RunTribocal(tmp, {"-q", "-o", out.string(), tmp.config().string()});
  EXPECT_EQ(fresh.exit_code, 2);
  EXPECT_NE(fresh.err.find("holds the checkpoint of an interrupted run"), std::string::npos) << fresh.err;
  EXPECT_NE(fresh.err.find("--resume"), std::string::npos) << fresh.err;
  EXPECT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5")) << "the refused run must keep the checkpoint";

  // Another thread count would not give the same bits: refused, named.
  const RunResult threads = RunTribocal(tmp, {"-q", "--resume", "-t", "2", "-o", out.string(), tmp.config().string()});
  EXPECT_EQ(threads.exit_code, 2);
  EXPECT_NE(threads.err.find("resume with --threads 1"), std::string::npos) << threads.err;
  EXPECT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5"));

  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ExpectSameResults(reference, out);
}

TEST(SimulateResume, AChangedConfigIsRefused) {
  TempFolder tmp;
  auto config = ResumableBed();
  config.Set("output", "checkpoint_interval_s", "0");
  WriteText(tmp.config(), config.Render());
  const fs::path out = tmp.root() / "out";
  const pid_t pid = Start(tmp, {"-q", "-o", out.string(), tmp.config().string()}, "run");
  ASSERT_TRUE(WaitForFile(pid, out / ".partial" / "lock"));
  kill(pid, SIGINT);
  ASSERT_EQ(Wait(pid), 128 + SIGINT);
  config.Set("charging", "acceleration", "200.0");
  WriteText(tmp.config(), config.Render());
  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("the checkpoint was made with another text of"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out / "timeseries.csv"));
  EXPECT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5"));
}

// Interrupts a run of `config` into `out` with SIGINT once its second
// snapshot frame exists; the run folder then holds a checkpoint.
void Interrupt(const TempFolder& tmp, const fs::path& out, const std::string& tag) {
  const pid_t pid = Start(tmp, {"-q", "-o", out.string(), tmp.config().string()}, tag);
  ASSERT_TRUE(WaitForFile(pid, out / ".partial" / "frames" / "snapshot_000001.h5")) << "the run ended too soon";
  kill(pid, SIGINT);
  ASSERT_EQ(Wait(pid), 128 + SIGINT);
  ASSERT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5"));
}

// ResumableBed with checkpoints only on signals, interrupted in tmp/out.
fs::path InterruptedRun(const TempFolder& tmp) {
  auto config = ResumableBed();
  config.Set("output", "checkpoint_interval_s", "0");
  WriteText(tmp.config(), config.Render());
  const fs::path out = tmp.root() / "out";
  Interrupt(tmp, out, "run");
  return out;
}

TEST(SimulateResume, ALiveRunKeepsASecondOneOutOfItsFolder) {
  TempFolder tmp;
  auto config = ResumableBed();
  config.Set("output", "checkpoint_interval_s", "0").Set("run", "vibration_time_s", "0.5");  // still running
  WriteText(tmp.config(), config.Render());
  const fs::path out = tmp.root() / "out";
  const pid_t pid = Start(tmp, {"-q", "-o", out.string(), tmp.config().string()}, "live");
  ASSERT_TRUE(WaitForFile(pid, out / ".partial" / "frames" / "snapshot_000001.h5"));
  const RunResult second = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  kill(pid, SIGINT);
  EXPECT_EQ(Wait(pid), 128 + SIGINT);
  EXPECT_EQ(second.exit_code, 2);
  EXPECT_NE(second.err.find("is in use by another tribocal run"), std::string::npos) << second.err;
}

TEST(SimulateResume, AMissingFrameIsNamedBeforeTheRunGoesOn) {
  TempFolder tmp;
  const fs::path out = InterruptedRun(tmp);
  fs::remove(out / ".partial" / "frames" / "snapshot_000001.h5");
  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("lacks " + (out / ".partial" / "frames" / "snapshot_000001.h5").string()), std::string::npos)
      << r.err;
  EXPECT_TRUE(fs::exists(out / ".partial" / "checkpoint.h5"));
}

TEST(SimulateResume, LeftoversOfTheKilledProcessAreNotTakenIntoTheResults) {
  TempFolder tmp;
  const fs::path out = InterruptedRun(tmp);
  WriteText(out / ".partial" / "out" / "bed.gnuplot", "a script the killed process left\n");
  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(out / "bed.gnuplot"));
  EXPECT_TRUE(fs::exists(out / "timeseries.csv"));
}

// A run killed while it moved its results into place: the next run into
// the folder finishes the move (and removes the stale file it had listed)
// before anything else; --resume then has nothing left to do.
TEST(SimulateResume, AMoveOfTheResultsThatWasStoppedIsFinished) {
  TempFolder tmp;
  auto config = ResumableBed();
  config.Set("output", "snapshot_interval_s", "0").Set("output", "checkpoint_interval_s", "0");
  WriteText(tmp.config(), config.Render());
  const fs::path reference = Reference(tmp);
  const fs::path out = tmp.root() / "out";
  fs::create_directories(out / ".partial" / "out");
  fs::create_directories(out / ".partial" / "frames");
  for (const auto& name : Entries(reference)) {
    // timeseries.csv had been moved already; the rest had not.
    const fs::path to = name == "timeseries.csv" ? out / name : out / ".partial" / "out" / name;
    fs::copy_file(reference / name, to);
  }
  WriteText(out / "stale.h5", "an earlier run's file\n");
  WriteText(out / ".partial" / "committing", "stale.h5\n");
  fs::copy_file(reference / "timeseries.h5", out / ".partial" / "checkpoint.h5");
  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("the run had ended"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("finished moving the results"), std::string::npos) << r.err;
  EXPECT_EQ(Entries(out), Entries(reference));
  for (const auto& name : Entries(reference)) EXPECT_EQ(ReadText(out / name), ReadText(reference / name)) << name;
  EXPECT_FALSE(fs::exists(out / ".partial"));
}

TEST(SimulateResume, ResumeWithoutACheckpointRunsFromTheStart) {
  TempFolder tmp;
  WriteText(tmp.config(), ConfigText::Small().Render());
  const fs::path out = tmp.root() / "out";
  const RunResult r = RunTribocal(tmp, {"-q", "--resume", "-o", out.string(), tmp.config().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(out / "timeseries.csv"));
  EXPECT_TRUE(nlohmann::json::parse(ReadText(out / "summary.json")).at("resumed_from_step").is_null());
}

}  // namespace
}  // namespace tribo::app::testing
