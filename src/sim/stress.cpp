#include "sim/stress.h"

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace titanrl {

namespace {
constexpr double kTwoPi = 6.283185307179586;
}  // namespace

WindProfile::WindProfile(std::string name, std::vector<double> altitude_km,
                         std::vector<double> wind_ms)
    : name_(std::move(name)), altitude_km_(std::move(altitude_km)), wind_ms_(std::move(wind_ms)) {
  Require(altitude_km_.size() >= 2 && altitude_km_.size() == wind_ms_.size(), name_ + " nodes",
          altitude_km_.size(), "must be at least two altitudes with one wind each");
  for (std::size_t k = 0; k < altitude_km_.size(); ++k) {
    Require(std::isfinite(altitude_km_[k]) && (k == 0 || altitude_km_[k] > altitude_km_[k - 1]),
            name_ + " altitude_km[" + std::to_string(k) + "]", altitude_km_[k],
            "must be finite and increasing");
    Require(std::isfinite(wind_ms_[k]), name_ + " wind_ms[" + std::to_string(k) + "]", wind_ms_[k],
            "must be finite");
  }
}

WindProfile WindProfile::HuygensZonal() {
  // altitude km and eastward (prograde) wind m/s, read from the Doppler Wind Experiment's
  // published profile (Bird et al. 2005, figure 2; Folkner et al. 2006 near the surface)
  return WindProfile("huygens_dwe_2005", {0,  1,  3,  5,  7,  10,  15,  20,  30,  40,
                                          50, 60, 70, 80, 90, 100, 110, 125, 140, 150},
                     {0.0,  -0.5, -1.0, -0.5, 0.0, 3.0,  6.0,  12.0,  25.0,  35.0,
                      45.0, 35.0, 15.0, 5.0,  5.0, 20.0, 70.0, 105.0, 100.0, 100.0});
}

double WindProfile::At(double h, double scale, double* slope) const {
  const std::size_t n = altitude_km_.size();
  if (slope != nullptr) *slope = 0.0;
  if (!(h > altitude_km_[0])) return scale * wind_ms_[0];
  if (h >= altitude_km_[n - 1]) return scale * wind_ms_[n - 1];
  const std::size_t i = static_cast<std::size_t>(
      std::upper_bound(altitude_km_.begin(), altitude_km_.end(), h) - altitude_km_.begin() - 1);
  const double per_km = (wind_ms_[i + 1] - wind_ms_[i]) / (altitude_km_[i + 1] - altitude_km_[i]);
  if (slope != nullptr) *slope = scale * per_km;
  return scale * (wind_ms_[i] + per_km * (h - altitude_km_[i]));
}

DensityPerturbation::DensityPerturbation(double sigma, double correlation_km, std::uint64_t seed)
    : sigma_(sigma), correlation_km_(correlation_km), seed_(seed) {
  Require(std::isfinite(sigma) && sigma >= 0.0, "density perturbation sigma", sigma,
          "must be finite and >= 0");
  Require(std::isfinite(correlation_km) && correlation_km > 0.0,
          "density perturbation correlation_km", correlation_km, "must be finite and > 0");
  // a squared-exponential covariance exp(-d^2 / (2 L^2)) is the Fourier transform of a normal
  // spectrum of wavenumbers with standard deviation 1 / L
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> wavenumber(0.0, 1.0 / correlation_km);
  std::uniform_real_distribution<double> phase(0.0, kTwoPi);
  for (int i = 0; i < kComponents; ++i) {
    wavenumber_per_km_[i] = wavenumber(rng);
    phase_rad_[i] = phase(rng);
  }
}

double DensityPerturbation::Delta(double h, double* slope) const {
  if (slope != nullptr) *slope = 0.0;
  if (!active()) return 0.0;
  const double amplitude = sigma_ * std::sqrt(2.0 / kComponents);
  double delta = 0.0, d = 0.0;
  for (int i = 0; i < kComponents; ++i) {
    const double arg = wavenumber_per_km_[i] * h + phase_rad_[i];
    delta += std::cos(arg);
    d -= wavenumber_per_km_[i] * std::sin(arg);
  }
  if (slope != nullptr) *slope = amplitude * d;
  return amplitude * delta;
}

StressLevels StressLevels::Scaled(double f) const {
  StressLevels s = *this;
  s.density_profile_sigma *= f;
  s.wind_scale_max *= f;
  s.entry_vertical_speed_max_ms *= f;
  s.alpha_time_constant_s *= f;
  // a slower actuator at a higher level: the rate limit is divided (0 stays unlimited)
  s.alpha_rate_limit_deg_s = f > 0.0 ? s.alpha_rate_limit_deg_s / f : 0.0;
  s.thrust_time_constant_s *= f;
  s.thrust_error *= f;
  SensingLevels& n = s.sensing;
  n.altitude_relative *= f;
  n.altitude_absolute_m *= f;
  n.speed_relative *= f;
  n.speed_absolute_ms *= f;
  n.acceleration_relative *= f;
  n.acceleration_absolute_ms2 *= f;
  n.latency_s *= f;
  return s;
}

void Validate(const StressLevels& v, const std::string& section) {
  const std::string p = section + ".";
  auto within = [&](double x, double high, const char* name, const char* rule) {
    Require(std::isfinite(x) && x >= 0.0 && x <= high, p + name, x, rule);
  };
  within(v.density_profile_sigma, 1.0, "density_profile_sigma", "must be in [0, 1] (0 = off)");
  Require(std::isfinite(v.density_profile_correlation_km) &&
              v.density_profile_correlation_km > 0.0 && v.density_profile_correlation_km <= 1000.0,
          p + "density_profile_correlation_km", v.density_profile_correlation_km,
          "must be in (0, 1000] km");
  within(v.wind_scale_max, 10.0, "wind_scale_max", "must be in [0, 10] (0 = still air)");
  within(v.entry_vertical_speed_max_ms, 1000.0, "entry_vertical_speed_max_ms",
         "must be in [0, 1000] m/s");
  within(v.alpha_time_constant_s, 100.0, "alpha_time_constant_s",
         "must be in [0, 100] s (0 = alpha acts at once)");
  within(v.alpha_rate_limit_deg_s, 1e4, "alpha_rate_limit_deg_s",
         "must be in [0, 1e4] deg/s (0 = unlimited)");
  Require(v.alpha_rate_limit_deg_s == 0.0 || v.alpha_time_constant_s > 0.0,
          p + "alpha_time_constant_s", v.alpha_time_constant_s,
          "must be > 0 where alpha_rate_limit_deg_s is set (the rate limit acts on the lag)");
  within(v.thrust_time_constant_s, 100.0, "thrust_time_constant_s",
         "must be in [0, 100] s (0 = thrust acts at once)");
  Require(std::isfinite(v.thrust_error) && v.thrust_error >= 0.0 && v.thrust_error < 0.5,
          p + "thrust_error", v.thrust_error, "must be in [0, 0.5)");
  const SensingLevels& n = v.sensing;
  within(n.altitude_relative, 0.5, "altitude_noise_relative", "must be in [0, 0.5]");
  within(n.altitude_absolute_m, 1e5, "altitude_noise_m", "must be in [0, 1e5] m");
  within(n.speed_relative, 0.5, "speed_noise_relative", "must be in [0, 0.5]");
  within(n.speed_absolute_ms, 1e3, "speed_noise_ms", "must be in [0, 1000] m/s");
  within(n.acceleration_relative, 0.5, "acceleration_noise_relative", "must be in [0, 0.5]");
  within(n.acceleration_absolute_ms2, 100.0, "acceleration_noise_ms2", "must be in [0, 100] m/s^2");
  within(n.bias_fraction, 10.0, "sensor_bias_fraction", "must be in [0, 10]");
  within(n.latency_s, 60.0, "sensor_latency_s", "must be in [0, 60] s");
}

StressCase DrawStress(const StressLevels& levels, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  StressCase c;
  const double wind = unit(rng);
  const std::uint64_t profile_seed = rng();
  const double vertical = unit(rng);
  const double thrust = unit(rng);
  const std::uint64_t sensing_seed = rng();
  c.wind_scale = levels.wind_scale_max * wind;
  if (levels.density_profile_sigma > 0.0) {
    c.density_profile_sigma = levels.density_profile_sigma;
    c.density_profile_correlation_km = levels.density_profile_correlation_km;
    c.density_profile_seed = profile_seed;
  }
  c.initial_vertical_speed_ms = levels.entry_vertical_speed_max_ms * vertical;
  c.actuators.alpha_time_constant_s = levels.alpha_time_constant_s;
  c.actuators.alpha_rate_limit_rad_s = levels.alpha_rate_limit_deg_s * kDegToRad;
  c.actuators.thrust_time_constant_s = levels.thrust_time_constant_s;
  c.actuators.thrust_scale = 1.0 + levels.thrust_error * thrust;
  c.sensing = levels.sensing;
  if (levels.sensing.active()) c.sensing_seed = sensing_seed;
  return c;
}

Sensor::Sensor(const SensingLevels& levels, std::uint64_t seed) : levels_(levels), rng_(seed) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (double& b : bias_unit_) b = levels_.bias_fraction * normal(rng_);
}

