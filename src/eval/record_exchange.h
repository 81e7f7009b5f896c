#pragma once
// The flight records of an evaluation flown across MPI ranks, gathered on rank 0.

#include "eval/evaluator.h"
#include "util/mpi_world.h"

namespace titanrl {

/// Rank 0 receives every rank's flights and orders them as one process flies them: by
/// contender (ContenderNames), each nominal first and then by case index. Wall times are the
/// slowest rank's; the action count is the sum. The other ranks keep their own result.
void GatherOnRoot(const MpiWorld& world, EvaluationResult* result);

}  // namespace titanrl
