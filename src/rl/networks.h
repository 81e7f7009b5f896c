#pragma once
// The chapter's actor and critic (Figures 15.10 and 15.11) in the libtorch C++ frontend.
// Actor: observation -> (fixed) normalisation -> Linear 128 -> ReLU -> Linear 128 -> ReLU ->
// Linear n_actions -> tanh, a normalised action in [-1, 1] mapped to the physical bounds.
// Critic: observation branch and action branch into 128 units, added, ReLU -> Linear 128 ->
// ReLU -> Linear 1. The normalisation and the bounds are registered buffers, so they are saved
// with the actor and baked into the exported TorchScript policy.

#include <torch/torch.h>

#include <string>
#include <vector>

namespace titanrl {

/// Fixed observation normalisation x_n = (x - offset) / scale and action bounds.
struct PolicyScaling {
  std::vector<double> observation_offset;  ///< r km, ur km/s, ut km/s
  std::vector<double> observation_scale;
  std::vector<double> action_low, action_high;  ///< physical units
};

/// Scaling from the orbit: r about R + h0/2 over h0/2, ur over 0.3 km/s, ut over the orbital speed.
PolicyScaling OrbitScaling(double radius_km, double initial_altitude_km, double orbital_speed_kms,
                           std::vector<double> action_low, std::vector<double> action_high);

class ActorImpl : public torch::nn::Module {
 public:
  ActorImpl(int observations, int actions, int hidden, const PolicyScaling& scaling);
  /// Normalised action in [-1, 1] from a raw observation batch [B, observations].
  torch::Tensor forward(const torch::Tensor& observation);
  /// Physical action from a normalised one.
  torch::Tensor ToPhysical(const torch::Tensor& normalised) const;
  torch::nn::Linear l1{nullptr}, l2{nullptr}, l3{nullptr};
  torch::Tensor observation_offset, observation_scale, action_low, action_high;
};
TORCH_MODULE(Actor);

class CriticImpl : public torch::nn::Module {
 public:
  CriticImpl(int observations, int actions, int hidden, const PolicyScaling& scaling);
  /// Q(observation, normalised action), [B, 1].
  torch::Tensor forward(const torch::Tensor& observation, const torch::Tensor& action);
  torch::nn::Linear observation_branch{nullptr}, action_branch{nullptr}, l2{nullptr}, l3{nullptr};
  torch::Tensor observation_offset, observation_scale;
};
TORCH_MODULE(Critic);

/// Copies parameters and buffers of `from` into `to` (target-network initialisation).
void HardUpdate(torch::nn::Module& to, const torch::nn::Module& from);
/// to = (1 - tau) to + tau from, parameters only.
void SoftUpdate(torch::nn::Module& to, const torch::nn::Module& from, double tau);

/// Exports the actor as a TorchScript module: raw observation [B, 3] in, physical action
/// [B, n] out, with `metadata_json` (a string attribute) describing the contract. Written to a
/// temporary file and renamed.
void ExportPolicy(Actor& actor, const std::string& path, const std::string& metadata_json);

}  // namespace titanrl
