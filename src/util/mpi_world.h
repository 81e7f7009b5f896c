#pragma once
// The MPI world of a command launched by mpirun (OpenMPI, MPICH, Slurm's PMI): rank, size,
// and gathering byte buffers on rank 0. Without a launcher the process is rank 0 of 1 and MPI
// is never initialised, so the binary runs alone as it always did.

#include <string>
#include <vector>

namespace titanrl {

class MpiWorld {
 public:
  /// Initialises MPI when a launcher started this process; finalised when the program ends.
  static MpiWorld& Get();
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool root() const { return rank_ == 0; }
  bool active() const { return active_; }
  /// Every rank's buffer, in rank order, on rank 0 (an empty list on the others).
  std::vector<std::string> Gather(const std::string& mine) const;
  /// Rank 0's `text` on every rank (the others' argument is ignored).
  std::string Broadcast(const std::string& text) const;
  /// Ends every rank of the job with `code` (a rank that failed while others wait).
  [[noreturn]] void Abort(int code) const;

  ~MpiWorld();

 private:
  MpiWorld();
  int rank_ = 0, size_ = 1;
  bool active_ = false;
};

/// True when this process was started by an MPI launcher (its environment says so).
bool LaunchedByMpi();

/// This process's rank once MpiWorld::Get() has initialised MPI, else 0 (never initialises).
int CurrentMpiRank();

}  // namespace titanrl
