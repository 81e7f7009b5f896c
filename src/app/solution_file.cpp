#include "app/solution_file.h"

#include <cmath>
#include <limits>

#include "app/config.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"

namespace titanrl {

nlohmann::json SegmentsJson(const std::vector<SolutionSegment>& segments) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& s : segments) {
    a.push_back({{"start_s", s.start_s},
                 {"duration_s", s.duration_s},
                 {"alpha_rad", s.controls.alpha_rad},
                 {"alpha_deg", s.controls.alpha_rad * kRadToDeg},
                 {"thrust_n", s.controls.thrust_n},
                 {"ends", ToString(s.ends)}});
  }
  return a;
}

nlohmann::json SolutionJson(const OptimalLandingProblem& problem, const OptimalControlResult& r,
                            const Config& config, const RunResult& replay) {
  const OptimalControlOptions& o = problem.options();
  const State x0 = problem.initial_state();
  const double radius_km = config.planet.radius_km;
  nlohmann::json j;
  j["status"] = ToString(r.status);
  j["success"] = r.success;
  j["message"] = r.message;
  j["solver"] = ToString(o.solver);
  j["gradients"] = ToString(o.gradients);
  j["transcription"] = ToString(o.transcription);
  j["terminal"] = ToString(o.terminal);
  j["cost_name"] = ToString(o.cost);
  j["cost"] = r.cost;
  j["initial_cost"] = r.initial_cost;
  j["objective"] = r.objective;
  j["max_violation"] = r.max_violation;
  j["best_evaluated_point"] = r.best_evaluated_point;
  j["iterations"] = r.iterations;
  j["cost_evaluations"] = r.cost_evaluations;
  j["constraint_evaluations"] = r.constraint_evaluations;
  j["gradient_evaluations"] = r.gradient_evaluations;
  j["trajectory_simulations"] = r.simulations;
  j["sensitivity_fallbacks"] = r.sensitivity_fallbacks;
  j["wall_time_s"] = r.wall_time_s;
  j["initial_altitude_km"] = o.initial_altitude_km;
  j["initial_state"] = {{"r_km", x0[0] + radius_km}, {"ur_kms", x0[1]}, {"ut_kms", x0[2]}};
  j["start_time_s"] = o.start_time_s;
  j["horizon_scale"] = r.horizon_scale;
  j["flare_altitude_m"] = r.flare_altitude_m;
  j["touchdown"] = {{"reached", r.touchdown},
                    {"time_s", r.touchdown_time_s},
                    {"vertical_speed_ms", r.vertical_speed_ms},
                    {"horizontal_speed_ms", r.horizontal_speed_ms}};
  j["propellant"] = {{"model", r.depletes_mass ? "depleting" : "constant_mass"},
                     {"initial_mass_kg", problem.initial_mass_kg()},
                     {"dry_mass_kg", problem.dry_mass_kg()},
                     {"used_kg", r.propellant_used_kg},
                     {"left_kg", r.propellant_left_kg}};
  j["replay"] = FlightSummary(replay, o.start_time_s, x0[0]);
  j["segments"] = SegmentsJson(r.segments);
  j["initial_segments"] = SegmentsJson(r.initial_segments);
  nlohmann::json constraints = nlohmann::json::array();
  for (std::size_t i = 0; i < r.constraint_names.size() && i < r.constraint_values.size(); ++i) {
    auto bound = [](double v) {
      return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
    };
    constraints.push_back({{"name", r.constraint_names[i]},
                           {"value", r.constraint_values[i]},
                           {"lower", bound(problem.constraint_lower()[i])},
                           {"upper", bound(problem.constraint_upper()[i])}});
  }
  j["constraints"] = constraints;
  j["solver_point"] = SolverPointJson(r.final_point);
  nlohmann::json log = nlohmann::json::array();
  for (const auto& it : r.iterations_log) {
    log.push_back({{"iteration", it.iteration},
                   {"objective", it.objective},
                   {"violation", it.violation},
                   {"step", it.step}});
  }
  j["iteration_log"] = log;
  j["config_source"] = config.source;
  j["config_toml"] = ToToml(config);
  return j;
}

nlohmann::json ReadJsonFile(const std::string& path, const std::string& flag) {
  const std::string text = ReadTextFile(path, flag);
  try {
    return nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw InputError(FieldMessage(flag, path, std::string("is not valid JSON (") + e.what() + ")"));
  }
}

double SolutionNumber(const nlohmann::json& solution, const std::string& key, double fallback,
                      const std::string& flag) {
  if (!solution.contains(key)) return fallback;
  const nlohmann::json& v = solution[key];
  Require(v.is_number() && std::isfinite(v.get<double>()), flag + " " + key,
          v.dump().substr(0, 80), "must be a finite number");
  return v.get<double>();
}

