#include "app/sweep.h"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/learning_commands.h"
#include "app/solution_file.h"
#include "app/sweep_report.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "util/csv.h"
#include "util/error.h"
#include "util/files.h"
#include "util/html.h"
#include "util/mpi_world.h"
#include "util/parse.h"
#include "util/plot.h"

namespace titanrl {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

// Lines of the sweep itself on the console (the trials' own output goes to their log.txt).
class Console {
 public:
  explicit Console(std::streambuf* buffer, int rank, int ranks)
      : out_(buffer), rank_(rank), ranks_(ranks) {}
  void Say(const std::string& line) {
    const std::time_t now = std::time(nullptr);
    std::tm tm{};
    localtime_r(&now, &tm);
    out_ << "[" << std::put_time(&tm, "%H:%M:%S") << "] "
         << (ranks_ > 1 ? "rank " + std::to_string(rank_) + ": " : "") << line << std::endl;
  }

 private:
  std::ostream out_;
  int rank_, ranks_;
};

// While alive: spdlog's default logger and std::cout write to a trial's log file.
class TrialLog {
 public:
  explicit TrialLog(const std::string& path) {
    previous_ = spdlog::default_logger();
    logger_ = spdlog::basic_logger_mt(
        "trial-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++), path);
    logger_->set_pattern("[%H:%M:%S.%e] [%l] %v");
    logger_->set_level(previous_ ? previous_->level() : spdlog::level::info);
    logger_->flush_on(spdlog::level::info);
    spdlog::set_default_logger(logger_);
    file_.open(path, std::ios::app);
    cout_ = std::cout.rdbuf(file_.rdbuf());
  }
  ~TrialLog() {
    std::cout.flush();
    std::cout.rdbuf(cout_);
    if (previous_) spdlog::set_default_logger(previous_);
    spdlog::drop(logger_->name());
  }

 private:
  static inline int counter_ = 0;
  std::shared_ptr<spdlog::logger> previous_, logger_;
  std::ofstream file_;
  std::streambuf* cout_ = nullptr;
};

struct Trial {
  long index = 0;
  const SweepConfiguration* configuration = nullptr;
  std::uint64_t seed = 0;
  std::string Name() const { return configuration->name + "-seed" + std::to_string(seed); }
};

// One trial's outcome (its trial.json, or why it did not finish).
struct TrialOutcome {
  std::string status;  ///< "finished", "failed", "interrupted" or "not_run"
  bool input_error = false;
  std::string error;
  nlohmann::json record;  ///< the trial's numbers when finished
  bool kept = false;      ///< finished by an earlier run of the sweep
};

nlohmann::json NumberOrNull(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
}

class Sweep {
 public:
  Sweep(SweepSpec spec, std::string out_dir, const MpiWorld& world)
      : spec_(std::move(spec)),
        out_(std::move(out_dir)),
        world_(world),
        console_(std::cout.rdbuf(), world.rank(), world.size()) {
    long index = 0;
    for (const SweepConfiguration& c : spec_.configurations) {
      for (std::uint64_t seed : spec_.seeds) trials_.push_back({index++, &c, seed});
    }
  }

