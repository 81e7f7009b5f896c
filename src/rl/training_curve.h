#pragma once
// The training curve of a run (Figure 15.12, extended), drawn from its metrics.csv and
// evaluations.csv: episode and average returns with the critic's Q0 on its own axis, the
// checkpoints' deterministic flights, and the checkpoint that best_policy.pt holds.

#include <string>

namespace titanrl {

/// Writes the figure to `path` (.png or .svg) from the run's `metrics_csv` and, when it exists,
/// `evaluations_csv`. Returns false (and writes nothing) when the metrics hold no episode.
bool WriteTrainingCurve(const std::string& path, const std::string& metrics_csv,
                        const std::string& evaluations_csv, const std::string& title);

}  // namespace titanrl
