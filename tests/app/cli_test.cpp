// End-to-end tests of the titanrl executable: exit codes, one-line errors, outputs.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "../test_util.h"
#include "eval/flight_outputs.h"

namespace titanrl {
namespace {

using Output = testing::CommandOutput;

using testing::RunTitanrl;

// A bad input: exit code 2 and exactly one line of error naming the problem.
void ExpectBadInput(const std::string& args, const std::string& fragment) {
  const Output out = RunTitanrl(args);
  EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.text;
  EXPECT_NE(out.text.find(fragment), std::string::npos) << args << "\n" << out.text;
  EXPECT_EQ(std::count(out.text.begin(), out.text.end(), '\n'), 1) << out.text;
}

TEST(CliTest, HelpExplainsEverySubcommand) {
  const Output out = RunTitanrl("--help");
  EXPECT_EQ(out.exit_code, 0);
  for (const char* sub : {"atmosphere", "simulate", "land", "trim", "optimize", "train", "evaluate",
                          "constant-grid", "policy", "sweep"}) {
    EXPECT_NE(out.text.find(sub), std::string::npos) << sub;
  }
  const Output sim = RunTitanrl("simulate --help");
  EXPECT_EQ(sim.exit_code, 0);
  EXPECT_NE(sim.text.find("--altitude-km"), std::string::npos);
  EXPECT_NE(sim.text.find("deg"), std::string::npos);
}

TEST(CliTest, BadInputsGiveOneLineAndExitCode2) {
  testing::TempDir dir;
  const std::string out = " --out " + dir.path() + "/o";
  ExpectBadInput("simulate --config /nonexistent.toml" + out,
                 "--config = /nonexistent.toml: file does not exist");
  ExpectBadInput("simulate --config " + dir.Write("u.toml", "[vehicle]\nwingspan_m = 3\n") + out,
                 "vehicle.wingspan_m = 3: unknown key");
  ExpectBadInput("simulate --config " + dir.Write("m.toml", "[vehicle]\nmass_kg = -5\n") + out,
                 "vehicle.mass_kg = -5: must be in (0, 1e7] kg");
  const std::string header = "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n";
  ExpectBadInput(
      "simulate --table " + dir.Write("nan.csv", header + "0,5,90,190\n10,nan,80,180\n") + out,
      "density_kgm3 = nan: must be finite and > 0");
  ExpectBadInput("simulate --table " +
                     dir.Write("uns.csv", header + "0,5,90,190\n20,3,80,180\n10,4,80,180\n") + out,
                 "strictly increasing");
  ExpectBadInput("simulate --alpha-deg 95" + out, "--alpha-deg = 95: must be in [-90, 90] deg");
  ExpectBadInput("simulate --t-end-s 0" + out, "--t-end-s = 0: must be finite and > 0");
  ExpectBadInput("simulate --t-end-s -3" + out, "--t-end-s = -3: must be finite and > 0");
  ExpectBadInput("simulate --altitude-km abc" + out, "--altitude-km");
  ExpectBadInput("simulate --method rk4" + out,
                 "--method = \"rk4\": must be \"adams\", \"bdf\" or \"erk\"");
  ExpectBadInput("simulate --controls " + dir.Write("c.csv", "t,a,f\n0,0,0\n") + out,
                 "must be exactly t_s,alpha_rad,thrust_n");
  ExpectBadInput("atmosphere --table jupiter", "atmosphere.table = \"jupiter\"");
  ExpectBadInput("atmosphere --plot " + dir.path() + "/a.pdf", "extension must be .png or .svg");
  ExpectBadInput("trim --wetted-area-m2 -1", "--wetted-area-m2 = -1: must be finite and > 0");
  ExpectBadInput("frobnicate", "frobnicate");
  ExpectBadInput("simulate --controls-from " + dir.Write("s.json", "not json") + out,
                 "is not valid JSON");
  ExpectBadInput("simulate --controls-from " + dir.Write("t.json", "{\"status\": 1}") + out,
                 "is not a titanrl optimize solution.json");
  ExpectBadInput("simulate --controls-from /nonexistent/solution.json" + out,
                 "--controls-from = /nonexistent/solution.json: file does not exist");
  // nothing was written for the failed runs
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/o/summary.json"));
}

TEST(CliTest, LandWritesOutputsWithTheExactTouchdown) {
  testing::TempDir dir;
  const Output out = RunTitanrl("land --out " + dir.path() + " --plot-format svg");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::ifstream in(dir.path() + "/summary.json");
  const nlohmann::json s = nlohmann::json::parse(in);
  EXPECT_EQ(s["status"], "touchdown");
  EXPECT_GT(s["touchdown_time_s"].get<double>(), 900.0);
  EXPECT_LT(s["touchdown_time_s"].get<double>(), 1000.0);
  for (const char* key :
       {"vertical_speed_ms", "horizontal_speed_ms", "speed_ms", "mean_heating_rate",
        "mean_dynamic_pressure_pa", "mean_stagnation_temperature_k", "peak_heating_rate",
        "peak_dynamic_pressure_pa", "rhs_evaluations", "wall_time_s", "heat_load"}) {
    EXPECT_TRUE(s.contains(key)) << key;
  }
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/trajectory.svg"));
  std::ifstream csv(dir.path() + "/trajectory.csv");
  std::string line, last;
  std::getline(csv, line);
  EXPECT_EQ(line,
            "t_s,altitude_km,ur_kms,ut_kms,speed_ms,mach,dynamic_pressure_pa,heating_rate,"
            "stagnation_temperature_k,alpha_rad,thrust_n,mass_kg,downrange_km");
  while (std::getline(csv, line)) last = line;
  std::istringstream fields(last);
  double t = 0.0, h = 1.0;
  char comma = 0;
  fields >> t >> comma >> h;
  EXPECT_NEAR(t, s["touchdown_time_s"].get<double>(), 1e-6);
  EXPECT_NEAR(h, 0.0, 1e-9);
}

// constant-grid: grid.csv holds every constant action of the grid once, and best.json is the
// row with the highest return (the bar a learned policy must clear).
TEST(CliTest, ConstantGridWritesEveryActionAndTheBestOne) {
  testing::TempDir dir;
  const Output out =
      RunTitanrl("constant-grid --config configs/ddpg_book.toml --alpha-step-deg 5 --out " +
                 dir.path() + "/g");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::ifstream csv(dir.path() + "/g/grid.csv");
  std::string line;
  std::getline(csv, line);
  ASSERT_EQ(line.rfind("alpha_deg,thrust_n,episode_return,outcome,", 0), 0u) << line;
  std::vector<double> alphas, returns;
  while (std::getline(csv, line)) {
    std::istringstream cells(line);
    std::string alpha, thrust, ret;
    std::getline(cells, alpha, ',');
    std::getline(cells, thrust, ',');
    std::getline(cells, ret, ',');
    alphas.push_back(std::stod(alpha));
    returns.push_back(std::stod(ret));
    EXPECT_EQ(std::stod(thrust), 0.0) << line;  // the book's task has no thrust
  }
  // ddpg_book.toml: alpha in [0, 15] deg in steps of 5
  EXPECT_EQ(alphas, (std::vector<double>{0.0, 5.0, 10.0, 15.0}));
  std::ifstream in(dir.path() + "/g/best.json");
  const nlohmann::json best = nlohmann::json::parse(in);
  const auto top = std::max_element(returns.begin(), returns.end());
  // grid.csv prints ten significant digits
  EXPECT_NEAR(best["episode_return"].get<double>(), *top, 1e-9 * std::fabs(*top));
  EXPECT_EQ(best["alpha_deg"].get<double>(), alphas[top - returns.begin()]);
  EXPECT_EQ(best["grid"]["alpha_deg"].size(), 4u);
  // alpha 0 and no thrust is the ballistic fall: it touches down hard
  std::ifstream again(dir.path() + "/g/grid.csv");
  std::getline(again, line);
  std::getline(again, line);
  EXPECT_NE(line.find(",touchdown,"), std::string::npos) << line;
}

// trim --out: trim.json has the console's numbers for every altitude, each converged, and the
// flight from each trim holds its altitude (the level flight the trim claims). A trim is a
// steady state of a constant mass: with the propellant model the thrust lightens the vehicle
// and the flight climbs away from it (116 m in 600 s at 50 km), so it is checked on the
// chapter's constant mass.
TEST(CliTest, TrimWritesConvergedTrimsThatHoldTheirAltitude) {
  testing::TempDir dir;
  const Output out = RunTitanrl(
      "trim --set vehicle.constant_mass=true --altitude-km 50 100 --duration-s 600 "
      "--plot-format svg --out " +
      dir.path() + "/t");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::ifstream in(dir.path() + "/t/trim.json");
  const nlohmann::json trims = nlohmann::json::parse(in);
  ASSERT_EQ(trims.size(), 2u);
  for (const nlohmann::json& t : trims) {
    EXPECT_TRUE(t["converged"].get<bool>()) << t.dump();
    EXPECT_LT(std::fabs(t["residual_ms2"].get<double>()), 1e-9) << t.dump();
    EXPECT_LT(t["max_altitude_drift_m"].get<double>(), 1.0) << t.dump();
    EXPECT_EQ(t["status"], "time_limit");
    EXPECT_NEAR(t["alpha_deg"].get<double>(), t["alpha_rad"].get<double>() * 180.0 / M_PI, 1e-12);
    std::ostringstream speed;
    speed << std::fixed << std::setprecision(4) << t["speed_ms"].get<double>();
    EXPECT_NE(out.text.find("speed " + speed.str() + " m/s"), std::string::npos) << out.text;
  }
  // lower, in denser air, a trim flies slower
  EXPECT_LT(trims[0]["speed_ms"].get<double>(), trims[1]["speed_ms"].get<double>());
  EXPECT_TRUE(std::filesystem::exists(dir.path() + "/t/level_flight.svg"));
}

TEST(CliTest, ControlsCsvReplaysASchedule) {
  testing::TempDir dir;
  const std::string csv = dir.Write("c.csv", "t_s,alpha_rad,thrust_n\n0,0,0\n200,0.2,100\n");
  const Output out = RunTitanrl("simulate --altitude-km 100 --controls " + csv + " --out " +
                                dir.path() + "/r --plot-format none");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::ifstream in(dir.path() + "/r/summary.json");
  const nlohmann::json s = nlohmann::json::parse(in);
  EXPECT_EQ(s["status"], "touchdown");
  EXPECT_EQ(s["control_intervals"], 2);
}

TEST(CliTest, ExplicitRungeKuttaMethodLandsWhereAdamsDoes) {
  testing::TempDir dir;
  auto touchdown = [&](const std::string& method) {
    const Output out = RunTitanrl("simulate --altitude-km 100 --method " + method + " --out " +
                                  dir.path() + "/" + method + " --plot-format none");
    EXPECT_EQ(out.exit_code, 0) << out.text;
    std::ifstream in(dir.path() + "/" + method + "/summary.json");
    return nlohmann::json::parse(in);
  };
  const nlohmann::json adams = touchdown("adams"), erk = touchdown("erk");
  ASSERT_EQ(erk["status"], "touchdown");
  // the two integrators agree to their integration error at rtol 1e-8
  EXPECT_NEAR(erk["touchdown_time_s"].get<double>(), adams["touchdown_time_s"].get<double>(), 1e-2);
  EXPECT_NEAR(erk["vertical_speed_ms"].get<double>(), adams["vertical_speed_ms"].get<double>(),
              1e-4);
  EXPECT_NEAR(erk["heat_load"].get<double>() / adams["heat_load"].get<double>(), 1.0, 1e-6);
}

// A shell word that holds `text` literally (the tests start the binary through popen's shell).
std::string ShellWord(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// Figures are drawn without a shell and every user-derived string reaches gnuplot as data:
// output directories whose names are shell or gnuplot syntax get their figures, and nothing
// those names spell out is run.
TEST(CliTest, OutputPathsThatLookLikeCommandsAreOnlyPaths) {
  testing::TempDir dir;
  const std::string marker = dir.path() + "/executed";
  const std::vector<std::string> names = {"inj_$(touch " + marker + "1)",
                                          "inj_`touch " + marker + "2`",
                                          "semi;touch " + marker + "3",
                                          "pipe|touch " + marker + "4",
                                          "amp&touch " + marker + "5",
                                          "quote'\"x",
                                          "back\\slash\\n",
                                          "new\nline",
                                          "unicode_\xc3\xa9\xe2\x82\xac",
                                          "at@macro",
                                          "gp'`touch " + marker + "6`'"};
  for (const std::string& name : names) {
    const std::string out = dir.path() + "/" + name;
    const Output run = RunTitanrl("land --out " + ShellWord(out));
    EXPECT_EQ(run.exit_code, 0) << name << ": " << run.text;
    EXPECT_TRUE(std::filesystem::exists(out + "/trajectory.png")) << name;
    EXPECT_TRUE(std::filesystem::exists(out + "/summary.json")) << name;
  }
  for (int k = 1; k <= 6; ++k) {
    EXPECT_FALSE(std::filesystem::exists(marker + std::to_string(k)))
        << "command " << k << " was executed";
  }
  // no temporary file of the figure writer is left behind
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir.path())) {
    EXPECT_EQ(entry.path().filename().string().rfind(".titanrl-plot-", 0), std::string::npos)
        << entry.path();
  }
}

// Quantities that size an allocation are bounded before any work: one line, exit 2, at once.
TEST(CliTest, AllocationSizesAreBoundedBeforeAnyWork) {
  testing::TempDir dir;
  const std::string config = testing::SourcePath("configs/ddpg_landing.toml");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"constant-grid --config " + config + " --thrust-step-n 1e-300", "--thrust-step-n"},
      {"constant-grid --config " + config + " --alpha-step-deg 1e-9", "--alpha-step-deg"},
      {"atmosphere --step-km 1e-9 --csv " + dir.path() + "/a.csv", "--step-km"},
      {"atmosphere --max-altitude-km 1e300 --csv " + dir.path() + "/a.csv", "--max-altitude-km"},
      {"simulate --sample-interval-s 1e-7 --out " + dir.path() + "/s", "--sample-interval-s = "},
      {"simulate --t-end-s 1e308 --thrust-n 400 --out " + dir.path() + "/s",
       "simulation.sample_interval_s"},
  };
  for (const auto& [args, field] : cases) ExpectBadInput(args, field);
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/a.csv"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/s"));
}

