#include "app/learning_commands.h"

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
#include "app/solution_file.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "eval/report.h"
#include "rl/policy_file.h"
#include "rl/trainer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/mpi_world.h"

namespace titanrl {

CLI::App* AddConstantGridCommand(CLI::App& app, ConstantGridFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "constant-grid",
      "Fly every constant action on a grid in the training environment: the best constant policy "
      "is the bar a learned policy must clear");
  cmd->add_option("--config", f.config_path, "training config (its [environment] and reward)")
      ->capture_default_str();
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--alpha-step-deg", f.alpha_step_deg, "grid spacing of alpha, deg")
      ->capture_default_str();
  cmd->add_option("--thrust-step-n", f.thrust_step_n, "grid spacing of thrust, N")
      ->capture_default_str();
  cmd->add_option("--out", f.out_dir, "write grid.csv and best.json here");
  return cmd;
}

int RunConstantGrid(const ConstantGridFlags& f) {
  const Config config = LoadConfig(f.config_path, f.overrides);
  Require(std::isfinite(f.alpha_step_deg) && f.alpha_step_deg > 0.0, "--alpha-step-deg",
          f.alpha_step_deg, "must be finite and > 0");
  Require(std::isfinite(f.thrust_step_n) && f.thrust_step_n > 0.0, "--thrust-step-n",
          f.thrust_step_n, "must be finite and > 0");
  // each grid point is a full flight: bound the grid before computing it
  constexpr double kMaxGridPoints = 10000.0;
  Require((config.environment.bounds.alpha_max_deg - config.environment.bounds.alpha_min_deg) /
                  f.alpha_step_deg <=
              kMaxGridPoints,
          "--alpha-step-deg", f.alpha_step_deg,
          "must leave at most 10000 grid points over the alpha range");
  Require((config.environment.bounds.thrust_max_n - config.environment.bounds.thrust_min_n) /
                  f.thrust_step_n <=
              kMaxGridPoints,
          "--thrust-step-n", f.thrust_step_n,
          "must leave at most 10000 grid points over the thrust range");
  std::optional<StagedDirectory> out;
  if (!f.out_dir.empty()) out.emplace(f.out_dir, "constant-grid", "--out");
  LanderEnvOptions options = config.environment;
  options.initial_altitude_spread_km = 0.0;
  options.along_track_speed_spread = 0.0;
  LanderEnv env(BuildFlightModel(config.planet, config.atmosphere, config.vehicle),
                config.integrator, options);
  const BoxSpec& spec = env.action_spec();
  auto grid = [](double low, double high, double step) {
    std::vector<double> v;
    const long n = static_cast<long>(std::floor((high - low) / step + 1e-9));
    for (long k = 0; k <= n; ++k) v.push_back(low + k * step);
    if (high - v.back() > 1e-9 * std::max(1.0, std::fabs(high))) v.push_back(high);
    return v;
  };
  const std::vector<double> alphas =
      grid(options.bounds.alpha_min_deg, options.bounds.alpha_max_deg, f.alpha_step_deg);
  const std::vector<double> thrusts =
      spec.size() == 2
          ? grid(options.bounds.thrust_min_n, options.bounds.thrust_max_n, f.thrust_step_n)
          : std::vector<double>{options.bounds.fixed_thrust_n};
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
      csv << std::setprecision(10) << alpha_deg << ',' << thrust_n << ',' << total << ','
          << ToString(r.end) << ',' << r.touchdown_vertical_ms << ',' << r.touchdown_horizontal_ms
          << ',' << speed << ',' << (t > 0 ? heat / t : 0.0) << ',' << heat << ',' << t << ','
          << env.steps() << '\n';
      if (total > best_return) {
        best_return = total;
        best = {{"alpha_deg", alpha_deg},
                {"thrust_n", thrust_n},
                {"episode_return", total},
                {"outcome", ToString(r.end)},
                {"touchdown_vertical_ms", r.touchdown_vertical_ms},
                {"touchdown_horizontal_ms", r.touchdown_horizontal_ms},
                {"touchdown_speed_ms", speed},
                {"mean_heating_rate", t > 0 ? heat / t : 0.0},
                {"heat_load", heat},
                {"flight_time_s", t},
                {"steps", env.steps()}};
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
  CLI::App* cmd = app.add_subcommand(
      "policy", "Check an exported policy file: its contract, metadata and actions");
  cmd->add_option("policy", f.policy_path, "TorchScript policy (.pt)")->required();
  cmd->add_option(
         "--state", f.state,
         "evaluate at this observation: r_km ur_kms ut_kms, then aero_acceleration_ms2 and "
         "propellant_left_fraction for a policy that observes them")
      ->expected(3, kMaxObservations);
  return cmd;
}

int RunPolicy(const PolicyFlags& f) {
  Policy policy = Policy::Load(f.policy_path, "policy");
  std::cout << "policy " << f.policy_path << ": " << policy.action_names.size() << " action(s)";
  for (std::size_t i = 0; i < policy.action_names.size(); ++i) {
    std::cout << (i ? ", " : " ") << policy.action_names[i] << " in [" << policy.action_low[i]
              << ", " << policy.action_high[i] << "]";
  }
  // the metadata, indented (its config_toml is long: the policy's training config)
  nlohmann::json brief = policy.metadata;
  brief.erase("config_toml");
  std::string pretty = brief.dump(2);
  for (std::size_t at = 0; (at = pretty.find('\n', at)) != std::string::npos; at += 3)
    pretty.replace(at, 1, "\n  ");
  std::cout << "\n  metadata (config_toml left out): " << pretty << "\n";
  if (!f.state.empty()) {
    Observation o;
    o.size = static_cast<int>(f.state.size());
    for (int j = 0; j < o.size; ++j) {
      // the network computes in float32: a larger number would be infinite there
      Require(std::isfinite(f.state[j]) && std::fabs(f.state[j]) <= 1e30,
              "--state[" + std::to_string(j + 1) + "]", f.state[j],
              "must be a finite number within +-1e30");
      o[j] = f.state[j];
    }
    const std::size_t width = ObservationNames(policy.observation_set).size();
    Require(f.state.size() == width, "--state", f.state.size(),
            "must give " + std::to_string(width) + " values: the policy observes " +
                ToString(policy.observation_set));
    const std::vector<double> action = policy.Act(o);
    std::cout << "  action at [";
    for (int j = 0; j < o.size; ++j) std::cout << (j ? ", " : "") << f.state[j];
    std::cout << "]:";
    for (double a : action) std::cout << " " << std::setprecision(9) << a;
    std::cout << "\n  alpha = " << Fixed(action[0] * kRadToDeg, 2) << " deg ("
              << Fixed(action[0], 4) << " rad)";
    if (action.size() > 1) std::cout << ", thrust = " << Fixed(action[1], 1) << " N";
    std::cout << "\n";
  }
  return 0;
}

}  // namespace titanrl
