#include "app/outputs.h"

#include <algorithm>

#include <limits>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <tuple>

#include "app/config.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

void WriteTrajectoryCsv(const std::string& path, const std::vector<TrajectorySample>& samples) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << kTrajectoryCsvHeader << "\n" << std::setprecision(12);
    for (const TrajectorySample& s : samples) {
      const FlightPoint& p = s.point;
      out << s.t_s << "," << s.x[0] << "," << s.x[1] << "," << s.x[2] << "," << p.speed_ms << ","
          << p.mach << "," << p.dynamic_pressure_pa << "," << p.heating_rate << ","
          << p.stagnation_temperature_k << "," << s.u.alpha_rad << "," << s.u.thrust_n << "\n";
    }
  });
}

nlohmann::json FlightSummary(const RunResult& r, double t0_s, double initial_altitude_km) {
  const double flight_s = r.t_s - t0_s;
  auto mean = [&](double integral) { return flight_s > 0.0 ? integral / flight_s : 0.0; };
  nlohmann::json j;
  j["status"] = ToString(r.status);
  j["message"] = r.message;
  j["initial_altitude_km"] = initial_altitude_km;
  j["touchdown"] = r.status == SimStatus::kTouchdown;
  j["grazing_contact"] = r.grazing_contact;
  j["touchdown_time_s"] = r.status == SimStatus::kTouchdown ? nlohmann::json(r.t_s) : nullptr;
  j["final_time_s"] = r.t_s;
  j["flight_time_s"] = flight_s;
  j["final_altitude_km"] = r.x[0];
  j["vertical_speed_ms"] = r.vertical_speed_ms();
  j["horizontal_speed_ms"] = r.horizontal_speed_ms();
  j["speed_ms"] = r.speed_ms();
  j["heat_load"] = r.integrals.heat_load;
  j["mean_heating_rate"] = mean(r.integrals.heat_load);
  j["mean_dynamic_pressure_pa"] = mean(r.integrals.dynamic_pressure_pa_s);
  j["mean_stagnation_temperature_k"] = mean(r.integrals.stagnation_temperature_k_s);
  j["peak_heating_rate"] = r.peaks.heating_rate;
  j["peak_dynamic_pressure_pa"] = r.peaks.dynamic_pressure_pa;
  j["peak_stagnation_temperature_k"] = r.peaks.stagnation_temperature_k;
  j["rhs_evaluations"] = r.rhs_evaluations;
  j["integrator_steps"] = r.steps;
  j["control_intervals"] = r.control_changes;
  j["wall_time_s"] = r.wall_time_s;
  j["units"] = {{"heating_rate", "sqrt(kg/m^3) (m/s)^3, the indicator sqrt(rho) v^3"},
                {"heat_load", "heating_rate integrated over time (x s)"},
                {"speeds", "m/s; vertical positive down"}};
  return j;
}

