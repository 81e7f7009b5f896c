#include "app/learning_commands.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <optional>
#include <iomanip>
#include <iostream>
#include <limits>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/solution_file.h"
#include "eval/evaluator.h"
#include "util/mpi_world.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/error.h"
#include "util/files.h"

namespace titanrl {

namespace {

std::atomic<bool> g_stop_requested{false};

extern "C" void OnStopSignal(int) { g_stop_requested.store(true); }

// Installs SIGINT/SIGTERM handlers for the lifetime of a training run.
class StopSignals {
 public:
  StopSignals() {
    g_stop_requested.store(false);
    struct sigaction action {};
    action.sa_handler = OnStopSignal;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &old_int_);
    sigaction(SIGTERM, &action, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {}, old_term_ {};
};

std::string Duration(double s) {
  const long total = static_cast<long>(s + 0.5);
  std::ostringstream out;
  if (total >= 3600) out << total / 3600 << "h";
  if (total >= 60) out << (total / 60) % 60 << "m";
  out << total % 60 << "s";
  return out.str();
}

}  // namespace

CLI::App* AddTrainCommand(CLI::App& app, TrainFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "train", "Train a DDPG landing policy (chapter 15.7); checkpoints and exports TorchScript");
  cmd->add_option("--config", f.config_path, "training config ([environment], [ddpg], [noise], [training])")
      ->capture_default_str();
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--run", f.run_dir,
                  "run directory for metrics.csv, checkpoint.pt, policy.pt, plots (default runs/<config name>)");
  cmd->add_option("--seed", f.seed, "training seed: networks, noise, sampling, starts (default: the config's training.seed)");
  cmd->add_option("--episodes", f.episodes,
                  "episodes in all, counting those before a --resume (default: the config's training.max_episodes)");
  cmd->add_option("--budget-s", f.budget_s, "stop after this many seconds of training, 0 = no budget (default: the config's training.wall_budget_s)");
  cmd->add_option("--num-envs", f.num_envs, "environments stepped together (default: the config's training.num_envs)");
  cmd->add_option("--threads", f.threads, "libtorch threads, 1 = reproducible (default: the config's training.threads)");
  cmd->add_flag("--resume", f.resume, "continue the run from its checkpoint.pt");
  AddPlotFormatOption(cmd, &f.plot_format, "the training curve at each checkpoint and the final rollout's trajectory");
  return cmd;
}

