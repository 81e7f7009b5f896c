#pragma once
// What one flight of a contender measured, and the statistics of many: success rates with
// Wilson intervals, per-metric distributions, success by dispersion and the worst flights.

#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "control/guidance.h"
#include "eval/cases.h"
#include "sim/simulator.h"

namespace titanrl {

/// The contenders, in report order: the learned policy, optimal guidance re-planning closed loop,
/// the baseline's plan replayed open loop, and the oracle (each case solved with its true model).
enum class Contender { kPolicy, kReplanning, kBaseline, kOracle };
std::string ToString(Contender contender);  ///< "policy", "replanning", "baseline", "oracle"
/// Their record names (summary.json's keys), in report order.
const std::vector<std::string>& ContenderNames();
/// How the report names a contender (by its record name).
std::string ContenderTitle(const std::string& contender);

/// How a flight ended: on the ground, or in the air by the environment's step limit or bounds,
/// the simulator's time limit, or an integrator failure.
/// How a flight ended. kRanDry: the propellant ran out before the flight's end (wherever it
/// ended: a contender that runs dry has failed).
enum class FlightOutcome { kTouchdown, kStepLimit, kOutOfBounds, kTimeLimit, kFailure, kRanDry };
std::string ToString(FlightOutcome outcome);  ///< "touchdown", "step_limit", ...

/// Metrics of one flight (units in the names; see docs/evaluation.md).
struct FlightRecord {
  Contender contender = Contender::kPolicy;
  EvaluationCase flight_case;
  FlightOutcome outcome = FlightOutcome::kFailure;
  bool success = false;  ///< touchdown within the speed limits
  double touchdown_vertical_ms = 0.0, touchdown_horizontal_ms = 0.0, touchdown_speed_ms = 0.0;
  double flight_time_s = 0.0;
  double downrange_km = 0.0;  ///< ground distance flown to the end of the flight
  /// with a site: the signed miss of the touchdown (m, positive beyond the site; NaN without a
  /// site or a touchdown), and whether it was soft and within target.tolerance_m
  double miss_m = NAN;
  bool on_target = false;
  double heat_load = 0.0, mean_heating_rate = 0.0, peak_heating_rate = 0.0;
  double mean_dynamic_pressure_pa = 0.0, peak_dynamic_pressure_pa = 0.0;
  double peak_deceleration_g = 0.0;  ///< lift plus drag over the mass, in g0
  /// peaks from kDescentPeaksAfterS on (the start's are every contender's alike)
  double descent_peak_heating_rate = 0.0, descent_peak_dynamic_pressure_pa = 0.0;
  double peak_stagnation_temperature_k = 0.0;
  double thrust_impulse_ns = 0.0;    ///< integral of the thrust produced over time, N s
  double propellant_used_kg = 0.0;   ///< mass burnt (0 with constant mass)
  double burnout_time_s = NAN;       ///< when the propellant ran out (NaN: it did not)
  double alpha_variation_rad = 0.0;  ///< total variation of alpha, rad
  double episode_return = 0.0;       ///< policy only: the environment's reward
  long control_steps = 0;
  /// re-planning guidance only: re-plans tried, those not adopted (the previous plan flown
  /// on), those whose solve did not converge (adopted or not, by guidance.adopt), the wall
  /// time of each re-plan (s), the final density-scale estimate
  long replans = 0, failed_replans = 0, unconverged_replans = 0;
  std::vector<double> replan_wall_s;
  std::vector<ReplanRecord> replan_log;  ///< every re-plan of the flight (replans.csv)
  double density_estimate = 1.0;
  double cd0_estimate = 1.0;
  double mass_estimate = 1.0;
  std::string solver_status;  ///< oracle only: the solver's status of the case's solve
  std::vector<TrajectorySample> trajectory;  ///< kept for nominal flights or on request
};

/// Aggregates per scenario and contender: success rate, outcome counts, and per metric the
/// mean, std, p5, p50, p95 and the number of flights they are over (touchdown speeds: the
/// flights that touched down; null statistics when none did).
nlohmann::json Aggregate(const std::vector<FlightRecord>& flights);

/// Success of the dispersed flights broken down by dispersion, per contender: per atmosphere
/// table (in the order of the tables' first appearance) and per tercile of the density scale,
/// the mass and cD0 (tercile bounds from the cases themselves, shared by the contenders).
/// Each group: {"group", "low", "high" (terciles only), "flights", "successes", "success_rate"}.
nlohmann::json DispersionBreakdown(const std::vector<FlightRecord>& flights);

/// Up to `count` failed dispersed flights of each contender, worst first: flights that never
/// touched down (by index), then the hardest touchdowns by total speed; each with its case.
nlohmann::json WorstFlights(const std::vector<FlightRecord>& flights, std::size_t count = 3);
/// The same flights: per contender name, up to `count` failed dispersed flights, never-landed
/// first (by case), then the hardest touchdowns.
std::map<std::string, std::vector<const FlightRecord*>> WorstFailedFlights(
    const std::vector<FlightRecord>& flights, std::size_t count = 3);

/// The 95 % Wilson score interval of a success rate (the interval the report gives).
std::pair<double, double> WilsonInterval(long successes, long trials);

/// A statistic of Aggregate's metrics, NaN where it is null.
inline double Statistic(const nlohmann::json& metric, const char* key) {
  return metric[key].is_number() ? metric[key].get<double>() : std::nan("");
}

/// Names, units and meanings of the per-flight metrics (used by the report and summary.json).
struct MetricInfo {
  const char* name;
  const char* unit;
  const char* meaning;
  double FlightRecord::*field;
};
const std::vector<MetricInfo>& FlightMetrics();
double MetricValue(const FlightRecord& flight, const std::string& name);

}  // namespace titanrl
