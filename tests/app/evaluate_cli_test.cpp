// `titanrl evaluate` end to end: a constant policy scripted here flies exactly the simulator's
// flight; the baseline replay lands where its solution.json says; the report files are all
// there, self-contained and complete; bad policies and a missing baseline fail cleanly.
#include <gtest/gtest.h>
#include <torch/script.h>

#include <filesystem>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "../test_util.h"
#include "app/config.h"
#include "eval/evaluator.h"
#include "rl/lander_env.h"

namespace titanrl {
namespace {

using testing::ReadFile;
using testing::RunCommand;
using testing::TempDir;

const std::string kConfig = testing::kSmallLandingToml + R"TOML(
[evaluation]
episodes = 5
threads = 2
)TOML";

using testing::Titanrl;

std::string Metadata(double alpha_high = 0.785398, double thrust_high = 400.0) {
  nlohmann::json m = {{"format", "titanrl-policy"},
                      {"actions",
                       {{{"name", "alpha_rad"}, {"low", 0.0}, {"high", alpha_high}},
                        {{"name", "thrust_n"}, {"low", 0.0}, {"high", thrust_high}}}}};
  return m.dump();
}

// forward returns `action` for every state (a float32 [1, 2] buffer, broadcast)
void SaveConstantPolicy(const std::string& path, float alpha, float thrust,
                        const std::string& metadata, int input_width = 3) {
  torch::jit::Module m("ConstantPolicy");
  m.register_buffer("action", torch::tensor({{alpha, thrust}}));
  m.register_buffer("w", torch::zeros({input_width, 2}));
  if (!metadata.empty()) m.register_attribute("metadata_json", c10::StringType::get(), metadata);
  std::string code = R"JIT(
def forward(self, observation: Tensor) -> Tensor:
    return torch.mm(observation, self.w) + self.action
)JIT";
  if (!metadata.empty()) code += "\ndef metadata(self) -> str:\n    return self.metadata_json\n";
  m.define(code);
  m.save(path);
}

// a two-segment open-loop schedule in solution.json form
std::string WriteSolution(const TempDir& dir, const std::string& config_toml) {
  nlohmann::json j = {{"config_toml", config_toml},
                      {"initial_altitude_km", 40.0},
                      {"cost_name", "heat_load"},
                      {"cost", 1.0},
                      {"segments",
                       {{{"start_s", 0.0}, {"alpha_rad", 0.6}, {"thrust_n", 350.0}},
                        {{"start_s", 500.0}, {"alpha_rad", 0.7}, {"thrust_n", 400.0}}}}};
  return dir.Write("solution.json", j.dump());
}

