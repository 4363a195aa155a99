// HDF5 output of the DEM core: the bed's time series (one dataset per figure,
// each with a "units" attribute) and particle snapshots with an XDMF index
// that ParaView opens.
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

  void Write(const Simulation& simulation);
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

}  // namespace tribo::dem
