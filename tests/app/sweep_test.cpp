// `titanrl sweep`: the sweep file's rules (one line and exit 2 before any work), a tiny sweep
// under mpirun -np 2 that writes every output, a sweep killed mid-way and run again, and a
// trial with an invalid override that fails alone.
#include "app/sweep.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "../test_util.h"
#include "util/error.h"

namespace titanrl {
namespace {

using testing::ReadFile;
using testing::RunCommand;
using testing::SourcePath;
using testing::TempDir;
namespace fs = std::filesystem;

using testing::Titanrl;

const char* kMpirun =
    "mpirun --mca btl self,vader --mca oob_tcp_if_include lo --oversubscribe --allow-run-as-root";

bool HaveMpirun() { return std::system("command -v mpirun > /dev/null 2>&1") == 0; }

// The head of a sweep file on the shipped config and baseline.
std::string Head(const std::string& seeds = "[1, 2]", long episodes = 4) {
  return "config = \"" + SourcePath("configs/ddpg_landing.toml") + "\"\nseeds = " + seeds +
         "\n[budget]\nepisodes = " + std::to_string(episodes) +
         "\n[evaluation]\ncases = 3\nbaseline = \"" +
         SourcePath("models/optimal_landing/solution.json") + "\"\n";
}

// Overrides that make a trial a few seconds long.
const char* kSmall =
    "training.warmup_steps = 200\ntraining.num_envs = 2\ntraining.checkpoint_every = 2\n"
    "training.selection_cases = 2\n";

std::string TwoConfigurations(long episodes) {
  return Head("[1, 2]", episodes) + "[[trials]]\nname = \"ddpg\"\n" + kSmall +
         "[[trials]]\nname = \"td3\"\n" + "ddpg.algorithm = \"td3\"\n" + kSmall;
}

std::vector<std::vector<std::string>> CsvRows(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(ReadFile(path));
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::string cell;
    bool quoted = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
      const char c = line[i];
      if (c == '"' && quoted && i + 1 < line.size() && line[i + 1] == '"') {
        cell += '"';  // an escaped quote
        ++i;
      } else if (c == '"') {
        quoted = !quoted;
      } else if (c == ',' && !quoted) {
        cells.push_back(cell);
        cell.clear();
      } else {
        cell += c;
      }
    }
    cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

std::string Cell(const std::vector<std::vector<std::string>>& rows, std::size_t row,
                 const std::string& column) {
  const auto it = std::find(rows[0].begin(), rows[0].end(), column);
  if (it == rows[0].end()) return "(no column " + column + ")";
  return rows.at(row).at(static_cast<std::size_t>(it - rows[0].begin()));
}

TEST(SweepSpecTest, GridIsEveryCombinationInKeyOrder) {
  const SweepSpec spec =
      ParseSweepSpec(Head("[3, 1]") +
                         "[grid]\nddpg.algorithm = [\"ddpg\", \"td3\"]\n"
                         "training.dispersed_fraction = [0.0, 0.75, 1]\nddpg.tau = [0.05]\n",
                     "s.toml");
  EXPECT_EQ(spec.seeds, (std::vector<std::uint64_t>{3, 1}));
  EXPECT_EQ(spec.budget_episodes, 4);
  EXPECT_EQ(spec.budget_wall_s, 0.0);
  EXPECT_EQ(spec.evaluation_cases, 3);
  ASSERT_EQ(spec.configurations.size(), 6u);
  EXPECT_EQ(spec.configurations[0].name, "config01");
  // keys in their (sorted) table order; floats in their shortest form
  EXPECT_EQ(spec.configurations[0].OverridesText(),
            "ddpg.algorithm=\"ddpg\"; ddpg.tau=0.05; training.dispersed_fraction=0.0");
  EXPECT_EQ(spec.configurations[2].OverridesText(),
            "ddpg.algorithm=\"ddpg\"; ddpg.tau=0.05; training.dispersed_fraction=1");
  EXPECT_EQ(spec.configurations[5].name, "config06");
  EXPECT_EQ(spec.configurations[5].OverridesText(),
            "ddpg.algorithm=\"td3\"; ddpg.tau=0.05; training.dispersed_fraction=1");
}

TEST(SweepSpecTest, TrialListKeepsNamesAndAnySubTable) {
  const SweepSpec spec =
      ParseSweepSpec(Head() +
                         "[threshold]\nheat_ratio = 1.5\n"
                         "[[trials]]\nname = \"base\"\n"
                         "[[trials]]\nname = \"thin-air\"\noptimal_control.ipopt.tol = 0.5\n"
                         "training.demonstrations = [\"a.json\", \"b.json\"]\n",
                     "s.toml");
  ASSERT_EQ(spec.configurations.size(), 2u);
  EXPECT_EQ(spec.configurations[0].name, "base");
  EXPECT_TRUE(spec.configurations[0].overrides.empty());
  EXPECT_EQ(spec.configurations[1].name, "thin-air");
  ASSERT_EQ(spec.configurations[1].overrides.size(), 2u);
  EXPECT_EQ(spec.configurations[1].overrides[0].first, "optimal_control.ipopt.tol");
  EXPECT_EQ(spec.configurations[1].overrides[0].second, "0.5");
  EXPECT_EQ(spec.configurations[1].overrides[1].second, "[\"a.json\", \"b.json\"]");
  EXPECT_EQ(spec.threshold_heat_ratio, 1.5);
  // neither a grid nor a list: the base config alone, over the seeds
  EXPECT_EQ(ParseSweepSpec(Head(), "s.toml").configurations.size(), 1u);
}

// every bad file is one InputError naming the file and the key
TEST(SweepSpecTest, BadFilesNameTheKey) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"config = \"c.toml\"\n[budget]\nepisodes = 2\n", "s.toml seeds = (missing)"},
      {"seeds = [1]\n[budget]\nepisodes = 2\n", "s.toml config = (missing)"},
      {Head("[]"), "s.toml seeds = []"},
      {Head("[1, 1]"), "lists this seed twice"},
      {Head("[-1]"), "must be integers >= 0"},
      {Head() + "colour = 3\n", "s.toml evaluation.colour = 3: unknown key"},
      {Head() + "[grid]\n", "s.toml grid = {}"},
      {Head() + "[grid]\nddpg.algorithm = []\n",
       "s.toml grid.ddpg.algorithm = []: must list at least one value"},
      {Head() + "[grid]\nddpg.algorithm = \"td3\"\n",
       "grid.ddpg.algorithm = \"td3\": must be an array"},
      {Head() + "[grid]\nddpg.algorythm = [\"td3\"]\n",
       "grid.ddpg.algorythm = [\"td3\"]: ddpg.algorythm is not a config key"},
      {Head() + "[[trials]]\nddpg.nope = 1\n",
       "s.toml trials[1].ddpg.nope = 1: ddpg.nope is not a config key"},
      {Head() + "[[trials]]\ntraining.seed = 4\n",
       "training.seed is set by the sweep's seeds list"},
      {Head() + "[[trials]]\ntraining.max_episodes = 4\n",
       "training.max_episodes is set by the sweep's [budget]"},
      {Head() + "[[trials]]\nname = \"a/b\"\n", "s.toml trials[1].name = \"a/b\""},
      {Head() + "[[trials]]\nname = \"a\"\n[[trials]]\nname = \"a\"\n",
       "names another trial already"},
      {Head() + "[grid]\nddpg.tau = [0.1]\n[[trials]]\nname = \"a\"\n",
       "give [grid] or [[trials]], not both"},
      {"config = \"c.toml\"\nseeds = [1]\n", "s.toml budget = (missing)"},
      {"config = \"c.toml\"\nseeds = [1]\n[budget]\n", "must give episodes or wall_s"},
      {"config = \"c.toml\"\nseeds = [1]\n[budget]\nepisodes = 0\n", "s.toml budget.episodes = 0"},
      {"config = \"c.toml\"\nseeds = [1]\n[budget]\nwall_s = -5\n", "s.toml budget.wall_s = -5"},
      {Head() + "contenders = [\"policy\"]\n", "must include baseline"},
      {Head() + "policy = \"latest\"\n", "s.toml evaluation.policy = latest"},
      {"config = [1\n", "s.toml:1:"},
      // toml++ recurses per level: a deep file is refused before it is parsed
      {"seeds = " + std::string(30000, '[') + std::string(30000, ']') + "\n",
       "s.toml nesting depth = 30000: must be at most 32"},
  };
  for (const auto& [text, expected] : cases) {
    try {
      ParseSweepSpec(text, "s.toml");
      ADD_FAILURE() << "accepted:\n" << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos)
          << e.what() << "\nexpected: " << expected;
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
    }
  }
}

