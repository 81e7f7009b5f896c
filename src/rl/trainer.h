#pragma once
// The DDPG trainer of chapter 15.7 as a command-line tool's engine: N landing environments
// stepped together feed a replay buffer; the agent learns after a warm-up; every episode is
// a row of metrics.csv; checkpoints (everything needed to continue exactly) and the exported
// TorchScript policy are written atomically every K episodes and at the end.
//
// Episodes run in rounds of num_envs environments that start together; checkpoints and stop
// rules act between rounds, so a run stopped by its episode limit and resumed repeats an
// uninterrupted run exactly (deterministic mode, one thread, same seed). A stop requested by a
// signal ends the current round early: its unfinished episodes are dropped, the learning done
// in them is kept.
//
// In the concurrent mode a learner thread makes the gradient updates while the calling thread
// steps the environments with a copy of the actor refreshed after every update; the updates
// still follow updates_per_step (the stepping waits when the learner falls behind), and the
// checkpoint-selection flights fly a copy of the actor while the learner goes on. Which
// minibatch meets which weights then depends on thread timing: runs do not repeat exactly.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "rl/ddpg.h"
#include "rl/lander_env.h"
#include "rl/training_options.h"
#include "sim/dispersions.h"

namespace titanrl {

/// A plan as a demonstration flies it: its time schedule, except that a flare that the plan
/// starts at an altitude (the default problem's last segment) starts when the flight reaches
/// that altitude.
struct DemonstrationPlan {
  ControlSchedule schedule;
  double flare_altitude_km = -1.0;  ///< < 0: the schedule alone
};

/// Re-solves a demonstration's plan from the environment's time, state [h km, ur km/s, ut km/s]
/// and propellant left (kg): the plan to fly on, or none to keep flying the current one.
using DemonstrationReplanner = std::function<std::optional<DemonstrationPlan>(
    double t_s, const State& x, double propellant_left_kg)>;

/// An optimal-control plan flown as a demonstration: open loop, or closed loop when it has a
/// re-planner (re-planned every replan_interval_s above the first of replan_altitudes_km, then
/// as the altitude falls through each of them, until the flare).
struct Demonstration {
  DemonstrationPlan plan;
  /// The case it is flown in (its model and start); none: the nominal case
  std::optional<FlightCase> flight_case;
  /// Makes a fresh re-planner for each flight of the demonstration; empty: open loop
  std::function<DemonstrationReplanner()> replanner;
  double replan_interval_s = 1000.0;
  std::vector<double> replan_altitudes_km;  ///< descending
};

/// Solves a case's landing from a flight's time, state [h km, ur km/s, ut km/s] and propellant
/// left (kg) with the case's model: the plan to fly from there to the ground, or none where no
/// usable solve came.
using ExpertPlanner = std::function<std::optional<DemonstrationPlan>(
    const std::shared_ptr<const FlightModel>& model, double t_s, const State& x,
    double propellant_left_kg)>;

/// Everything a trainer needs.
struct TrainerSetup {
  std::shared_ptr<const FlightModel> model;
  IntegratorOptions integrator;
  LanderEnvOptions environment;
  DdpgOptions ddpg;
  NoiseOptions noise;
  TrainingOptions training;
  /// The dispersion ranges (the config's [evaluation] ones), the nominal case and the density
  /// interpolation: what dispersed episodes and checkpoint selection fly
  DispersionOptions dispersions;
  FlightCase nominal_case;
  DensityInterpolation density_interpolation = DensityInterpolation::kLogLinear;
  /// The plans of training.demonstrations (same order)
  std::vector<Demonstration> demonstrations;
  /// What labels the states of training.expert_label_flights (needed when they are on)
  ExpertPlanner expert_planner;
  /// Wall time spent preparing a fresh run before the trainer (solving demonstration cases):
  /// counted as training time, so that wall budgets and times to threshold include it
  double preparation_wall_s = 0.0;
  /// The seed whose selection stream the checkpoints are judged on (none: training.seed): a
  /// run's members share the run seed's, so that their scores compare
  std::optional<std::uint64_t> selection_seed;
  std::string config_toml;    ///< the full config, stored in checkpoints and compared on resume
  std::string config_source;  ///< where the config came from (for metadata)
  std::string run_dir;
  std::string log_prefix;  ///< before each log line of the trainer ("member 2 " of a run's members)
  bool plots = true;       ///< draw training_curve.png at each checkpoint
};

/// One row of metrics.csv.
struct EpisodeMetrics {
  long episode = 0;      ///< 1-based
  long steps = 0;        ///< environment steps of this episode
  long total_steps = 0;  ///< environment steps so far, all environments
  long total_updates = 0;
  double reward = 0.0;
  double average_reward = 0.0;  ///< over the last average_window episodes
  double q0 = 0.0;              ///< critic's value of the initial observation under the actor
  std::string outcome;
  double touchdown_vertical_ms = 0.0, touchdown_horizontal_ms = 0.0, touchdown_speed_ms = 0.0;
  double flight_time_s = 0.0;
  double mean_heating_rate = 0.0;              ///< heat integral / flight time
  double actor_loss = 0.0, critic_loss = 0.0;  ///< means over the round's updates
  double noise_sigma = 0.0;
  double updates_per_s = 0.0, env_steps_per_s = 0.0;  ///< over the round
  double wall_s = 0.0;  ///< training time so far (all sessions of the run)
};
std::string MetricsCsvHeader();
std::string MetricsCsvRow(const EpisodeMetrics& m);

enum class StopReason { kNone, kMaxEpisodes, kAverageReward, kWallBudget, kInterrupted };
std::string ToString(StopReason reason);

/// A deterministic episode of the current policy.
struct RolloutResult {
  EpisodeEnd end = EpisodeEnd::kNone;
  double reward = 0.0;
  long steps = 0;
  double flight_time_s = 0.0;
  double touchdown_vertical_ms = 0.0, touchdown_horizontal_ms = 0.0;
  double heat_load = 0.0;
  bool soft = false;  ///< touchdown within the environment's speed limits
};

/// The deterministic policy on the checkpoint-selection cases (the nominal flight first).
struct SelectionResult {
  RolloutResult nominal;
  long cases = 0;                                  ///< dispersed selection cases flown
  long successes = 0;                              ///< soft touchdowns among them
  double mean_return = 0.0, mean_heat_load = 0.0;  ///< over the dispersed cases
  /// training.selection_tiebreak_cases flown (0 unless the nominal flight and every selection
  /// case landed softly) and the soft landings among them
  long tiebreak_cases = 0, tiebreak_successes = 0;
  /// What checkpoints are ranked by: the nominal return without selection cases; with them,
  /// cases + 1 for a soft nominal landing (it comes first), plus the soft dispersed landings,
  /// plus the soft tie-break landings, plus the mean return over the nominal and selection
  /// flights / 1000 (the last tie-break: returns lie within +-1000)
  double score = 0.0;
};

/// Progress after each episode: the metrics row and the estimated remaining seconds.
using ProgressCallback = std::function<void(const EpisodeMetrics&, double remaining_s)>;

class Trainer {
 public:
  explicit Trainer(TrainerSetup setup);
  ~Trainer();