int RunTrain(const TrainFlags& f, bool* interrupted) {
  Config config = LoadConfig(f.config_path, f.overrides);
  if (f.seed) {
    Require(*f.seed >= 0, "--seed", *f.seed, "must be >= 0");
    config.training.seed = static_cast<std::uint64_t>(*f.seed);
  }
  if (f.episodes) {
    Require(*f.episodes >= 1, "--episodes", *f.episodes, "must be >= 1");
    config.training.max_episodes = *f.episodes;
  }
  if (f.budget_s) {
    Require(std::isfinite(*f.budget_s) && *f.budget_s >= 0.0, "--budget-s", *f.budget_s,
            "must be finite and >= 0 (0 = no budget)");
    config.training.wall_budget_s = *f.budget_s;
  }
  if (f.num_envs) {
    Require(*f.num_envs >= 1 && *f.num_envs <= 4096, "--num-envs", *f.num_envs, "must be in [1, 4096]");
    config.training.num_envs = *f.num_envs;
  }
  if (f.threads) {
    Require(*f.threads >= 1 && *f.threads <= 256, "--threads", *f.threads, "must be in [1, 256]");
    config.training.threads = static_cast<int>(*f.threads);
  }
  Validate(config);
  const std::string run_dir =
      f.run_dir.empty() ? "runs/" + std::filesystem::path(f.config_path).stem().string() : f.run_dir;
  if (!f.resume && std::filesystem::exists(run_dir + "/checkpoint.pt")) {
    throw InputError(FieldMessage("--run", run_dir,
                                  "already holds a checkpoint; pass --resume to continue it or choose another --run"));
  }
  for (const char* file : {"/policy.pt", "/best_policy.pt"}) {
    if (!std::filesystem::exists(run_dir + "/checkpoint.pt") && std::filesystem::exists(run_dir + file)) {
      throw InputError(FieldMessage("--run", run_dir,
                                    std::string("holds ") + (file + 1) +
                                        " but no checkpoint.pt (a shipped or copied policy?): training would "
                                        "overwrite it; choose another --run"));
    }
  }
  {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (fs::exists(fs::symlink_status(run_dir, ec))) {
      Require(fs::is_directory(run_dir, ec), "--run", run_dir, "exists and is not a directory");
      // a run directory is empty or holds a titanrl training (its lock file)
      Require(fs::is_empty(run_dir, ec) || fs::exists(run_dir + "/.titanrl-train.lock", ec), "--run", run_dir,
              "holds files that no titanrl train wrote (no .titanrl-train.lock): choose another --run");
    }
  }
  EnsureDirectory(run_dir, "--run");
  // one training per run directory at a time: an advisory lock held until this process ends
  const int lock_fd = ::open((run_dir + "/.titanrl-train.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd < 0 || ::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    throw InputError(FieldMessage("--run", run_dir, "is in use by another titanrl train (its lock is held)"));
  }
  // checkpoint and plot temporaries of a run that was killed
  if (const int stale = RemoveStaleTemporaries(run_dir); stale > 0) {
    spdlog::info("removed {} temporary file(s) that a killed run left in {}", stale, run_dir);
  }
  if (!f.resume) {  // a run that never reached a checkpoint leaves nothing to keep
    for (const char* file : {"/metrics.csv", "/evaluations.csv"}) {
      std::error_code ec;
      std::filesystem::remove(run_dir + file, ec);
    }
  }

  TrainerSetup setup;
  setup.model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  setup.integrator = config.integrator;
  setup.environment = config.environment;
  setup.ddpg = config.ddpg;
  setup.noise = config.noise;
  setup.training = config.training;
  setup.dispersions = config.evaluation.dispersions;
  setup.nominal_case = NominalCase(config.atmosphere, config.vehicle, config.environment.initial_altitude_km);
  setup.density_interpolation = config.atmosphere.density_interpolation;
  for (const std::string& path : config.training.demonstrations) {
    const nlohmann::json solution = ReadSolutionJson(path, "training.demonstrations");
    const double h0 = solution["initial_altitude_km"].get<double>();
    Require(std::fabs(h0 - config.environment.initial_altitude_km) <= 1e-9,
            "training.demonstrations " + path + " initial_altitude_km", h0,
            "must equal environment.initial_altitude_km (" + Fixed(config.environment.initial_altitude_km, 3) +
                "): a demonstration is flown from the environment's start");
    Demonstration demo;
    demo.schedule = SolutionSchedule(solution, path, "training.demonstrations");
    const nlohmann::json& segments = solution["segments"];
    if (segments.size() >= 2 && segments.back().value("ends", "") == "ground" &&
        segments[segments.size() - 2].value("ends", "") == "flare_altitude" && solution.contains("flare_altitude_m") &&
        solution["flare_altitude_m"].is_number()) {
      demo.flare_altitude_km = solution["flare_altitude_m"].get<double>() / kMetersPerKm;
    }
    setup.demonstrations.push_back(demo);
  }
  setup.config_toml = ToToml(config);
  setup.config_source = config.source;
  setup.run_dir = run_dir;
  setup.plots = f.plot_format != "none";
  Trainer trainer(setup);
  if (f.resume) {
    trainer.Resume();
    spdlog::info("resumed {} at episode {} ({} environment steps, {} updates)", run_dir,
                 trainer.episodes(), trainer.total_steps(), trainer.total_updates());
  }
  WriteTextAtomic(run_dir + "/config.toml", setup.config_toml);
  const TrainingOptions& t = config.training;
  spdlog::info("training {} from {}: up to {} episodes{}{}, {} environment(s), seed {}, {} thread(s)",
               run_dir, config.source, t.max_episodes,
               t.wall_budget_s > 0.0 ? ", budget " + Duration(t.wall_budget_s) : "",
               t.stop_on_average_reward ? ", stop at average reward " + Fixed(t.stop_average_reward, 1) : "",
               t.num_envs, t.seed, t.threads);

  const bool tty = f.progress_line && ::isatty(STDERR_FILENO) != 0;
  auto progress = [&](const EpisodeMetrics& m, double remaining_s) {
    if (tty) std::cerr << "\r\033[K";
    spdlog::info("episode {} steps {} reward {:.3f} avg {:.3f} Q0 {:.3f} {} v {:.3f}/{:.3f} m/s "
                 "sigma {:.4f} {:.0f} upd/s {:.0f} steps/s",
                 m.episode, m.steps, m.reward, m.average_reward, m.q0, m.outcome,
                 m.touchdown_vertical_ms, m.touchdown_horizontal_ms, m.noise_sigma, m.updates_per_s,
                 m.env_steps_per_s);
    if (tty) {
      double left = remaining_s;
      if (t.wall_budget_s > 0.0) left = std::min(left, t.wall_budget_s - m.wall_s);
      std::cerr << "[train] episode " << m.episode << "/" << t.max_episodes << "  "
                << Fixed(m.env_steps_per_s, 0) << " steps/s  " << Fixed(m.updates_per_s, 0)
                << " upd/s  elapsed " << Duration(m.wall_s) << "  left ~" << Duration(std::max(left, 0.0))
                << std::flush;
    }
  };
  StopReason reason;
  {
    StopSignals signals;
    reason = trainer.Train(&g_stop_requested, progress);
  }
  if (interrupted != nullptr) *interrupted = reason == StopReason::kInterrupted;
  if (tty) std::cerr << "\r\033[K";
  spdlog::info("stopped: {} after {} episodes, {} environment steps, {} updates, {}", ToString(reason),
               trainer.episodes(), trainer.total_steps(), trainer.total_updates(),
               Duration(trainer.wall_s()));

  // the final deterministic rollout (Figure 15.13)
  TrajectoryRecorder recorder(config.simulation.sample_interval_s);
  const auto rollout_start = std::chrono::steady_clock::now();
  const RolloutResult rollout = trainer.Rollout(&recorder);
  const double rollout_wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - rollout_start).count();
  const Simulator& sim = trainer.rollout_simulator();
  const SimStatus status = rollout.end == EpisodeEnd::kTouchdown ? SimStatus::kTouchdown
                           : rollout.end == EpisodeEnd::kIntegratorFailure ? SimStatus::kIntegratorFailure
                                                                           : SimStatus::kTimeLimit;
  RunResult flown = ResultOf(sim, status);
  flown.wall_time_s = rollout_wall_s;  // policy inference included
  nlohmann::json summary = FlightSummary(flown, 0.0, config.environment.initial_altitude_km);
  // an episode that ended in the air ended by the environment's rule, not the simulator's
  if (rollout.end == EpisodeEnd::kOutOfBounds || rollout.end == EpisodeEnd::kStepLimit) {
    summary["status"] = ToString(rollout.end);
  }
  summary["episode_end"] = ToString(rollout.end);
  summary["episode_reward"] = rollout.reward;
  summary["episode_steps"] = rollout.steps;
  summary["soft_landing"] = rollout.soft;
  summary["training"] = {{"stop_reason", ToString(reason)},
                         {"episodes", trainer.episodes()},
                         {"environment_steps", trainer.total_steps()},
                         {"gradient_updates", trainer.total_updates()},
                         {"wall_time_s", trainer.wall_s()},
                         {"seed", config.training.seed},
                         {"last_average_reward", trainer.history().empty() ? 0.0 : trainer.history().back().average_reward},
                         {"policy", trainer.policy_path()},
                         {"best_policy", trainer.best_policy_path()},
                         {"best_policy_episode", trainer.best_episode()},
                         {"best_policy_return", trainer.best_return()},
                         {"checkpoint", trainer.checkpoint_path()}};
  summary["config_source"] = config.source;
  WriteTrajectoryCsv(run_dir + "/trajectory.csv", recorder.samples());
  if (f.plot_format != "none") {
    WriteTrajectoryPlot(run_dir + "/trajectory." + f.plot_format, recorder.samples(),
                        "trained policy (" + run_dir + ", episode " + std::to_string(trainer.episodes()) +
                            "): " + OutcomeTitle(summary));
  }
  WriteJson(run_dir + "/summary.json", summary);
  PrintSummary("policy rollout (" + ToString(rollout.end) + ", reward " + Fixed(rollout.reward, 3) + ")", summary);
  std::cout << "  training: " << ToString(reason) << " after " << trainer.episodes() << " episodes in "
            << Duration(trainer.wall_s()) << "; best deterministic return " << Fixed(trainer.best_return(), 3)
            << " at episode " << trainer.best_episode() << " (best_policy.pt)\n  wrote " << run_dir
            << "/{metrics.csv,evaluations.csv,checkpoint.pt,policy.pt,best_policy.pt,training_curve.png,"
               "trajectory.csv,summary.json,config.toml}\n";
  return 0;
}