double Sensor::Sigma(Channel c, double value) const {
  const SensingLevels& n = levels_;
  switch (c) {
    case kAltitude:
      return n.altitude_relative * std::fabs(value) + n.altitude_absolute_m / kMetersPerKm;
    case kRadialSpeed:
    case kAlongTrackSpeed:
      return n.speed_relative * std::fabs(value) + n.speed_absolute_ms / kMetersPerKm;
    case kAcceleration:
      return n.acceleration_relative * std::fabs(value) + n.acceleration_absolute_ms2;
    default:
      return 0.0;
  }
}

double Sensor::Measure(Channel c, double value) {
  const double sigma = Sigma(c, value);
  if (!(sigma > 0.0)) return value;
  std::normal_distribution<double> normal(0.0, 1.0);
  return value + sigma * (bias_unit_[c] + normal(rng_));
}

void StateHistory::Push(double t_s, const std::array<double, 3>& x, double mass_kg, double span_s) {
  if (!points_.empty() && t_s <= points_.back().t_s)
    points_.back() = {t_s, x, mass_kg};
  else
    points_.push_back({t_s, x, mass_kg});
  // keep one point at or before t_s - span_s
  while (points_.size() > 2 && points_[1].t_s <= t_s - span_s) points_.pop_front();
}

StateHistory::Point StateHistory::At(double t_s) const {
  Require(!points_.empty(), "StateHistory::At", "(empty)", "needs a recorded state");
  if (t_s >= points_.back().t_s) return points_.back();
  if (t_s <= points_.front().t_s) return points_.front();
  std::size_t i = points_.size() - 2;
  while (points_[i].t_s > t_s) --i;
  const Point& a = points_[i];
  const Point& b = points_[i + 1];
  const double dt = b.t_s - a.t_s;
  const double s = (t_s - a.t_s) / dt;
  Point p;
  p.t_s = t_s;
  // cubic Hermite on h with h' = ur km/s at both ends
  const double h00 = (1 + 2 * s) * (1 - s) * (1 - s), h10 = s * (1 - s) * (1 - s);
  const double h01 = s * s * (3 - 2 * s), h11 = s * s * (s - 1);
  p.x[0] = h00 * a.x[0] + h10 * dt * a.x[1] + h01 * b.x[0] + h11 * dt * b.x[1];
  p.x[1] = a.x[1] + s * (b.x[1] - a.x[1]);
  p.x[2] = a.x[2] + s * (b.x[2] - a.x[2]);
  p.mass_kg = a.mass_kg + s * (b.mass_kg - a.mass_kg);
  return p;
}

}  // namespace titanrl
