#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>

#include "eval/flight_outputs.h"
#include "eval/report_parts.h"
#include "rl/training_curve.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {
namespace report {

namespace {

PlotSeries Series(const std::string& title, const std::vector<TrajectorySample>& samples,
                  double (*x)(const TrajectorySample&), double (*y)(const TrajectorySample&),
                  bool skip_ground = false) {
  PlotSeries s;
  s.title = title;
  for (const auto& p : samples) {
    if (skip_ground && p.x[0] <= 1e-7) continue;
    s.x.push_back(x(p));
    s.y.push_back(y(p));
  }
  return s;
}

const FlightRecord* Nominal(const EvaluationResult& r, const std::string& contender) {
  for (const auto& f : r.flights) {
    if (ToString(f.contender) == contender && f.flight_case.scenario == Scenario::kNominal)
      return &f;
  }
  return nullptr;
}

void WriteNominalPlot(const std::string& path, const EvaluationResult& r) {
  Figure fig;
  fig.title = "Nominal landing of every contender (Figures 15.8 and 15.13)";
  fig.columns = 2;
  fig.width_px = 1400;
  fig.height_px = 1000;
  auto t = [](const TrajectorySample& s) { return s.t_s; };
  auto h = [](const TrajectorySample& s) { return s.x[0]; };
  auto v = [](const TrajectorySample& s) { return s.point.speed_ms; };
  auto alpha = [](const TrajectorySample& s) { return s.u.alpha_rad * kRadToDeg; };
  auto thrust = [](const TrajectorySample& s) { return s.u.thrust_n; };
  auto heat = [](const TrajectorySample& s) { return s.point.heating_rate; };
  PlotPanel altitude{"Altitude", "time (s)", "altitude (km)", "", false, false, false, {}};
  PlotPanel speed{
      "Speed vs altitude", "altitude (km, log)", "speed (m/s, log)", "", true, true, false, {}};
  PlotPanel controls{"Controls", "time (s)", "alpha (deg)", "thrust (N)", false, false, false, {}};
  PlotPanel heating{
      "Heating rate", "time (s)", "sqrt(rho) v^3 (sqrt(kg/m^3) (m/s)^3, log)", "", false, true,
      false,          {}};
  for (const std::string& name : ContenderNames()) {
    const FlightRecord* rec = Nominal(r, name);
    if (rec == nullptr) continue;
    const auto& s = rec->trajectory;
    altitude.series.push_back(Series(name, s, t, h));
    speed.series.push_back(Series(name, s, h, v, true));
    controls.series.push_back(Series(name + " alpha", s, t, alpha));
    PlotSeries th = Series(name + " thrust", s, t, thrust);
    th.right_axis = true;
    controls.series.push_back(th);
    PlotSeries hs = Series(name, s, t, heat);
    for (double& y : hs.y) y = std::max(y, 1e-3);  // log axis
    heating.series.push_back(hs);
  }
  fig.panels = {altitude, speed, controls, heating};
  WriteFigure(path, fig);
}

void WriteScatterPlot(const std::string& path, const EvaluationResult& r, double vz_max,
                      double vx_max) {
  PlotPanel panel{"Touchdown speeds (every touchdown; the box is the success region)",
                  "horizontal speed (m/s)",
                  "vertical speed, down (m/s)",
                  "",
                  false,
                  false,
                  false,
                  {}};
  panel.key = "outside right top vertical box";
  // each contender keeps its colour whichever of them touched down; the nominal flights ringed
  for (const std::string& contender : ContenderNames()) {
    const std::string colour = ContenderColour(contender);
    PlotSeries dispersed{contender + ", dispersed",
                         {},
                         {},
                         false,
                         std::string("points pt 7 ps 0.8 lc rgb '") + colour + "'"};
    PlotSeries nominal{contender + ", nominal",
                       {},
                       {},
                       false,
                       std::string("points pt 6 ps 3 lw 2 lc rgb '") + colour + "'"};
    for (const auto& f : r.flights) {
      if (ToString(f.contender) != contender || f.outcome != FlightOutcome::kTouchdown) continue;
      PlotSeries& s = f.flight_case.scenario == Scenario::kNominal ? nominal : dispersed;
      s.x.push_back(f.touchdown_horizontal_ms);
      s.y.push_back(f.touchdown_vertical_ms);
    }
    for (PlotSeries* s : {&dispersed, &nominal}) {
      if (!s->x.empty()) panel.series.push_back(*s);
    }
  }
  panel.series.push_back({"success limits",
                          {0.0, vx_max, vx_max},
                          {vz_max, vz_max, 0.0},
                          false,
                          "lines dt 2 lw 2 lc rgb '#333333'"});
  panel.y_min = 0.0;
  Figure fig;
  fig.title = "Monte-Carlo touchdowns";
  fig.columns = 1;
  fig.width_px = 1100;
  fig.height_px = 750;
  fig.panels = {panel};
  WriteFigure(path, fig);
}

}  // namespace

std::vector<ReportFigure> WriteReportFigures(const std::string& stage, const ReportContext& c,
                                             const EvaluationResult& r, nlohmann::json* summary) {
  const nlohmann::json& agg = (*summary)["aggregates"];
  std::vector<ReportFigure> plots;
  if (c.plot_format != "none") {
    if (agg.contains("nominal")) {
      WriteNominalPlot(stage + "/plots/nominal.png", r);
      plots.push_back(
          {"plots/nominal.png",
           "Nominal flight. Altitude against time; speed against altitude (both log scales, so "
           "the last metres show); the controls (alpha on the left axis, thrust on the right); "
           "the heating-rate indicator. One line per contender that flew (policy, re-planning "
           "guidance, open-loop plan, oracle)."});
    }
    if (agg.contains("dispersed")) {
      WriteScatterPlot(stage + "/plots/touchdown_scatter.png", r, c.touchdown.max_vertical_speed_ms,
                       c.touchdown.max_horizontal_speed_ms);
      plots.push_back(
          {"plots/touchdown_scatter.png",
           "Touchdown speeds of every flight that reached the ground, vertical (down) against "
           "horizontal; each contender in its colour, its nominal flight ringed. A point inside "
           "the "
           "dashed box is a successful landing."});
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
    out << ",episode_return,control_steps,replans,failed_replans,replan_wall_max_s,density_"
           "estimate,solver_status\n"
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
          << (guided ? std::to_string(f.failed_replans) : "") << "," << (guided ? slowest : NAN)
          << "," << (guided ? f.density_estimate : NAN) << "," << f.solver_status << "\n";
    }
  });
}

}  // namespace report
}  // namespace titanrl