// the command refuses a bad file, a missing base config and a foreign directory before any work
TEST(SweepCliTest, BadInputIsOneLineAndExitTwoBeforeAnyWork) {
  TempDir dir;
  const std::string out = dir.path() + "/out";
  for (const std::string& text :
       {std::string("seeds = [1]\n"), Head() + "[grid]\nddpg.bogus = [1]\n",
        "config = \"" + dir.path() + "/missing.toml\"\nseeds = [1]\n[budget]\nepisodes = 1\n"}) {
    const std::string spec = dir.Write("bad.toml", text);
    const auto run = RunCommand(Titanrl("sweep --spec " + spec + " --out " + out));
    EXPECT_EQ(run.exit_code, 2) << run.text;
    EXPECT_EQ(std::count(run.text.begin(), run.text.end(), '\n'), 1) << run.text;
    EXPECT_FALSE(fs::exists(out));
  }
  // a directory that another sweep, or no sweep, wrote
  const std::string spec = dir.Write("good.toml", Head("[1]", 1));
  fs::create_directories(dir.path() + "/foreign");
  dir.Write("foreign/notes.txt", "mine\n");
  const auto foreign =
      RunCommand(Titanrl("sweep --spec " + spec + " --out " + dir.path() + "/foreign"));
  EXPECT_EQ(foreign.exit_code, 2) << foreign.text;
  EXPECT_NE(foreign.text.find("no .titanrl-sweep"), std::string::npos) << foreign.text;
  EXPECT_EQ(ReadFile(dir.path() + "/foreign/notes.txt"), "mine\n");
  fs::create_directories(dir.path() + "/other");
  dir.Write("other/.titanrl-sweep", "titanrl sweep\n");
  dir.Write("other/sweep.json", "{\"seeds\": [9]}");
  const auto other =
      RunCommand(Titanrl("sweep --spec " + spec + " --out " + dir.path() + "/other"));
  EXPECT_EQ(other.exit_code, 2) << other.text;
  EXPECT_NE(other.text.find("holds another sweep"), std::string::npos) << other.text;
}

