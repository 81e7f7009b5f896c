#include "rl/lander_env.h"

#include <algorithm>
#include <cmath>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {
const EnumTable<ObservationSet> kObservationSets = {
    {"state", ObservationSet::kState},
    {"state_aero", ObservationSet::kStateAero},
    {"state_propellant", ObservationSet::kStatePropellant},
    {"state_aero_propellant", ObservationSet::kStateAeroPropellant}};
}  // namespace

bool ObservesAero(ObservationSet set) {
  return set == ObservationSet::kStateAero || set == ObservationSet::kStateAeroPropellant;
}
bool ObservesPropellant(ObservationSet set) {
  return set == ObservationSet::kStatePropellant || set == ObservationSet::kStateAeroPropellant;
}

ObservationSet ParseObservationSet(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kObservationSets);
}
std::string ToString(ObservationSet set) { return EnumName(set, kObservationSets); }

std::vector<std::string> ObservationNames(ObservationSet set) {
  std::vector<std::string> names = {"r_km", "ur_kms", "ut_kms"};
  if (ObservesAero(set)) names.push_back("aero_acceleration_ms2");
  if (ObservesPropellant(set)) names.push_back("propellant_left_fraction");
  return names;
}

ObservationSet ObservationSetFromNames(const std::vector<std::string>& names,
                                       const std::string& field) {
  for (ObservationSet set :
       {ObservationSet::kState, ObservationSet::kStateAero, ObservationSet::kStatePropellant,
        ObservationSet::kStateAeroPropellant}) {
    if (names == ObservationNames(set)) return set;
  }
  std::string text = "[";
  for (std::size_t i = 0; i < names.size(); ++i) text += (i ? ", \"" : "\"") + names[i] + "\"";
  throw InputError(
      FieldMessage(field, text + "]",
                   "must be [\"r_km\", \"ur_kms\", \"ut_kms\"], then optionally "
                   "\"aero_acceleration_ms2\", then optionally \"propellant_left_fraction\""));
}

std::string ToString(EpisodeEnd end) {
  switch (end) {
    case EpisodeEnd::kNone:
      return "running";
    case EpisodeEnd::kTouchdown:
      return "touchdown";
    case EpisodeEnd::kStepLimit:
      return "step_limit";
    case EpisodeEnd::kOutOfBounds:
      return "out_of_bounds";
    case EpisodeEnd::kIntegratorFailure:
      return "integrator_failure";
    case EpisodeEnd::kRanDry:
      return "ran_dry";
  }
  return "unknown";
}