TEST(CliTest, SetOverridesAConfigKeyWithTheFilesRules) {
  testing::TempDir dir;
  const Output run = RunTitanrl(
      "--log-level warn simulate --set simulation.alpha_deg=20 --set "
      "atmosphere.table=yelle1997_min --set 'vehicle.mass_kg = 2100.5' --plot-format none "
      "--t-end-s 2000 --out " +
      dir.path() + "/s");
  ASSERT_EQ(run.exit_code, 0) << run.text;
  const std::string effective = testing::ReadFile(dir.path() + "/s/config.toml");
  EXPECT_NE(effective.find("alpha_deg = 20.0\n"), std::string::npos) << effective;
  EXPECT_NE(effective.find("table = \"yelle1997_min\""), std::string::npos) << effective;
  EXPECT_NE(effective.find("mass_kg = 2100.5"), std::string::npos) << effective;
  ExpectBadInput("simulate --set vehicle.masss=3 --out " + dir.path() + "/x",
                 "vehicle.masss = 3: unknown key");
  ExpectBadInput("simulate --set vehicle.mass_kg=-1 --out " + dir.path() + "/x", "vehicle.mass_kg");
  // the propellant model's bad values: one line, exit 2, from every command that flies
  ExpectBadInput("simulate --set vehicle.propellant_kg=-1 --out " + dir.path() + "/x",
                 "vehicle.propellant_kg = -1");
  ExpectBadInput("optimize --set vehicle.isp_s=0 --out " + dir.path() + "/x",
                 "vehicle.isp_s = 0: must be in (0, 1e4] s");
  ExpectBadInput("optimize --set vehicle.propellant_kg=2500 --out " + dir.path() + "/x",
                 "vehicle.propellant_kg = 2500: must be finite, >= 0 and below vehicle.mass_kg");
  ExpectBadInput("optimize --budget-sweep 100,50 --out " + dir.path() + "/x",
                 "--budget-sweep[1] = 50: budgets must increase");
  ExpectBadInput("simulate --set vehicle --out " + dir.path() + "/x",
                 "must read SECTION.KEY=VALUE");
  ExpectBadInput("train --config " + testing::SourcePath("configs/ddpg_book.toml") +
                     " --set ddpg.minibatch_size=abc --run " + dir.path() + "/r",
                 "ddpg.minibatch_size");
}

