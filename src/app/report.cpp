#include "app/report.h"

#include <sundials/sundials_config.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "app/config.h"
#include "git_version.h"
#include "app/outputs.h"
#include "rl/training_curve.h"
#include "util/error.h"
#include "util/files.h"
#include "util/html.h"
#include "util/plot.h"

namespace titanrl {

namespace {

std::string Num(double v, int significant = 4) {
  if (!std::isfinite(v)) return "n/a";
  std::ostringstream out;
  const double a = std::fabs(v);
  if (a != 0.0 && (a >= 1e6 || a < 1e-3)) {
    out << std::scientific << std::setprecision(significant - 1) << v;
  } else {
    out << std::setprecision(significant) << v;
  }
  return out.str();
}

std::string Percent(double v) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100.0 * v << " %";
  return out.str();
}

// a table in both formats
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::string Markdown() const {
    std::ostringstream out;
    out << "|";
    for (const auto& h : header) out << " " << h << " |";
    out << "\n|";
    for (std::size_t i = 0; i < header.size(); ++i) out << (i == 0 ? " --- |" : " ---: |");
    out << "\n";
    for (const auto& r : rows) {
      out << "|";
      for (const auto& c : r) out << " " << c << " |";
      out << "\n";
    }
    return out.str();
  }
  std::string HtmlTable() const {
    std::ostringstream out;
    out << "<table><thead><tr>";
    for (const auto& h : header) out << "<th>" << Html(h) << "</th>";
    out << "</tr></thead><tbody>";
    for (const auto& r : rows) {
      out << "<tr>";
      for (const auto& c : r) out << "<td>" << Html(c) << "</td>";
      out << "</tr>";
    }
    out << "</tbody></table>";
    return out.str();
  }
};

const char* kContenderTitle(const std::string& c) {
  return c == "policy" ? "learned policy (closed loop)" : "optimal-control baseline (open loop)";
}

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
    if (f.contender == contender && f.flight_case.scenario == "nominal") return &f;
  }
  return nullptr;
}

void WriteNominalPlot(const std::string& path, const EvaluationResult& r) {
  const FlightRecord* p = Nominal(r, "policy");
  const FlightRecord* b = Nominal(r, "baseline");
  Figure fig;
  fig.title = "Nominal landing: learned policy vs optimal-control baseline (Figures 15.8 and 15.13)";
  fig.columns = 2;
  fig.width_px = 1400;
  fig.height_px = 1000;
  auto t = [](const TrajectorySample& s) { return s.t_s; };
  auto h = [](const TrajectorySample& s) { return s.x[0]; };
  auto v = [](const TrajectorySample& s) { return s.point.speed_ms; };
  auto alpha = [](const TrajectorySample& s) { return s.u.alpha_rad * kDegPerRad; };
  auto thrust = [](const TrajectorySample& s) { return s.u.thrust_n; };
  auto heat = [](const TrajectorySample& s) { return s.point.heating_rate; };
  PlotPanel altitude{"Altitude", "time (s)", "altitude (km)", "", false, false, false, {}};
  PlotPanel speed{"Speed vs altitude", "altitude (km, log)", "speed (m/s, log)", "", true, true, false, {}};
  PlotPanel controls{"Controls", "time (s)", "alpha (deg)", "thrust (N)", false, false, false, {}};
  PlotPanel heating{"Heating rate", "time (s)", "sqrt(rho) v^3 (sqrt(kg/m^3) (m/s)^3, log)", "", false, true, false, {}};
  for (const auto& [rec, name] : {std::pair{p, "policy"}, {b, "baseline"}}) {
    if (rec == nullptr) continue;
    const auto& s = rec->trajectory;
    altitude.series.push_back(Series(name, s, t, h));
    speed.series.push_back(Series(name, s, h, v, true));
    controls.series.push_back(Series(std::string(name) + " alpha", s, t, alpha));
    PlotSeries th = Series(std::string(name) + " thrust", s, t, thrust);
    th.right_axis = true;
    controls.series.push_back(th);
    PlotSeries hs = Series(name, s, t, heat);
    for (double& y : hs.y) y = std::max(y, 1e-3);  // log axis
    heating.series.push_back(hs);
  }
  fig.panels = {altitude, speed, controls, heating};
  WriteFigure(path, fig);
}

