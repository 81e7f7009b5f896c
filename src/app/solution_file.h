#pragma once
// An optimize solution.json: written by `titanrl optimize`, read back as a warm start, a
// re-plan's previous plan, an open-loop schedule, the evaluator's baseline or a training
// demonstration. Every reader checks what it reads (InputError naming the flag, the field,
// the value and the rule).

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "control/guidance.h"
#include "control/optimal_control.h"
#include "eval/evaluator.h"
#include "sim/simulator.h"

namespace titanrl {

struct Config;

/// What solution.json records of a solve: the result, the problem it solved (`config`'s
/// sections, its TOML and source), the replay of its optimum and the solver's point.
nlohmann::json SolutionJson(const OptimalLandingProblem& problem,
                            const OptimalControlResult& result, const Config& config,
                            const RunResult& replay);

/// Segments as solution.json records them (read back by SolutionSegments).
nlohmann::json SegmentsJson(const std::vector<SolutionSegment>& segments);

/// Reads a JSON file (InputError naming `flag` and the path when it cannot be read or parsed).
nlohmann::json ReadJsonFile(const std::string& path, const std::string& flag);

/// solution[key] as a finite number, `fallback` when it is missing; InputError naming `flag`,
/// the key and the value for any other kind or a non-finite number.
double SolutionNumber(const nlohmann::json& solution, const std::string& key, double fallback,
                      const std::string& flag);
/// The same for a true/false field and a text field.
bool SolutionBool(const nlohmann::json& solution, const std::string& key, bool fallback,
                  const std::string& flag);
std::string SolutionText(const nlohmann::json& solution, const std::string& key,
                         const std::string& fallback, const std::string& flag);

/// Reads an optimize solution.json (InputError naming `flag` when it is not one).
nlohmann::json ReadSolutionJson(const std::string& path, const std::string& flag);
std::vector<SolutionSegment> SolutionSegments(const nlohmann::json& solution,
                                              const std::string& flag);
/// The solver's point in solution.json ("solver_point"), and back (InputError naming `flag`
/// for a malformed one).
nlohmann::json SolverPointJson(const SolverPoint& point);
SolverPoint SolverPointFromJson(const nlohmann::json& j, const std::string& flag);
/// The plan of a solution read by ReadSolutionJson: its problem (the optimal_control and
/// integrator sections of its config_toml), segments, flare altitude, horizon scale and solver
/// point. InputError unless it is an IPOPT touchdown plan whose segments match its config.
LandingPlan LandingPlanFromSolution(const nlohmann::json& solution, const std::string& path,
                                    const std::string& flag);
/// The solution's controls as a schedule (open-loop replay).
ControlSchedule ReadSolutionSchedule(const std::string& path, const std::string& flag);
/// The same from a solution already read (ReadSolutionJson of `path`).
ControlSchedule SolutionSchedule(const nlohmann::json& solution, const std::string& path,
                                 const std::string& flag);

/// The baseline of an evaluation read from `path` (messages name `flag`): its schedule, summary
/// and, when `with_plan`, its plan (LandingPlanFromSolution).
Baseline LoadBaseline(const std::string& path, bool with_plan,
                      const std::string& flag = "--baseline");

}  // namespace titanrl