TEST(CliTest, AMistypedFlagSuggestsTheNearestOne) {
  ExpectBadInput("train --episode 8", "not expected: 8 --episode (did you mean --episodes?)");
  ExpectBadInput("simulate --altitud-km 3 --out x", "(did you mean --altitude-km?)");
  const Output far = RunTitanrl("simulate --zzzzzz 3 --out x");
  EXPECT_EQ(far.exit_code, 2);
  EXPECT_EQ(far.text.find("did you mean"), std::string::npos) << far.text;
}

// a figure's title says how the flight ended, also for a flight that never touched down
// (touchdown_time_s is null there)
TEST(CliTest, OutcomeTitleNamesTheEnd) {
  EXPECT_EQ(OutcomeTitle({{"status", "touchdown"},
                          {"touchdown_time_s", 16550.2},
                          {"vertical_speed_ms", 2.764},
                          {"horizontal_speed_ms", 7.106}}),
            "touchdown after 16550 s at 2.76 m/s down, 7.11 m/s along");
  EXPECT_EQ(OutcomeTitle({{"status", "step_limit"},
                          {"touchdown_time_s", nullptr},
                          {"final_time_s", 3490.4},
                          {"final_altitude_km", 0.0125}}),
            "step limit at t = 3490 s, 0.013 km up");
}

