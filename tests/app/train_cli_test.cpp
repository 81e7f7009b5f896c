// `titanrl train` end to end: metrics, checkpoints and a policy that loads in other processes
// (the titanrl executable, and Python where Debian's python3-torch is installed); exact resume;
// a checkpoint that survives a kill in the middle of its write; bad checkpoints rejected.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/inotify.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <thread>
#include <utility>

#include "../test_util.h"
#include "app/config.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/csv.h"
#include "util/error.h"

namespace titanrl {
namespace {

using testing::ReadFile;
using testing::RunCommand;
using testing::TempDir;

const std::string kSmallConfig = testing::kSmallLandingToml + R"TOML(
[ddpg]
hidden = 32
minibatch = 16
[training]
max_episodes = 4
warmup_steps = 50
checkpoint_every = 1
replay_capacity = 20000
num_envs = 2
seed = 5
threads = 1
)TOML";

using testing::Titanrl;

// Trains `config` into `run` with `extra` flags and no figures; the run must succeed.
void TrainOk(const std::string& config, const std::string& run, const std::string& extra) {
  const auto out = RunCommand(
      Titanrl("train --config " + config + " --run " + run + " --plot-format none " + extra));
  ASSERT_EQ(out.exit_code, 0) << out.text;
}

// One config trained into `whole` in one go and into `split` stopped after `first` episodes
// and resumed to `episodes`.
struct WholeAndSplit {
  std::string whole, split;
};
WholeAndSplit TrainWholeAndSplit(const TempDir& dir, const std::string& config, long episodes,
                                 long first) {
  WholeAndSplit runs{dir.path() + "/whole", dir.path() + "/split"};
  TrainOk(config, runs.whole, "--episodes " + std::to_string(episodes));
  TrainOk(config, runs.split, "--episodes " + std::to_string(first));
  TrainOk(config, runs.split, "--episodes " + std::to_string(episodes) + " --resume");
  return runs;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// metrics.csv without the timing columns (updates_per_s, env_steps_per_s, wall_s)
std::vector<std::string> MetricsWithoutTimes(const std::string& path) {
  std::vector<std::string> out;
  for (const std::string& line : Lines(ReadFile(path))) {
    std::string cut = line;
    for (int k = 0; k < 3; ++k) cut = cut.substr(0, cut.rfind(','));
    out.push_back(cut);
  }
  return out;
}

TEST(TrainCliTest, ShortRunWritesMetricsCheckpointAndAPolicyThatLoadsElsewhere) {
  TempDir dir;
  const std::string config = dir.Write("small.toml", kSmallConfig);
  const std::string run = dir.path() + "/run";
  const auto out =
      RunCommand(Titanrl("train --config " + config + " --run " + run + " --plot-format png"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  for (const char* file : {"metrics.csv", "checkpoint.pt", "policy.pt", "training_curve.png",
                           "trajectory.csv", "summary.json", "config.toml", "trajectory.png"}) {
    EXPECT_TRUE(std::filesystem::exists(run + "/" + file)) << file;
  }
  // --plot-format none draws no figure at all
  const std::string quiet = dir.path() + "/quiet";
  ASSERT_EQ(RunCommand(Titanrl("train --config " + config + " --run " + quiet +
                               " --episodes 2 --plot-format none"))
                .exit_code,
            0);
  EXPECT_FALSE(std::filesystem::exists(quiet + "/training_curve.png"));
  EXPECT_FALSE(std::filesystem::exists(quiet + "/trajectory.png"));
  // a directory with a policy but no checkpoint (a copy of models/ddpg_landing) is never trained
  // over
  const std::string copy = dir.path() + "/copy";
  std::filesystem::create_directories(copy);
  std::filesystem::copy_file(run + "/policy.pt", copy + "/policy.pt");
  const auto refused =
      RunCommand(Titanrl("train --config " + config + " --run " + copy + " --plot-format none"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("policy.pt but no checkpoint.pt"), std::string::npos) << refused.text;
  EXPECT_TRUE(std::filesystem::exists(copy + "/policy.pt"));
  const auto lines = Lines(ReadFile(run + "/metrics.csv"));
  ASSERT_EQ(lines.size(), 5u);  // header + 4 episodes
  EXPECT_EQ(lines[0], MetricsCsvHeader());
  EXPECT_EQ(lines[4].substr(0, 2), "4,");
  EXPECT_EQ(InspectCheckpoint(run + "/checkpoint.pt"), 4);
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(run + "/summary.json"));
  EXPECT_EQ(summary["training"]["episodes"], 4);
  EXPECT_EQ(summary["training"]["stop_reason"], "max_episodes");

  // the policy in this process, in the titanrl executable, and in Python agree
  Policy policy = Policy::Load(run + "/policy.pt", "policy");
  ASSERT_EQ(policy.action_names.size(), 2u);
  EXPECT_EQ(policy.metadata["episode"], 4);
  const Observation state{2595.0, -0.02, 0.9};
  const std::vector<double> action = policy.Act(state);
  const auto printed = RunCommand(Titanrl("policy " + run + "/policy.pt --state 2595 -0.02 0.9"));
  ASSERT_EQ(printed.exit_code, 0) << printed.text;
  const std::string tail = printed.text.substr(printed.text.find("]:") + 2);
  double a0 = 0.0, a1 = 0.0;
  std::istringstream(tail) >> a0 >> a1;
  EXPECT_NEAR(a0, action[0], 1e-7 * std::max(1.0, std::fabs(action[0])));
  EXPECT_NEAR(a1, action[1], 1e-6 * std::max(1.0, std::fabs(action[1])));

  if (RunCommand("/usr/bin/python3 -c 'import torch'").exit_code != 0) {
    GTEST_SKIP() << "Debian's python3-torch is not installed: the Python check is skipped";
  }
  const std::string script =
      dir.Write("load.py",
                "import json, sys, torch\n"
                "m = torch.jit.load(sys.argv[1])\n"
                "meta = json.loads(m.metadata())\n"
                "a = m(torch.tensor([[2595.0, -0.02, 0.9]], dtype=torch.float32))\n"
                "print(meta['format'], '%.9g %.9g' % (a[0, 0].item(), a[0, 1].item()))\n");
  const auto py = RunCommand("/usr/bin/python3 " + script + " " + run + "/policy.pt");
  ASSERT_EQ(py.exit_code, 0) << py.text;
  std::istringstream pin(py.text);
  std::string format;
  pin >> format >> a0 >> a1;
  EXPECT_EQ(format, "titanrl-policy");
  EXPECT_NEAR(a0, action[0], 1e-6 * std::max(1.0, std::fabs(action[0])));
  EXPECT_NEAR(a1, action[1], 1e-5 * std::max(1.0, std::fabs(action[1])));
}

TEST(TrainCliTest, StoppedAndResumedRunRepeatsAnUninterruptedRun) {
  TempDir dir;
  const std::string config = dir.Write("small.toml", kSmallConfig);
  const std::string whole = dir.path() + "/whole", split = dir.path() + "/split";
  auto train = [&](const std::string& run, const std::string& extra) {
    TrainOk(config, run, extra);
  };
  train(whole, "--episodes 6");
  train(split, "--episodes 2");
  EXPECT_EQ(InspectCheckpoint(split + "/checkpoint.pt"), 2);
  // without --resume an existing run is never overwritten
  const auto refused = RunCommand(Titanrl("train --config " + config + " --run " + split));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("--resume"), std::string::npos) << refused.text;
  train(split, "--episodes 6 --resume");
  const auto a = MetricsWithoutTimes(whole + "/metrics.csv");
  const auto b = MetricsWithoutTimes(split + "/metrics.csv");
  ASSERT_EQ(a.size(), 7u);
  EXPECT_EQ(a, b);
  // the same weights: the same action at a state
  Policy pa = Policy::Load(whole + "/policy.pt", "a"), pb = Policy::Load(split + "/policy.pt", "b");
  EXPECT_EQ(pa.Act({2600.0, -0.01, 1.0}), pb.Act({2600.0, -0.01, 1.0}));
}

// The same with every learning option of the landing task on: TD3, 3-step returns, dispersed
// episodes, the aerodynamic-acceleration observation and selection on dispersed cases.
TEST(TrainCliTest, Td3NStepDispersedRunResumesExactlyAndExportsAFourInputPolicy) {
  TempDir dir;
  std::string text = kSmallConfig;
  text.replace(text.find("[ddpg]\n"), 7,
               "[ddpg]\nalgorithm = \"td3\"\nn_step = 3\npolicy_delay = 2\n");
  text.replace(text.find("[environment]\n"), 14, "[environment]\nobservations = \"state_aero\"\n");
  text +=
      "dispersed_fraction = 0.5\nselection_cases = 2\n[evaluation]\ninitial_altitude_spread_km = "
      "2.0\n";
  const std::string config = dir.Write("td3.toml", text);
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 6, 2);
  const auto a = MetricsWithoutTimes(whole + "/metrics.csv");
  ASSERT_EQ(a.size(), 7u);
  EXPECT_EQ(a, MetricsWithoutTimes(split + "/metrics.csv"));
  // evaluations.csv names the selection flights: 2 cases each time
  const auto evaluations = Lines(ReadFile(whole + "/evaluations.csv"));
  ASSERT_GE(evaluations.size(), 2u);
  EXPECT_NE(evaluations[0].find("selection_successes"), std::string::npos) << evaluations[0];
  Policy pa = Policy::Load(whole + "/policy.pt", "a"), pb = Policy::Load(split + "/policy.pt", "b");
  EXPECT_EQ(pa.observation_set, ObservationSet::kStateAero);
  EXPECT_EQ(pa.metadata["algorithm"], "td3");
  const Observation o{2600.0, -0.01, 1.0, 0.3};
  EXPECT_EQ(pa.Act(o), pb.Act(o));
  // a three-value observation is refused with a message naming the policy
  try {
    pa.Act({2600.0, -0.01, 1.0});
    ADD_FAILURE() << "a 3-value observation was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("observes 4"), std::string::npos) << e.what();
  }
  // the CLI takes the fourth value
  const auto printed =
      RunCommand(Titanrl("policy " + whole + "/policy.pt --state 2600 -0.01 1.0 0.3"));
  EXPECT_EQ(printed.exit_code, 0) << printed.text;
  const auto short_state =
      RunCommand(Titanrl("policy " + whole + "/policy.pt --state 2600 -0.01 1.0"));
  EXPECT_EQ(short_state.exit_code, 2) << short_state.text;
}

// ddpg.policy_average_tau: the checkpoints judge and export a Polyak average of the actor. The
// learning is the same as without it (the same metrics.csv: the environments fly the actor),
// the exported policy is another one, and a stopped and resumed run repeats the whole one.
TEST(TrainCliTest, PolicyAverageIsJudgedAndExportedWithoutChangingTheLearning) {
  TempDir dir;
  std::string averaged = kSmallConfig;
  averaged.replace(averaged.find("[ddpg]\n"), 7, "[ddpg]\npolicy_average_tau = 0.05\n");
  averaged += "selection_cases = 2\n";
  const std::string plain_config = dir.Write("plain.toml", kSmallConfig + "selection_cases = 2\n");
  const std::string config = dir.Write("averaged.toml", averaged);
  const std::string plain = dir.path() + "/plain";
  TrainOk(plain_config, plain, "--episodes 6");
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 6, 2);
  const auto a = MetricsWithoutTimes(whole + "/metrics.csv");
  ASSERT_EQ(a.size(), 7u);
  EXPECT_EQ(a, MetricsWithoutTimes(plain + "/metrics.csv"));
  EXPECT_EQ(a, MetricsWithoutTimes(split + "/metrics.csv"));
  // evaluations.csv without its wall_s column: the same checkpoints judged the same way
  auto without_wall = [](const std::string& path) {
    std::vector<std::string> out;
    for (const std::string& line : Lines(ReadFile(path)))
      out.push_back(line.substr(0, line.rfind(',')));
    return out;
  };
  const auto judged = without_wall(whole + "/evaluations.csv");
  ASSERT_EQ(judged.size(), 4u);  // the header and a checkpoint per round of two episodes
  EXPECT_EQ(judged, without_wall(split + "/evaluations.csv"));
  EXPECT_NE(judged, without_wall(plain + "/evaluations.csv"));
  const Observation o{2600.0, -0.01, 1.0};
  Policy pw = Policy::Load(whole + "/policy.pt", "w"), ps = Policy::Load(split + "/policy.pt", "s"),
         pp = Policy::Load(plain + "/policy.pt", "p");
  EXPECT_EQ(pw.Act(o), ps.Act(o));
  EXPECT_NE(pw.Act(o), pp.Act(o));
  // out of range is bad input naming the key
  const std::string bad = kSmallConfig.substr(0, kSmallConfig.find("[ddpg]\n")) +
                          "[ddpg]\npolicy_average_tau = 1.5\n" +
                          kSmallConfig.substr(kSmallConfig.find("[ddpg]\n") + 7);
  const auto refused = RunCommand(
      Titanrl("train --config " + dir.Write("bad.toml", bad) + " --run " + dir.path() + "/bad"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("ddpg.policy_average_tau"), std::string::npos) << refused.text;
}

// training.selection_tiebreak_cases: a checkpoint that lands the nominal flight and every
// selection case softly flies the next cases of the selection stream, and its score gains
// their soft landings; the learning and the first cases' flights are the same as without it.
// With touchdown limits no flight misses, every checkpoint lands them all.
TEST(TrainCliTest, TiebreakCasesAreFlownByCheckpointsThatLandEverySelectionCase) {
  TempDir dir;
  std::string base = kSmallConfig + "selection_cases = 2\n";
  base.replace(base.find("[environment]\n"), 14,
               "[environment]\nmax_vertical_speed_ms = 1000.0\nmax_horizontal_speed_ms = 1000.0\n");
  const std::string plain_config = dir.Write("plain.toml", base);
  const std::string config = dir.Write("tiebreak.toml", base + "selection_tiebreak_cases = 3\n");
  const std::string plain = dir.path() + "/plain";
  TrainOk(plain_config, plain, "--episodes 4");
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 4, 2);
  EXPECT_EQ(MetricsWithoutTimes(whole + "/metrics.csv"),
            MetricsWithoutTimes(plain + "/metrics.csv"));
  const auto rows = ReadCsvRows(whole + "/evaluations.csv"),
             plain_rows = ReadCsvRows(plain + "/evaluations.csv");
  ASSERT_EQ(rows.size(), 3u);  // the header and a checkpoint per round of two episodes
  ASSERT_EQ(plain_rows.size(), rows.size());
  const auto& h = rows[0];
  const long successes = CsvColumn(h, "selection_successes"),
             cases = CsvColumn(h, "tiebreak_cases"), soft = CsvColumn(h, "tiebreak_successes"),
             score = CsvColumn(h, "score"), mean_return = CsvColumn(h, "selection_mean_return");
  ASSERT_TRUE(successes >= 0 && cases >= 0 && soft >= 0 && score >= 0 && mean_return >= 0);
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    SCOPED_TRACE("checkpoint " + std::to_string(r));
    // the nominal flight and the two selection cases as without the tie-break
    EXPECT_EQ(row[successes], "2");
    EXPECT_EQ(row[successes], plain_rows[r][CsvColumn(plain_rows[0], "selection_successes")]);
    EXPECT_EQ(row[mean_return], plain_rows[r][CsvColumn(plain_rows[0], "selection_mean_return")]);
    EXPECT_EQ(row[cases], "3");
    EXPECT_EQ(row[soft], "3");
    EXPECT_NEAR(std::stod(row[score]),
                std::stod(plain_rows[r][CsvColumn(plain_rows[0], "score")]) + 3.0, 1e-6);
    EXPECT_EQ(plain_rows[r][CsvColumn(plain_rows[0], "tiebreak_cases")], "0");
  }
  // resumed: the same judgements
  const auto split_rows = ReadCsvRows(split + "/evaluations.csv");
  ASSERT_EQ(split_rows.size(), rows.size());
  for (std::size_t r = 1; r < rows.size(); ++r) {
    EXPECT_EQ(std::vector<std::string>(rows[r].begin(), rows[r].end() - 1),
              std::vector<std::string>(split_rows[r].begin(), split_rows[r].end() - 1));
  }
  // with touchdown limits no flight meets, no checkpoint lands them all: no tie-break flights
  std::string hard_config = kSmallConfig + "selection_cases = 2\nselection_tiebreak_cases = 3\n";
  hard_config.replace(hard_config.find("[environment]\n"), 14,
                      "[environment]\nmax_vertical_speed_ms = 1e-6\n");
  const std::string hard = dir.path() + "/hard";
  TrainOk(dir.Write("hard.toml", hard_config), hard, "--episodes 4");
  const auto hard_rows = ReadCsvRows(hard + "/evaluations.csv");
  ASSERT_EQ(hard_rows.size(), 3u);
  for (std::size_t r = 1; r < hard_rows.size(); ++r) {
    EXPECT_EQ(hard_rows[r][CsvColumn(hard_rows[0], "selection_successes")], "0");
    EXPECT_EQ(hard_rows[r][CsvColumn(hard_rows[0], "tiebreak_cases")], "0");
    EXPECT_EQ(hard_rows[r][CsvColumn(hard_rows[0], "tiebreak_successes")], "0");
  }
  // without selection cases there is nothing to break a tie of: refused, naming the key
  const auto refused = RunCommand(Titanrl(
      "train --config " + dir.Write("bad.toml", kSmallConfig + "selection_tiebreak_cases = 3\n") +
      " --run " + dir.path() + "/bad"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("training.selection_tiebreak_cases"), std::string::npos)
      << refused.text;
}

// training.revert_margin_flights: a checkpoint judged worse than the best one by more than
// the margin puts the agent back to the best checkpoint's. With a margin of almost nothing
// every checkpoint is either a new best or goes back to the best, so the run ends with the
// best policy as its policy.pt; the learning differs from the same run without the margin, and
// a stopped and resumed run repeats the whole one.
TEST(TrainCliTest, RevertMarginPutsTheAgentBackToTheBestCheckpointAndResumesExactly) {
  TempDir dir;
  const std::string base = kSmallConfig + "selection_cases = 2\n";
  const std::string plain_config = dir.Write("plain.toml", base);
  const std::string config = dir.Write("revert.toml", base + "revert_margin_flights = 1e-9\n");
  const std::string plain = dir.path() + "/plain";
  TrainOk(plain_config, plain, "--episodes 10");
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 10, 4);
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(whole + "/summary.json"));
  const long reverts = summary["training"]["reverts"].get<long>();
  EXPECT_GE(reverts, 1) << ReadFile(whole + "/evaluations.csv");
  EXPECT_EQ(nlohmann::json::parse(ReadFile(plain + "/summary.json"))["training"]["reverts"], 0);
  const auto a = MetricsWithoutTimes(whole + "/metrics.csv");
  ASSERT_EQ(a.size(), 11u);
  EXPECT_EQ(a, MetricsWithoutTimes(split + "/metrics.csv"));
  EXPECT_NE(a, MetricsWithoutTimes(plain + "/metrics.csv"));
  EXPECT_EQ(nlohmann::json::parse(ReadFile(split + "/summary.json"))["training"]["reverts"],
            reverts);
  const Observation o{2600.0, -0.01, 1.0};
  Policy last = Policy::Load(whole + "/policy.pt", "last"),
         best = Policy::Load(whole + "/best_policy.pt", "best"),
         resumed = Policy::Load(split + "/policy.pt", "resumed");
  EXPECT_EQ(last.Act(o), best.Act(o));
  EXPECT_EQ(last.Act(o), resumed.Act(o));
  // the concurrent learner moves the agent while a checkpoint is judged: refused
  const auto refused =
      RunCommand(Titanrl("train --config " + config + " --run " + dir.path() +
                         "/concurrent --set training.mode=concurrent --plot-format none"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("training.revert_margin_flights"), std::string::npos) << refused.text;
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/concurrent/checkpoint.pt"));
}