bool SolutionBool(const nlohmann::json& solution, const std::string& key, bool fallback,
                  const std::string& flag) {
  if (!solution.contains(key)) return fallback;
  const nlohmann::json& v = solution[key];
  Require(v.is_boolean(), flag + " " + key, v.dump().substr(0, 80), "must be true or false");
  return v.get<bool>();
}

std::string SolutionText(const nlohmann::json& solution, const std::string& key,
                         const std::string& fallback, const std::string& flag) {
  if (!solution.contains(key)) return fallback;
  const nlohmann::json& v = solution[key];
  Require(v.is_string(), flag + " " + key, v.dump().substr(0, 80), "must be a string");
  return v.get<std::string>();
}

nlohmann::json ReadSolutionJson(const std::string& path, const std::string& flag) {
  nlohmann::json j = ReadJsonFile(path, flag);
  Require(
      j.is_object() && j.contains("segments") && j["segments"].is_array() &&
          !j["segments"].empty() && j.contains("config_toml") && j.contains("initial_altitude_km"),
      flag, path,
      "is not a titanrl optimize solution.json (needs segments, config_toml, initial_altitude_km)");
  const nlohmann::json& h0 = j["initial_altitude_km"];
  Require(h0.is_number() && std::isfinite(h0.get<double>()) && h0.get<double>() > 0.0 &&
              h0.get<double>() <= 1e5,
          flag + " " + path + " initial_altitude_km", h0.dump(),
          "must be a number > 0 (at most 1e5 km)");
  Require(j["segments"].size() <= 100000, flag + " " + path + " segments", j["segments"].size(),
          "must hold at most 100000 segments");
  Require(j["config_toml"].is_string(), flag + " " + path + " config_toml",
          "(" + std::string(j["config_toml"].type_name()) + ")", "must be a string");
  return j;
}

namespace {
// A JSON value as a message shows it: short.
std::string Brief(const nlohmann::json& value) {
  const std::string text = value.dump();
  return text.size() > 80 ? text.substr(0, 80) + "..." : text;
}
}  // namespace

std::vector<SolutionSegment> SolutionSegments(const nlohmann::json& j, const std::string& flag) {
  std::vector<SolutionSegment> segments;
  double previous_start_s = -std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < j["segments"].size(); ++k) {
    const nlohmann::json& s = j["segments"][k];
    const std::string where = flag + " segments[" + std::to_string(k) + "]";
    Require(s.is_object(), where, Brief(s), "must be an object");
    // the same rules as a controls CSV: finite numbers, starts in order, controls within
    // ValidateControls' bounds
    auto number = [&](const char* key, bool required) {
      if (!s.contains(key)) {
        Require(!required, where + "." + key, "(missing)", "must be a number");
        return 0.0;
      }
      Require(s[key].is_number() && std::isfinite(s[key].get<double>()), where + "." + key,
              Brief(s[key]), "must be a finite number");
      return s[key].get<double>();
    };
    SolutionSegment seg;
    seg.start_s = number("start_s", true);
    seg.duration_s = number("duration_s", false);
    seg.controls = {number("alpha_rad", true), number("thrust_n", true)};
    Require(seg.start_s >= previous_start_s, where + ".start_s", seg.start_s,
            "must not be before the previous segment's start");
    Require(seg.duration_s >= 0.0, where + ".duration_s", seg.duration_s, "must be >= 0");
    ValidateControls(seg.controls, where + ".");
    if (s.contains("ends")) {
      Require(s["ends"].is_string(), where + ".ends", Brief(s["ends"]), "must be a string");
      seg.ends = ParseSegmentEnding(s["ends"].get<std::string>(), where + ".ends");
    }
    previous_start_s = seg.start_s;
    segments.push_back(seg);
  }
  return segments;
}

nlohmann::json SolverPointJson(const SolverPoint& point) {
  nlohmann::json j = {{"decision_vector", point.x},
                      {"cost_reference", point.cost_reference},
                      {"peak_reference", point.peak_reference}};
  if (point.has_multipliers()) {
    j["multipliers"] = {{"constraints", point.constraint_multipliers},
                        {"lower_bounds", point.lower_bound_multipliers},
                        {"upper_bounds", point.upper_bound_multipliers}};
  }
  return j;
}

