// Internal: running a body on the OpenMP threads of a run, or directly on the
// calling thread when one thread (or a small bed) makes the runtime's
// overhead larger than the work.
#pragma once

#include <omp.h>

#include <cstdint>

#include "tribo/dem/neighbor_list.hpp"

namespace tribo::dem::detail {

// body(thread, num_threads) runs once per thread.
template <typename Body>
void RunOnThreads(int threads, std::uint32_t num_particles, Body&& body) {
  if (threads > 1 && num_particles > kMinParticlesPerThread) {
#pragma omp parallel num_threads(threads)
    body(omp_get_thread_num(), omp_get_num_threads());
  } else {
    body(0, 1);
  }
}

// A barrier among the threads of RunOnThreads (nothing when serial).
inline void ThreadBarrier(int num_threads) {
  if (num_threads > 1) {
#pragma omp barrier
  }
}

}  // namespace tribo::dem::detail
