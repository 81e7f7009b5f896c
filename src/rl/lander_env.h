#pragma once
// The landing task as a reinforcement-learning environment (chapter 15.7, TitanLanderClass):
// an episode starts in a circular orbit; each step holds the agent's action (alpha, or alpha
// and thrust) for one control interval, integrates the flight model with the exact
// touchdown of the Simulator, and returns the observation ([r km, ur km/s, ut km/s], with the
// measured aerodynamic acceleration as an option), a reward made of named terms, and why the
// episode ended. The control interval can shrink with altitude, so that a flare in the last
// metres can be flown. No libtorch here: the trainer adapts this contract to tensors.

#include <algorithm>
#include <array>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "sim/simulator.h"
#include "sim/stress.h"

namespace titanrl {

/// Which actions the agent sets.
/// What the agent observes: the state alone, or the state and the aerodynamic acceleration
/// an accelerometer measures (lift and drag over mass under the controls being held), which
/// tells a thin atmosphere from a thick one before the trajectory does; either with the
/// propellant left as a fraction of what the vehicle carried (the tank gauge,
/// "propellant_left_fraction", in [0, 1]).
enum class ObservationSet { kState, kStateAero, kStatePropellant, kStateAeroPropellant };
ObservationSet ParseObservationSet(const std::string& text, const std::string& field);
std::string ToString(ObservationSet set);
/// Whether a set observes the aerodynamic acceleration, and the propellant left.
bool ObservesAero(ObservationSet set);
bool ObservesPropellant(ObservationSet set);
/// The observation names of a set, as policy metadata lists them.
std::vector<std::string> ObservationNames(ObservationSet set);
/// The set whose names are `names` (policy metadata); throws InputError naming `field`.
ObservationSet ObservationSetFromNames(const std::vector<std::string>& names,
                                       const std::string& field);

inline constexpr int kMaxObservations = 5;

/// [r km, ur km/s, ut km/s], with ObservesAero the aerodynamic acceleration in m/s^2, and with
/// ObservesPropellant the propellant left as a fraction.
struct Observation {
  std::array<double, kMaxObservations> values{};
  int size = 3;
  Observation() = default;
  Observation(std::initializer_list<double> list) : size(static_cast<int>(list.size())) {
    std::copy(list.begin(), list.begin() + std::min<int>(size, kMaxObservations), values.begin());
  }
  double operator[](std::size_t i) const { return values[i]; }
  double& operator[](std::size_t i) { return values[i]; }
  const double* begin() const { return values.data(); }
  const double* end() const { return values.data() + size; }
  bool operator==(const Observation& o) const { return size == o.size && values == o.values; }
  bool operator!=(const Observation& o) const { return !(*this == o); }
};

/// The [environment] options.
struct LanderEnvOptions {
  ObservationSet observations = ObservationSet::kState;
  double initial_altitude_km = 300.0;
  double initial_altitude_spread_km = 0.0;  ///< reset draws h0 uniformly in +- this
  double along_track_speed_spread = 0.0;    ///< reset scales ut0 by 1 + U(-x, x)
  ControlSet actions = ControlSet::kAlphaThrust;
  ControlBounds bounds;  ///< the control box; fixed_thrust_n when actions = "alpha"
  /// A commanded thrust below this (N) is flown as none: the engine's lowest throttle setting,
  /// and the way a tanh actor (which reaches its bound only asymptotically) shuts it off
  double engine_cutoff_n = 0.0;
  double interval_s = 10.0;  ///< control interval high up
  /// Below this altitude the interval shrinks in proportion to altitude (0 = never)
  double shrink_below_km = 1.0;
  double min_interval_s = 0.05;  ///< the shortest interval
  /// Above this altitude the interval grows in proportion to altitude (0 = never) ...
  double grow_above_km = 0.0;
  double max_interval_s = 10.0;     ///< ... up to this
  long max_steps = 5000;            ///< step limit of an episode
  double max_altitude_km = 1000.0;  ///< out of bounds above this
  // reward terms (see docs/training.md, "Reward"):
  double heat_weight = 0.0;       ///< - heat_weight * interval heat integral / heat_reference
  double heat_reference = 1e9;    ///< heat-load scale of the heat term
  double heat_rate_weight = 0.0;  ///< - heat_rate_weight * interval mean heating rate / 6e7 (book)
  double touchdown_exp_weight = 0.0;  ///< + w exp(-touchdown_exp_rate |v| km/s) at touchdown (book)
  double touchdown_exp_rate = 13.0;
  double soft_landing_bonus = 0.0;       ///< + bonus when vertical and horizontal limits hold
  double touchdown_speed_penalty = 0.0;  ///< - w ln(1 + (vz/vz_max)^2 + (vx/vx_max)^2) at touchdown
  TouchdownLimits touchdown;             ///< a soft landing (the bonus, the speed penalty's scales)
  /// - this when the episode ends out of bounds, failed, or with the propellant gone (the
  /// episode ends when the engine runs dry: a landing that needs more than it carries fails)
  double failure_penalty = 0.0;
  /// - this when the step limit ends an episode in the air; > 0 also makes the step limit a
  /// terminal state for learning (otherwise it truncates and bootstraps). Without it a policy
  /// can skim the ground at a few decimetres until the limit and never pay for a touchdown.
  double step_limit_penalty = 0.0;
  /// - propellant_weight x (propellant burnt in the interval / the vehicle's propellant): the
  /// tank's cost paid as it is spent, not only when it runs dry (0 with constant mass)
  double propellant_weight = 0.0;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("initial_altitude_km", &initial_altitude_km);
    a("initial_altitude_spread_km", &initial_altitude_spread_km);
    a("along_track_speed_spread", &along_track_speed_spread);
    a("actions", &actions, ParseControlSet);
    a("observations", &observations, ParseObservationSet);
    a("alpha_min_deg", &bounds.alpha_min_deg);
    a("alpha_max_deg", &bounds.alpha_max_deg);
    a("thrust_min_n", &bounds.thrust_min_n);
    a("thrust_max_n", &bounds.thrust_max_n);
    a("fixed_thrust_n", &bounds.fixed_thrust_n);
    a("engine_cutoff_n", &engine_cutoff_n);
    a("interval_s", &interval_s);
    a("shrink_below_km", &shrink_below_km);
    a("min_interval_s", &min_interval_s);
    a("grow_above_km", &grow_above_km);
    a("max_interval_s", &max_interval_s);
    a("max_steps", &max_steps);
    a("max_altitude_km", &max_altitude_km);
    a("heat_weight", &heat_weight);
    a("heat_reference", &heat_reference);
    a("heat_rate_weight", &heat_rate_weight);
    a("touchdown_exp_weight", &touchdown_exp_weight);
    a("touchdown_exp_rate", &touchdown_exp_rate);
    a("soft_landing_bonus", &soft_landing_bonus);
    a("touchdown_speed_penalty", &touchdown_speed_penalty);
    a("max_vertical_speed_ms", &touchdown.max_vertical_speed_ms);
    a("max_horizontal_speed_ms", &touchdown.max_horizontal_speed_ms);
    a("failure_penalty", &failure_penalty);
    a("step_limit_penalty", &step_limit_penalty);
    a("propellant_weight", &propellant_weight);
  }
};
void Validate(const LanderEnvOptions& options);

