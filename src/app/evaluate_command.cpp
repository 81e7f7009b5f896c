#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <optional>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/learning_commands.h"
#include "app/solution_file.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/mpi_world.h"
#include "util/parse.h"

namespace titanrl {

CLI::App* AddEvaluateCommand(CLI::App& app, EvaluateFlags& f) {
  CLI::App* cmd = app.add_subcommand("evaluate",
                                     "Fly a policy, re-planning optimal guidance and the "
                                     "optimal-control plan on nominal and Monte-Carlo cases "
                                     "(optionally against a per-case oracle); write a report");
  cmd->add_option("--policy", f.policy_path,
                  "exported TorchScript policy (.pt), e.g. models/ddpg_landing/policy.pt (without "
                  "it the guidance "
                  "contenders fly alone)");
  cmd->add_option("--baseline", f.baseline_path,
                  "optimize solution.json: the plan replayed open-loop, and the problem the "
                  "re-planning guidance and "
                  "the oracle solve")
      ->capture_default_str();
  cmd->add_option(
      "--contenders", f.contenders,
      "comma-separated: policy, replanning, open_loop (default evaluation.contenders: "
      "policy,open_loop; the "
      "re-planning guidance takes about 2.5 s per case on one core, the oracle about 14 s)");
  cmd->add_flag(
      "--oracle", f.oracle,
      "also solve every case with its own true model: which cases can land softly at all, and each "
      "contender's heat-load regret (default evaluation.oracle = false)");
  cmd->add_flag("--no-oracle", f.no_oracle, "no oracle, whatever evaluation.oracle says");
  cmd->add_option(
      "--config", f.config_path,
      "config for the model, environment and [evaluation] (default: the one stored in the policy, "
      "else the built-in defaults)");
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--scenarios", f.scenarios,
                  "comma-separated: nominal, dispersed, and the stress families wide, profile, "
                  "winds, sensing, actuation, all (--cases each; levels in [evaluation.FAMILY])")
      ->capture_default_str();
  cmd->add_option("--stress-levels", f.stress_levels,
                  "comma-separated factors on the stress families' levels (for example "
                  "0,0.5,1,1.5,2): every family of --scenarios flown again at each, the "
                  "robustness curve (soft landings against the level) in the report");
  cmd->add_option(
      "--cases,--episodes", f.episodes,
      "dispersed Monte-Carlo cases (default evaluation.episodes = 100; --episodes is an alias)");
  cmd->add_option("--seed", f.seed, "seed of the dispersed cases (default evaluation.seed = 7)");
  cmd->add_option("--target-km", f.target_km,
                  "judge every flight by its miss of this site, km along the ground track from "
                  "the start ([target] enabled, target.downrange_km): the guidance re-plans to "
                  "it, the oracle solves each case to it, and a flight is on target when soft "
                  "and within target.tolerance_m");
  cmd->add_option("--only-cases", f.only_cases,
                  "comma-separated dispersed case numbers (1 to --cases) to fly, of the cases "
                  "drawn: a report's failures re-flown alone, the same cases (default: all)");
  cmd->add_option("--threads", f.threads, "worker threads (default evaluation.threads = 2)");
  cmd->add_option(
      "--method", f.method,
      "integrator of every flight: erk, adams or bdf (default: the config's integrator.method, "
      "erk in the built-in defaults; the shipped policy's stored config names adams; erk is "
      "about twice as fast here and the closer to a tighter reference, BENCHMARKS.md)");
  cmd->add_option("--out", f.out_dir, "report directory (replaced when the new report is complete)")
      ->capture_default_str();
  cmd->add_flag("--trajectories", f.trajectories, "also write every flight's trajectory CSV");
  AddPlotFormatOption(cmd, &f.plot_format, "the report's figures, embedded in report.html", false);
  return cmd;
}

