#include <cmath>
#include <string>
#include <vector>

#include "control/optimal_control.h"
#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {

const std::vector<std::pair<const char*, TimeGrid>> kGrids = {
    {"uniform", TimeGrid::kUniform},
    {"linear", TimeGrid::kLinear},
    {"exponential", TimeGrid::kExponential}};
const std::vector<std::pair<const char*, CostKind>> kCosts = {
    {"heat_load", CostKind::kHeatLoad},
    {"mean_heating_rate", CostKind::kMeanHeatingRate},
    {"mean_dynamic_pressure", CostKind::kMeanDynamicPressure},
    {"mean_stagnation_temperature", CostKind::kMeanStagnationTemperature},
    {"peak_heating_rate", CostKind::kPeakHeatingRate},
    {"min_downrange", CostKind::kMinDownrange},
    {"max_downrange", CostKind::kMaxDownrange}};
const std::vector<std::pair<const char*, TerminalCondition>> kTerminals = {
    {"touchdown", TerminalCondition::kTouchdown}, {"book", TerminalCondition::kBook}};
const std::vector<std::pair<const char*, Transcription>> kTranscriptions = {
    {"single_shooting", Transcription::kSingleShooting},
    {"multiple_shooting", Transcription::kMultipleShooting}};
const std::vector<std::pair<const char*, NlpSolver>> kSolvers = {{"ipopt", NlpSolver::kIpopt},
                                                                 {"slsqp", NlpSolver::kSlsqp}};
const std::vector<std::pair<const char*, GradientMethod>> kGradients = {
    {"exact", GradientMethod::kExact}, {"finite-difference", GradientMethod::kFiniteDifference}};

const EnumTable<SolveStatus> kSolveStatuses = {
    {"success", SolveStatus::kSuccess},
    {"acceptable", SolveStatus::kAcceptable},
    {"infeasible", SolveStatus::kInfeasible},
    {"search_direction_too_small", SolveStatus::kSearchDirectionTooSmall},
    {"diverging", SolveStatus::kDiverging},
    {"user_stop", SolveStatus::kUserStop},
    {"feasible_point_found", SolveStatus::kFeasiblePointFound},
    {"max_iterations", SolveStatus::kMaxIterations},
    {"restoration_failed", SolveStatus::kRestorationFailed},
    {"step_computation_error", SolveStatus::kStepComputationError},
    {"max_cpu_time", SolveStatus::kMaxCpuTime},
    {"not_enough_degrees_of_freedom", SolveStatus::kNotEnoughDegreesOfFreedom},
    {"invalid_problem", SolveStatus::kInvalidProblem},
    {"invalid_option", SolveStatus::kInvalidOption},
    {"invalid_number", SolveStatus::kInvalidNumber},
    {"unrecoverable_exception", SolveStatus::kUnrecoverableException},
    {"exception", SolveStatus::kException},
    {"insufficient_memory", SolveStatus::kInsufficientMemory},
    {"internal_error", SolveStatus::kInternalError},
    {"unknown_ipopt_status", SolveStatus::kUnknownIpoptStatus},
    {"simulation_failed", SolveStatus::kSimulationFailed},
    {"solver_failed", SolveStatus::kSolverFailed},
    {"max_wall_time", SolveStatus::kMaxWallTime},
    {"error", SolveStatus::kError}};

const EnumTable<SegmentEnding> kSegmentEndings = {{"time", SegmentEnding::kTime},
                                                  {"flare_altitude", SegmentEnding::kFlareAltitude},
                                                  {"ground", SegmentEnding::kGround}};

}  // namespace

