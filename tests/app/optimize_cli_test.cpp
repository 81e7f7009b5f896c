// The optimize command end to end: the default problem converges and matches its golden
// file, its solution replays through `simulate --controls-from`, the book formulation ends
// infeasible and says so, and bad problem configs are rejected.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <vector>

#include "../test_util.h"

namespace titanrl {
namespace {

using Output = testing::CommandOutput;

// from the source tree: the configs are named relative to it
Output RunTitanrl(const std::string& args) { return testing::RunTitanrl(args, TITANRL_SOURCE_DIR); }

// /proc/cpuinfo's vendor_id (GenuineIntel, AuthenticAMD), "unknown" without one.
std::string CpuVendor() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("vendor_id", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown";
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

std::vector<std::string> ReadLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(OptimizeCliTest, DefaultProblemConvergesMatchesGoldenAndReplays) {
  testing::TempDir dir;
  const Output out = RunTitanrl("optimize --out " + dir.path() + " --plot-format none");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json s = ReadJson(dir.path() + "/solution.json");
  EXPECT_EQ(s["status"], "success");
  EXPECT_LE(s["max_violation"].get<double>(), 1e-6);
  EXPECT_LT(s["cost"].get<double>(), s["initial_cost"].get<double>());
  EXPECT_TRUE(s["touchdown"]["reached"].get<bool>());
  EXPECT_LE(s["touchdown"]["vertical_speed_ms"].get<double>(), 1.5 + 1e-6);
  EXPECT_LE(s["touchdown"]["horizontal_speed_ms"].get<double>(), 3.0 + 1e-6);
  // the iteration log is in solver.log, one line per iteration of solution.json's log, and
  // not on the console (only with --log-level debug)
  const std::string log = testing::ReadFile(dir.path() + "/solver.log");
  EXPECT_NE(log.find("optimize: success"), std::string::npos) << log;
  const long log_lines = std::count(log.begin(), log.end(), '\n');
  EXPECT_GE(log_lines, static_cast<long>(s["iteration_log"].size()) + 2) << log;
  EXPECT_EQ(out.text.find("violation         step"), std::string::npos) << out.text;
  // the replay by the ordinary simulator lands where the optimizer said
  const Output replay =
      RunTitanrl("simulate --controls-from " + dir.path() + "/solution.json --out " + dir.path() +
                 "/replay --plot-format none");
  ASSERT_EQ(replay.exit_code, 0) << replay.text;
  const nlohmann::json r = ReadJson(dir.path() + "/replay/summary.json");
  EXPECT_EQ(r["status"], "touchdown");
  EXPECT_NEAR(r["touchdown_time_s"].get<double>(), s["touchdown"]["time_s"].get<double>(), 1e-2);
  EXPECT_NEAR(r["vertical_speed_ms"].get<double>(),
              s["touchdown"]["vertical_speed_ms"].get<double>(), 1e-3);
  EXPECT_NEAR(r["horizontal_speed_ms"].get<double>(),
              s["touchdown"]["horizontal_speed_ms"].get<double>(), 1e-3);
  // a warm start from the solution resumes at its point with IPOPT's multipliers, and goes on
  // from there: IPOPT's tolerance stops the cold solve where the heat load still falls by a
  // few 1e-6 (measured: 26 iterations to 6e-6 less, against 76 from the constant guess)
  ASSERT_TRUE(s["solver_point"]["multipliers"].is_object());
  const Output warm = RunTitanrl("optimize --warm-start " + dir.path() + "/solution.json --out " +
                                 dir.path() + "/warm --plot-format none");
  ASSERT_EQ(warm.exit_code, 0) << warm.text;
  EXPECT_NE(warm.text.find("warm start: the earlier run's point and IPOPT multipliers"),
            std::string::npos)
      << warm.text;
  const nlohmann::json w = ReadJson(dir.path() + "/warm/solution.json");
  EXPECT_EQ(w["status"], "success");
  EXPECT_LT(2 * w["iterations"].get<int>(), s["iterations"].get<int>());
  EXPECT_LE(w["cost"].get<double>(), s["cost"].get<double>() * (1.0 + 1e-9));  // never worse
  EXPECT_NEAR(w["cost"].get<double>() / s["cost"].get<double>(), 1.0, 1e-5);
  // last, so that the checks above run on every machine: the golden file
  // (tools/regenerate_golden): same machine class, same build, same answer; one entry per CPU
  // vendor (BLAS rounding steers IPOPT to optima equal in cost, not in time)
  const nlohmann::json machines =
      ReadJson(testing::SourcePath("tests/golden/optimal_landing.json"))["machines"];
  const std::string vendor = CpuVendor();
  if (!machines.contains(vendor))
    GTEST_SKIP() << "no golden entry for CPU vendor " << vendor << " (tools/regenerate_golden)";
  const nlohmann::json& golden = machines[vendor];
  EXPECT_NEAR(s["cost"].get<double>() / golden["cost"].get<double>(), 1.0, 1e-4);
  EXPECT_NEAR(s["touchdown"]["time_s"].get<double>(), golden["touchdown_time_s"].get<double>(),
              1.0);
  EXPECT_NEAR(s["touchdown"]["vertical_speed_ms"].get<double>(),
              golden["vertical_speed_ms"].get<double>(), 1e-3);
  EXPECT_NEAR(s["touchdown"]["horizontal_speed_ms"].get<double>(),
              golden["horizontal_speed_ms"].get<double>(), 1e-3);
}

// --solver slsqp (NLopt's SLSQP, the cross-check of IPOPT) solves the chapter's constant-mass
// problem (single shooting from 400 N) to IPOPT's heat load on it (2.4663e9; solved alongside).
// Within the propellant budget SLSQP stops short (measured: exit 1 on the default problem).
TEST(OptimizeCliTest, SlsqpReachesTheShippedOptimum) {
  testing::TempDir dir;
  const std::string problem =
      " --set vehicle.constant_mass=true --transcription single_shooting"
      " --set optimal_control.guess_thrust_n=400 --plot-format none";
  const Output out =
      RunTitanrl("optimize --solver slsqp" + problem + " --out " + dir.path() + "/slsqp");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const Output ipopt = RunTitanrl("optimize" + problem + " --out " + dir.path() + "/ipopt");
  ASSERT_EQ(ipopt.exit_code, 0) << ipopt.text;
  const nlohmann::json s = ReadJson(dir.path() + "/slsqp/solution.json");
  const nlohmann::json shipped = ReadJson(dir.path() + "/ipopt/solution.json");
  EXPECT_EQ(s["status"], "success");
  EXPECT_NE(testing::ReadFile(dir.path() + "/slsqp/solver.log").find("slsqp"), std::string::npos);
  EXPECT_LE(s["max_violation"].get<double>(), 1e-6);
  EXPECT_NEAR(s["cost"].get<double>() / shipped["cost"].get<double>(), 1.0, 1e-3);
  // with the propellant model off the problem is the chapter's, and its optimum is the one
  // measured before the model existed (2.466280e9 on AMD EPYC, 2.466282e9 on Intel Xeon)
  EXPECT_NEAR(shipped["cost"].get<double>() / 2.466280107876509e9, 1.0, 1e-6);
  EXPECT_FALSE(shipped.contains("propellant") && shipped["propellant"]["model"] != "constant_mass");
  EXPECT_LE(s["touchdown"]["vertical_speed_ms"].get<double>(), 1.5 + 1e-6);
  EXPECT_LE(s["touchdown"]["horizontal_speed_ms"].get<double>(), 3.0 + 1e-6);
}

TEST(OptimizeCliTest, BookFormulationEndsInfeasibleAndSaysSo) {
  testing::TempDir dir;
  const Output out = RunTitanrl("optimize --config configs/optimal_landing_book.toml --out " +
                                dir.path() + " --plot-format none");
  EXPECT_EQ(out.exit_code, 1) << out.text;  // files written, but not a solution
  const nlohmann::json s = ReadJson(dir.path() + "/solution.json");
  EXPECT_FALSE(s["success"].get<bool>());
  EXPECT_NE(s["status"], "success");
  // the flight ends on the ground, and never at rest there (a 15-degree glide lands at about
  // 7.6 m/s): the least violation is metres per second
  EXPECT_GT(s["max_violation"].get<double>(), 1.0);
  EXPECT_NE(out.text.find("max constraint violation"), std::string::npos);
  // the replay by the ordinary simulator ends where the optimizer's flight ended (within 0.1 s:
  // the last part of this flight skims the ground at a few m/s for minutes, so the two
  // integrations' step sequences move its contact by centimetres)
  ASSERT_TRUE(s["touchdown"]["reached"].get<bool>()) << out.text;
  const Output replay =
      RunTitanrl("simulate --controls-from " + dir.path() + "/solution.json --out " + dir.path() +
                 "/replay --plot-format none");
  ASSERT_EQ(replay.exit_code, 0) << replay.text;
  const nlohmann::json r = ReadJson(dir.path() + "/replay/summary.json");
  EXPECT_EQ(r["status"], "touchdown");
  EXPECT_NEAR(r["touchdown_time_s"].get<double>(), s["touchdown"]["time_s"].get<double>(), 0.1);
  EXPECT_NEAR(r["vertical_speed_ms"].get<double>(),
              s["touchdown"]["vertical_speed_ms"].get<double>(), 1e-2);
  EXPECT_NEAR(r["horizontal_speed_ms"].get<double>(),
              s["touchdown"]["horizontal_speed_ms"].get<double>(), 1e-2);
}

TEST(OptimizeCliTest, BadProblemConfigsAreRejected) {
  testing::TempDir dir;
  auto expect = [&](const std::string& body, const std::string& fragment) {
    const std::string path = dir.Write("bad.toml", "[optimal_control]\n" + body + "\n");
    const Output out = RunTitanrl("optimize --config " + path + " --out " + dir.path() + "/o");
    EXPECT_EQ(out.exit_code, 2) << body << "\n" << out.text;
    EXPECT_NE(out.text.find(fragment), std::string::npos) << out.text;
  };
  expect("segments = 0", "optimal_control.segments = 0");
  expect("alpha_min_deg = 20.0\nalpha_max_deg = 10.0", "optimal_control.alpha_min_deg = 20");
  expect("cost = \"fuel\"", "optimal_control.cost = \"fuel\": must be one of");
  expect("horizon_s = -100.0", "optimal_control.horizon_s = -100: must be finite and > 0");
  expect("segmnets = 10", "optimal_control.segmnets = 10: unknown key");
  expect("slsqp_ftol_rel = 0.0", "optimal_control.slsqp_ftol_rel = 0: must be > 0");
  // IPOPT options that write or read a file or load a library: nothing is created
  const std::string victim = dir.Write("victim.txt", "keep me\n");
  expect("[optimal_control.ipopt]\noutput_file = \"" + victim + "\"",
         "optimal_control.ipopt.output_file = \"" + victim + "\": names a file or a library");
  EXPECT_EQ(testing::ReadFile(victim), "keep me\n");
  expect("[optimal_control.ipopt]\nhsllib = \"/tmp/libevil.so\"",
         "optimal_control.ipopt.hsllib = \"/tmp/libevil.so\": names a file or a library");
  expect("[optimal_control.ipopt]\noption_file_name = \"/etc/passwd\"",
         "optimal_control.ipopt.option_file_name");
  const Output threads = RunTitanrl("optimize --threads 0 --out " + dir.path() + "/t");
  EXPECT_EQ(threads.exit_code, 2) << threads.text;
  EXPECT_NE(threads.text.find("--threads = 0: must be in [1, 64]"), std::string::npos)
      << threads.text;
  // a warm-start file whose saved point is malformed
  std::string segments;
  for (int k = 0; k < 20; ++k) {
    segments += std::string(k ? "," : "") + "{\"start_s\": " + std::to_string(100 * k) +
                ", \"alpha_rad\": 0.5, \"thrust_n\": 300}";
  }
  const std::string warm = dir.Write(
      "warm.json",
      "{\"segments\": [" + segments +
          "], \"config_toml\": \"\", \"initial_altitude_km\": 300, \"solver_point\": "
          "{\"decision_vector\": [0.5, \"x\"], \"cost_reference\": 1, \"peak_reference\": 1}}");
  const Output bad_warm =
      RunTitanrl("optimize --warm-start " + warm + " --out " + dir.path() + "/w");
  EXPECT_EQ(bad_warm.exit_code, 2) << bad_warm.text;
  EXPECT_NE(bad_warm.text.find("solver_point.decision_vector = \"x\": must be a finite number"),
            std::string::npos)
      << bad_warm.text;
  const Output method = RunTitanrl("optimize --method rk4 --out " + dir.path() + "/m");
  EXPECT_EQ(method.exit_code, 2) << method.text;
  EXPECT_NE(method.text.find("--method = \"rk4\": must be \"adams\", \"bdf\" or \"erk\""),
            std::string::npos)
      << method.text;
}

// solution.json is read by one reader with the rules of a controls CSV: every bad field gives
// one line naming it (segments[k].field = value: rule) and exit 2, before anything is flown.
TEST(OptimizeCliTest, BadSolutionFilesNameTheFieldAndFlyNothing) {
  testing::TempDir dir;
  const nlohmann::json good = ReadJson(testing::SourcePath("models/optimal_landing/solution.json"));
  struct Case {
    std::string name;
    std::function<void(nlohmann::json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"string_duration", [](nlohmann::json& j) { j["segments"][3]["duration_s"] = "x"; },
       "segments[3].duration_s = \"x\": must be a finite number"},
      {"string_start", [](nlohmann::json& j) { j["segments"][2]["start_s"] = "soon"; },
       "segments[2].start_s = \"soon\": must be a finite number"},
      {"out_of_order", [](nlohmann::json& j) { j["segments"][4]["start_s"] = 1.0; },
       "segments[4].start_s = 1: must not be before the previous segment's start"},
      {"huge_alpha", [](nlohmann::json& j) { j["segments"][1]["alpha_rad"] = 1000.0; },
       "segments[1].alpha_rad = 1000: must be finite and within +-pi/2 rad"},
      {"negative_thrust", [](nlohmann::json& j) { j["segments"][0]["thrust_n"] = -1.0; },
       "segments[0].thrust_n = -1: must be finite and in [0, 1e6] N"},
      {"missing_alpha", [](nlohmann::json& j) { j["segments"][5].erase("alpha_rad"); },
       "segments[5].alpha_rad = (missing): must be a number"},
      {"bad_end", [](nlohmann::json& j) { j["segments"][0]["ends"] = 7; },
       "segments[0].ends = 7: must be a string"},
      {"string_altitude", [](nlohmann::json& j) { j["initial_altitude_km"] = "high"; },
       "initial_altitude_km = \"high\": must be a number > 0"},
  };
  for (const Case& c : cases) {
    nlohmann::json j = good;
    c.edit(j);
    const std::string path = dir.Write(c.name + ".json", j.dump());
    const Output out =
        RunTitanrl("simulate --controls-from " + path + " --out " + dir.path() + "/" + c.name);
    EXPECT_EQ(out.exit_code, 2) << c.name << ": " << out.text;
    EXPECT_NE(out.text.find(c.expected), std::string::npos) << c.name << ": " << out.text;
    EXPECT_EQ(std::count(out.text.begin(), out.text.end(), '\n'), 1) << c.name << ": " << out.text;
    EXPECT_FALSE(std::filesystem::exists(dir.path() + "/" + c.name)) << c.name;
  }
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// What remains of the shipped plan from a time on its own flight: the remaining segments,
// solved from the plan's point in few iterations, at most the plan's cost.
TEST(OptimizeCliTest, ReplanFromAPlanSolvesWhatRemains) {
  testing::TempDir dir;
  const std::string plan = testing::SourcePath("models/optimal_landing/solution.json");
  const Output out = RunTitanrl("optimize --replan-from " + plan + " --start-time 16333 --out " +
                                dir.path() + "/r --plot-format none");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json s = ReadJson(dir.path() + "/r/solution.json");
  const nlohmann::json shipped = ReadJson(plan);
  EXPECT_EQ(s["status"], "success") << s["message"];
  EXPECT_DOUBLE_EQ(s["start_time_s"].get<double>(), 16333.0);
  EXPECT_DOUBLE_EQ(s["segments"][0]["start_s"].get<double>(), 16333.0);
  EXPECT_LT(s["segments"].size(), shipped["segments"].size());
  EXPECT_LT(s["cost"].get<double>(), 0.01 * shipped["cost"].get<double>());
  // measured: 57 iterations (the plan's cold solve: 226)
  EXPECT_LE(s["iterations"].get<int>(), 100) << "warm start from the shifted plan";
  EXPECT_NEAR(s["touchdown"]["time_s"].get<double>(), shipped["touchdown"]["time_s"].get<double>(),
              5.0);
  EXPECT_TRUE(s.contains("initial_state"));
  // and the same from an explicit state
  const nlohmann::json& x = s["initial_state"];
  const std::string state = std::to_string(x["r_km"].get<double>()) + "," +
                            std::to_string(x["ur_kms"].get<double>()) + "," +
                            std::to_string(x["ut_kms"].get<double>());
  const Output again =
      RunTitanrl("optimize --replan-from " + plan + " --start-time 16333 --initial-state " + state +
                 " --out " + dir.path() + "/s --plot-format none");
  ASSERT_EQ(again.exit_code, 0) << again.text;
  EXPECT_NEAR(ReadJson(dir.path() + "/s/solution.json")["cost"].get<double>(),
              s["cost"].get<double>(), 1e-3 * s["cost"].get<double>());
  const Output bad =
      RunTitanrl("optimize --initial-state 2600,0.1 --out " + dir.path() + "/b --plot-format none");
  EXPECT_EQ(bad.exit_code, 2) << bad.text;
  const Output late = RunTitanrl("optimize --replan-from " + plan + " --start-time 90000 --out " +
                                 dir.path() + "/l --plot-format none");
  EXPECT_EQ(late.exit_code, 2) << late.text;
  EXPECT_NE(late.text.find("--start-time = 90000"), std::string::npos) << late.text;
  const Output below =
      RunTitanrl("optimize --initial-state 2000,0,1 --out " + dir.path() + "/g --plot-format none");
  EXPECT_EQ(below.exit_code, 2) << below.text;
  EXPECT_NE(below.text.find("optimal_control.initial_state[0] = 2000"), std::string::npos)
      << below.text;
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// --budget-sweep with one budget, the default's 200 kg: the default problem's optimum without
// its reserve, written as the table, the summary and the figure, its minimum that budget (no
// smaller one was tried).
TEST(OptimizeCliTest, BudgetSweepSolvesEachBudgetAndStatesTheSmallestSoftOne) {
  testing::TempDir dir;
  const Output out =
      RunTitanrl("optimize --budget-sweep 200 --plot-format svg --out " + dir.path() + "/sweep");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  EXPECT_NE(out.text.find("smallest budget that lands softly: 200.0 kg"), std::string::npos)
      << out.text;
  const nlohmann::json s = ReadJson(dir.path() + "/sweep/budget_sweep.json");
  EXPECT_EQ(s["minimum_soft_budget_kg"].get<double>(), 200.0);
  EXPECT_TRUE(s["largest_budget_not_soft_kg"].is_null());
  ASSERT_EQ(s["budgets"].size(), 1u);
  const nlohmann::json& b = s["budgets"][0];
  EXPECT_TRUE(b["soft"].get<bool>());
  // no reserve in the sweep: the whole budget may be burnt, and no more
  EXPECT_LE(b["propellant_used_kg"].get<double>(), 200.0 + 1e-6);
  EXPECT_GT(b["propellant_used_kg"].get<double>(), 150.0);
  const std::string csv = testing::ReadFile(dir.path() + "/sweep/budget_sweep.csv");
  EXPECT_EQ(csv.rfind("budget_kg,dry_mass_kg,status,soft,heat_load,propellant_used_kg,", 0), 0u)
      << csv;
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/sweep/budget_sweep.svg"));
  // a sweep needs a vehicle that burns propellant
  const Output constant = RunTitanrl(
      "optimize --budget-sweep 200 --set vehicle.constant_mass=true"
      " --plot-format none --out " +
      dir.path() + "/c");
  EXPECT_EQ(constant.exit_code, 2) << constant.text;
  EXPECT_NE(constant.text.find("--budget-sweep"), std::string::npos) << constant.text;
}

}  // namespace
}  // namespace titanrl

namespace titanrl {
namespace {

// A site at the free landing's own touchdown costs nothing: the touchdown within 50 m of it
// and the heat load within 1 % of the free optimum's; the replay covers the same ground.
TEST(OptimizeCliTest, ASiteAtTheFreeTouchdownIsReachedAtTheFreeCost) {
  testing::TempDir dir;
  const Output free = RunTitanrl("optimize --out " + dir.path() + "/free --plot-format none");
  ASSERT_EQ(free.exit_code, 0) << free.text;
  const nlohmann::json f = ReadJson(dir.path() + "/free/solution.json");
  const double free_km = f["replay"]["downrange_km"].get<double>();
  EXPECT_GT(free_km, 100.0);
  EXPECT_FALSE(f.contains("target"));  // no site: nothing about one
  const Output out = RunTitanrl("optimize --out " + dir.path() + "/site --plot-format none " +
                                "--target-km " + std::to_string(free_km));
  ASSERT_EQ(out.exit_code, 0) << out.text;
  EXPECT_NE(out.text.find("of the free landing"), std::string::npos) << out.text;
  const nlohmann::json s = ReadJson(dir.path() + "/site/solution.json");
  const nlohmann::json& t = s["target"];
  EXPECT_LE(std::fabs(t["miss_m"].get<double>()), 50.0) << t;
  EXPECT_LE(std::fabs(1000.0 * (s["replay"]["downrange_km"].get<double>() - free_km)), 50.0);
  EXPECT_NEAR(t["cost_ratio_to_free"].get<double>(), 1.0, 0.01) << t;
  EXPECT_EQ(t["free_cost"].get<double>(), f["cost"].get<double>());  // the same solve
  // the effective config says where it was aimed
  EXPECT_NE(s["config_toml"].get<std::string>().find("[target]\nenabled = true"),
            std::string::npos);
}

TEST(OptimizeCliTest, BadSitesAreExitTwoAndAnUnreachableOneSaysSo) {
  testing::TempDir dir;
  for (const auto& [args, fragment] :
       {std::pair{"--target-km nan", "--target-km = nan: must be in [0, 1e5] km"},
        std::pair{"--target-km -5", "--target-km = -5: must be in [0, 1e5] km"},
        std::pair{"--target-km 700 --set target.tolerance_m=-1",
                  "target.tolerance_m = -1: must be in (0, 1e7] m"},
        std::pair{"--target-km 700 --set target.plan_tolerance_m=500",
                  "target.plan_tolerance_m = 500: must be > 0 m and at most"}}) {
    const Output out = RunTitanrl(std::string("optimize --out ") + dir.path() + "/o " + args);
    EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.text;
    EXPECT_NE(out.text.find(fragment), std::string::npos) << out.text;
    EXPECT_FALSE(std::filesystem::exists(dir.path() + "/o"));
  }
  // a site far short of where any soft landing can come down from the start (the flight
  // decelerates through hundreds of kilometres in its first minutes): one line, exit 1, and
  // nothing written (fewer iterations: the test is of the verdict's form, not of the solver)
  const Output out = RunTitanrl("optimize --out " + dir.path() + "/o --target-km 50 " +
                                "--max-iterations 150 --plot-format none");
  EXPECT_EQ(out.exit_code, 1) << out.text;
  EXPECT_NE(out.text.find("titanrl: unreachable: target.downrange_km = 50: from this start the "
                          "nearest soft touchdown within the propellant budget that the solver "
                          "finds lands at"),
            std::string::npos)
      << out.text;
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/o"));
}

// The footprint: its ends are soft landings the downrange solves found on either side of the
// free landing, each site's landing lies within the plan tolerance of it where it converged,
// and the files say so (few iterations: the test is of the command's form, not of the solver)
TEST(OptimizeCliTest, TheFootprintBracketsTheFreeLandingAndSolvesItsSites) {
  testing::TempDir dir;
  const Output out = RunTitanrl("optimize --footprint 2 --max-iterations 100 --out " + dir.path() +
                                "/fp --plot-format png");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  EXPECT_NE(out.text.find("reachable with a soft touchdown"), std::string::npos) << out.text;
  const nlohmann::json j = ReadJson(dir.path() + "/fp/footprint.json");
  const double free_km = j["free_landing"]["downrange_km"].get<double>();
  const double near_km = j["nearest"]["reached_km"].get<double>();
  const double far_km = j["farthest"]["reached_km"].get<double>();
  EXPECT_LE(near_km, free_km);
  EXPECT_GE(far_km, free_km);
  EXPECT_GT(far_km - near_km, 1.0) << j["nearest"] << j["farthest"];
  // each end is a soft landing within the limits
  for (const char* end : {"nearest", "farthest"}) {
    EXPECT_LE(j[end]["vertical_speed_ms"].get<double>(), 1.5 + 1e-6) << end;
    EXPECT_LE(j[end]["horizontal_speed_ms"].get<double>(), 3.0 + 1e-6) << end;
  }
  ASSERT_EQ(j["sites"].size(), 2u);
  for (const auto& site : j["sites"]) {
    EXPECT_GE(site["site_km"].get<double>(), near_km);
    EXPECT_LE(site["site_km"].get<double>(), far_km);
    if (site["success"].get<bool>())
      EXPECT_LE(std::fabs(site["miss_m"].get<double>()), 10.0 + 1e-6);
  }
  EXPECT_EQ(ReadLines(dir.path() + "/fp/footprint.csv").size(), 3u);
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/fp/footprint.png"));
  for (const auto& [args, fragment] :
       {std::pair{"--footprint 1", "--footprint = 1: must be in [2, 200] sites"},
        std::pair{"--footprint 3 --footprint-cases -1", "--footprint-cases = -1: must be in"}}) {
    const Output bad = RunTitanrl(std::string("optimize --out ") + dir.path() + "/bad " + args);
    EXPECT_EQ(bad.exit_code, 2) << args << "\n" << bad.text;
    EXPECT_NE(bad.text.find(fragment), std::string::npos) << bad.text;
    EXPECT_FALSE(std::filesystem::exists(dir.path() + "/bad"));
  }
}

}  // namespace
}  // namespace titanrl
