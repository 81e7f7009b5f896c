#include "eval/cases.h"

#include <random>

#include "util/enum_table.h"

namespace titanrl {

namespace {
const EnumTable<Scenario> kScenarios = {{"nominal", Scenario::kNominal},
                                        {"dispersed", Scenario::kDispersed}};
}  // namespace

std::string ToString(Scenario scenario) { return EnumName(scenario, kScenarios); }

std::vector<EvaluationCase> MakeCases(const FlightCase& base, const DispersionOptions& dispersions,
                                      bool with_nominal, long dispersed, std::uint64_t seed) {
  std::vector<EvaluationCase> cases;
  if (with_nominal) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = base;
    c.scenario = Scenario::kNominal;
    cases.push_back(c);
  }
  std::mt19937_64 rng = CaseRng(seed, CaseStream::kEvaluation);
  for (long k = 1; k <= dispersed; ++k) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = DrawCase(dispersions, base, rng);
    c.scenario = Scenario::kDispersed;
    c.index = k;
    cases.push_back(c);
  }
  return cases;
}

}  // namespace titanrl