namespace {
bool run_policy_reported(const nlohmann::json& summary) {
  const nlohmann::json& run = summary["contenders"]["run"];
  return std::find(run.begin(), run.end(), "policy") != run.end();
}
// The config: --config, else the one the policy was trained with, else the defaults.
Config EvaluationConfig(const EvaluateFlags& f) {
  Config config;
  Require(!(f.oracle && f.no_oracle), "--oracle", "--no-oracle",
          "can not be given with --no-oracle");
  if (!f.config_path.empty()) {
    config = LoadConfig(f.config_path, f.overrides);
  } else if (f.policy_path.empty()) {
    config = LoadConfigOrDefaults("", f.overrides);
  } else {
    const Policy probe = Policy::Load(f.policy_path, "--policy");
    if (probe.metadata.contains("config_toml") && probe.metadata["config_toml"].is_string()) {
      config = ParseConfig(probe.metadata["config_toml"].get<std::string>(),
                           f.policy_path + " (metadata config_toml)", f.overrides);
    } else {
      config = LoadConfigOrDefaults("", f.overrides);
    }
  }
  return config;
}

// --stress-levels: factors in [0, 10], increasing, at most 16.
std::vector<double> StressLevelsOf(const std::string& text) {
  std::vector<double> levels;
  if (text.empty()) return levels;
  const std::string rule =
      "must list increasing factors in [0, 10], comma-separated (at most 16), for example "
      "0,0.5,1,1.5,2";
  std::istringstream in(text);
  for (std::string s; std::getline(in, s, ',');) {
    const double v = ParseNumberCell(s, "--stress-levels");
    Require(std::isfinite(v) && v >= 0.0 && v <= 10.0 && (levels.empty() || v > levels.back()),
            "--stress-levels", text, rule);
    levels.push_back(v);
  }
  Require(!levels.empty() && levels.size() <= 16 && text.back() != ',', "--stress-levels", text,
          rule);
  return levels;
}

// --only-cases: case numbers 1..dispersed, each once (empty: all of them).
std::vector<long> OnlyCases(const std::string& text, long dispersed) {
  std::vector<long> cases;
  if (text.empty()) return cases;
  Require(dispersed > 0, "--only-cases", text,
          "needs a Monte-Carlo scenario (dispersed or a stress family) and --cases > 0");
  const std::string rule = "must list case numbers 1 to " + std::to_string(dispersed) +
                           " (--cases), comma-separated, each once";
  std::istringstream in(text);
  for (std::string s; std::getline(in, s, ',');) {
    const long k = ParseIntegerCell(s, "--only-cases");
    Require(k >= 1 && k <= dispersed && std::find(cases.begin(), cases.end(), k) == cases.end(),
            "--only-cases", text, rule);
    cases.push_back(k);
  }
  Require(!cases.empty() && text.back() != ',', "--only-cases", text, rule);
  return cases;
}

// The console's headline: per scenario and contender, then the compute and the oracle.
void PrintEvaluation(const nlohmann::json& summary, const std::vector<std::string>& scenarios) {
  const nlohmann::json& agg = summary["aggregates"];
  for (const std::string& scenario : scenarios) {
    for (const std::string& contender : ContenderNames()) {
      if (!agg.contains(scenario) || !agg[scenario].contains(contender)) continue;
      const nlohmann::json& g = agg[scenario][contender];
      const nlohmann::json& metrics = g["metrics"];
      const long touchdowns = g["touchdowns"].get<long>();
      std::cout << scenario << " " << contender << ": success "
                << Fixed(100.0 * g["success_rate"].get<double>(), 1) << " % of "
                << g["flights"].get<long>();
      if (touchdowns > 0) {
        std::cout << ", touchdown " << Fixed(Statistic(metrics["touchdown_vertical_ms"], "mean"), 4)
                  << " m/s down / "
                  << Fixed(Statistic(metrics["touchdown_horizontal_ms"], "mean"), 4)
                  << " m/s along (mean of " << touchdowns << " touchdown"
                  << (touchdowns == 1 ? "" : "s") << ")";
      } else {
        std::cout << ", no touchdown";
      }
      std::cout << ", heat load " << std::setprecision(4) << Statistic(metrics["heat_load"], "mean")
                << " sqrt(kg/m^3) (m/s)^3 s, flight "
                << Fixed(Statistic(metrics["flight_time_s"], "mean"), 1) << " s";
      std::cout << " (" << Outcomes(g["outcomes"]) << ")\n";
    }
  }
  const nlohmann::json& perf = summary["performance"];
  std::cout << "  " << perf["flights"].get<long>() << " flights in "
            << Fixed(perf["wall_s"].get<double>(), 2) << " s ("
            << Fixed(perf["flights_per_s"].get<double>(), 1) << " flights/s)";
  if (run_policy_reported(summary)) {
    std::cout << ", policy inference " << Fixed(perf["inference_us_per_action"].get<double>(), 1)
              << " us/action";
  }
  if (summary["compute"].contains("replanning")) {
    const nlohmann::json& g = summary["compute"]["replanning"];
    std::cout << ", re-plans " << Fixed(g["replans_per_flight"]["mean"].get<double>(), 1)
              << " per flight (" << g["failed_replans"].get<long>() << " not adopted), "
              << Fixed(g["replan_wall_s"]["p50"].get<double>(), 3) << " / "
              << Fixed(g["replan_wall_s"]["p95"].get<double>(), 3) << " s p50 / p95";
  }
  std::cout << "\n";
  if (summary.contains("oracle")) {
    for (const auto& [scenario, o] : summary["oracle"].items()) {
      std::cout << "  oracle, " << scenario << ": " << o["landable_cases"].get<long>() << " of "
                << o["cases"].get<long>() << " case(s) can land softly";
      for (const auto& [contender, g] : o["contenders"].items()) {
        std::cout << "; " << contender << " lands "
                  << (g["success_rate_over_landable"].is_number()
                          ? Fixed(100.0 * g["success_rate_over_landable"].get<double>(), 1) + " %"
                          : std::string("-"))
                  << " of them, heat regret "
                  << (g["heat_regret"]["mean"].is_number()
                          ? Fixed(100.0 * g["heat_regret"]["mean"].get<double>(), 2) + " %"
                          : std::string("-"))
                  << " (mean)";
      }
      std::cout << "\n";
    }
  }
}

}  // namespace

