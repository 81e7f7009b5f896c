#include "rl/training_options.h"

#include <cmath>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {
void Positive(double v, const std::string& field) {
  Require(std::isfinite(v) && v > 0.0, field, v, "must be finite and > 0");
}
void NonNegative(double v, const std::string& field) {
  Require(std::isfinite(v) && v >= 0.0, field, v, "must be finite and >= 0");
}
}  // namespace

void Validate(const DdpgOptions& o) {
  Require(o.hidden >= 1 && o.hidden <= 4096, "ddpg.hidden", o.hidden, "must be in [1, 4096]");
  Require(std::isfinite(o.discount) && o.discount > 0.0 && o.discount <= 1.0, "ddpg.discount",
          o.discount, "must be in (0, 1]");
  Require(std::isfinite(o.tau) && o.tau > 0.0 && o.tau <= 1.0, "ddpg.tau", o.tau,
          "must be in (0, 1]");
  Positive(o.actor_lr, "ddpg.actor_lr");
  Positive(o.critic_lr, "ddpg.critic_lr");
  Require(o.minibatch >= 1 && o.minibatch <= 65536, "ddpg.minibatch", o.minibatch,
          "must be in [1, 65536]");
  NonNegative(o.grad_clip_norm, "ddpg.grad_clip_norm");
  NonNegative(o.preactivation_penalty, "ddpg.preactivation_penalty");
  Require(o.policy_delay >= 1 && o.policy_delay <= 100, "ddpg.policy_delay", o.policy_delay,
          "must be in [1, 100]");
  NonNegative(o.target_noise, "ddpg.target_noise");
  NonNegative(o.target_noise_clip, "ddpg.target_noise_clip");
  Require(o.n_step >= 1 && o.n_step <= 100, "ddpg.n_step", o.n_step, "must be in [1, 100]");
  Require(o.actor_start_updates >= 0 && o.actor_start_updates <= 100000000,
          "ddpg.actor_start_updates", o.actor_start_updates, "must be in [0, 1e8]");
  Require(std::isfinite(o.smoothness_temporal_weight) && o.smoothness_temporal_weight >= 0.0 &&
              o.smoothness_temporal_weight <= 1e6,
          "ddpg.smoothness_temporal_weight", o.smoothness_temporal_weight, "must be in [0, 1e6]");
  Require(std::isfinite(o.smoothness_spatial_weight) && o.smoothness_spatial_weight >= 0.0 &&
              o.smoothness_spatial_weight <= 1e6,
          "ddpg.smoothness_spatial_weight", o.smoothness_spatial_weight, "must be in [0, 1e6]");
  Require(std::isfinite(o.smoothness_spatial_sigma) && o.smoothness_spatial_sigma > 0.0 &&
              o.smoothness_spatial_sigma <= 10.0,
          "ddpg.smoothness_spatial_sigma", o.smoothness_spatial_sigma, "must be in (0, 10]");
  Require(std::isfinite(o.policy_average_tau) && o.policy_average_tau >= 0.0 &&
              o.policy_average_tau <= 1.0,
          "ddpg.policy_average_tau", o.policy_average_tau, "must be in [0, 1]");
}

namespace {
const EnumTable<Algorithm> kAlgorithms = {{"ddpg", Algorithm::kDdpg}, {"td3", Algorithm::kTd3}};
const EnumTable<TrainingMode> kModes = {{"deterministic", TrainingMode::kDeterministic},
                                        {"concurrent", TrainingMode::kConcurrent}};
const EnumTable<DemonstrationHold> kHolds = {{"start", DemonstrationHold::kStart},
                                             {"mean", DemonstrationHold::kMean}};
const EnumTable<NoiseType> kNoiseTypes = {{"ornstein_uhlenbeck", NoiseType::kOrnsteinUhlenbeck},
                                          {"gaussian", NoiseType::kGaussian}};
}  // namespace

Algorithm ParseAlgorithm(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kAlgorithms);
}
std::string ToString(Algorithm algorithm) { return EnumName(algorithm, kAlgorithms); }

TrainingMode ParseTrainingMode(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kModes);
}
std::string ToString(TrainingMode mode) { return EnumName(mode, kModes); }

DemonstrationHold ParseDemonstrationHold(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kHolds);
}
std::string ToString(DemonstrationHold hold) { return EnumName(hold, kHolds); }

NoiseType ParseNoiseType(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kNoiseTypes);
}
std::string ToString(NoiseType type) { return EnumName(type, kNoiseTypes); }

void Validate(const NoiseOptions& o) {
  Require(std::isfinite(o.theta) && o.theta >= 0.0 && o.theta <= 1.0, "noise.theta", o.theta,
          "must be in [0, 1]");
  Require(std::isfinite(o.mean) && std::fabs(o.mean) <= 1.0, "noise.mean", o.mean,
          "must be in [-1, 1] (normalised action units)");
  NonNegative(o.sigma, "noise.sigma");
  Require(std::isfinite(o.sigma_decay) && o.sigma_decay >= 0.0 && o.sigma_decay < 1.0,
          "noise.sigma_decay", o.sigma_decay, "must be in [0, 1)");
  NonNegative(o.sigma_min, "noise.sigma_min");
  Require(o.sigma_min <= o.sigma, "noise.sigma_min", o.sigma_min, "must be <= noise.sigma");
}

