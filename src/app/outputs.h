#pragma once
// Files every flight command writes: trajectory.csv, summary.json and the time-history plot.

#include <nlohmann/json.hpp>

#include "control/guidance.h"
#include <string>
#include <vector>

#include "control/optimal_control.h"
#include "sim/simulator.h"

namespace titanrl {

/// Columns of trajectory.csv (shared by simulate, land, optimize, evaluate).
inline constexpr const char* kTrajectoryCsvHeader =
    "t_s,altitude_km,ur_kms,ut_kms,speed_ms,mach,dynamic_pressure_pa,heating_rate,"
    "stagnation_temperature_k,alpha_rad,thrust_n";

/// Writes samples to `path` atomically.
void WriteTrajectoryCsv(const std::string& path, const std::vector<TrajectorySample>& samples);

/// The summary of one flight (fields documented in docs/commands.md, "Outputs").
nlohmann::json FlightSummary(const RunResult& result, double t0_s, double initial_altitude_km);

/// Prints the summary's headline numbers to stdout.
void PrintSummary(const std::string& label, const nlohmann::json& summary);
/// Fixed-point formatting.
std::string Fixed(double v, int digits);

/// Reads an optimize solution.json (InputError naming `flag` when it is not one).
nlohmann::json ReadSolutionJson(const std::string& path, const std::string& flag);
std::vector<SolutionSegment> SolutionSegments(const nlohmann::json& solution, const std::string& flag);
/// The solver's point in solution.json ("solver_point"), and back (InputError naming `flag`
/// for a malformed one).
nlohmann::json SolverPointJson(const SolverPoint& point);
SolverPoint SolverPointFromJson(const nlohmann::json& j, const std::string& flag);
/// The plan of a solution read by ReadSolutionJson: its problem (the optimal_control and
/// integrator sections of its config_toml), segments, flare altitude, horizon scale and solver
/// point. InputError unless it is an IPOPT touchdown plan whose segments match its config.
LandingPlan LandingPlanFromSolution(const nlohmann::json& solution, const std::string& path, const std::string& flag);
/// The solution's controls as a schedule (open-loop replay).
ControlSchedule ReadSolutionSchedule(const std::string& path, const std::string& flag);
/// The same from a solution already read (ReadSolutionJson of `path`).
ControlSchedule SolutionSchedule(const nlohmann::json& solution, const std::string& path, const std::string& flag);

/// Writes JSON atomically, pretty-printed.
void WriteJson(const std::string& path, const nlohmann::json& json);

/// Time histories (altitude, speeds, controls, heating and dynamic pressure) as a 2x2 figure.
/// "touchdown after 16550 s at 2.80 m/s down, 7.10 m/s along" (or how the flight ended) of a
/// flight summary (FlightSummary): what a trajectory figure's title says.
std::string OutcomeTitle(const nlohmann::json& summary);

void WriteTrajectoryPlot(const std::string& path, const std::vector<TrajectorySample>& samples,
                         const std::string& title);

}  // namespace titanrl
