// libFuzzer harness: experiment tables as CSV text (ParseExperimentTable),
// with each of the ways a table without sigma gets one (the first byte picks).
#include "fuzz_support.hpp"
#include "tribo/calibration/experiment_table.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  tribo::calibration::SigmaOptions sigma;
  if (data[0] % 3 == 1) sigma.relative = 0.05;
  if (data[0] % 3 == 2) {
    sigma.relative = 0.02;
    sigma.floor_uC_per_kg = 0.1;
  }
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  tribo::fuzz::Refuses([&] { tribo::calibration::ParseExperimentTable(text, "fuzz.csv", sigma); });
  return 0;
}