void WriteScatterPlot(const std::string& path, const EvaluationResult& r, double vz_max, double vx_max) {
  PlotPanel panel{"Touchdown speeds (every touchdown; the box is the success region)",
                  "horizontal speed (m/s)", "vertical speed, down (m/s)", "", false, false, false, {}};
  panel.key = "outside right top vertical box";
  // each contender keeps its colour whichever of them touched down; the nominal flights ringed
  const std::vector<std::pair<const char*, const char*>> contenders{{"policy", "#1f77b4"}, {"baseline", "#ff7f0e"}};
  for (const auto& [contender, colour] : contenders) {
    PlotSeries dispersed{std::string(contender) + ", dispersed", {}, {}, false,
                         std::string("points pt 7 ps 0.8 lc rgb '") + colour + "'"};
    PlotSeries nominal{std::string(contender) + ", nominal", {}, {}, false,
                       std::string("points pt 6 ps 3 lw 2 lc rgb '") + colour + "'"};
    for (const auto& f : r.flights) {
      if (f.contender != contender || f.outcome != "touchdown") continue;
      PlotSeries& s = f.flight_case.scenario == "nominal" ? nominal : dispersed;
      s.x.push_back(f.touchdown_horizontal_ms);
      s.y.push_back(f.touchdown_vertical_ms);
    }
    for (PlotSeries* s : {&dispersed, &nominal}) {
      if (!s->x.empty()) panel.series.push_back(*s);
    }
  }
  panel.series.push_back({"success limits", {0.0, vx_max, vx_max}, {vz_max, vz_max, 0.0}, false, "lines dt 2 lw 2 lc rgb '#333333'"});
  panel.y_min = 0.0;
  Figure fig;
  fig.title = "Monte-Carlo touchdowns";
  fig.columns = 1;
  fig.width_px = 1100;
  fig.height_px = 750;
  fig.panels = {panel};
  WriteFigure(path, fig);
}

std::string Timestamp() {
  const std::time_t now = std::time(nullptr);
  char text[64];
  std::strftime(text, sizeof text, "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
  return text;
}

void WriteFlightsCsv(const std::string& path, const EvaluationResult& r) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << "contender,scenario,case,atmosphere_table,density_scale,mass_kg,cd0,initial_altitude_km,"
           "along_track_scale,outcome,success";
    for (const MetricInfo& m : FlightMetrics()) out << "," << m.name;
    out << ",episode_return,control_steps\n" << std::setprecision(10);
    for (const auto& f : r.flights) {
      const EvaluationCase& c = f.flight_case;
      out << f.contender << "," << c.scenario << "," << c.index << "," << c.atmosphere_table << ","
          << c.density_scale << "," << c.mass_kg << "," << c.cd0 << "," << c.initial_altitude_km << ","
          << c.along_track_scale << "," << f.outcome << "," << (f.success ? 1 : 0);
      for (const MetricInfo& m : FlightMetrics()) out << "," << MetricValue(f, m.name);
      out << "," << (f.contender == "policy" ? f.episode_return : NAN) << "," << f.control_steps << "\n";
    }
  });
}

}  // namespace