/// Why an episode ended.
enum class EpisodeEnd { kNone, kTouchdown, kStepLimit, kOutOfBounds, kIntegratorFailure, kRanDry };
std::string ToString(EpisodeEnd end);

/// Bounds of a box space.
struct BoxSpec {
  std::vector<double> low, high;
  std::size_t size() const { return low.size(); }
};

/// The named terms of one step's reward (their sum is StepResult::reward).
struct RewardTerms {
  double heat = 0.0;                ///< - heat_weight * interval heat / heat_reference
  double heat_rate = 0.0;           ///< - heat_rate_weight * mean heating rate / 6e7
  double touchdown_exp = 0.0;       ///< + touchdown_exp_weight * exp(-rate |v|)
  double touchdown_speed = 0.0;     ///< - touchdown_speed_penalty * ln(1 + ...)
  double soft_landing_bonus = 0.0;  ///< + soft_landing_bonus
  double failure = 0.0;             ///< - failure_penalty
  double step_limit = 0.0;          ///< - step_limit_penalty
  double propellant = 0.0;          ///< - propellant_weight * burnt / propellant_kg
};

/// One step's outcome.
struct StepResult {
  Observation observation{};
  double reward = 0.0;
  RewardTerms terms;
  EpisodeEnd end = EpisodeEnd::kNone;
  bool done() const { return end != EpisodeEnd::kNone; }
  /// The episode reached a terminal state (touchdown, out of bounds, integrator failure, or
  /// the step limit when it carries a penalty): nothing follows it to bootstrap from.
  bool terminated = false;
  /// The step limit cut the episode short without a penalty: the state is not terminal.
  bool truncated = false;
  double dt_s = 0.0;            ///< the interval actually flown (shorter at touchdown)
  double heat = 0.0;            ///< heat integral over the interval
  Controls controls;            ///< the controls held (after clipping)
  bool action_clipped = false;  ///< the action lay outside the action space and was clipped to it
  double touchdown_vertical_ms = 0.0, touchdown_horizontal_ms = 0.0;
  bool soft_landing = false;  ///< touchdown within the environment's touchdown limits
};

