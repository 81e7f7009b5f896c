#pragma once
// Options of the DDPG agent and its trainer, free of libtorch so that the configuration layer
// can read and validate them without the heavy headers. Defaults and their sources are listed
// in configs/ddpg_landing.toml.

#include <cstdint>
#include <string>
#include <vector>

namespace titanrl {

/// The actor-critic update: DDPG (Lillicrap et al. 2016), or TD3 (Fujimoto et al. 2018): twin
/// critics and the smaller of their targets, noise on the target action, and actor and target
/// updates every policy_delay critic updates.
enum class Algorithm { kDdpg, kTd3 };
Algorithm ParseAlgorithm(const std::string& text, const std::string& field);
std::string ToString(Algorithm algorithm);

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
  Algorithm algorithm = Algorithm::kDdpg;
  int policy_delay = 2;            ///< TD3: critic updates per actor and target update
  double target_noise = 0.2;       ///< TD3: std of the target action's noise (normalised action)
  double target_noise_clip = 0.5;  ///< TD3: the noise is clipped to +- this
  /// Transitions of the replay buffer sum this many rewards (n-step returns) and bootstrap
  /// from the state n steps later with discount^n
  int n_step = 1;
  /// The first this many updates train the critics only (their targets follow): a critic
  /// that has learnt the demonstrations' values does not pull a cloned actor off them
  long actor_start_updates = 0;
  /// Action smoothness (CAPS, Mysore et al. 2021), added to the actor loss: this weight x the
  /// mean squared change of the normalised action from a state to the next one stored with it
  double smoothness_temporal_weight = 0.0;
  /// ... and this weight x the mean squared change to a nearby state: the observation in the
  /// networks' scaled coordinates plus Gaussian noise of this standard deviation
  double smoothness_spatial_weight = 0.0;
  double smoothness_spatial_sigma = 0.05;
  /// > 0: the policy that the checkpoint-selection flights fly and that is exported is a
  /// Polyak average of the actor, average = (1 - x) average + x actor after every actor
  /// update (the exploring actor is unchanged); 0: the actor itself
  double policy_average_tau = 0.0;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("hidden", &hidden);
    a("discount", &discount);
    a("tau", &tau);
    a("actor_lr", &actor_lr);
    a("critic_lr", &critic_lr);
    a("minibatch", &minibatch);
    a("grad_clip_norm", &grad_clip_norm);
    a("preactivation_penalty", &preactivation_penalty);
    a("algorithm", &algorithm, ParseAlgorithm);
    a("policy_delay", &policy_delay);
    a("target_noise", &target_noise);
    a("target_noise_clip", &target_noise_clip);
    a("n_step", &n_step);
    a("actor_start_updates", &actor_start_updates);
    a("smoothness_temporal_weight", &smoothness_temporal_weight);
    a("smoothness_spatial_weight", &smoothness_spatial_weight);
    a("smoothness_spatial_sigma", &smoothness_spatial_sigma);
    a("policy_average_tau", &policy_average_tau);
  }
};
void Validate(const DdpgOptions& options);

enum class NoiseType { kOrnsteinUhlenbeck, kGaussian };
NoiseType ParseNoiseType(const std::string& text, const std::string& field);
std::string ToString(NoiseType type);

/// Exploration noise on the normalised action in [-1, 1].
struct NoiseOptions {
  NoiseType type = NoiseType::kOrnsteinUhlenbeck;
  double theta = 0.15;  ///< OU mean attraction (toolbox default)
  double mean = 0.0;
  double sigma = 0.3;         ///< initial standard deviation (toolbox default)
  double sigma_decay = 1e-5;  ///< per sample: sigma *= 1 - decay (the chapter's script)
  double sigma_min = 0.01;    ///< floor of sigma

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("type", &type, ParseNoiseType);
    a("theta", &theta);
    a("mean", &mean);
    a("sigma", &sigma);
    a("sigma_decay", &sigma_decay);
    a("sigma_min", &sigma_min);
  }
};
void Validate(const NoiseOptions& options);

/// How environment stepping and learning share the machine.
enum class TrainingMode {
  kDeterministic,  ///< one thread steps and learns in turn: a seed repeats a run exactly
  kConcurrent,     ///< a learner thread updates while the main thread steps the environments
                   ///< with a snapshot of the actor; faster on two cores, not repeatable
};
TrainingMode ParseTrainingMode(const std::string& text, const std::string& field);
std::string ToString(TrainingMode mode);