namespace {

// training.expert_label_*
void ValidateExpertLabels(const TrainingOptions& o) {
  Require(o.expert_label_flights >= 0 && o.expert_label_flights <= 1000,
          "training.expert_label_flights", o.expert_label_flights, "must be in [0, 1000] (0: off)");
  Require(o.expert_label_flights == 0 || !o.demonstrations.empty(), "training.expert_label_flights",
          o.expert_label_flights,
          "needs training.demonstrations (the first is the plan the labels are solved from)");
  Require(o.expert_label_flights == 0 || o.mode == TrainingMode::kDeterministic,
          "training.expert_label_flights", o.expert_label_flights,
          "needs training.mode = \"deterministic\" (the labels join the agent between updates)");
  Require(std::isfinite(o.expert_label_min_altitude_km) && o.expert_label_min_altitude_km > 0.0 &&
              o.expert_label_min_altitude_km <= 1000.0,
          "training.expert_label_min_altitude_km", o.expert_label_min_altitude_km,
          "must be in (0, 1000] km");
  Require(std::isfinite(o.expert_label_max_altitude_km) &&
              o.expert_label_max_altitude_km >= o.expert_label_min_altitude_km &&
              o.expert_label_max_altitude_km <= 1000.0,
          "training.expert_label_max_altitude_km", o.expert_label_max_altitude_km,
          "must be in [expert_label_min_altitude_km, 1000] km");
  Require(o.expert_label_max_iterations >= 1 && o.expert_label_max_iterations <= 100000,
          "training.expert_label_max_iterations", o.expert_label_max_iterations,
          "must be in [1, 100000]");
  Require(o.expert_label_start_episode >= 0, "training.expert_label_start_episode",
          o.expert_label_start_episode, "must be >= 0 (0: from the first checkpoint)");
}

}  // namespace