// `cmake --install` into a prefix: the installed binary finds its configs, data and models
// there from any working directory (simulate, optimize, evaluate with the documented paths)
TEST(CliTest, InstalledTitanrlRunsFromAnyDirectory) {
  testing::TempDir dir;
  const std::string prefix = dir.path() + "/prefix";
  const auto install =
      testing::RunCommand(std::string(TITANRL_CMAKE) + " --install " + TITANRL_BUILD_DIR +
                          " --prefix " + prefix + " > /dev/null");
  ASSERT_EQ(install.exit_code, 0) << install.text;
  const std::string bin = prefix + "/bin/titanrl";
  ASSERT_TRUE(std::filesystem::exists(bin));
  for (const char* shipped :
       {"share/titanrl/configs/ddpg_landing.toml", "share/titanrl/data/README.md",
        "share/titanrl/models/ddpg_landing/policy.pt", "share/doc/titanrl/README.md"}) {
    EXPECT_TRUE(std::filesystem::exists(prefix + "/" + shipped)) << shipped;
  }
  const std::string work = dir.path() + "/elsewhere";
  std::filesystem::create_directories(work);
  const std::string cd = "cd " + work + " && " + bin + " ";
  const auto version = testing::RunCommand(cd + "--version");
  EXPECT_NE(version.text.find(prefix + "/share/titanrl"), std::string::npos) << version.text;
  const auto glide = testing::RunCommand(
      cd + "--log-level warn simulate --config configs/default.toml --out glide");
  ASSERT_EQ(glide.exit_code, 0) << glide.text;
  EXPECT_TRUE(std::filesystem::exists(work + "/glide/summary.json"));
  const auto optimum =
      testing::RunCommand(cd +
                          "--log-level warn optimize --config configs/optimal_landing.toml "
                          "--plot-format none --out optimize");
  ASSERT_EQ(optimum.exit_code, 0) << optimum.text;
  const auto report =
      testing::RunCommand(cd +
                          "--log-level warn evaluate --policy models/ddpg_landing/policy.pt "
                          "--cases 2 --plot-format none --out evaluation");
  ASSERT_EQ(report.exit_code, 0) << report.text;
  const nlohmann::json summary =
      nlohmann::json::parse(testing::ReadFile(work + "/evaluation/summary.json"));
  EXPECT_EQ(summary["inputs"]["baseline"], "models/optimal_landing/solution.json");
  // a file of the same name in the working directory comes first
  std::filesystem::create_directories(work + "/configs");
  std::ofstream(work + "/configs/default.toml") << "[simulation]\nalpha_deg = 20.0\n";
  const auto local = testing::RunCommand(
      cd + "--log-level warn simulate --config configs/default.toml --out local");
  ASSERT_EQ(local.exit_code, 0) << local.text;
  EXPECT_NE(testing::ReadFile(work + "/local/config.toml").find("alpha_deg = 20"),
            std::string::npos);
}

}  // namespace
}  // namespace titanrl
