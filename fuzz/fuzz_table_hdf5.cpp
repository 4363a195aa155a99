// libFuzzer harness: HDF5 files read as experiment tables
// (ReadExperimentTableHdf5) and as results files (ReadResultsHdf5, what
// `tribocal export` reads).
#include "fuzz_support.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/result_tables.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = tribo::fuzz::InputFile(data, size, ".h5");
  tribo::fuzz::Refuses([&] { tribo::calibration::ReadExperimentTableHdf5(path); });
  tribo::fuzz::Refuses([&] { tribo::calibration::ReadResultsHdf5(path); });
  return 0;
}