void Validate(const LanderEnvOptions& o) {
  const std::string p = "environment.";
  Validate(o.touchdown, "environment");
  auto nonneg = [&](double v, const char* name) {
    Require(std::isfinite(v) && v >= 0.0, p + name, v, "must be finite and >= 0");
  };
  auto positive = [&](double v, const char* name) {
    Require(std::isfinite(v) && v > 0.0, p + name, v, "must be finite and > 0");
  };
  Require(std::isfinite(o.initial_altitude_km) && o.initial_altitude_km > 0.0 &&
              o.initial_altitude_km <= 1e5,
          p + "initial_altitude_km", o.initial_altitude_km, "must be in (0, 1e5] km");
  nonneg(o.initial_altitude_spread_km, "initial_altitude_spread_km");
  Require(o.initial_altitude_spread_km < o.initial_altitude_km, p + "initial_altitude_spread_km",
          o.initial_altitude_spread_km, "must be below initial_altitude_km");
  Require(std::isfinite(o.along_track_speed_spread) && o.along_track_speed_spread >= 0.0 &&
              o.along_track_speed_spread < 0.5,
          p + "along_track_speed_spread", o.along_track_speed_spread, "must be in [0, 0.5)");
  for (auto [v, name] : {std::pair{o.bounds.alpha_min_deg, "alpha_min_deg"},
                         {o.bounds.alpha_max_deg, "alpha_max_deg"}}) {
    Require(std::isfinite(v) && std::fabs(v) <= 90.0, p + name, v, "must be in [-90, 90] deg");
  }
  Require(o.bounds.alpha_min_deg < o.bounds.alpha_max_deg, p + "alpha_min_deg",
          o.bounds.alpha_min_deg, "must be < alpha_max_deg");
  nonneg(o.bounds.thrust_min_n, "thrust_min_n");
  Require(std::isfinite(o.bounds.thrust_max_n) && o.bounds.thrust_max_n > o.bounds.thrust_min_n &&
              o.bounds.thrust_max_n <= kMaxThrustN,
          p + "thrust_max_n", o.bounds.thrust_max_n, "must be > thrust_min_n and at most 1e6 N");
  Require(std::isfinite(o.bounds.fixed_thrust_n) && o.bounds.fixed_thrust_n >= 0.0 &&
              o.bounds.fixed_thrust_n <= kMaxThrustN,
          p + "fixed_thrust_n", o.bounds.fixed_thrust_n, "must be in [0, 1e6] N");
  Require(std::isfinite(o.engine_cutoff_n) && o.engine_cutoff_n >= 0.0 &&
              o.engine_cutoff_n <= o.bounds.thrust_max_n,
          p + "engine_cutoff_n", o.engine_cutoff_n, "must be finite and in [0, thrust_max_n]");
  positive(o.interval_s, "interval_s");
  nonneg(o.shrink_below_km, "shrink_below_km");
  positive(o.min_interval_s, "min_interval_s");
  Require(o.min_interval_s <= o.interval_s, p + "min_interval_s", o.min_interval_s,
          "must be <= interval_s");
  nonneg(o.grow_above_km, "grow_above_km");
  Require(o.grow_above_km == 0.0 || o.grow_above_km >= o.shrink_below_km, p + "grow_above_km",
          o.grow_above_km, "must be 0 or >= shrink_below_km");
  Require(std::isfinite(o.max_interval_s) && o.max_interval_s >= o.interval_s &&
              o.max_interval_s <= 3600.0,
          p + "max_interval_s", o.max_interval_s, "must be in [interval_s, 3600] s");
  Require(o.max_steps > 0 && o.max_steps <= 10000000, p + "max_steps", o.max_steps,
          "must be in [1, 1e7]");
  Require(std::isfinite(o.max_altitude_km) &&
              o.max_altitude_km > o.initial_altitude_km + o.initial_altitude_spread_km,
          p + "max_altitude_km", o.max_altitude_km, "must be above the highest start");
  nonneg(o.heat_weight, "heat_weight");
  positive(o.heat_reference, "heat_reference");
  nonneg(o.heat_rate_weight, "heat_rate_weight");
  nonneg(o.touchdown_exp_weight, "touchdown_exp_weight");
  nonneg(o.touchdown_exp_rate, "touchdown_exp_rate");
  nonneg(o.soft_landing_bonus, "soft_landing_bonus");
  nonneg(o.touchdown_speed_penalty, "touchdown_speed_penalty");
  positive(o.touchdown.max_vertical_speed_ms, "max_vertical_speed_ms");
  positive(o.touchdown.max_horizontal_speed_ms, "max_horizontal_speed_ms");
  nonneg(o.failure_penalty, "failure_penalty");
  nonneg(o.step_limit_penalty, "step_limit_penalty");
  nonneg(o.propellant_weight, "propellant_weight");
}

LanderEnv::LanderEnv(std::shared_ptr<const FlightModel> model, IntegratorOptions integrator,
                     LanderEnvOptions options)
    : options_(options), sim_(std::move(model), integrator) {
  Validate(options_);
  const double r_max = sim_.model().planet().radius_km + options_.max_altitude_km;
  // the ground less a micrometre: the touchdown state is a root found within the integrator's
  // altitude tolerance, so the last observation's r may lie a rounding below the radius
  constexpr double kBelowGroundKm = 1e-9;
  observation_spec_ = {{sim_.model().planet().radius_km - kBelowGroundKm, -10.0, -10.0},
                       {r_max, 10.0, 10.0}};
  if (ObservesAero(options_.observations)) {
    observation_spec_.low.push_back(0.0);
    observation_spec_.high.push_back(1000.0);  // m/s^2: far above any glide's deceleration
  }
  if (ObservesPropellant(options_.observations)) {
    observation_spec_.low.push_back(0.0);
    observation_spec_.high.push_back(1.0);
  }
  action_spec_.low = {options_.bounds.alpha_min_deg * kDegToRad};
  action_spec_.high = {options_.bounds.alpha_max_deg * kDegToRad};
  if (options_.actions == ControlSet::kAlphaThrust) {
    action_spec_.low.push_back(options_.bounds.thrust_min_n);
    action_spec_.high.push_back(options_.bounds.thrust_max_n);
  }
}