nlohmann::json EvaluationSummary(const ReportContext& c, const EvaluationResult& r) {
  nlohmann::json j;
  nlohmann::json metadata = r.policy_metadata;
  metadata.erase("config_toml");
  j["inputs"] = {{"policy", c.policy_path}, {"baseline", c.baseline_path},
                 {"config_source", c.config_source}, {"scenarios", c.scenarios},
                 {"dispersed_cases", c.dispersed}, {"seed", c.seed},
                 {"command", c.command_line}, {"threads", c.threads}};
  j["success_limits"] = {{"max_vertical_speed_ms", c.max_vertical_speed_ms},
                         {"max_horizontal_speed_ms", c.max_horizontal_speed_ms}};
  j["versions"] = {{"titanrl", TITANRL_VERSION}, {"git_commit", TITANRL_GIT_COMMIT},
                   {"libtorch", Policy::LibtorchVersion()},
                   {"sundials", SUNDIALS_VERSION}, {"generated", Timestamp()}};
  j["policy_metadata"] = metadata;
  j["baseline"] = r.baseline_summary;
  j["aggregates"] = Aggregate(r.flights);
  j["by_dispersion"] = DispersionBreakdown(r.flights);
  j["worst_flights"] = WorstFlights(r.flights);
  j["metrics"] = nlohmann::json::array();
  for (const MetricInfo& m : FlightMetrics()) {
    j["metrics"].push_back({{"name", m.name}, {"unit", m.unit}, {"meaning", m.meaning}});
  }
  const std::size_t flights = r.flights.size();
  j["performance"] = {{"inference_us_per_action", r.inference_us_per_action},
                      {"policy_actions", r.policy_actions},
                      {"policy_wall_s", r.policy_wall_s},
                      {"baseline_wall_s", r.baseline_wall_s},
                      {"mpi_ranks", c.mpi_ranks},
                      {"flights", flights},
                      {"flights_per_s", flights / std::max(1e-9, r.policy_wall_s + r.baseline_wall_s)}};
  nlohmann::json nominal = nlohmann::json::object();
  for (const auto& f : r.flights) {
    if (f.flight_case.scenario != "nominal") continue;
    nlohmann::json n;
    n["outcome"] = f.outcome;
    n["success"] = f.success;
    for (const MetricInfo& m : FlightMetrics()) n[m.name] = MetricValue(f, m.name);
    if (f.contender == "policy") n["episode_return"] = f.episode_return;
    nominal[f.contender] = n;
  }
  j["nominal"] = nominal;
  j["files"] = {"report.html", "report.md", "summary.json", "flights.csv"};
  return j;
}

// "87 soft, 13 hard, 1 out of bounds": the outcome counts of an aggregate
std::string Outcomes(const nlohmann::json& outcomes) {
  std::string text;
  for (const auto& [outcome, count] : outcomes.items()) {
    std::string name = outcome == "touchdown_soft" ? "soft" : outcome == "touchdown_hard" ? "hard" : outcome;
    std::replace(name.begin(), name.end(), '_', ' ');
    text += (text.empty() ? "" : ", ") + std::to_string(count.get<long>()) + " " + name;
  }
  return text;
}