  int Run() {
    const auto start = Clock::now();
    // rank 0 prepares the directory; every rank learns its verdict before any work
    std::string verdict;
    if (world_.root()) {
      try {
        Prepare();
      } catch (const InputError& e) {
        verdict = std::string("2") + e.what();
      } catch (const std::exception& e) {
        verdict = std::string("1") + e.what();
      }
    }
    verdict = world_.Broadcast(verdict);
    if (!verdict.empty()) {
      if (verdict[0] == '2') throw InputError(verdict.substr(1));
      throw std::runtime_error(verdict.substr(1));
    }
    if (world_.root()) {
      console_.Say("sweep " + spec_.source + ": " + std::to_string(spec_.configurations.size()) +
                   " configuration(s) x " + std::to_string(spec_.seeds.size()) +
                   " seed(s) = " + std::to_string(trials_.size()) + " trial(s) on " +
                   std::to_string(world_.size()) + " rank(s), into " + out_);
    }

    // this rank's trials, in turn
    nlohmann::json mine = nlohmann::json::array();
    bool interrupted = false;
    for (const Trial& trial : trials_) {
      if (trial.index % world_.size() != world_.rank()) continue;
      TrialOutcome outcome;
      if (interrupted) {
        outcome.status = "not_run";
      } else {
        outcome = RunTrial(trial);
        interrupted = outcome.status == "interrupted";
      }
      mine.push_back({{"index", trial.index},
                      {"status", outcome.status},
                      {"input_error", outcome.input_error},
                      {"error", outcome.error},
                      {"record", outcome.record},
                      {"kept", outcome.kept}});
    }
    const std::vector<std::string> parts = world_.Gather(mine.dump());
    std::string code = "0";
    if (world_.root())
      code = std::to_string(
          Finish(parts, std::chrono::duration<double>(Clock::now() - start).count()));
    code = world_.Broadcast(code);
    return std::stoi(code);
  }

 private:
  std::string TrialDir(const Trial& t) const { return out_ + "/trials/" + t.Name(); }

  nlohmann::json Plan() const {
    nlohmann::json configurations = nlohmann::json::array();
    for (const SweepConfiguration& c : spec_.configurations) {
      nlohmann::json overrides = nlohmann::json::array();
      for (const auto& [k, v] : c.overrides) overrides.push_back({k, v});
      configurations.push_back({{"name", c.name}, {"overrides", overrides}});
    }
    return {{"base_config", spec_.base_config},
            {"seeds", spec_.seeds},
            {"configurations", configurations},
            {"budget", {{"episodes", spec_.budget_episodes}, {"wall_s", spec_.budget_wall_s}}},
            {"evaluation",
             {{"cases", spec_.evaluation_cases},
              {"seed", spec_.evaluation_seed},
              {"baseline", spec_.baseline},
              {"policy", spec_.policy},
              {"contenders", spec_.contenders}}},
            {"threshold",
             {{"heat_ratio", spec_.threshold_heat_ratio},
              {"selection_success", spec_.threshold_success}}}};
  }

  // Creates the sweep directory, or checks that it holds this sweep.
  void Prepare() {
    Require(!out_.empty() && out_ != "/" && out_ != ".", "--out", out_,
            "must name a directory to create or resume");
    std::error_code ec;
    const std::string marker = out_ + "/" + StagedDirectory::Marker("sweep");
    const nlohmann::json plan = Plan();
    if (fs::exists(fs::symlink_status(out_, ec))) {
      Require(fs::is_directory(fs::symlink_status(out_, ec)), "--out", out_,
              "exists and is not a directory");
      if (fs::exists(marker)) {
        nlohmann::json before;
        try {
          before = nlohmann::json::parse(ReadTextFile(out_ + "/sweep.json", "--out"));
        } catch (const nlohmann::json::exception&) {
          throw InputError(
              FieldMessage("--out", out_, "holds a sweep whose sweep.json cannot be read"));
        }
        if (before != plan) {
          throw InputError(FieldMessage(
              "--out", out_,
              "holds another sweep (its sweep.json differs from " + spec_.source +
                  "): run that sweep file again to resume it, or choose another --out"));
        }
      } else {
        Require(
            fs::is_empty(out_, ec), "--out", out_,
            "holds files that no titanrl sweep wrote (no .titanrl-sweep): choose another --out");
      }
    }
    EnsureDirectory(out_ + "/trials", "--out");
    RemoveStaleTemporaries(out_);
    WriteJson(out_ + "/sweep.json", plan);
    WriteTextAtomic(out_ + "/sweep.toml", ReadTextFile(spec_.source, "--spec"));
    WriteTextAtomic(marker, "titanrl sweep\n");
  }

