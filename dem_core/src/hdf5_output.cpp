// HDF5 time series, particle snapshots (with an XDMF index), and charge
// histograms with wall-charge maps of one bed.
#include "tribo/dem/hdf5_output.hpp"

#include <H5Cpp.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <sstream>

#include "tribo/dem/charge_histogram.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::dem {

namespace {

void StringAttribute(H5::H5Object& object, const std::string& name, const std::string& value) {
  H5::StrType type(H5::PredType::C_S1, std::max<std::size_t>(1, value.size()));
  H5::Attribute a = object.createAttribute(name, type, H5::DataSpace(H5S_SCALAR));
  a.write(type, value.empty() ? std::string(" ") : value);
}

void DoubleAttribute(H5::H5Object& object, const std::string& name, double value) {
  H5::Attribute a = object.createAttribute(name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(H5S_SCALAR));
  a.write(H5::PredType::NATIVE_DOUBLE, &value);
}

void WriteVector(H5::Group& group, const std::string& name, const std::vector<double>& values,
                 const std::string& units) {
  const hsize_t dims[1] = {values.size()};
  H5::DataSet d = group.createDataSet(name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(1, dims));
  if (!values.empty()) d.write(values.data(), H5::PredType::NATIVE_DOUBLE);
  StringAttribute(d, "units", units);
}

void WriteMatrix(H5::Group& group, const std::string& name, const std::vector<Vec3>& values,
                 const std::string& units) {
  const hsize_t dims[2] = {values.size(), 3};
  std::vector<double> flat(values.size() * 3);
  for (std::size_t i = 0; i < values.size(); ++i)
    for (int d = 0; d < 3; ++d) flat[3 * i + d] = values[i][d];
  H5::DataSet d = group.createDataSet(name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(2, dims));
  if (!flat.empty()) d.write(flat.data(), H5::PredType::NATIVE_DOUBLE);
  StringAttribute(d, "units", units);
}

// A dataset that grows by one row per frame: rank 1 (one value per frame)
// when width = 0, else frames x width. Chunked with an unlimited first
// dimension, so frames go to the file as they come.
class GrowingDataset {
 public:
  GrowingDataset(H5::Group& group, const std::string& name, const H5::PredType& type, hsize_t width,
                 const std::string& units)
      : type_(&type), rank_(width == 0 ? 1 : 2), width_(width) {
    const hsize_t dims[2] = {0, width}, max_dims[2] = {H5S_UNLIMITED, width};
    const hsize_t chunk[2] = {width == 0 ? hsize_t{256} : hsize_t{1}, width};
    H5::DSetCreatPropList properties;
    properties.setChunk(rank_, chunk);
    dataset_ = group.createDataSet(name, type, H5::DataSpace(rank_, dims, max_dims), properties);
    StringAttribute(dataset_, "units", units);
  }
  // `row` holds max(width, 1) values of the dataset's type.
  void Append(const void* row) {
    const hsize_t dims[2] = {rows_ + 1, width_};
    dataset_.extend(dims);
    H5::DataSpace in_file = dataset_.getSpace();
    const hsize_t start[2] = {rows_, 0}, count[2] = {1, width_};
    in_file.selectHyperslab(H5S_SELECT_SET, count, start);
    const H5::DataSpace in_memory(rank_, count);
    dataset_.write(row, *type_, in_memory, in_file);
    ++rows_;
  }
  void Close() { dataset_.close(); }