// 2 configurations x 2 seeds on two ranks: every output, trials that equal a one-process run
TEST(SweepCliTest, TinySweepOnTwoRanksWritesEveryOutput) {
  if (!HaveMpirun()) GTEST_SKIP() << "mpirun is not installed";
  TempDir dir;
  const std::string spec = dir.Write("sweep.toml", TwoConfigurations(4));
  const std::string out = dir.path() + "/out";
  const auto run = RunCommand(std::string(kMpirun) + " -np 2 " +
                              Titanrl("sweep --spec " + spec + " --out " + out));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  EXPECT_NE(run.text.find("rank 1: trial ddpg-seed2"), std::string::npos) << run.text;
  const auto trials = CsvRows(out + "/trials.csv");
  ASSERT_EQ(trials.size(), 5u);
  for (std::size_t r = 1; r < trials.size(); ++r) {
    EXPECT_EQ(Cell(trials, r, "status"), "finished");
    EXPECT_EQ(Cell(trials, r, "episodes"), "4");
    EXPECT_EQ(Cell(trials, r, "dispersed_cases"), "3");
    EXPECT_GT(std::stod(Cell(trials, r, "nominal_heat_ratio")), 0.0);
  }
  EXPECT_EQ(Cell(trials, 1, "configuration") + Cell(trials, 1, "seed"), "ddpg1");
  EXPECT_EQ(Cell(trials, 4, "configuration") + Cell(trials, 4, "seed"), "td32");
  EXPECT_EQ(Cell(trials, 3, "overrides").rfind("ddpg.algorithm=\"td3\"; ", 0), 0u)
      << Cell(trials, 3, "overrides");
  const auto summary = CsvRows(out + "/summary.csv");
  ASSERT_EQ(summary.size(), 3u);
  EXPECT_EQ(Cell(summary, 1, "configuration"), "ddpg");
  EXPECT_EQ(Cell(summary, 1, "seeds"), "2");
  // the mean over the seeds is the mean of the trials' values
  const double a = std::stod(Cell(trials, 1, "nominal_heat_ratio")),
               b = std::stod(Cell(trials, 2, "nominal_heat_ratio"));
  EXPECT_NEAR(std::stod(Cell(summary, 1, "nominal_heat_ratio_mean")), 0.5 * (a + b),
              1e-6 * (a + b));
  EXPECT_NEAR(std::stod(Cell(summary, 1, "nominal_heat_ratio_min")), std::min(a, b),
              1e-6 * (a + b));
  const std::string html = ReadFile(out + "/report.html");
  EXPECT_NE(html.find("Best configuration"), std::string::npos);
  if (std::system("command -v gnuplot > /dev/null 2>&1") == 0) {
    EXPECT_EQ(std::count(html.begin(), html.end(), '\n') > 0, true);
    EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);
  }
  for (const char* trial : {"ddpg-seed1", "ddpg-seed2", "td3-seed1", "td3-seed2"}) {
    const std::string t = out + "/trials/" + trial;
    EXPECT_TRUE(fs::exists(t + "/run/best_policy.pt")) << t;
    EXPECT_TRUE(fs::exists(t + "/run/checkpoint.pt")) << t;
    EXPECT_TRUE(fs::exists(t + "/evaluation/summary.json")) << t;
    EXPECT_TRUE(fs::exists(t + "/trial.json")) << t;
    EXPECT_NE(ReadFile(t + "/log.txt").find("episode 4"), std::string::npos) << t;
  }
  // the same trials on one process (deterministic training, evaluation on one rank per trial)
  const std::string single = dir.path() + "/single";
  const auto alone =
      RunCommand(Titanrl("--log-level warn sweep --spec " + spec + " --out " + single));
  ASSERT_EQ(alone.exit_code, 0) << alone.text;
  const auto one = CsvRows(single + "/trials.csv");
  for (std::size_t r = 1; r < trials.size(); ++r) {
    for (const char* column : {"environment_steps", "gradient_updates", "nominal_heat_load",
                               "dispersed_success", "dispersed_touchdown_vertical_ms_mean"}) {
      EXPECT_EQ(Cell(one, r, column), Cell(trials, r, column)) << column << " row " << r;
    }
  }
}