// training.attempt_episodes: every 4 episodes a new attempt starts with a fresh agent (its
// weights seeded from the run's stream) and the replay buffer as it was before the first
// episode. Its first episodes' critic value of the start (q0, taken as an episode starts) is
// neither the last attempt's nor the first episode's; the random streams go on, so the attempts
// fly other episodes; a stopped and resumed run (stopped inside an attempt) repeats the whole
// one.
TEST(TrainCliTest, AttemptsStartWithAFreshAgentAndTheFirstReplayAndResumeExactly) {
  TempDir dir;
  const std::string config =
      dir.Write("attempts.toml", kSmallConfig + "selection_cases = 2\nattempt_episodes = 4\n");
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 10, 6);
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(whole + "/summary.json"));
  EXPECT_EQ(summary["training"]["attempts"], 3);  // from episodes 1, 5 and 9
  const auto a = MetricsWithoutTimes(whole + "/metrics.csv");
  ASSERT_EQ(a.size(), 11u);
  EXPECT_EQ(a, MetricsWithoutTimes(split + "/metrics.csv"));
  // metrics.csv:
  // episode,steps,total_steps,total_updates,episode_reward,average_reward,episode_q0,...
  auto cell = [&](std::size_t row, int column) {
    std::istringstream in(a.at(row));
    std::string c;
    for (int k = 0; k <= column; ++k) std::getline(in, c, ',');
    return c;
  };
  ASSERT_EQ(cell(0, 6), "episode_q0") << a[0];
  EXPECT_GT(std::stol(cell(4, 3)), 0) << "no update before the second attempt";
  EXPECT_EQ(cell(5, 6), cell(6, 6));  // both start the attempt
  EXPECT_NE(cell(5, 6), cell(1, 6));
  EXPECT_NE(cell(5, 6), cell(4, 6));
  EXPECT_NE(cell(9, 6), cell(5, 6));
  EXPECT_NE(cell(5, 4), cell(1, 4));  // another episode: the noise and starts go on
  const Observation o{2600.0, -0.01, 1.0};
  EXPECT_EQ(Policy::Load(whole + "/policy.pt", "whole").Act(o),
            Policy::Load(split + "/policy.pt", "split").Act(o));
  // refused with the concurrent mode and with going back to the best checkpoint
  for (const std::string set : {"training.mode=concurrent", "training.revert_margin_flights=2"}) {
    const auto refused = RunCommand(Titanrl("train --config " + config + " --run " + dir.path() +
                                            "/refused --set " + set + " --plot-format none"));
    EXPECT_EQ(refused.exit_code, 2) << refused.text;
    EXPECT_NE(refused.text.find("training.attempt_episodes"), std::string::npos) << refused.text;
  }
}

