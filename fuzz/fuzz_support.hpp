// What the fuzz harnesses share: the input written to a file for the readers
// that take a path, and the rule that a rejected input is one of tribocal's
// own errors (InputError, ConfigError); any other exception escapes and
// aborts the run, so libFuzzer reports it with the input that caused it.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

#include "tribo/dem/errors.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::fuzz {

// A file of this process that holds `data` (rewritten for every input).
inline std::string InputFile(const std::uint8_t* data, std::size_t size, const char* extension) {
  const std::string path = "/tmp/tribocal_fuzz_" + std::to_string(::getpid()) + extension;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

// Runs `read`; tribocal's own errors are the clear refusals it may give.
template <typename Read>
void Refuses(Read&& read) {
  try {
    read();
  } catch (const tribo::InputError&) {
  } catch (const tribo::ConfigError&) {
  }
}

// The checkpoint harness's bed: 20 spheres in a small cylinder, made anew
// for each input (a restore changes it); make_seeds saves its state.
inline tribo::dem::Simulation SmallBed() {
  tribo::dem::SimulationOptions o;
  o.container = tribo::dem::CylinderContainer{0.006, 0.012};
  o.num_threads = 1;
  tribo::dem::InsertionOptions ins;
  ins.count = 20;
  ins.radius_min_m = 0.4e-3;
  ins.radius_max_m = 0.5e-3;
  ins.z_max_m = 0.0045;
  ins.seed = 1;
  return tribo::dem::Simulation(o, tribo::dem::InsertRandomPacking(ins, o.container, o.particle_material.density_kg_per_m3));
}

}  // namespace tribo::fuzz