 private:
  H5::DataSet dataset_;
  const H5::PredType* type_;
  int rank_;
  hsize_t width_;
  hsize_t rows_ = 0;
};

// Columns shared by the HDF5 and CSV writers: name (with unit), unit, getter.
struct Column {
  const char* name;
  const char* units;
  std::function<double(const BedDiagnostics&)> get;
};

std::vector<Column> Columns() {
  std::vector<Column> c = {
      {"time_s", "s", [](const BedDiagnostics& d) { return d.time_s; }},
      {"vibration_time_s", "s", [](const BedDiagnostics& d) { return d.vibration_time_s; }},
      {"centre_of_mass_height_m", "m", [](const BedDiagnostics& d) { return d.centre_of_mass_height_m; }},
      {"translational_kinetic_energy_J", "J",
       [](const BedDiagnostics& d) { return d.translational_kinetic_energy_J; }},
      {"rotational_kinetic_energy_J", "J",
       [](const BedDiagnostics& d) { return d.rotational_kinetic_energy_J; }},
      {"particle_contacts", "1", [](const BedDiagnostics& d) { return d.particle_contacts; }},
      {"particle_impacts_total", "1",
       [](const BedDiagnostics& d) { return static_cast<double>(d.collisions.particle_impacts); }},
      {"mean_wall_impact_speed_m_per_s", "m/s",
       [](const BedDiagnostics& d) {
         const auto& c = d.collisions;
         const double n = static_cast<double>(c.wall_impacts[0] + c.wall_impacts[1] + c.wall_impacts[2]);
         return n > 0 ? c.wall_impact_speed_sum_m_per_s / n : 0.0;
       }},
      {"max_impact_speed_m_per_s", "m/s",
       [](const BedDiagnostics& d) { return d.collisions.max_impact_speed_m_per_s; }},
      {"experiment_time_s", "s", [](const BedDiagnostics& d) { return d.experiment_time_s; }},
      {"q_per_m_uC_per_kg", "uC/kg", [](const BedDiagnostics& d) { return d.charge_per_mass_uC_per_kg; }},
      {"particle_charge_C", "C", [](const BedDiagnostics& d) { return d.particle_charge_C; }},
      {"wall_charge_C", "C", [](const BedDiagnostics& d) { return d.wall_charge_C; }},
      {"collected_charge_C", "C", [](const BedDiagnostics& d) { return d.collected_charge_C; }},
      {"collected_mass_kg", "kg", [](const BedDiagnostics& d) { return d.collected_mass_kg; }},
      {"charge_transfers_total", "1",
       [](const BedDiagnostics& d) { return static_cast<double>(d.charge_transfers); }},
      // The charge ledger of the mechanisms (charge_mechanisms.hpp):
      // particle + wall + leaked + wall_relaxed + discharged + grounded = initial.
      {"initial_charge_C", "C", [](const BedDiagnostics& d) { return d.charge_ledger.initial_C; }},
      {"leaked_charge_C", "C", [](const BedDiagnostics& d) { return d.charge_ledger.leaked_C; }},
      {"wall_relaxed_charge_C", "C", [](const BedDiagnostics& d) { return d.charge_ledger.wall_relaxed_C; }},
      {"discharged_charge_C", "C", [](const BedDiagnostics& d) { return d.charge_ledger.discharged_C; }},
      {"grounded_charge_C", "C", [](const BedDiagnostics& d) { return d.charge_ledger.grounded_C; }},
      {"held_on_wall", "1", [](const BedDiagnostics& d) { return static_cast<double>(d.held_on_wall); }},
      {"wall_bridges", "1", [](const BedDiagnostics& d) { return static_cast<double>(d.wall_bridges); }},
      {"stretched_wall_bridges", "1",
       [](const BedDiagnostics& d) { return static_cast<double>(d.stretched_wall_bridges); }},
  };
  for (int w = 0; w < kNumWalls; ++w) {
    static const std::string contacts[] = {"base_contacts", "lid_contacts", "side_contacts"};
    static const std::string impacts[] = {"base_impacts_total", "lid_impacts_total",
                                          "side_impacts_total"};
    c.push_back({contacts[w].c_str(), "1", [w](const BedDiagnostics& d) { return d.wall_contacts[w]; }});
    c.push_back({impacts[w].c_str(), "1", [w](const BedDiagnostics& d) {
                   return static_cast<double>(d.collisions.wall_impacts[w]);
                 }});
  }
  return c;
}

}  // namespace

void WriteTimeSeriesHdf5(const std::string& path, const std::vector<BedDiagnostics>& samples,
                         std::size_t num_particles, const RunAttributes& attributes) {
  try {
    H5::H5File file(path, H5F_ACC_TRUNC);
    H5::Group root = file.openGroup("/");
    for (const auto& [key, value] : attributes) StringAttribute(root, key, value);
    H5::Group group = file.createGroup("/timeseries");
    DoubleAttribute(group, "num_particles", static_cast<double>(num_particles));
    StringAttribute(group, "frame", "container (velocities and energies relative to the vibrating walls)");
    for (const Column& c : Columns()) {
      std::vector<double> v;
      v.reserve(samples.size());
      for (const auto& s : samples) v.push_back(c.get(s));
      WriteVector(group, c.name, v, c.units);
    }
  } catch (const H5::Exception& e) {
    throw InputError(path + ": cannot write the HDF5 time series: " + e.getDetailMsg());
  }
}