CLI::App* AddEvaluateCommand(CLI::App& app, EvaluateFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "evaluate",
      "Fly a policy, re-planning optimal guidance and the optimal-control plan on nominal and Monte-Carlo cases "
      "(optionally against a per-case oracle); write a report");
  cmd->add_option("--policy", f.policy_path,
                  "exported TorchScript policy (.pt), e.g. models/ddpg_landing/policy.pt (without it the guidance "
                  "contenders fly alone)");
  cmd->add_option("--baseline", f.baseline_path,
                  "optimize solution.json: the plan replayed open-loop, and the problem the re-planning guidance and "
                  "the oracle solve")
      ->capture_default_str();
  cmd->add_option("--contenders", f.contenders,
                  "comma-separated: policy, replanning, open_loop (default evaluation.contenders: policy,open_loop; the "
                  "re-planning guidance takes about 20 s per case)");
  cmd->add_flag("--oracle", f.oracle,
                "also solve every case with its own true model: which cases can land softly at all, and each "
                "contender's heat-load regret (default evaluation.oracle = false)");
  cmd->add_flag("--no-oracle", f.no_oracle, "no oracle, whatever evaluation.oracle says");
  cmd->add_option("--config", f.config_path,
                  "config for the model, environment and [evaluation] (default: the one stored in the policy, "
                  "else the built-in defaults)");
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--scenarios", f.scenarios, "comma-separated: nominal, dispersed")->capture_default_str();
  cmd->add_option("--cases,--episodes", f.episodes,
                  "dispersed Monte-Carlo cases (default evaluation.episodes = 100; --episodes is an alias)");
  cmd->add_option("--seed", f.seed, "seed of the dispersed cases (default evaluation.seed = 7)");
  cmd->add_option("--threads", f.threads, "worker threads (default evaluation.threads = 2)");
  cmd->add_option("--method", f.method,
                  "integrator of every flight: adams, bdf or erk (default: the config's integrator.method; "
                  "erk is about twice as fast here, see BENCHMARKS.md for its effect on outcomes)");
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
}  // namespace

