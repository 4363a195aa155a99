// libFuzzer harness: `tribocal simulate` configs (ReadSimulateConfig), the
// TOML every command reads for its bed.
#include "fuzz_support.hpp"
#include "tribocal/simulate_config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = tribo::fuzz::InputFile(data, size, ".toml");
  tribo::fuzz::Refuses([&] { tribo::app::ReadSimulateConfig(path); });
  return 0;
}