/// The controls a flown demonstration holds over each control interval of the environment.
enum class DemonstrationHold {
  kStart,  ///< the plan's at the interval's start
  kMean,   ///< their time-weighted mean over the interval, the flare from its predicted start
};
DemonstrationHold ParseDemonstrationHold(const std::string& text, const std::string& field);
std::string ToString(DemonstrationHold hold);

/// The trainer's loop, stop rules and bookkeeping.
struct TrainingOptions {
  long max_episodes = 5000;  ///< the chapter's MaxEpisodes
  bool stop_on_average_reward = false;
  double stop_average_reward = 595.0;  ///< the chapter's StopTrainingValue
  long average_window = 5;             ///< episodes in the average reward (toolbox default)
  double wall_budget_s = 0.0;          ///< stop after this much training time; 0 = none
  long checkpoint_every = 10;          ///< episodes between checkpoints
  long warmup_steps = 1000;            ///< transitions stored before the first update
  double updates_per_step = 1.0;       ///< gradient updates per environment step
  long num_envs = 1;                   ///< environments stepped together
  long replay_capacity = 1000000;      ///< transitions kept
  std::uint64_t seed = 1;              ///< fixes networks, noise, sampling and starts
  int threads = 1;                     ///< libtorch intra-op threads
  TrainingMode mode = TrainingMode::kDeterministic;
  /// Share of episodes flown on a dispersed case ([evaluation] ranges, the training stream of
  /// the seed); the others fly the nominal model
  double dispersed_fraction = 0.0;
  /// Checkpoints are judged on the nominal flight and this many dispersed cases of the
  /// selection stream (0: the nominal flight's return alone)
  long selection_cases = 0;
  /// > 0: a checkpoint that lands the nominal flight and every selection case softly also flies
  /// this many further cases of the selection stream, and its score gains their soft landings
  /// (the checkpoints that pass the selection cases are ranked on more flights; 0 = off)
  long selection_tiebreak_cases = 0;
  /// Also keeps every best policy as best_policy_episodeN.pt (benchmarks of time to threshold)
  bool keep_best_policies = false;
  /// > 0: a checkpoint whose selection score is more than this many flights below the best
  /// checkpoint's puts the agent (networks, targets and optimizer moments) back to the best
  /// checkpoint's; the replay, the noise and the case streams go on (0 = off; deterministic
  /// mode only)
  double revert_margin_flights = 0.0;
  /// > 0: every this many episodes a new attempt starts from the state before the first
  /// episode (the agent after behaviour cloning, the replay buffer holding the demonstrations
  /// only, fresh exploration noise); the random streams go on, and the best checkpoint is kept
  /// over all attempts (0 = off; deterministic mode only)
  long attempt_episodes = 0;
  /// Learners trained at once, one thread each: member k in run/memberK with its own seed
  /// (member 1 the run's), all judged on the run seed's selection cases; the run's
  /// best_policy.pt is the best member's (1: a single learner in the run directory itself)
  long members = 1;
  /// Optimal-control solutions (solution.json) flown open loop on the nominal model before the
  /// first episode: their transitions seed the replay buffer, and the actor is first fitted to
  /// their actions by this many full-batch Adam steps (behaviour cloning; 0 = none)
  std::vector<std::string> demonstrations;
  /// Also this many dispersed cases (the demonstration stream of the run's seed), each case's
  /// own optimum (its dispersions known) solved from the first demonstration's plan and flown
  /// open loop in the case's model: demonstrations of the glide in other atmospheres
  long demonstration_cases = 0;
  /// IPOPT iterations of each such solve (no wall limit: a run repeats, resume included)
  long demonstration_max_iterations = 300;
  /// Those solves, and the first demonstration re-solved from its own plan, land this much
  /// below the plan's touchdown limits (both speeds, m/s), so that their flights, and a policy
  /// that imitates them, stay soft in spite of small errors
  double demonstration_touchdown_margin_ms = 0.0;
  /// Also keep a solve that stopped at demonstration_max_iterations where the point it reports
  /// lands and meets every constraint (ReplanAdoption::kFeasible: a soft landing inside the
  /// margin, not proven optimal); otherwise such a case is left out
  bool demonstration_keep_feasible = false;
  /// Fly the first demonstration and the cases closed loop: their plans re-solved from the
  /// flight's state with the model they fly in at the [guidance] re-plan points (its interval,
  /// altitudes, iterations and grid fitting; no wall limit, so that runs repeat), a converged
  /// re-plan flown on
  bool demonstration_replanning = false;
  /// What a flown demonstration holds over an interval: the plan's controls at its start (the
  /// plan's switches and its flare fall late by up to an interval), or their mean over it
  DemonstrationHold demonstration_hold = DemonstrationHold::kStart;
  /// A file of these solves, written by `titanrl train --write-demonstrations FILE` for this
  /// config (its key says for which): read instead of solving, so that a run starts at once.
  /// Its cases are those of the demonstration stream of the seed that wrote it ("": solve them
  /// in the run, from the run's seed)
  std::string demonstration_library;
  long behaviour_cloning_steps = 0;
  double behaviour_cloning_lr = 1e-3;
  /// Rows per cloning step, drawn from the demonstrations (0: all of them, full batch)
  long behaviour_cloning_minibatch = 0;
  /// Weight of the demonstrations' behaviour-cloning term in every actor update (0 = none)
  double behaviour_cloning_weight = 0.0;
  /// The weight halves every this many gradient updates (0 = constant)
  double behaviour_cloning_half_life_updates = 0.0;
  /// Clone only the demonstrations whose flights land softly (the replay keeps them all)
  bool behaviour_cloning_soft_only = false;
  /// > 0: each checkpoint also flies this many cases of the label stream with the
  /// deterministic policy down to an altitude drawn in [expert_label_min_altitude_km,
  /// expert_label_max_altitude_km], solves the case's optimum from the state it reached there
  /// (the case's own model, from the first demonstration's plan, to the margin's limits) and
  /// flies that plan to the ground: its transitions go into the replay buffer and, where that
  /// flight lands softly, its observations and actions join the demonstrations the cloning
  /// term holds the actor to (expert labels on the states the policy visits, as DAgger; 0 =
  /// off; deterministic mode)
  long expert_label_flights = 0;
  double expert_label_min_altitude_km = 1.0;
  double expert_label_max_altitude_km = 30.0;
  /// IPOPT iterations of each label's solve (a solve that stops there is judged as the
  /// demonstration cases' are)
  long expert_label_max_iterations = 60;
  /// The labels start at the first periodic checkpoint after this many episodes (the learner's
  /// own; 0: at the first): what a run learns before then is the run without labels
  long expert_label_start_episode = 0;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("max_episodes", &max_episodes);
    a("stop_on_average_reward", &stop_on_average_reward);
    a("stop_average_reward", &stop_average_reward);
    a("average_window", &average_window);
    a("wall_budget_s", &wall_budget_s);
    a("checkpoint_every", &checkpoint_every);
    a("warmup_steps", &warmup_steps);
    a("updates_per_step", &updates_per_step);
    a("num_envs", &num_envs);
    a("replay_capacity", &replay_capacity);
    a("seed", &seed);
    a("threads", &threads);
    a("mode", &mode, ParseTrainingMode);
    a("dispersed_fraction", &dispersed_fraction);
    a("selection_cases", &selection_cases);
    a("selection_tiebreak_cases", &selection_tiebreak_cases);
    a("keep_best_policies", &keep_best_policies);
    a("revert_margin_flights", &revert_margin_flights);
    a("attempt_episodes", &attempt_episodes);
    a("members", &members);
    a("demonstrations", &demonstrations);
    a("demonstration_cases", &demonstration_cases);
    a("demonstration_max_iterations", &demonstration_max_iterations);
    a("demonstration_touchdown_margin_ms", &demonstration_touchdown_margin_ms);
    a("demonstration_keep_feasible", &demonstration_keep_feasible);
    a("demonstration_replanning", &demonstration_replanning);
    a("demonstration_hold", &demonstration_hold, ParseDemonstrationHold);
    a("demonstration_library", &demonstration_library);
    a("behaviour_cloning_steps", &behaviour_cloning_steps);
    a("behaviour_cloning_lr", &behaviour_cloning_lr);
    a("behaviour_cloning_minibatch", &behaviour_cloning_minibatch);
    a("behaviour_cloning_weight", &behaviour_cloning_weight);
    a("behaviour_cloning_half_life_updates", &behaviour_cloning_half_life_updates);
    a("behaviour_cloning_soft_only", &behaviour_cloning_soft_only);
    a("expert_label_flights", &expert_label_flights);
    a("expert_label_min_altitude_km", &expert_label_min_altitude_km);
    a("expert_label_max_altitude_km", &expert_label_max_altitude_km);
    a("expert_label_max_iterations", &expert_label_max_iterations);
    a("expert_label_start_episode", &expert_label_start_episode);
  }
};
void Validate(const TrainingOptions& options);

}  // namespace titanrl
