#pragma once
// Options of the DDPG agent and its trainer, free of libtorch so that the configuration layer
// can read and validate them without the heavy headers. Defaults and their sources are listed
// in configs/ddpg_landing.toml.

#include <cstdint>
#include <string>

namespace titanrl {

/// Agent hyper-parameters (defaults: the chapter's toolbox defaults and the DDPG paper).
struct DdpgOptions {
  int hidden = 128;             ///< units per hidden layer (Figures 15.10-15.11)
  double discount = 0.99;       ///< toolbox default
  double tau = 1e-3;            ///< target smoothing factor, toolbox default
  double actor_lr = 1e-4;       ///< DDPG paper
  double critic_lr = 1e-3;      ///< DDPG paper
  int minibatch = 64;           ///< toolbox default
  double grad_clip_norm = 0.0;  ///< 0 = no clipping
  /// Actor loss + this x mean(pre-tanh output^2): keeps the actor out of tanh saturation,
  /// where its gradient vanishes and it can no longer leave a corner of the action box
  double preactivation_penalty = 0.0;
};
void Validate(const DdpgOptions& options);

enum class NoiseType { kOrnsteinUhlenbeck, kGaussian };
NoiseType ParseNoiseType(const std::string& text, const std::string& field);
std::string ToString(NoiseType type);

/// Exploration noise on the normalised action in [-1, 1].
struct NoiseOptions {
  NoiseType type = NoiseType::kOrnsteinUhlenbeck;
  double theta = 0.15;        ///< OU mean attraction (toolbox default)
  double mean = 0.0;
  double sigma = 0.3;         ///< initial standard deviation (toolbox default)
  double sigma_decay = 1e-5;  ///< per sample: sigma *= 1 - decay (the chapter's script)
  double sigma_min = 0.01;    ///< floor of sigma
};
void Validate(const NoiseOptions& options);

/// The trainer's loop, stop rules and bookkeeping.
struct TrainingOptions {
  long max_episodes = 5000;           ///< the chapter's MaxEpisodes
  bool stop_on_average_reward = false;
  double stop_average_reward = 595.0; ///< the chapter's StopTrainingValue
  long average_window = 5;            ///< episodes in the average reward (toolbox default)
  double wall_budget_s = 0.0;         ///< stop after this much training time; 0 = none
  long checkpoint_every = 10;         ///< episodes between checkpoints
  long warmup_steps = 1000;           ///< transitions stored before the first update
  double updates_per_step = 1.0;      ///< gradient updates per environment step
  long num_envs = 1;                  ///< environments stepped together
  long replay_capacity = 1000000;     ///< transitions kept
  std::uint64_t seed = 1;             ///< fixes networks, noise, sampling and starts
  int threads = 1;                    ///< libtorch intra-op threads
};
void Validate(const TrainingOptions& options);

}  // namespace titanrl
