// libFuzzer harness: `tribocal simulate` configs (dem::ReadBedConfig), the
// TOML every command reads for its bed.
#include "fuzz_support.hpp"
#include "tribo/dem/bed_config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = tribo::fuzz::InputFile(data, size, ".toml");
  tribo::fuzz::Refuses([&] { tribo::dem::ReadBedConfig(path); });
  return 0;
}