class LanderEnv {
 public:
  LanderEnv(std::shared_ptr<const FlightModel> model, IntegratorOptions integrator,
            LanderEnvOptions options);

  /// Starts an episode; the seed fixes the randomised start (unused without spreads).
  Observation Reset(std::uint64_t seed);
  /// Starts an episode from the circular orbit at altitude_km with ut scaled by
  /// along_track_scale and a radial speed in m/s (evaluation cases, entry errors).
  Observation ResetAt(double altitude_km, double along_track_scale = 1.0,
                      double radial_speed_ms = 0.0);
  /// Flies `model` from the next reset on (dispersed cases); the bounds stay those of the
  /// model the environment was built with.
  void SetModel(std::shared_ptr<const FlightModel> model) { sim_.SetModel(std::move(model)); }
  /// The actuators and sensors of the episodes from the next reset on (a case's stress draws;
  /// its wind and density profile are the model's): the agent observes what the sensors
  /// measure, the state `sensing.latency_s` ago with the flight's biases and fresh noise,
  /// clipped into the observation space; rewards and the episode's end use the true state.
  void SetStress(const StressCase& stress);
  /// Throws InputError unless `action` has the action spec's size and finite entries (a NaN
  /// from a diverged network is an error, never a bound or the previous controls).
  void ValidateAction(const std::vector<double>& action) const;
  /// Holds `action` (physical units: alpha rad[, thrust N], clipped to the bounds) for one
  /// control interval; ValidateAction first.
  /// `observer` (optional) receives trajectory samples of the interval.
  StepResult Step(const std::vector<double>& action, TrajectoryObserver* observer = nullptr);

  const BoxSpec& observation_spec() const { return observation_spec_; }
  const BoxSpec& action_spec() const { return action_spec_; }
  /// The control interval at altitude_km.
  double IntervalAt(double altitude_km) const;

  const Simulator& simulator() const { return sim_; }
  long steps() const { return steps_; }
  double time_s() const { return sim_.time_s(); }
  const LanderEnvOptions& options() const { return options_; }

 private:
  Observation Observe();
  /// The propellant left as a fraction of what the vehicle carries (1 with constant mass).
  double PropellantLeftFraction() const;
  LanderEnvOptions options_;
  Simulator sim_;
  BoxSpec observation_spec_, action_spec_;
  StressCase stress_;
  Sensor sensor_;
  DelayedView delayed_;  ///< what the sensors see of the flight, their latency ago
  long steps_ = 0;
  bool done_ = true;
};

}  // namespace titanrl