std::string Fixed(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

void PrintSummary(const std::string& label, const nlohmann::json& s) {
  std::cout << label << ": " << s["status"].get<std::string>();
  if (s["touchdown"].get<bool>()) {
    std::cout << " at t = " << Fixed(s["touchdown_time_s"].get<double>(), 3) << " s";
  } else {
    std::cout << " at t = " << Fixed(s["final_time_s"].get<double>(), 3)
              << " s, altitude " << Fixed(s["final_altitude_km"].get<double>(), 6) << " km";
  }
  std::cout << ", vertical " << Fixed(s["vertical_speed_ms"].get<double>(), 3)
            << " m/s (down), horizontal " << Fixed(s["horizontal_speed_ms"].get<double>(), 3)
            << " m/s, speed " << Fixed(s["speed_ms"].get<double>(), 3) << " m/s\n";
  std::cout << "  heat load " << std::setprecision(6) << s["heat_load"].get<double>()
            << ", mean heating rate " << s["mean_heating_rate"].get<double>()
            << ", peak heating rate " << s["peak_heating_rate"].get<double>()
            << ", mean q " << s["mean_dynamic_pressure_pa"].get<double>() << " Pa"
            << ", peak q " << s["peak_dynamic_pressure_pa"].get<double>() << " Pa\n";
  std::cout << "  " << s["integrator_steps"].get<long>() << " steps, "
            << s["rhs_evaluations"].get<long>() << " rhs evaluations, wall "
            << Fixed(1e3 * s["wall_time_s"].get<double>(), 3) << " ms\n";
  if (!s["message"].get<std::string>().empty()) {
    std::cout << "  message: " << s["message"].get<std::string>() << "\n";
  }
}


nlohmann::json ReadSolutionJson(const std::string& path, const std::string& flag) {
  const std::string text = ReadTextFile(path, flag);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw InputError(FieldMessage(flag, path, std::string("is not valid JSON (") + e.what() + ")"));
  }
  Require(j.is_object() && j.contains("segments") && j["segments"].is_array() &&
              !j["segments"].empty() && j.contains("config_toml") && j.contains("initial_altitude_km"),
          flag, path, "is not a titanrl optimize solution.json (needs segments, config_toml, initial_altitude_km)");
  const nlohmann::json& h0 = j["initial_altitude_km"];
  Require(h0.is_number() && std::isfinite(h0.get<double>()) && h0.get<double>() > 0.0 && h0.get<double>() <= 1e5,
          flag + " " + path + " initial_altitude_km", h0.dump(), "must be a number > 0 (at most 1e5 km)");
  Require(j["segments"].size() <= 100000, flag + " " + path + " segments", j["segments"].size(),
          "must hold at most 100000 segments");
  Require(j["config_toml"].is_string(), flag + " " + path + " config_toml", "(" + std::string(j["config_toml"].type_name()) + ")",
          "must be a string");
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
    // the same rules as a controls CSV: finite numbers, starts in order, alpha within +-90 deg,
    // thrust >= 0
    auto number = [&](const char* key, bool required) {
      if (!s.contains(key)) {
        Require(!required, where + "." + key, "(missing)", "must be a number");
        return 0.0;
      }
      Require(s[key].is_number() && std::isfinite(s[key].get<double>()), where + "." + key, Brief(s[key]),
              "must be a finite number");
      return s[key].get<double>();
    };
    SolutionSegment seg;
    seg.start_s = number("start_s", true);
    seg.duration_s = number("duration_s", false);
    seg.controls = {number("alpha_rad", true), number("thrust_n", true)};
    Require(seg.start_s >= previous_start_s, where + ".start_s", seg.start_s,
            "must not be before the previous segment's start");
    Require(seg.duration_s >= 0.0, where + ".duration_s", seg.duration_s, "must be >= 0");
    Require(std::fabs(seg.controls.alpha_rad) <= 0.5 * M_PI, where + ".alpha_rad", seg.controls.alpha_rad,
            "must be within +-pi/2 rad");
    Require(seg.controls.thrust_n >= 0.0, where + ".thrust_n", seg.controls.thrust_n, "must be >= 0");
    seg.ends = "time";
    if (s.contains("ends")) {
      Require(s["ends"].is_string(), where + ".ends", Brief(s["ends"]), "must be a string");
      seg.ends = s["ends"].get<std::string>();
      Require(seg.ends == "time" || seg.ends == "flare_altitude" || seg.ends == "ground", where + ".ends",
              Brief(s["ends"]), "must be \"time\", \"flare_altitude\" or \"ground\"");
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
  auto numbers = [&](const nlohmann::json& parent, const std::string& key, const std::string& field) {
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
    point.constraint_multipliers = numbers(m, "constraints", "solver_point.multipliers.constraints");
    point.lower_bound_multipliers = numbers(m, "lower_bounds", "solver_point.multipliers.lower_bounds");
    point.upper_bound_multipliers = numbers(m, "upper_bounds", "solver_point.multipliers.upper_bounds");
  }
  return point;
}

LandingPlan LandingPlanFromSolution(const nlohmann::json& solution, const std::string& path, const std::string& flag) {
  LandingPlan plan;
  const Config plan_config = ParseConfig(solution["config_toml"].get<std::string>(), path + " config_toml");
  plan.options = plan_config.optimal_control;
  plan.integrator = plan_config.integrator;
  plan.options.warm_start.clear();
  Require(plan.options.terminal == TerminalCondition::kTouchdown && plan.options.solver == NlpSolver::kIpopt,
          flag + " " + path + " optimal_control.terminal", ToString(plan.options.terminal),
          "must be touchdown, solved with ipopt (the problem re-solved from later states)");
  plan.result.segments = SolutionSegments(solution, flag);
  Require(static_cast<int>(plan.result.segments.size()) == plan.options.segments, flag + " " + path + " segments",
          plan.result.segments.size(),
          "must number optimal_control.segments (" + std::to_string(plan.options.segments) + ") of its config");
  plan.result.success = solution.value("success", false);
  plan.result.touchdown = true;
  plan.result.horizon_scale = solution.value("horizon_scale", 1.0);
  plan.result.flare_altitude_m = solution.value("flare_altitude_m", 0.0);
  plan.result.cost = solution.value("cost", 0.0);
  if (solution.contains("solver_point")) {
    plan.result.final_point = SolverPointFromJson(solution["solver_point"], flag + " " + path);
  }
  return plan;
}

ControlSchedule ReadSolutionSchedule(const std::string& path, const std::string& flag) {
  return SolutionSchedule(ReadSolutionJson(path, flag), path, flag);
}

ControlSchedule SolutionSchedule(const nlohmann::json& solution, const std::string& path, const std::string& flag) {
  ControlSchedule schedule = ScheduleOf(SolutionSegments(solution, flag));
  schedule.Validate(flag + " " + path);
  return schedule;
}

void WriteJson(const std::string& path, const nlohmann::json& json) {
  WriteTextAtomic(path, json.dump(2) + "\n");
}

std::string OutcomeTitle(const nlohmann::json& summary) {
  auto number = [&](const char* key) {
    return summary.contains(key) && summary[key].is_number() ? summary[key].get<double>() : std::nan("");
  };
  const std::string status =
      summary.contains("status") && summary["status"].is_string() ? summary["status"].get<std::string>() : "unknown";
  if (status == "touchdown") {
    return "touchdown after " + Fixed(number("touchdown_time_s"), 0) + " s at " + Fixed(number("vertical_speed_ms"), 2) +
           " m/s down, " + Fixed(number("horizontal_speed_ms"), 2) + " m/s along";
  }
  std::string text = status;
  std::replace(text.begin(), text.end(), '_', ' ');
  return text + " at t = " + Fixed(number("final_time_s"), 0) + " s, " + Fixed(number("final_altitude_km"), 3) +
         " km up";
}

void WriteTrajectoryPlot(const std::string& path, const std::vector<TrajectorySample>& samples,
                         const std::string& title) {
  std::vector<double> t, h, speed, vdown, valong, alpha, thrust, heat, q;
  // speeds on a log axis (the last metres per second show), floored at 1 mm/s
  auto positive = [](double v) { return std::max(std::fabs(v), 1e-3); };
  for (const TrajectorySample& s : samples) {
    t.push_back(s.t_s);
    h.push_back(s.x[0]);
    speed.push_back(positive(1000.0 * std::hypot(s.x[1], s.x[2])));
    vdown.push_back(positive(-1000.0 * s.x[1]));
    valong.push_back(positive(1000.0 * s.x[2]));
    alpha.push_back(s.u.alpha_rad * kDegPerRad);
    thrust.push_back(s.u.thrust_n);
    heat.push_back(s.point.heating_rate);
    q.push_back(s.point.dynamic_pressure_pa);
  }
  auto constant = [](const std::vector<double>& v) {
    return v.empty() || std::all_of(v.begin(), v.end(), [&](double x) { return x == v.front(); });
  };
  Figure fig;
  fig.title = title;
  fig.columns = 2;
  PlotPanel altitude{"Altitude", "time (s)", "altitude (km)", "", false, false, false, {{"altitude", t, h}}};
  altitude.y_min = 0.0;
  altitude.key = "off";
  PlotPanel speeds{"Speeds (log scale)", "time (s)", "speed (m/s)", "", false, true, false,
                   {{"total", t, speed, false, "lines lw 2"},
                    {"vertical (down)", t, vdown},
                    {"horizontal", t, valong}}};
  speeds.key = "bottom left box opaque";
  PlotPanel heating{"Heating and dynamic pressure", "time (s)", "heating rate, sqrt(kg/m^3) (m/s)^3",
                    "dynamic pressure (Pa)", false, false, false,
                    {{"heating rate", t, heat}, {"dynamic pressure", t, q, true, "lines dt 2"}}};
  heating.key = "top left box opaque";
  if (constant(alpha) && constant(thrust)) {
    // constant controls: said in the title instead of a panel of flat lines
    if (!alpha.empty()) {
      fig.title += " (alpha " + Fixed(alpha.front(), 1) + " deg, thrust " + Fixed(thrust.front(), 0) +
                   " N throughout)";
    }
    fig.columns = 3;
    fig.width_px = 1500;
    fig.height_px = 500;
    fig.panels = {altitude, speeds, heating};
  } else {
    PlotPanel controls{"Controls", "time (s)", "alpha (deg)", "thrust (N)", false, false, false,
                       {{"alpha", t, alpha, false, "steps lw 2"}, {"thrust", t, thrust, true, "steps lw 1 dt 2"}}};
    std::tie(controls.y_min, controls.y_max) = PaddedRange(alpha);
    std::tie(controls.y2_min, controls.y2_max) = PaddedRange(thrust);
    fig.panels = {altitude, speeds, controls, heating};
  }
  WriteFigure(path, fig);
}

}  // namespace titanrl
