#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <optional>
#include <thread>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/demonstration_library.h"
#include "app/learning_commands.h"
#include "app/solution_file.h"
#include "control/guidance.h"
#include "eval/evaluator.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/mpi_world.h"
#include "util/parallel.h"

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
  struct sigaction old_int_ {
  }, old_term_{};
};

std::string Duration(double s) {
  const long total = static_cast<long>(s + 0.5);
  std::ostringstream out;
  if (total >= 3600) out << total / 3600 << "h";
  if (total >= 60) out << (total / 60) % 60 << "m";
  out << total % 60 << "s";
  return out.str();
}

// The flags over the config's [training] values; returns the fields they set (FlagFields names
// the flag in an error).
FlagFields ApplyTrainFlags(const TrainFlags& f, Config& config) {
  FlagFields flags;
  if (f.seed) {
    Require(*f.seed >= 0, "--seed", *f.seed, "must be >= 0");
    config.training.seed = static_cast<std::uint64_t>(*f.seed);
  }
  flags.Apply(f.episodes, config.training.max_episodes, "training.max_episodes", "--episodes");
  flags.Apply(f.budget_s, config.training.wall_budget_s, "training.wall_budget_s", "--budget-s");
  flags.Apply(f.num_envs, config.training.num_envs, "training.num_envs", "--num-envs");
  if (f.threads) {
    // an int field: a value beyond its range stays beyond the rule's range
    config.training.threads = static_cast<int>(std::clamp(*f.threads, -1L, 1L << 20));
    flags.Set("training.threads", "--threads");
  }
  return flags;
}