  // Evaluates a trained trial's policy against the baseline into DIR/evaluation; returns the
  // report's summary.
  nlohmann::json EvaluateTrial(const Trial& trial, Config config, const std::string& dir,
                               const std::string& run_dir) {
    const std::string name = trial.Name();
    config.evaluation.episodes = spec_.evaluation_cases;
    config.evaluation.seed = spec_.evaluation_seed;
    config.evaluation.threads = spec_.evaluation_threads > 0 ? spec_.evaluation_threads
                                : world_.size() > 1          ? 1
                                                             : config.evaluation.threads;
    Validate(config);
    EvaluationRequest request;
    request.setup = EvaluatorSetupOf(config);
    request.policy_path = run_dir + (spec_.policy == "best" ? "/best_policy.pt" : "/policy.pt");
    std::vector<std::string> names;
    for (const std::string& c : spec_.contenders)
      names.push_back(c == "baseline" ? "open_loop" : c);
    request.contenders = SelectContenders(names, true, false);
    request.baseline = LoadBaseline(spec_.baseline, request.contenders.replanning);
    request.nominal = true;
    request.dispersed = spec_.evaluation_cases;
    request.seed = spec_.evaluation_seed;
    request.threads = config.evaluation.threads;
    request.across_ranks = false;
    const EvaluationResult result = RunEvaluation(request);
    ReportContext context;
    context.out_dir = dir + "/evaluation";
    context.policy_path = request.policy_path;
    context.baseline_path = request.baseline.path;
    context.config_source = config.source;
    context.config_toml = ToToml(config);
    context.scenarios = {"nominal", "dispersed"};
    context.dispersed = request.dispersed;
    context.seed = request.seed;
    context.touchdown = config.evaluation.touchdown;
    context.training_metrics_csv = run_dir + "/metrics.csv";
    context.command_line =
        "titanrl sweep --spec " + spec_.source + " --out " + out_ + " (trial " + name + ")";
    context.plot_format = GnuplotAvailable() ? "png" : "none";
    context.threads = request.threads;
    return WriteEvaluationReport(context, result);
  }

