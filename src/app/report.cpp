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

const char* kColours[] = {"#1f77b4", "#2ca02c", "#ff7f0e", "#7f7f7f"};  // by ContenderNames()

std::string ContenderColour(const std::string& contender) {
  const auto& names = ContenderNames();
  const std::size_t k = static_cast<std::size_t>(std::find(names.begin(), names.end(), contender) - names.begin());
  return k < names.size() ? kColours[k] : "#000000";
}

// p50 / p95 / max and the mean of a list (NaN when empty)
nlohmann::json Spread(std::vector<double> v) {
  if (v.empty()) return {{"count", 0}, {"mean", nullptr}, {"p50", nullptr}, {"p95", nullptr}, {"max", nullptr}};
  std::sort(v.begin(), v.end());
  auto q = [&](double f) {
    const double at = f * static_cast<double>(v.size() - 1);
    const std::size_t lo = static_cast<std::size_t>(std::floor(at)), hi = std::min(v.size() - 1, lo + 1);
    return v[lo] + (at - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  double sum = 0.0;
  for (double x : v) sum += x;
  return {{"count", v.size()}, {"mean", sum / static_cast<double>(v.size())}, {"p50", q(0.5)}, {"p95", q(0.95)}, {"max", v.back()}};
}

double JsonNumber(const nlohmann::json& j) { return j.is_number() ? j.get<double>() : NAN; }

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
  Figure fig;
  fig.title = "Nominal landing of every contender (Figures 15.8 and 15.13)";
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

void WriteScatterPlot(const std::string& path, const EvaluationResult& r, double vz_max, double vx_max) {
  PlotPanel panel{"Touchdown speeds (every touchdown; the box is the success region)",
                  "horizontal speed (m/s)", "vertical speed, down (m/s)", "", false, false, false, {}};
  panel.key = "outside right top vertical box";
  // each contender keeps its colour whichever of them touched down; the nominal flights ringed
  for (const std::string& contender : ContenderNames()) {
    const std::string colour = ContenderColour(contender);
    PlotSeries dispersed{contender + ", dispersed", {}, {}, false,
                         std::string("points pt 7 ps 0.8 lc rgb '") + colour + "'"};
    PlotSeries nominal{contender + ", nominal", {}, {}, false,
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
    out << ",episode_return,control_steps,replans,failed_replans,replan_wall_max_s,density_estimate,solver_status\n"
        << std::setprecision(10);
    for (const auto& f : r.flights) {
      const EvaluationCase& c = f.flight_case;
      out << f.contender << "," << c.scenario << "," << c.index << "," << c.atmosphere_table << ","
          << c.density_scale << "," << c.mass_kg << "," << c.cd0 << "," << c.initial_altitude_km << ","
          << c.along_track_scale << "," << f.outcome << "," << (f.success ? 1 : 0);
      for (const MetricInfo& m : FlightMetrics()) out << "," << MetricValue(f, m.name);
      out << "," << (f.contender == "policy" ? f.episode_return : NAN) << "," << f.control_steps;
      const bool guided = f.contender == "replanning";
      const double slowest = f.replan_wall_s.empty() ? NAN : *std::max_element(f.replan_wall_s.begin(), f.replan_wall_s.end());
      out << "," << (guided ? std::to_string(f.replans) : "") << "," << (guided ? std::to_string(f.failed_replans) : "")
          << "," << (guided ? slowest : NAN) << "," << (guided ? f.density_estimate : NAN) << "," << f.solver_status << "\n";
    }
  });
}

}  // namespace

nlohmann::json EvaluationSummary(const ReportContext& c, const EvaluationResult& r) {
  nlohmann::json j;
  nlohmann::json metadata = r.policy_metadata;
  if (metadata.is_object()) metadata.erase("config_toml");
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
  const double wall_s = r.policy_wall_s + r.baseline_wall_s + r.replanning_wall_s + r.oracle_wall_s;
  j["contenders"] = {{"run", r.contenders_run}, {"not_run", r.contenders_not_run}};
  j["performance"] = {{"inference_us_per_action", r.inference_us_per_action},
                      {"policy_actions", r.policy_actions},
                      {"policy_wall_s", r.policy_wall_s},
                      {"replanning_wall_s", r.replanning_wall_s},
                      {"baseline_wall_s", r.baseline_wall_s},
                      {"oracle_wall_s", r.oracle_wall_s},
                      {"wall_s", wall_s},
                      {"mpi_ranks", c.mpi_ranks},
                      {"flights", flights},
                      {"flights_per_s", flights / std::max(1e-9, wall_s)}};
  // compute cost per flight of each contender
  nlohmann::json compute = nlohmann::json::object();
  auto has = [&](const char* name) {
    return std::find(r.contenders_run.begin(), r.contenders_run.end(), name) != r.contenders_run.end();
  };
  if (has("policy")) {
    long policy_flights = 0;
    for (const auto& f : r.flights) policy_flights += f.contender == "policy" ? 1 : 0;
    compute["policy"] = {{"inference_us_per_action", r.inference_us_per_action},
                         {"actions_per_flight", policy_flights > 0 ? static_cast<double>(r.policy_actions) / policy_flights : 0.0},
                         {"wall_s", r.policy_wall_s}};
  }
  if (has("replanning")) {
    std::vector<double> per_flight, walls, flight_max;
    long failed = 0, flights_with_failures = 0;
    for (const auto& f : r.flights) {
      if (f.contender != "replanning") continue;
      per_flight.push_back(static_cast<double>(f.replans));
      walls.insert(walls.end(), f.replan_wall_s.begin(), f.replan_wall_s.end());
      if (!f.replan_wall_s.empty()) flight_max.push_back(*std::max_element(f.replan_wall_s.begin(), f.replan_wall_s.end()));
      failed += f.failed_replans;
      flights_with_failures += f.failed_replans > 0 ? 1 : 0;
    }
    compute["replanning"] = {{"replans_per_flight", Spread(per_flight)},
                             {"replan_wall_s", Spread(walls)},
                             {"slowest_replan_per_flight_s", Spread(flight_max)},
                             {"failed_replans", failed},
                             {"flights_with_failed_replans", flights_with_failures},
                             {"wall_s", r.replanning_wall_s}};
  }
  if (has("baseline")) compute["baseline"] = {{"wall_s", r.baseline_wall_s}};
  if (has("oracle")) compute["oracle"] = {{"wall_s", r.oracle_wall_s}};
  j["compute"] = compute;
  // against the oracle, per scenario: which cases can land softly at all, and each
  // contender's success over those and heat-load regret (contender / oracle - 1) where both
  // landed softly
  if (has("oracle")) {
    nlohmann::json oracle = nlohmann::json::object();
    for (const char* scenario : {"nominal", "dispersed"}) {
      std::map<long, const FlightRecord*> truth;
      for (const auto& f : r.flights) {
        if (f.contender == "oracle" && f.flight_case.scenario == scenario) truth[f.flight_case.index] = &f;
      }
      if (truth.empty()) continue;
      long landable = 0;
      std::vector<double> oracle_heat;
      for (const auto& [index, f] : truth) {
        if (!f->success) continue;
        ++landable;
        oracle_heat.push_back(f->heat_load);
      }
      nlohmann::json o = {{"cases", truth.size()}, {"landable_cases", landable},
                          {"landable_rate", static_cast<double>(landable) / static_cast<double>(truth.size())},
                          {"heat_load", Spread(oracle_heat)}};
      nlohmann::json per = nlohmann::json::object();
      for (const std::string& contender : r.contenders_run) {
        if (contender == "oracle") continue;
        long flown = 0, successes = 0, on_landable = 0, successes_on_landable = 0;
        std::vector<double> regret;
        for (const auto& f : r.flights) {
          if (f.contender != contender || f.flight_case.scenario != scenario) continue;
          const auto it = truth.find(f.flight_case.index);
          if (it == truth.end()) continue;
          ++flown;
          successes += f.success ? 1 : 0;
          if (!it->second->success) continue;
          ++on_landable;
          if (!f.success) continue;
          ++successes_on_landable;
          regret.push_back(f.heat_load / std::max(1e-300, it->second->heat_load) - 1.0);
        }
        per[contender] = {{"flights", flown},
                          {"success_rate", flown > 0 ? static_cast<double>(successes) / flown : 0.0},
                          {"landable_flights", on_landable},
                          {"successes_on_landable", successes_on_landable},
                          {"success_rate_over_landable",
                           on_landable > 0 ? nlohmann::json(static_cast<double>(successes_on_landable) / on_landable)
                                           : nlohmann::json(nullptr)},
                          {"heat_regret", Spread(regret)}};
      }
      o["contenders"] = per;
      oracle[scenario] = o;
    }
    j["oracle"] = oracle;
  }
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
      if (agg.contains("nominal")) {
        WriteNominalPlot(stage + "/plots/nominal.png", r);
        plots.push_back({"plots/nominal.png",
                         "Nominal flight. Altitude against time; speed against altitude (both log scales, so "
                         "the last metres show); the controls (alpha on the left axis, thrust on the right); "
                         "the heating-rate indicator. One line per contender that flew (policy, re-planning "
                         "guidance, open-loop plan, oracle)."});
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
      for (const std::string& contender : ContenderNames()) {
        if (!agg[scenario].contains(contender)) continue;
        const nlohmann::json& g = agg[scenario][contender];
        auto mean = [&](const char* m) { return Statistic(g["metrics"][m], "mean"); };
        headline.rows.push_back({scenario, ContenderTitle(contender), std::to_string(g["flights"].get<long>()),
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
      if (!agg.contains(scenario)) continue;
      auto m = [](const nlohmann::json& g, const char* name) { return Statistic(g["metrics"][name], "mean"); };
      const bool open_loop = agg[scenario].contains("baseline");
      std::string line;
      long cases = 0;
      for (const std::string& contender : ContenderNames()) {
        if (!agg[scenario].contains(contender)) continue;
        const nlohmann::json& g = agg[scenario][contender];
        cases = g["flights"].get<long>();
        line += std::string(line.empty() ? "" : "; ") + "the " + ContenderTitle(contender) + " lands softly in " +
                Percent(g["success_rate"].get<double>()) + " (mean touchdown " + Fixed(m(g, "touchdown_vertical_ms"), 3) +
                " / " + Fixed(m(g, "touchdown_horizontal_ms"), 3) + " m/s down / along, heat load " + Num(m(g, "heat_load"));
        if (open_loop && contender != "baseline") {
          line += ", " + Fixed(m(g, "heat_load") / std::max(1e-300, m(agg[scenario]["baseline"], "heat_load")), 2) +
                  " x the open-loop plan's";
        }
        line += ")";
      }
      findings << "- " << scenario << " (" << cases << (cases == 1 ? " flight" : " cases") << "): " << line << ".\n";
    }
    if (summary.contains("oracle")) {
      for (const auto& [scenario, o] : summary["oracle"].items()) {
        findings << "- Oracle, " << scenario << ": " << o["landable_cases"].get<long>() << " of " << o["cases"].get<long>()
                 << " cases can land softly with their own true model known.";
        for (const auto& [contender, g] : o["contenders"].items()) {
          findings << " The " << ContenderTitle(contender) << " lands "
                   << (g["success_rate_over_landable"].is_number() ? Percent(g["success_rate_over_landable"].get<double>()) : std::string("-"))
                   << " of those";
          if (g["heat_regret"]["mean"].is_number()) {
            findings << " with " << Percent(g["heat_regret"]["mean"].get<double>()) << " more heat load than the oracle (mean)";
          }
          findings << ".";
        }
        findings << "\n";
      }
    }
    if (!r.contenders_not_run.empty()) {
      findings << "- Not run here:";
      for (std::size_t i = 0; i < r.contenders_not_run.size(); ++i) {
        findings << (i ? "," : "") << " the " << ContenderTitle(r.contenders_not_run[i]);
      }
      findings << " (`--contenders`, `--oracle`, `--policy`).\n";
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
      for (const std::string& contender : ContenderNames()) {
        if (!agg[scenario].contains(contender)) continue;
        const nlohmann::json& g = agg[scenario][contender];
        Table t;
        t.header = {"metric", "unit", "mean", "std", "p5", "p50", "p95"};
        for (const MetricInfo& m : FlightMetrics()) {
          const nlohmann::json& s = g["metrics"][m.name];
          t.rows.push_back({m.name, m.unit, Num(Statistic(s, "mean")), Num(Statistic(s, "std")),
                            Num(Statistic(s, "p5")), Num(Statistic(s, "p50")), Num(Statistic(s, "p95"))});
        }
        details.push_back({std::string(scenario) + ": " + ContenderTitle(contender) + " (" +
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
      for (const std::string& contender : ContenderNames()) {
        if (bd.contains(contender)) contenders.push_back(contender);
      }
      by_dispersion.header = {"dispersion", "cases"};
      for (const std::string& contender : contenders) by_dispersion.header.push_back(std::string(ContenderTitle(contender)) + ": soft landings");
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
    for (const std::string& contender : ContenderNames()) {
      if (!summary["worst_flights"].contains(contender)) continue;
      for (const nlohmann::json& w : summary["worst_flights"][contender]) {
        worst.rows.push_back({ContenderTitle(contender), std::to_string(w["case"].get<long>()), w["outcome"].get<std::string>(),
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
    const nlohmann::json& compute = summary["compute"];
    if (compute.contains("policy")) {
      performance.rows.push_back({"policy inference per action, batch of one (us)", Num(perf["inference_us_per_action"].get<double>())});
      performance.rows.push_back({"policy actions per flight", Num(compute["policy"]["actions_per_flight"].get<double>())});
      performance.rows.push_back({"policy flights, wall time (s)", Num(perf["policy_wall_s"].get<double>())});
    }
    if (compute.contains("replanning")) {
      const nlohmann::json& g = compute["replanning"];
      performance.rows.push_back({"re-plans per flight (mean / max)", Num(JsonNumber(g["replans_per_flight"]["mean"])) + " / " +
                                                                           Num(JsonNumber(g["replans_per_flight"]["max"]))});
      performance.rows.push_back({"re-plan wall time (s, p50 / p95 / max)", Num(JsonNumber(g["replan_wall_s"]["p50"])) + " / " +
                                                                                Num(JsonNumber(g["replan_wall_s"]["p95"])) + " / " +
                                                                                Num(JsonNumber(g["replan_wall_s"]["max"]))});
      performance.rows.push_back({"re-plans not adopted (the previous plan flown on) / flights with any",
                                  std::to_string(g["failed_replans"].get<long>()) + " / " +
                                      std::to_string(g["flights_with_failed_replans"].get<long>())});
      performance.rows.push_back({"re-planning guidance flights, wall time (s)", Num(perf["replanning_wall_s"].get<double>())});
    }
    if (compute.contains("baseline")) {
      performance.rows.push_back({"open-loop plan flights, wall time (s)", Num(perf["baseline_wall_s"].get<double>())});
    }
    if (compute.contains("oracle")) {
      performance.rows.push_back({"oracle solves and flights, wall time (s)", Num(perf["oracle_wall_s"].get<double>())});
    }
    performance.rows.push_back({"flights per second (all contenders)", Num(perf["flights_per_s"].get<double>())});
    // against the oracle
    Table against_oracle;
    against_oracle.header = {"scenario", "contender", "success (all cases)", "success over landable cases",
                             "heat regret vs oracle (mean / p50 / p95)", "flights in the regret"};
    if (summary.contains("oracle")) {
      for (const auto& [scenario, o] : summary["oracle"].items()) {
        against_oracle.rows.push_back({scenario, ContenderTitle("oracle") + ": " + std::to_string(o["landable_cases"].get<long>()) +
                                                     " of " + std::to_string(o["cases"].get<long>()) + " landable",
                                       Percent(o["landable_rate"].get<double>()), "-",
                                       "heat load " + Num(JsonNumber(o["heat_load"]["mean"])) + " (mean)", "-"});
        for (const std::string& contender : ContenderNames()) {
          if (!o["contenders"].contains(contender)) continue;
          const nlohmann::json& g = o["contenders"][contender];
          auto pct = [](const nlohmann::json& v) { return v.is_number() ? Percent(v.get<double>()) : std::string("-"); };
          against_oracle.rows.push_back(
              {scenario, ContenderTitle(contender), pct(g["success_rate"]),
               pct(g["success_rate_over_landable"]) + " (" + std::to_string(g["successes_on_landable"].get<long>()) + " of " +
                   std::to_string(g["landable_flights"].get<long>()) + ")",
               pct(g["heat_regret"]["mean"]) + " / " + pct(g["heat_regret"]["p50"]) + " / " + pct(g["heat_regret"]["p95"]),
               std::to_string(g["heat_regret"]["count"].get<long>())});
        }
      }
    }

    const std::string intro =
        "A point-mass vehicle starts in a circular orbit around Titan and must reach the ground as slowly as "
        "possible while collecting little aerodynamic heating. Up to three controllers fly it here. The **learned "
        "policy** is a neural network that reads the state (radius, radial and along-track speed) every "
        "control interval and sets the angle of attack alpha and the thrust (closed loop). **Optimal guidance "
        "(re-planning)** re-solves the optimal landing from the true state at re-plan points (every [guidance] "
        "replan_interval_s high up, then at a list of altitudes) with its own model of the world (the nominal one, "
        "its density optionally scaled by an estimate from the measured aerodynamic acceleration) and flies each "
        "plan until the next re-plan point. The **optimal-control plan (open loop)** is the trajectory that "
        "minimises the heat load subject to the touchdown limits, computed once for the nominal model and "
        "replayed as a fixed schedule of controls: optimal when the world matches the model, blind when it does "
        "not. With --oracle, the **oracle** solves each case with its own true model. `nominal` is the model of "
        "the config; `dispersed` are seeded Monte-Carlo cases that change the atmosphere profile (Yelle 1997 "
        "min/avg/max), scale the density, and perturb mass, cD0, the start altitude and the along-track speed; "
        "every contender flies the same cases.";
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
    const std::string oracle_text =
        "The oracle solves each case's landing problem with the case's own model (its dispersions known) from its "
        "own start and flies its plan in that model: a case it cannot land softly is called not landable, and its "
        "heat load is the floor for the case. The regret is a contender's heat load over the oracle's, minus one, "
        "on the cases both landed softly.";
    if (!against_oracle.rows.empty()) md << "## Against the oracle\n\n" << oracle_text << "\n\n" << against_oracle.Markdown() << "\n";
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
    if (!against_oracle.rows.empty()) {
      html << "<h2>Against the oracle</h2>\n<p>" << Html(oracle_text) << "</p>\n" << against_oracle.HtmlTable() << "\n";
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
