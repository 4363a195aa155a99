// HDF5 output of the DEM core: the bed's time series (one dataset per figure,
// each with a "units" attribute), particle snapshots with an XDMF index
// that ParaView opens, and the charge histograms and wall-charge maps of a
// charging run.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "tribo/dem/simulation.hpp"

namespace tribo::dem {

// Key/value pairs stored as string attributes on the file's root group, so a
// result records the inputs that made it.
using RunAttributes = std::vector<std::pair<std::string, std::string>>;

// Writes `samples` to `path` (created or overwritten) under /timeseries.
void WriteTimeSeriesHdf5(const std::string& path, const std::vector<BedDiagnostics>& samples,
                         std::size_t num_particles, const RunAttributes& attributes);

// The same figures as CSV with unit-carrying column names.
void WriteTimeSeriesCsv(const std::string& path, const std::vector<BedDiagnostics>& samples);

// One particle snapshot as SnapshotWriter writes it (Of: the bed now).
struct SnapshotFrame {
  double time_s = 0.0, vibration_time_s = 0.0;
  std::vector<Vec3> position_m, velocity_m_per_s, angular_velocity_rad_per_s;
  std::vector<double> radius_m, charge_C;
  std::vector<std::uint32_t> id;
  static SnapshotFrame Of(const Simulation& simulation);
  // For checkpoints (state_archive.hpp): a run keeps its frames until it ends.
  template <class Visitor>
  void VisitState(Visitor& v) {
    v("time_s", time_s);
    v("vibration_time_s", vibration_time_s);
    v("position_m", position_m);
    v("velocity_m_per_s", velocity_m_per_s);
    v("angular_velocity_rad_per_s", angular_velocity_rad_per_s);
    v("radius_m", radius_m);
    v("charge_C", charge_C);
    v("id", id);
  }
};

// One frame of ChargeMapWriter: the charge histogram and the patch charges.
struct ChargeMapFrame {
  double time_s = 0.0, vibration_time_s = 0.0, experiment_time_s = 0.0;
  std::vector<std::int64_t> counts;
  std::int64_t underflow = 0, overflow = 0;
  std::vector<double> patch_charge_C;
  double total_charge_C = 0.0;
  template <class Visitor>
  void VisitState(Visitor& v) {
    v("time_s", time_s);
    v("vibration_time_s", vibration_time_s);
    v("experiment_time_s", experiment_time_s);
    v("counts", counts);
    v("underflow", underflow);
    v("overflow", overflow);
    v("patch_charge_C", patch_charge_C);
    v("total_charge_C", total_charge_C);
  }
};

// Particle snapshots: /snapshots/NNNNNN/{position_m, velocity_m_per_s,
// angular_velocity_rad_per_s, radius_m} in one HDF5 file, plus an XDMF file
// (temporal collection of point clouds) that refers to it by file name.
class SnapshotWriter {
 public:
  SnapshotWriter(const std::string& h5_path, const std::string& xdmf_path,
                 const RunAttributes& attributes);
  ~SnapshotWriter();
  SnapshotWriter(const SnapshotWriter&) = delete;
  SnapshotWriter& operator=(const SnapshotWriter&) = delete;

  void Write(const Simulation& simulation) { Write(SnapshotFrame::Of(simulation)); }
  void Write(const SnapshotFrame& frame);
  // Flushes the HDF5 file and writes the XDMF index; called by the destructor too.
  void Close();
  int count() const { return static_cast<int>(times_s_.size()); }

 private:
  struct File;
  std::unique_ptr<File> file_;
  std::string h5_path_, xdmf_path_;
  std::vector<double> times_s_;
  std::size_t num_particles_ = 0;
};

// Charge histograms of the particles and maps of the wall charge, one frame
// per Write(), in one HDF5 file (layout in README.md, "Outputs"):
//   /time_s, /vibration_time_s, /experiment_time_s        (frames)
//   /charge_histogram/bin_edges_C                           (bins + 1)
//   /charge_histogram/{counts (frames x bins), underflow, overflow (frames)}
//   /wall_charge/{patch_centre_m, patch_normal (patches x 3), patch_area_m2,
//                 patch_wall (patches)}                     (geometry, once)
//   /wall_charge/{patch_charge_C, patch_surface_charge_density_C_per_m2
//                 (frames x patches), total_charge_C (frames)}
// Frames are appended to chunked datasets, so a long run never holds them in
// memory. Every dataset has a "units" attribute.
class ChargeMapWriter {
 public:
  // `simulation` must have charging on (a wall charge mesh), else ConfigError;
  // `histogram_edges_C` must pass ValidateChargeBinEdges (else ConfigError).
  ChargeMapWriter(const std::string& h5_path, const RunAttributes& attributes, const Simulation& simulation,
                  std::vector<double> histogram_edges_C);
  ~ChargeMapWriter();
  ChargeMapWriter(const ChargeMapWriter&) = delete;
  ChargeMapWriter& operator=(const ChargeMapWriter&) = delete;

  // Appends one frame: the histogram of particles().charge_C and the patch
  // charges of wall_charge() now (FrameOf), or a frame made earlier.
  void Write(const Simulation& simulation) { Write(FrameOf(simulation)); }
  ChargeMapFrame FrameOf(const Simulation& simulation) const;
  void Write(const ChargeMapFrame& frame);
  // Flushes and closes the file; called by the destructor too.
  void Close();
  int count() const { return frames_; }

 private:
  struct File;
  std::unique_ptr<File> file_;
  std::string h5_path_;
  std::vector<double> edges_C_;
  std::vector<double> inverse_area_per_m2_;  // 1 / patch area, for sigma
  int frames_ = 0;
};

}  // namespace tribo::dem
