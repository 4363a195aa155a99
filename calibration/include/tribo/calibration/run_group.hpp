// Independent forward-model runs spread over MPI ranks (DESIGN.md sec. 3,
// "Scale"): `mpirun -np P tribocal fit ...` gives each rank every P-th bed to
// simulate and shares the results, so a cluster runs a large calibration
// unchanged; one process without mpirun runs them all.
#pragma once

#include <cstddef>
#include <cstdint>
#include <exception>
#include <functional>
#include <stdexcept>
#include <vector>

namespace tribo::calibration {

// Thrown on the ranks that did not fail when another rank's work threw:
// that rank reports its own error, these stay silent.
class PeerFailure : public std::runtime_error {
 public:
  PeerFailure() : std::runtime_error("another MPI rank failed") {}
};

class RunGroup {
 public:
  // MPI_COMM_WORLD when MPI is initialised, else this process alone.
  static RunGroup World();
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }

  // Collective: when any rank passes an error, every rank throws: the lowest
  // rank that failed its own error (so an error every rank met, or several
  // met, is told once), the others PeerFailure. Call it after work that may
  // fail on some ranks only, before the next collective step.
  void Check(std::exception_ptr error) const;

  // Runs compute(k) for the items this rank owns (k % size == rank), then
  // gives every rank every item's result. If compute throws on any rank, every
  // rank throws as in Check.
  std::vector<std::vector<double>> Share(std::size_t items,
                                         const std::function<std::vector<double>(std::size_t)>& compute) const;

  // Collective: `bytes` of rank `owner` to every rank (in pieces of at most
  // 1 GiB, MPI's counts being int). One process: nothing to do.
  void Broadcast(std::vector<std::uint8_t>& bytes, int owner) const;

 private:
  RunGroup(int rank, int size) : rank_(rank), size_(size) {}
  int rank_ = 0, size_ = 1;
};

}  // namespace tribo::calibration