// training.members = 2: two learners on their own threads, in run/member1 and run/member2.
// Member 1 is the run's seed, judged on the run seed's selection cases: the same run as a
// single learner of that seed, step for step, however the threads interleave; member 2 is
// another one and repeats too. The run's best_policy.pt, policy.pt, metrics and evaluations
// are the best member's, and a stopped and resumed run repeats the whole one.
TEST(TrainCliTest, MembersTrainOnTheirOwnThreadsAndTheRunKeepsTheBestMembersPolicy) {
  TempDir dir;
  const std::string base = kSmallConfig + "selection_cases = 2\n";
  const std::string single_config = dir.Write("single.toml", base);
  const std::string config = dir.Write("members.toml", base + "members = 2\n");
  const std::string single = dir.path() + "/single", again = dir.path() + "/again";
  TrainOk(single_config, single, "--episodes 6");
  const auto [whole, split] = TrainWholeAndSplit(dir, config, 6, 2);
  TrainOk(config, again, "--episodes 6");
  const auto one = MetricsWithoutTimes(whole + "/member1/metrics.csv");
  const auto two = MetricsWithoutTimes(whole + "/member2/metrics.csv");
  ASSERT_EQ(one.size(), 7u);
  EXPECT_EQ(one, MetricsWithoutTimes(single + "/metrics.csv"));
  EXPECT_NE(one, two);
  EXPECT_EQ(two, MetricsWithoutTimes(again + "/member2/metrics.csv"));
  EXPECT_EQ(one, MetricsWithoutTimes(split + "/member1/metrics.csv"));
  EXPECT_EQ(two, MetricsWithoutTimes(split + "/member2/metrics.csv"));
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(whole + "/summary.json"));
  const nlohmann::json& members = summary["training"]["members"];
  ASSERT_EQ(members.size(), 2u) << summary.dump();
  EXPECT_EQ(members[0]["seed"], 5);
  EXPECT_NE(members[1]["seed"], 5);
  const long best = summary["training"]["best_member"].get<long>();
  ASSERT_TRUE(best == 1 || best == 2) << summary.dump();
  EXPECT_GE(members[best - 1]["best_policy_score"].get<double>(),
            members[2 - best]["best_policy_score"].get<double>());
  const Observation o{2600.0, -0.01, 1.0};
  const std::string chosen = whole + "/member" + std::to_string(best);
  EXPECT_EQ(ReadFile(whole + "/metrics.csv"), ReadFile(chosen + "/metrics.csv"));
  EXPECT_EQ(ReadFile(whole + "/evaluations.csv"), ReadFile(chosen + "/evaluations.csv"));
  EXPECT_EQ(Policy::Load(whole + "/best_policy.pt", "run").Act(o),
            Policy::Load(chosen + "/best_policy.pt", "member").Act(o));
  EXPECT_EQ(Policy::Load(whole + "/policy.pt", "run").Act(o),
            Policy::Load(chosen + "/policy.pt", "member").Act(o));
  EXPECT_EQ(Policy::Load(whole + "/best_policy.pt", "run").Act(o),
            Policy::Load(split + "/best_policy.pt", "resumed").Act(o));
  // an existing members run is never overwritten without --resume
  const auto refused = RunCommand(Titanrl("train --config " + config + " --run " + whole));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("--resume"), std::string::npos) << refused.text;
}