  TrialOutcome RunTrial(const Trial& trial) {
    TrialOutcome outcome;
    const std::string dir = TrialDir(trial), name = trial.Name();
    const std::string record_path = dir + "/trial.json";
    if (fs::exists(record_path)) {
      // a record that cannot be read or is not a finished trial's is redone (its training,
      // when trained.json says it finished, is kept)
      std::string problem;
      try {
        outcome.record = nlohmann::json::parse(ReadTextFile(record_path, "trial"));
        problem = TrialRecordProblem(outcome.record, trial.configuration->name, trial.seed);
      } catch (const std::exception& e) {
        problem = "it cannot be read as JSON";
      }
      if (problem.empty()) {
        outcome.status = "finished";
        outcome.kept = true;
        console_.Say("trial " + name + ": finished earlier, kept");
        return outcome;
      }
      console_.Say("trial " + name + ": its trial.json is not a finished trial's record (" +
                   problem + "): done again");
      outcome.record = nlohmann::json();
    }
    const auto start = Clock::now();
    std::vector<std::string> overrides;
    for (const auto& [k, v] : trial.configuration->overrides) overrides.push_back(k + "=" + v);
    const std::string label = trial.configuration->OverridesText().empty()
                                  ? "base config"
                                  : trial.configuration->OverridesText();
    try {
      EnsureDirectory(dir, "trial " + name);
      TrialLog log(dir + "/log.txt");
      // the config first: an invalid override fails the trial before it trains
      Config config = LoadConfig(spec_.base_config, overrides);
      const std::string run_dir = dir + "/run";
      if (!fs::exists(dir + "/trained.json")) {
        TrainFlags train;
        train.config_path = spec_.base_config;
        train.overrides = overrides;
        train.run_dir = run_dir;
        train.seed = static_cast<long>(trial.seed);
        train.episodes = spec_.budget_episodes > 0 ? spec_.budget_episodes : 1000000000L;
        train.budget_s = spec_.budget_wall_s;
        if (spec_.training_threads > 0) train.threads = spec_.training_threads;
        train.resume = fs::exists(run_dir + "/checkpoint.pt");
        train.plot_format = GnuplotAvailable() ? "png" : "none";
        train.progress_line = false;
        {
          ConsoleLine(trial,
                      std::string(train.resume ? "resuming" : "training") + " (" + label + ")");
        }
        bool interrupted = false;
        RunTrain(train, &interrupted);
        if (interrupted) {
          outcome.status = "interrupted";
          ConsoleLine(trial, "interrupted: its checkpoint is kept, the same command resumes it");
          return outcome;
        }
        WriteJson(dir + "/trained.json", {{"trained", true}});
      }
      const nlohmann::json training =
          nlohmann::json::parse(ReadTextFile(run_dir + "/summary.json", "trial run"))["training"];
      ConsoleLine(trial, "trained " + std::to_string(training["episodes"].get<long>()) +
                             " episodes in " + Fixed(training["wall_time_s"].get<double>(), 1) +
                             " s; evaluating " + std::to_string(spec_.evaluation_cases) +
                             " dispersed cases");

      const auto evaluation_start = Clock::now();
      const nlohmann::json summary = EvaluateTrial(trial, config, dir, run_dir);
      const double evaluation_wall_s =
          std::chrono::duration<double>(Clock::now() - evaluation_start).count();

      outcome.record = Record(trial, training, summary, config, run_dir, evaluation_wall_s);
      outcome.record["trial_wall_s"] = std::chrono::duration<double>(Clock::now() - start).count();
      WriteJson(record_path, outcome.record);
      outcome.status = "finished";
      const nlohmann::json& r = outcome.record;
      ConsoleLine(
          trial,
          "done: dispersed success " + Fixed(100.0 * r["dispersed_success"].get<double>(), 1) +
              " %, nominal " + (r["nominal_soft"].get<bool>() ? "soft" : "hard") + ", heat " +
              Fixed(JsonNumber(r["nominal_heat_ratio"]), 3) + "x the baseline's" +
              (r["time_to_threshold_s"].is_number()
                   ? ", threshold at " + Fixed(r["time_to_threshold_s"].get<double>(), 1) + " s"
                   : std::string(", threshold not reached")));
    } catch (const InputError& e) {
      outcome.status = "failed";
      outcome.input_error = true;
      outcome.error = e.what();
    } catch (const std::exception& e) {
      outcome.status = "failed";
      outcome.error = e.what();
    }
    if (outcome.status == "failed") ConsoleLine(trial, "failed: " + outcome.error);
    return outcome;
  }

  void ConsoleLine(const Trial& trial, const std::string& text) {
    console_.Say("trial " + trial.Name() + " (" + std::to_string(trial.index + 1) + " of " +
                 std::to_string(trials_.size()) + "): " + text);
  }