nlohmann::json WriteEvaluationReport(const ReportContext& c, const EvaluationResult& r) {
  namespace fs = std::filesystem;
  const std::string final_dir = c.out_dir;
  StagedDirectory out(final_dir, "evaluate", "--out");
  const std::string& stage = out.path();
  fs::create_directories(stage + "/plots");
  {
    nlohmann::json summary = EvaluationSummary(c, r);
    const nlohmann::json& agg = summary["aggregates"];
    std::vector<std::pair<std::string, std::string>> plots;  // file, caption
    if (c.plot_format != "none") {
      if (Nominal(r, "policy") != nullptr) {
        WriteNominalPlot(stage + "/plots/nominal.png", r);
        plots.push_back({"plots/nominal.png",
                         "Nominal flight. Altitude against time; speed against altitude (both log scales, so "
                         "the last metres show); the controls (alpha on the left axis, thrust on the right); "
                         "the heating-rate indicator. Lines: the learned policy and the optimal-control baseline."});
      }
      if (agg.contains("dispersed")) {
        WriteScatterPlot(stage + "/plots/touchdown_scatter.png", r, c.max_vertical_speed_ms, c.max_horizontal_speed_ms);
        plots.push_back({"plots/touchdown_scatter.png",
                         "Touchdown speeds of every flight that reached the ground, vertical (down) against "
                         "horizontal; each contender in its colour, its nominal flight ringed. A point inside the "
                         "dashed box is a successful landing."});
      }
      if (!c.training_metrics_csv.empty() && WriteTrainingCurve(stage + "/plots/training_curve.png", c.training_metrics_csv,
                                   (std::filesystem::path(c.training_metrics_csv).parent_path() / "evaluations.csv").string(),
                                   "Training of the policy: " + c.training_metrics_csv)) {
        plots.push_back({"plots/training_curve.png",
                         "Training of the policy (its run's metrics.csv and evaluations.csv): the return of "
                         "each episode, its moving average, the critic's discounted estimate Q0 of the return "
                         "from the start (right axis), each checkpoint's deterministic nominal flight, and the "
                         "selection cases' soft landings per checkpoint; the ringed point is the checkpoint "
                         "that best_policy.pt holds."});
        summary["inputs"]["training_metrics"] = c.training_metrics_csv;
      }
    }
    summary["plots"] = nlohmann::json::array();
    for (const auto& p : plots) summary["plots"].push_back(p.first);

    // headline table
    Table headline;
    headline.header = {"scenario", "contender", "flights", "success rate (95 % Wilson interval)", "vertical speed (m/s, mean)",
                       "horizontal speed (m/s, mean)", "total speed (m/s, mean)", "mean heating rate (mean)",
                       "heat load (mean)", "flight time (s, mean)", "how the flights ended"};
    for (const char* scenario : {"nominal", "dispersed"}) {
      if (!agg.contains(scenario)) continue;
      for (const char* contender : {"policy", "baseline"}) {
        if (!agg[scenario].contains(contender)) continue;
        const nlohmann::json& g = agg[scenario][contender];
        auto mean = [&](const char* m) { return Statistic(g["metrics"][m], "mean"); };
        headline.rows.push_back({scenario, kContenderTitle(contender), std::to_string(g["flights"].get<long>()),
                                 Percent(g["success_rate"].get<double>()) + " (" +
                                     Percent(g["success_rate_ci95"][0].get<double>()) + " - " +
                                     Percent(g["success_rate_ci95"][1].get<double>()) + ")",
                                 Fixed(mean("touchdown_vertical_ms"), 4),
                                 Fixed(mean("touchdown_horizontal_ms"), 4), Fixed(mean("touchdown_speed_ms"), 4),
                                 Num(mean("mean_heating_rate")), Num(mean("heat_load")), Fixed(mean("flight_time_s"), 0),
                                 Outcomes(g["outcomes"])});
      }
    }
    // findings in words, from the same numbers
    std::ostringstream findings;
    for (const char* scenario : {"nominal", "dispersed"}) {
      if (!agg.contains(scenario) || !agg[scenario].contains("policy") || !agg[scenario].contains("baseline")) continue;
      const nlohmann::json &p = agg[scenario]["policy"], &b = agg[scenario]["baseline"];
      auto m = [](const nlohmann::json& g, const char* name) { return Statistic(g["metrics"][name], "mean"); };
      findings << "- " << scenario << " (" << p["flights"].get<long>() << (p["flights"].get<long>() == 1 ? " flight" : " cases")
               << "): the learned policy lands softly in " << Percent(p["success_rate"].get<double>()) << ", the baseline in "
               << Percent(b["success_rate"].get<double>()) << "; mean touchdown " << Fixed(m(p, "touchdown_vertical_ms"), 3)
               << " / " << Fixed(m(p, "touchdown_horizontal_ms"), 3) << " m/s (down / along) against "
               << Fixed(m(b, "touchdown_vertical_ms"), 3) << " / " << Fixed(m(b, "touchdown_horizontal_ms"), 3)
               << " m/s; heat load " << Num(m(p, "heat_load")) << " against " << Num(m(b, "heat_load")) << " ("
               << Fixed(m(p, "heat_load") / std::max(1e-300, m(b, "heat_load")), 2) << " x the baseline's).\n";
    }
    if (r.policy_metadata.contains("episode") && r.policy_metadata["episode"].is_number()) {
      findings << "- The policy is from episode " << r.policy_metadata["episode"].dump()
               << " of its training. A training's best_policy.pt is the checkpoint that flew best on the nominal "
                  "case and the training's own selection cases, a stream disjoint from these dispersed cases: "
                  "the dispersed numbers here are independent evidence, the nominal one is not.\n";
    }
    findings << "- Success is judged on the speeds flown, without tolerance. The baseline is replayed by the ordinary "
                "simulator, which can differ from the optimizer's own integration by fractions of a mm/s: an optimum "
                "that sits on a limit can then miss it by that much.\n";
    // distribution tables
    std::vector<std::pair<std::string, Table>> details;
    for (const char* scenario : {"nominal", "dispersed"}) {
      if (!agg.contains(scenario)) continue;
      for (const char* contender : {"policy", "baseline"}) {
        if (!agg[scenario].contains(contender)) continue;
        const nlohmann::json& g = agg[scenario][contender];
        Table t;
        t.header = {"metric", "unit", "mean", "std", "p5", "p50", "p95"};
        for (const MetricInfo& m : FlightMetrics()) {
          const nlohmann::json& s = g["metrics"][m.name];
          t.rows.push_back({m.name, m.unit, Num(Statistic(s, "mean")), Num(Statistic(s, "std")),
                            Num(Statistic(s, "p5")), Num(Statistic(s, "p50")), Num(Statistic(s, "p95"))});
        }
        details.push_back({std::string(scenario) + ": " + kContenderTitle(contender) + " (" +
                               std::to_string(g["flights"].get<long>()) + " flights, " +
                               std::to_string(g["touchdowns"].get<long>()) + " touchdowns, " +
                               std::to_string(g["successes"].get<long>()) + " successes)",
                           t});
      }
    }
    // success by dispersion: one row per group, one column per contender
    Table by_dispersion;
    const nlohmann::json& bd = summary["by_dispersion"];
    if (!bd.empty()) {
      std::vector<std::string> contenders;
      for (const char* contender : {"policy", "baseline"}) {
        if (bd.contains(contender)) contenders.push_back(contender);
      }
      by_dispersion.header = {"dispersion", "cases"};
      for (const std::string& contender : contenders) by_dispersion.header.push_back(std::string(kContenderTitle(contender)) + ": soft landings");
      const nlohmann::json& first = bd[contenders.front()];
      const std::vector<std::pair<std::string, std::string>> parameters{
          {"atmosphere_table", "atmosphere"}, {"density_scale", "density scale"}, {"mass_kg", "mass (kg)"}, {"cd0", "cD0"}};
      for (const auto& [key, title] : parameters) {
        for (std::size_t k = 0; k < first[key].size(); ++k) {
          const nlohmann::json& g = first[key][k];
          std::string label = title + ": " + g["group"].get<std::string>();
          if (g.contains("low") && g["low"].is_number()) {
            label += " (" + Num(g["low"].get<double>()) + " to " + Num(g["high"].get<double>()) + ")";
          }
          std::vector<std::string> row{label, std::to_string(g["flights"].get<long>())};
          for (const std::string& contender : contenders) {
            const nlohmann::json& h = bd[contender][key][k];
            row.push_back(std::to_string(h["successes"].get<long>()) + " (" + Percent(h["success_rate"].get<double>()) + ")");
          }
          by_dispersion.rows.push_back(row);
        }
      }
    }
    // the worst failed flights of each contender, with their cases
    Table worst;
    worst.header = {"contender", "case", "how it ended", "touchdown down / along (m/s)", "atmosphere", "density scale",
                    "mass (kg)", "cD0", "start altitude (km)"};
    for (const char* contender : {"policy", "baseline"}) {
      if (!summary["worst_flights"].contains(contender)) continue;
      for (const nlohmann::json& w : summary["worst_flights"][contender]) {
        worst.rows.push_back({kContenderTitle(contender), std::to_string(w["case"].get<long>()), w["outcome"].get<std::string>(),
                              w.contains("touchdown_vertical_ms")
                                  ? Fixed(w["touchdown_vertical_ms"].get<double>(), 3) + " / " +
                                        Fixed(w["touchdown_horizontal_ms"].get<double>(), 3)
                                  : std::string("-"),
                              w["atmosphere_table"].get<std::string>(), Fixed(w["density_scale"].get<double>(), 4),
                              Fixed(w["mass_kg"].get<double>(), 1), Num(w["cd0"].get<double>()),
                              Fixed(w["initial_altitude_km"].get<double>(), 2)});
      }
    }
    Table glossary;
    glossary.header = {"metric", "unit", "meaning"};
    for (const MetricInfo& m : FlightMetrics()) glossary.rows.push_back({m.name, m.unit, m.meaning});
    const nlohmann::json& perf = summary["performance"];
    Table performance;
    performance.header = {"quantity", "value"};
    performance.rows = {
        {"policy inference per action, batch of one (us)", Num(perf["inference_us_per_action"].get<double>())},
        {"policy actions taken (all flights)", std::to_string(perf["policy_actions"].get<long>())},
        {"policy flights, wall time (s)", Num(perf["policy_wall_s"].get<double>())},
        {"baseline flights, wall time (s)", Num(perf["baseline_wall_s"].get<double>())},
        {"flights per second (both contenders)", Num(perf["flights_per_s"].get<double>())}};

    const std::string intro =
        "A point-mass vehicle starts in a circular orbit around Titan and must reach the ground as slowly as "
        "possible while collecting little aerodynamic heating. Two controllers fly it here. The **learned "
        "policy** is a neural network that reads the state (radius, radial and along-track speed) every "
        "control interval and sets the angle of attack alpha and the thrust (closed loop). The "
        "**optimal-control baseline** is the trajectory that minimises the heat load subject to the "
        "touchdown limits, computed for the nominal model and replayed as a fixed schedule of controls "
        "(open loop): it is optimal when the world matches the model and cannot react when it does not. "
        "`nominal` is the model of the config; `dispersed` are seeded Monte-Carlo cases that change the "
        "atmosphere profile (Yelle 1997 min/avg/max), scale the density, and perturb mass, cD0, the start "
        "altitude and the along-track speed; both controllers fly the same cases.";
    std::ostringstream limits;
    limits << "A flight **succeeds** when it touches down with a vertical speed of at most "
           << Num(c.max_vertical_speed_ms) << " m/s and a horizontal speed of at most "
           << Num(c.max_horizontal_speed_ms) << " m/s. Speeds are in m/s (vertical positive down); the heating "
           << "rate is the indicator sqrt(rho) v^3 with rho in kg/m^3 and v in m/s; the heat load is its time "
           << "integral; percentiles p5/p50/p95 are over the cases of a scenario.";
    const std::string versions = "titanrl " + summary["versions"]["titanrl"].get<std::string>() + " (commit " +
                                 summary["versions"]["git_commit"].get<std::string>() + "), libtorch " +
                                 summary["versions"]["libtorch"].get<std::string>() + ", SUNDIALS " +
                                 summary["versions"]["sundials"].get<std::string>() + "; generated " +
                                 summary["versions"]["generated"].get<std::string>();
    std::ostringstream inputs;
    inputs << "- policy: `" << c.policy_path << "`\n- baseline: `" << c.baseline_path << "`\n- config: `"
           << c.config_source << "`\n- scenarios: ";
    for (std::size_t i = 0; i < c.scenarios.size(); ++i) inputs << (i ? ", " : "") << c.scenarios[i];
    inputs << " (" << c.dispersed << " dispersed cases, seed " << c.seed << ")\n- command: `" << c.command_line
           << "`\n- versions: " << versions << "\n";

    // Markdown
    std::ostringstream md;
    md << "# titanrl evaluation report\n\n" << intro << "\n\n" << limits.str() << "\n\n## Headline\n\n"
       << headline.Markdown() << "\n" << findings.str() << "\n";
    for (const auto& p : plots) md << "![" << p.first << "](" << p.first << ")\n\n*" << p.second << "*\n\n";
    if (!by_dispersion.rows.empty()) {
      md << "## Success by dispersion\n\nSoft landings of the dispersed cases per atmosphere table and per third of "
            "each scaled parameter (the thirds split the cases by the parameter's value).\n\n"
         << by_dispersion.Markdown() << "\n";
    }
    if (!worst.rows.empty()) {
      md << "## Worst failed flights\n\nUp to three per contender: flights that never touched down first, then the "
            "hardest touchdowns. `titanrl evaluate --trajectories` writes every flight's trajectory.\n\n"
         << worst.Markdown() << "\n";
    }
    md << "## Distributions\n\n";
    for (const auto& [title, t] : details) md << "### " << title << "\n\n" << t.Markdown() << "\n";
    md << "## What the numbers mean\n\n" << glossary.Markdown() << "\n## Performance\n\n" << performance.Markdown()
       << "\n## Inputs\n\n" << inputs.str() << "\n### Configuration\n\n```toml\n" << c.config_toml << "```\n";

    // HTML
    auto md_inline = [](std::string text) {  // **bold** and `code` of the intro
      std::string out;
      bool bold = false, code = false;
      for (std::size_t i = 0; i < text.size(); ++i) {
        if (text.compare(i, 2, "**") == 0) {
          out += bold ? "</b>" : "<b>";
          bold = !bold;
          ++i;
        } else if (text[i] == '`') {
          out += code ? "</code>" : "<code>";
          code = !code;
        } else {
          out += Html(std::string(1, text[i]));
        }
      }
      return out;
    };
    std::ostringstream html;
    html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>titanrl evaluation report</title>"
         << "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}"
         << "table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:4px 8px;text-align:right}"
         << "th:first-child,td:first-child,td:nth-child(2){text-align:left}th{background:#f0f0f0}"
         << "img{max-width:100%;border:1px solid #ddd}figcaption{font-style:italic;margin-bottom:2em}"
         << "pre{background:#f6f6f6;padding:1em;overflow-x:auto}code{background:#f3f3f3}</style></head><body>\n"
         << "<h1>titanrl evaluation report</h1>\n<p>" << md_inline(intro) << "</p>\n<p>" << md_inline(limits.str())
         << "</p>\n<h2>Headline</h2>\n" << headline.HtmlTable() << "\n<ul>";
    {
      std::istringstream lines(findings.str());
      for (std::string line; std::getline(lines, line);) html << "<li>" << Html(line.substr(2)) << "</li>";
    }
    html << "</ul>\n";
    for (const auto& p : plots) {
      html << "<figure><img alt=\"" << Html(p.first) << "\" src=\"data:image/png;base64,"
           << Base64(ReadTextFile(stage + "/" + p.first, "plot")) << "\"><figcaption>" << Html(p.second)
           << "</figcaption></figure>\n";
    }
    if (!by_dispersion.rows.empty()) {
      html << "<h2>Success by dispersion</h2>\n<p>Soft landings of the dispersed cases per atmosphere table and per "
              "third of each scaled parameter (the thirds split the cases by the parameter's value).</p>\n"
           << by_dispersion.HtmlTable() << "\n";
    }
    if (!worst.rows.empty()) {
      html << "<h2>Worst failed flights</h2>\n<p>Up to three per contender: flights that never touched down first, "
              "then the hardest touchdowns. <code>titanrl evaluate --trajectories</code> writes every flight's "
              "trajectory.</p>\n"
           << worst.HtmlTable() << "\n";
    }
    html << "<h2>Distributions</h2>\n";
    for (const auto& [title, t] : details) html << "<h3>" << Html(title) << "</h3>\n" << t.HtmlTable() << "\n";
    html << "<h2>What the numbers mean</h2>\n" << glossary.HtmlTable() << "\n<h2>Performance</h2>\n"
         << performance.HtmlTable() << "\n<h2>Inputs</h2>\n<ul>";
    {
      std::istringstream lines(inputs.str());
      for (std::string line; std::getline(lines, line);) html << "<li>" << md_inline(line.substr(2)) << "</li>";
    }
    html << "</ul>\n<details><summary>Configuration (TOML)</summary><pre>" << Html(c.config_toml)
         << "</pre></details>\n</body></html>\n";

    WriteTextAtomic(stage + "/report.md", md.str());
    WriteTextAtomic(stage + "/report.html", html.str());
    WriteJson(stage + "/summary.json", summary);
    WriteFlightsCsv(stage + "/flights.csv", r);
    if (c.write_trajectories) {
      fs::create_directories(stage + "/trajectories");
      for (const auto& f : r.flights) {
        if (f.trajectory.empty()) continue;
        WriteTrajectoryCsv(stage + "/trajectories/" + f.contender + "_" + f.flight_case.scenario + "_" +
                               std::to_string(f.flight_case.index) + ".csv",
                           f.trajectory);
      }
    }
    out.Commit();
    return summary;
  }
}

}  // namespace titanrl
