// Writes the binary seeds of the fuzz corpora into DIR/table_hdf5 and
// DIR/checkpoint (the text seeds are in fuzz/corpus/): an HDF5 experiment
// table, a results file as `tribocal fit` writes one, and the checkpoint of
// the checkpoint harness's bed after a few steps.
#include <H5Cpp.h>

#include <filesystem>
#include <iostream>

#include "fuzz_support.hpp"
#include "tribo/calibration/result_tables.hpp"
#include "tribo/dem/state_archive.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds DIR\n";
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  std::filesystem::create_directories(dir / "table_hdf5");
  std::filesystem::create_directories(dir / "checkpoint");
  {
    H5::H5File file((dir / "table_hdf5" / "table.h5").string(), H5F_ACC_TRUNC);
    const std::vector<std::pair<std::string, std::vector<double>>> columns = {
        {"rh_percent", {30, 30, 50}}, {"mass_loading_g", {5, 5, 10}}, {"time_s", {60, 60, 120}},
        {"q_per_m_uC_per_kg", {-4.5, -4.7, -2.25}}, {"sigma_uC_per_kg", {0.2, 0.2, 0.1}}, {"replicate", {0, 1, 0}}};
    for (const auto& [name, values] : columns) {
      const hsize_t dims[1] = {values.size()};
      file.createDataSet(name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(1, dims))
          .write(values.data(), H5::PredType::NATIVE_DOUBLE);
    }
  }
  {
    tribo::calibration::ResultTable fits{"work_function_fit", {}};
    fits.Number("rh_percent", "%", {10, 50, 90}).Number("work_function_difference_eV", "eV", {0.8, 0.56, 0.22})
        .Number("standard_error_eV", "eV", {0.01, 0.01, 0.01}).Number("converged", "1", {1, 1, 1});
    tribo::calibration::ResultTable curves{"humidity_curves", {}};
    curves.Text("form", {"linear"}).Number("chi2", "1", {1.0}).Number("aicc", "1", {9.0});
    tribo::calibration::ResultTable params{"curve_parameters", {}};
    params.Text("form", {"linear", "linear"}).Text("parameter", {"a_eV", "b_eV_per_percent"})
        .Number("value", "", {0.9, -0.0073});
    tribo::calibration::ResultTable cov{"curve_covariance", {}};
    cov.Text("form", {"linear", "linear", "linear", "linear"}).Number("covariance", "", {1e-4, -1e-6, -1e-6, 2e-8});
    tribo::calibration::WriteResultsHdf5((dir / "table_hdf5" / "fit.h5").string(),
                                         {{"tribocal.selected_curve", "linear"}}, {fits, curves, params, cov});
  }
  {
    tribo::dem::Simulation sim = tribo::fuzz::SmallBed();
    for (int k = 0; k < 50; ++k) sim.Step();
    tribo::dem::StateArchive archive;
    sim.SaveState(archive);
    tribo::dem::WriteStateArchive((dir / "checkpoint" / "checkpoint.h5").string(), archive,
                                  {{"tribocal.threads", "1"}});
  }
  std::cout << "seeds in " << dir.string() << "\n";
  return 0;
}