void Validate(const TrainingOptions& o) {
  Require(o.max_episodes >= 1 && o.max_episodes <= 1000000000, "training.max_episodes",
          o.max_episodes, "must be in [1, 1e9]");
  Require(std::isfinite(o.stop_average_reward), "training.stop_average_reward",
          o.stop_average_reward, "must be finite");
  Require(o.average_window >= 1, "training.average_window", o.average_window, "must be >= 1");
  Require(std::isfinite(o.wall_budget_s) && o.wall_budget_s >= 0.0 && o.wall_budget_s <= 3.2e7,
          "training.wall_budget_s", o.wall_budget_s, "must be in [0, 3.2e7] s (a year; 0: none)");
  Require(o.checkpoint_every >= 1 && o.checkpoint_every <= 1000000000, "training.checkpoint_every",
          o.checkpoint_every, "must be in [1, 1e9]");
  Require(o.warmup_steps >= 0 && o.warmup_steps <= 1000000000, "training.warmup_steps",
          o.warmup_steps, "must be in [0, 1e9]");
  Require(
      std::isfinite(o.updates_per_step) && o.updates_per_step >= 0.0 && o.updates_per_step <= 64.0,
      "training.updates_per_step", o.updates_per_step, "must be in [0, 64]");
  Require(o.num_envs >= 1 && o.num_envs <= 4096, "training.num_envs", o.num_envs,
          "must be in [1, 4096]");
  // preallocated: 1e7 transitions of the landing task are about 0.5 GB
  Require(o.replay_capacity >= 1 && o.replay_capacity <= 10000000, "training.replay_capacity",
          o.replay_capacity, "must be in [1, 1e7]");
  Require(o.threads >= 1 && o.threads <= 256, "training.threads", o.threads, "must be in [1, 256]");
  Require(std::isfinite(o.dispersed_fraction) && o.dispersed_fraction >= 0.0 &&
              o.dispersed_fraction <= 1.0,
          "training.dispersed_fraction", o.dispersed_fraction, "must be in [0, 1]");
  Require(o.selection_cases >= 0 && o.selection_cases <= 10000, "training.selection_cases",
          o.selection_cases, "must be in [0, 10000]");
  Require(o.selection_tiebreak_cases >= 0 && o.selection_tiebreak_cases <= 10000,
          "training.selection_tiebreak_cases", o.selection_tiebreak_cases,
          "must be in [0, 10000] (0: off)");
  Require(o.selection_tiebreak_cases == 0 || o.selection_cases > 0,
          "training.selection_tiebreak_cases", o.selection_tiebreak_cases,
          "needs training.selection_cases > 0 (it breaks the ties of checkpoints that land them "
          "all)");
  Require(std::isfinite(o.revert_margin_flights) && o.revert_margin_flights >= 0.0 &&
              o.revert_margin_flights <= 10001.0,
          "training.revert_margin_flights", o.revert_margin_flights,
          "must be in [0, 10001] (0: off)");
  Require(o.revert_margin_flights == 0.0 || o.mode == TrainingMode::kDeterministic,
          "training.revert_margin_flights", o.revert_margin_flights,
          "needs training.mode = \"deterministic\" (the concurrent learner moves the agent "
          "while a checkpoint is judged)");
  Require(o.members >= 1 && o.members <= 64, "training.members", o.members, "must be in [1, 64]");
  Require(o.attempt_episodes >= 0 && o.attempt_episodes <= 1000000000, "training.attempt_episodes",
          o.attempt_episodes, "must be in [0, 1e9] (0: off)");
  Require(o.attempt_episodes == 0 || o.mode == TrainingMode::kDeterministic,
          "training.attempt_episodes", o.attempt_episodes,
          "needs training.mode = \"deterministic\" (an attempt starts between the learner's "
          "updates)");
  Require(o.attempt_episodes == 0 || o.revert_margin_flights == 0.0, "training.attempt_episodes",
          o.attempt_episodes,
          "cannot be used with training.revert_margin_flights (a new attempt would go back to "
          "the last one's best)");
  Require(o.behaviour_cloning_steps >= 0 && o.behaviour_cloning_steps <= 1000000,
          "training.behaviour_cloning_steps", o.behaviour_cloning_steps, "must be in [0, 1e6]");
  Require(o.behaviour_cloning_steps == 0 || !o.demonstrations.empty(),
          "training.behaviour_cloning_steps", o.behaviour_cloning_steps,
          "needs training.demonstrations");
  Require(o.demonstration_cases >= 0 && o.demonstration_cases <= 1000,
          "training.demonstration_cases", o.demonstration_cases, "must be in [0, 1000]");
  Require(o.demonstration_cases == 0 || !o.demonstrations.empty(), "training.demonstration_cases",
          o.demonstration_cases,
          "needs training.demonstrations (the first is the plan its cases are solved from)");
  Require(o.demonstration_max_iterations >= 1 && o.demonstration_max_iterations <= 100000,
          "training.demonstration_max_iterations", o.demonstration_max_iterations,
          "must be in [1, 100000]");
  NonNegative(o.demonstration_touchdown_margin_ms, "training.demonstration_touchdown_margin_ms");
  Require(o.demonstration_touchdown_margin_ms == 0.0 || o.demonstration_cases > 0 ||
              o.demonstration_replanning || o.expert_label_flights > 0,
          "training.demonstration_touchdown_margin_ms", o.demonstration_touchdown_margin_ms,
          "needs training.demonstration_cases > 0, demonstration_replanning or "
          "expert_label_flights > 0 (what it tightens)");
  Require(!o.demonstration_replanning || !o.demonstrations.empty(),
          "training.demonstration_replanning", o.demonstration_replanning ? "true" : "false",
          "needs training.demonstrations (the first is the plan it re-solves)");
  Positive(o.behaviour_cloning_lr, "training.behaviour_cloning_lr");
  Require(o.behaviour_cloning_minibatch >= 0 && o.behaviour_cloning_minibatch <= 10000000,
          "training.behaviour_cloning_minibatch", o.behaviour_cloning_minibatch,
          "must be in [0, 1e7]");
  NonNegative(o.behaviour_cloning_weight, "training.behaviour_cloning_weight");
  NonNegative(o.behaviour_cloning_half_life_updates,
              "training.behaviour_cloning_half_life_updates");
  Require(o.behaviour_cloning_weight == 0.0 || !o.demonstrations.empty(),
          "training.behaviour_cloning_weight", o.behaviour_cloning_weight,
          "needs training.demonstrations");
  Require(!o.behaviour_cloning_soft_only ||
              (o.behaviour_cloning_steps > 0 || o.behaviour_cloning_weight > 0.0),
          "training.behaviour_cloning_soft_only", "true",
          "needs behaviour_cloning_steps > 0 or behaviour_cloning_weight > 0 (what it filters)");
  Require(!o.demonstration_keep_feasible || o.demonstration_cases > 0 ||
              o.demonstration_touchdown_margin_ms > 0.0,
          "training.demonstration_keep_feasible", "true",
          "needs demonstration_cases > 0 or demonstration_touchdown_margin_ms > 0 (the solves it "
          "judges)");
  Require(o.demonstration_library.empty() || o.demonstration_cases > 0 ||
              o.demonstration_touchdown_margin_ms > 0.0,
          "training.demonstration_library", o.demonstration_library,
          "needs demonstration_cases > 0 or demonstration_touchdown_margin_ms > 0 (the solves it "
          "holds)");
  Require(o.demonstration_library.empty() || !o.demonstration_replanning,
          "training.demonstration_library", o.demonstration_library,
          "cannot be used with demonstration_replanning (re-plans solve along the flights)");
  ValidateExpertLabels(o);
}

}  // namespace titanrl
