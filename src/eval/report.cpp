#include "eval/report.h"

#include <sundials/sundials_config.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <map>
#include <sstream>

#include "eval/flight_outputs.h"
#include "eval/report_parts.h"
#include "git_version.h"
#include "rl/policy_file.h"
#include "util/error.h"
#include "util/files.h"
#include "util/html.h"

namespace titanrl {

using report::JsonNumber;
using report::Spread;

namespace {

constexpr const char* kMonteCarloText =
    "The dispersed cases draw each parameter independently from the distribution below, from "
    "the evaluation seed. Per contender over those cases: the mean, three standard deviations, "
    "mean + 3 sigma (the bound a normal law would put on 99.87 % of the flights) and the 99.7th "
    "percentile of the flights themselves: where the two differ, the distribution is not "
    "normal and the percentile is the one to trust. Touchdown speeds are over the flights that "
    "touched down.";

constexpr const char* kPrecisionText =
    "Every flight judged by where it touched down: its miss is the ground distance between its "
    "touchdown and the site along the ground track (the flight is two-dimensional, so the "
    "landing ellipse is a downrange interval). On target: soft and within the site's tolerance. "
    "The miss statistics are over the flights that touched down; the shares within 100 m, 1 km "
    "and 10 km are of all flights. The re-planning guidance re-plans to the site and the oracle "
    "solves each case to it (its landable share is the share that can land softly at the "
    "site); the policy and the open-loop plan fly as they would without a site.";

constexpr const char* kRobustnessText =
    "Each stress family flown again with every level multiplied by a factor (--stress-levels; "
    "the dispersions' ranges widened about the nominal case by the same factor, the actuators' "
    "time constants lengthened and their rate limit divided): the soft-landing rate per level and "
    "contender with its 95 % Wilson interval, over the same draws scaled (the cases' random "
    "numbers are the same at every level). For the oracle the rate is the landable share.";

constexpr const char* kOracleText =
    "The oracle solves each case's landing problem with the case's own model (its dispersions "
    "known) from its "
    "own start and flies its plan in that model: a case it cannot land softly is called not "
    "landable, and its "
    "heat load is the floor for the case. The regret is a contender's heat load over the oracle's, "
    "minus one, "
    "on the cases both landed softly. In the stress families the oracle's model is the case's "
    "true one (its density profile, wind and entry error) and it flies its commands exactly from "
    "the true state: sensing and actuation are left out, so it is an upper bound on what a "
    "contender that measures and actuates imperfectly can reach.";

std::string Timestamp() {
  const std::time_t now = std::time(nullptr);
  char text[64];
  std::strftime(text, sizeof text, "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
  return text;
}

std::string MarkdownReport(const report::Sections& s, const ReportContext& c) {
  std::ostringstream md;
  md << "# titanrl evaluation report\n\n" << s.intro << "\n\n" << s.limits << "\n\n## Headline\n\n";
  for (const auto& [title, t] : s.headlines)
    md << "**" << title << "**\n\n" << t.Markdown() << "\n";
  md << s.findings << "\n";
  for (const auto& p : s.figures)
    md << "![" << p.first << "](" << p.first << ")\n\n*" << p.second << "*\n\n";
  if (!s.precision.rows.empty()) {
    md << "## Precision landing\n\n" << kPrecisionText << "\n\n" << s.precision.Markdown() << "\n";
  }
  if (!s.robustness.empty()) {
    md << "## Robustness\n\n" << kRobustnessText << "\n\n";
    for (const auto& [title, t] : s.robustness)
      md << "**" << title << "**\n\n" << t.Markdown() << "\n";
  }
  if (!s.against_oracle.rows.empty())
    md << "## Against the oracle\n\n"
       << kOracleText << "\n\n"
       << s.against_oracle.Markdown() << "\n";
  if (!s.monte_carlo.rows.empty()) {
    md << "## Monte-Carlo statistics\n\n"
       << kMonteCarloText << "\n\n"
       << s.dispersions.Markdown() << "\n"
       << s.monte_carlo.Markdown() << "\n";
  }
  if (!s.by_dispersion.rows.empty()) {
    md << "## Success by dispersion\n\nSoft landings of the dispersed cases per atmosphere table "
          "and per third of "
          "each scaled parameter (the thirds split the cases by the parameter's value).\n\n"
       << s.by_dispersion.Markdown() << "\n";
  }
  if (!s.worst.rows.empty()) {
    md << "## Worst failed flights\n\nUp to three per contender: flights that never touched down "
          "first, then the "
          "hardest touchdowns. `titanrl evaluate --trajectories` writes every flight's "
          "trajectory.\n\n"
       << s.worst.Markdown() << "\n";
  }
  md << "## Distributions\n\n";
  for (const auto& [title, t] : s.details) md << "### " << title << "\n\n" << t.Markdown() << "\n";
  md << "## What the numbers mean\n\n"
     << s.glossary.Markdown() << "\n## Performance\n\n"
     << s.performance.Markdown() << "\n## Inputs\n\n"
     << s.inputs << "\n### Configuration\n\n```toml\n"
     << c.config_toml << "```\n";

  return md.str();
}

std::string HtmlReport(const report::Sections& s, const ReportContext& c,
                       const std::string& stage) {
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
  html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>titanrl "
          "evaluation report</title>"
       << kReportStyle << "</head><body>\n"
       << "<h1>titanrl evaluation report</h1>\n<p>" << md_inline(s.intro) << "</p>\n<p>"
       << md_inline(s.limits) << "</p>\n<h2>Headline</h2>\n";
  for (const auto& [title, t] : s.headlines) {
    html << "<h3>" << Html(title) << "</h3>\n" << t.HtmlTable() << "\n";
  }
  html << "<ul>";
  {
    std::istringstream lines(s.findings);
    for (std::string line; std::getline(lines, line);)
      html << "<li>" << md_inline(line.substr(2)) << "</li>";
  }
  html << "</ul>\n";
  for (const auto& p : s.figures) {
    // each figure links to its full-size image beside the report (plots/)
    html << "<figure><a href=\"" << Html(p.first) << "\"><img alt=\"" << Html(p.first)
         << "\" src=\"data:image/png;base64," << Base64(ReadTextFile(stage + "/" + p.first, "plot"))
         << "\"></a><figcaption>" << Html(p.second) << " (<a href=\"" << Html(p.first)
         << "\">full size</a>)</figcaption></figure>\n";
  }
  if (!s.precision.rows.empty()) {
    html << "<h2>Precision landing</h2>\n<p>" << Html(kPrecisionText) << "</p>\n"
         << s.precision.HtmlTable() << "\n";
  }
  if (!s.robustness.empty()) {
    html << "<h2>Robustness</h2>\n<p>" << Html(kRobustnessText) << "</p>\n";
    for (const auto& [title, t] : s.robustness)
      html << "<h3>" << Html(title) << "</h3>\n" << t.HtmlTable() << "\n";
  }
  if (!s.against_oracle.rows.empty()) {
    html << "<h2>Against the oracle</h2>\n<p>" << Html(kOracleText) << "</p>\n"
         << s.against_oracle.HtmlTable() << "\n";
  }
  if (!s.monte_carlo.rows.empty()) {
    html << "<h2>Monte-Carlo statistics</h2>\n<p>" << Html(kMonteCarloText) << "</p>\n"
         << s.dispersions.HtmlTable() << "\n"
         << s.monte_carlo.HtmlTable() << "\n";
  }
  if (!s.by_dispersion.rows.empty()) {
    html << "<h2>Success by dispersion</h2>\n<p>Soft landings of the dispersed cases per "
            "atmosphere table and per "
            "third of each scaled parameter (the thirds split the cases by the parameter's "
            "value).</p>\n"
         << s.by_dispersion.HtmlTable() << "\n";
  }
  if (!s.worst.rows.empty()) {
    html << "<h2>Worst failed flights</h2>\n<p>Up to three per contender: flights that never "
            "touched down first, "
            "then the hardest touchdowns. <code>titanrl evaluate --trajectories</code> writes "
            "every flight's "
            "trajectory.</p>\n"
         << s.worst.HtmlTable() << "\n";
  }
  html << "<h2>Distributions</h2>\n";
  for (const auto& [title, t] : s.details)
    html << "<h3>" << Html(title) << "</h3>\n" << t.HtmlTable() << "\n";
  html << "<h2>What the numbers mean</h2>\n"
       << s.glossary.HtmlTable() << "\n<h2>Performance</h2>\n"
       << s.performance.HtmlTable() << "\n<h2>Inputs</h2>\n<ul>";
  {
    std::istringstream lines(s.inputs);
    for (std::string line; std::getline(lines, line);)
      html << "<li>" << md_inline(line.substr(2)) << "</li>";
  }
  html << "</ul>\n<details><summary>Configuration (TOML)</summary><pre>" << Html(c.config_toml)
       << "</pre></details>\n</body></html>\n";

  return html.str();
}

bool Ran(const EvaluationResult& r, const char* contender) {
  return std::find(r.contenders_run.begin(), r.contenders_run.end(), contender) !=
         r.contenders_run.end();
}

// The compute cost per flight of each contender that flew.
nlohmann::json ComputeSummary(const EvaluationResult& r) {
  auto has = [&](const char* name) { return Ran(r, name); };
  nlohmann::json compute = nlohmann::json::object();
  if (has("policy")) {
    long policy_flights = 0;
    for (const auto& f : r.flights) policy_flights += f.contender == Contender::kPolicy ? 1 : 0;
    compute["policy"] = {
        {"inference_us_per_action", r.inference_us_per_action},
        {"actions_per_flight",
         policy_flights > 0 ? static_cast<double>(r.policy_actions) / policy_flights : 0.0},
        {"wall_s", r.policy_wall_s}};
  }
  if (has("replanning")) {
    std::vector<double> per_flight, walls, flight_max;
    long failed = 0, flights_with_failures = 0, unconverged = 0;
    for (const auto& f : r.flights) {
      if (f.contender != Contender::kReplanning) continue;
      per_flight.push_back(static_cast<double>(f.replans));
      walls.insert(walls.end(), f.replan_wall_s.begin(), f.replan_wall_s.end());
      if (!f.replan_wall_s.empty())
        flight_max.push_back(*std::max_element(f.replan_wall_s.begin(), f.replan_wall_s.end()));
      failed += f.failed_replans;
      unconverged += f.unconverged_replans;
      flights_with_failures += f.failed_replans > 0 ? 1 : 0;
    }
    compute["replanning"] = {{"replans_per_flight", Spread(per_flight)},
                             {"replan_wall_s", Spread(walls)},
                             {"slowest_replan_per_flight_s", Spread(flight_max)},
                             {"failed_replans", failed},
                             {"flights_with_failed_replans", flights_with_failures},
                             {"unconverged_replans", unconverged},
                             {"wall_s", r.replanning_wall_s}};
  }
  if (has("baseline")) compute["baseline"] = {{"wall_s", r.baseline_wall_s}};
  if (has("oracle")) compute["oracle"] = {{"wall_s", r.oracle_wall_s}};
  return compute;
}

// Against the oracle, per scenario: which cases can land softly at all, and each contender's
// success over those and heat-load regret (contender / oracle - 1) where both landed softly.
nlohmann::json OracleSummary(const EvaluationResult& r) {
  nlohmann::json oracle = nlohmann::json::object();
  for (const std::string& scenario : ScenarioNames()) {
    std::map<long, const FlightRecord*> truth;
    for (const auto& f : r.flights) {
      if (f.contender == Contender::kOracle && ToString(f.flight_case.scenario) == scenario)
        truth[f.flight_case.index] = &f;
    }
    if (truth.empty()) continue;
    long landable = 0;
    std::vector<double> oracle_heat;
    for (const auto& [index, f] : truth) {
      if (!f->success) continue;
      ++landable;
      oracle_heat.push_back(f->heat_load);
    }
    nlohmann::json o = {
        {"cases", truth.size()},
        {"landable_cases", landable},
        {"landable_rate", static_cast<double>(landable) / static_cast<double>(truth.size())},
        {"heat_load", Spread(oracle_heat)}};
    nlohmann::json per = nlohmann::json::object();
    for (const std::string& contender : r.contenders_run) {
      if (contender == "oracle") continue;
      long flown = 0, successes = 0, on_landable = 0, successes_on_landable = 0;
      std::vector<double> regret;
      for (const auto& f : r.flights) {
        if (ToString(f.contender) != contender || ToString(f.flight_case.scenario) != scenario)
          continue;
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
      per[contender] = {
          {"flights", flown},
          {"success_rate", flown > 0 ? static_cast<double>(successes) / flown : 0.0},
          {"landable_flights", on_landable},
          {"successes_on_landable", successes_on_landable},
          {"success_rate_over_landable",
           on_landable > 0
               ? nlohmann::json(static_cast<double>(successes_on_landable) / on_landable)
               : nlohmann::json(nullptr)},
          {"heat_regret", Spread(regret)}};
    }
    o["contenders"] = per;
    oracle[scenario] = o;
  }
  return oracle;
}

}  // namespace

namespace {
// A section's keys as its Serialize list names them, into a JSON object.
struct JsonKeys {
  nlohmann::json* out;
  template <typename T>
  void operator()(const char* key, T* value) {
    (*out)[key] = *value;
  }
};
}  // namespace

nlohmann::json EvaluationSummary(const ReportContext& c, const EvaluationResult& r) {
  nlohmann::json j;
  nlohmann::json metadata = r.policy_metadata;
  if (metadata.is_object()) metadata.erase("config_toml");
  j["inputs"] = {{"policy", c.policy_path},
                 {"baseline", c.baseline_path},
                 {"config_source", c.config_source},
                 {"scenarios", c.scenarios},
                 {"dispersed_cases", c.dispersed},
                 {"only_cases", c.only_cases},
                 {"seed", c.seed},
                 {"command", c.command_line},
                 {"threads", c.threads}};
  const DispersionOptions& d = c.dispersions;
  const FlightCase& n = c.nominal_case;
  j["inputs"]["dispersions"] = {
      {"atmosphere_tables", {{"distribution", "uniform choice"}, {"values", d.atmosphere_tables}}},
      {"density_scale",
       {{"distribution", "uniform"}, {"low", d.density_scale_min}, {"high", d.density_scale_max}}},
      {"mass_kg",
       {{"distribution", "uniform"},
        {"low", n.mass_kg * (1.0 - d.mass_spread)},
        {"high", n.mass_kg * (1.0 + d.mass_spread)}}},
      {"cd0",
       {{"distribution", "uniform"},
        {"low", n.cd0 * (1.0 - d.cd0_spread)},
        {"high", n.cd0 * (1.0 + d.cd0_spread)}}},
      {"initial_altitude_km",
       {{"distribution", "uniform"},
        {"low", n.initial_altitude_km - d.initial_altitude_spread_km},
        {"high", n.initial_altitude_km + d.initial_altitude_spread_km}}},
      {"along_track_scale",
       {{"distribution", "uniform"},
        {"low", 1.0 - d.along_track_speed_spread},
        {"high", 1.0 + d.along_track_speed_spread}}}};
  nlohmann::json families = nlohmann::json::object();
  for (const auto& [name, family] : c.stress_families) {
    nlohmann::json keys = nlohmann::json::object();
    JsonKeys writer{&keys};
    StressFamily copy = family;
    copy.Serialize(writer);
    families[name] = keys;
  }
  j["inputs"]["stress_families"] = families;
  if (!c.robustness.is_null()) j["robustness"] = c.robustness;
  j["inputs"]["target"] = c.target.enabled
                              ? nlohmann::json{{"downrange_km", c.target.downrange_km},
                                               {"tolerance_m", c.target.tolerance_m},
                                               {"plan_tolerance_m", c.target.plan_tolerance_m}}
                              : nlohmann::json(nullptr);
  j["success_limits"] = {{"max_vertical_speed_ms", c.touchdown.max_vertical_speed_ms},
                         {"max_horizontal_speed_ms", c.touchdown.max_horizontal_speed_ms}};
  j["versions"] = {{"titanrl", TITANRL_VERSION},
                   {"git_commit", TITANRL_GIT_COMMIT},
                   {"libtorch", Policy::LibtorchVersion()},
                   {"sundials", SUNDIALS_VERSION},
                   {"generated", Timestamp()}};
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
  j["compute"] = ComputeSummary(r);
  if (Ran(r, "oracle")) j["oracle"] = OracleSummary(r);
  nlohmann::json nominal = nlohmann::json::object();
  for (const auto& f : r.flights) {
    if (f.flight_case.scenario != Scenario::kNominal) continue;
    nlohmann::json n;
    n["outcome"] = ToString(f.outcome);
    n["success"] = f.success;
    for (const MetricInfo& m : FlightMetrics()) n[m.name] = MetricValue(f, m.name);
    if (f.contender == Contender::kPolicy) n["episode_return"] = f.episode_return;
    nominal[ToString(f.contender)] = n;
  }
  j["nominal"] = nominal;
  j["files"] = {"report.html", "report.md", "summary.json", "flights.csv"};
  return j;
}

// "87 soft, 13 hard, 1 out of bounds": the outcome counts of an aggregate
nlohmann::json RobustnessCurves(const std::vector<std::pair<double, EvaluationResult>>& runs) {
  nlohmann::json curves = nlohmann::json::object();
  for (const auto& [level, result] : runs) {
    std::map<std::pair<std::string, std::string>, std::pair<long, long>> counts;  // soft, flown
    for (const FlightRecord& f : result.flights) {
      if (!IsStressFamily(f.flight_case.scenario)) continue;
      auto& [soft, flown] = counts[{ToString(f.flight_case.scenario), ToString(f.contender)}];
      soft += f.success ? 1 : 0;
      ++flown;
    }
    for (const auto& [key, count] : counts) {
      const auto& [family, contender] = key;
      nlohmann::json& curve = curves[family];
      if (!curve.contains("levels") || curve["levels"].back() != level)
        curve["levels"].push_back(level);
      const auto [low, high] = WilsonInterval(count.first, count.second);
      curve["contenders"][contender].push_back(
          {{"level", level},
           {"flights", count.second},
           {"successes", count.first},
           {"success_rate", static_cast<double>(count.first) / static_cast<double>(count.second)},
           {"wilson_low", low},
           {"wilson_high", high}});
    }
  }
  return curves;
}

std::string Outcomes(const nlohmann::json& outcomes) {
  std::string text;
  for (const auto& [outcome, count] : outcomes.items()) {
    std::string name = outcome == "touchdown_soft"   ? "soft"
                       : outcome == "touchdown_hard" ? "hard"
                                                     : outcome;
    std::replace(name.begin(), name.end(), '_', ' ');
    text += (text.empty() ? "" : ", ") + std::to_string(count.get<long>()) + " " + name;
  }
  return text;
}

nlohmann::json WriteEvaluationReport(const ReportContext& c, const EvaluationResult& r) {
  namespace fs = std::filesystem;
  StagedDirectory out(c.out_dir, "evaluate", "--out");
  const std::string& stage = out.path();
  fs::create_directories(stage + "/plots");
  nlohmann::json summary = EvaluationSummary(c, r);
  report::Sections sections = report::BuildSections(c, r, summary);
  sections.figures = report::WriteReportFigures(stage, c, r, &summary);
  summary["plots"] = nlohmann::json::array();
  for (const auto& p : sections.figures) summary["plots"].push_back(p.first);
  WriteTextAtomic(stage + "/report.md", MarkdownReport(sections, c));
  WriteTextAtomic(stage + "/report.html", HtmlReport(sections, c, stage));
  WriteJson(stage + "/summary.json", summary);
  report::WriteFlightsCsv(stage + "/flights.csv", r);
  report::WriteReplansCsv(stage + "/replans.csv", r);
  if (c.write_trajectories) {
    fs::create_directories(stage + "/trajectories");
    for (const auto& f : r.flights) {
      if (f.trajectory.empty()) continue;
      WriteTrajectoryCsv(stage + "/trajectories/" + ToString(f.contender) + "_" +
                             ToString(f.flight_case.scenario) + "_" +
                             std::to_string(f.flight_case.index) + ".csv",
                         f.trajectory);
    }
  }
  out.Commit();
  return summary;
}

}  // namespace titanrl