// Checks and prepares the run directory: never another run's files or a shipped policy,
// one training at a time (an advisory lock held until this process ends), the temporaries of
// a killed run removed. Returns the directory.
std::string PrepareRunDirectory(const TrainFlags& f) {
  const std::string run_dir = f.run_dir.empty()
                                  ? "runs/" + std::filesystem::path(f.config_path).stem().string()
                                  : f.run_dir;
  if (!f.resume && std::filesystem::exists(run_dir + "/checkpoint.pt")) {
    throw InputError(FieldMessage(
        "--run", run_dir,
        "already holds a checkpoint; pass --resume to continue it or choose another --run"));
  }
  for (const char* file : {"/policy.pt", "/best_policy.pt"}) {
    if (!std::filesystem::exists(run_dir + "/checkpoint.pt") &&
        std::filesystem::exists(run_dir + file)) {
      throw InputError(
          FieldMessage("--run", run_dir,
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
      Require(
          fs::is_empty(run_dir, ec) || fs::exists(run_dir + "/.titanrl-train.lock", ec), "--run",
          run_dir,
          "holds files that no titanrl train wrote (no .titanrl-train.lock): choose another --run");
    }
  }
  EnsureDirectory(run_dir, "--run");
  // one training per run directory at a time: an advisory lock held until this process ends
  const int lock_fd =
      ::open((run_dir + "/.titanrl-train.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd < 0 || ::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    throw InputError(
        FieldMessage("--run", run_dir, "is in use by another titanrl train (its lock is held)"));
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

  return run_dir;
}

// A solved plan as a demonstration flies it: its schedule, and the flare altitude (when >= 0)
// where the plan ends with an approach to the flare altitude and a flare to the ground.
DemonstrationPlan DemonstrationPlanOf(const std::vector<SolutionSegment>& segments,
                                      double flare_altitude_m) {
  DemonstrationPlan plan;
  plan.schedule = ScheduleOf(segments);
  const std::size_t n = segments.size();
  if (flare_altitude_m >= 0.0 && n >= 2 && segments[n - 1].ends == SegmentEnding::kGround &&
      segments[n - 2].ends == SegmentEnding::kFlareAltitude) {
    plan.flare_altitude_km = flare_altitude_m / kMetersPerKm;
  }
  return plan;
}

// training.demonstration_replanning: `plan` re-solved from the flight's state with `model` (the
// one the demonstration flies in) at the guidance's re-plan points, with its iterations and no
// wall limit; a converged re-plan is flown on, anything else keeps the current plan.
void FlyClosedLoop(const GuidanceOptions& guidance, std::shared_ptr<const FlightModel> model,
                   LandingPlan plan, Demonstration* demo) {
  plan.options.max_iterations = guidance.max_iterations;
  plan.options.max_wall_s = 0.0;
  const bool fit_grid = guidance.fit_grid;
  demo->replanner = [model, plan, fit_grid]() -> DemonstrationReplanner {
    auto current = std::make_shared<LandingPlan>(plan);
    return
        [model, current, fit_grid](double t_s, const State& x) -> std::optional<DemonstrationPlan> {
          LandingPlan next;
          try {
            if (!Replan(model, *current, t_s, x, &next, fit_grid) || !next.result.success)
              return {};
          } catch (const std::exception& e) {
            spdlog::debug("demonstration re-plan at t = {:.1f} s failed: {}", t_s, e.what());
            return {};
          }
          *current = std::move(next);
          return DemonstrationPlanOf(current->result.segments, current->result.flare_altitude_m);
        };
  };
  demo->replan_interval_s = guidance.replan_interval_s;
  demo->replan_altitudes_km.clear();
  for (double h_m : guidance.replan_altitudes_m) {
    demo->replan_altitudes_km.push_back(h_m / kMetersPerKm);
  }
}

// `plan` with its touchdown limits tightened by training.demonstration_touchdown_margin_ms.
LandingPlan WithDemonstrationMargin(const TrainingOptions& t, LandingPlan plan) {
  TouchdownLimits& limits = plan.options.touchdown;
  const double margin_ms = t.demonstration_touchdown_margin_ms;
  Require(margin_ms < limits.max_vertical_speed_ms && margin_ms < limits.max_horizontal_speed_ms,
          "training.demonstration_touchdown_margin_ms", margin_ms,
          "must be below the first demonstration's touchdown limits (" +
              Fixed(limits.max_vertical_speed_ms, 3) + " m/s down, " +
              Fixed(limits.max_horizontal_speed_ms, 3) + " m/s along)");
  limits.max_vertical_speed_ms -= margin_ms;
  limits.max_horizontal_speed_ms -= margin_ms;
  return plan;
}

// Whether a demonstration solve is flown: a success, or with
// training.demonstration_keep_feasible a flyable point within the constraint tolerance.
bool Usable(const TrainingOptions& t, const OptimalControlResult& r,
            const OptimalControlOptions& solved_options) {
  if (r.segments.empty()) return false;
  return r.success || (t.demonstration_keep_feasible &&
                       Adopts(ReplanAdoption::kFeasible, r, solved_options.constraint_tolerance));
}

// The first demonstration's plan re-solved (nominal model, from the plan itself) to the limits
// that WithDemonstrationMargin tightened, so that it lands inside them as the cases do; the
// solved plan becomes `reference` (what the cases and re-plans start from) and `demo`'s plan.
// A solve that does not succeed keeps the plan as it is (logged). `solved` records the solve.
void ResolveInsideMargin(const TrainingOptions& t, const std::shared_ptr<const FlightModel>& model,
                         double initial_altitude_km, const FlightCase& nominal,
                         LandingPlan* reference, Demonstration* demo,
                         DemonstrationLibrary* solved) {
  const auto start = std::chrono::steady_clock::now();
  OptimalControlOptions solved_options;
  const OptimalControlResult r =
      SolveCaseOptimum(model, *reference, DispersedStart(*model, initial_altitude_km, 1.0),
                       static_cast<int>(t.demonstration_max_iterations), 0.0,
                       CaseSolves::kFittedFirst, &solved_options);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!Usable(t, r, solved_options)) {
    spdlog::warn(
        "first demonstration: not re-solved inside the margin ({} after {} iterations, {:.1f} "
        "s); its plan flies as it is",
        ToString(r.status), r.iterations, wall_s);
    return;
  }
  spdlog::info(
      "first demonstration: re-solved inside the margin ({} after {} iterations), heat load "
      "{:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along ({:.1f} s)",
      ToString(r.status), r.iterations, r.cost, r.touchdown_time_s, r.vertical_speed_ms,
      r.horizontal_speed_ms, wall_s);
  demo->plan = DemonstrationPlanOf(r.segments, r.flare_altitude_m);
  *reference = LandingPlan{solved_options, reference->integrator, r};
  solved->first = SolvedDemonstrationOf(nominal, r);
}

// training.demonstration_cases: cases of the demonstration stream, each one's optimum solved
// from `reference` (to its touchdown limits, which WithDemonstrationMargin tightened) with the
// case's model on both cores; a case whose solve does not succeed is left out (logged).
// `library` records the solves kept.
void AddDemonstrationCases(const Config& config, const LandingPlan& reference, TrainerSetup* setup,
                           DemonstrationLibrary* library) {
  const TrainingOptions& t = config.training;
  Validate(setup->dispersions, "evaluation");
  std::mt19937_64 rng = CaseRng(t.seed, CaseStream::kDemonstration);
  CaseModels models(setup->model->planet(), setup->density_interpolation, setup->model->vehicle());
  std::vector<FlightCase> cases;
  std::vector<std::shared_ptr<const FlightModel>> case_models;
  for (long k = 0; k < t.demonstration_cases; ++k) {
    cases.push_back(DrawCase(setup->dispersions, setup->nominal_case, rng));
    case_models.push_back(models.For(cases.back()));
  }
  std::vector<OptimalControlResult> solved(cases.size());
  std::vector<OptimalControlOptions> solved_options(cases.size());
  std::vector<double> wall_s(cases.size(), 0.0);
  const long threads = std::max(1u, std::thread::hardware_concurrency());
  ParallelFor(t.demonstration_cases, threads, [&](long k) {
    const State x0 =
        DispersedStart(*case_models[k], cases[k].initial_altitude_km, cases[k].along_track_scale);
    const auto start = std::chrono::steady_clock::now();
    solved[k] = SolveCaseOptimum(case_models[k], reference, x0,
                                 static_cast<int>(t.demonstration_max_iterations), 0.0,
                                 CaseSolves::kFittedFirst, &solved_options[k]);
    wall_s[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  });
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const OptimalControlResult& r = solved[k];
    spdlog::info(
        "demonstration case {}: {} x{:.3f}, start {:.2f} km: {} after {} iterations, heat load "
        "{:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along ({:.1f} s)",
        k + 1, cases[k].atmosphere_table, cases[k].density_scale, cases[k].initial_altitude_km,
        ToString(r.status), r.iterations, r.cost, r.touchdown_time_s, r.vertical_speed_ms,
        r.horizontal_speed_ms, wall_s[k]);
    if (!Usable(t, r, solved_options[k])) {
      spdlog::warn("demonstration case {}: not solved ({}), left out", k + 1, ToString(r.status));
      ++library->left_out;
      continue;
    }
    if (!r.success) {
      spdlog::info("demonstration case {}: kept, feasible at the iteration cap", k + 1);
    }
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(r.segments, r.flare_altitude_m);
    demo.flight_case = cases[k];
    if (t.demonstration_replanning) {
      FlyClosedLoop(config.guidance, case_models[k], {solved_options[k], reference.integrator, r},
                    &demo);
    }
    setup->demonstrations.push_back(demo);
    library->cases.push_back(SolvedDemonstrationOf(cases[k], r));
  }
}

// The demonstration cases of a library (training.demonstration_library), flown as the solves
// that wrote it would be.
void AddLibraryCases(const DemonstrationLibrary& library, TrainerSetup* setup) {
  for (std::size_t k = 0; k < library.cases.size(); ++k) {
    const SolvedDemonstration& d = library.cases[k];
    spdlog::info(
        "demonstration case {} (library, seed {}): {} x{:.3f}, start {:.2f} km: {} after {} "
        "iterations, heat load {:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s "
        "along",
        k + 1, library.seed, d.flight_case.atmosphere_table, d.flight_case.density_scale,
        d.flight_case.initial_altitude_km, d.status, d.iterations, d.cost, d.touchdown_time_s,
        d.vertical_speed_ms, d.horizontal_speed_ms);
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(d.segments, d.flare_altitude_m);
    demo.flight_case = d.flight_case;
    setup->demonstrations.push_back(demo);
  }
}

// What the trainer needs from a config, its demonstrations read and checked. Their solves are
// read from training.demonstration_library when it is set, unless `written` asks for them to be
// solved (and recorded there).
TrainerSetup TrainerSetupOf(const Config& config, const std::string& run_dir, bool plots,
                            DemonstrationLibrary* written = nullptr) {
  TrainerSetup setup;
  setup.model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  setup.integrator = config.integrator;
  setup.environment = config.environment;
  setup.ddpg = config.ddpg;
  setup.noise = config.noise;
  setup.training = config.training;
  setup.dispersions = config.evaluation.dispersions;
  setup.nominal_case =
      NominalCase(config.atmosphere, config.vehicle, config.environment.initial_altitude_km);
  setup.density_interpolation = config.atmosphere.density_interpolation;
  // the first demonstration's plan, for the demonstration cases and closed-loop re-plans
  std::optional<LandingPlan> reference;
  const auto start = std::chrono::steady_clock::now();
  std::optional<DemonstrationLibrary> library;
  if (!config.training.demonstration_library.empty() && written == nullptr) {
    library = ReadDemonstrationLibrary(config.training.demonstration_library, config);
  }
  DemonstrationLibrary solved;
  for (const std::string& path : config.training.demonstrations) {
    const nlohmann::json solution = ReadSolutionJson(path, "training.demonstrations");
    const double h0 = solution["initial_altitude_km"].get<double>();
    Require(std::fabs(h0 - config.environment.initial_altitude_km) <= 1e-9,
            "training.demonstrations " + path + " initial_altitude_km", h0,
            "must equal environment.initial_altitude_km (" +
                Fixed(config.environment.initial_altitude_km, 3) +
                "): a demonstration is flown from the environment's start");
    const bool has_flare =
        solution.contains("flare_altitude_m") && solution["flare_altitude_m"].is_number();
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(SolutionSegments(solution, "training.demonstrations"),
                                    has_flare ? solution["flare_altitude_m"].get<double>() : -1.0);
    demo.plan.schedule.Validate("training.demonstrations " + path);
    const bool first = setup.demonstrations.empty();
    if (first &&
        (config.training.demonstration_cases > 0 || config.training.demonstration_replanning)) {
      reference = WithDemonstrationMargin(
          config.training, LandingPlanFromSolution(solution, path, "training.demonstrations"));
      if (library) {
        if (library->first) {
          demo.plan =
              DemonstrationPlanOf(library->first->segments, library->first->flare_altitude_m);
        }
      } else if (config.training.demonstration_touchdown_margin_ms > 0.0) {
        ResolveInsideMargin(config.training, setup.model, h0, setup.nominal_case, &*reference,
                            &demo, &solved);
      }
      if (config.training.demonstration_replanning) {
        FlyClosedLoop(config.guidance, setup.model, *reference, &demo);
      }
    }
    setup.demonstrations.push_back(demo);
  }
  if (library) {
    AddLibraryCases(*library, &setup);
  } else if (reference && config.training.demonstration_cases > 0) {
    AddDemonstrationCases(config, *reference, &setup, &solved);
  }
  if (written != nullptr) {
    solved.key = DemonstrationKey(config);
    solved.seed = config.training.seed;
    *written = std::move(solved);
  }
  if (reference) {  // the solves count as training time
    setup.preparation_wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  setup.config_toml = ToToml(config);
  setup.config_source = config.source;
  setup.run_dir = run_dir;
  setup.plots = plots;
  return setup;
}

// The final deterministic rollout (Figure 15.13): trajectory.csv, the figure and summary.json.
void WriteFinalRollout(const TrainFlags& f, const Config& config, const std::string& run_dir,
                       StopReason reason, Trainer& trainer) {
  TrajectoryRecorder recorder(config.simulation.sample_interval_s);
  const auto rollout_start = std::chrono::steady_clock::now();
  const RolloutResult rollout = trainer.Rollout(&recorder);
  const double rollout_wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - rollout_start).count();
  const Simulator& sim = trainer.rollout_simulator();
  const SimStatus status = rollout.end == EpisodeEnd::kTouchdown ? SimStatus::kTouchdown
                           : rollout.end == EpisodeEnd::kIntegratorFailure
                               ? SimStatus::kIntegratorFailure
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
  summary["training"] = {
      {"stop_reason", ToString(reason)},
      {"episodes", trainer.episodes()},
      {"environment_steps", trainer.total_steps()},
      {"gradient_updates", trainer.total_updates()},
      {"wall_time_s", trainer.wall_s()},
      {"seed", config.training.seed},
      {"last_average_reward",
       trainer.history().empty() ? 0.0 : trainer.history().back().average_reward},
      {"policy", trainer.policy_path()},
      {"best_policy", trainer.best_policy_path()},
      {"best_policy_episode", trainer.best_episode()},
      {"best_policy_return", trainer.best_return()},
      {"checkpoint", trainer.checkpoint_path()}};
  summary["config_source"] = config.source;
  WriteTrajectoryCsv(run_dir + "/trajectory.csv", recorder.samples());
  if (f.plot_format != "none") {
    WriteTrajectoryPlot(run_dir + "/trajectory." + f.plot_format, recorder.samples(),
                        "trained policy (" + run_dir + ", episode " +
                            std::to_string(trainer.episodes()) + "): " + OutcomeTitle(summary));
  }
  WriteJson(run_dir + "/summary.json", summary);
  PrintSummary(
      "policy rollout (" + ToString(rollout.end) + ", reward " + Fixed(rollout.reward, 3) + ")",
      summary);
}

// --write-demonstrations: the config's demonstration solves written as a library.
int WriteDemonstrations(const TrainFlags& f, const Config& config) {
  const TrainingOptions& t = config.training;
  Require(t.demonstration_cases > 0 || t.demonstration_touchdown_margin_ms > 0.0,
          "--write-demonstrations", f.write_demonstrations,
          "needs training.demonstration_cases > 0 or demonstration_touchdown_margin_ms > 0 (the "
          "solves it writes)");
  Require(!t.demonstration_replanning, "--write-demonstrations", f.write_demonstrations,
          "cannot be used with training.demonstration_replanning (re-plans solve along the "
          "flights)");
  RequireParentDirectory(f.write_demonstrations, "--write-demonstrations");
  DemonstrationLibrary library;
  const TrainerSetup setup = TrainerSetupOf(config, "", false, &library);
  WriteDemonstrationLibrary(f.write_demonstrations, library, config);
  std::cout << "  demonstrations: the first "
            << (library.first ? "re-solved" : "as its file has it") << ", " << library.cases.size()
            << " case(s) kept, " << library.left_out << " left out (seed " << library.seed
            << ", key " << library.key << ", " << Duration(setup.preparation_wall_s)
            << ")\n  wrote " << f.write_demonstrations << "\n";
  return 0;
}

}  // namespace

CLI::App* AddTrainCommand(CLI::App& app, TrainFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "train", "Train a DDPG landing policy (chapter 15.7); checkpoints and exports TorchScript");
  cmd->add_option("--config", f.config_path,
                  "training config ([environment], [ddpg], [noise], [training])")
      ->capture_default_str();
  AddSetOption(cmd, &f.overrides);
  CLI::Option* run =
      cmd->add_option("--run", f.run_dir,
                      "run directory for metrics.csv, checkpoint.pt, policy.pt, plots (default "
                      "runs/<config name>)");
  cmd->add_option(
      "--seed", f.seed,
      "training seed: networks, noise, sampling, starts (default: the config's training.seed)");
  CLI::Option* episodes =
      cmd->add_option("--episodes", f.episodes,
                      "episodes in all, counting those before a --resume (default: the config's "
                      "training.max_episodes)");
  CLI::Option* budget = cmd->add_option(
      "--budget-s", f.budget_s,
      "stop after this many seconds of training, 0 = no budget (default: the config's "
      "training.wall_budget_s)");
  CLI::Option* num_envs =
      cmd->add_option("--num-envs", f.num_envs,
                      "environments stepped together (default: the config's training.num_envs)");
  cmd->add_option("--threads", f.threads,
                  "libtorch threads, 1 = reproducible (default: the config's training.threads)");
  CLI::Option* resume =
      cmd->add_flag("--resume", f.resume, "continue the run from its checkpoint.pt");
  cmd->add_option(
         "--write-demonstrations", f.write_demonstrations,
         "solve the config's demonstrations (the cases of --seed's demonstration stream), "
         "write them to this file for training.demonstration_library and stop: no training")
      ->excludes(resume)
      ->excludes(run)
      ->excludes(episodes)
      ->excludes(budget)
      ->excludes(num_envs);
  AddPlotFormatOption(cmd, &f.plot_format,
                      "the training curve at each checkpoint and the final rollout's trajectory");
  return cmd;
}

