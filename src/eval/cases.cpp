#include "eval/cases.h"

#include <random>

namespace titanrl {

std::vector<EvaluationCase> MakeCases(const FlightCase& base, const DispersionOptions& dispersions,
                                      bool with_nominal, long dispersed, std::uint64_t seed) {
  std::vector<EvaluationCase> cases;
  if (with_nominal) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = base;
    c.scenario = "nominal";
    cases.push_back(c);
  }
  std::mt19937_64 rng = CaseRng(seed, CaseStream::kEvaluation);
  for (long k = 1; k <= dispersed; ++k) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = DrawCase(dispersions, base, rng);
    c.scenario = "dispersed";
    c.index = k;
    cases.push_back(c);
  }
  return cases;
}

}  // namespace titanrl
