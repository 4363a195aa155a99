// Independent runs shared over MPI ranks, and errors told once (run_group.hpp).
#include "tribo/calibration/run_group.hpp"

#include <mpi.h>

#include <algorithm>
#include <cstdint>

namespace tribo::calibration {

RunGroup RunGroup::World() {
  int initialised = 0, finalised = 0;
  MPI_Initialized(&initialised);
  MPI_Finalized(&finalised);
  if (!initialised || finalised) return RunGroup(0, 1);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  return RunGroup(rank, size);
}

void RunGroup::Check(std::exception_ptr error) const {
  // The lowest rank that failed reports; size_ when none did.
  int mine = error ? rank_ : size_;
  int first = mine;
  if (size_ > 1) MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  if (first == size_) return;
  if (first == rank_) std::rethrow_exception(error);
  throw PeerFailure();
}

std::vector<std::vector<double>> RunGroup::Share(std::size_t items,
                                                 const std::function<std::vector<double>(std::size_t)>& compute) const {
  std::vector<std::vector<double>> results(items);
  std::exception_ptr error;
  for (std::size_t k = static_cast<std::size_t>(rank_); k < items && !error; k += static_cast<std::size_t>(size_)) {
    try {
      results[k] = compute(k);
    } catch (...) {
      error = std::current_exception();
    }
  }
  Check(error);
  if (size_ == 1) return results;
  for (std::size_t k = 0; k < items; ++k) {
    const int owner = static_cast<int>(k % static_cast<std::size_t>(size_));
    std::uint64_t length = results[k].size();
    MPI_Bcast(&length, 1, MPI_UINT64_T, owner, MPI_COMM_WORLD);
    results[k].resize(length);
    MPI_Bcast(results[k].data(), static_cast<int>(length), MPI_DOUBLE, owner, MPI_COMM_WORLD);
  }
  return results;
}

void RunGroup::Broadcast(std::vector<std::uint8_t>& bytes, int owner) const {
  if (size_ == 1) return;
  std::uint64_t length = bytes.size();
  MPI_Bcast(&length, 1, MPI_UINT64_T, owner, MPI_COMM_WORLD);
  bytes.resize(length);
  constexpr std::uint64_t kPiece = std::uint64_t{1} << 30;
  for (std::uint64_t at = 0; at < length; at += kPiece)
    MPI_Bcast(bytes.data() + at, static_cast<int>(std::min(kPiece, length - at)), MPI_BYTE, owner, MPI_COMM_WORLD);
}

}  // namespace tribo::calibration