int RunEvaluate(const EvaluateFlags& f) {
  // under mpirun the cases are dealt to the ranks and rank 0 writes the one report
  const MpiWorld& world = MpiWorld::Get();
  if (!world.root()) spdlog::set_level(spdlog::level::err);
  // the config: --config, else the one the policy was trained with, else the defaults
  Config config;
  Require(!(f.oracle && f.no_oracle), "--oracle", "--no-oracle", "can not be given with --no-oracle");
  if (!f.config_path.empty()) {
    config = LoadConfig(f.config_path, f.overrides);
  } else if (f.policy_path.empty()) {
    config = LoadConfigOrDefaults("", f.overrides);
  } else {
    const Policy probe = Policy::Load(f.policy_path, "--policy");
    if (probe.metadata.contains("config_toml") && probe.metadata["config_toml"].is_string()) {
      config = ParseConfig(probe.metadata["config_toml"].get<std::string>(), f.policy_path + " (metadata config_toml)",
                           f.overrides);
    } else {
      config = LoadConfigOrDefaults("", f.overrides);
    }
  }
  std::vector<std::string> scenarios;
  {
    std::istringstream in(f.scenarios);
    for (std::string s; std::getline(in, s, ',');) {
      Require(s == "nominal" || s == "dispersed", "--scenarios", f.scenarios,
              "must list nominal and/or dispersed, comma-separated");
      if (std::find(scenarios.begin(), scenarios.end(), s) == scenarios.end()) scenarios.push_back(s);
    }
    Require(!scenarios.empty(), "--scenarios", f.scenarios, "must name at least one scenario");
  }
  if (f.episodes) {
    Require(*f.episodes >= 1 && *f.episodes <= 1000000, "--cases", *f.episodes, "must be in [1, 1e6]");
    config.evaluation.episodes = *f.episodes;
  }
  if (f.seed) {
    Require(*f.seed >= 0, "--seed", *f.seed, "must be >= 0");
    config.evaluation.seed = static_cast<std::uint64_t>(*f.seed);
  }
  if (f.threads) {
    Require(*f.threads >= 1 && *f.threads <= 256, "--threads", *f.threads, "must be in [1, 256]");
    config.evaluation.threads = *f.threads;
  }
  if (!f.method.empty()) config.integrator.method = ParseIntegratorMethod(f.method, "--method");
  std::vector<std::string> contenders;
  if (!f.contenders.empty()) {
    std::istringstream in(f.contenders);
    for (std::string s; std::getline(in, s, ',');) {
      Require(s == "policy" || s == "replanning" || s == "open_loop", "--contenders", f.contenders,
              "must list policy, replanning and/or open_loop, comma-separated");
      if (std::find(contenders.begin(), contenders.end(), s) == contenders.end()) contenders.push_back(s);
    }
    Require(!contenders.empty(), "--contenders", f.contenders, "must name at least one contender");
    config.evaluation.contenders = contenders;
  }
  if (f.oracle) config.evaluation.oracle = true;
  if (f.no_oracle) config.evaluation.oracle = false;
  Validate(config);
  Require(!f.out_dir.empty(), "--out", "\"\"", "must name a directory");
  StagedDirectory::RequireReplaceable(f.out_dir, "evaluate", "--out");

  std::vector<std::string> names = contenders;
  if (names.empty()) {
    // the config's contenders; its policy only when there is one
    for (const std::string& c : config.evaluation.contenders) {
      if (c != "policy" || !f.policy_path.empty()) names.push_back(c);
    }
    Require(!names.empty(), "evaluation.contenders", "[\"policy\"]", "names only the policy, and --policy is missing");
  }
  EvaluationRequest request;
  request.setup = EvaluatorSetupOf(config);
  request.contenders = SelectContenders(names, !f.policy_path.empty(), config.evaluation.oracle);
  request.policy_path = f.policy_path;
  request.baseline = LoadBaseline(f.baseline_path, request.contenders.replanning || request.contenders.oracle);
  request.nominal = std::find(scenarios.begin(), scenarios.end(), "nominal") != scenarios.end();
  const bool dispersed = std::find(scenarios.begin(), scenarios.end(), "dispersed") != scenarios.end();
  request.dispersed = dispersed ? config.evaluation.episodes : 0;
  request.seed = config.evaluation.seed;
  request.keep_trajectories = f.trajectories;
  request.threads = config.evaluation.threads;
  const EvaluationResult result = RunEvaluation(request);
  if (!world.root()) return 0;

  ReportContext context;
  context.out_dir = f.out_dir;
  context.policy_path = f.policy_path;
  context.baseline_path = f.baseline_path;
  context.config_source = config.source;
  context.config_toml = ToToml(config);
  context.scenarios = scenarios;
  context.dispersed = request.dispersed;
  context.seed = request.seed;
  context.max_vertical_speed_ms = config.evaluation.max_vertical_speed_ms;
  context.max_horizontal_speed_ms = config.evaluation.max_horizontal_speed_ms;
  if (!f.policy_path.empty()) {
    const std::string metrics = (std::filesystem::path(ShippedPath(f.policy_path)).parent_path() / "metrics.csv").string();
    if (std::filesystem::exists(metrics)) context.training_metrics_csv = metrics;
  }
  context.write_trajectories = f.trajectories;
  context.command_line = f.command_line;
  context.plot_format = f.plot_format;
  context.threads = request.threads;
  context.mpi_ranks = world.size();
  const nlohmann::json summary = WriteEvaluationReport(context, result);

  const nlohmann::json& agg = summary["aggregates"];
  for (const std::string& scenario : scenarios) {
    for (const std::string& contender : ContenderNames()) {
      if (!agg.contains(scenario) || !agg[scenario].contains(contender)) continue;
      const nlohmann::json& g = agg[scenario][contender];
      const nlohmann::json& metrics = g["metrics"];
      const long touchdowns = g["touchdowns"].get<long>();
      std::cout << scenario << " " << contender << ": success " << Fixed(100.0 * g["success_rate"].get<double>(), 1)
                << " % of " << g["flights"].get<long>();
      if (touchdowns > 0) {
        std::cout << ", touchdown " << Fixed(Statistic(metrics["touchdown_vertical_ms"], "mean"), 4) << " m/s down / "
                  << Fixed(Statistic(metrics["touchdown_horizontal_ms"], "mean"), 4) << " m/s along (mean of "
                  << touchdowns << " touchdown" << (touchdowns == 1 ? "" : "s") << ")";
      } else {
        std::cout << ", no touchdown";
      }
      std::cout << ", heat load " << std::setprecision(4) << Statistic(metrics["heat_load"], "mean")
                << " sqrt(kg/m^3) (m/s)^3 s, flight " << Fixed(Statistic(metrics["flight_time_s"], "mean"), 1) << " s";
      std::cout << " (" << Outcomes(g["outcomes"]) << ")\n";
    }
  }
  const nlohmann::json& perf = summary["performance"];
  std::cout << "  " << perf["flights"].get<long>() << " flights in " << Fixed(perf["wall_s"].get<double>(), 2) << " s ("
            << Fixed(perf["flights_per_s"].get<double>(), 1) << " flights/s)";
  if (run_policy_reported(summary)) {
    std::cout << ", policy inference " << Fixed(perf["inference_us_per_action"].get<double>(), 1) << " us/action";
  }
  if (summary["compute"].contains("replanning")) {
    const nlohmann::json& g = summary["compute"]["replanning"];
    std::cout << ", re-plans " << Fixed(g["replans_per_flight"]["mean"].get<double>(), 1) << " per flight ("
              << g["failed_replans"].get<long>() << " not adopted), " << Fixed(g["replan_wall_s"]["p50"].get<double>(), 3)
              << " / " << Fixed(g["replan_wall_s"]["p95"].get<double>(), 3) << " s p50 / p95";
  }
  std::cout << "\n";
  if (summary.contains("oracle")) {
    for (const auto& [scenario, o] : summary["oracle"].items()) {
      std::cout << "  oracle, " << scenario << ": " << o["landable_cases"].get<long>() << " of " << o["cases"].get<long>()
                << " case(s) can land softly";
      for (const auto& [contender, g] : o["contenders"].items()) {
        std::cout << "; " << contender << " lands "
                  << (g["success_rate_over_landable"].is_number() ? Fixed(100.0 * g["success_rate_over_landable"].get<double>(), 1) + " %"
                                                                  : std::string("-"))
                  << " of them, heat regret "
                  << (g["heat_regret"]["mean"].is_number() ? Fixed(100.0 * g["heat_regret"]["mean"].get<double>(), 2) + " %"
                                                           : std::string("-"))
                  << " (mean)";
      }
      std::cout << "\n";
    }
  }
  std::cout << "  report: " << f.out_dir << "/report.html (also report.md, summary.json, flights.csv)\n";
  return 0;
}