int RunTrain(const TrainFlags& f, bool* interrupted) {
  Config config = LoadConfig(f.config_path, f.overrides);
  ApplyTrainFlags(f, config).Validate(config);
  if (!f.write_demonstrations.empty()) return WriteDemonstrations(f, config);
  const std::string run_dir = PrepareRunDirectory(f);
  const TrainerSetup setup = TrainerSetupOf(config, run_dir, f.plot_format != "none");
  Trainer trainer(setup);
  if (f.resume) {
    trainer.Resume();
    spdlog::info("resumed {} at episode {} ({} environment steps, {} updates)", run_dir,
                 trainer.episodes(), trainer.total_steps(), trainer.total_updates());
  }
  WriteTextAtomic(run_dir + "/config.toml", setup.config_toml);
  const TrainingOptions& t = config.training;
  spdlog::info(
      "training {} from {}: up to {} episodes{}{}, {} environment(s), seed {}, {} thread(s)",
      run_dir, config.source, t.max_episodes,
      t.wall_budget_s > 0.0 ? ", budget " + Duration(t.wall_budget_s) : "",
      t.stop_on_average_reward ? ", stop at average reward " + Fixed(t.stop_average_reward, 1) : "",
      t.num_envs, t.seed, t.threads);

  const bool tty = f.progress_line && ::isatty(STDERR_FILENO) != 0;
  auto progress = [&](const EpisodeMetrics& m, double remaining_s) {
    if (tty) std::cerr << "\r\033[K";
    spdlog::info(
        "episode {} steps {} reward {:.3f} avg {:.3f} Q0 {:.3f} {} v {:.3f}/{:.3f} m/s "
        "sigma {:.4f} {:.0f} upd/s {:.0f} steps/s",
        m.episode, m.steps, m.reward, m.average_reward, m.q0, m.outcome, m.touchdown_vertical_ms,
        m.touchdown_horizontal_ms, m.noise_sigma, m.updates_per_s, m.env_steps_per_s);
    if (tty) {
      double left = remaining_s;
      if (t.wall_budget_s > 0.0) left = std::min(left, t.wall_budget_s - m.wall_s);
      std::cerr << "[train] episode " << m.episode << "/" << t.max_episodes << "  "
                << Fixed(m.env_steps_per_s, 0) << " steps/s  " << Fixed(m.updates_per_s, 0)
                << " upd/s  elapsed " << Duration(m.wall_s) << "  left ~"
                << Duration(std::max(left, 0.0)) << std::flush;
    }
  };
  StopReason reason;
  {
    StopSignals signals;
    reason = trainer.Train(&g_stop_requested, progress);
  }
  if (interrupted != nullptr) *interrupted = reason == StopReason::kInterrupted;
  if (tty) std::cerr << "\r\033[K";
  spdlog::info("stopped: {} after {} episodes, {} environment steps, {} updates, {}",
               ToString(reason), trainer.episodes(), trainer.total_steps(), trainer.total_updates(),
               Duration(trainer.wall_s()));

  WriteFinalRollout(f, config, run_dir, reason, trainer);
  std::cout
      << "  training: " << ToString(reason) << " after " << trainer.episodes() << " episodes in "
      << Duration(trainer.wall_s()) << "; best deterministic return "
      << Fixed(trainer.best_return(), 3) << " at episode " << trainer.best_episode()
      << " (best_policy.pt)\n  wrote " << run_dir
      << "/{metrics.csv,evaluations.csv,checkpoint.pt,policy.pt,best_policy.pt,training_curve.png,"
         "trajectory.csv,summary.json,config.toml}\n";
  return 0;
}

}  // namespace titanrl
