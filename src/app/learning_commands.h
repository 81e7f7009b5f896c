#pragma once
// The learning commands (train, evaluate, policy, constant-grid): registered on the CLI and run
// here, the only app file that includes libtorch (through rl/trainer.h).

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

namespace titanrl {

struct TrainFlags {
  std::string config_path = "configs/ddpg_landing.toml";
  std::string run_dir;  ///< default runs/<config stem>
  std::optional<long> seed, episodes, num_envs, threads;
  std::optional<double> budget_s;
  bool resume = false;
  std::string plot_format = "png";
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
  bool progress_line = true;           ///< the live progress line on a terminal's stderr
  /// Solve the config's demonstrations and write them here (a demonstration library), no training
  std::string write_demonstrations;
};
CLI::App* AddTrainCommand(CLI::App& app, TrainFlags& flags);
/// Trains; `interrupted` (when given) says whether SIGINT or SIGTERM stopped the training.
int RunTrain(const TrainFlags& flags, bool* interrupted = nullptr);
/// The directories a run's learners train in: the run directory itself for one, run/member1 ...
/// run/memberM for training.members = M > 1.
std::vector<std::string> TrainerDirs(const std::string& run_dir, long members);

struct PolicyFlags {
  std::string policy_path;
  std::vector<double> state;  ///< r km, ur km/s, ut km/s
};
CLI::App* AddPolicyCommand(CLI::App& app, PolicyFlags& flags);
int RunPolicy(const PolicyFlags& flags);

struct ConstantGridFlags {
  std::string config_path = "configs/ddpg_landing.toml";
  std::string out_dir;
  double alpha_step_deg = 5.0, thrust_step_n = 50.0;
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
};
CLI::App* AddConstantGridCommand(CLI::App& app, ConstantGridFlags& flags);
int RunConstantGrid(const ConstantGridFlags& flags);

struct EvaluateFlags {
  std::string policy_path;
  std::string baseline_path = "models/optimal_landing/solution.json";
  std::string config_path;  ///< default: the config stored in the policy's metadata
  std::string scenarios = "nominal,dispersed";
  std::string stress_levels;  ///< --stress-levels: the robustness curve's factors
  std::string contenders;     ///< comma-separated; default evaluation.contenders
  bool oracle = false, no_oracle = false;
  std::optional<long> episodes, threads;
  std::optional<long> seed;
  std::optional<double> target_km;  ///< --target-km: [target] enabled at this downrange
  std::string only_cases;           ///< comma-separated dispersed case numbers to fly (empty: all)
  std::string method;  ///< integrator of the flights (default: the config's integrator.method)
  std::string out_dir = "runs/evaluation";
  bool trajectories = false;
  std::string plot_format = "png";
  std::string command_line;
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
};
CLI::App* AddEvaluateCommand(CLI::App& app, EvaluateFlags& flags);
int RunEvaluate(const EvaluateFlags& flags);

}  // namespace titanrl