  nlohmann::json Record(const Trial& trial, const nlohmann::json& training,
                        const nlohmann::json& summary, const Config& config,
                        const std::string& run_dir, double evaluation_wall_s) const {
    const nlohmann::json& agg = summary["aggregates"];
    const nlohmann::json& np = agg["nominal"]["policy"];
    const nlohmann::json& nb = agg["nominal"]["baseline"];
    const nlohmann::json& dp = agg["dispersed"]["policy"];
    const nlohmann::json& db = agg["dispersed"]["baseline"];
    const double nominal_heat = Statistic(np["metrics"]["heat_load"], "mean");
    const double baseline_heat = Statistic(nb["metrics"]["heat_load"], "mean");
    const double dispersed_heat = Statistic(dp["metrics"]["heat_load"], "mean");
    const double baseline_dispersed_heat = Statistic(db["metrics"]["heat_load"], "mean");
    const auto [threshold_s, threshold_episode, threshold_member] =
        RunTimeToThreshold(run_dir, training, spec_, baseline_heat, config.evaluation.touchdown);
    const double member = threshold_member > 0 ? threshold_member : std::nan("");  // 0: one learner
    const long cases = dp["flights"].get<long>();
    const double low = dp["success_rate_ci95"][0].get<double>(),
                 high = dp["success_rate_ci95"][1].get<double>();
    return {{"configuration", trial.configuration->name},
            {"overrides", trial.configuration->OverridesText()},
            {"seed", trial.seed},
            {"status", "finished"},
            {"episodes", training["episodes"]},
            {"environment_steps", training["environment_steps"]},
            {"gradient_updates", training["gradient_updates"]},
            {"training_wall_s", training["wall_time_s"]},
            {"stop_reason", training["stop_reason"]},
            {"time_to_threshold_s", NumberOrNull(threshold_s)},
            {"threshold_episode", NumberOrNull(threshold_episode)},
            {"threshold_member", NumberOrNull(member)},
            {"policy", spec_.policy == "best" ? "best_policy.pt" : "policy.pt"},
            {"policy_episode",
             spec_.policy == "best" ? training["best_policy_episode"] : training["episodes"]},
            {"nominal_soft", np["success_rate"].get<double>() > 0.5},
            {"nominal_touchdown_vertical_ms",
             NumberOrNull(Statistic(np["metrics"]["touchdown_vertical_ms"], "mean"))},
            {"nominal_touchdown_horizontal_ms",
             NumberOrNull(Statistic(np["metrics"]["touchdown_horizontal_ms"], "mean"))},
            {"nominal_heat_load", NumberOrNull(nominal_heat)},
            {"nominal_heat_ratio", NumberOrNull(nominal_heat / baseline_heat)},
            {"dispersed_cases", cases},
            {"dispersed_success", dp["success_rate"]},
            {"dispersed_success_ci95_low", low},
            {"dispersed_success_ci95_high", high},
            {"dispersed_touchdown_vertical_ms_mean",
             NumberOrNull(Statistic(dp["metrics"]["touchdown_vertical_ms"], "mean"))},
            {"dispersed_touchdown_vertical_ms_p95",
             NumberOrNull(Statistic(dp["metrics"]["touchdown_vertical_ms"], "p95"))},
            {"dispersed_touchdown_horizontal_ms_mean",
             NumberOrNull(Statistic(dp["metrics"]["touchdown_horizontal_ms"], "mean"))},
            {"dispersed_touchdown_horizontal_ms_p95",
             NumberOrNull(Statistic(dp["metrics"]["touchdown_horizontal_ms"], "p95"))},
            {"dispersed_heat_ratio", NumberOrNull(dispersed_heat / baseline_dispersed_heat)},
            {"baseline_dispersed_success", db["success_rate"]},
            {"evaluation_wall_s", evaluation_wall_s},
            {"run_dir", fs::relative(run_dir, out_).string()}};
  }

  int Finish(const std::vector<std::string>& parts, double wall_s);

