#pragma once
// DDPG (Lillicrap et al. 2016) pieces in libtorch: a replay buffer preallocated as contiguous
// tensors, Ornstein-Uhlenbeck exploration noise with the chapter's decaying standard
// deviation, and the actor-critic update with target networks and soft updates. Actions
// inside the agent are normalised to [-1, 1]; the actor maps them to physical units.

#include <torch/torch.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "rl/networks.h"
#include "rl/training_options.h"

namespace titanrl {

/// A minibatch of transitions.
struct Batch {
  torch::Tensor observation, action, reward, next_observation, done;
  /// Per-transition bootstrap factor (discount^n of an n-step transition); undefined for
  /// one-step transitions, which bootstrap with DdpgOptions::discount
  torch::Tensor discount;
};

/// Fixed-capacity ring of transitions in contiguous tensors; with `discounts`, each transition
/// also stores its bootstrap factor (n-step returns).
class ReplayBuffer {
 public:
  ReplayBuffer(std::int64_t capacity, int observations, int actions, bool discounts = false);
  void Add(const float* observation, const float* action, float reward,
           const float* next_observation, bool done, float discount = 0.0f);
  std::int64_t size() const { return size_; }
  std::int64_t capacity() const { return capacity_; }
  /// Uniform sample with replacement.
  Batch Sample(std::int64_t count, torch::Generator& generator) const;
  /// Writes the filled rows only (copies: a view would save the whole preallocated storage).
  void Save(torch::serialize::OutputArchive& archive) const;
  void Load(torch::serialize::InputArchive& archive);

 private:
  std::int64_t capacity_, size_ = 0, next_ = 0;
  torch::Tensor observation_, action_, reward_, next_observation_, done_, discount_;
};

/// The n-step transitions of one environment (ddpg.n_step): holds the newest n steps and writes
/// the oldest to a buffer as the return r_0 + g r_1 + ... + g^(n-1) r_(n-1), the observation n
/// steps on and the bootstrap factor g^n; at an episode's end the rest are written with what
/// remains of it (m < n rewards, g^m). n = 1 writes every step as it comes, factor g.
class NStepQueue {
 public:
  NStepQueue(int n, double discount, int observations, int actions)
      : n_(n), discount_(discount), observations_(observations), actions_(actions) {}
  /// Adds one step; `end` (the episode's last step) writes all that is held.
  void Push(ReplayBuffer& buffer, const float* observation, const float* action, float reward,
            const float* next_observation, bool terminal, bool end);
  /// Drops what is held (a new episode).
  void Clear() { held_.clear(); }

 private:
  struct Step {
    std::vector<float> observation, action;
    float reward;
  };
  int n_;
  double discount_;
  int observations_, actions_;
  std::vector<Step> held_;
};

/// Ornstein-Uhlenbeck noise on normalised actions: dx = theta (mu - x) + sigma N(0, 1), with
/// sigma decaying by (1 - decay) per sample down to a floor.
struct OrnsteinUhlenbeck {
  double theta = 0.15, mean = 0.0, sigma = 0.3, sigma_decay = 1e-5, sigma_min = 0.001;
  std::vector<double> state;
  void Reset(std::size_t size) { state.assign(size, mean); }
  std::vector<double> Sample(std::mt19937_64& rng);
};

/// Moves `parameters` into one contiguous float buffer, which it returns: each parameter
/// becomes a view of its slice (same tensor object, so the modules that own them see no
/// change). Optimizer steps and soft updates then cost a few calls on one tensor instead of
/// a few calls per parameter, which for the chapter's small networks is most of their cost.
torch::Tensor FlattenParameters(const std::vector<torch::Tensor>& parameters);

/// Adam (Kingma & Ba) over a parameter list flattened into one buffer (FlattenParameters):
/// the same arithmetic as torch::optim::Adam (bias-corrected, eps outside the square root)
/// in eight tensor calls per step. Gradients are read from a flat buffer of the same layout,
/// which callers can write directly (gradient_views()).
class FusedAdam {
 public:
  FusedAdam(std::vector<torch::Tensor> parameters, double lr, double beta1 = 0.9,
            double beta2 = 0.999, double eps = 1e-8);
  void zero_grad();
  /// One step with the parameters' autograd gradients.
  void step();
  /// One step with explicitly computed gradients (one per parameter, same shapes).
  void step(const std::vector<torch::Tensor>& grads);
  /// One step with the gradients already in gradient_views().
  void StepWithGradientBuffer();
  /// Views of the flat gradient buffer, one per parameter, in order and shape.
  std::vector<torch::Tensor>& gradient_views() { return grad_views_; }
  /// The flat parameter buffer (the parameters are views of it).
  const torch::Tensor& flat_parameters() const { return flat_; }
  std::int64_t steps() const { return step_; }
  void Save(torch::serialize::OutputArchive& archive, const std::string& prefix) const;
  void Load(torch::serialize::InputArchive& archive, const std::string& prefix);