  /// Loads run_dir/checkpoint.pt (InputError when missing, corrupt or made by another
  /// config) and truncates metrics.csv to its episodes.
  void Resume();
  /// Trains until a stop rule holds or *interrupt becomes true; checkpoints at the end.
  StopReason Train(const std::atomic<bool>* interrupt, const ProgressCallback& progress);
  /// The transitions stored so far (what the updates sample).
  const ReplayBuffer& replay() const { return *replay_; }

  /// Checkpoint, policy.pt and the training curve; first a deterministic evaluation flight
  /// whose return, if the best so far, also exports best_policy.pt (see evaluations.csv).
  /// `periodic` (the training loop's checkpoints every training.checkpoint_every episodes, not
  /// the one at a stop) also flies the expert labels (training.expert_label_flights), so that
  /// where a run stops does not change what it learns.
  void SaveCheckpoint(bool periodic = false);
  void ExportPolicy(const std::string& path);
  /// Flies the deterministic policy from the nominal start (no spreads, no noise).
  RolloutResult Rollout(TrajectoryObserver* observer = nullptr);
  /// Flies the nominal case and the selection cases (training.selection_cases, drawn once from
  /// the seed's selection stream) with the deterministic policy.
  SelectionResult EvaluateForSelection();
  /// The simulator of the last rollout (its integrals, peaks and final state).
  const Simulator& rollout_simulator() const { return eval_env_->simulator(); }

