#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/demonstration_library.h"
#include "app/learning_commands.h"
#include "app/solution_file.h"
#include "app/train_setup.h"
#include "control/guidance.h"
#include "eval/evaluator.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/csv.h"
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
std::string MemberDir(const std::string& run_dir, long k) {
  return run_dir + "/member" + std::to_string(k);
}

std::string PrepareRunDirectory(const TrainFlags& f, long members) {
  const std::string run_dir = f.run_dir.empty()
                                  ? "runs/" + std::filesystem::path(f.config_path).stem().string()
                                  : f.run_dir;
  // a single learner's checkpoint, or the first member's
  const bool has_checkpoint = std::filesystem::exists(run_dir + "/checkpoint.pt") ||
                              std::filesystem::exists(MemberDir(run_dir, 1) + "/checkpoint.pt");
  if (!f.resume && has_checkpoint) {
    throw InputError(FieldMessage(
        "--run", run_dir,
        "already holds a checkpoint; pass --resume to continue it or choose another --run"));
  }
  for (const char* file : {"/policy.pt", "/best_policy.pt"}) {
    if (!has_checkpoint && std::filesystem::exists(run_dir + file)) {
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
  if (lock_fd < 0) {
    throw InputError(FieldMessage("--run", run_dir,
                                  std::string("its lock file .titanrl-train.lock cannot be opened "
                                              "for writing (") +
                                      std::strerror(errno) +
                                      "): a run is trained by a user who "
                                      "may write to its directory"));
  }
  if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    throw InputError(
        FieldMessage("--run", run_dir, "is in use by another titanrl train (its lock is held)"));
  }
  for (const std::string& dir : TrainerDirs(run_dir, members)) {
    if (!std::filesystem::is_directory(dir)) continue;
    // checkpoint and plot temporaries of a run that was killed
    if (const int stale = RemoveStaleTemporaries(dir); stale > 0) {
      spdlog::info("removed {} temporary file(s) that a killed run left in {}", stale, dir);
    }
    if (!f.resume) {  // a run that never reached a checkpoint leaves nothing to keep
      for (const char* file : {"/metrics.csv", "/evaluations.csv"}) {
        std::error_code ec;
        std::filesystem::remove(dir + file, ec);
      }
    }
  }

  return run_dir;
}

// The final deterministic rollout (Figure 15.13) into the trainer's run directory:
// trajectory.csv, the figure and summary.json (returned; printed with `print`).
nlohmann::json WriteFinalRollout(const TrainFlags& f, const Config& config, StopReason reason,
                                 Trainer& trainer, bool print) {
  const std::string& run_dir = trainer.run_dir();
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
      {"seed", trainer.seed()},
      {"last_average_reward",
       trainer.history().empty() ? 0.0 : trainer.history().back().average_reward},
      {"policy", trainer.policy_path()},
      {"best_policy", trainer.best_policy_path()},
      {"best_policy_episode", trainer.best_episode()},
      {"best_policy_score", trainer.best_return()},
      {"reverts", trainer.reverts()},
      {"attempts", trainer.attempts()},
      {"expert_label_flights", trainer.expert_label_flights()},
      {"expert_labels_cloned", trainer.expert_labels_cloned()},
      {"checkpoint", trainer.checkpoint_path()}};
  summary["config_source"] = config.source;
  WriteTrajectoryCsv(run_dir + "/trajectory.csv", recorder.samples());
  if (f.plot_format != "none") {
    WriteTrajectoryPlot(run_dir + "/trajectory." + f.plot_format, recorder.samples(),
                        "trained policy (" + run_dir + ", episode " +
                            std::to_string(trainer.episodes()) + "): " + OutcomeTitle(summary));
  }
  WriteJson(run_dir + "/summary.json", summary);
  if (print) {
    PrintSummary(
        "policy rollout (" + ToString(rollout.end) + ", reward " + Fixed(rollout.reward, 3) + ")",
        summary);
  }
  return summary;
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
  RequireDemonstrationLibraryOutput(f.write_demonstrations, "--write-demonstrations");
  DemonstrationLibrary library;
  const TrainerSetup setup = TrainerSetupOf(config, "", false, &library);
  WriteDemonstrationLibrary(f.write_demonstrations, "--write-demonstrations", library, config);
  std::cout << "  demonstrations: the first "
            << (library.first ? "re-solved" : "as its file has it") << ", " << library.cases.size()
            << " case(s) kept, " << library.left_out << " left out (seed " << library.seed
            << ", key " << library.key << ", " << Duration(setup.preparation_wall_s)
            << ")\n  wrote " << f.write_demonstrations << "\n";
  return 0;
}