 private:
  std::vector<torch::Tensor> params_, m_, v_, grad_views_;  // views of the flat buffers
  torch::Tensor flat_, flat_m_, flat_v_, flat_grad_, denom_;
  double lr_, beta1_, beta2_, eps_;
  std::int64_t step_ = 0;
};

struct UpdateStats {
  double critic_loss = 0.0, actor_loss = 0.0;
  bool actor_updated = false;  ///< TD3 updates the actor every policy_delay updates only
};

/// Scales gradients to a total norm of at most max_norm (no-op for max_norm <= 0), as
/// torch::nn::utils::clip_grad_norm_.
void ClipGradients(std::vector<torch::Tensor>& grads, double max_norm);

class DdpgAgent {
 public:
  DdpgAgent(int observations, int actions, const PolicyScaling& scaling, DdpgOptions options);
  /// One gradient step of critic and actor, then soft target updates. The gradients are
  /// written out by hand (the networks are three small layers each): the same arithmetic as
  /// autograd without its graph bookkeeping, which dominates at these sizes.
  /// TD3: both critics step; the actor and the targets step when update_index % policy_delay
  /// == policy_delay - 1; `generator` draws the target-policy noise (required for TD3).
  UpdateStats Update(const Batch& batch, torch::Generator* generator = nullptr,
                     long update_index = 0);
  /// Hand-written gradients of the critic loss (targets y) and of the actor loss, in the order
  /// of parameters(), written into the optimizers' gradient buffers (the returned views);
  /// `loss` (optional) receives the loss.
  const std::vector<torch::Tensor>& CriticGradients(const Batch& batch, const torch::Tensor& y,
                                                    double* loss);
  const std::vector<torch::Tensor>& ActorGradients(const Batch& batch, double* loss);
  /// The same with the behaviour-cloning term on demonstration rows (SetDemonstrations' weight).
  const std::vector<torch::Tensor>& ActorGradients(const Batch& batch,
                                                   const torch::Tensor& demo_observation,
                                                   const torch::Tensor& demo_action, double* loss);
  /// The same with the action-smoothness terms (CAPS, Mysore et al. 2021) of the options:
  /// smoothness_temporal_weight x mean (pi(s) - pi(s'))^2 over the batch's next observations
  /// and smoothness_spatial_weight x mean (pi(s) - pi(s~))^2 over `noisy_observation` (raw
  /// observations; Update draws them around s in the networks' scaled coordinates).
  const std::vector<torch::Tensor>& ActorGradients(const Batch& batch,
                                                   const torch::Tensor& noisy_observation,
                                                   double* loss);
  /// The critics' regression target: reward + discount (1 - done) Q'(s', a'), with TD3's
  /// smoothed target action and the smaller of the twin target critics.
  torch::Tensor Target(const Batch& batch, torch::Generator* generator = nullptr);
  /// The same step through autograd (the reference the hand-written gradients are tested on).
  UpdateStats UpdateWithAutograd(const Batch& batch);
  /// Demonstration pairs (raw observations, normalised actions) for the behaviour-cloning
  /// term: with weight > 0 each actor update adds weight x the mean squared error of the
  /// actor on a minibatch of them (drawn with the update's generator) to the actor loss,
  /// which keeps the actor near the demonstrations where they were flown (TD3+BC, Fujimoto
  /// and Gu 2021).
  /// With half_life_updates > 0 the weight halves every that many updates (of update_index).
  void SetDemonstrations(torch::Tensor observations, torch::Tensor actions, double weight,
                         double half_life_updates = 0.0);
  /// Normalised deterministic action for one observation.
  std::vector<double> Act(const std::vector<double>& observation);
  /// The policy that is judged and exported: the Polyak average of the actor with
  /// options().policy_average_tau > 0, the actor itself otherwise.
  Actor& policy() { return actor_average ? actor_average : actor; }
  /// Sets the average to the actor (after behaviour cloning moved the actor).
  void ResetPolicyAverage();
  Actor actor{nullptr}, actor_target{nullptr};
  Actor actor_average{nullptr};  ///< null unless options().policy_average_tau > 0
  Critic critic{nullptr}, critic_target{nullptr};
  Critic critic2{nullptr}, critic2_target{nullptr};  ///< TD3's second critic (null for DDPG)
  std::unique_ptr<FusedAdam> actor_optimizer, critic_optimizer, critic2_optimizer;
  bool twin() const { return options_.algorithm == Algorithm::kTd3; }
  const DdpgOptions& options() const { return options_; }

 private:
  void SoftUpdateTargets();
  /// The observation scaling the networks share (they are built from one PolicyScaling).
  torch::Tensor ScaledObservation(const torch::Tensor& observation) const;
  const std::vector<torch::Tensor>& CriticGradientsScaled(CriticImpl& c, FusedAdam& optimizer,
                                                          const torch::Tensor& x,
                                                          const Batch& batch,
                                                          const torch::Tensor& y, double* loss);
  const std::vector<torch::Tensor>& ActorGradientsScaled(
      const torch::Tensor& x, double* loss, const torch::Tensor& demo_x,
      const torch::Tensor& demo_action, const torch::Tensor& next_x = torch::Tensor(),
      const torch::Tensor& noisy_x = torch::Tensor());
  torch::Tensor TargetScaled(const torch::Tensor& x_next, const Batch& batch,
                             torch::Generator* generator);
  DdpgOptions options_;
  torch::Tensor demo_observations_, demo_actions_;
  double demo_weight_ = 0.0, demo_initial_weight_ = 0.0, demo_half_life_ = 0.0;
  torch::Tensor actor_flat_, actor_target_flat_, actor_average_flat_, critic_flat_,
      critic_target_flat_;
  torch::Tensor critic2_flat_, critic2_target_flat_;
};

}  // namespace titanrl