CLI::App* AddConstantGridCommand(CLI::App& app, ConstantGridFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "constant-grid",
      "Fly every constant action on a grid in the training environment: the best constant policy "
      "is the bar a learned policy must clear");
  cmd->add_option("--config", f.config_path, "training config (its [environment] and reward)")
      ->capture_default_str();
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--alpha-step-deg", f.alpha_step_deg, "grid spacing of alpha, deg")->capture_default_str();
  cmd->add_option("--thrust-step-n", f.thrust_step_n, "grid spacing of thrust, N")->capture_default_str();
  cmd->add_option("--out", f.out_dir, "write grid.csv and best.json here");
  return cmd;
}

int RunConstantGrid(const ConstantGridFlags& f) {
  const Config config = LoadConfig(f.config_path, f.overrides);
  Require(std::isfinite(f.alpha_step_deg) && f.alpha_step_deg > 0.0, "--alpha-step-deg",
          f.alpha_step_deg, "must be finite and > 0");
  Require(std::isfinite(f.thrust_step_n) && f.thrust_step_n > 0.0, "--thrust-step-n", f.thrust_step_n,
          "must be finite and > 0");
  // each grid point is a full flight: bound the grid before computing it
  constexpr double kMaxGridPoints = 10000.0;
  Require((config.environment.alpha_max_deg - config.environment.alpha_min_deg) / f.alpha_step_deg <= kMaxGridPoints,
          "--alpha-step-deg", f.alpha_step_deg, "must leave at most 10000 grid points over the alpha range");
  Require((config.environment.thrust_max_n - config.environment.thrust_min_n) / f.thrust_step_n <= kMaxGridPoints,
          "--thrust-step-n", f.thrust_step_n, "must leave at most 10000 grid points over the thrust range");
  std::optional<StagedDirectory> out;
  if (!f.out_dir.empty()) out.emplace(f.out_dir, "constant-grid", "--out");
  LanderEnvOptions options = config.environment;
  options.initial_altitude_spread_km = 0.0;
  options.along_track_speed_spread = 0.0;
  LanderEnv env(BuildFlightModel(config.planet, config.atmosphere, config.vehicle), config.integrator, options);
  const BoxSpec& spec = env.action_spec();
  auto grid = [](double low, double high, double step) {
    std::vector<double> v;
    const long n = static_cast<long>(std::floor((high - low) / step + 1e-9));
    for (long k = 0; k <= n; ++k) v.push_back(low + k * step);
    if (high - v.back() > 1e-9 * std::max(1.0, std::fabs(high))) v.push_back(high);
    return v;
  };
  const std::vector<double> alphas = grid(options.alpha_min_deg, options.alpha_max_deg, f.alpha_step_deg);
  const std::vector<double> thrusts = spec.size() == 2 ? grid(options.thrust_min_n, options.thrust_max_n, f.thrust_step_n)
                                                       : std::vector<double>{options.fixed_thrust_n};
  std::ostringstream csv;
  csv << "alpha_deg,thrust_n,episode_return,outcome,touchdown_vertical_ms,touchdown_horizontal_ms,"
         "touchdown_speed_ms,mean_heating_rate,heat_load,flight_time_s,steps\n";
  nlohmann::json best;
  double best_return = -std::numeric_limits<double>::infinity();
  for (double alpha_deg : alphas) {
    for (double thrust_n : thrusts) {
      env.Reset(0);
      std::vector<double> action{alpha_deg / kRadToDeg};
      if (spec.size() == 2) action.push_back(thrust_n);
      StepResult r;
      double total = 0.0;
      do {
        r = env.Step(action);
        total += r.reward;
      } while (!r.done());
      const Simulator& sim = env.simulator();
      const double t = env.time_s();
      const double heat = sim.integrals().heat_load;
      const double speed = std::hypot(r.touchdown_vertical_ms, r.touchdown_horizontal_ms);
      csv << std::setprecision(10) << alpha_deg << ',' << thrust_n << ',' << total << ',' << ToString(r.end)
          << ',' << r.touchdown_vertical_ms << ',' << r.touchdown_horizontal_ms << ',' << speed << ','
          << (t > 0 ? heat / t : 0.0) << ',' << heat << ',' << t << ',' << env.steps() << '\n';
      if (total > best_return) {
        best_return = total;
        best = {{"alpha_deg", alpha_deg}, {"thrust_n", thrust_n}, {"episode_return", total},
                {"outcome", ToString(r.end)}, {"touchdown_vertical_ms", r.touchdown_vertical_ms},
                {"touchdown_horizontal_ms", r.touchdown_horizontal_ms}, {"touchdown_speed_ms", speed},
                {"mean_heating_rate", t > 0 ? heat / t : 0.0}, {"heat_load", heat},
                {"flight_time_s", t}, {"steps", env.steps()}};
      }
    }
  }
  best["config_source"] = config.source;
  best["grid"] = {{"alpha_deg", alphas}, {"thrust_n", thrusts}};
  std::cout << "best constant policy of " << alphas.size() * thrusts.size() << ": alpha "
            << best["alpha_deg"].get<double>() << " deg, thrust " << best["thrust_n"].get<double>()
            << " N: return " << Fixed(best_return, 4) << ", " << best["outcome"].get<std::string>()
            << " at " << Fixed(best["touchdown_vertical_ms"].get<double>(), 3) << " m/s down, "
            << Fixed(best["touchdown_horizontal_ms"].get<double>(), 3) << " m/s along, flight "
            << Fixed(best["flight_time_s"].get<double>(), 1) << " s, mean heating rate "
            << std::setprecision(6) << best["mean_heating_rate"].get<double>() << "\n";
  if (!f.out_dir.empty()) {
    WriteTextAtomic(out->File("grid.csv"), csv.str());
    WriteJson(out->File("best.json"), best);
    out->Commit();
    std::cout << "  wrote " << f.out_dir << "/{grid.csv,best.json}\n";
  }
  return 0;
}