// Member k's seed: the run's for the first, a hash of the run's and k for the others (below
// 2^53, so that it reads back from TOML and JSON exactly).
std::uint64_t MemberSeed(std::uint64_t seed, long k) {
  if (k == 1) return seed;
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(k);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return (z ^ (z >> 31)) >> 11;
}

using MemberProgress = std::function<void(long k, const EpisodeMetrics&, double remaining_s)>;

// Trains the members, each on its own thread (a single learner on this one). The first error
// stops the others at their next round and is rethrown once all have stopped.
std::vector<StopReason> TrainMembers(std::vector<std::unique_ptr<Trainer>>& trainers, int threads,
                                     const MemberProgress& progress) {
  std::vector<StopReason> reasons(trainers.size(), StopReason::kNone);
  auto train = [&](std::size_t k) {
    return trainers[k]->Train(&g_stop_requested, [&, k](const EpisodeMetrics& m, double left) {
      progress(static_cast<long>(k) + 1, m, left);
    });
  };
  if (trainers.size() == 1) {
    reasons[0] = train(0);
    return reasons;
  }
  std::vector<std::exception_ptr> errors(trainers.size());
  std::vector<std::thread> workers;
  for (std::size_t k = 0; k < trainers.size(); ++k) {
    workers.emplace_back([&, k] {
      try {
        torch::set_num_threads(threads);  // this thread's own BLAS and intra-op threads
        reasons[k] = train(k);
      } catch (...) {
        errors[k] = std::current_exception();
        g_stop_requested.store(true);
      }
    });
  }
  for (auto& w : workers) w.join();
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  return reasons;
}

// A file copied whole to `to` (replaced atomically).
void CopyFileAtomic(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + from);
  WriteFileAtomic(to, [&](std::ostream& out) { out << in.rdbuf(); });
}

// training.members > 1: the best member's files as the run's own (the best checkpoint score,
// the first member on a tie), and summary.json with every member's numbers.
void WriteBestMember(const std::string& run_dir,
                     const std::vector<std::unique_ptr<Trainer>>& trainers,
                     const std::vector<StopReason>& reasons,
                     std::vector<nlohmann::json> summaries) {
  std::size_t best = 0;
  nlohmann::json members = nlohmann::json::array();
  for (std::size_t k = 0; k < trainers.size(); ++k) {
    const Trainer& t = *trainers[k];
    if (t.best_return() > trainers[best]->best_return()) best = k;
    members.push_back({{"member", k + 1},
                       {"run", t.run_dir()},
                       {"seed", t.seed()},
                       {"stop_reason", ToString(reasons[k])},
                       {"episodes", t.episodes()},
                       {"wall_time_s", t.wall_s()},
                       {"best_policy_episode", t.best_episode()},
                       {"best_policy_score", t.best_return()}});
    std::cout << "  member " << k + 1 << " (seed " << t.seed() << "): " << ToString(reasons[k])
              << " after " << t.episodes() << " episodes; best score " << Fixed(t.best_return(), 3)
              << " at episode " << t.best_episode() << "\n";
  }
  const Trainer& chosen = *trainers[best];
  // its policies, and what a report or a reader of the run looks for beside them
  for (const char* file : {"best_policy.pt", "policy.pt", "metrics.csv", "evaluations.csv",
                           "trajectory.csv", "trajectory.png", "training_curve.png"}) {
    const std::string from = chosen.run_dir() + "/" + file;
    if (std::filesystem::exists(from)) CopyFileAtomic(from, run_dir + "/" + file);
  }
  nlohmann::json summary = std::move(summaries[best]);
  summary["training"]["best_member"] = best + 1;
  summary["training"]["members"] = members;
  summary["training"]["best_policy"] = run_dir + "/best_policy.pt";
  summary["training"]["policy"] = run_dir + "/policy.pt";
  WriteJson(run_dir + "/summary.json", summary);
  std::cout << "  best: member " << best + 1 << " (" << chosen.run_dir()
            << "): its policies, metrics, evaluations, trajectory and training curve copied to "
            << run_dir << "\n";
}

}  // namespace