void WriteTimeSeriesCsv(const std::string& path, const std::vector<BedDiagnostics>& samples) {
  std::ofstream out(path);
  if (!out) throw InputError(path + ": cannot open for writing");
  const auto columns = Columns();
  for (std::size_t k = 0; k < columns.size(); ++k) out << (k ? "," : "") << columns[k].name;
  out << "\n" << std::setprecision(10);
  for (const auto& s : samples) {
    for (std::size_t k = 0; k < columns.size(); ++k) out << (k ? "," : "") << columns[k].get(s);
    out << "\n";
  }
  if (!out) throw InputError(path + ": write failed");
}

struct ChargeMapWriter::File {
  H5::H5File h5;
  std::vector<GrowingDataset> times;  // time_s, vibration_time_s, experiment_time_s
  std::vector<GrowingDataset> histogram;  // counts, underflow, overflow
  std::vector<GrowingDataset> wall;       // patch_charge_C, sigma, total_charge_C
};

ChargeMapWriter::ChargeMapWriter(const std::string& h5_path, const RunAttributes& attributes,
                                 const Simulation& sim, std::vector<double> edges_C)
    : h5_path_(h5_path), edges_C_(std::move(edges_C)) {
  const WallChargeMesh* mesh = sim.wall_charge();
  if (!mesh) throw ConfigError(h5_path + ": charge maps need charging.enabled = true");
  if (const std::string m = ValidateChargeBinEdges(edges_C_); !m.empty()) throw ConfigError(h5_path + ": " + m);
  const auto patches = mesh->patches();
  inverse_area_per_m2_.reserve(patches.size());
  for (const auto& p : patches) inverse_area_per_m2_.push_back(1.0 / p.area_m2);
  try {
    auto file = std::make_unique<File>();
    file->h5 = H5::H5File(h5_path, H5F_ACC_TRUNC);
    H5::Group root = file->h5.openGroup("/");
    for (const auto& [key, value] : attributes) StringAttribute(root, key, value);
    StringAttribute(root, "frames", "row k of every per-frame dataset is the state at /time_s[k]");
    file->times.emplace_back(root, "time_s", H5::PredType::NATIVE_DOUBLE, 0, "s");
    file->times.emplace_back(root, "vibration_time_s", H5::PredType::NATIVE_DOUBLE, 0, "s");
    file->times.emplace_back(root, "experiment_time_s", H5::PredType::NATIVE_DOUBLE, 0,
                             "s (alpha vibration_time_s)");

    H5::Group h = file->h5.createGroup("/charge_histogram");
    StringAttribute(h, "bins", "bin k holds bin_edges_C[k] <= q < bin_edges_C[k+1]; underflow: q < bin_edges_C[0] "
                               "(or NaN); overflow: q >= bin_edges_C[last]; counts + underflow + overflow = "
                               "number of particles");
    DoubleAttribute(h, "num_particles", static_cast<double>(sim.particles().size()));
    WriteVector(h, "bin_edges_C", edges_C_, "C");
    const hsize_t bins = edges_C_.size() - 1;
    file->histogram.emplace_back(h, "counts", H5::PredType::NATIVE_INT64, bins, "1 (particles per bin)");
    file->histogram.emplace_back(h, "underflow", H5::PredType::NATIVE_INT64, 0, "1 (particles)");
    file->histogram.emplace_back(h, "overflow", H5::PredType::NATIVE_INT64, 0, "1 (particles)");

    H5::Group w = file->h5.createGroup("/wall_charge");
    std::vector<Vec3> centre, normal;
    std::vector<double> area;
    std::vector<std::uint8_t> wall;
    for (const auto& p : patches) {
      centre.push_back(p.centre_m);
      normal.push_back(p.normal);
      area.push_back(p.area_m2);
      wall.push_back(static_cast<std::uint8_t>(p.wall));
    }
    WriteMatrix(w, "patch_centre_m", centre, "m");
    WriteMatrix(w, "patch_normal", normal, "1 (unit vector into the container)");
    WriteVector(w, "patch_area_m2", area, "m^2");
    {
      const hsize_t dims[1] = {wall.size()};
      H5::DataSet d = w.createDataSet("patch_wall", H5::PredType::NATIVE_UINT8, H5::DataSpace(1, dims));
      if (!wall.empty()) d.write(wall.data(), H5::PredType::NATIVE_UINT8);
      StringAttribute(d, "units", "1 (wall index)");
      std::string names;
      for (int k = 0; k < kNumWalls; ++k)
        names += (k ? ", " : "") + std::to_string(k) + "=" + std::string(kWallNames[static_cast<std::size_t>(k)]);
      StringAttribute(d, "wall_names", names);
    }
    file->wall.emplace_back(w, "patch_charge_C", H5::PredType::NATIVE_DOUBLE, patches.size(), "C");
    file->wall.emplace_back(w, "patch_surface_charge_density_C_per_m2", H5::PredType::NATIVE_DOUBLE,
                            patches.size(), "C/m^2");
    file->wall.emplace_back(w, "total_charge_C", H5::PredType::NATIVE_DOUBLE, 0, "C");
    file_ = std::move(file);
  } catch (const H5::Exception& e) {
    throw InputError(h5_path + ": cannot create the charge map file: " + e.getDetailMsg());
  }
}

