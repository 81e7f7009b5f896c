#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>

#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "eval/report_parts.h"
#include "rl/training_curve.h"
#include "util/files.h"

namespace titanrl {
namespace report {

std::vector<ReportFigure> WriteReportFigures(const std::string& stage, const ReportContext& c,
                                             const EvaluationResult& r, nlohmann::json* summary) {
  const nlohmann::json& agg = (*summary)["aggregates"];
  std::vector<ReportFigure> plots;
  if (c.plot_format != "none") {
    if (agg.contains("nominal")) {
      WriteNominalPlot(stage + "/plots/nominal.png", r, c.touchdown);
      plots.push_back(
          {"plots/nominal.png",
           "Nominal flight, one colour per contender that flew (policy, re-planning guidance, "
           "open-loop plan, oracle). Altitude against time; speed against altitude (both log "
           "scales, so the last metres show); the controls (alpha solid on the left axis, "
           "thrust dashed on the right); the heating-rate indicator. Below, the last two "
           "minutes of each flight that touched down against the time to touchdown, where "
           "success is decided: altitude, vertical and horizontal speed with the success limit "
           "dotted, and the controls."});
    }
    if (agg.contains("dispersed") &&
        WriteWorstFlightsPlot(stage + "/plots/worst_flights.png", r, c.touchdown)) {
      plots.push_back(
          {"plots/worst_flights.png",
           "The worst failed flights (the table \"Worst failed flights\") of the policy and the "
           "open-loop plan, flown again with their trajectories kept (the same flights: they "
           "are deterministic; with --trajectories every contender's), each over its "
           "contender's nominal flight: altitude against time, "
           "speed against altitude (log scales), and the last two minutes' vertical speed of "
           "those that touched down, with the success limit dotted."});
    }
    if (agg.contains("dispersed")) {
      WriteTouchdownScatterPlot(stage + "/plots/touchdown_scatter.png", r, c.touchdown);
      plots.push_back(
          {"plots/touchdown_scatter.png",
           "Touchdown speeds of every flight that reached the ground, vertical (down) against "
           "horizontal; each contender in its colour, its nominal flight ringed, its dispersed "
           "touchdowns' 3-sigma covariance ellipse dotted. A point inside the dashed box is a "
           "successful landing."});
      WriteSuccessConvergencePlot(stage + "/plots/success_convergence.png", r);
      plots.push_back(
          {"plots/success_convergence.png",
           "The soft-landing rate over the first N dispersed cases, per contender, with its 95 % "
           "Wilson interval dashed: where the line has settled inside a narrow band, more cases "
           "would not change the estimate much."});
    }
    if (c.target.enabled && WriteMissPlot(stage + "/plots/miss.png", r, c.target.tolerance_m)) {
      plots.push_back(
          {"plots/miss.png",
           "Precision landing: per Monte-Carlo scenario, the share of each contender's "
           "touchdowns within a distance of the site (a cumulative distribution, the distance "
           "on a log axis), the site's tolerance dashed: the further left and higher a line, "
           "the closer its landings."});
    }
    if (!c.robustness.is_null() && !c.robustness.empty()) {
      WriteRobustnessPlot(stage + "/plots/robustness.png", c.robustness);
      plots.push_back(
          {"plots/robustness.png",
           "Robustness curves: per stress family, the soft-landing rate against the level "
           "(1 = the family's stated levels; 0 = the stress models off and the ranges "
           "collapsed onto the nominal values, the atmosphere tables still drawn), a line per "
           "contender with its 95 % Wilson "
           "interval dashed; the oracle's line is the landable share."});
    }
    if (!c.training_metrics_csv.empty() &&
        WriteTrainingCurve(
            stage + "/plots/training_curve.png", c.training_metrics_csv,
            (std::filesystem::path(c.training_metrics_csv).parent_path() / "evaluations.csv")
                .string(),
            "Training of the policy: " + c.training_metrics_csv)) {
      plots.push_back(
          {"plots/training_curve.png",
           "Training of the policy (its run's metrics.csv and evaluations.csv): the return of "
           "each episode, its moving average, the critic's discounted estimate Q0 of the return "
           "from the start (right axis), each checkpoint's deterministic nominal flight, and the "
           "selection cases' soft landings per checkpoint; the ringed point is the checkpoint "
           "that best_policy.pt holds."});
      (*summary)["inputs"]["training_metrics"] = c.training_metrics_csv;
    }
  }

  return plots;
}

void WriteFlightsCsv(const std::string& path, const EvaluationResult& r) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << "contender,scenario,case,atmosphere_table,density_scale,mass_kg,cd0,initial_altitude_km,"
           "along_track_scale,outcome,success";
    for (const MetricInfo& m : FlightMetrics()) out << "," << m.name;
    out << ",episode_return,control_steps,replans,failed_replans,unconverged_replans,"
           "replan_wall_max_s,density_estimate,cd0_estimate,mass_estimate,solver_status,"
           "wind_scale,density_profile_sigma,density_profile_correlation_km,density_profile_seed,"
           "initial_vertical_speed_ms,alpha_time_constant_s,alpha_rate_limit_deg_s,"
           "thrust_time_constant_s,thrust_scale,sensor_latency_s,sensing_seed,miss_m,on_target\n"
        << std::setprecision(10);
    for (const auto& f : r.flights) {
      const EvaluationCase& c = f.flight_case;
      out << ToString(f.contender) << "," << ToString(c.scenario) << "," << c.index << ","
          << c.atmosphere_table << "," << c.density_scale << "," << c.mass_kg << "," << c.cd0 << ","
          << c.initial_altitude_km << "," << c.along_track_scale << "," << ToString(f.outcome)
          << "," << (f.success ? 1 : 0);
      for (const MetricInfo& m : FlightMetrics()) out << "," << MetricValue(f, m.name);
      out << "," << (f.contender == Contender::kPolicy ? f.episode_return : NAN) << ","
          << f.control_steps;
      const bool guided = f.contender == Contender::kReplanning;
      const double slowest = f.replan_wall_s.empty() ? NAN
                                                     : *std::max_element(f.replan_wall_s.begin(),
                                                                         f.replan_wall_s.end());
      out << "," << (guided ? std::to_string(f.replans) : "") << ","
          << (guided ? std::to_string(f.failed_replans) : "") << ","
          << (guided ? std::to_string(f.unconverged_replans) : "") << ","
          << (guided ? slowest : NAN) << "," << (guided ? f.density_estimate : NAN) << ","
          << (guided ? f.cd0_estimate : NAN) << "," << (guided ? f.mass_estimate : NAN) << ","
          << f.solver_status;
      const StressCase& st = c.stress;
      out << "," << st.wind_scale << "," << st.density_profile_sigma << ","
          << st.density_profile_correlation_km << "," << st.density_profile_seed << ","
          << st.initial_vertical_speed_ms << "," << st.actuators.alpha_time_constant_s << ","
          << st.actuators.alpha_rate_limit_rad_s * kRadToDeg << ","
          << st.actuators.thrust_time_constant_s << "," << st.actuators.thrust_scale << ","
          << st.sensing.latency_s << "," << st.sensing_seed << "," << f.miss_m << ","
          << (f.on_target ? 1 : 0) << "\n";
    }
  });
}

void WriteReplansCsv(const std::string& path, const EvaluationResult& r) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << "scenario,case,atmosphere_table,t_s,altitude_m,density_scale,cd0_scale,mass_scale,"
           "status,converged,touchdown,adopted,iterations,wall_time_s,"
           "violation,initial_violation,"
           "planned_cost\n"
        << std::setprecision(10);
    for (const auto& f : r.flights) {
      if (f.contender != Contender::kReplanning) continue;
      const EvaluationCase& c = f.flight_case;
      for (const ReplanRecord& p : f.replan_log) {
        out << ToString(c.scenario) << "," << c.index << "," << c.atmosphere_table << "," << p.t_s
            << "," << p.altitude_m << "," << p.density_scale << "," << p.cd0_scale << ","
            << p.mass_scale << "," << ToString(p.status) << "," << (p.converged ? 1 : 0) << ","
            << (p.touchdown ? 1 : 0) << "," << (p.adopted ? 1 : 0) << "," << p.iterations << ","
            << p.wall_time_s << "," << p.violation << "," << p.initial_violation << ","
            << p.planned_cost << "\n";
      }
    }
  });
}

}  // namespace report
}  // namespace titanrl