CLI::App* AddPolicyCommand(CLI::App& app, PolicyFlags& f) {
  CLI::App* cmd = app.add_subcommand("policy", "Check an exported policy file: its contract, metadata and actions");
  cmd->add_option("policy", f.policy_path, "TorchScript policy (.pt)")->required();
  cmd->add_option("--state", f.state,
                  "evaluate at this observation: r_km ur_kms ut_kms (and aero_acceleration_ms2 for a "
                  "policy that observes it)")
      ->expected(3, 4);
  return cmd;
}

int RunPolicy(const PolicyFlags& f) {
  Policy policy = Policy::Load(f.policy_path, "policy");
  std::cout << "policy " << f.policy_path << ": " << policy.action_names.size() << " action(s)";
  for (std::size_t i = 0; i < policy.action_names.size(); ++i) {
    std::cout << (i ? ", " : " ") << policy.action_names[i] << " in [" << policy.action_low[i] << ", "
              << policy.action_high[i] << "]";
  }
  // the metadata, indented (its config_toml is long: the policy's training config)
  nlohmann::json brief = policy.metadata;
  brief.erase("config_toml");
  std::string pretty = brief.dump(2);
  for (std::size_t at = 0; (at = pretty.find('\n', at)) != std::string::npos; at += 3) pretty.replace(at, 1, "\n  ");
  std::cout << "\n  metadata (config_toml left out): " << pretty << "\n";
  if (!f.state.empty()) {
    Observation o;
    o.size = static_cast<int>(f.state.size());
    for (int j = 0; j < o.size; ++j) o[j] = f.state[j];
    const std::size_t width = ObservationNames(policy.observation_set).size();
    Require(f.state.size() == width, "--state", f.state.size(),
            "must give " + std::to_string(width) + " values: the policy observes " + ToString(policy.observation_set));
    const std::vector<double> action = policy.Act(o);
    std::cout << "  action at [";
    for (int j = 0; j < o.size; ++j) std::cout << (j ? ", " : "") << f.state[j];
    std::cout << "]:";
    for (double a : action) std::cout << " " << std::setprecision(9) << a;
    std::cout << "\n  alpha = " << Fixed(action[0] * kRadToDeg, 2) << " deg (" << Fixed(action[0], 4) << " rad)";
    if (action.size() > 1) std::cout << ", thrust = " << Fixed(action[1], 1) << " N";
    std::cout << "\n";
  }
  return 0;
}

}  // namespace titanrl
