#include "util/mpi_world.h"

#include <mpi.h>

#include <cstdlib>
#include <stdexcept>

// The calls go to the profiling names (PMPI_*): IPOPT's sequential MUMPS, linked before
// libmpi, defines a fake MPI_Init, MPI_Comm_rank and MPI_Finalize (rank 0 of 1) that would
// otherwise shadow Open MPI's.

namespace titanrl {

namespace {
int current_rank = 0;
}  // namespace

int CurrentMpiRank() { return current_rank; }

bool LaunchedByMpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS"}) {
    if (std::getenv(name) != nullptr) return true;
  }
  return false;
}

MpiWorld::MpiWorld() {
  if (!LaunchedByMpi()) return;
  int provided = 0;
  if (PMPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
    throw std::runtime_error("MPI_Init_thread failed");
  }
  active_ = true;
  PMPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  PMPI_Comm_size(MPI_COMM_WORLD, &size_);
  current_rank = rank_;
}

MpiWorld::~MpiWorld() {
  int finalized = 0;
  if (active_ && PMPI_Finalized(&finalized) == MPI_SUCCESS && !finalized) PMPI_Finalize();
}

MpiWorld& MpiWorld::Get() {
  static MpiWorld world;
  return world;
}

std::vector<std::string> MpiWorld::Gather(const std::string& mine) const {
  if (!active_ || size_ == 1) return {mine};
  const long long length = static_cast<long long>(mine.size());
  std::vector<long long> lengths(root() ? size_ : 0);
  PMPI_Gather(&length, 1, MPI_LONG_LONG, lengths.data(), 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD);
  std::vector<int> counts, offsets;
  std::string all;
  if (root()) {
    long long total = 0;
    for (long long l : lengths) {
      if (l > (1LL << 30) || total > (1LL << 31) - 1 - l)
        throw std::runtime_error("MPI gather beyond 2 GB");
      counts.push_back(static_cast<int>(l));
      offsets.push_back(static_cast<int>(total));
      total += l;
    }
    all.resize(static_cast<std::size_t>(total));
  }
  PMPI_Gatherv(mine.data(), static_cast<int>(mine.size()), MPI_CHAR, all.data(), counts.data(),
               offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD);
  std::vector<std::string> parts;
  for (int r = 0; r < static_cast<int>(counts.size()); ++r)
    parts.push_back(all.substr(offsets[r], counts[r]));
  return parts;
}

std::string MpiWorld::Broadcast(const std::string& text) const {
  if (!active_ || size_ == 1) return text;
  long long length = root() ? static_cast<long long>(text.size()) : 0;
  PMPI_Bcast(&length, 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD);
  if (length < 0 || length > (1LL << 30)) throw std::runtime_error("MPI broadcast beyond 1 GB");
  std::string out = root() ? text : std::string(static_cast<std::size_t>(length), '\0');
  PMPI_Bcast(out.data(), static_cast<int>(length), MPI_CHAR, 0, MPI_COMM_WORLD);
  return out;
}

void MpiWorld::Abort(int code) const {
  if (active_) PMPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

}  // namespace titanrl
