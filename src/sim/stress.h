#pragma once
// The stress models of the world beyond the nominal flight model (docs/model.md, "Stress
// models"), defined once for every contender, the environment and the guidance: an
// along-track wind profile, a smooth altitude-varying density perturbation, an entry error,
// actuators that lag their commands, and sensors that measure with noise, bias and latency.
// Every model is off at its defaults (zero levels), and then changes no flight by a bit.

#include <array>
#include <cstdint>
#include <deque>
#include <random>
#include <string>
#include <vector>

#include "sim/units.h"

namespace titanrl {

/// An along-track wind w(h) in m/s, positive in the direction of flight, interpolated linearly
/// in altitude and held beyond the table's ends.
class WindProfile {
 public:
  WindProfile() = default;
  /// Throws InputError naming `name` unless the altitudes strictly increase and every value is
  /// finite (at least two nodes).
  WindProfile(std::string name, std::vector<double> altitude_km, std::vector<double> wind_ms);
  /// Titan's zonal wind as the Huygens Doppler Wind Experiment measured it in its descent on
  /// 14 January 2005 (Bird et al. 2005, Nature 438; Folkner et al. 2006, JGR 111), read from
  /// the published profile at the nodes of docs/model.md: prograde, over 100 m/s near 125 km, a
  /// layer of near-zero wind between 60 and 100 km, about 40-50 m/s at 50 km, a few m/s in the
  /// lowest 10 km and weakly retrograde below 5 km.
  static WindProfile HuygensZonal();

  /// The wind (m/s) at altitude_km times `scale`; `slope` (may be null) receives its altitude
  /// derivative in m/s per km (one-sided, upward, at nodes).
  double At(double altitude_km, double scale, double* slope_ms_per_km = nullptr) const;

  const std::string& name() const { return name_; }
  const std::vector<double>& altitude_km() const { return altitude_km_; }
  const std::vector<double>& wind_ms() const { return wind_ms_; }

 private:
  std::string name_;
  std::vector<double> altitude_km_, wind_ms_;
};

/// A multiplicative density perturbation exp(delta(h)), delta a zero-mean Gaussian random
/// field in altitude with a squared-exponential correlation of length correlation_km and
/// standard deviation sigma, drawn as a sum of kComponents random cosines (random Fourier
/// features, Rahimi and Recht 2007): smooth, with an exact derivative, and the same profile
/// from the same seed.
class DensityPerturbation {
 public:
  static constexpr int kComponents = 12;
  DensityPerturbation() = default;  ///< none: delta = 0
  DensityPerturbation(double sigma, double correlation_km, std::uint64_t seed);
  bool active() const { return sigma_ > 0.0; }
  /// delta(h) and, when `slope` is not null, d delta / dh (1/km).
  double Delta(double altitude_km, double* slope_per_km = nullptr) const;
  double sigma() const { return sigma_; }
  double correlation_km() const { return correlation_km_; }
  std::uint64_t seed() const { return seed_; }

 private:
  double sigma_ = 0.0, correlation_km_ = 0.0;
  std::uint64_t seed_ = 0;
  std::array<double, kComponents> wavenumber_per_km_{}, phase_rad_{};
};

/// How the flown controls follow the commanded ones. With every time constant 0 the command
/// acts at once (the nominal model). alpha: d(alpha)/dt = clamp((alpha_cmd - alpha) / tau,
/// -rate, rate); thrust: dT/dt = (T_cmd - T) / tau_T, and the engine produces thrust_scale x T.
struct ActuatorModel {
  double alpha_time_constant_s = 0.0;   ///< 0: alpha acts at once
  double alpha_rate_limit_rad_s = 0.0;  ///< 0: no rate limit (needs the lag when set)
  double thrust_time_constant_s = 0.0;  ///< 0: thrust acts at once
  double thrust_scale = 1.0;            ///< the engine's magnitude error: produced / commanded
  bool lagged() const { return alpha_time_constant_s > 0.0 || thrust_time_constant_s > 0.0; }
  bool active() const { return lagged() || thrust_scale != 1.0; }
};

/// Measurement levels of the sensors (all zero: exact, instantaneous measurement).
struct SensingLevels {
  double altitude_relative = 0.0;      ///< 1-sigma relative noise of the altitude
  double altitude_absolute_m = 0.0;    ///< plus this absolute noise (m)
  double speed_relative = 0.0;         ///< of ur and ut
  double speed_absolute_ms = 0.0;      ///< m/s
  double acceleration_relative = 0.0;  ///< of the accelerometer's aerodynamic acceleration
  double acceleration_absolute_ms2 = 0.0;
  double bias_fraction = 0.0;  ///< per-flight biases drawn with this fraction of each sigma
  double latency_s = 0.0;      ///< a measurement is of the state this long ago
  bool active() const {
    return altitude_relative > 0.0 || altitude_absolute_m > 0.0 || speed_relative > 0.0 ||
           speed_absolute_ms > 0.0 || acceleration_relative > 0.0 ||
           acceleration_absolute_ms2 > 0.0 || latency_s > 0.0;
  }
};

/// The levels of every stress model, as a scenario family states them (the [evaluation.FAMILY]
/// keys beside the dispersions').
struct StressLevels {
  double density_profile_sigma = 0.0;            ///< 1-sigma of delta(h); 0 = off
  double density_profile_correlation_km = 10.0;  ///< its correlation length in altitude
  double wind_scale_max = 0.0;  ///< the Huygens profile scaled by U(-x, x) per case; 0 = still
  double entry_vertical_speed_max_ms = 0.0;  ///< start ur drawn U(-x, x) m/s (deorbit error)
  double alpha_time_constant_s = 0.0;
  double alpha_rate_limit_deg_s = 0.0;
  double thrust_time_constant_s = 0.0;
  double thrust_error = 0.0;  ///< thrust_scale = 1 + U(-x, x) per flight
  SensingLevels sensing;