  long episodes() const { return episodes_; }
  std::uint64_t seed() const { return setup_.training.seed; }
  const std::string& run_dir() const { return setup_.run_dir; }
  long total_steps() const { return total_steps_; }
  long total_updates() const { return total_updates_.load(); }
  double wall_s() const;
  const std::vector<EpisodeMetrics>& history() const { return history_; }
  /// The flight case episode `episode` (1-based) flew: nominal unless dispersed training drew
  /// it (valid for the episodes of this session).
  const std::vector<FlightCase>& episode_cases() const { return episode_cases_; }
  std::string checkpoint_path() const { return setup_.run_dir + "/checkpoint.pt"; }
  std::string policy_path() const { return setup_.run_dir + "/policy.pt"; }
  std::string metrics_path() const { return setup_.run_dir + "/metrics.csv"; }
  std::string best_policy_path() const { return setup_.run_dir + "/best_policy.pt"; }
  /// The selection score of best_policy.pt (SelectionResult::score) and its episode.
  double best_return() const { return best_return_; }
  long best_episode() const { return best_episode_; }
  /// The last checkpoint's selection flights of this session (none before its first).
  const std::optional<SelectionResult>& last_selection() const { return last_selection_; }
  /// Checkpoints that put the agent back to the best one (training.revert_margin_flights).
  long reverts() const { return reverts_; }
  /// Attempts made so far, the first included (training.attempt_episodes).
  long attempts() const { return attempts_; }
  /// Expert-label flights flown so far, and those whose plans landed softly and were cloned
  /// (training.expert_label_flights).
  long expert_label_flights() const { return label_flights_; }
  long expert_labels_cloned() const { return labels_cloned_; }
  /// The JSON metadata stored in exported policies.
  std::string PolicyMetadata() const;

 private:
  void RunRound(long count, const std::atomic<bool>* interrupt, const ProgressCallback& progress,
                bool* interrupted);
  /// Flies the demonstrations: their observations and normalised actions (for the agent's
  /// behaviour-cloning term); `seed_replay` (before the first episode) also stores their
  /// transitions in the replay buffer, `clone` fits the actor to them.
  void LearnFromDemonstrations(bool seed_replay, bool clone);
  /// A fresh agent whose initial weights are drawn after seeding libtorch with `seed`.
  std::unique_ptr<DdpgAgent> MakeAgent(std::uint64_t seed) const;
  /// Flies demonstration d (its plan, re-planned where it has a re-planner; a case in its model
  /// from `models`), appending its observations and normalised actions; returns whether it
  /// landed softly.
  bool FlyDemonstration(std::size_t d, bool seed_replay, CaseModels& models,
                        std::vector<float>* observations, std::vector<float>* actions);
  /// Flies demo's plan (re-planned where it has a re-planner) in `env` from observation o to the
  /// end of the flight; `seed_replay` stores its transitions (environment 0's n-step queue),
  /// and its observations and normalised actions are appended.
  StepResult FlyPlan(const Demonstration& demo, LanderEnv& env, Observation o, bool seed_replay,
                     std::vector<float>* observations, std::vector<float>* actions);
  /// Fits the actor to demonstration actions y at observations x (training.behaviour_cloning_*).
  void CloneActor(const torch::Tensor& x, const torch::Tensor& y);
  /// Hands the demonstrations' rows and the expert labels' to the agent's cloning term.
  void HoldToDemonstrations();
  /// training.expert_label_flights: flies them with the deterministic policy, solves each from
  /// its hand-over state and stores the plan's flight (replay and cloning rows).
  void FlyExpertLabels();
  /// The expert labels' rows and stream in a checkpoint, and back.
  void WriteExpertLabels(torch::serialize::OutputArchive& a) const;
  void ReadExpertLabels(torch::serialize::InputArchive& a, const std::string& path);
  /// Resets environment i for a new episode: a dispersed case or the nominal start.
  Observation ResetEpisode(long i);
  /// Stores a transition of environment i through its n-step queue; `end` flushes the queue.
  void Store(long i, const float* observation, const float* action, float reward,
             const float* next_observation, bool terminal, bool end);
  /// One gradient update from the replay buffer.
  UpdateStats UpdateOnce();
  /// Makes the updates that `steps` new environment steps earn (inline, or by the learner).
  /// Sums of the losses of a round's updates (the actor's over the updates that moved it).
  struct LossTotals {
    double critic = 0.0, actor = 0.0;
    long critic_updates = 0, actor_updates = 0;
    void Add(const UpdateStats& stats);
    /// Adds `other` and clears it.
    void Take(LossTotals& other);
  };
  void EarnUpdates(long steps, LossTotals* losses);
  void StartLearner();
  void StopLearner();
  void LearnerLoop();
  /// The actor the environments and the selection flights use: the agent's own in the
  /// deterministic mode, a copy in the concurrent mode.
  Actor& ActingActor();
  /// The concurrent mode's learner thread and what it shares with the stepping thread.
  struct Learner {
    std::thread thread;
    std::mutex mutex;  ///< guards the fields below and update_credit_
    std::condition_variable wake;
    bool stop = false;
    std::exception_ptr error;
    LossTotals losses;        ///< of the updates since the stepping thread last took them
    std::mutex agent_mutex;   ///< held by an update; by the stepping thread to read the agent
    std::mutex replay_mutex;  ///< Add and Sample
    std::mutex acting_mutex;  ///< the acting copy of the actor
  };
  std::unique_ptr<Learner> learner_;
  Actor acting_actor_{nullptr}, selection_actor_{nullptr};
  torch::Tensor acting_flat_, selection_flat_;
  /// Flies the deterministic actor in each env from its case's start to the end, in lockstep.
  std::vector<RolloutResult> FlyDeterministic(Actor& actor,
                                              std::vector<std::unique_ptr<LanderEnv>>& envs,
                                              const std::vector<FlightCase>& cases);
  SelectionResult EvaluateForSelection(Actor& actor);
  RolloutResult RolloutWith(Actor& actor, TrajectoryObserver* observer);
  /// Flies `actor` deterministically in `env` from observation *o until the flight ends or its
  /// altitude falls to stop_altitude_km (-inf: to the end); *o becomes the last observation and
  /// the rewards add to *reward. Returns the last step (its end kNone where the altitude
  /// stopped it, and where no step was flown).
  StepResult FlyActor(Actor& actor, LanderEnv& env, Observation* o, double stop_altitude_km,
                      double* reward, TrajectoryObserver* observer = nullptr);
  /// The agent's networks, targets and optimizer moments as bytes, and back.
  std::string AgentSnapshot() const;
  void RestoreAgent(const std::string& snapshot);
  /// After a checkpoint's judgement `score`: keeps the agent as the best one's, or puts it back
  /// to the best one's (training.revert_margin_flights).
  void KeepOrRevert(bool best, double score);
  /// training.attempt_episodes: whether the current attempt has flown its episodes; a new
  /// attempt: a fresh agent (its weights seeded from the run's stream, cloned from the
  /// demonstrations), the replay buffer as it was before the first episode, fresh noise.
  bool AttemptDue() const;
  void StartAttempt();
  /// The best agent and the attempts' start in a checkpoint, and back (checked on reading).
  void WriteSnapshots(torch::serialize::OutputArchive& a) const;
  void ReadSnapshots(torch::serialize::InputArchive& a, const std::string& path);
  void AppendMetrics(const EpisodeMetrics& m);
  void WriteTrainingCurve();
  double Q0(const Observation& observation);

