#pragma once
// The flight conditions of an evaluation: the nominal case and seeded Monte-Carlo draws.

#include <cstdint>
#include <string>
#include <vector>

#include "sim/dispersions.h"

namespace titanrl {

/// The nominal case, the seeded Monte-Carlo cases around it, and the stress families: Monte-Carlo
/// cases of wider dispersions and the stress models (docs/evaluation.md, "Stress campaigns").
enum class Scenario { kNominal, kDispersed, kWide, kProfile, kWinds, kSensing, kActuation, kAll };
std::string ToString(Scenario scenario);  ///< "nominal", "dispersed", "wide", ...
/// Throws InputError naming `field` for a name that is not a scenario.
Scenario ParseScenario(const std::string& text, const std::string& field);
/// Every scenario in report order.
const std::vector<Scenario>& AllScenarios();
/// Their names, in the same order.
const std::vector<std::string>& ScenarioNames();
bool IsStressFamily(Scenario scenario);

/// A stress family's cases: its dispersions and the levels of its stress models.
struct StressFamily {
  DispersionOptions dispersions;
  StressLevels levels;
  /// The table's keys: the dispersions' keys of [evaluation], then the levels'.
  template <class Archive>
  void Serialize(Archive& a) {
    dispersions.Serialize(a);
    levels.Serialize(a);
  }
};
/// A family's stated levels (docs/evaluation.md): `wide` widens the dispersions to Titan's
/// 3-sigma density uncertainty and adds entry errors; `profile`, `winds`, `sensing` and
/// `actuation` add one model each to today's dispersions; `all` is everything at once.
StressFamily DefaultFamily(Scenario family);
/// Throws InputError naming `section`.KEY.
void Validate(const StressFamily& family, const std::string& section);

/// One flight condition of a run.
struct EvaluationCase : FlightCase {
  Scenario scenario = Scenario::kNominal;
  long index = 0;  ///< 0 for nominal, 1..N for the Monte-Carlo scenarios
};

/// The cases of a run: `nominal` first (when asked), then `dispersed` draws around it from the
/// evaluation stream of `seed` (CaseStream::kEvaluation). The same seed gives the same cases.
std::vector<EvaluationCase> MakeCases(const FlightCase& nominal,
                                      const DispersionOptions& dispersions, bool with_nominal,
                                      long dispersed, std::uint64_t seed);
/// `count` cases of a stress family around `nominal`, from the family's own stream of `seed`:
/// each the dispersions' draws, then the stress models' (DrawStress), the levels multiplied by
/// `level` (1 = as stated). Every contender flies the same cases.
std::vector<EvaluationCase> MakeFamilyCases(const FlightCase& nominal, Scenario family,
                                            const StressFamily& options, long count,
                                            std::uint64_t seed, double level = 1.0);

}  // namespace titanrl
