// libFuzzer harness: checkpoints (ReadStateArchive), restored into a small
// simulation as `tribocal simulate --resume` does (Simulation::RestoreState).
#include "fuzz_support.hpp"
#include "tribo/dem/state_archive.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = tribo::fuzz::InputFile(data, size, ".checkpoint.h5");
  tribo::fuzz::Refuses([&] {
    std::vector<std::pair<std::string, std::string>> attributes;
    const tribo::dem::StateArchive archive = tribo::dem::ReadStateArchive(path, &attributes, "checkpoint");
    tribo::dem::Simulation sim = tribo::fuzz::SmallBed();
    sim.RestoreState(archive);
  });
  return 0;
}