std::vector<std::string> TrainerDirs(const std::string& run_dir, long members) {
  if (members == 1) return {run_dir};
  std::vector<std::string> dirs;
  for (long k = 1; k <= members; ++k) dirs.push_back(MemberDir(run_dir, k));
  return dirs;
}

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
      "stop when the run has trained this many seconds, counted from the run's start (a "
      "--resume goes on from the time already spent; the checkpoint and export after the last "
      "episode come on top), 0 = no budget (default: the config's training.wall_budget_s)");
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

// The last checkpoint's selection flights, for the live line ("" before the first).
std::string SelectionText(const Trainer& trainer) {
  const std::optional<SelectionResult>& e = trainer.last_selection();
  if (!e) return "";
  return std::string(" | selection: nominal ") + (e->nominal.soft ? "soft" : "not soft") +
         (e->cases > 0
              ? ", " + std::to_string(e->successes) + "/" + std::to_string(e->cases) + " soft"
              : std::string());
}

// What best_policy.pt did at its selection (its evaluations.csv row): ", nominal touchdown
// 1.067/2.630 m/s, 16 of 16 selection cases soft"; "" without the row.
std::string BestSelectionText(const Trainer& trainer) {
  const std::string path = trainer.run_dir() + "/evaluations.csv";
  if (!std::filesystem::exists(path)) return "";
  const std::vector<std::vector<std::string>> rows = ReadCsvRows(path);
  if (rows.size() < 2) return "";
  const long episode = CsvColumn(rows[0], "episode"), outcome = CsvColumn(rows[0], "outcome"),
             vertical = CsvColumn(rows[0], "touchdown_vertical_ms"),
             horizontal = CsvColumn(rows[0], "touchdown_horizontal_ms"),
             cases = CsvColumn(rows[0], "selection_cases"),
             successes = CsvColumn(rows[0], "selection_successes");
  const long width = std::max({episode, outcome, vertical, horizontal, cases, successes}) + 1;
  if (std::min({episode, outcome, vertical, horizontal, cases, successes}) < 0) return "";
  for (auto row = rows.rbegin(); row != rows.rend() - 1; ++row) {
    if (static_cast<long>(row->size()) < width ||
        (*row)[episode] != std::to_string(trainer.best_episode())) {
      continue;
    }
    std::string text = ", nominal " + (*row)[outcome];
    if ((*row)[outcome] == "touchdown") {
      // the project's own numbers (strtod does not throw on a damaged cell)
      const auto speed = [](const std::string& cell) {
        return Fixed(std::strtod(cell.c_str(), nullptr), 3);
      };
      text += " at " + speed((*row)[vertical]) + "/" + speed((*row)[horizontal]) + " m/s";
    }
    if ((*row)[cases] != "0")
      text += ", " + (*row)[successes] + " of " + (*row)[cases] + " selection cases soft";
    return text;
  }
  return "";
}