ChargeMapWriter::~ChargeMapWriter() {
  try {
    Close();
  } catch (...) {
  }
}

ChargeMapFrame ChargeMapWriter::FrameOf(const Simulation& sim) const {
  const WallChargeMesh* mesh = sim.wall_charge();
  if (!mesh || mesh->size() != inverse_area_per_m2_.size())
    throw ConfigError(h5_path_ + ": the simulation's wall charge mesh is not the one the file was made for");
  ChargeMapFrame f;
  f.time_s = sim.time_s();
  f.vibration_time_s = sim.vibration_time_s();
  f.experiment_time_s = sim.options().charging.acceleration * sim.vibration_time_s();
  ChargeHistogram h = HistogramOfCharges(sim.particles().charge_C, edges_C_);
  f.counts = std::move(h.counts);
  f.underflow = h.underflow;
  f.overflow = h.overflow;
  f.patch_charge_C.assign(mesh->charge_C().begin(), mesh->charge_C().end());
  f.total_charge_C = mesh->TotalCharge_C();
  return f;
}

void ChargeMapWriter::Write(const ChargeMapFrame& f) {
  if (!file_) throw InputError(h5_path_ + ": charge map file already closed");
  if (f.patch_charge_C.size() != inverse_area_per_m2_.size() || f.counts.size() + 1 != edges_C_.size())
    throw ConfigError(h5_path_ + ": a charge map frame of another mesh or histogram");
  try {
    const double times[3] = {f.time_s, f.vibration_time_s, f.experiment_time_s};
    for (int k = 0; k < 3; ++k) file_->times[static_cast<std::size_t>(k)].Append(&times[k]);
    file_->histogram[0].Append(f.counts.data());
    file_->histogram[1].Append(&f.underflow);
    file_->histogram[2].Append(&f.overflow);
    const auto& charge = f.patch_charge_C;
    std::vector<double> sigma(charge.size());
    for (std::size_t k = 0; k < charge.size(); ++k) sigma[k] = charge[k] * inverse_area_per_m2_[k];
    file_->wall[0].Append(charge.data());
    file_->wall[1].Append(sigma.data());
    file_->wall[2].Append(&f.total_charge_C);
  } catch (const H5::Exception& e) {
    throw InputError(h5_path_ + ": cannot write a charge map frame: " + e.getDetailMsg());
  }
  ++frames_;
}

void ChargeMapWriter::Close() {
  if (!file_) return;
  for (auto* group : {&file_->times, &file_->histogram, &file_->wall})
    for (auto& d : *group) d.Close();
  file_->h5.close();
  file_.reset();
}

struct SnapshotWriter::File {
  H5::H5File h5;
  H5::Group group;
};

SnapshotWriter::SnapshotWriter(const std::string& h5_path, const std::string& xdmf_path,
                               const RunAttributes& attributes)
    : file_(std::make_unique<File>()), h5_path_(h5_path), xdmf_path_(xdmf_path) {
  try {
    file_->h5 = H5::H5File(h5_path, H5F_ACC_TRUNC);
    H5::Group root = file_->h5.openGroup("/");
    for (const auto& [key, value] : attributes) StringAttribute(root, key, value);
    file_->group = file_->h5.createGroup("/snapshots");
  } catch (const H5::Exception& e) {
    throw InputError(h5_path + ": cannot create the snapshot file: " + e.getDetailMsg());
  }
}

