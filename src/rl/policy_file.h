#pragma once
// Loads an exported policy (the contract of ExportPolicy): a TorchScript module whose
// forward takes a float32 batch of raw observations [B, m] (m = 3: [r km, ur km/s, ut km/s];
// m = 4 adds the aerodynamic acceleration in m/s^2, as metadata.observation.names says) and
// returns the physical action [B, n] (alpha rad[, thrust N]), and whose metadata() returns
// JSON with the action names and bounds. Any module that keeps this contract loads, including one
// scripted in Python; one that does not is rejected with a message saying what is wrong.
// libtorch stays behind this header (pimpl), so its users compile without it.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rl/lander_env.h"

namespace titanrl {

class Policy {
 public:
  /// Loads and checks `path` (`field` names the flag in messages); throws InputError.
  static Policy Load(const std::string& path, const std::string& field);

  /// The physical action at one state; throws InputError when it leaves the bounds.
  std::vector<double> Act(const Observation& observation);
  /// Physical actions of a batch of states in one forward pass: out[k * n + j].
  void ActBatch(const std::vector<Observation>& observations, std::vector<double>& out);
  /// libtorch's intra-op threads (the evaluator steps its own threads).
  static void SetThreads(int threads);
  /// The libtorch version this build links.
  static std::string LibtorchVersion();

  std::string path;
  nlohmann::json metadata;
  std::vector<std::string> action_names;
  std::vector<double> action_low, action_high;
  ControlSet action_set = ControlSet::kAlphaThrust;
  /// What forward() takes (metadata.observation.names; the state alone when absent)
  ObservationSet observation_set = ObservationSet::kState;
  double fixed_thrust_n = 0.0;

 private:
  void RequireWidth(const Observation& observation) const;
  struct Module;
  std::shared_ptr<Module> module_;
};

}  // namespace titanrl