  /// The keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("density_profile_sigma", &density_profile_sigma);
    a("density_profile_correlation_km", &density_profile_correlation_km);
    a("wind_scale_max", &wind_scale_max);
    a("entry_vertical_speed_max_ms", &entry_vertical_speed_max_ms);
    a("alpha_time_constant_s", &alpha_time_constant_s);
    a("alpha_rate_limit_deg_s", &alpha_rate_limit_deg_s);
    a("thrust_time_constant_s", &thrust_time_constant_s);
    a("thrust_error", &thrust_error);
    a("altitude_noise_relative", &sensing.altitude_relative);
    a("altitude_noise_m", &sensing.altitude_absolute_m);
    a("speed_noise_relative", &sensing.speed_relative);
    a("speed_noise_ms", &sensing.speed_absolute_ms);
    a("acceleration_noise_relative", &sensing.acceleration_relative);
    a("acceleration_noise_ms2", &sensing.acceleration_absolute_ms2);
    a("sensor_bias_fraction", &sensing.bias_fraction);
    a("sensor_latency_s", &sensing.latency_s);
  }
  /// These levels with every level multiplied by `factor` (>= 0; the correlation length kept).
  StressLevels Scaled(double factor) const;
};
/// Throws InputError naming `section`.KEY for a negative, non-finite or out-of-range level.
void Validate(const StressLevels& levels, const std::string& section);

/// A flight's draws of the stress models (the per-case parameters that flights.csv records).
struct StressCase {
  double wind_scale = 0.0;  ///< the wind profile's factor (0 = still air)
  double density_profile_sigma = 0.0, density_profile_correlation_km = 0.0;
  std::uint64_t density_profile_seed = 0;
  double initial_vertical_speed_ms = 0.0;  ///< the start's ur in m/s (positive up)
  ActuatorModel actuators;
  SensingLevels sensing;
  std::uint64_t sensing_seed = 0;  ///< the flight's sensor biases and noise
  bool active() const {
    return wind_scale != 0.0 || density_profile_sigma > 0.0 || initial_vertical_speed_ms != 0.0 ||
           actuators.active() || sensing.active();
  }
};

/// Draws a case's stress parameters from `rng` in a fixed order (five draws, whatever is on).
StressCase DrawStress(const StressLevels& levels, std::mt19937_64& rng);

/// What a flight computer measures: per channel a bias drawn once per flight and white noise
/// drawn at each measurement, each sigma relative plus absolute (docs/model.md).
class Sensor {
 public:
  enum Channel { kAltitude = 0, kRadialSpeed, kAlongTrackSpeed, kAcceleration, kChannels };
  Sensor() = default;  ///< exact
  Sensor(const SensingLevels& levels, std::uint64_t seed);
  bool active() const { return levels_.active(); }
  double latency_s() const { return levels_.latency_s; }
  /// The measured value of `value` (altitude km, speeds km/s, acceleration m/s^2).
  double Measure(Channel channel, double value);

 private:
  double Sigma(Channel channel, double value) const;
  SensingLevels levels_;
  std::mt19937_64 rng_;
  std::array<double, kChannels> bias_unit_{};  // biases in units of each channel's sigma
};

/// The recent true states of a flight at the times they were reached, so that a measurement
/// with latency reads the state a stated delay ago: altitude by cubic Hermite interpolation
/// (its derivative ur is part of the state), the speeds linearly.
class StateHistory {
 public:
  struct Point {
    double t_s;
    std::array<double, 3> x;
    double mass_kg;
  };
  void Clear() { points_.clear(); }
  /// Appends the state at t_s (times must not decrease); keeps what `span_s` back needs.
  void Push(double t_s, const std::array<double, 3>& x, double mass_kg, double span_s);
  /// The state at t_s (clamped to the recorded span).
  Point At(double t_s) const;
  bool empty() const { return points_.empty(); }

 private:
  std::deque<Point> points_;
};

}  // namespace titanrl
