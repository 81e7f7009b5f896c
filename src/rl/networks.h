#pragma once
// The chapter's actor and critic (Figures 15.10 and 15.11) in the libtorch C++ frontend.
// Actor: observation -> (fixed) normalisation -> Linear 128 -> ReLU -> Linear 128 -> ReLU ->
// Linear n_actions -> tanh, a normalised action in [-1, 1] mapped to the physical bounds.
// Critic: observation branch and action branch into 128 units, added, ReLU -> Linear 128 ->
// ReLU -> Linear 1. The normalisation and the bounds are registered buffers, so they are saved
// with the actor and baked into the exported TorchScript policy.

#include <torch/script.h>
#include <torch/torch.h>

#include <string>
#include <vector>

namespace titanrl {

/// Fixed observation normalisation x_n = gain * asinh((x - offset) / scale) and action bounds.
/// asinh is linear within `scale` of the offset and logarithmic beyond, so one feature
/// resolves both the orbit (300 km, 1.7 km/s) and the flare (0.1 m, 1 m/s): a linear scaling
/// fitted to the orbit puts the last metre within 1e-5 of zero, where no 128-unit layer can
/// see the difference between flaring too early and too late.
struct PolicyScaling {
  std::vector<double> observation_offset;  ///< r km, ur km/s, ut km/s
  std::vector<double> observation_scale;
  std::vector<double> observation_gain;
  std::vector<double> action_low, action_high;  ///< physical units
};

/// The landing scaling: altitude over 0.1 m, speeds over 1 m/s, gains that map the 300 km
/// orbit to about 2; a fourth observation (aerodynamic acceleration) over 1 mm/s^2, which
/// maps Titan's gravity (1.35 m/s^2) to about 2.
PolicyScaling LandingScaling(double radius_km, std::vector<double> action_low,
                             std::vector<double> action_high, int observations = 3,
                             bool propellant = false);

class ActorImpl : public torch::nn::Module {
 public:
  ActorImpl(int observations, int actions, int hidden, const PolicyScaling& scaling);
  /// Normalised action in [-1, 1] from a raw observation batch [B, observations].
  torch::Tensor forward(const torch::Tensor& observation);
  /// The last layer's output before tanh.
  torch::Tensor PreActivation(const torch::Tensor& observation);
  /// Physical action from a normalised one.
  torch::Tensor ToPhysical(const torch::Tensor& normalised) const;
  torch::nn::Linear l1{nullptr}, l2{nullptr}, l3{nullptr};
  torch::Tensor observation_offset, observation_scale, observation_gain, action_low, action_high;
};
TORCH_MODULE(Actor);

class CriticImpl : public torch::nn::Module {
 public:
  CriticImpl(int observations, int actions, int hidden, const PolicyScaling& scaling);
  /// Q(observation, normalised action), [B, 1].
  torch::Tensor forward(const torch::Tensor& observation, const torch::Tensor& action);
  torch::nn::Linear observation_branch{nullptr}, action_branch{nullptr}, l2{nullptr}, l3{nullptr};
  torch::Tensor observation_offset, observation_scale, observation_gain;
};
TORCH_MODULE(Critic);

/// Copies parameters and buffers of `from` into `to` (target-network initialisation).
void HardUpdate(torch::nn::Module& to, const torch::nn::Module& from);
/// to = (1 - tau) to + tau from, parameters only.
void SoftUpdate(torch::nn::Module& to, const torch::nn::Module& from, double tau);

/// FNV-1a (64 bit, hex) over the names and float32 bytes of a module's parameters and buffers
/// in order: exported policies store it (attribute weights_digest) and loading checks it, so
/// corrupted weights are refused instead of flown.
std::string WeightsDigest(const torch::jit::Module& module);

/// Exports the actor as a TorchScript module: raw observation [B, 3] in, physical action
/// [B, n] out, with `metadata_json` (a string attribute) describing the contract. Written to a
/// temporary file and renamed.
void ExportPolicy(Actor& actor, const std::string& path, const std::string& metadata_json);

}  // namespace titanrl
