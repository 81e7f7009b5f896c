#pragma once
// The flight conditions of an evaluation: the nominal case and seeded Monte-Carlo draws.

#include <cstdint>
#include <string>
#include <vector>

#include "sim/dispersions.h"

namespace titanrl {

/// The nominal case, or the seeded Monte-Carlo cases around it.
enum class Scenario { kNominal, kDispersed };
std::string ToString(Scenario scenario);  ///< "nominal", "dispersed"

/// One flight condition of a run.
struct EvaluationCase : FlightCase {
  Scenario scenario = Scenario::kNominal;
  long index = 0;  ///< 0 for nominal, 1..N for dispersed
};

/// The cases of a run: `nominal` first (when asked), then `dispersed` draws around it from the
/// evaluation stream of `seed` (CaseStream::kEvaluation). The same seed gives the same cases.
std::vector<EvaluationCase> MakeCases(const FlightCase& nominal,
                                      const DispersionOptions& dispersions, bool with_nominal,
                                      long dispersed, std::uint64_t seed);

}  // namespace titanrl