double LanderEnv::IntervalAt(double altitude_km) const {
  const LanderEnvOptions& o = options_;
  if (o.grow_above_km > 0.0 && altitude_km > o.grow_above_km) {
    return std::min(o.interval_s * altitude_km / o.grow_above_km, o.max_interval_s);
  }
  if (o.shrink_below_km <= 0.0 || altitude_km >= o.shrink_below_km) return o.interval_s;
  const double dt = o.interval_s * std::max(altitude_km, 0.0) / o.shrink_below_km;
  return std::max(dt, o.min_interval_s);
}

Observation LanderEnv::Observe() {
  const bool measured = sensor_.active();
  State x = sim_.state();
  double mass_kg = sim_.mass_kg();
  if (measured) {
    const StateHistory::Point seen = delayed_.Seen(sim_);
    x = seen.x;
    mass_kg = seen.mass_kg;
  }
  const State true_x = x;
  if (measured) {
    x[0] = sensor_.Measure(Sensor::kAltitude, x[0]);
    x[1] = sensor_.Measure(Sensor::kRadialSpeed, x[1]);
    x[2] = sensor_.Measure(Sensor::kAlongTrackSpeed, x[2]);
  }
  Observation o{sim_.model().planet().radius_km + x[0], x[1], x[2]};
  if (ObservesAero(options_.observations)) {
    // the controls just held (none before the first step); thrust is known, so it is left out
    Controls aero = steps_ == 0 ? Controls{} : sim_.controls();
    aero.thrust_n = 0.0;
    double force_n[2];
    sim_.model().Forces(true_x.data(), aero, force_n, nullptr, nullptr);
    double a_ms2 = std::hypot(force_n[0], force_n[1]) / mass_kg;
    if (measured) a_ms2 = sensor_.Measure(Sensor::kAcceleration, a_ms2);
    o.values[o.size++] = a_ms2;
  }
  if (ObservesPropellant(options_.observations)) o.values[o.size++] = PropellantLeftFraction();
  if (measured) {
    for (int i = 0; i < o.size; ++i)
      o.values[i] = std::clamp(o.values[i], observation_spec_.low[i], observation_spec_.high[i]);
  }
  return o;
}

void LanderEnv::SetStress(const StressCase& stress) {
  stress_ = stress;
  sim_.SetActuators(stress.actuators);
}

double LanderEnv::PropellantLeftFraction() const {
  const VehicleParams& v = sim_.model().vehicle();
  if (!v.depletes_mass()) return 1.0;  // thrust is free: the tank never empties
  if (!(v.propellant_kg > 0.0)) return 0.0;
  return std::clamp(sim_.propellant_left_kg() / v.propellant_kg, 0.0, 1.0);
}

Observation LanderEnv::Reset(std::uint64_t seed) {
  const LanderEnvOptions& o = options_;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const double h0 = o.initial_altitude_km + o.initial_altitude_spread_km * unit(rng);
  const double scale = 1.0 + o.along_track_speed_spread * unit(rng);
  return ResetAt(h0, scale);
}

Observation LanderEnv::ResetAt(double altitude_km, double along_track_scale,
                               double radial_speed_ms) {
  Require(std::isfinite(altitude_km) && altitude_km > 0.0 && altitude_km < options_.max_altitude_km,
          "initial altitude_km", altitude_km, "must be in (0, environment.max_altitude_km)");
  Require(std::isfinite(along_track_scale) && along_track_scale > 0.0, "along-track speed scale",
          along_track_scale, "must be finite and > 0");
  Require(std::isfinite(radial_speed_ms), "initial radial speed_ms", radial_speed_ms,
          "must be finite");
  sim_.Reset(0.0, DispersedStart(sim_.model(), altitude_km, along_track_scale, radial_speed_ms));
  sensor_ = stress_.sensing.active() ? Sensor(stress_.sensing, stress_.sensing_seed) : Sensor();
  delayed_ = DelayedView(sensor_.active() ? sensor_.latency_s() : 0.0);
  steps_ = 0;
  done_ = false;
  return Observe();
}

void LanderEnv::ValidateAction(const std::vector<double>& action) const {
  Require(action.size() == action_spec_.size(), "action size", action.size(),
          "must equal the action spec's size (" + std::to_string(action_spec_.size()) + ")");
  static const char* kNames[] = {"alpha_rad", "thrust_n"};
  for (std::size_t i = 0; i < action.size(); ++i) {
    Require(std::isfinite(action[i]), std::string("action ") + kNames[i], action[i],
            "must be finite");
  }
}

