#include "app/sweep_report.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <iomanip>
#include <map>
#include <sstream>

#include "eval/flight_outputs.h"
#include "util/csv.h"
#include "util/error.h"
#include "util/files.h"
#include "util/html.h"
#include "util/plot.h"

namespace titanrl {

namespace fs = std::filesystem;

double JsonNumber(const nlohmann::json& j) {
  return j.is_number() ? j.get<double>() : std::nan("");
}

const std::vector<std::string>& TrialColumns() {
  static const std::vector<std::string> columns{"configuration",
                                                "overrides",
                                                "seed",
                                                "status",
                                                "error",
                                                "episodes",
                                                "environment_steps",
                                                "gradient_updates",
                                                "training_wall_s",
                                                "stop_reason",
                                                "time_to_threshold_s",
                                                "threshold_episode",
                                                "threshold_member",
                                                "policy",
                                                "policy_episode",
                                                "nominal_soft",
                                                "nominal_touchdown_vertical_ms",
                                                "nominal_touchdown_horizontal_ms",
                                                "nominal_heat_load",
                                                "nominal_heat_ratio",
                                                "dispersed_cases",
                                                "dispersed_success",
                                                "dispersed_success_ci95_low",
                                                "dispersed_success_ci95_high",
                                                "dispersed_touchdown_vertical_ms_mean",
                                                "dispersed_touchdown_vertical_ms_p95",
                                                "dispersed_touchdown_horizontal_ms_mean",
                                                "dispersed_touchdown_horizontal_ms_p95",
                                                "dispersed_heat_ratio",
                                                "baseline_dispersed_success",
                                                "evaluation_wall_s",
                                                "trial_wall_s",
                                                "run_dir"};
  return columns;
}

std::string TrialRecordProblem(const nlohmann::json& record, const std::string& configuration,
                               std::uint64_t seed) {
  if (!record.is_object()) return "it is not a JSON object";
  // the kind of each column's value in a finished record (Sweep::Record writes them)
  static const std::vector<std::string> kText{"configuration", "overrides", "status",
                                              "stop_reason", "policy", "run_dir"};
  static const std::vector<std::string> kNumberOrNull{
      "time_to_threshold_s", "threshold_episode", "threshold_member", "policy_episode",
      "nominal_touchdown_vertical_ms", "nominal_touchdown_horizontal_ms", "nominal_heat_load",
      "nominal_heat_ratio", "dispersed_touchdown_vertical_ms_mean",
      "dispersed_touchdown_vertical_ms_p95", "dispersed_touchdown_horizontal_ms_mean",
      "dispersed_touchdown_horizontal_ms_p95", "dispersed_heat_ratio"};
  auto in = [](const std::vector<std::string>& list, const std::string& key) {
    return std::find(list.begin(), list.end(), key) != list.end();
  };
  for (const std::string& key : TrialColumns()) {
    if (key == "error") continue;
    if (!record.contains(key)) return "it has no \"" + key + "\"";
    const nlohmann::json& v = record[key];
    const bool ok = in(kText, key)          ? v.is_string()
                    : key == "nominal_soft" ? v.is_boolean()
                    : in(kNumberOrNull, key) ? v.is_number() || v.is_null()
                                             : v.is_number();
    if (!ok) return "its \"" + key + "\" is " + v.dump().substr(0, 60) + ", of the wrong kind";
  }
  if (record["status"] != "finished") return "its status is not \"finished\"";
  if (record["configuration"] != configuration || !record["seed"].is_number_unsigned() ||
      record["seed"].get<std::uint64_t>() != seed) {
    return "it is the record of another trial";
  }
  return "";
}

std::string CsvCell(const nlohmann::json& value) {
  std::string text;
  if (value.is_null()) return "";
  if (value.is_string()) {
    text = value.get<std::string>();
  } else if (value.is_boolean()) {
    text = value.get<bool>() ? "true" : "false";
  } else if (value.is_number_float()) {
    std::ostringstream out;
    out << std::setprecision(10) << value.get<double>();
    text = out.str();
  } else {
    text = value.dump();
  }
  if (text.find_first_of(",\"\n\r") != std::string::npos) {
    std::string quoted = "\"";
    for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
    return quoted + "\"";
  }
  return text;
}

namespace {

// The summary.csv metrics: statistics over a configuration's finished seeds.
const std::vector<std::string>& SummaryMetrics() {
  static const std::vector<std::string> metrics{"dispersed_success",
                                                "nominal_heat_ratio",
                                                "dispersed_heat_ratio",
                                                "time_to_threshold_s",
                                                "training_wall_s",
                                                "episodes",
                                                "nominal_touchdown_vertical_ms",
                                                "nominal_touchdown_horizontal_ms",
                                                "dispersed_touchdown_vertical_ms_p95",
                                                "dispersed_touchdown_horizontal_ms_p95"};
  return metrics;
}

struct Stats {
  long n = 0;
  double mean = std::nan(""), std = std::nan(""), min = std::nan(""), max = std::nan("");
};

Stats StatsOf(const std::vector<double>& values) {
  Stats s;
  std::vector<double> v;
  for (double x : values) {
    if (std::isfinite(x)) v.push_back(x);
  }
  s.n = static_cast<long>(v.size());
  if (v.empty()) return s;
  double sum = 0.0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  if (v.size() > 1) {
    double sq = 0.0;
    for (double x : v) sq += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(sq / (v.size() - 1));
  }
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  return s;
}

// A configuration's finished seeds and the statistics of SummaryMetrics over them.
struct ConfigurationStats {
  const SweepConfiguration* configuration;
  std::vector<const nlohmann::json*> trials;
  std::map<std::string, Stats> stats;
  long reached = 0, nominal_soft = 0;
};

std::vector<ConfigurationStats> Statistics(const SweepSpec& spec,
                                           const std::vector<nlohmann::json>& records) {
  std::vector<ConfigurationStats> per;
  for (const SweepConfiguration& c : spec.configurations) {
    ConfigurationStats s{&c, {}, {}, 0, 0};
    for (const nlohmann::json& r : records) {
      if (r["configuration"] == c.name) s.trials.push_back(&r);
    }
    for (const std::string& m : SummaryMetrics()) {
      std::vector<double> values;
      for (const nlohmann::json* r : s.trials) values.push_back(JsonNumber((*r)[m]));
      s.stats[m] = StatsOf(values);
    }
    for (const nlohmann::json* r : s.trials) {
      s.reached += (*r)["time_to_threshold_s"].is_number() ? 1 : 0;
      s.nominal_soft += (*r)["nominal_soft"].get<bool>() ? 1 : 0;
    }
    per.push_back(s);
  }
  return per;
}

// summary.csv: per configuration, statistics over its seeds
std::string SummaryCsv(const std::vector<ConfigurationStats>& per) {
  auto num = [](double v) {
    if (!std::isfinite(v)) return std::string();
    std::ostringstream out;
    out << std::setprecision(8) << v;
    return out.str();
  };
  std::ostringstream csv;
  csv << "configuration,overrides,seeds,nominal_soft,threshold_reached";
  for (const std::string& m : SummaryMetrics())
    csv << "," << m << "_mean," << m << "_std," << m << "_min," << m << "_max";
  csv << "\n";
  for (const ConfigurationStats& s : per) {
    csv << s.configuration->name << "," << CsvCell(s.configuration->OverridesText()) << ","
        << s.trials.size() << "," << s.nominal_soft << "," << s.reached;
    for (const std::string& m : SummaryMetrics()) {
      const Stats& st = s.stats.at(m);
      csv << "," << num(st.mean) << "," << num(st.std) << "," << num(st.min) << "," << num(st.max);
    }
    csv << "\n";
  }
  return csv.str();
}

// The best configuration: the highest mean dispersed success, then the lowest heat ratio.
const ConfigurationStats& Best(const std::vector<ConfigurationStats>& per) {
  const ConfigurationStats* best = &per.front();
  for (const ConfigurationStats& s : per) {
    const double a = s.stats.at("dispersed_success").mean,
                 b = best->stats.at("dispersed_success").mean;
    const double ha = s.stats.at("nominal_heat_ratio").mean,
                 hb = best->stats.at("nominal_heat_ratio").mean;
    if (a > b + 1e-12 || (std::fabs(a - b) <= 1e-12 && ha < hb)) best = &s;
  }
  return *best;
}

// Success against heat ratio, and the learning curves of every trial: {caption, base64 PNG}.
std::vector<std::pair<std::string, std::string>> Figures(const std::vector<ConfigurationStats>& per,
                                                         const std::string& out) {
  std::vector<std::pair<std::string, std::string>> images;  // caption, base64 PNG
  if (GnuplotAvailable()) {
    Figure scatter;
    scatter.width_px = 1000;
    scatter.height_px = 650;
    PlotPanel panel;
    panel.title = "Dispersed success against nominal heat load (one point per seed)";
    panel.x_label = "nominal heat load / the optimal baseline's";
    panel.y_label = "soft landings of the dispersed cases, %";
    Figure curves;
    curves.width_px = 1000;
    curves.height_px = 650;
    PlotPanel learning;
    learning.title = "Learning curves: average episode reward of every seed";
    learning.x_label = "episode";
    learning.y_label = "average reward";
    int colour = 1;
    for (const ConfigurationStats& s : per) {
      PlotSeries points;
      points.title = s.configuration->name;
      points.style = "points pt 7 ps 1.6 lc " + std::to_string(colour);
      bool first = true;
      for (const nlohmann::json* r : s.trials) {
        const double x = JsonNumber((*r)["nominal_heat_ratio"]);
        if (std::isfinite(x)) {
          points.x.push_back(x);
          points.y.push_back(100.0 * JsonNumber((*r)["dispersed_success"]));
        }
        const auto m =
            ReadCsvNumbers(out + "/" + (*r)["run_dir"].get<std::string>() + "/metrics.csv",
                           {"episode", "average_reward"});
        if (m[0].empty()) continue;
        PlotSeries curve{first ? s.configuration->name : "", m[0], m[1], false,
                         "lines lw 1.5 lc " + std::to_string(colour)};
        learning.series.push_back(curve);
        first = false;
      }
      panel.series.push_back(points);
      ++colour;
    }
    scatter.panels.push_back(panel);
    curves.panels.push_back(learning);
    for (const auto& [figure, caption] :
         {std::pair<const Figure*, std::string>{
              &scatter,
              "Each point is one seed's policy on the trial's evaluation: "
              "right is hotter, up is more robust."},
          {&curves,
           "Average episode reward against episode, every seed of every configuration (colour: "
           "configuration)."}}) {
      const std::string path = TemporarySibling(out + "/.titanrl-plot") + ".png";
      try {
        WriteFigure(path, *figure);
        images.push_back({caption, Base64(ReadTextFile(path, "plot"))});
      } catch (const std::exception& e) {
        spdlog::warn("sweep report: a figure failed ({})", e.what());
      }
      std::error_code ec;
      fs::remove(path, ec);
    }
  }

  return images;
}

std::string Percent(double v) {
  return std::isfinite(v) ? Fixed(100.0 * v, 1) + " %" : std::string("n/a");
}
std::string FixedOrNa(double v, int digits) {
  return std::isfinite(v) ? Fixed(v, digits) : std::string("n/a");
}

// "mean &plusmn; std (min to max)" of a statistic, each number by `format`.
std::string Spread(const Stats& st, const std::function<std::string(double)>& format) {
  if (st.n == 0) return "n/a";
  std::string text = format(st.mean);
  if (st.n > 1)
    text += " &plusmn; " + format(st.std) + " (" + format(st.min) + " to " + format(st.max) + ")";
  return text;
}

void HtmlHead(std::ostream& html, const SweepSpec& spec, int ranks, double wall_s) {
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>titanrl sweep report</title>"
       << kReportStyle << "</head><body>\n"
       << "<h1>titanrl sweep report</h1>\n<p>Sweep <code>" << Html(spec.source)
       << "</code> on <code>" << Html(spec.base_config) << "</code>: " << spec.configurations.size()
       << " configuration(s) x " << spec.seeds.size() << " seed(s); training budget "
       << (spec.budget_episodes > 0 ? std::to_string(spec.budget_episodes) + " episodes"
                                    : std::string())
       << (spec.budget_episodes > 0 && spec.budget_wall_s > 0 ? " or " : "")
       << (spec.budget_wall_s > 0 ? Fixed(spec.budget_wall_s, 0) + " s" : std::string())
       << " per trial; each "
       << "trial's "
       << (spec.policy == "best" ? "best_policy.pt (the training's selection)" : "final policy.pt")
       << " flies the nominal case and " << spec.evaluation_cases
       << " dispersed cases (evaluation seed " << spec.evaluation_seed
       << ") beside the optimal-control baseline <code>" << Html(spec.baseline)
       << "</code>; a landing is soft within the config's evaluation.max_vertical_speed_ms and "
       << "max_horizontal_speed_ms. Time to threshold: the training time of the "
       << "first checkpoint whose nominal flight landed softly within "
       << Fixed(spec.threshold_heat_ratio, 2)
       << "x the baseline's nominal heat load and whose selection cases (the training's own "
          "stream, not these) "
       << "landed softly in at least " << Fixed(100.0 * spec.threshold_success, 0)
       << " %. Wall time of this run: " << Fixed(wall_s, 0) << " s on " << ranks
       << " MPI rank(s).</p>\n";
}

void HtmlBest(std::ostream& html, const ConfigurationStats& s) {
  const ConfigurationStats* best = &s;
  auto pct = Percent;
  auto fixed = FixedOrNa;
  html
      << "<h2>Best configuration: " << Html(best->configuration->name) << "</h2>\n<p>"
      << (best->configuration->OverridesText().empty()
              ? "the base config"
              : "<code>" + Html(best->configuration->OverridesText()) + "</code>")
      << ": the highest mean dispersed success (ties: the lower heat "
         "ratio).</p>\n<table><tr><th>seed</th>"
      << "<th>dispersed success (95 % CI)</th><th>nominal</th><th>nominal heat / baseline</th>"
      << "<th>time to threshold, s</th><th>training, s</th><th>episodes</th><th>policy</th></tr>\n";
  for (const nlohmann::json* r : best->trials) {
    html << "<tr><td>" << (*r)["seed"].get<std::uint64_t>() << "</td><td>"
         << pct(JsonNumber((*r)["dispersed_success"])) << " ("
         << pct(JsonNumber((*r)["dispersed_success_ci95_low"])) << " to "
         << pct(JsonNumber((*r)["dispersed_success_ci95_high"])) << ")</td><td>"
         << ((*r)["nominal_soft"].get<bool>() ? "soft" : "hard") << " ("
         << fixed(JsonNumber((*r)["nominal_touchdown_vertical_ms"]), 3) << " / "
         << fixed(JsonNumber((*r)["nominal_touchdown_horizontal_ms"]), 3) << " m/s)</td><td>"
         << fixed(JsonNumber((*r)["nominal_heat_ratio"]), 3) << "</td><td>"
         << ((*r)["time_to_threshold_s"].is_number()
                 ? Fixed((*r)["time_to_threshold_s"].get<double>(), 0)
                 : std::string("not reached"))
         << "</td><td>" << fixed(JsonNumber((*r)["training_wall_s"]), 0) << "</td><td>"
         << (*r)["episodes"].dump() << "</td><td>" << Html((*r)["run_dir"].get<std::string>())
         << "/" << Html((*r)["policy"].get<std::string>()) << " (episode "
         << (*r)["policy_episode"].dump() << ")</td></tr>\n";
  }
  html << "</table>\n";
}

void HtmlConfigurations(std::ostream& html, const std::vector<ConfigurationStats>& per) {
  auto pct_plain = [](double v) { return Fixed(100.0 * v, 1); };
  auto ratio = [](double v) { return Fixed(v, 3); };
  auto seconds = [](double v) { return Fixed(v, 0); };
  auto spread = Spread;
  html << "<h2>Configurations</h2>\n<p>Mean &plusmn; standard deviation (min to max) over the "
          "seeds.</p>\n"
       << "<table><tr><th>configuration</th><th>overrides</th><th>seeds</th><th>dispersed success, "
          "%</th>"
       << "<th>nominal soft</th><th>nominal heat / baseline</th><th>dispersed heat / baseline</th>"
       << "<th>threshold reached</th><th>time to threshold, s</th><th>training, s</th></tr>\n";
  for (const ConfigurationStats& s : per) {
    html << "<tr><td>" << Html(s.configuration->name) << "</td><td>"
         << Html(s.configuration->OverridesText().empty() ? "(base config)"
                                                          : s.configuration->OverridesText())
         << "</td><td>" << s.trials.size() << "</td><td>"
         << spread(s.stats.at("dispersed_success"), pct_plain) << "</td><td>" << s.nominal_soft
         << " of " << s.trials.size() << "</td><td>"
         << spread(s.stats.at("nominal_heat_ratio"), ratio) << "</td><td>"
         << spread(s.stats.at("dispersed_heat_ratio"), ratio) << "</td><td>" << s.reached << " of "
         << s.trials.size() << "</td><td>" << spread(s.stats.at("time_to_threshold_s"), seconds)
         << "</td><td>" << spread(s.stats.at("training_wall_s"), seconds) << "</td></tr>\n";
  }
}

void HtmlTrials(std::ostream& html, const std::vector<nlohmann::json>& records) {
  auto pct = Percent;
  auto fixed = FixedOrNa;
  html << "</table>\n<h2>Trials</h2>\n<table><tr><th>configuration</th><th>seed</th><th>episodes</"
          "th>"
       << "<th>dispersed success</th><th>nominal down / along, m/s</th><th>nominal heat / "
          "baseline</th>"
       << "<th>dispersed p95 down / along, m/s</th><th>time to threshold, "
          "s</th><th>upd/s</th><th>steps/s</th></tr>\n";
  for (const nlohmann::json& r : records) {
    const double train_s = JsonNumber(r["training_wall_s"]);
    html << "<tr><td>" << Html(r["configuration"].get<std::string>()) << "</td><td>"
         << r["seed"].dump() << "</td><td>" << r["episodes"].dump() << "</td><td>"
         << pct(JsonNumber(r["dispersed_success"])) << "</td><td>"
         << fixed(JsonNumber(r["nominal_touchdown_vertical_ms"]), 3) << " / "
         << fixed(JsonNumber(r["nominal_touchdown_horizontal_ms"]), 3) << "</td><td>"
         << fixed(JsonNumber(r["nominal_heat_ratio"]), 3) << "</td><td>"
         << fixed(JsonNumber(r["dispersed_touchdown_vertical_ms_p95"]), 3) << " / "
         << fixed(JsonNumber(r["dispersed_touchdown_horizontal_ms_p95"]), 3) << "</td><td>"
         << (r["time_to_threshold_s"].is_number() ? Fixed(r["time_to_threshold_s"].get<double>(), 0)
                                                  : std::string("not reached"))
         << "</td><td>" << fixed(JsonNumber(r["gradient_updates"]) / train_s, 0) << "</td><td>"
         << fixed(JsonNumber(r["environment_steps"]) / train_s, 0) << "</td></tr>\n";
  }
  html << "</table>\n";
}

}  // namespace

void WriteSweepReport(const SweepSpec& spec, const std::string& out,
                      const std::vector<nlohmann::json>& records, int ranks, double wall_s) {
  const std::vector<ConfigurationStats> per = Statistics(spec, records);
  const std::vector<std::pair<std::string, std::string>> images = Figures(per, out);
  std::ostringstream html;
  HtmlHead(html, spec, ranks, wall_s);
  HtmlBest(html, Best(per));
  for (const auto& [caption, data] : images) {
    html << "<figure><img alt=\"" << Html(caption) << "\" src=\"data:image/png;base64," << data
         << "\"><figcaption>" << Html(caption) << "</figcaption></figure>\n";
  }
  if (images.empty()) html << "<p>No figures: gnuplot is not installed.</p>\n";
  HtmlConfigurations(html, per);
  HtmlTrials(html, records);
  html << "<p>Every trial's numbers are in trials.csv, the statistics in summary.csv; each trial's "
          "run "
       << "directory, evaluation report and log are under trials/.</p>\n<details><summary>Sweep "
          "file</summary><pre>"
       << Html(ReadTextFile(out + "/sweep.toml", "sweep file"))
       << "</pre></details>\n</body></html>\n";
  WriteTextAtomic(out + "/summary.csv", SummaryCsv(per));
  WriteTextAtomic(out + "/report.html", html.str());
}

}  // namespace titanrl