SolverPoint SolverPointFromJson(const nlohmann::json& j, const std::string& flag) {
  auto numbers = [&](const nlohmann::json& parent, const std::string& key,
                     const std::string& field) {
    Require(parent.contains(key) && parent[key].is_array(), flag + " " + field,
            parent.contains(key) ? parent[key].dump() : "(missing)", "must be an array of numbers");
    std::vector<double> v;
    for (const auto& e : parent[key]) {
      Require(e.is_number() && std::isfinite(e.get<double>()), flag + " " + field, e.dump(),
              "must be a finite number");
      v.push_back(e.get<double>());
    }
    return v;
  };
  auto positive = [&](const std::string& key) {
    const std::string field = "solver_point." + key;
    Require(j.contains(key) && j[key].is_number() && j[key].get<double>() > 0.0, flag + " " + field,
            j.contains(key) ? j[key].dump() : "(missing)", "must be a number > 0");
    return j[key].get<double>();
  };
  Require(j.is_object(), flag + " solver_point", j.dump(), "must be an object");
  SolverPoint point;
  point.x = numbers(j, "decision_vector", "solver_point.decision_vector");
  point.cost_reference = positive("cost_reference");
  point.peak_reference = positive("peak_reference");
  if (j.contains("multipliers")) {
    const nlohmann::json& m = j["multipliers"];
    Require(m.is_object(), flag + " solver_point.multipliers", m.dump(), "must be an object");
    point.constraint_multipliers =
        numbers(m, "constraints", "solver_point.multipliers.constraints");
    point.lower_bound_multipliers =
        numbers(m, "lower_bounds", "solver_point.multipliers.lower_bounds");
    point.upper_bound_multipliers =
        numbers(m, "upper_bounds", "solver_point.multipliers.upper_bounds");
  }
  return point;
}

LandingPlan LandingPlanFromSolution(const nlohmann::json& solution, const std::string& path,
                                    const std::string& flag) {
  LandingPlan plan;
  const Config plan_config =
      ParseConfig(solution["config_toml"].get<std::string>(), path + " config_toml");
  plan.options = plan_config.optimal_control;
  plan.integrator = plan_config.integrator;
  plan.options.warm_start.clear();
  Require(plan.options.terminal == TerminalCondition::kTouchdown &&
              plan.options.solver == NlpSolver::kIpopt,
          flag + " " + path + " optimal_control.terminal", ToString(plan.options.terminal),
          "must be touchdown, solved with ipopt (the problem re-solved from later states)");
  plan.result.segments = SolutionSegments(solution, flag);
  Require(static_cast<int>(plan.result.segments.size()) == plan.options.segments,
          flag + " " + path + " segments", plan.result.segments.size(),
          "must number optimal_control.segments (" + std::to_string(plan.options.segments) +
              ") of its config");
  const std::string where = flag + " " + path;
  plan.result.success = SolutionBool(solution, "success", false, where);
  plan.result.touchdown = true;
  plan.result.horizon_scale = SolutionNumber(solution, "horizon_scale", 1.0, where);
  Require(plan.result.horizon_scale > 0.0, where + " horizon_scale", plan.result.horizon_scale,
          "must be > 0");
  plan.result.flare_altitude_m = SolutionNumber(solution, "flare_altitude_m", 0.0, where);
  plan.result.cost = SolutionNumber(solution, "cost", 0.0, where);
  if (solution.contains("solver_point")) {
    plan.result.final_point = SolverPointFromJson(solution["solver_point"], flag + " " + path);
  }
  return plan;
}

ControlSchedule ReadSolutionSchedule(const std::string& path, const std::string& flag) {
  return SolutionSchedule(ReadSolutionJson(path, flag), path, flag);
}

ControlSchedule SolutionSchedule(const nlohmann::json& solution, const std::string& path,
                                 const std::string& flag) {
  ControlSchedule schedule = ScheduleOf(SolutionSegments(solution, flag));
  schedule.Validate(flag + " " + path);
  return schedule;
}

Baseline LoadBaseline(const std::string& path, bool with_plan, const std::string& flag) {
  const nlohmann::json solution = ReadSolutionJson(path, flag);
  Baseline baseline;
  baseline.path = path;
  baseline.schedule = SolutionSchedule(solution, path, flag);
  baseline.initial_altitude_km = solution["initial_altitude_km"].get<double>();
  Require(!solution.contains("touchdown") || solution["touchdown"].is_object(),
          flag + " " + path + " touchdown", Brief(solution.value("touchdown", nlohmann::json())),
          "must be an object");
  baseline.summary = {{"path", path},
                      {"cost_name", SolutionText(solution, "cost_name", "", flag + " " + path)},
                      {"cost", SolutionNumber(solution, "cost", 0.0, flag + " " + path)},
                      {"success", SolutionBool(solution, "success", false, flag + " " + path)},
                      {"touchdown", solution.value("touchdown", nlohmann::json())},
                      {"segments", solution["segments"].size()}};
  if (with_plan) baseline.plan = LandingPlanFromSolution(solution, path, flag);
  return baseline;
}

}  // namespace titanrl