// The concurrent mode (a learner thread beside the stepping thread): it trains, checkpoints,
// resumes and exports, and makes the updates updates_per_step asks for; what it does not
// promise is to repeat a run exactly.
TEST(TrainCliTest, ConcurrentModeTrainsCheckpointsResumesAndExports) {
  // the actor itself, then the Polyak average, judged and exported
  for (const std::string average : {"", "policy_average_tau = 0.05\n"}) {
    SCOPED_TRACE(average);
    TempDir dir;
    std::string text = kSmallConfig;
    text.replace(text.find("[ddpg]\n"), 7, "[ddpg]\n" + average);
    text += "mode = \"concurrent\"\nupdates_per_step = 0.5\nselection_cases = 2\n";
    const std::string config = dir.Write("concurrent.toml", text);
    const std::string run = dir.path() + "/run";
    const auto first = RunCommand(
        Titanrl("train --config " + config + " --run " + run + " --episodes 4 --plot-format none"));
    ASSERT_EQ(first.exit_code, 0) << first.text;
    EXPECT_EQ(InspectCheckpoint(run + "/checkpoint.pt"), 4);
    const auto resumed = RunCommand(Titanrl("train --config " + config + " --run " + run +
                                            " --episodes 6 --resume --plot-format none"));
    ASSERT_EQ(resumed.exit_code, 0) << resumed.text;
    EXPECT_EQ(InspectCheckpoint(run + "/checkpoint.pt"), 6);
    const auto rows = Lines(ReadFile(run + "/metrics.csv"));
    ASSERT_EQ(rows.size(), 7u);
    // the last row's counters: every update earned by the steps after the warm-up is made,
    // less the learner's allowed lag (64) and the fraction carried over
    std::vector<std::string> cells;
    {
      std::istringstream row(rows.back());
      for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    }
    const long steps = std::stol(cells.at(2)), updates = std::stol(cells.at(3));
    EXPECT_GT(updates, 0);
    EXPECT_LE(updates, static_cast<long>(0.5 * (steps - 50)) + 1);
    EXPECT_GE(updates, static_cast<long>(0.5 * (steps - 50)) - 66);
    Policy policy = Policy::Load(run + "/policy.pt", "policy");
    EXPECT_EQ(policy.metadata["episode"], 6);
    EXPECT_TRUE(std::filesystem::exists(run + "/best_policy.pt"));
  }
}

// Demonstrations: the shipped optimal landing flown open loop seeds the replay buffer, and
// behaviour cloning fits the actor to its actions before any episode (no RL update happens
// here: the warm-up is never reached).
TEST(TrainCliTest, DemonstrationsSeedTheReplayAndTheActorIsClonedFromThem) {
  TempDir dir;
  const std::string config = dir.Write(
      "demo.toml", R"TOML(
[ddpg]
hidden = 32
[training]
max_episodes = 2
num_envs = 2
warmup_steps = 100000000
replay_capacity = 20000
checkpoint_every = 2
behaviour_cloning_steps = 400
behaviour_cloning_weight = 1.0
seed = 3
)TOML" + std::string("demonstrations = [\"") +
                       testing::SourcePath("models/optimal_landing/solution.json") + "\"]\n");
  const std::string run = dir.path() + "/run";
  const auto out =
      RunCommand(Titanrl("train --config " + config + " --run " + run + " --plot-format none"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  EXPECT_NE(out.text.find("demonstration 1:"), std::string::npos) << out.text;
  EXPECT_NE(out.text.find("behaviour cloning: 400 Adam steps"), std::string::npos) << out.text;
  // the plan holds 45 deg and no thrust for its first hour: the cloned actor does the same in orbit
  Policy policy = Policy::Load(run + "/policy.pt", "policy");
  const double r_km = 2575.0 + 300.0, v_kms = std::sqrt(8978.14 / r_km);
  const std::vector<double> a = policy.Act({r_km, 0.0, v_kms});
  EXPECT_NEAR(a[0], 0.7853981633974483, 0.05 * 0.785);
  EXPECT_NEAR(a[1], 0.0, 0.05 * 400.0);
  // a start that is not the plan's is refused before training
  const std::string elsewhere = dir.Write(
      "elsewhere.toml", ReadFile(config) + "[environment]\ninitial_altitude_km = 200.0\n");
  const auto refused =
      RunCommand(Titanrl("train --config " + elsewhere + " --run " + dir.path() + "/other"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("training.demonstrations"), std::string::npos) << refused.text;
}

// The first number after `key` in `text` at or after `from`.
double NumberAfter(const std::string& text, const std::string& key, std::size_t from = 0) {
  const std::size_t at = text.find(key, from);
  if (at == std::string::npos) return std::nan("");
  return std::stod(text.substr(at + key.size()));
}

// A one-episode training without learning from the shipped plan as its demonstration, seed 3;
// `training_keys` are added to its [training] section.
std::string DemonstrationConfig(const std::string& training_keys) {
  return R"TOML(
[ddpg]
hidden = 32
[training]
max_episodes = 1
num_envs = 1
warmup_steps = 100000000
replay_capacity = 20000
checkpoint_every = 1
seed = 3
)TOML" + std::string("demonstrations = [\"") +
         testing::SourcePath("models/optimal_landing/solution.json") + "\"]\n" + training_keys;
}

// `titanrl train` of DemonstrationConfig(training_keys), written as dir/name.toml, into the run
// dir/name.
testing::CommandOutput TrainDemonstrationConfig(const TempDir& dir, const std::string& name,
                                                const std::string& training_keys) {
  const std::string config = dir.Write(name + ".toml", DemonstrationConfig(training_keys));
  return RunCommand(Titanrl("train --config " + config + " --run " + dir.path() + "/" + name +
                            " --plot-format none"));
}

// A demonstration training with `training_keys` is refused (exit 2) naming `field`.
void ExpectRefused(const TempDir& dir, const std::string& training_keys, const std::string& field) {
  const auto refused = TrainDemonstrationConfig(dir, "refused", training_keys);
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find(field), std::string::npos) << refused.text;
}