// killed mid-way (SIGTERM to mpirun), then the same command: finished trials are kept as they
// were, the others resume from their checkpoints, and the sweep completes
TEST(SweepCliTest, KilledSweepResumesWithoutRedoingFinishedTrials) {
  if (!HaveMpirun()) GTEST_SKIP() << "mpirun is not installed";
  TempDir dir;
  const std::string spec = dir.Write("sweep.toml", TwoConfigurations(12));
  const std::string out = dir.path() + "/out";
  // exec: the child is mpirun itself, which forwards SIGTERM to the ranks and waits for them
  const std::string command = "exec " + std::string(kMpirun) + " -np 2 " +
                              Titanrl("sweep --spec " + spec + " --out " + out) + " > " +
                              dir.path() + "/first.log 2>&1";
  const pid_t child = fork();
  if (child == 0) {
    ::setpgid(0, 0);
    ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  ::setpgid(child, child);
  auto finished = [&] {
    std::vector<std::string> names;
    for (const char* t : {"ddpg-seed1", "ddpg-seed2", "td3-seed1", "td3-seed2"}) {
      if (fs::exists(out + "/trials/" + t + "/trial.json")) names.push_back(t);
    }
    return names;
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(300);
  int status = 0;
  bool exited = false;
  while (finished().empty() && std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(child, &status, WNOHANG) == child) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (!exited) {
    ::kill(child, SIGTERM);
    ::waitpid(child, &status, 0);
  }
  // the ranks have let go of their trials' training locks
  for (const char* t : {"ddpg-seed1", "ddpg-seed2", "td3-seed1", "td3-seed2"}) {
    const std::string lock = out + "/trials/" + t + "/run/.titanrl-train.lock";
    const int fd = ::open(lock.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) continue;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (::flock(fd, LOCK_EX | LOCK_NB) != 0 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ::close(fd);
  }
  const std::vector<std::string> before = finished();
  ASSERT_FALSE(before.empty()) << ReadFile(dir.path() + "/first.log");
  ASSERT_LT(before.size(), 4u) << "the sweep finished before it was killed: "
                               << ReadFile(dir.path() + "/first.log");
  EXPECT_FALSE(fs::exists(out + "/report.html"));
  std::map<std::string, std::string> records;
  for (const std::string& t : before) records[t] = ReadFile(out + "/trials/" + t + "/trial.json");

  const auto again = RunCommand(std::string(kMpirun) + " -np 2 " +
                                Titanrl("sweep --spec " + spec + " --out " + out));
  ASSERT_EQ(again.exit_code, 0) << again.text;
  EXPECT_EQ(finished().size(), 4u);
  for (const auto& [t, record] : records) {
    EXPECT_EQ(ReadFile(out + "/trials/" + t + "/trial.json"), record) << t;
    EXPECT_NE(again.text.find("trial " + t + ": finished earlier, kept"), std::string::npos)
        << again.text;
  }
  const auto trials = CsvRows(out + "/trials.csv");
  ASSERT_EQ(trials.size(), 5u);
  for (std::size_t r = 1; r < trials.size(); ++r) EXPECT_EQ(Cell(trials, r, "episodes"), "12");
  EXPECT_TRUE(fs::exists(out + "/report.html"));
  EXPECT_TRUE(fs::exists(out + "/summary.csv"));
}

// a trial whose override is invalid fails alone, with one line naming the trial and the key
TEST(SweepCliTest, TrialWithAnInvalidOverrideFailsAlone) {
  TempDir dir;
  const std::string spec =
      dir.Write("sweep.toml", Head("[1]", 2) + "[[trials]]\nname = \"good\"\n" + kSmall +
                                  "[[trials]]\nname = \"bad\"\nddpg.tau = 5.0\n");
  const std::string out = dir.path() + "/out";
  const auto run = RunCommand(Titanrl("sweep --spec " + spec + " --out " + out));
  EXPECT_EQ(run.exit_code, 2) << run.text;
  EXPECT_NE(
      run.text.find(
          "titanrl: error: trial bad-seed1 (ddpg.tau=5.0): ddpg.tau = 5: must be in (0, 1] (1 of 2 "
          "trials failed; no summary.csv or report.html until every trial has finished)\n"),
      std::string::npos)
      << run.text;
  // one message line; the rest is the sweep's own progress
  long messages = 0;
  std::istringstream lines(run.text);
  for (std::string line; std::getline(lines, line);)
    messages += line.rfind("titanrl: ", 0) == 0 ? 1 : 0;
  EXPECT_EQ(messages, 1) << run.text;
  const auto trials = CsvRows(out + "/trials.csv");
  ASSERT_EQ(trials.size(), 3u);
  EXPECT_EQ(Cell(trials, 1, "status"), "finished");
  EXPECT_EQ(Cell(trials, 2, "status"), "failed");
  EXPECT_NE(Cell(trials, 2, "error").find("ddpg.tau"), std::string::npos);
  EXPECT_TRUE(fs::exists(out + "/trials/good-seed1/trial.json"));
  // no report over a part of the trials
  EXPECT_FALSE(fs::exists(out + "/report.html"));
  EXPECT_FALSE(fs::exists(out + "/summary.csv"));
}

// The time to threshold from the checkpoints' own judgements (evaluations.csv): the first row
// whose nominal flight is soft and cool enough and whose selection cases are soft enough; for a
// members run the earliest over the members, naming the member.
TEST(SweepThresholdTest, FirstPassingCheckpointOfTheRunOrOfAnyMember) {
  TempDir dir;
  const std::string header =
      "episode,total_steps,episode_return,outcome,touchdown_vertical_ms,touchdown_horizontal_ms,"
      "flight_time_s,heat_load,selection_cases,selection_successes,selection_mean_return,"
      "selection_mean_heat_load,tiebreak_cases,tiebreak_successes,score,wall_s\n";
  // (episode, outcome, vertical m/s, heat, soft of 16, wall s)
  auto row = [](int episode, const char* outcome, double v, double heat, int soft, double wall) {
    std::ostringstream o;
    o << episode << ",1000,30," << outcome << "," << v << ",1.0,17000," << heat << ",16," << soft
      << ",30,2.6e9,0,0,40," << wall << "\n";
    return o.str();
  };
  SweepSpec spec;  // 1.3x the baseline's heat, 95 % of the selection cases
  TouchdownLimits limits;
  limits.max_vertical_speed_ms = 1.5;
  limits.max_horizontal_speed_ms = 3.0;
  const double baseline_heat = 2.5e9;
  // a single learner: hard, too hot, 15 of 16 (< 95 %), then the first that passes
  fs::create_directories(dir.path() + "/single");
  dir.Write("single/evaluations.csv", header + row(20, "touchdown", 2.0, 2.6e9, 16, 10.0) +
                                          row(40, "touchdown", 1.0, 3.3e9, 16, 20.0) +
                                          row(60, "touchdown", 1.0, 2.6e9, 15, 30.0) +
                                          row(80, "touchdown", 1.0, 2.6e9, 16, 40.0) +
                                          row(100, "touchdown", 1.0, 2.6e9, 16, 50.0));
  const auto single =
      RunTimeToThreshold(dir.path() + "/single", {{"episodes", 100}}, spec, baseline_heat, limits);
  EXPECT_EQ(single[0], 40.0);
  EXPECT_EQ(single[1], 80.0);
  EXPECT_EQ(single[2], 0.0);
  // two members: member 2 passes first; the run directory's own copy (member 1's) is not read
  fs::create_directories(dir.path() + "/members/member1");
  fs::create_directories(dir.path() + "/members/member2");
  dir.Write("members/member1/evaluations.csv", header + row(40, "touchdown", 1.0, 2.6e9, 16, 35.0));
  dir.Write("members/member2/evaluations.csv", header +
                                                   row(20, "out_of_bounds", 0.0, 2.6e9, 16, 12.0) +
                                                   row(40, "touchdown", 1.0, 2.6e9, 16, 25.0));
  dir.Write("members/evaluations.csv", header + row(40, "touchdown", 1.0, 2.6e9, 16, 35.0));
  const nlohmann::json members = {
      {"members", nlohmann::json::array({{{"member", 1}}, {{"member", 2}}})}};
  const auto first =
      RunTimeToThreshold(dir.path() + "/members", members, spec, baseline_heat, limits);
  EXPECT_EQ(first[0], 25.0);
  EXPECT_EQ(first[1], 40.0);
  EXPECT_EQ(first[2], 2.0);
  // none passes
  fs::create_directories(dir.path() + "/none");
  dir.Write("none/evaluations.csv", header + row(20, "touchdown", 1.0, 2.6e9, 10, 10.0));
  const auto none = RunTimeToThreshold(dir.path() + "/none", nlohmann::json::object(), spec,
                                       baseline_heat, limits);
  EXPECT_TRUE(std::isnan(none[0]) && std::isnan(none[1]) && std::isnan(none[2]));
}

}  // namespace
}  // namespace titanrl