int RunTrain(const TrainFlags& f, bool* interrupted) {
  Config config = LoadConfig(f.config_path, f.overrides);
  ApplyTrainFlags(f, config).Validate(config);
  if (!f.write_demonstrations.empty()) return WriteDemonstrations(f, config);
  const TrainingOptions& t = config.training;
  const std::string run_dir = PrepareRunDirectory(f, t.members);
  const TrainerSetup setup = TrainerSetupOf(config, run_dir, f.plot_format != "none");
  std::vector<std::unique_ptr<Trainer>> trainers;
  const std::vector<std::string> dirs = TrainerDirs(run_dir, t.members);
  for (long k = 1; k <= t.members; ++k) {
    TrainerSetup member = setup;
    if (t.members > 1) {
      member.run_dir = dirs[k - 1];
      member.training.seed = MemberSeed(t.seed, k);
      member.selection_seed = t.seed;
      member.log_prefix = "member " + std::to_string(k) + " ";
    }
    trainers.push_back(std::make_unique<Trainer>(member));
    if (f.resume) {
      const Trainer& resumed = *trainers.back();
      trainers.back()->Resume();
      spdlog::info("resumed {} at episode {} ({} environment steps, {} updates)", member.run_dir,
                   resumed.episodes(), resumed.total_steps(), resumed.total_updates());
      if (t.wall_budget_s > 0.0 && resumed.wall_s() >= t.wall_budget_s) {
        spdlog::warn(
            "{} has trained {} of its {} budget (the budget counts from the run's start): no "
            "episode will run; a larger --budget-s continues it",
            member.run_dir, Duration(resumed.wall_s()), Duration(t.wall_budget_s));
      }
      if (resumed.episodes() >= t.max_episodes) {
        spdlog::warn(
            "{} has trained {} of its {} episodes: no episode will run; a larger "
            "--episodes continues it",
            member.run_dir, resumed.episodes(), t.max_episodes);
      }
    }
  }
  WriteTextAtomic(run_dir + "/config.toml", setup.config_toml);
  spdlog::info(
      "training {} from {}: up to {} episodes{}{}, {} environment(s), seed {}, {} thread(s){}",
      run_dir, config.source, t.max_episodes,
      t.wall_budget_s > 0.0 ? ", budget " + Duration(t.wall_budget_s) : "",
      t.stop_on_average_reward ? ", stop at average reward " + Fixed(t.stop_average_reward, 1) : "",
      t.num_envs, t.seed, t.threads,
      t.members > 1 ? ", " + std::to_string(t.members) + " members on their own threads" : "");

  const bool tty = f.progress_line && ::isatty(STDERR_FILENO) != 0;
  std::mutex print_mutex;
  auto progress = [&](long k, const EpisodeMetrics& m, double remaining_s) {
    std::lock_guard<std::mutex> lock(print_mutex);
    if (tty) std::cerr << "\r\033[K";
    spdlog::info(
        "{}episode {} steps {} reward {:.3f} avg {:.3f} Q0 {:.3f} {} v {:.3f}/{:.3f} m/s "
        "sigma {:.4f} {:.0f} upd/s {:.0f} steps/s{}",
        t.members > 1 ? "member " + std::to_string(k) + " " : "", m.episode, m.steps, m.reward,
        m.average_reward, m.q0, m.outcome, m.touchdown_vertical_ms, m.touchdown_horizontal_ms,
        m.noise_sigma, m.updates_per_s, m.env_steps_per_s, SelectionText(*trainers[k - 1]));
    if (tty) {
      double left = remaining_s;
      if (t.wall_budget_s > 0.0) left = std::min(left, t.wall_budget_s - m.wall_s);
      std::cerr << "[train] " << (t.members > 1 ? "member " + std::to_string(k) + " " : "")
                << "episode " << m.episode << "/" << t.max_episodes << "  "
                << Fixed(m.env_steps_per_s, 0) << " steps/s  " << Fixed(m.updates_per_s, 0)
                << " upd/s  elapsed " << Duration(m.wall_s) << "  left ~"
                << Duration(std::max(left, 0.0)) << std::flush;
    }
  };
  std::vector<StopReason> reasons;
  {
    StopSignals signals;
    reasons = TrainMembers(trainers, t.threads, progress);
  }
  if (interrupted != nullptr) {
    *interrupted = std::count(reasons.begin(), reasons.end(), StopReason::kInterrupted) > 0;
  }
  if (tty) std::cerr << "\r\033[K";
  std::vector<nlohmann::json> summaries;
  for (std::size_t k = 0; k < trainers.size(); ++k) {
    Trainer& trainer = *trainers[k];
    spdlog::info("{}stopped: {} after {} episodes, {} environment steps, {} updates, {}",
                 t.members > 1 ? "member " + std::to_string(k + 1) + " " : "", ToString(reasons[k]),
                 trainer.episodes(), trainer.total_steps(), trainer.total_updates(),
                 Duration(trainer.wall_s()));
    summaries.push_back(WriteFinalRollout(f, config, reasons[k], trainer, t.members == 1));
    std::cout << "  training" << (t.members > 1 ? " member " + std::to_string(k + 1) : "") << ": "
              << ToString(reasons[k]) << " after " << trainer.episodes() << " episodes in "
              << Duration(trainer.wall_s()) << "; best selection score "
              << Fixed(trainer.best_return(), 3) << " at episode " << trainer.best_episode()
              << " (best_policy.pt" << BestSelectionText(trainer) << ")\n  wrote "
              << trainer.run_dir()
              << "/{metrics.csv,evaluations.csv,checkpoint.pt,policy.pt,best_policy.pt,"
                 "training_curve.png,trajectory.csv,summary.json"
              << (t.members == 1 ? ",config.toml}\n" : "}\n");
  }
  if (t.members > 1) WriteBestMember(run_dir, trainers, reasons, std::move(summaries));
  return 0;
}

}  // namespace titanrl