int RunEvaluate(const EvaluateFlags& f) {
  // under mpirun the cases are dealt to the ranks and rank 0 writes the one report
  const MpiWorld& world = MpiWorld::Get();
  if (!world.root()) spdlog::set_level(spdlog::level::err);
  Config config = EvaluationConfig(f);
  std::vector<std::string> scenarios;
  {
    std::istringstream in(f.scenarios);
    for (std::string s; std::getline(in, s, ',');) {
      try {
        ParseScenario(s, "--scenarios");
      } catch (const InputError&) {
        throw InputError(FieldMessage("--scenarios", f.scenarios,
                                      "must list nominal, dispersed, wide, profile, winds, "
                                      "sensing, actuation and/or all, comma-separated"));
      }
      if (std::find(scenarios.begin(), scenarios.end(), s) == scenarios.end())
        scenarios.push_back(s);
    }
    Require(!scenarios.empty(), "--scenarios", f.scenarios, "must name at least one scenario");
  }
  FlagFields flags;
  flags.Apply(f.episodes, config.evaluation.episodes, "evaluation.episodes", "--cases");
  if (f.seed) {
    Require(*f.seed >= 0, "--seed", *f.seed, "must be >= 0");
    config.evaluation.seed = static_cast<std::uint64_t>(*f.seed);
  }
  flags.Apply(f.threads, config.evaluation.threads, "evaluation.threads", "--threads");
  if (!f.method.empty()) config.integrator.method = ParseIntegratorMethod(f.method, "--method");
  std::vector<std::string> contenders;
  if (!f.contenders.empty()) {
    std::istringstream in(f.contenders);
    for (std::string s; std::getline(in, s, ',');) {
      Require(s == "policy" || s == "replanning" || s == "open_loop", "--contenders", f.contenders,
              "must list policy, replanning and/or open_loop, comma-separated");
      if (std::find(contenders.begin(), contenders.end(), s) == contenders.end())
        contenders.push_back(s);
    }
    Require(!contenders.empty(), "--contenders", f.contenders, "must name at least one contender");
    config.evaluation.contenders = contenders;
  }
  if (f.oracle) config.evaluation.oracle = true;
  if (f.no_oracle) config.evaluation.oracle = false;
  if (f.target_km) {
    config.target.enabled = true;
    config.target.downrange_km = *f.target_km;
    flags.Set("target.downrange_km", "--target-km");
  }
  flags.Validate(config);
  Require(!f.out_dir.empty(), "--out", "\"\"", "must name a directory");
  StagedDirectory::RequireReplaceable(f.out_dir, "evaluate", "--out");

  std::vector<std::string> names = contenders;
  if (names.empty()) {
    // the config's contenders; its policy only when there is one
    for (const std::string& c : config.evaluation.contenders) {
      if (c != "policy" || !f.policy_path.empty()) names.push_back(c);
    }
    Require(!names.empty(), "evaluation.contenders", "[\"policy\"]",
            "names only the policy, and --policy is missing");
  }
  EvaluationRequest request;
  request.setup = EvaluatorSetupOf(config);
  request.contenders = SelectContenders(names, !f.policy_path.empty(), config.evaluation.oracle);
  request.policy_path = f.policy_path;
  request.baseline =
      LoadBaseline(f.baseline_path, request.contenders.replanning || request.contenders.oracle);
  request.nominal = std::find(scenarios.begin(), scenarios.end(), "nominal") != scenarios.end();
  const bool dispersed =
      std::find(scenarios.begin(), scenarios.end(), "dispersed") != scenarios.end();
  request.dispersed = dispersed ? config.evaluation.episodes : 0;
  for (const std::string& s : scenarios) {
    const Scenario scenario = ParseScenario(s, "--scenarios");
    if (IsStressFamily(scenario)) request.families.push_back(scenario);
  }
  request.family_cases = config.evaluation.episodes;
  request.only_cases = OnlyCases(
      f.only_cases, dispersed || !request.families.empty() ? config.evaluation.episodes : 0);
  request.seed = config.evaluation.seed;
  request.keep_trajectories = f.trajectories;
  request.threads = config.evaluation.threads;
  const std::vector<double> levels = StressLevelsOf(f.stress_levels);
  Require(levels.empty() || !request.families.empty(), "--stress-levels", f.stress_levels,
          "needs a stress family in --scenarios (wide, profile, winds, sensing, actuation, all)");
  const EvaluationResult result = RunEvaluation(request);
  // the robustness curve: the families alone at each level (level 1 is the run above)
  std::vector<std::pair<double, EvaluationResult>> curve_runs;
  for (double level : levels) {
    EvaluationRequest at = request;
    at.nominal = false;
    at.dispersed = 0;
    at.family_level = level;
    at.keep_trajectories = false;
    if (level == 1.0) {
      EvaluationResult families_only = result;
      std::vector<FlightRecord> kept;
      for (FlightRecord& r : families_only.flights) {
        if (IsStressFamily(r.flight_case.scenario)) kept.push_back(std::move(r));
      }
      families_only.flights = std::move(kept);
      curve_runs.emplace_back(level, std::move(families_only));
    } else {
      spdlog::info("robustness curve: the stress families at level {}", level);
      curve_runs.emplace_back(level, RunEvaluation(at));
    }
  }
  if (!world.root()) return 0;

  ReportContext context;
  context.out_dir = f.out_dir;
  context.policy_path = f.policy_path;
  context.baseline_path = f.baseline_path;
  context.config_source = config.source;
  context.config_toml = ToToml(config);
  context.scenarios = scenarios;
  context.dispersed = request.dispersed;
  context.only_cases = request.only_cases;
  context.seed = request.seed;
  context.touchdown = config.evaluation.touchdown;
  context.target = config.target;
  context.dispersions = config.evaluation.dispersions;
  context.nominal_case = NominalCase(request.setup);
  for (Scenario family : request.families)
    context.stress_families.emplace_back(ToString(family), config.evaluation.Family(family));
  if (!curve_runs.empty()) context.robustness = RobustnessCurves(curve_runs);
  if (!f.policy_path.empty()) {
    const std::string metrics =
        (std::filesystem::path(ShippedPath(f.policy_path)).parent_path() / "metrics.csv").string();
    if (std::filesystem::exists(metrics)) context.training_metrics_csv = metrics;
  }
  context.write_trajectories = f.trajectories;
  context.command_line = f.command_line;
  context.plot_format = f.plot_format;
  context.threads = request.threads;
  context.mpi_ranks = world.size();
  const nlohmann::json summary = WriteEvaluationReport(context, result);

  PrintEvaluation(summary, scenarios);
  std::cout << "  report: " << f.out_dir
            << "/report.html (also report.md, summary.json, flights.csv)\n";
  return 0;
}

}  // namespace titanrl
