#include <algorithm>
#include <cmath>
#include <sstream>

#include "eval/flight_outputs.h"
#include "eval/report_parts.h"

namespace titanrl {
namespace report {

namespace {

// The contenders that flew a scenario, in ContenderNames() order.
std::vector<std::string> FlownContenders(const nlohmann::json& scenario) {
  std::vector<std::string> flown;
  for (const std::string& contender : ContenderNames()) {
    if (scenario.contains(contender)) flown.push_back(contender);
  }
  return flown;
}

std::string ScenarioTitle(const std::string& scenario, long flights) {
  return scenario + " (" + Grouped(static_cast<double>(flights), 0) +
         (scenario == "nominal" ? (flights == 1 ? " flight)" : " flights)")
                                : (flights == 1 ? " case)" : " cases)"));
}

// What heat loads are compared with: the oracle's where it flew the scenario, else the nominal
// optimum (the plan flown in the nominal case); null when neither was flown.
struct HeatReference {
  const nlohmann::json* aggregate = nullptr;
  std::string label;
};
HeatReference HeatReferenceOf(const nlohmann::json& agg, const std::string& scenario) {
  if (agg[scenario].contains("oracle")) return {&agg[scenario]["oracle"], "oracle"};
  if (agg.contains("nominal") && agg["nominal"].contains("baseline"))
    return {&agg["nominal"]["baseline"], "nominal optimum"};
  return {};
}

// One table per scenario: a row per quantity, a column per contender (narrow enough for a
// phone-width page whatever the number of contenders).
std::vector<std::pair<std::string, Table>> HeadlineTables(const nlohmann::json& agg,
                                                          const TouchdownLimits& limits) {
  std::vector<std::pair<std::string, Table>> tables;
  for (const std::string& scenario : ScenarioNames()) {
    if (!agg.contains(scenario)) continue;
    const nlohmann::json& by_contender = agg[scenario];
    const std::vector<std::string> flown = FlownContenders(by_contender);
    Table t;
    t.header = {"quantity"};
    for (const std::string& contender : flown) t.header.push_back(ContenderTitle(contender));
    auto row = [&](const std::string& quantity, auto cell) {
      std::vector<std::string> r{quantity};
      for (const std::string& contender : flown) r.push_back(cell(by_contender[contender]));
      t.rows.push_back(r);
    };
    row("soft landings (95 % CI)", [](const nlohmann::json& g) {
      // one deterministic flight has no interval
      if (g["flights"].get<long>() <= 1) return Percent(g["success_rate"].get<double>());
      auto bound = [&](int k) { return Fixed(100.0 * g["success_rate_ci95"][k].get<double>(), 1); };
      return Percent(g["success_rate"].get<double>()) + " (" + bound(0) + "-" + bound(1) + " %)";
    });
    row("how the flights ended", [](const nlohmann::json& g) { return Outcomes(g["outcomes"]); });
    // touchdown speeds: the mean, and the spread where there is one
    auto speed = [](const char* metric, double limit) {
      return [metric, limit](const nlohmann::json& g) {
        const nlohmann::json& m = g["metrics"][metric];
        auto shown = [&](const char* statistic) {
          return FixedBeside(Statistic(m, statistic), limit, 3);
        };
        if (m["flights"].get<long>() <= 1) return shown("mean");
        return shown("mean") + " / " + shown("p95") + " / " + shown("max");
      };
    };
    row("touchdown vertical speed, m/s (mean / p95 / max)",
        speed("touchdown_vertical_ms", limits.max_vertical_speed_ms));
    row("touchdown horizontal speed, m/s (mean / p95 / max)",
        speed("touchdown_horizontal_ms", limits.max_horizontal_speed_ms));
    const HeatReference reference = HeatReferenceOf(agg, scenario);
    row("heat load, mean", [&](const nlohmann::json& g) {
      const double heat = Statistic(g["metrics"]["heat_load"], "mean");
      if (!reference.aggregate || &g == reference.aggregate) return Num(heat);
      const double reference_heat =
          Statistic((*reference.aggregate)["metrics"]["heat_load"], "mean");
      return Num(heat) + " (" + Fixed(heat / std::max(1e-300, reference_heat), 3) + " x " +
             reference.label + ")";
    });
    row("mean heating rate, mean", [](const nlohmann::json& g) {
      return Num(Statistic(g["metrics"]["mean_heating_rate"], "mean"));
    });
    // the start, in a low orbit inside the atmosphere, is every flight's heating peak: these
    // are the peaks that tell contenders apart
    row("peak heating rate after the first 10 min, mean", [](const nlohmann::json& g) {
      return Num(Statistic(g["metrics"]["descent_peak_heating_rate"], "mean"));
    });
    row("peak deceleration (g), mean / max", [](const nlohmann::json& g) {
      const nlohmann::json& m = g["metrics"]["peak_deceleration_g"];
      if (m["flights"].get<long>() <= 1) return Num(Statistic(m, "mean"), 3);
      return Num(Statistic(m, "mean"), 3) + " / " + Num(Statistic(m, "max"), 3);
    });
    row("flight time, mean (s)", [](const nlohmann::json& g) {
      return Grouped(Statistic(g["metrics"]["flight_time_s"], "mean"), 0);
    });
    const long flights = by_contender[flown.front()]["flights"].get<long>();
    tables.push_back({ScenarioTitle(scenario, flights), t});
  }
  return tables;
}

std::string Findings(const nlohmann::json& summary, const EvaluationResult& r,
                     const TouchdownLimits& limits) {
  const nlohmann::json& agg = summary["aggregates"];
  // findings in words, from the same numbers
  std::ostringstream findings;
  for (const std::string& scenario : ScenarioNames()) {
    if (!agg.contains(scenario)) continue;
    auto m = [](const nlohmann::json& g, const char* name) {
      return Statistic(g["metrics"][name], "mean");
    };
    const HeatReference reference = HeatReferenceOf(agg, scenario);
    std::string line;
    long cases = 0;
    for (const std::string& contender : ContenderNames()) {
      if (!agg[scenario].contains(contender)) continue;
      const nlohmann::json& g = agg[scenario][contender];
      cases = g["flights"].get<long>();
      line += std::string(line.empty() ? "" : "; ") + "the " + ContenderTitle(contender) +
              " lands softly in " + Percent(g["success_rate"].get<double>()) + " (mean touchdown " +
              FixedBeside(m(g, "touchdown_vertical_ms"), limits.max_vertical_speed_ms, 3) + " / " +
              FixedBeside(m(g, "touchdown_horizontal_ms"), limits.max_horizontal_speed_ms, 3) +
              " m/s down / along, heat load " + Num(m(g, "heat_load"));
      if (reference.aggregate && &g != reference.aggregate) {
        line +=
            ", " +
            Fixed(m(g, "heat_load") / std::max(1e-300, m(*reference.aggregate, "heat_load")), 3) +
            " x the " + reference.label + "'s";
      }
      line += ")";
    }
    findings << "- " << scenario << " (" << cases << (cases == 1 ? " flight" : " cases")
             << "): " << line << ".\n";
  }
  if (summary.contains("oracle")) {
    for (const auto& [scenario, o] : summary["oracle"].items()) {
      findings << "- Oracle, " << scenario << ": " << o["landable_cases"].get<long>() << " of "
               << o["cases"].get<long>()
               << " cases can land softly with their own true model known.";
      for (const auto& [contender, g] : o["contenders"].items()) {
        findings << " The " << ContenderTitle(contender) << " lands "
                 << (g["success_rate_over_landable"].is_number()
                         ? Percent(g["success_rate_over_landable"].get<double>())
                         : std::string("-"))
                 << " of those";
        if (g["heat_regret"]["mean"].is_number()) {
          findings << " with " << Percent(g["heat_regret"]["mean"].get<double>())
                   << " more heat load than the oracle (mean)";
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
             << " of its training. A training's best_policy.pt is the checkpoint that flew best on "
                "the nominal "
                "case and the training's own selection cases, a stream disjoint from these "
                "dispersed cases: "
                "the dispersed numbers here are independent evidence, the nominal one is not.\n";
  }
  findings << "- Success is judged on the speeds flown, without tolerance. The baseline is "
              "replayed by the ordinary "
              "simulator, which can differ from the optimizer's own integration by fractions of a "
              "mm/s: an optimum "
              "that sits on a limit can then miss it by that much.\n";
  return findings.str();
}

// Per scenario, every metric of the contenders side by side (mean and p5-p95), with each
// contender's difference from the open-loop plan's mean.
std::vector<std::pair<std::string, Table>> DistributionTables(const nlohmann::json& agg) {
  std::vector<std::pair<std::string, Table>> details;
  for (const std::string& scenario : ScenarioNames()) {
    if (!agg.contains(scenario)) continue;
    const nlohmann::json& by_contender = agg[scenario];
    const std::vector<std::string> flown = FlownContenders(by_contender);
    const bool plan = by_contender.contains("baseline");
    Table t;
    t.header = {"metric", "unit"};
    for (const std::string& contender : flown) {
      t.header.push_back(ContenderTitle(contender) + ": mean (p5 - p95)");
    }
    for (const std::string& contender : flown) {
      if (plan && contender != "baseline") t.header.push_back(contender + " - plan (mean)");
    }
    for (const MetricInfo& m : FlightMetrics()) {
      std::vector<std::string> r{m.name, m.unit};
      for (const std::string& contender : flown) {
        const nlohmann::json& s = by_contender[contender]["metrics"][m.name];
        const bool spread = s["flights"].get<long>() > 1;
        r.push_back(Num(Statistic(s, "mean")) + (spread ? " (" + Num(Statistic(s, "p5")) + " - " +
                                                              Num(Statistic(s, "p95")) + ")"
                                                        : std::string()));
      }
      for (const std::string& contender : flown) {
        if (!plan || contender == "baseline") continue;
        r.push_back(Num(Statistic(by_contender[contender]["metrics"][m.name], "mean") -
                        Statistic(by_contender["baseline"]["metrics"][m.name], "mean")));
      }
      t.rows.push_back(r);
    }
    std::string title = ScenarioTitle(scenario, by_contender[flown.front()]["flights"].get<long>());
    for (const std::string& contender : flown) {
      const nlohmann::json& g = by_contender[contender];
      title += std::string(contender == flown.front() ? ": " : "; ") + ContenderTitle(contender) +
               " " + std::to_string(g["touchdowns"].get<long>()) +
               (g["touchdowns"].get<long>() == 1 ? " touchdown, " : " touchdowns, ") +
               std::to_string(g["successes"].get<long>()) + " soft";
    }
    details.push_back({title, t});
  }
  return details;
}

Table DispersionTable(const nlohmann::json& summary) {
  // success by dispersion: one row per group, one column per contender
  Table by_dispersion;
  const nlohmann::json& bd = summary["by_dispersion"];
  if (!bd.empty()) {
    std::vector<std::string> contenders;
    for (const std::string& contender : ContenderNames()) {
      if (bd.contains(contender)) contenders.push_back(contender);
    }
    by_dispersion.header = {"dispersion", "cases"};
    for (const std::string& contender : contenders)
      by_dispersion.header.push_back(std::string(ContenderTitle(contender)) + ": soft landings");
    const nlohmann::json& first = bd[contenders.front()];
    const std::vector<std::pair<std::string, std::string>> parameters{
        {"atmosphere_table", "atmosphere"},
        {"density_scale", "density scale"},
        {"mass_kg", "mass (kg)"},
        {"cd0", "cD0"}};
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
          row.push_back(std::to_string(h["successes"].get<long>()) + " (" +
                        Percent(h["success_rate"].get<double>()) + ")");
        }
        by_dispersion.rows.push_back(row);
      }
    }
  }
  return by_dispersion;
}

// The dispersions the cases draw from (summary.inputs.dispersions).
Table DispersionsTable(const nlohmann::json& summary) {
  Table t;
  t.header = {"parameter", "distribution", "range"};
  if (!summary["inputs"].contains("dispersions")) return t;
  for (const auto& [name, d] : summary["inputs"]["dispersions"].items()) {
    std::string range;
    if (d.contains("values")) {
      for (const auto& v : d["values"]) range += (range.empty() ? "" : ", ") + v.get<std::string>();
    } else {
      range = Num(d["low"].get<double>(), 6) + " to " + Num(d["high"].get<double>(), 6);
    }
    t.rows.push_back({name, d["distribution"].get<std::string>(), range});
  }
  return t;
}

// The figures a GNC Monte-Carlo table quotes, per contender over the dispersed cases: mean,
// 3 sigma, mean + 3 sigma and the 99.7th percentile (what mean + 3 sigma would be for a
// normal law), and the worst.
Table MonteCarloTable(const nlohmann::json& agg, const TouchdownLimits& limits) {
  Table t;
  t.header = {"contender", "quantity", "mean", "3 sigma", "mean + 3 sigma", "p99.7", "max"};
  if (!agg.contains("dispersed")) return t;
  struct Quantity {
    const char* metric;
    const char* title;
    double limit;
  };
  const Quantity quantities[] = {
      {"touchdown_vertical_ms", "touchdown vertical speed, m/s", limits.max_vertical_speed_ms},
      {"touchdown_horizontal_ms", "touchdown horizontal speed, m/s",
       limits.max_horizontal_speed_ms},
      {"heat_load", "heat load", NAN},
      {"propellant_used_kg", "propellant used, kg", NAN}};
  for (const std::string& contender : FlownContenders(agg["dispersed"])) {
    const nlohmann::json& metrics = agg["dispersed"][contender]["metrics"];
    for (const Quantity& q : quantities) {
      if (!metrics.contains(q.metric) || metrics[q.metric]["flights"].get<long>() < 2) continue;
      const nlohmann::json& m = metrics[q.metric];
      const double mean = Statistic(m, "mean"), sigma3 = 3.0 * Statistic(m, "std");
      auto shown = [&](double v) {
        return std::isfinite(q.limit) ? FixedBeside(v, q.limit, 3) : Num(v);
      };
      t.rows.push_back({ContenderTitle(contender), q.title, shown(mean), shown(sigma3),
                        shown(mean + sigma3), shown(Statistic(m, "p99_7")),
                        shown(Statistic(m, "max"))});
    }
  }
  return t;
}

Table WorstTable(const nlohmann::json& summary, const TouchdownLimits& limits) {
  // the worst failed flights of each contender, with their cases
  Table worst;
  worst.header = {
      "contender",     "case",      "how it ended", "touchdown down / along (m/s)", "atmosphere",
      "density scale", "mass (kg)", "cD0",          "start altitude (km)"};
  for (const std::string& contender : ContenderNames()) {
    if (!summary["worst_flights"].contains(contender)) continue;
    for (const nlohmann::json& w : summary["worst_flights"][contender]) {
      worst.rows.push_back({ContenderTitle(contender), std::to_string(w["case"].get<long>()),
                            w["outcome"].get<std::string>(),
                            w.contains("touchdown_vertical_ms")
                                ? FixedBeside(w["touchdown_vertical_ms"].get<double>(),
                                              limits.max_vertical_speed_ms, 3) +
                                      " / " +
                                      FixedBeside(w["touchdown_horizontal_ms"].get<double>(),
                                                  limits.max_horizontal_speed_ms, 3)
                                : std::string("-"),
                            w["atmosphere_table"].get<std::string>(),
                            Fixed(w["density_scale"].get<double>(), 4),
                            Grouped(w["mass_kg"].get<double>(), 1), Num(w["cd0"].get<double>()),
                            Fixed(w["initial_altitude_km"].get<double>(), 2)});
    }
  }
  return worst;
}

Table GlossaryTable() {
  Table glossary;
  glossary.header = {"metric", "unit", "meaning"};
  for (const MetricInfo& m : FlightMetrics()) glossary.rows.push_back({m.name, m.unit, m.meaning});
  return glossary;
}

Table PerformanceTable(const nlohmann::json& summary) {
  const nlohmann::json& perf = summary["performance"];
  Table performance;
  performance.header = {"quantity", "value"};
  const nlohmann::json& compute = summary["compute"];
  if (compute.contains("policy")) {
    performance.rows.push_back({"policy inference per action, batch of one (us)",
                                Num(perf["inference_us_per_action"].get<double>())});
    performance.rows.push_back(
        {"policy actions per flight", Num(compute["policy"]["actions_per_flight"].get<double>())});
    performance.rows.push_back(
        {"policy flights, wall time (s)", Num(perf["policy_wall_s"].get<double>())});
  }
  if (compute.contains("replanning")) {
    const nlohmann::json& g = compute["replanning"];
    performance.rows.push_back({"re-plans per flight (mean / max)",
                                Num(JsonNumber(g["replans_per_flight"]["mean"])) + " / " +
                                    Num(JsonNumber(g["replans_per_flight"]["max"]))});
    performance.rows.push_back({"re-plan wall time (s, p50 / p95 / max)",
                                Num(JsonNumber(g["replan_wall_s"]["p50"])) + " / " +
                                    Num(JsonNumber(g["replan_wall_s"]["p95"])) + " / " +
                                    Num(JsonNumber(g["replan_wall_s"]["max"]))});
    performance.rows.push_back(
        {"re-plans not adopted (the previous plan flown on) / flights with any",
         std::to_string(g["failed_replans"].get<long>()) + " / " +
             std::to_string(g["flights_with_failed_replans"].get<long>())});
    performance.rows.push_back({"re-plans whose solve did not converge (adopted by guidance.adopt)",
                                std::to_string(g["unconverged_replans"].get<long>())});
    performance.rows.push_back({"re-planning guidance flights, wall time (s)",
                                Num(perf["replanning_wall_s"].get<double>())});
  }
  if (compute.contains("baseline")) {
    performance.rows.push_back(
        {"open-loop plan flights, wall time (s)", Num(perf["baseline_wall_s"].get<double>())});
  }
  if (compute.contains("oracle")) {
    performance.rows.push_back(
        {"oracle solves and flights, wall time (s)", Num(perf["oracle_wall_s"].get<double>())});
  }
  performance.rows.push_back(
      {"flights per second (all contenders)", Num(perf["flights_per_s"].get<double>())});
  return performance;
}

Table OracleTable(const nlohmann::json& summary) {
  Table against_oracle;
  against_oracle.header = {"scenario",
                           "contender",
                           "success (all cases)",
                           "success over landable cases",
                           "heat regret vs oracle (mean / p50 / p95)",
                           "flights in the regret"};
  if (summary.contains("oracle")) {
    for (const auto& [scenario, o] : summary["oracle"].items()) {
      against_oracle.rows.push_back(
          {scenario,
           ContenderTitle("oracle") + ": " + std::to_string(o["landable_cases"].get<long>()) +
               " of " + std::to_string(o["cases"].get<long>()) + " landable",
           Percent(o["landable_rate"].get<double>()), "-",
           "heat load " + Num(JsonNumber(o["heat_load"]["mean"])) + " (mean)", "-"});
      for (const std::string& contender : ContenderNames()) {
        if (!o["contenders"].contains(contender)) continue;
        const nlohmann::json& g = o["contenders"][contender];
        auto pct = [](const nlohmann::json& v) {
          return v.is_number() ? Percent(v.get<double>()) : std::string("-");
        };
        against_oracle.rows.push_back(
            {scenario, ContenderTitle(contender), pct(g["success_rate"]),
             pct(g["success_rate_over_landable"]) + " (" +
                 std::to_string(g["successes_on_landable"].get<long>()) + " of " +
                 std::to_string(g["landable_flights"].get<long>()) + ")",
             pct(g["heat_regret"]["mean"]) + " / " + pct(g["heat_regret"]["p50"]) + " / " +
                 pct(g["heat_regret"]["p95"]),
             std::to_string(g["heat_regret"]["count"].get<long>())});
      }
    }
  }

  return against_oracle;
}

// What the policy reads, from its metadata (observation.names).
std::string PolicyInputs(const EvaluationResult& r) {
  const nlohmann::json& m = r.policy_metadata;
  if (!m.contains("observation") || !m["observation"].contains("names") ||
      !m["observation"]["names"].is_array() || m["observation"]["names"].empty()) {
    return "the state (radius, radial and along-track speed)";
  }
  const nlohmann::json& names = m["observation"]["names"];
  std::string inputs = std::to_string(names.size()) + " inputs (";
  for (std::size_t i = 0; i < names.size(); ++i)
    inputs += (i ? ", " : "") + std::string("`") + names[i].get<std::string>() + "`";
  return inputs + ")";
}

std::string Intro(const EvaluationResult& r) {
  const std::string intro =
      "A point-mass vehicle starts in a circular orbit around Titan and must reach the ground as "
      "slowly as "
      "possible while collecting little aerodynamic heating. Up to three controllers fly it here. "
      "The **learned "
      "policy** is a neural network that reads " +
      PolicyInputs(r) +
      " every "
      "control interval and sets the angle of attack alpha and the thrust (closed loop). **Optimal "
      "guidance "
      "(re-planning)** re-solves the optimal landing from the true state at re-plan points (every "
      "[guidance] "
      "replan_interval_s high up, then at a list of altitudes) with its own model of the world "
      "(the nominal one, "
      "its density, cD0 and mass scaled by estimates from the measured accelerations unless "
      "[guidance] turns them off) "
      "and flies each "
      "plan until the next re-plan point. The **optimal-control plan (open loop)** is the "
      "trajectory that "
      "minimises the heat load subject to the touchdown limits, computed once for the nominal "
      "model and "
      "replayed as a fixed schedule of controls: optimal when the world matches the model, blind "
      "when it does "
      "not. With --oracle, the **oracle** solves each case with its own true model. `nominal` is "
      "the model of "
      "the config; `dispersed` are seeded Monte-Carlo cases that change the atmosphere profile "
      "(Yelle 1997 "
      "min/avg/max), scale the density, and perturb mass, cD0, the start altitude and the "
      "along-track speed; "
      "every contender flies the same cases.";
  return intro;
}

std::string Limits(const ReportContext& c) {
  std::ostringstream limits;
  limits << "A flight **succeeds** when it touches down with a vertical speed of at most "
         << Num(c.touchdown.max_vertical_speed_ms) << " m/s and a horizontal speed of at most "
         << Num(c.touchdown.max_horizontal_speed_ms)
         << " m/s. Speeds are in m/s (vertical positive down); the heating "
         << "rate is the indicator sqrt(rho) v^3 with rho in kg/m^3 and v in m/s; the heat load is "
            "its time "
         << "integral; percentiles p5/p50/p95 are over the cases of a scenario. The touchdown "
            "speeds are over the flights that touched down, every other quantity over all.";
  return limits.str();
}

std::string Inputs(const ReportContext& c, const nlohmann::json& summary) {
  const std::string versions = "titanrl " + summary["versions"]["titanrl"].get<std::string>() +
                               " (commit " + summary["versions"]["git_commit"].get<std::string>() +
                               "), libtorch " + summary["versions"]["libtorch"].get<std::string>() +
                               ", SUNDIALS " + summary["versions"]["sundials"].get<std::string>() +
                               "; generated " + summary["versions"]["generated"].get<std::string>();
  std::ostringstream inputs;
  inputs << "- policy: `" << c.policy_path << "`\n- baseline: `" << c.baseline_path
         << "`\n- config: `" << c.config_source << "`\n- scenarios: ";
  for (std::size_t i = 0; i < c.scenarios.size(); ++i) inputs << (i ? ", " : "") << c.scenarios[i];
  inputs << " (" << c.dispersed << " dispersed cases, seed " << c.seed;
  if (!c.only_cases.empty()) {
    inputs << "; flown: case";
    for (std::size_t i = 0; i < c.only_cases.size(); ++i)
      inputs << (i ? ", " : " ") << c.only_cases[i];
  }
  inputs << ")\n- command: `" << c.command_line << "`\n- versions: " << versions << "\n";

  return inputs.str();
}

}  // namespace

// Per stress family: a row per level, a column per contender, "rate [low, high]".
std::vector<std::pair<std::string, Table>> RobustnessTables(const nlohmann::json& summary) {
  std::vector<std::pair<std::string, Table>> tables;
  if (!summary.contains("robustness")) return tables;
  for (const auto& [family, curve] : summary["robustness"].items()) {
    Table t;
    t.header = {"level"};
    std::vector<std::string> flown;
    for (const std::string& contender : ContenderNames()) {
      if (!curve["contenders"].contains(contender)) continue;
      flown.push_back(contender);
      t.header.push_back(ContenderTitle(contender) + ": soft (95 % interval)");
    }
    for (const auto& level : curve["levels"]) {
      std::vector<std::string> row = {Num(level.get<double>(), 3)};
      for (const std::string& contender : flown) {
        std::string cell = "-";
        for (const auto& point : curve["contenders"][contender]) {
          if (point["level"] != level) continue;
          cell = Percent(point["success_rate"].get<double>()) + " [" +
                 Percent(point["wilson_low"].get<double>()) + ", " +
                 Percent(point["wilson_high"].get<double>()) + "] of " +
                 std::to_string(point["flights"].get<long>());
        }
        row.push_back(cell);
      }
      t.rows.push_back(row);
    }
    tables.push_back({family, t});
  }
  return tables;
}

// With a site: per scenario and contender, on target, soft, the misses and the shares within
// the stated radii.
Table PrecisionTable(const nlohmann::json& summary) {
  Table t;
  if (!summary["inputs"].contains("target") || summary["inputs"]["target"].is_null()) return t;
  const nlohmann::json& site = summary["inputs"]["target"];
  t.header = {"scenario",    "contender",   "on target (95 % interval)",
              "soft",        "miss mean",   "miss p95",
              "miss p99",    "miss max",    "within 100 m",
              "within 1 km", "within 10 km"};
  const std::string tolerance = Num(site["tolerance_m"].get<double>(), 4) + " m";
  t.header[2] = "on target: soft, within " + tolerance + " (95 % interval)";
  auto metres = [](const nlohmann::json& v) {
    if (!v.is_number()) return std::string("-");
    const double m = v.get<double>();
    return m >= 1000.0 ? Num(m / 1000.0, 4) + " km" : Num(m, 3) + " m";
  };
  for (const auto& [scenario, contenders] : summary["aggregates"].items()) {
    for (const std::string& contender : ContenderNames()) {
      if (!contenders.contains(contender)) continue;
      const nlohmann::json& g = contenders[contender];
      std::vector<std::string> row = {scenario, ContenderTitle(contender)};
      if (g.contains("on_target")) {
        row.push_back(Percent(g["on_target_rate"].get<double>()) + " [" +
                      Percent(g["on_target_rate_ci95"][0].get<double>()) + ", " +
                      Percent(g["on_target_rate_ci95"][1].get<double>()) + "] of " +
                      std::to_string(g["flights"].get<long>()));
      } else {
        row.push_back("-");
      }
      row.push_back(Percent(g["success_rate"].get<double>()));
      if (g.contains("miss_m")) {
        const nlohmann::json& m = g["miss_m"];
        for (const char* k : {"mean", "p95", "p99", "max"}) row.push_back(metres(m[k]));
        for (const char* k : {"100m", "1km", "10km"})
          row.push_back(Percent(m["share_within"][k].get<double>()));
      } else {
        for (int i = 0; i < 7; ++i) row.push_back("-");
      }
      t.rows.push_back(row);
    }
  }
  return t;
}

Sections BuildSections(const ReportContext& c, const EvaluationResult& r,
                       const nlohmann::json& summary) {
  const nlohmann::json& agg = summary["aggregates"];
  Sections s;
  s.headlines = HeadlineTables(agg, c.touchdown);
  s.findings = Findings(summary, r, c.touchdown);
  s.details = DistributionTables(agg);
  s.by_dispersion = DispersionTable(summary);
  s.worst = WorstTable(summary, c.touchdown);
  s.dispersions = DispersionsTable(summary);
  s.monte_carlo = MonteCarloTable(agg, c.touchdown);
  s.glossary = GlossaryTable();
  s.performance = PerformanceTable(summary);
  s.against_oracle = OracleTable(summary);
  s.robustness = RobustnessTables(summary);
  s.precision = PrecisionTable(summary);
  s.intro = Intro(r);
  s.limits = Limits(c);
  s.inputs = Inputs(c, summary);
  return s;
}

}  // namespace report
}  // namespace titanrl