StepResult LanderEnv::Step(const std::vector<double>& action, TrajectoryObserver* observer) {
  const LanderEnvOptions& o = options_;
  Require(!done_, "LanderEnv::Step", "(episode over)", "call Reset before stepping again");
  ValidateAction(action);
  Controls u;
  u.alpha_rad = std::clamp(action[0], action_spec_.low[0], action_spec_.high[0]);
  u.thrust_n = o.actions == ControlSet::kAlphaThrust
                   ? std::clamp(action[1], action_spec_.low[1], action_spec_.high[1])
                   : o.bounds.fixed_thrust_n;
  const bool clipped = u.alpha_rad != action[0] ||
                       (o.actions == ControlSet::kAlphaThrust && u.thrust_n != action[1]);
  if (u.thrust_n < o.engine_cutoff_n) u.thrust_n = 0.0;
  const double t0 = sim_.time_s();
  const double heat0 = sim_.integrals().heat_load;
  const double mass0_kg = sim_.mass_kg();
  const double t_stop = t0 + IntervalAt(sim_.state()[0]);
  // the state the sensors will report at the step's end is caught on the way
  const SimStatus status = delayed_.Advance(sim_, u, t_stop, observer);
  ++steps_;
  StepResult r;
  r.action_clipped = clipped;
  r.observation = Observe();
  r.dt_s = sim_.time_s() - t0;
  r.heat = sim_.integrals().heat_load - heat0;
  r.controls = u;
  // running terms: the interval's heat integral, or the book's mean heating rate
  // each term is added as it was computed (negation is exact: the sum is the same bits)
  if (o.heat_weight > 0.0) {
    r.terms.heat = -(o.heat_weight * r.heat / o.heat_reference);
    r.reward += r.terms.heat;
  }
  const VehicleParams& vehicle = sim_.model().vehicle();
  if (o.propellant_weight > 0.0 && vehicle.depletes_mass() && vehicle.propellant_kg > 0.0) {
    const double burnt_kg = mass0_kg - sim_.mass_kg();
    r.terms.propellant = -(o.propellant_weight * burnt_kg / vehicle.propellant_kg);
    r.reward += r.terms.propellant;
  }
  if (o.heat_rate_weight > 0.0 && r.dt_s > 0.0) {
    r.terms.heat_rate = -(o.heat_rate_weight * (r.heat / r.dt_s) / 6e7);
    r.reward += r.terms.heat_rate;
  }
  const State& x = sim_.state();
  if (status == SimStatus::kTouchdown) {
    r.end = EpisodeEnd::kTouchdown;
    r.touchdown_vertical_ms = -kMetersPerKm * x[1];
    r.touchdown_horizontal_ms = kMetersPerKm * x[2];
    const double speed_kms = std::hypot(x[1], x[2]);
    r.terms.touchdown_exp = o.touchdown_exp_weight * std::exp(-o.touchdown_exp_rate * speed_kms);
    r.reward += r.terms.touchdown_exp;
    const double a = r.touchdown_vertical_ms / o.touchdown.max_vertical_speed_ms;
    const double b = r.touchdown_horizontal_ms / o.touchdown.max_horizontal_speed_ms;
    r.terms.touchdown_speed = -(o.touchdown_speed_penalty * std::log1p(a * a + b * b));
    r.reward += r.terms.touchdown_speed;
    r.soft_landing = o.touchdown.Soft(r.touchdown_vertical_ms, r.touchdown_horizontal_ms);
    if (r.soft_landing) {
      r.terms.soft_landing_bonus = o.soft_landing_bonus;
      r.reward += r.terms.soft_landing_bonus;
    }
  } else if (status == SimStatus::kRunning && !std::isnan(sim_.burnout_time_s())) {
    r.end = EpisodeEnd::kRanDry;
    r.terms.failure = -o.failure_penalty;
    r.reward += r.terms.failure;
  } else if (status != SimStatus::kRunning) {
    r.end = EpisodeEnd::kIntegratorFailure;
    r.terms.failure = -o.failure_penalty;
    r.reward += r.terms.failure;
  } else if (x[0] > o.max_altitude_km) {
    r.end = EpisodeEnd::kOutOfBounds;
    r.terms.failure = -o.failure_penalty;
    r.reward += r.terms.failure;
  } else if (steps_ >= o.max_steps) {
    r.end = EpisodeEnd::kStepLimit;
    r.terms.step_limit = -o.step_limit_penalty;
    r.reward += r.terms.step_limit;
  }
  r.truncated = r.end == EpisodeEnd::kStepLimit && !(o.step_limit_penalty > 0.0);
  r.terminated = r.done() && !r.truncated;
  done_ = r.done();
  return r;
}

}  // namespace titanrl