TEST(EvaluateCliTest, ConstantPolicyReproducesTheSimulatorAndTheReportIsComplete) {
  TempDir dir;
  const std::string config = dir.Write("eval.toml", kConfig);
  const std::string policy = dir.path() + "/constant.pt";
  const float alpha = 0.55f, thrust = 330.0f;
  SaveConstantPolicy(policy, alpha, thrust, Metadata());
  const std::string baseline = WriteSolution(dir, kConfig);
  const std::string out = dir.path() + "/report";
  const auto run = RunCommand(
      Titanrl("evaluate --policy " + policy + " --baseline " + baseline + " --config " + config +
              " --contenders policy,open_loop --out " + out + " --trajectories"));
  ASSERT_EQ(run.exit_code, 0) << run.text;

  // the same flight by hand: a Simulator advanced over the environment's control intervals
  const Config c = LoadConfig(config);
  const auto model = BuildFlightModel(c.planet, c.atmosphere, c.vehicle);
  LanderEnv intervals(model, c.integrator, c.environment);
  Simulator sim(model, c.integrator);
  sim.Reset(0.0, CircularOrbit(*model, 40.0));
  const Controls u{static_cast<double>(alpha), static_cast<double>(thrust)};
  SimStatus status = SimStatus::kRunning;
  while (status == SimStatus::kRunning) {
    status = sim.Advance(u, sim.time_s() + intervals.IntervalAt(sim.state()[0]));
  }
  ASSERT_EQ(status, SimStatus::kTouchdown);
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(out + "/summary.json"));
  const nlohmann::json& p = summary["nominal"]["policy"];
  EXPECT_EQ(p["outcome"], "touchdown");
  EXPECT_EQ(p["touchdown_vertical_ms"].get<double>(), -1000.0 * sim.state()[1]);
  EXPECT_EQ(p["touchdown_horizontal_ms"].get<double>(), 1000.0 * sim.state()[2]);
  EXPECT_EQ(p["flight_time_s"].get<double>(), sim.time_s());
  EXPECT_EQ(p["heat_load"].get<double>(), sim.integrals().heat_load);
  EXPECT_NEAR(p["thrust_impulse_ns"].get<double>(), thrust * sim.time_s(),
              1e-9 * thrust * sim.time_s());

  // the baseline replays its schedule with the ordinary simulator
  Simulator replay(model, c.integrator);
  ControlSchedule schedule;
  schedule.start_s = {0.0, 500.0};
  schedule.controls = {{0.6, 350.0}, {0.7, 400.0}};
  TrajectoryRecorder recorder(c.simulation.sample_interval_s);
  const RunResult r = Fly(replay, 0.0, CircularOrbit(*model, 40.0), MakeScheduleLaw(schedule),
                          c.simulation.t_end_s, &recorder);
  const nlohmann::json& b = summary["nominal"]["baseline"];
  EXPECT_EQ(b["touchdown_vertical_ms"].get<double>(), r.vertical_speed_ms())
      << std::setprecision(17) << b["touchdown_vertical_ms"].get<double>() - r.vertical_speed_ms()
      << " " << r.steps << " " << b.dump();
  EXPECT_EQ(b["flight_time_s"].get<double>(), r.t_s);

  // every file; summary.json holds every number of the headline and the distributions
  for (const char* f :
       {"report.html", "report.md", "summary.json", "flights.csv", "replans.csv",
        "plots/nominal.png", "plots/touchdown_scatter.png", "trajectories/policy_nominal_0.csv",
        "trajectories/baseline_dispersed_5.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  for (const char* scenario : {"nominal", "dispersed"}) {
    for (const char* contender : {"policy", "baseline"}) {
      const nlohmann::json& g = summary["aggregates"][scenario][contender];
      ASSERT_TRUE(g.contains("success_rate")) << scenario << contender;
      EXPECT_EQ(g["flights"], std::string(scenario) == "nominal" ? 1 : 5);
      for (const nlohmann::json& m : summary["metrics"]) {
        for (const char* stat : {"mean", "std", "p5", "p50", "p95"}) {
          EXPECT_TRUE(g["metrics"][m["name"].get<std::string>()].contains(stat))
              << m["name"] << stat;
        }
      }
    }
  }
  EXPECT_TRUE(summary["performance"].contains("inference_us_per_action"));
  // one row per flight and contender, both contenders on the same cases
  std::istringstream csv(ReadFile(out + "/flights.csv"));
  std::vector<std::string> rows;
  for (std::string line; std::getline(csv, line);) rows.push_back(line);
  ASSERT_EQ(rows.size(), 1u + 2u * 6u);
  auto case_columns = [](const std::string& row) {  // scenario .. along_track_scale
    const auto a = row.find(','),
               z = row.find(
                   ",",
                   row.find(
                       ",",
                       row.find(
                           ",",
                           row.find(
                               ",",
                               row.find(
                                   ",",
                                   row.find(",", row.find(",", row.find(",", a + 1) + 1) + 1) + 1) +
                                   1) +
                               1) +
                           1) +
                       1);
    return row.substr(a, z - a);
  };
  for (std::size_t k = 1; k <= 6; ++k)
    EXPECT_EQ(case_columns(rows[k]), case_columns(rows[k + 6])) << rows[k];

  // self-contained HTML: no network, no external files
  const std::string html = ReadFile(out + "/report.html");
  EXPECT_EQ(html.find("http"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  for (std::size_t at = html.find("src=\""); at != std::string::npos;
       at = html.find("src=\"", at + 1)) {
    EXPECT_EQ(html.compare(at + 5, 5, "data:"), 0) << html.substr(at, 60);
  }
  EXPECT_NE(html.find("m/s"), std::string::npos);
}

TEST(EvaluateCliTest, ShippedBaselineReplaysToItsSolutionTouchdown) {
  const std::string solution = testing::SourcePath("models/optimal_landing/solution.json");
  const nlohmann::json j = nlohmann::json::parse(ReadFile(solution));
  TempDir dir;
  const std::string policy = dir.path() + "/constant.pt";
  SaveConstantPolicy(policy, 0.785398f, 400.0f, Metadata());
  // the evaluator flies everything with its config's integrator: give it the optimizer's
  // (the [integrator] section of the solution's effective config)
  const std::string used = j["config_toml"].get<std::string>();
  const std::size_t begin = used.find("[integrator]");
  ASSERT_NE(begin, std::string::npos) << used;
  const std::size_t end = used.find("\n[", begin);
  const std::string config = dir.Write(
      "eval.toml", ReadFile(testing::SourcePath("configs/ddpg_landing.toml")) + "\n" +
                       used.substr(begin, end == std::string::npos ? end : end - begin + 1));
  const std::string out = dir.path() + "/report";
  const auto run =
      RunCommand(Titanrl("evaluate --policy " + policy + " --baseline " + solution + " --config " +
                         config + " --scenarios nominal --plot-format none --out " + out));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json b =
      nlohmann::json::parse(ReadFile(out + "/summary.json"))["nominal"]["baseline"];
  // exactly the replay stored by `titanrl optimize` (the same simulator and schedule) ...
  EXPECT_EQ(b["touchdown_vertical_ms"].get<double>(),
            j["replay"]["vertical_speed_ms"].get<double>());
  EXPECT_EQ(b["touchdown_horizontal_ms"].get<double>(),
            j["replay"]["horizontal_speed_ms"].get<double>());
  EXPECT_EQ(b["flight_time_s"].get<double>(), j["replay"]["touchdown_time_s"].get<double>());
  // ... and the optimizer's own touchdown to the integrators' agreement
  EXPECT_NEAR(b["touchdown_vertical_ms"].get<double>(),
              j["touchdown"]["vertical_speed_ms"].get<double>(), 1e-3);
  EXPECT_NEAR(b["touchdown_horizontal_ms"].get<double>(),
              j["touchdown"]["horizontal_speed_ms"].get<double>(), 1e-3);
  EXPECT_NEAR(b["flight_time_s"].get<double>(), j["touchdown"]["time_s"].get<double>(), 0.01);
}

// A policy scripted in Python (Debian's python3-torch) follows the same contract and flies.
TEST(EvaluateCliTest, PolicyScriptedInPythonIsEvaluated) {
  if (RunCommand("/usr/bin/python3 -c 'import torch'").exit_code != 0) {
    GTEST_SKIP() << "Debian's python3-torch is not installed";
  }
  TempDir dir;
  const std::string script =
      dir.Write("constant.py",
                "import json, sys, torch\n"
                "class Constant(torch.nn.Module):\n"
                "    def __init__(self):\n"
                "        super().__init__()\n"
                "        self.register_buffer('action', torch.tensor([[0.55, 330.0]]))\n"
                "        self.meta = json.dumps({'format': 'titanrl-policy', 'actions': [\n"
                "            {'name': 'alpha_rad', 'low': 0.0, 'high': 0.785398}, {'name': "
                "'thrust_n', 'low': 0.0, 'high': 400.0}]})\n"
                "    def forward(self, observation: torch.Tensor) -> torch.Tensor:\n"
                "        return self.action.expand(observation.shape[0], 2).clone()\n"
                "    @torch.jit.export\n"
                "    def metadata(self) -> str:\n"
                "        return self.meta\n"
                "torch.jit.script(Constant()).save(sys.argv[1])\n");
  const std::string python_policy = dir.path() + "/python.pt", cpp_policy = dir.path() + "/cpp.pt";
  const auto made = RunCommand("/usr/bin/python3 " + script + " " + python_policy);
  ASSERT_EQ(made.exit_code, 0) << made.text;
  SaveConstantPolicy(cpp_policy, 0.55f, 330.0f, Metadata());
  const std::string config = dir.Write("eval.toml", kConfig);
  const std::string baseline = WriteSolution(dir, kConfig);
  nlohmann::json nominal[2];
  int k = 0;
  for (const std::string& policy : {python_policy, cpp_policy}) {
    const std::string out = dir.path() + "/report" + std::to_string(k);
    const auto run = RunCommand(Titanrl("evaluate --policy " + policy + " --baseline " + baseline +
                                        " --config " + config +
                                        " --scenarios nominal --plot-format none --out " + out));
    ASSERT_EQ(run.exit_code, 0) << run.text;
    nominal[k++] = nlohmann::json::parse(ReadFile(out + "/summary.json"))["nominal"]["policy"];
  }
  // the same constant action from Python and from C++: the same flight
  EXPECT_EQ(nominal[0]["touchdown_vertical_ms"], nominal[1]["touchdown_vertical_ms"]);
  EXPECT_EQ(nominal[0]["flight_time_s"], nominal[1]["flight_time_s"]);
}

// exit code 2, one line naming the problem, and no report directory
void ExpectRejected(const std::string& args, const std::string& out, const std::string& fragment) {
  const auto run = RunCommand(Titanrl("evaluate " + args + " --out " + out));
  EXPECT_EQ(run.exit_code, 2) << run.text;
  EXPECT_NE(run.text.find(fragment), std::string::npos) << run.text;
  EXPECT_EQ(std::count(run.text.begin(), run.text.end(), '\n'), 1) << run.text;
  EXPECT_FALSE(std::filesystem::exists(out)) << "partial report left at " << out;
  for (const auto& e :
       std::filesystem::directory_iterator(std::filesystem::path(out).parent_path())) {
    EXPECT_EQ(e.path().filename().string().find("partial"), std::string::npos) << e.path();
  }
}

TEST(EvaluateCliTest, BadPoliciesAndAMissingBaselineGiveOneLineErrorsAndNoReport) {
  TempDir dir;
  const std::string config = dir.Write("eval.toml", kConfig);
  const std::string baseline = WriteSolution(dir, kConfig);
  const std::string out = dir.path() + "/report";
  const std::string common = " --config " + config + " --baseline " + baseline;

  const std::string wide = dir.path() + "/wide.pt";
  SaveConstantPolicy(wide, 0.5f, 100.0f, Metadata(), 4);
  ExpectRejected("--policy " + wide + common, out, "wrong input width");

  const std::string text = dir.Write("not_a_policy.pt", "this is not TorchScript\n");
  ExpectRejected("--policy " + text + common, out, "not a TorchScript module");

  const std::string bare = dir.path() + "/bare.pt";
  SaveConstantPolicy(bare, 0.5f, 100.0f, "");
  ExpectRejected("--policy " + bare + common, out, "missing metadata");

  const std::string outside = dir.path() + "/outside.pt";
  SaveConstantPolicy(outside, 0.5f, 500.0f, Metadata());
  ExpectRejected("--policy " + outside + common, out,
                 "action outside bounds on the probe states: thrust_n = 500");

  const std::string good = dir.path() + "/good.pt";
  SaveConstantPolicy(good, 0.5f, 100.0f, Metadata());
  ExpectRejected(
      "--policy " + good + " --config " + config + " --baseline " + dir.path() + "/missing.json",
      out, "--baseline");
  ExpectRejected("--policy " + dir.path() + "/missing.pt" + common, out, "--policy");
}

// --out replaces only an earlier report: a file, a training run or a policy's directory given
// as --out is refused before anything is flown, and stays as it was.
TEST(EvaluateCliTest, OutNeverReplacesWhatEvaluateDidNotWrite) {
  TempDir dir;
  const std::string config = dir.Write("eval.toml", kConfig);
  const std::string baseline = WriteSolution(dir, kConfig);
  const std::string good = dir.path() + "/good.pt";
  SaveConstantPolicy(good, 0.5f, 100.0f, Metadata());
  const std::string common = "evaluate --policy " + good + " --config " + config + " --baseline " +
                             baseline + " --scenarios nominal --plot-format none --out ";
  const std::string file = dir.Write("notes.txt", "keep me\n");
  const std::string run = dir.path() + "/run";
  std::filesystem::create_directories(run);
  std::ofstream(run + "/checkpoint.pt") << "weights";
  std::filesystem::copy_file(good, run + "/policy.pt");
  for (const std::string& target : {file, run}) {
    const auto out = RunCommand(Titanrl(common + target));
    EXPECT_EQ(out.exit_code, 2) << out.text;
    EXPECT_NE(out.text.find("--out"), std::string::npos) << out.text;
  }
  EXPECT_EQ(ReadFile(file), "keep me\n");
  EXPECT_EQ(ReadFile(run + "/checkpoint.pt"), "weights");
  EXPECT_TRUE(std::filesystem::exists(run + "/policy.pt"));
  // an earlier report, or an empty directory, is replaced
  const std::string report = dir.path() + "/report";
  ASSERT_EQ(RunCommand(Titanrl(common + report)).exit_code, 0);
  EXPECT_TRUE(std::filesystem::exists(report + "/.titanrl-evaluate"));
  EXPECT_EQ(RunCommand(Titanrl(common + report)).exit_code, 0);
  const std::string empty = dir.path() + "/empty";
  std::filesystem::create_directories(empty);
  EXPECT_EQ(RunCommand(Titanrl(common + empty)).exit_code, 0);
}

// mpirun on `ranks` ranks of this host, over shared memory and loopback only
std::string Mpirun(int ranks) {
  return "mpirun --mca btl self,vader --mca oob_tcp_if_include lo --oversubscribe "
         "--allow-run-as-root -np " +
         std::to_string(ranks) + " ";
}

}  // namespace

// the same flights on 1 and 3 MPI ranks (shared memory and loopback only): flights.csv byte
// for byte, summary.json but for its timings, the command line and the rank count
TEST(EvaluateCliTest, MpiRanksFlyTheSameCasesAsOneProcess) {
  if (std::system("command -v mpirun > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "mpirun is not installed";
  TempDir dir;
  const std::string args = "--log-level warn evaluate --policy " +
                           testing::SourcePath("models/ddpg_landing/policy.pt") + " --baseline " +
                           testing::SourcePath("models/optimal_landing/solution.json") +
                           " --scenarios nominal,dispersed --episodes 110 --threads 1 --contenders "
                           "policy,open_loop --plot-format none --out ";
  const auto one = RunCommand(Titanrl(args + dir.path() + "/one"));
  ASSERT_EQ(one.exit_code, 0) << one.text;
  const auto three = RunCommand(Mpirun(3) + Titanrl(args + dir.path() + "/three"));
  ASSERT_EQ(three.exit_code, 0) << three.text;
  EXPECT_EQ(ReadFile(dir.path() + "/one/flights.csv"), ReadFile(dir.path() + "/three/flights.csv"));
  nlohmann::json a = nlohmann::json::parse(ReadFile(dir.path() + "/one/summary.json"));
  nlohmann::json b = nlohmann::json::parse(ReadFile(dir.path() + "/three/summary.json"));
  EXPECT_EQ(a["performance"]["mpi_ranks"], 1);
  EXPECT_EQ(b["performance"]["mpi_ranks"], 3);
  for (nlohmann::json* j : {&a, &b}) {
    j->erase("performance");
    j->erase("compute");  // per-contender timings
    (*j)["versions"].erase("generated");
    (*j)["inputs"].erase("command");
  }
  EXPECT_EQ(a, b);
  // one report: rank 0 printed the summary once
  EXPECT_EQ(three.text.find("nominal policy"), three.text.rfind("nominal policy")) << three.text;
}

// The re-planning guidance's records and the trajectories gather from the ranks too: on one
// process and on two ranks, flights.csv, replans.csv and every trajectory file are the same
// bytes but for the re-plans' wall times (re-plans without a wall budget, so that they repeat;
// three re-plans a flight).
TEST(EvaluateCliTest, MpiRanksGatherRePlansAndTrajectories) {
  if (std::system("command -v mpirun > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "mpirun is not installed";
  TempDir dir;
  const std::string args =
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --scenarios nominal,dispersed --cases 3 --threads 1 --contenders "
      "policy,replanning,open_loop --trajectories --plot-format none --set guidance.max_replan_s=0"
      " --set guidance.max_iterations=30 --set guidance.replan_interval_s=1e6"
      " --set 'guidance.replan_altitudes_m=[5000, 500]' --out ";
  const auto one = RunCommand(Titanrl(args + dir.path() + "/one"));
  ASSERT_EQ(one.exit_code, 0) << one.text;
  const auto two = RunCommand(Mpirun(2) + Titanrl(args + dir.path() + "/two"));
  ASSERT_EQ(two.exit_code, 0) << two.text;
  // a CSV without its wall-time column (what a re-plan cost differs from run to run)
  const auto without_wall_times = [](const std::string& text, const std::string& column) {
    std::istringstream in(text);
    std::string line, out;
    long drop = -1;
    while (std::getline(in, line)) {
      std::vector<std::string> cells;
      std::istringstream row(line);
      for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
      if (!line.empty() && line.back() == ',') cells.emplace_back();
      if (drop < 0) drop = std::find(cells.begin(), cells.end(), column) - cells.begin();
      for (std::size_t k = 0; k < cells.size(); ++k)
        if (static_cast<long>(k) != drop) out += cells[k] + ",";
      out += "\n";
    }
    return out;
  };
  for (const auto& [file, column] :
       {std::pair<std::string, std::string>{"flights.csv", "replan_wall_max_s"},
        {"replans.csv", "wall_time_s"}}) {
    EXPECT_EQ(without_wall_times(ReadFile(dir.path() + "/one/" + file), column),
              without_wall_times(ReadFile(dir.path() + "/two/" + file), column))
        << file;
  }
  const std::string replans = ReadFile(dir.path() + "/one/replans.csv");
  EXPECT_GE(std::count(replans.begin(), replans.end(), '\n'), 9);  // a header and 2 a flight
  long trajectories = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path() + "/one/trajectories")) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(ReadFile(e.path().string()), ReadFile(dir.path() + "/two/trajectories/" + name))
        << name;
    ++trajectories;
  }
  EXPECT_EQ(trajectories, 12);  // three contenders, the nominal case and three dispersed ones
}

// touchdown speeds are over the flights that touched down; every aggregate counts its outcomes
TEST(EvaluateCliTest, TouchdownMetricsLeaveOutFlightsThatDidNotTouchDown) {
  TempDir dir;
  const auto run = RunCommand(Titanrl(
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --cases 2 --set environment.max_steps=5 --contenders policy,open_loop --plot-format none "
      "--out " +
      dir.path() + "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  EXPECT_NE(run.text.find("dispersed policy: success 0.0 % of 2, no touchdown"), std::string::npos)
      << run.text;
  const nlohmann::json agg =
      nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"))["aggregates"];
  const nlohmann::json& policy = agg["dispersed"]["policy"];
  EXPECT_EQ(policy["outcomes"], nlohmann::json({{"step_limit", 2}}));
  EXPECT_EQ(policy["metrics"]["touchdown_vertical_ms"]["flights"], 0);
  EXPECT_TRUE(policy["metrics"]["touchdown_vertical_ms"]["mean"].is_null());
  EXPECT_EQ(policy["metrics"]["flight_time_s"]["flights"], 2);
  const nlohmann::json& baseline = agg["dispersed"]["baseline"];
  long counted = 0;
  for (const auto& item : baseline["outcomes"].items()) counted += item.value().get<long>();
  EXPECT_EQ(counted, 2);
  EXPECT_EQ(baseline["metrics"]["touchdown_vertical_ms"]["flights"], baseline["touchdowns"]);
}

// Wilson score intervals against hand-computed values: 83 of 100 is 74.5-89.1 %, 0 of 100 is
// 0-3.7 %, 29 of 29 is 88.3-100 %
TEST(EvaluateCliTest, SuccessRatesCarryWilsonIntervals) {
  const auto [low, high] = WilsonInterval(83, 100);
  EXPECT_NEAR(low, 0.744519, 1e-5);
  EXPECT_NEAR(high, 0.891065, 1e-5);
  const auto [zero_low, zero_high] = WilsonInterval(0, 100);
  EXPECT_NEAR(zero_low, 0.0, 1e-12);
  EXPECT_NEAR(zero_high, 0.036994, 1e-5);
  const auto [all_low, all_high] = WilsonInterval(29, 29);
  EXPECT_NEAR(all_low, 0.88303, 1e-5);
  EXPECT_EQ(all_high, 1.0);
}

}  // namespace titanrl

namespace titanrl {
namespace {

// The per-dispersion table and the worst flights of summary.json against flights.csv: counts
// per atmosphere table and per third of each parameter, recomputed here from the rows.
TEST(EvaluateCliTest, DispersionBreakdownCountsMatchFlightsCsv) {
  TempDir dir;
  const auto run = RunCommand(Titanrl(
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --scenarios dispersed --cases 30 --contenders policy,open_loop --plot-format none --out " +
      dir.path() + "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  EXPECT_TRUE(summary["versions"]["git_commit"].is_string());
  struct Row {
    std::string contender, table;
    double density_scale, mass_kg, cd0;
    bool success;
    std::string outcome;
  };
  std::vector<Row> rows;
  std::istringstream csv(ReadFile(dir.path() + "/e/flights.csv"));
  std::string line;
  std::getline(
      csv, line);  // header: contender,scenario,case,atmosphere_table,density_scale,mass_kg,cd0,...
  while (std::getline(csv, line)) {
    std::vector<std::string> cells;
    std::istringstream in(line);
    for (std::string cell; std::getline(in, cell, ',');) cells.push_back(cell);
    rows.push_back({cells[0], cells[3], std::stod(cells[4]), std::stod(cells[5]),
                    std::stod(cells[6]), cells[10] == "1", cells[9]});
  }
  ASSERT_EQ(rows.size(), 60u);
  for (const char* contender : {"policy", "baseline"}) {
    const nlohmann::json& c = summary["by_dispersion"][contender];
    long total = 0;
    for (const nlohmann::json& g : c["atmosphere_table"]) {
      long flights = 0, soft = 0;
      for (const Row& r : rows) {
        if (r.contender == contender && r.table == g["group"].get<std::string>()) {
          ++flights;
          soft += r.success;
        }
      }
      EXPECT_EQ(g["flights"].get<long>(), flights) << g.dump();
      EXPECT_EQ(g["successes"].get<long>(), soft) << g.dump();
      total += flights;
    }
    EXPECT_EQ(total, 30);
    for (const std::pair<const char*, double Row::*>& p :
         {std::pair<const char*, double Row::*>{"density_scale", &Row::density_scale},
          {"mass_kg", &Row::mass_kg},
          {"cd0", &Row::cd0}}) {
      ASSERT_EQ(c[p.first].size(), 3u);
      long covered = 0;
      for (const nlohmann::json& g : c[p.first]) {
        long flights = 0, soft = 0;
        for (const Row& r : rows) {
          // the CSV holds 10 significant digits: a range test with that slack
          const double v = r.*(p.second), slack = 1e-9 * std::fabs(v);
          if (r.contender == contender && v >= g["low"].get<double>() - slack &&
              v <= g["high"].get<double>() + slack) {
            ++flights;
            soft += r.success;
          }
        }
        EXPECT_EQ(g["flights"].get<long>(), flights) << p.first << " " << g.dump();
        EXPECT_EQ(g["successes"].get<long>(), soft) << p.first << " " << g.dump();
        EXPECT_EQ(g["flights"].get<long>(), 10)
            << p.first << " " << g.dump();  // 30 distinct values in thirds
        covered += flights;
      }
      EXPECT_EQ(covered, 30) << p.first;
    }
    // the worst flights are failed ones, at most three, worst first
    long failed = 0;
    for (const Row& r : rows) failed += r.contender == contender && !r.success;
    const nlohmann::json& worst =
        summary["worst_flights"].value(contender, nlohmann::json::array());
    EXPECT_EQ(static_cast<long>(worst.size()), std::min(3L, failed)) << contender;
    for (std::size_t k = 1; k < worst.size(); ++k) {
      if (worst[k - 1]["outcome"] == "touchdown" && worst[k]["outcome"] == "touchdown") {
        EXPECT_GE(std::hypot(worst[k - 1]["touchdown_vertical_ms"].get<double>(),
                             worst[k - 1]["touchdown_horizontal_ms"].get<double>()),
                  std::hypot(worst[k]["touchdown_vertical_ms"].get<double>(),
                             worst[k]["touchdown_horizontal_ms"].get<double>()));
      }
    }
  }
  const std::string html = ReadFile(dir.path() + "/e/report.html");
  EXPECT_NE(html.find("Success by dispersion"), std::string::npos);
  EXPECT_NE(html.find("Worst failed flights"), std::string::npos);
}

// The worst failed flights are flown again with their trajectories kept, for their figure; the
// figure is drawn only from flights that repeated exactly (same outcome, time and heat load).
TEST(EvaluateCliTest, WorstFailedFlightsAreFlownAgainForTheirFigure) {
  TempDir dir;
  const auto run = RunCommand(Titanrl(
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --scenarios nominal,dispersed --cases 6 --contenders policy,open_loop --out " + dir.path() +
      "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  ASSERT_FALSE(summary["worst_flights"]["baseline"].empty());  // the plan misses every case
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/e/plots/worst_flights.png"));
  EXPECT_NE(ReadFile(dir.path() + "/e/report.md").find("plots/worst_flights.png"),
            std::string::npos);
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// Without a policy: the re-planning guidance, the open-loop plan and the oracle on the nominal
// case and one dispersed case. On the nominal case re-planning to the success limits themselves
// (no touchdown margin) changes nothing and the oracle is the shipped optimum; every new
// summary.json field is there and the HTML stays self-contained. Re-plans and oracle solves have
// no wall budget (their iteration limits alone), so the outcome does not depend on how fast or
// loaded the machine is.
TEST(EvaluateCliTest, GuidanceContendersAndTheOracleWithoutAPolicy) {
  TempDir dir;
  const std::string solution = testing::SourcePath("models/optimal_landing/solution.json");
  const auto run = RunCommand(
      Titanrl("--log-level warn evaluate --baseline " + solution +
              " --contenders replanning,open_loop --oracle --cases 1 --set guidance.max_replan_s=0"
              " --set guidance.touchdown_margin_ms=0 --set evaluation.oracle_max_solve_s=0 --out " +
              dir.path() + "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  EXPECT_EQ(summary["contenders"]["run"], nlohmann::json({"replanning", "baseline", "oracle"}));
  EXPECT_EQ(summary["contenders"]["not_run"], nlohmann::json({"policy"}));
  const nlohmann::json& nominal = summary["nominal"];
  const double heat = nominal["baseline"]["heat_load"].get<double>();
  EXPECT_NEAR(nominal["replanning"]["heat_load"].get<double>(), heat, 1e-3 * heat);
  // the heat-optimal flare is flat in the touchdown speed: within the budget a re-plan's flare
  // lands as softly but not at the same speed (measured 0.40 against 1.43 m/s down)
  EXPECT_LE(nominal["replanning"]["touchdown_vertical_ms"].get<double>(), 1.5);
  EXPECT_TRUE(nominal["replanning"]["success"].get<bool>());
  EXPECT_NEAR(nominal["replanning"]["flight_time_s"].get<double>(),
              nominal["baseline"]["flight_time_s"].get<double>(), 10.0);
  // the oracle on the nominal case is the shipped optimum
  const nlohmann::json shipped = nlohmann::json::parse(ReadFile(solution));
  EXPECT_NEAR(nominal["oracle"]["heat_load"].get<double>(), shipped["cost"].get<double>(),
              1e-4 * shipped["cost"].get<double>());
  EXPECT_TRUE(nominal["oracle"]["success"].get<bool>());
  const nlohmann::json& compute = summary["compute"]["replanning"];
  for (const char* key : {"replans_per_flight", "replan_wall_s", "slowest_replan_per_flight_s"}) {
    for (const char* stat : {"count", "mean", "p50", "p95", "max"})
      EXPECT_TRUE(compute[key].contains(stat)) << key << stat;
  }
  EXPECT_GE(compute["replans_per_flight"]["max"].get<double>(), 20.0);
  EXPECT_TRUE(compute.contains("failed_replans"));
  EXPECT_TRUE(compute.contains("unconverged_replans"));
  EXPECT_FALSE(summary["compute"].contains("policy"));
  for (const char* scenario : {"nominal", "dispersed"}) {
    const nlohmann::json& o = summary["oracle"][scenario];
    EXPECT_EQ(o["cases"], 1) << scenario;
    for (const char* key : {"landable_cases", "landable_rate", "heat_load"})
      EXPECT_TRUE(o.contains(key)) << key;
    for (const char* contender : {"replanning", "baseline"}) {
      const nlohmann::json& g = o["contenders"][contender];
      for (const char* key :
           {"success_rate", "success_rate_over_landable", "successes_on_landable", "heat_regret"}) {
        EXPECT_TRUE(g.contains(key)) << scenario << " " << contender << " " << key;
      }
    }
  }
  EXPECT_EQ(summary["oracle"]["nominal"]["landable_cases"], 1);
  EXPECT_NEAR(
      summary["oracle"]["nominal"]["contenders"]["replanning"]["heat_regret"]["mean"].get<double>(),
      0.0, 1e-3);
  for (const char* key : {"replanning_wall_s", "oracle_wall_s", "baseline_wall_s", "wall_s"}) {
    EXPECT_TRUE(summary["performance"].contains(key)) << key;
  }
  // flights.csv: one row per contender and case, the re-plans of the guidance's rows
  std::istringstream csv(ReadFile(dir.path() + "/e/flights.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_NE(header.find(",replans,failed_replans,unconverged_replans,replan_wall_max_s,density_"
                        "estimate,cd0_estimate,mass_estimate,solver_status"),
            std::string::npos);
  long rows = 0, guided = 0;
  for (std::string line; std::getline(csv, line); ++rows)
    guided += line.rfind("replanning,", 0) == 0 ? 1 : 0;
  EXPECT_EQ(rows, 6);
  EXPECT_EQ(guided, 2);
  // replans.csv: a row per re-plan of the guidance's flights, as many as summary.json counts
  std::istringstream replans(ReadFile(dir.path() + "/e/replans.csv"));
  std::getline(replans, header);
  EXPECT_EQ(header.rfind("scenario,case,atmosphere_table,t_s,altitude_m,density_scale,cd0_scale,"
                         "mass_scale,status,",
                         0),
            0u)
      << header;
  long replan_rows = 0, adopted = 0;
  for (std::string line; std::getline(replans, line); ++replan_rows) {
    std::vector<std::string> fields;
    std::istringstream row(line);
    for (std::string field; std::getline(row, field, ',');) fields.push_back(field);
    ASSERT_EQ(fields.size(), 17u) << line;
    adopted += fields[11] == "1" ? 1 : 0;  // the adopted column
  }
  EXPECT_EQ(static_cast<double>(replan_rows),
            compute["replans_per_flight"]["mean"].get<double>() * 2.0);
  EXPECT_EQ(replan_rows - adopted, compute["failed_replans"].get<long>());
  const std::string html = ReadFile(dir.path() + "/e/report.html");
  for (const char* text : {"Against the oracle", "optimal guidance (re-planning)",
                           "re-plan wall time", "Not run here"}) {
    EXPECT_NE(html.find(text), std::string::npos) << text;
  }
  EXPECT_EQ(html.find("http"), std::string::npos);
  for (std::size_t at = html.find("src=\""); at != std::string::npos;
       at = html.find("src=\"", at + 1)) {
    EXPECT_EQ(html.compare(at + 5, 5, "data:"), 0) << html.substr(at, 60);
  }
}

TEST(EvaluateCliTest, ContenderSelectionIsChecked) {
  TempDir dir;
  const std::string common = "evaluate --baseline " +
                             testing::SourcePath("models/optimal_landing/solution.json") +
                             " --scenarios nominal --out " + dir.path() + "/e ";
  const auto bogus = RunCommand(Titanrl(common + "--contenders policy,fuzzy"));
  EXPECT_EQ(bogus.exit_code, 2) << bogus.text;
  EXPECT_NE(
      bogus.text.find("--contenders = policy,fuzzy: must list policy, replanning and/or open_loop"),
      std::string::npos)
      << bogus.text;
  const auto no_policy = RunCommand(Titanrl(common + "--contenders policy"));
  EXPECT_EQ(no_policy.exit_code, 2) << no_policy.text;
  EXPECT_NE(no_policy.text.find("--policy"), std::string::npos) << no_policy.text;
  const auto both = RunCommand(Titanrl(common + "--oracle --no-oracle"));
  EXPECT_EQ(both.exit_code, 2) << both.text;
  const auto config =
      RunCommand(Titanrl(common + "--set 'evaluation.contenders=[\"open_loop\",\"open_loop\"]'"));
  EXPECT_EQ(config.exit_code, 2) << config.text;
  EXPECT_NE(config.text.find("evaluation.contenders[1] = \"open_loop\": must not repeat"),
            std::string::npos)
      << config.text;
  ExpectRejected("--baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
                     " --scenarios nominal --set guidance.estimate_drag=false",
                 dir.path() + "/e",
                 "guidance.estimate_mass = true: needs guidance.estimate_drag = true");
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/e"));
  // the open-loop plan alone, without a policy: quick
  const auto quick = RunCommand(
      Titanrl("--log-level warn " + common + "--contenders open_loop --plot-format none"));
  ASSERT_EQ(quick.exit_code, 0) << quick.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  EXPECT_EQ(summary["contenders"]["not_run"], nlohmann::json({"policy", "replanning", "oracle"}));
}

// flights.csv's rows of one contender by case number (its third column).
std::map<std::string, std::string> RowsByCase(const std::string& path,
                                              const std::string& contender) {
  std::map<std::string, std::string> by_case;
  std::istringstream csv(ReadFile(path));
  std::string line;
  std::getline(csv, line);
  while (std::getline(csv, line)) {
    if (line.rfind(contender + ",", 0) != 0) continue;
    const std::size_t a = line.find(',', line.find(',') + 1), b = line.find(',', a + 1);
    by_case[line.substr(a + 1, b - a - 1)] = line;
  }
  return by_case;
}

// --only-cases flies the named cases of those drawn, as the whole campaign flies them.
TEST(EvaluateCliTest, OnlyCasesFlyTheCampaignsOwnCasesAlone) {
  TempDir dir;
  const std::string args = "--baseline " +
                           testing::SourcePath("models/optimal_landing/solution.json") +
                           " --contenders open_loop --scenarios dispersed --cases 10 "
                           "--plot-format none",
                    common = "--log-level warn evaluate " + args + " --out ";
  const auto all = RunCommand(Titanrl(common + dir.path() + "/all"));
  ASSERT_EQ(all.exit_code, 0) << all.text;
  const auto some = RunCommand(Titanrl(common + dir.path() + "/some --only-cases 7,3"));
  ASSERT_EQ(some.exit_code, 0) << some.text;
  const auto whole = RowsByCase(dir.path() + "/all/flights.csv", "baseline");
  const auto alone = RowsByCase(dir.path() + "/some/flights.csv", "baseline");
  ASSERT_EQ(whole.size(), 10u);
  ASSERT_EQ(alone.size(), 2u);
  EXPECT_EQ(alone.at("3"), whole.at("3"));
  EXPECT_EQ(alone.at("7"), whole.at("7"));
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/some/summary.json"));
  EXPECT_EQ(summary["inputs"]["only_cases"], nlohmann::json({7, 3}));
  EXPECT_EQ(summary["inputs"]["dispersed_cases"], 10);
  EXPECT_NE(ReadFile(dir.path() + "/some/report.md").find("flown: case 7, 3"), std::string::npos);
  const std::string rule = "must list case numbers 1 to 10 (--cases), comma-separated, each once";
  for (const char* bad : {"0", "11", "3,3", "3,"}) {
    ExpectRejected(args + " --only-cases '" + bad + "'", dir.path() + "/bad",
                   "--only-cases = " + std::string(bad) + ": " + rule);
  }
  // a cell that is not an integer is named alone
  for (const char* bad : {"x", "2.5"}) {
    ExpectRejected(args + " --only-cases '3," + bad + "'", dir.path() + "/bad",
                   "--only-cases = \"" + std::string(bad) + "\": must be an integer");
  }
  ExpectRejected(args + " --only-cases '3,,4'", dir.path() + "/bad",
                 "--only-cases = \"\": value is missing");
  ExpectRejected("--baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
                     " --contenders open_loop --scenarios nominal --only-cases 1",
                 dir.path() + "/bad", "--only-cases = 1: needs a Monte-Carlo scenario");
}

// A policy flight is the same flight whatever is flown beside it: case 5 and case 11 of a
// 12-case run, flown alone on one thread, give the whole run's rows bit for bit (their
// batched forwards keep their own rows while the other cases are absent or have landed).
TEST(EvaluateCliTest, PolicyFlightsDoNotDependOnTheCasesBesideThem) {
  TempDir dir;
  const std::string common =
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --contenders policy --scenarios dispersed --cases 12 --plot-format none --out ";
  const auto all = RunCommand(Titanrl(common + dir.path() + "/all --threads 2"));
  ASSERT_EQ(all.exit_code, 0) << all.text;
  const auto some =
      RunCommand(Titanrl(common + dir.path() + "/some --threads 1 --only-cases 11,5"));
  ASSERT_EQ(some.exit_code, 0) << some.text;
  const auto whole = RowsByCase(dir.path() + "/all/flights.csv", "policy");
  const auto alone = RowsByCase(dir.path() + "/some/flights.csv", "policy");
  ASSERT_EQ(whole.size(), 12u);
  ASSERT_EQ(alone.size(), 2u);
  EXPECT_EQ(alone.at("5"), whole.at("5"));
  EXPECT_EQ(alone.at("11"), whole.at("11"));
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// flights.csv as rows of named cells.
std::vector<std::map<std::string, std::string>> CsvRows(const std::string& path) {
  std::istringstream csv(ReadFile(path));
  std::string line;
  std::getline(csv, line);
  std::vector<std::string> names;
  {
    std::istringstream header(line);
    for (std::string cell; std::getline(header, cell, ',');) names.push_back(cell);
  }
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(csv, line)) {
    std::map<std::string, std::string> row;
    std::istringstream cells(line);
    std::size_t k = 0;
    for (std::string cell; std::getline(cells, cell, ',') && k < names.size(); ++k)
      row[names[k]] = cell;
    rows.push_back(row);
  }
  return rows;
}

// Every stress family flies its own cases, the same for each contender, with its models'
// draws in flights.csv; a case re-flown alone is the same flight.
TEST(EvaluateCliTest, StressFamiliesFlyTheirOwnCasesForEveryContender) {
  TempDir dir;
  const std::string common =
      "--log-level warn evaluate --policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
      " --baseline " + testing::SourcePath("models/optimal_landing/solution.json") +
      " --contenders policy,open_loop --scenarios wide,profile,winds,sensing,actuation,all "
      "--cases 3 --plot-format none --out ";
  const auto run = RunCommand(Titanrl(common + dir.path() + "/all"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/all/summary.json"));
  const std::vector<std::string> families = {"wide",    "profile",   "winds",
                                             "sensing", "actuation", "all"};
  for (const std::string& family : families) {
    ASSERT_TRUE(summary["aggregates"].contains(family)) << family;
    for (const char* contender : {"policy", "baseline"})
      EXPECT_EQ(summary["aggregates"][family][contender]["flights"], 3) << family << contender;
  }
  EXPECT_FALSE(summary["aggregates"].contains("dispersed"));
  const auto rows = CsvRows(dir.path() + "/all/flights.csv");
  ASSERT_EQ(rows.size(), 36u);
  std::map<std::string, std::map<std::string, std::string>> first;  // scenario/case -> row
  for (const auto& row : rows) {
    const std::string key = row.at("scenario") + "/" + row.at("case");
    const std::string& family = row.at("scenario");
    const double wind = std::stod(row.at("wind_scale"));
    const double sigma = std::stod(row.at("density_profile_sigma"));
    const double latency = std::stod(row.at("sensor_latency_s"));
    const double tau = std::stod(row.at("alpha_time_constant_s"));
    const double thrust_scale = std::stod(row.at("thrust_scale"));
    const double vertical = std::stod(row.at("initial_vertical_speed_ms"));
    const bool all = family == "all";
    EXPECT_EQ(wind != 0.0, all || family == "winds") << key;
    EXPECT_LE(std::fabs(wind), 1.0) << key;
    EXPECT_EQ(sigma, all || family == "profile" ? 0.1 : 0.0) << key;
    EXPECT_EQ(latency, all || family == "sensing" ? 0.2 : 0.0) << key;
    EXPECT_EQ(tau, all || family == "actuation" ? 1.0 : 0.0) << key;
    EXPECT_EQ(thrust_scale != 1.0, all || family == "actuation") << key;
    EXPECT_LE(std::fabs(thrust_scale - 1.0), 0.05) << key;
    EXPECT_EQ(vertical != 0.0, all || family == "wide") << key;
    EXPECT_LE(std::fabs(vertical), 5.0) << key;
    if (family == "wide") {
      const double scale = std::stod(row.at("density_scale"));
      EXPECT_TRUE(scale >= 0.7 && scale <= 1.3) << key;
    }
    // both contenders fly the same case
    auto [it, fresh] = first.emplace(key, row);
    if (!fresh) {
      for (const char* column :
           {"atmosphere_table", "density_scale", "mass_kg", "cd0", "wind_scale",
            "density_profile_seed", "thrust_scale", "sensing_seed", "initial_vertical_speed_ms"})
        EXPECT_EQ(it->second.at(column), row.at(column)) << key << " " << column;
    }
  }
  // the same cases from the same seed: case 2 of every family flown alone
  const auto again = RunCommand(Titanrl(common + dir.path() + "/again --only-cases 2 --threads 1"));
  ASSERT_EQ(again.exit_code, 0) << again.text;
  std::map<std::string, std::string> whole, alone;
  for (const auto& [rows_of, target] : {std::pair{dir.path() + "/all/flights.csv", &whole},
                                        {dir.path() + "/again/flights.csv", &alone}}) {
    std::istringstream csv(ReadFile(rows_of));
    std::string line;
    std::getline(csv, line);
    while (std::getline(csv, line)) {
      const auto row_end = line.find(',', line.find(',', line.find(',') + 1) + 1);
      const std::string key = line.substr(0, row_end);  // contender,scenario,case
      if (key.size() > 2 && key.substr(key.size() - 2) == ",2") (*target)[key] = line;
    }
  }
  ASSERT_EQ(alone.size(), 12u);
  for (const auto& [key, line] : alone) EXPECT_EQ(line, whole.at(key)) << key;
}

TEST(EvaluateCliTest, BadStressLevelsAndFamiliesAreOneLineErrors) {
  TempDir dir;
  const std::string args = "--baseline " +
                           testing::SourcePath("models/optimal_landing/solution.json") +
                           " --contenders open_loop --cases 2 --plot-format none";
  const std::string out = dir.path() + "/bad";
  ExpectRejected(args + " --scenarios nominal,stormy", out,
                 "--scenarios = nominal,stormy: must list nominal, dispersed, wide, profile, "
                 "winds, sensing, actuation and/or all");
  ExpectRejected(args + " --scenarios wide --set evaluation.wide.density_profile_sigma=-1", out,
                 "evaluation.wide.density_profile_sigma = -1: must be in [0, 1]");
  ExpectRejected(args + " --scenarios sensing --set evaluation.sensing.sensor_latency_s=nan", out,
                 "evaluation.sensing.sensor_latency_s = nan");
  ExpectRejected(args + " --scenarios actuation --set evaluation.actuation.alpha_time_constant_s=0",
                 out, "evaluation.actuation.alpha_time_constant_s = 0: must be > 0 where");
  ExpectRejected(args + " --scenarios winds --set evaluation.winds.wind_scale_max=\"strong\"", out,
                 "evaluation.winds.wind_scale_max");
  ExpectRejected(args + " --scenarios all --set evaluation.all.thrust_error=0.75", out,
                 "evaluation.all.thrust_error = 0.75: must be in [0, 0.5)");
  ExpectRejected(args + " --scenarios all --set evaluation.all.gusts=1", out,
                 "evaluation.all.gusts");
}

// --stress-levels flies the families again at each level: the curve's points in summary.json,
// its table in the report and its figure.
TEST(EvaluateCliTest, StressLevelsGiveARobustnessCurve) {
  TempDir dir;
  const std::string args = "--policy " + testing::SourcePath("models/ddpg_landing/policy.pt") +
                           " --baseline " +
                           testing::SourcePath("models/optimal_landing/solution.json") +
                           " --contenders policy,open_loop --cases 4";
  const auto run = RunCommand(Titanrl("--log-level warn evaluate " + args +
                                      " --scenarios nominal,actuation,sensing --stress-levels "
                                      "0,1,2 --out " +
                                      dir.path() + "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  for (const char* family : {"actuation", "sensing"}) {
    const nlohmann::json& curve = summary["robustness"][family];
    EXPECT_EQ(curve["levels"], nlohmann::json({0.0, 1.0, 2.0})) << family;
    for (const char* contender : {"policy", "baseline"}) {
      const nlohmann::json& points = curve["contenders"][contender];
      ASSERT_EQ(points.size(), 3u) << family << contender;
      for (const auto& p : points) {
        EXPECT_EQ(p["flights"], 4);
        EXPECT_LE(p["wilson_low"].get<double>(), p["success_rate"].get<double>());
        EXPECT_GE(p["wilson_high"].get<double>(), p["success_rate"].get<double>());
      }
      // level 1 is the run's own family table
      EXPECT_DOUBLE_EQ(points[1]["success_rate"].get<double>(),
                       summary["aggregates"][family][contender]["success_rate"].get<double>())
          << family << contender;
    }
  }
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/e/plots/robustness.png"));
  EXPECT_NE(ReadFile(dir.path() + "/e/report.md").find("## Robustness"), std::string::npos);
  const std::string out = dir.path() + "/bad";
  const std::string rule = "must list increasing factors in [0, 10]";
  for (const char* bad : {"1,0", "-1", "0,11", "0,,1", "1,"}) {
    ExpectRejected(args + " --scenarios sensing --stress-levels '" + bad + "'", out,
                   "--stress-levels");
  }
  ExpectRejected(args + " --scenarios dispersed --stress-levels 0,1", out,
                 "--stress-levels = 0,1: needs a stress family in --scenarios");
}

// A CI-sized campaign of the guidance and the oracle in every family: one case each.
TEST(EvaluateCliTest, GuidanceAndOracleFlyEveryStressFamily) {
  TempDir dir;
  const auto run = RunCommand(Titanrl(
      "--log-level error evaluate --baseline " +
      testing::SourcePath("models/optimal_landing/solution.json") +
      " --contenders replanning --oracle --scenarios wide,profile,winds,sensing,actuation,all "
      "--cases 1 --plot-format none --out " +
      dir.path() + "/e"));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/e/summary.json"));
  for (const char* family : {"wide", "profile", "winds", "sensing", "actuation", "all"}) {
    EXPECT_EQ(summary["aggregates"][family]["replanning"]["flights"], 1) << family;
    EXPECT_EQ(summary["oracle"][family]["cases"], 1) << family;
    EXPECT_TRUE(summary["oracle"][family]["contenders"].contains("replanning")) << family;
  }
  // each family's table, and the levels it was flown at
  const std::string report = ReadFile(dir.path() + "/e/report.md");
  EXPECT_NE(report.find("**sensing (1 case)**"), std::string::npos);
  EXPECT_EQ(summary["inputs"]["stress_families"]["sensing"]["sensor_latency_s"], 0.2);
  EXPECT_EQ(summary["inputs"]["stress_families"]["all"]["density_scale_min"], 0.7);
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// A site: every flight's miss in flights.csv, per contender its statistics and the share on
// target in summary.json, the report's section and figure; the guidance re-plans to the site.
// Without one nothing is said about misses.
TEST(EvaluateCliTest, ASiteJudgesEveryFlightByItsMiss) {
  TempDir dir;
  const std::string common = "--log-level warn evaluate --policy " +
                             testing::SourcePath("models/ddpg_landing/policy.pt") + " --baseline " +
                             testing::SourcePath("models/optimal_landing/solution.json") +
                             " --cases 2 --out ";
  // without a site: the ground flown, no misses
  const auto plain = RunCommand(Titanrl(common + dir.path() + "/plain --plot-format none"));
  ASSERT_EQ(plain.exit_code, 0) << plain.text;
  const nlohmann::json s2 = nlohmann::json::parse(ReadFile(dir.path() + "/plain/summary.json"));
  EXPECT_TRUE(s2["inputs"]["target"].is_null());
  EXPECT_FALSE(s2["aggregates"]["dispersed"]["policy"].contains("miss_m"));
  double site_km = NAN;  // the site: where the plan's nominal replay touches down
  for (const auto& row : CsvRows(dir.path() + "/plain/flights.csv")) {
    EXPECT_EQ(row.at("miss_m"), "nan");
    EXPECT_EQ(row.at("on_target"), "0");
    if (row.at("contender") == "baseline" && row.at("scenario") == "nominal")
      site_km = std::stod(row.at("downrange_km"));
  }
  ASSERT_TRUE(std::isfinite(site_km));
  EXPECT_EQ(ReadFile(dir.path() + "/plain/report.md").find("Precision landing"), std::string::npos);

  const auto run =
      RunCommand(Titanrl(common + dir.path() + "/site --contenders " +
                         "policy,open_loop,replanning --target-km " + std::to_string(site_km)));
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(dir.path() + "/site/summary.json"));
  EXPECT_NEAR(summary["inputs"]["target"]["downrange_km"].get<double>(), site_km, 1e-5);
  const double tolerance_m = summary["inputs"]["target"]["tolerance_m"].get<double>();
  const auto rows = CsvRows(dir.path() + "/site/flights.csv");
  ASSERT_EQ(rows.size(), 9u);
  std::map<std::string, long> on_target;
  for (const auto& row : rows) {
    const double downrange_km = std::stod(row.at("downrange_km"));
    EXPECT_GT(downrange_km, 100.0);
    if (row.at("outcome") != "touchdown") continue;
    const double miss_m = std::stod(row.at("miss_m"));
    EXPECT_NEAR(miss_m, 1000.0 * (downrange_km - site_km), 1e-2);
    const bool on = row.at("success") == "1" && std::fabs(miss_m) <= tolerance_m;
    EXPECT_EQ(row.at("on_target"), on ? "1" : "0");
    if (row.at("scenario") == "dispersed") on_target[row.at("contender")] += on;
    // the guidance's nominal flight re-plans to the site and lands on it
    if (row.at("contender") == "replanning" && row.at("scenario") == "nominal") {
      EXPECT_EQ(row.at("success"), "1");
      EXPECT_LE(std::fabs(miss_m), 250.0) << miss_m;
    }
  }
  for (const char* contender : {"policy", "baseline", "replanning"}) {
    const nlohmann::json& g = summary["aggregates"]["dispersed"][contender];
    EXPECT_EQ(g["on_target"].get<long>(), on_target[contender]) << contender;
    if (g["touchdowns"].get<long>() > 0) {
      for (const char* k : {"mean", "p95", "p99", "max"}) EXPECT_TRUE(g["miss_m"][k].is_number());
      EXPECT_LE(g["miss_m"]["p95"].get<double>(), g["miss_m"]["max"].get<double>());
      EXPECT_TRUE(g["miss_m"]["share_within"]["1km"].is_number());
    }
  }
  const std::string md = ReadFile(dir.path() + "/site/report.md");
  EXPECT_NE(md.find("## Precision landing"), std::string::npos);
  EXPECT_NE(md.find("plots/miss.png"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/site/plots/miss.png"));
}

}  // namespace
}  // namespace titanrl