TimeGrid ParseTimeGrid(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kGrids);
}
CostKind ParseCostKind(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kCosts);
}
TerminalCondition ParseTerminalCondition(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kTerminals);
}
Transcription ParseTranscription(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kTranscriptions);
}
NlpSolver ParseNlpSolver(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kSolvers);
}
GradientMethod ParseGradientMethod(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kGradients);
}
SegmentEnding ParseSegmentEnding(const std::string& t, const std::string& f) {
  return ParseEnum(t, f, kSegmentEndings);
}
std::string ToString(SegmentEnding v) { return EnumName(v, kSegmentEndings); }
std::string ToString(SolveStatus v) { return EnumName(v, kSolveStatuses); }
std::string ToString(TimeGrid v) { return EnumName(v, kGrids); }
std::string ToString(CostKind v) { return EnumName(v, kCosts); }
std::string ToString(TerminalCondition v) { return EnumName(v, kTerminals); }
std::string ToString(Transcription v) { return EnumName(v, kTranscriptions); }
std::string ToString(NlpSolver v) { return EnumName(v, kSolvers); }
std::string ToString(GradientMethod v) { return EnumName(v, kGradients); }

void Validate(const OptimalControlOptions& o) {
  const std::string p = "optimal_control.";
  if (o.target.enabled) {
    Validate(o.target);
    Require(o.terminal == TerminalCondition::kTouchdown, "target.enabled", "true",
            "needs optimal_control.terminal = \"touchdown\" (a site is where the flight lands)");
    Require(o.cost != CostKind::kMinDownrange && o.cost != CostKind::kMaxDownrange, p + "cost",
            ToString(o.cost),
            "must not be a downrange cost with a site (the site fixes the downrange)");
  }
  Require((o.cost != CostKind::kMinDownrange && o.cost != CostKind::kMaxDownrange) ||
              o.terminal == TerminalCondition::kTouchdown,
          p + "cost", ToString(o.cost), "needs optimal_control.terminal = \"touchdown\"");
  Require(std::isfinite(o.initial_downrange_km) && o.initial_downrange_km >= 0.0,
          p + "initial_downrange_km", o.initial_downrange_km, "must be finite and >= 0");
  // IPOPT options that name a file to write or read, or a library to load, would let a config
  // overwrite any file or run any code: a config may not set them (the iteration log is in
  // the output directory's solver.log)
  for (const auto& opt : o.ipopt_options) {
    const std::string& n = opt.name;
    auto ends_with = [&](const std::string& tail) {
      return n.size() >= tail.size() && n.compare(n.size() - tail.size(), tail.size(), tail) == 0;
    };
    Require(!(ends_with("file") || ends_with("file_name") || ends_with("lib") ||
              n.rfind("print_options", 0) == 0),
            p + "ipopt." + n,
            opt.type == OptimalControlOptions::SolverOption::Type::kString ? "\"" + opt.text + "\""
                                                                           : opt.text,
            "names a file or a library, which a config may not set (the iteration log is the "
            "output directory's solver.log)");
  }
  auto finite = [&](double v, const char* name) {
    Require(std::isfinite(v), p + name, v, "must be finite");
  };
  Require(std::isfinite(o.initial_altitude_km) && o.initial_altitude_km > 0.0,
          p + "initial_altitude_km", o.initial_altitude_km, "must be finite and > 0");
  // a re-plan near the ground keeps the approach and the flare only
  const int min_segments = o.terminal == TerminalCondition::kBook ? 1 : (o.flare ? 2 : 1);
  Require(o.segments >= min_segments && o.segments <= 500, p + "segments", o.segments,
          "must be in [" + std::to_string(min_segments) + ", 500] for this formulation");
  for (auto [v, name] : {std::pair{o.bounds.alpha_min_deg, "alpha_min_deg"},
                         {o.bounds.alpha_max_deg, "alpha_max_deg"}}) {
    finite(v, name);
    Require(std::fabs(v) <= 90.0, p + name, v, "must be in [-90, 90] deg");
  }
  Require(o.bounds.alpha_min_deg <= o.bounds.alpha_max_deg, p + "alpha_min_deg",
          o.bounds.alpha_min_deg,
          "must be <= alpha_max_deg (" + std::to_string(o.bounds.alpha_max_deg) + ")");
  finite(o.bounds.thrust_min_n, "thrust_min_n");
  finite(o.bounds.thrust_max_n, "thrust_max_n");
  // a solution's controls must read back (solution files hold thrust within kMaxThrustN)
  Require(o.bounds.thrust_max_n <= kMaxThrustN, p + "thrust_max_n", o.bounds.thrust_max_n,
          "must be at most 1e6 N");
  Require(o.bounds.thrust_min_n >= 0.0, p + "thrust_min_n", o.bounds.thrust_min_n, "must be >= 0");
  Require(o.bounds.thrust_min_n <= o.bounds.thrust_max_n, p + "thrust_min_n", o.bounds.thrust_min_n,
          "must be <= thrust_max_n (" + std::to_string(o.bounds.thrust_max_n) + ")");
  Require(std::isfinite(o.bounds.fixed_thrust_n) && o.bounds.fixed_thrust_n >= 0.0 &&
              o.bounds.fixed_thrust_n <= kMaxThrustN,
          p + "fixed_thrust_n", o.bounds.fixed_thrust_n, "must be in [0, 1e6] N");
  Require(std::isfinite(o.grid_factor) && o.grid_factor > 0.0, p + "grid_factor", o.grid_factor,
          "must be finite and > 0");
  Require(o.initial_state.empty() || o.initial_state.size() == 3, p + "initial_state",
          o.initial_state.size(), "must be empty or [r km, ur km/s, ut km/s] (3 numbers)");
  for (std::size_t i = 0; i < o.initial_state.size(); ++i) {
    Require(std::isfinite(o.initial_state[i]), p + "initial_state[" + std::to_string(i) + "]",
            o.initial_state[i], "must be finite");
  }
  // a clock far beyond a flight's hours would not advance by a control segment's seconds
  Require(std::isfinite(o.start_time_s) && o.start_time_s >= 0.0 && o.start_time_s <= 1e9,
          p + "start_time_s", o.start_time_s, "must be finite and in [0, 1e9] s");
  Require(std::isfinite(o.initial_mass_kg) && o.initial_mass_kg >= 0.0 && o.initial_mass_kg <= 1e7,
          p + "initial_mass_kg", o.initial_mass_kg,
          "must be finite and in [0, 1e7] kg (0: the vehicle's full mass)");
  Require(std::isfinite(o.propellant_reserve_kg) && o.propellant_reserve_kg >= 0.0 &&
              o.propellant_reserve_kg <= 1e6,
          p + "propellant_reserve_kg", o.propellant_reserve_kg,
          "must be finite and in [0, 1e6] kg");
  {
    const int gridded = o.terminal == TerminalCondition::kBook
                            ? o.segments
                            : (o.flare ? o.segments - 2 : o.segments - 1);
    Require(o.grid_durations_s.empty() || static_cast<int>(o.grid_durations_s.size()) == gridded,
            p + "grid_durations_s", o.grid_durations_s.size(),
            "must be empty or hold one duration per gridded segment (" + std::to_string(gridded) +
                " here)");
    for (std::size_t i = 0; i < o.grid_durations_s.size(); ++i) {
      Require(std::isfinite(o.grid_durations_s[i]) && o.grid_durations_s[i] > 0.0,
              p + "grid_durations_s[" + std::to_string(i) + "]", o.grid_durations_s[i],
              "must be finite and > 0");
    }
  }
  Require(std::isfinite(o.horizon_s) && o.horizon_s > 0.0, p + "horizon_s", o.horizon_s,
          "must be finite and > 0");
  Require(std::isfinite(o.horizon_scale_min) && o.horizon_scale_min > 0.0, p + "horizon_scale_min",
          o.horizon_scale_min, "must be finite and > 0");
  Require(std::isfinite(o.horizon_scale_max) && o.horizon_scale_max >= o.horizon_scale_min,
          p + "horizon_scale_max", o.horizon_scale_max, "must be finite and >= horizon_scale_min");
  Require(std::isfinite(o.touchdown_speed_weight) && o.touchdown_speed_weight >= 0.0,
          p + "touchdown_speed_weight", o.touchdown_speed_weight, "must be finite and >= 0");
  Validate(o.touchdown, "optimal_control");
  Require(std::isfinite(o.clearance_m) && o.clearance_m >= 0.0, p + "clearance_m", o.clearance_m,
          "must be finite and >= 0");
  Require(std::isfinite(o.flare_altitude_min_m) && o.flare_altitude_min_m > 0.0,
          p + "flare_altitude_min_m", o.flare_altitude_min_m, "must be finite and > 0");
  Require(std::isfinite(o.flare_altitude_max_m) && o.flare_altitude_max_m >= o.flare_altitude_min_m,
          p + "flare_altitude_max_m", o.flare_altitude_max_m, "must be >= flare_altitude_min_m");
  Require(o.flare_altitude_guess_m >= o.flare_altitude_min_m &&
              o.flare_altitude_guess_m <= o.flare_altitude_max_m,
          p + "flare_altitude_guess_m", o.flare_altitude_guess_m,
          "must lie within [flare_altitude_min_m, flare_altitude_max_m]");
  finite(o.guess_alpha_deg, "guess_alpha_deg");
  finite(o.guess_thrust_n, "guess_thrust_n");
  finite(o.guess_approach_alpha_deg, "guess_approach_alpha_deg");
  finite(o.guess_flare_alpha_deg, "guess_flare_alpha_deg");
  Require(std::isfinite(o.tolerance) && o.tolerance > 0.0, p + "tolerance", o.tolerance,
          "must be > 0");
  Require(std::isfinite(o.slsqp_ftol_rel) && o.slsqp_ftol_rel > 0.0, p + "slsqp_ftol_rel",
          o.slsqp_ftol_rel, "must be > 0");
  Require(std::isfinite(o.constraint_margin) && o.constraint_margin >= 0.0, p + "constraint_margin",
          o.constraint_margin, "must be finite and >= 0");
  Require(std::isfinite(o.constraint_tolerance) && o.constraint_tolerance > 0.0,
          p + "constraint_tolerance", o.constraint_tolerance, "must be > 0");
  Require(o.max_iterations > 0, p + "max_iterations", o.max_iterations, "must be > 0");
  Require(std::isfinite(o.lbfgs_initial_hessian) && o.lbfgs_initial_hessian > 0.0,
          p + "lbfgs_initial_hessian", o.lbfgs_initial_hessian, "must be finite and > 0");
  Require(std::isfinite(o.max_approach_s) && o.max_approach_s > 0.0, p + "max_approach_s",
          o.max_approach_s, "must be finite and > 0");
  Require(std::isfinite(o.max_flare_s) && o.max_flare_s > 0.0, p + "max_flare_s", o.max_flare_s,
          "must be finite and > 0");
  Require(std::isfinite(o.finite_difference_step) && o.finite_difference_step > 0.0 &&
              o.finite_difference_step < 0.1,
          p + "finite_difference_step", o.finite_difference_step, "must be in (0, 0.1)");
  Require(o.threads >= 1 && o.threads <= 64, p + "threads", o.threads, "must be in [1, 64]");
  Require(std::isfinite(o.max_wall_s) && o.max_wall_s >= 0.0, p + "max_wall_s", o.max_wall_s,
          "must be finite and >= 0 (0: no limit)");
}

std::vector<double> GridWeights(TimeGrid grid, int count, double factor) {
  std::vector<double> w(count);
  for (int k = 0; k < count; ++k) {
    const double frac = count > 1 ? static_cast<double>(k) / (count - 1) : 0.0;
    switch (grid) {
      case TimeGrid::kUniform:
        w[k] = 1.0;
        break;
      case TimeGrid::kLinear:
        w[k] = count > 1 ? 1.0 - frac * (1.0 - 1.0 / (1.0 + factor)) : 1.0;
        break;
      case TimeGrid::kExponential:
        w[k] = std::exp(-factor * frac);
        break;
    }
  }
  double sum = 0.0;
  for (double v : w) sum += v;
  for (double& v : w) v /= sum;
  return w;
}

ControlSchedule ScheduleOf(const std::vector<SolutionSegment>& segments) {
  ControlSchedule s;
  for (const auto& seg : segments) {
    if (!s.start_s.empty() && !(seg.start_s > s.start_s.back())) {
      s.controls.back() = seg.controls;  // the previous segment had zero length
      continue;
    }
    s.start_s.push_back(seg.start_s);
    s.controls.push_back(seg.controls);
  }
  return s;
}

}  // namespace titanrl
