#pragma once
// The learning commands (train, evaluate, policy): registered on the CLI here, implemented in
// learning_commands.cpp and evaluate.cpp, the only app files that include libtorch.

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
};
CLI::App* AddTrainCommand(CLI::App& app, TrainFlags& flags);
int RunTrain(const TrainFlags& flags);

struct PolicyFlags {
  std::string policy_path;
  std::vector<double> state;  ///< r km, ur km/s, ut km/s
};
CLI::App* AddPolicyCommand(CLI::App& app, PolicyFlags& flags);
int RunPolicy(const PolicyFlags& flags);

}  // namespace titanrl