SnapshotWriter::~SnapshotWriter() {
  try {
    Close();
  } catch (...) {
  }
}

SnapshotFrame SnapshotFrame::Of(const Simulation& sim) {
  const auto& p = sim.particles();
  SnapshotFrame f;
  f.time_s = sim.time_s();
  f.vibration_time_s = sim.vibration_time_s();
  f.position_m = p.position_m;
  f.velocity_m_per_s = p.velocity_m_per_s;
  f.angular_velocity_rad_per_s = p.angular_velocity_rad_per_s;
  f.radius_m = p.radius_m;
  f.charge_C = p.charge_C;
  f.id = p.id;
  return f;
}

void SnapshotWriter::Write(const SnapshotFrame& f) {
  if (!file_) throw InputError(h5_path_ + ": snapshot file already closed");
  std::ostringstream name;
  name << std::setw(6) << std::setfill('0') << times_s_.size();
  H5::Group g = file_->group.createGroup(name.str());
  DoubleAttribute(g, "time_s", f.time_s);
  DoubleAttribute(g, "vibration_time_s", f.vibration_time_s);
  WriteMatrix(g, "position_m", f.position_m, "m");
  WriteMatrix(g, "velocity_m_per_s", f.velocity_m_per_s, "m/s");
  WriteMatrix(g, "angular_velocity_rad_per_s", f.angular_velocity_rad_per_s, "rad/s");
  WriteVector(g, "radius_m", f.radius_m, "m");
  WriteVector(g, "charge_C", f.charge_C, "C");
  {
    const hsize_t dims[1] = {f.id.size()};
    H5::DataSet d = g.createDataSet("id", H5::PredType::NATIVE_UINT32, H5::DataSpace(1, dims));
    if (!f.id.empty()) d.write(f.id.data(), H5::PredType::NATIVE_UINT32);
    StringAttribute(d, "units", "1 (index at creation; rows are reordered in space during a run)");
  }
  times_s_.push_back(f.time_s);
  num_particles_ = f.position_m.size();
}

void SnapshotWriter::Close() {
  if (!file_) return;
  file_->group.close();
  file_->h5.close();
  file_.reset();
  const std::string h5_name = std::filesystem::path(h5_path_).filename().string();
  std::ofstream x(xdmf_path_);
  if (!x) throw InputError(xdmf_path_ + ": cannot open for writing");
  x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n"
    << "  <Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < times_s_.size(); ++k) {
    std::ostringstream name;
    name << std::setw(6) << std::setfill('0') << k;
    const std::string base = h5_name + ":/snapshots/" + name.str() + "/";
    const std::string n = std::to_string(num_particles_);
    x << "   <Grid Name=\"t" << name.str() << "\" GridType=\"Uniform\">\n"
      << "    <Time Value=\"" << std::setprecision(10) << times_s_[k] << "\"/>\n"
      << "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\"/>\n"
      << "    <Geometry GeometryType=\"XYZ\">\n"
      << "     <DataItem Dimensions=\"" << n << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
      << base << "position_m</DataItem>\n    </Geometry>\n";
    for (const char* field : {"velocity_m_per_s", "angular_velocity_rad_per_s"}) {
      x << "    <Attribute Name=\"" << field << "\" AttributeType=\"Vector\" Center=\"Node\">\n"
        << "     <DataItem Dimensions=\"" << n << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
        << base << field << "</DataItem>\n    </Attribute>\n";
    }
    for (const char* field : {"radius_m", "charge_C"}) {
      x << "    <Attribute Name=\"" << field << "\" AttributeType=\"Scalar\" Center=\"Node\">\n"
        << "     <DataItem Dimensions=\"" << n << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
        << base << field << "</DataItem>\n    </Attribute>\n";
    }
    x
      << "    <Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\">\n"
      << "     <DataItem Dimensions=\"" << n << "\" NumberType=\"UInt\" Precision=\"4\" Format=\"HDF\">"
      << base << "id</DataItem>\n    </Attribute>\n   </Grid>\n";
  }
  x << "  </Grid>\n </Domain>\n</Xdmf>\n";
  if (!x) throw InputError(xdmf_path_ + ": write failed");
}

}  // namespace tribo::dem