  TrainerSetup setup_;
  std::vector<std::unique_ptr<LanderEnv>> envs_;
  std::unique_ptr<LanderEnv> eval_env_;
  int observations_ = 3;  ///< observation width
  std::unique_ptr<CaseModels> case_models_;
  std::mt19937_64 case_rng_;   ///< the training stream of dispersed cases
  std::mt19937_64 label_rng_;  ///< the label stream: expert-label cases and hand-over altitudes
  /// The flown demonstrations' observations and normalised actions, and the expert labels'
  std::vector<float> demo_observations_, demo_actions_, label_observations_, label_actions_;
  long label_flights_ = 0, labels_cloned_ = 0;  ///< expert-label flights flown, and cloned
  std::vector<FlightCase> episode_cases_, selection_cases_, tiebreak_cases_;
  std::vector<std::shared_ptr<const FlightModel>> selection_models_, tiebreak_models_;
  std::vector<std::unique_ptr<LanderEnv>> selection_envs_, tiebreak_envs_;
  std::vector<NStepQueue> pending_;  ///< n-step queues, one per environment
  std::unique_ptr<DdpgAgent> agent_;
  std::unique_ptr<ReplayBuffer> replay_;
  std::vector<OrnsteinUhlenbeck> noise_;
  std::mt19937_64 rng_;
  torch::Generator sample_generator_;
  long episodes_ = 0, total_steps_ = 0;
  std::atomic<long> total_updates_{0};
  double update_credit_ = 0.0;
  double wall_before_s_ = 0.0;  ///< training time of earlier sessions of this run
  std::chrono::steady_clock::time_point session_start_;
  std::vector<EpisodeMetrics> history_;
  double best_return_ = -std::numeric_limits<double>::infinity();
  long best_episode_ = -1;
  std::optional<SelectionResult> last_selection_;
  long evaluated_updates_ = -1;  ///< the weights last evaluated (by update count)
  std::string best_agent_;       ///< AgentSnapshot of the best checkpoint (revert_margin_flights)
  long reverts_ = 0;
  /// training.attempt_episodes: the replay buffer before the first episode, and where the
  /// current attempt started
  std::string attempt_start_;
  long attempts_ = 1, attempt_first_episode_ = 0, attempt_first_update_ = 0;
};

/// Throws InputError naming the first key whose value differs between a checkpoint's
/// effective config `saved` and the config `now`, except the keys that do not change what is
/// learned (stop rules, checkpoint_every, threads, mode, [simulation], [optimal_control] and
/// the evaluation's count, seed and threads). Numbers compare by the double they read as, so
/// a config written with more digits resumes.
void RequireSameConfig(const std::string& saved, const std::string& now, const std::string& path);

/// Loads and checks a checkpoint file without a trainer (tests, tools): returns its episodes.
long InspectCheckpoint(const std::string& path);

}  // namespace titanrl