// training.demonstration_cases: a case of the demonstration stream is solved with its own
// model, and its plan flown open loop in that model lands when the solve said it would.
TEST(TrainCliTest, DemonstrationCasesAreSolvedAndFlownInTheirOwnModels) {
  TempDir dir;
  const std::string config = dir.Write(
      "cases.toml",
      DemonstrationConfig("demonstration_cases = 1\ndemonstration_max_iterations = 300\n"));
  const auto out = RunCommand(
      Titanrl("train --config " + config + " --run " + dir.path() + "/run --plot-format none"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::mt19937_64 rng = CaseRng(3, CaseStream::kDemonstration);
  const FlightCase drawn = DrawCase(
      DispersionOptions{}, FlightCase{"yelle1997_avg", 1.0, 2000.0, 0.006, 300.0, 1.0}, rng);
  const std::size_t solved = out.text.find("demonstration case 1: " + drawn.atmosphere_table);
  ASSERT_NE(solved, std::string::npos) << out.text;
  const double planned_s = NumberAfter(out.text, "touchdown at t = ", solved);
  const std::size_t flown = out.text.find("demonstration 2: ");
  ASSERT_NE(flown, std::string::npos) << out.text;
  ASSERT_NE(out.text.find("touchdown at t = ", flown), std::string::npos) << out.text;
  const double landed_s = NumberAfter(out.text, "touchdown at t = ", flown);
  EXPECT_NEAR(landed_s, planned_s, 0.01 * planned_s) << out.text;
  // a case needs a plan to be solved from
  const std::string alone =
      dir.Write("alone.toml", "[training]\ndemonstration_cases = 2\nmax_episodes = 1\n");
  const auto refused =
      RunCommand(Titanrl("train --config " + alone + " --run " + dir.path() + "/other"));
  EXPECT_EQ(refused.exit_code, 2) << refused.text;
  EXPECT_NE(refused.text.find("training.demonstration_cases"), std::string::npos) << refused.text;
}

// The touchdown speeds of the flown demonstration `n` in a train log.
std::pair<double, double> DemonstrationTouchdown(const std::string& text, int n) {
  const std::size_t at = text.find("demonstration " + std::to_string(n) + ": ");
  if (at == std::string::npos) return {std::nan(""), std::nan("")};
  const std::size_t down = text.find(" m/s down", at);
  const std::size_t comma = text.rfind(", ", down);
  return {std::stod(text.substr(comma + 2)), NumberAfter(text, "m/s down, ", at)};
}

// training.demonstration_replanning: the shipped plan re-planned from the flight's state at the
// guidance's points (here five: every 5000 s, then at 1 km and 100 m, each of at most 40
// iterations: the plan within its propellant budget costs 5-10 s a solve), with a touchdown
// margin, lands inside the soft-landing limits, flown in closed loop. Flown open loop on the
// environment's control intervals the plan lands at 0.95 / 2.61 m/s (measured).
TEST(TrainCliTest, ClosedLoopDemonstrationsLandInsideTheLimits) {
  TempDir dir;
  const auto train = [&](const std::string& name, const std::string& extra) {
    const std::string config = dir.Write(
        name + ".toml",
        "[guidance]\nmax_iterations = 40\nreplan_interval_s = 5000.0\n"
        "replan_altitudes_m = [1000.0, 100.0]\n" + DemonstrationConfig(extra));
    return RunCommand(Titanrl("train --config " + config + " --run " + dir.path() + "/" + name +
                              " --plot-format none"));
  };
  const auto open = train("open", "");
  ASSERT_EQ(open.exit_code, 0) << open.text;
  EXPECT_EQ(open.text.find("(closed loop)"), std::string::npos) << open.text;
  const auto closed =
      train("closed", "demonstration_replanning = true\ndemonstration_touchdown_margin_ms = 0.3\n");
  ASSERT_EQ(closed.exit_code, 0) << closed.text;
  ASSERT_NE(closed.text.find("(closed loop)"), std::string::npos) << closed.text;
  const auto [down_ms, along_ms] = DemonstrationTouchdown(closed.text, 1);
  EXPECT_LE(down_ms, 1.5) << closed.text;
  EXPECT_LE(along_ms, 3.0) << closed.text;
  // a margin must leave positive limits
  const auto wide =
      train("wide", "demonstration_replanning = true\ndemonstration_touchdown_margin_ms = 1.75\n");
  EXPECT_EQ(wide.exit_code, 2) << wide.text;
  EXPECT_NE(wide.text.find("training.demonstration_touchdown_margin_ms = 1.75"), std::string::npos)
      << wide.text;
  // and tightens something: the cases' solves or the re-plans
  const auto idle = train("idle", "demonstration_touchdown_margin_ms = 0.25\n");
  EXPECT_EQ(idle.exit_code, 2) << idle.text;
  EXPECT_NE(idle.text.find("training.demonstration_touchdown_margin_ms = 0.25"), std::string::npos)
      << idle.text;
}

// training.demonstration_hold = "mean": the shipped plan, flown on the environment's intervals
// with each interval's mean controls, lands near where the plan does (solution.json's
// touchdown); holding each interval's first controls ("start") lands it elsewhere. Measured on
// the plan within the propellant budget: the plan 1.427 / 2.370 m/s at t = 17004.3 s, mean-held
// 1.639 / 2.259 at 17006.8 s, start-held 2.378 m/s along.
TEST(TrainCliTest, MeanHeldDemonstrationsLandWhereTheirPlansDo) {
  TempDir dir;
  const auto train = [&](const std::string& name, const std::string& hold) {
    return TrainDemonstrationConfig(dir, name, "demonstration_hold = \"" + hold + "\"\n");
  };
  const nlohmann::json plan = nlohmann::json::parse(
      ReadFile(testing::SourcePath("models/optimal_landing/solution.json")))["touchdown"];
  const auto mean = train("mean", "mean");
  ASSERT_EQ(mean.exit_code, 0) << mean.text;
  const auto [down_ms, along_ms] = DemonstrationTouchdown(mean.text, 1);
  EXPECT_NEAR(down_ms, plan["vertical_speed_ms"].get<double>(), 0.25) << mean.text;
  EXPECT_NEAR(along_ms, plan["horizontal_speed_ms"].get<double>(), 0.25) << mean.text;
  EXPECT_NEAR(NumberAfter(mean.text, "touchdown at t = ", mean.text.find("demonstration 1: ")),
              plan["time_s"].get<double>(), 5.0)
      << mean.text;
  const auto start = train("start", "start");
  ASSERT_EQ(start.exit_code, 0) << start.text;
  EXPECT_GT(std::fabs(DemonstrationTouchdown(start.text, 1).second - along_ms), 0.05)
      << start.text;
  const auto bad = train("bad", "midpoint");
  EXPECT_EQ(bad.exit_code, 2) << bad.text;
  EXPECT_NE(bad.text.find("training.demonstration_hold"), std::string::npos) << bad.text;
}

// training.demonstration_touchdown_margin_ms also re-solves the first demonstration inside the
// margin; training.behaviour_cloning_soft_only clones only the flights that land softly.
TEST(TrainCliTest, MarginResolvesTheFirstDemonstrationAndCloningKeepsTheSoftFlights) {
  TempDir dir;
  const std::string config =
      dir.Write("soft.toml", DemonstrationConfig("demonstration_cases = 1\n"
                                                 "demonstration_touchdown_margin_ms = 0.25\n"
                                                 "behaviour_cloning_steps = 10\n"
                                                 "behaviour_cloning_soft_only = true\n"));
  const auto out = RunCommand(
      Titanrl("train --config " + config + " --run " + dir.path() + "/run --plot-format none"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const std::size_t resolved = out.text.find("first demonstration: re-solved inside the margin");
  ASSERT_NE(resolved, std::string::npos) << out.text;
  const std::size_t down = out.text.find(" m/s down", resolved);
  EXPECT_LE(std::stod(out.text.substr(out.text.rfind(", ", down) + 2)), 1.5 - 0.25 + 1e-3)
      << out.text;
  EXPECT_LE(NumberAfter(out.text, "m/s down, ", resolved), 3.0 - 0.25 + 1e-3) << out.text;
  // the cloned rows are the steps of the soft flights
  double cloned_steps = 0.0;
  int soft = 0;
  for (int n = 1; n <= 2; ++n) {
    const std::string key = "demonstration " + std::to_string(n) + ": ";
    const double steps = NumberAfter(out.text, key);
    ASSERT_FALSE(std::isnan(steps)) << out.text;
    const auto [down_ms, along_ms] = DemonstrationTouchdown(out.text, n);
    const bool landed_soft = down_ms <= 1.5 && along_ms <= 3.0;
    EXPECT_EQ(out.text.find(key + "not soft, not cloned") == std::string::npos, landed_soft)
        << out.text;
    if (landed_soft) {
      cloned_steps += steps;
      ++soft;
    }
  }
  // the first demonstration, re-solved inside the margin, lands softly on every machine; the
  // case's flight lands hard here (seed 3: 3.27 m/s along), but where IPOPT's path to the case's
  // optimum differs (another CPU's BLAS rounding) it may land softly and be cloned too: the rule
  // above is checked flight by flight either way
  ASSERT_GE(soft, 1) << out.text;
  EXPECT_EQ(NumberAfter(out.text, "Adam steps on "), cloned_steps) << out.text;
  // a filter with nothing to filter is refused
  ExpectRefused(dir, "behaviour_cloning_soft_only = true\n",
                "training.behaviour_cloning_soft_only");
}

// training.demonstration_keep_feasible: a case's solve stopped at its iteration cap flies when
// the point it reports lands within the limits and meets every constraint; without the option
// such a case is left out.
TEST(TrainCliTest, FeasibleCappedDemonstrationSolvesAreKeptOnRequest) {
  TempDir dir;
  const auto train = [&](const std::string& name, const std::string& extra) {
    return TrainDemonstrationConfig(
        dir, name, "demonstration_cases = 1\ndemonstration_max_iterations = 10\n" + extra);
  };
  // seed 3's case stops at 10 iterations (on this machine on every grid, its fitted-grid point
  // feasible); where it stops and whether that point is feasible is IPOPT's path, which other
  // CPUs' rounding changes, so the rule is checked on what the solve reported
  const auto strict = train("strict", "");
  ASSERT_EQ(strict.exit_code, 0) << strict.text;
  const std::size_t strict_case = strict.text.find("demonstration case 1: ");
  ASSERT_NE(strict_case, std::string::npos) << strict.text;
  const bool capped =
      strict.text.find(": max_iterations after", strict_case) != std::string::npos;
  if (capped) {
    // without the option a capped solve is left out
    EXPECT_NE(strict.text.find("demonstration case 1: not solved (max_iterations), left out"),
              std::string::npos)
        << strict.text;
    EXPECT_EQ(strict.text.find("demonstration 2: "), std::string::npos) << strict.text;
  }
  const auto kept = train("kept", "demonstration_keep_feasible = true\n");
  ASSERT_EQ(kept.exit_code, 0) << kept.text;
  const std::size_t solved = kept.text.find("demonstration case 1: ");
  ASSERT_NE(solved, std::string::npos) << kept.text;
  const std::string line = kept.text.substr(solved, kept.text.find('\n', solved) - solved);
  EXPECT_EQ(line.find(": max_iterations after") != std::string::npos, capped) << kept.text;
  const bool kept_capped =
      kept.text.find("demonstration case 1: kept, feasible at the iteration cap") !=
      std::string::npos;
  std::printf("capped: %d, kept at the cap: %d\n", capped, kept_capped);
  if (!kept_capped) {
    // a capped point that is not feasible is left out with the option too
    if (capped) {
      EXPECT_NE(kept.text.find("demonstration case 1: not solved (max_iterations), left out"),
                std::string::npos)
          << kept.text;
    }
  } else {
    ASSERT_TRUE(capped) << kept.text;
    // a kept point lands within the limits, is flown as the second demonstration and lands
    // where it planned to
    const std::size_t down = kept.text.find(" m/s down", solved);
    ASSERT_NE(down, std::string::npos) << kept.text;
    EXPECT_LE(std::stod(kept.text.substr(kept.text.rfind(", ", down) + 2)), 1.5 + 1e-3)
        << kept.text;
    EXPECT_LE(NumberAfter(kept.text, "m/s down, ", solved), 3.0 + 1e-3) << kept.text;
    const double planned_s = NumberAfter(kept.text, "touchdown at t = ", solved);
    const std::size_t flown = kept.text.find("demonstration 2: ");
    ASSERT_NE(flown, std::string::npos) << kept.text;
    EXPECT_NEAR(NumberAfter(kept.text, "touchdown at t = ", flown), planned_s, 0.01 * planned_s)
        << kept.text;
  }
  // the option needs solves to judge
  ExpectRefused(dir, "demonstration_keep_feasible = true\n",
                "training.demonstration_keep_feasible");
}

// The lines of a train log that start with `prefix` (after the log's time and level).
std::vector<std::string> LogLines(const std::string& text, const std::string& prefix) {
  std::vector<std::string> found;
  for (const std::string& line : Lines(text)) {
    const std::size_t at = line.find(prefix);
    if (at != std::string::npos) found.push_back(line.substr(at));
  }
  return found;
}

// training.demonstration_library: `titanrl train --write-demonstrations FILE` writes the
// config's solves (the first demonstration re-solved inside the margin, the cases of the
// seed's demonstration stream), and a run that reads them flies and clones the same
// demonstrations as the run that solves them: the same flights, metrics and weights. A
// library is refused for a config whose solves would differ, and when it is malformed.
TEST(TrainCliTest, DemonstrationLibraryRepeatsTheRunThatSolvesItsDemonstrations) {
  TempDir dir;
  const std::string solves =
      "demonstration_cases = 1\ndemonstration_touchdown_margin_ms = 0.25\n"
      "behaviour_cloning_steps = 10\n";
  const auto solved = TrainDemonstrationConfig(dir, "solved", solves);
  ASSERT_EQ(solved.exit_code, 0) << solved.text;
  ASSERT_NE(solved.text.find("first demonstration: re-solved inside the margin"), std::string::npos)
      << solved.text;
  const std::string config = dir.path() + "/solved.toml";
  const std::string library = dir.path() + "/library.json";
  const auto written =
      RunCommand(Titanrl("train --config " + config + " --write-demonstrations " + library));
  ASSERT_EQ(written.exit_code, 0) << written.text;
  EXPECT_NE(written.text.find("the first re-solved, 1 case(s) kept, 0 left out (seed 3"),
            std::string::npos)
      << written.text;
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/runs")) << "no run directory is made";
  const std::string uses = solves + "demonstration_library = \"" + library + "\"\n";
  const auto read = TrainDemonstrationConfig(dir, "read", uses);
  ASSERT_EQ(read.exit_code, 0) << read.text;
  EXPECT_EQ(read.text.find("re-solved inside the margin"), std::string::npos) << read.text;
  EXPECT_NE(read.text.find("demonstration case 1 (library, seed 3): "), std::string::npos)
      << read.text;
  const auto flights = LogLines(solved.text, "demonstration ");
  std::vector<std::string> flown;
  for (const std::string& line : flights) {
    if (line.rfind("demonstration 1: ", 0) == 0 || line.rfind("demonstration 2: ", 0) == 0) {
      flown.push_back(line.substr(0, line.find(", wall")));
    }
  }
  ASSERT_EQ(flown.size(), 2u) << solved.text;
  for (const std::string& line : flown) {
    EXPECT_NE(read.text.find(line), std::string::npos) << line << "\n" << read.text;
  }
  EXPECT_EQ(MetricsWithoutTimes(dir.path() + "/solved/metrics.csv"),
            MetricsWithoutTimes(dir.path() + "/read/metrics.csv"));
  Policy a = Policy::Load(dir.path() + "/solved/policy.pt", "a");
  Policy b = Policy::Load(dir.path() + "/read/policy.pt", "b");
  EXPECT_EQ(a.Act({2600.0, -0.01, 1.0}), b.Act({2600.0, -0.01, 1.0}));

  // other solves (a wider margin) refuse it, naming the key
  const auto other =
      TrainDemonstrationConfig(dir, "other",
                               "demonstration_cases = 1\ndemonstration_touchdown_margin_ms = 0.3\n"
                               "demonstration_library = \"" +
                                   library + "\"\n");
  EXPECT_EQ(other.exit_code, 2) << other.text;
  EXPECT_NE(other.text.find("training.demonstration_library " + library + ".key = "),
            std::string::npos)
      << other.text;
  // malformed libraries: each refusal names the field
  const std::string text = ReadFile(library);
  const auto refuses = [&](const std::string& name, const std::string& broken,
                           const std::string& field) {
    const std::string path = dir.Write(name + ".json", broken);
    std::string keys = solves + "demonstration_library = \"" + path + "\"\n";
    const auto out = TrainDemonstrationConfig(dir, name, keys);
    EXPECT_EQ(out.exit_code, 2) << name << ": " << out.text;
    EXPECT_NE(out.text.find(field), std::string::npos) << name << ": " << out.text;
  };
  refuses("truncated", text.substr(0, text.size() / 2), "is not valid JSON");
  refuses("solution", ReadFile(testing::SourcePath("models/optimal_landing/solution.json")),
          "is not a demonstration library");
  auto edited = [&](const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json j = nlohmann::json::parse(text);
    edit(j);
    return j.dump();
  };
  refuses("table", edited([](nlohmann::json& j) {
            j["cases"][0]["case"]["atmosphere_table"] = "/etc/passwd";
          }),
          "cases[0].case.atmosphere_table = /etc/passwd");
  refuses("alpha",
          edited([](nlohmann::json& j) { j["cases"][0]["segments"][1]["alpha_rad"] = 9.0; }),
          "cases[0] segments[1].alpha_rad = 9");
  refuses("scale", edited([](nlohmann::json& j) { j["cases"][0]["case"]["density_scale"] = -1.0; }),
          "cases[0].case.density_scale = -1");
  refuses("count", edited([](nlohmann::json& j) { j["cases"] = nlohmann::json::array(); }),
          ".cases = 0");
  refuses("version", edited([](nlohmann::json& j) { j["version"] = 2; }), ".version = 2");
  refuses("format", edited([](nlohmann::json& j) { j["format"] = 5; }),
          "is not a demonstration library");
  refuses("missing", edited([](nlohmann::json& j) { j.erase("first_demonstration"); }),
          ".first_demonstration = (missing)");
  // training flags mean nothing to it
  const auto with_run = RunCommand(Titanrl("train --config " + config + " --write-demonstrations " +
                                           library + " --run " + dir.path() + "/x"));
  EXPECT_EQ(with_run.exit_code, 2) << with_run.text;
  EXPECT_NE(with_run.text.find("--run"), std::string::npos) << with_run.text;
  // nothing to write, and re-plans, are refused
  const std::string plain = dir.Write("plain.toml", DemonstrationConfig(""));
  const auto nothing =
      RunCommand(Titanrl("train --config " + plain + " --write-demonstrations " + library));
  EXPECT_EQ(nothing.exit_code, 2) << nothing.text;
  EXPECT_NE(nothing.text.find("--write-demonstrations = " + library), std::string::npos)
      << nothing.text;
  ExpectRefused(
      dir,
      solves + "demonstration_replanning = true\ndemonstration_library = \"" + library + "\"\n",
      "training.demonstration_library");
}

// training.expert_label_flights: each checkpoint flies a case of the label stream with the
// policy down to an altitude drawn from the same stream, solves the case from the state it
// reached and flies that plan to the ground. Its transitions join the replay buffer and, where
// it lands softly, its rows the cloning term's demonstrations (the checkpoint holds them), so the
// learning differs
// from the same run without labels, and a stopped and resumed run repeats the whole one.
TEST(TrainCliTest, ExpertLabelsJoinTheReplayAndTheCloningTermAndResumeExactly) {
  TempDir dir;
  std::string base = DemonstrationConfig(
      "behaviour_cloning_steps = 200\nbehaviour_cloning_weight = 1.0\n"
      "dispersed_fraction = 0.5\n");
  base.replace(base.find("warmup_steps = 100000000"), 24,
               "warmup_steps = 500\nupdates_per_step = 0.05");
  // the plans are solved to the shipped plan's limits and land on them: wider limits here make
  // their flights soft, so that they are cloned
  base = "[environment]\nmax_vertical_speed_ms = 2.0\nmax_horizontal_speed_ms = 4.0\n" + base;
  // a large tank: the untrained policy burns the default one before its hand-over, and a solve
  // from there has nothing to land with (no usable solve)
  base = "[vehicle]\npropellant_kg = 1000.0\nisp_s = 1000.0\n" + base;
  const std::string labels =
      "expert_label_flights = 1\nexpert_label_min_altitude_km = 8.0\n"
      "expert_label_max_altitude_km = 10.0\nexpert_label_max_iterations = 400\n";
  const std::string plain_config = dir.Write("plain.toml", base);
  const std::string config = dir.Write("labels.toml", base + labels);
  TrainOk(plain_config, dir.path() + "/plain", "--episodes 2");
  const auto out = RunCommand(Titanrl("train --config " + config + " --run " + dir.path() +
                                      "/whole --episodes 2 --plot-format none"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  // the label stream: the case, then the hand-over altitude
  std::mt19937_64 rng = CaseRng(3, CaseStream::kLabel);
  const FlightCase drawn = DrawCase(
      DispersionOptions{}, FlightCase{"yelle1997_avg", 1.0, 2000.0, 0.006, 300.0, 1.0}, rng);
  const double handover_km = std::uniform_real_distribution<double>(8.0, 10.0)(rng);
  char expected[160];
  std::snprintf(expected, sizeof expected, "expert label 1 (%s x%.3f, hand-over at %.2f km, t = ",
                drawn.atmosphere_table.c_str(), drawn.density_scale, handover_km);
  const std::size_t first = out.text.find(expected);
  ASSERT_NE(first, std::string::npos) << expected << "\n" << out.text;
  // one label per checkpoint, each solved and flown to a touchdown
  long label_steps = 0, cloned_steps = 0, cloned = 0;  // a flight that misses is not cloned
  for (int k = 1; k <= 2; ++k) {
    const std::size_t at = out.text.find("expert label " + std::to_string(k) + " (");
    ASSERT_NE(at, std::string::npos) << out.text;
    const std::string line = out.text.substr(at, out.text.find('\n', at) - at);
    ASSERT_NE(line.find("steps, touchdown at "), std::string::npos) << line;
    const long steps = static_cast<long>(NumberAfter(line, "its plan flies "));
    label_steps += steps;
    if (line.find("not soft, not cloned") == std::string::npos) {
      cloned_steps += steps;
      ++cloned;
    }
  }
  EXPECT_GT(cloned_steps, 0) << out.text;
  const nlohmann::json summary =
      nlohmann::json::parse(ReadFile(dir.path() + "/whole/summary.json"))["training"];
  EXPECT_EQ(summary["expert_label_flights"], 2);
  EXPECT_EQ(summary["expert_labels_cloned"], cloned);
  EXPECT_EQ(out.text.find("expert label 3 ("), std::string::npos) << out.text;
  // the replay holds the episodes, the demonstration and the labels; the labels' rows are saved
  const long demo_steps = static_cast<long>(NumberAfter(out.text, "demonstration 1: "));
  const auto metrics = ReadCsvRows(dir.path() + "/whole/metrics.csv");
  const long episode_steps = std::stol(metrics.back()[CsvColumn(metrics[0], "total_steps")]);
  torch::serialize::InputArchive checkpoint;
  checkpoint.load_from(dir.path() + "/whole/checkpoint.pt");
  torch::Tensor replay, rows;
  checkpoint.read("replay.counters", replay);
  checkpoint.read("expert_labels.observations", rows);
  EXPECT_EQ(replay[1].item<long>(), episode_steps + demo_steps + label_steps);
  EXPECT_EQ(rows.size(0), cloned_steps);
  // the first episode is the plain run's; the second learns from the first label
  const auto plain = MetricsWithoutTimes(dir.path() + "/plain/metrics.csv"),
             whole = MetricsWithoutTimes(dir.path() + "/whole/metrics.csv");
  ASSERT_EQ(plain.size(), 3u);
  ASSERT_EQ(whole.size(), 3u);
  EXPECT_EQ(whole[1], plain[1]);
  EXPECT_NE(whole[2], plain[2]);
  // labels from a start episode on: the episodes before it are the plain run's, and the first
  // label is the stream's first
  const std::string late_config =
      dir.Write("late.toml", base + labels + "expert_label_start_episode = 1\n");
  const auto late = RunCommand(Titanrl("train --config " + late_config + " --run " + dir.path() +
                                       "/late --episodes 2 --plot-format none"));
  ASSERT_EQ(late.exit_code, 0) << late.text;
  EXPECT_NE(late.text.find(expected), std::string::npos) << late.text;
  EXPECT_EQ(late.text.find("expert label 2 ("), std::string::npos) << late.text;
  EXPECT_EQ(MetricsWithoutTimes(dir.path() + "/late/metrics.csv"), plain);
  // stopped after the first checkpoint and resumed: the same run
  TrainOk(config, dir.path() + "/split", "--episodes 1");
  TrainOk(config, dir.path() + "/split", "--episodes 2 --resume");
  EXPECT_EQ(MetricsWithoutTimes(dir.path() + "/split/metrics.csv"), whole);
  Policy a = Policy::Load(dir.path() + "/whole/policy.pt", "a");
  Policy b = Policy::Load(dir.path() + "/split/policy.pt", "b");
  EXPECT_EQ(a.Act({2600.0, -0.01, 1.0}), b.Act({2600.0, -0.01, 1.0}));
  // refusals name the key
  ExpectRefused(dir,
                "expert_label_flights = 1\nexpert_label_min_altitude_km = 2.0\n"
                "expert_label_max_altitude_km = 1.0\n",
                "training.expert_label_max_altitude_km");
  ExpectRefused(dir, "expert_label_flights = -1\n", "training.expert_label_flights");
  ExpectRefused(dir, labels + "expert_label_start_episode = -1\n",
                "training.expert_label_start_episode");
  ExpectRefused(dir, labels + "mode = \"concurrent\"\n", "training.expert_label_flights");
  const auto alone = RunCommand(Titanrl(
      "train --config " + dir.Write("alone.toml", kSmallConfig + "expert_label_flights = 1\n") +
      " --run " + dir.path() + "/alone"));
  EXPECT_EQ(alone.exit_code, 2) << alone.text;
  EXPECT_NE(alone.text.find("training.expert_label_flights"), std::string::npos) << alone.text;
}

// The shipped landing config reads its shipped demonstration library: the library's key is
// the config's (tools/train_models writes it again when the baseline or the config changes).
TEST(TrainCliTest, ShippedConfigReadsItsShippedDemonstrationLibrary) {
  TempDir dir;
  const auto out = RunCommand(Titanrl("train --config " +
                                      testing::SourcePath("configs/ddpg_landing_optimal.toml") +
                                      " --run " + dir.path() +
                                      "/run --episodes 1 --budget-s 0 --plot-format none --set "
                                      "training.behaviour_cloning_steps=1"));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  for (int k = 1; k <= 8; ++k) {
    EXPECT_NE(out.text.find("demonstration case " + std::to_string(k) + " (library, seed 3): "),
              std::string::npos)
        << out.text;
  }
  EXPECT_EQ(out.text.find("re-solved inside the margin"), std::string::npos) << out.text;
}

TEST(TrainCliTest, ResumeRejectsCorruptMissingAndMismatchedCheckpoints) {
  TempDir dir;
  const std::string config = dir.Write("small.toml", kSmallConfig);
  const std::string run = dir.path() + "/run";
  auto resume = [&](const std::string& cfg) {
    return RunCommand(
        Titanrl("train --config " + cfg + " --run " + run + " --resume --plot-format none"));
  };
  auto missing = resume(config);
  EXPECT_EQ(missing.exit_code, 2) << missing.text;
  EXPECT_NE(missing.text.find("no checkpoint"), std::string::npos) << missing.text;

  ASSERT_EQ(RunCommand(Titanrl("train --config " + config + " --run " + run +
                               " --episodes 2 --plot-format none"))
                .exit_code,
            0);
  const std::string changed = dir.Write("changed.toml", kSmallConfig + "[noise]\nsigma = 0.2\n");
  auto mismatched = resume(changed);
  EXPECT_EQ(mismatched.exit_code, 2) << mismatched.text;
  EXPECT_NE(mismatched.text.find("noise.sigma = 0.3, the config now has 0.2"), std::string::npos)
      << mismatched.text;
  EXPECT_EQ(std::count(mismatched.text.begin(), mismatched.text.end(), '\n'), 1) << mismatched.text;

  const std::string bytes = ReadFile(run + "/checkpoint.pt");
  std::ofstream(run + "/checkpoint.pt", std::ios::binary | std::ios::trunc)
      << bytes.substr(0, bytes.size() / 2);
  auto corrupt = resume(config);
  EXPECT_EQ(corrupt.exit_code, 2) << corrupt.text;
  EXPECT_NE(corrupt.text.find("corrupt"), std::string::npos) << corrupt.text;
  EXPECT_EQ(std::count(corrupt.text.begin(), corrupt.text.end(), '\n'), 1) << corrupt.text;

  // a well-formed checkpoint with NaN weights or a negative counter is refused
  std::ofstream(run + "/checkpoint.pt", std::ios::binary | std::ios::trunc) << bytes;
  auto rewrite = [&](const std::string& key, const torch::Tensor& value) {
    torch::serialize::InputArchive in;
    in.load_from(run + "/checkpoint.pt");
    torch::serialize::OutputArchive out;
    for (const std::string& k : in.keys()) {
      torch::Tensor t;
      if (in.try_read(k, t)) {
        out.write(k, k == key ? value : t);
        continue;
      }
      c10::IValue v;
      in.read(k, v);
      out.write(k, v);
    }
    out.save_to(run + "/checkpoint.pt");
  };
  {
    torch::serialize::InputArchive in;
    in.load_from(run + "/checkpoint.pt");
    torch::Tensor w;
    in.read("actor.l1.weight", w);
    rewrite("actor.l1.weight", torch::full_like(w, std::nan("")));
  }
  auto nan = resume(config);
  EXPECT_EQ(nan.exit_code, 2) << nan.text;
  EXPECT_NE(nan.text.find("actor.l1.weight holds non-finite values"), std::string::npos)
      << nan.text;
  std::ofstream(run + "/checkpoint.pt", std::ios::binary | std::ios::trunc) << bytes;
  rewrite("counters", torch::tensor({-5L, 10L, 10L}, torch::kLong));
  auto negative = resume(config);
  EXPECT_EQ(negative.exit_code, 2) << negative.text;
  EXPECT_NE(negative.text.find("episodes = -5"), std::string::npos) << negative.text;
}

// Kills the trainer with SIGKILL the moment it creates the temporary file of its second
// checkpoint (inotify), i.e. while that checkpoint is being written: the first checkpoint
// must still load, and a resume from it must work.
TEST(TrainCliTest, KillDuringACheckpointWriteLeavesThePreviousCheckpointIntact) {
  TempDir dir;
  const std::string config = dir.Write("small.toml", kSmallConfig);
  const std::string run = dir.path() + "/run";
  std::filesystem::create_directories(run);
  const int fd = inotify_init1(IN_NONBLOCK);
  ASSERT_GE(fd, 0);
  ASSERT_GE(inotify_add_watch(fd, run.c_str(), IN_CREATE), 0);
  const pid_t child = fork();
  if (child == 0) {
    const std::string binary = TITANRL_BINARY;
    ::execl(binary.c_str(), binary.c_str(), "--log-level", "off", "train", "--config",
            config.c_str(), "--run", run.c_str(), "--episodes", "40", "--num-envs", "1",
            "--plot-format", "none", static_cast<char*>(nullptr));
    _exit(127);
  }
  int temporaries = 0;
  bool killed = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  alignas(struct inotify_event) char buffer[4096];
  while (!killed && std::chrono::steady_clock::now() < deadline) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n <= 0) {
      int status = 0;
      if (::waitpid(child, &status, WNOHANG) == child) break;  // finished without a kill
      continue;
    }
    for (char* p = buffer; p < buffer + n;) {
      const auto* event = reinterpret_cast<const struct inotify_event*>(p);
      const std::string name = event->len > 0 ? event->name : "";
      if (name.rfind("checkpoint.pt.titanrl-tmp-", 0) == 0 && ++temporaries == 2) {
        ::kill(child, SIGKILL);
        killed = true;
        break;
      }
      p += sizeof(struct inotify_event) + event->len;
    }
  }
  ::close(fd);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(killed) << "the trainer never started its second checkpoint";
  ASSERT_TRUE(WIFSIGNALED(status));
  // the first checkpoint (or, if the rename won the race, the second) is intact
  const long episodes = InspectCheckpoint(run + "/checkpoint.pt");
  EXPECT_TRUE(episodes == 1 || episodes == 2) << episodes;
  const auto resumed =
      RunCommand(Titanrl("train --config " + config + " --run " + run +
                         " --episodes 3 --num-envs 1 --resume --plot-format none"));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.text;
  // rows written after the surviving checkpoint were dropped and then flown again
  const auto lines = Lines(ReadFile(run + "/metrics.csv"));
  ASSERT_EQ(lines.size(), 4u);
  for (int k = 1; k <= 3; ++k) EXPECT_EQ(lines[k].substr(0, 2), std::to_string(k) + ",");
  // and the killed and resumed run is the run that was never killed: the same rows and policy
  const std::string whole = dir.path() + "/whole";
  TrainOk(config, whole, "--episodes 3 --num-envs 1");
  EXPECT_EQ(MetricsWithoutTimes(run + "/metrics.csv"), MetricsWithoutTimes(whole + "/metrics.csv"));
  Policy resumed_policy = Policy::Load(run + "/policy.pt", "resumed");
  Policy uninterrupted = Policy::Load(whole + "/policy.pt", "whole");
  for (const Observation& o : {Observation{2600.0, -0.01, 1.0}, Observation{2580.0, -0.05, 0.3}})
    EXPECT_EQ(resumed_policy.Act(o), uninterrupted.Act(o));
}

}  // namespace
}  // namespace titanrl