  SweepSpec spec_;
  std::string out_;
  const MpiWorld& world_;
  Console console_;
  std::vector<Trial> trials_;
};

int Sweep::Finish(const std::vector<std::string>& parts, double wall_s) {
  std::vector<TrialOutcome> outcomes(trials_.size());
  for (const std::string& part : parts) {
    for (const nlohmann::json& o : nlohmann::json::parse(part)) {
      TrialOutcome& t = outcomes.at(o["index"].get<std::size_t>());
      t.status = o["status"].get<std::string>();
      t.input_error = o["input_error"].get<bool>();
      t.error = o["error"].get<std::string>();
      t.record = o["record"];
      t.kept = o["kept"].get<bool>();
    }
  }
  // trials.csv: every trial, finished or not
  std::ostringstream csv;
  for (std::size_t c = 0; c < TrialColumns().size(); ++c)
    csv << (c ? "," : "") << TrialColumns()[c];
  csv << "\n";
  std::vector<nlohmann::json> records;
  long finished = 0, kept = 0, failed = 0, unfinished = 0;
  bool only_input_errors = true;
  std::vector<std::string> failures;
  for (std::size_t i = 0; i < trials_.size(); ++i) {
    const Trial& trial = trials_[i];
    const TrialOutcome& o = outcomes[i];
    nlohmann::json row = o.status == "finished" ? o.record : nlohmann::json::object();
    if (o.status != "finished") {
      row["configuration"] = trial.configuration->name;
      row["overrides"] = trial.configuration->OverridesText();
      row["seed"] = trial.seed;
      row["status"] = o.status.empty() ? "not_run" : o.status;
      row["error"] = o.error;
    }
    for (std::size_t c = 0; c < TrialColumns().size(); ++c) {
      const std::string& key = TrialColumns()[c];
      csv << (c ? "," : "") << (row.contains(key) ? CsvCell(row[key]) : "");
    }
    csv << "\n";
    if (o.status == "finished") {
      ++finished;
      kept += o.kept ? 1 : 0;
      records.push_back(o.record);
    } else if (o.status == "failed") {
      ++failed;
      only_input_errors &= o.input_error;
      failures.push_back("trial " + trial.Name() + " (" +
                         (trial.configuration->OverridesText().empty()
                              ? "base config"
                              : trial.configuration->OverridesText()) +
                         "): " + o.error);
    } else {
      ++unfinished;
    }
  }
  WriteTextAtomic(out_ + "/trials.csv", csv.str());
  console_.Say(std::to_string(finished) + " of " + std::to_string(trials_.size()) +
               " trial(s) finished (" + std::to_string(kept) + " kept from an earlier run), " +
               std::to_string(failed) + " failed, " + std::to_string(unfinished) +
               " unfinished; wrote " + out_ + "/trials.csv");
  if (failed > 0 || unfinished > 0) {
    // one line per trial that failed (or one for an interruption)
    const std::string wait = "no summary.csv or report.html until every trial has finished";
    for (const std::string& f : failures) {
      std::cerr << "titanrl: error: " << f << " (" << failed << " of " << trials_.size()
                << " trials failed; " << wait << ")\n";
    }
    if (unfinished > 0) {
      std::cerr << "titanrl: sweep interrupted: " << unfinished << " of " << trials_.size()
                << " trials unfinished; the same command resumes them from their checkpoints ("
                << wait << ")\n";
      return 130;
    }
    return only_input_errors ? 2 : 1;
  }
  WriteSweepReport(spec_, out_, records, world_.size(), wall_s);
  console_.Say("wrote " + out_ + "/{trials.csv,summary.csv,report.html}");
  return 0;
}

}  // namespace

CLI::App* AddSweepCommand(CLI::App& app, SweepFlags& f) {
  CLI::App* cmd = app.add_subcommand("sweep",
                                     "Train and evaluate every configuration x seed of a sweep "
                                     "file (trials spread over MPI ranks); "
                                     "run again to resume");
  cmd->add_option("--spec", f.spec_path, "sweep file (TOML; see docs/sweeps.md)")->required();
  cmd->add_option("--out", f.out_dir,
                  "sweep directory: trials/, trials.csv, summary.csv, report.html")
      ->required();
  return cmd;
}

int RunSweep(const SweepFlags& f) {
  const MpiWorld& world = MpiWorld::Get();
  SweepSpec spec = ParseSweepSpec(ReadTextFile(f.spec_path, "--spec"), f.spec_path);
  // the base config must read before any work (the overrides are read by each trial)
  std::error_code ec;
  Require(fs::is_regular_file(ShippedPath(spec.base_config), ec), f.spec_path + " config",
          spec.base_config, "no such file (paths are relative to the working directory)");
  LoadConfig(spec.base_config);
  Require(fs::is_regular_file(ShippedPath(spec.baseline), ec), f.spec_path + " evaluation.baseline",
          spec.baseline, "no such file (paths are relative to the working directory)");
  // the baseline as each trial's evaluation will read it, before any trial trains
  LoadBaseline(spec.baseline,
               std::find(spec.contenders.begin(), spec.contenders.end(), "replanning") !=
                   spec.contenders.end(),
               f.spec_path + " evaluation.baseline");
  Sweep sweep(std::move(spec), f.out_dir, world);
  return sweep.Run();
}

}  // namespace titanrl
