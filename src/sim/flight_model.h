#pragma once
// The point-mass flight model of chapter 15.2 in polar coordinates (equations 15.1-15.18),
// as specified by docs/model.md: lift and drag from a drag polar with Mach-dependent induced drag,
// thrust on the body axis, inverse-square gravity. The optional Newtonian hypersonic model of
// equation 15.9 is blended in around Mach 4. The model is immutable and shared; all mutable
// state (integrator memory, table hints) lives with the caller.

#include <cmath>
#include <cstddef>
#include <memory>
#include <string>

#include "sim/atmosphere.h"
#include "sim/stress.h"
#include "sim/units.h"

namespace titanrl {

/// Central body.
struct Planet {
  double mu_km3_s2 = 8978.14;  ///< gravitational parameter GM (Jacobson et al. 2006)
  double radius_km = 2575.0;   ///< reference radius; altitude h = r - radius_km

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("mu_km3_s2", &mu_km3_s2);
    a("radius_km", &radius_km);
  }
};

/// Direction of the thrust vector.
enum class ThrustDirection {
  kBodyAxis,  ///< velocity direction rotated nose-up by alpha (docs/model.md, equation 15.18 level)
  kBookCode,  ///< the book's released code: rotated the other way (tilts down in level flight)
};
ThrustDirection ParseThrustDirection(const std::string& text, const std::string& field);
std::string ToString(ThrustDirection direction);

/// Newtonian impact-theory aerodynamics (equation 15.9), blended with the drag polar.
struct HypersonicOptions {
  bool enabled = false;             ///< off by default, as in the chapter
  double blend_mach = 4.0;          ///< centre of the blend
  double blend_width_mach = 0.5;    ///< weight = 0.5 (1 + tanh((M - blend_mach) / width))
  double cd_pi = 0.001;             ///< C_D_pi of equation 15.9
  double reference_length_m = 0.0;  ///< Reynolds-number length; 0 = mean chord sqrt(s / AR)

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("enabled", &enabled);
    a("blend_mach", &blend_mach);
    a("blend_width_mach", &blend_width_mach);
    a("cd_pi", &cd_pi);
    a("reference_length_m", &reference_length_m);
  }
};

/// Standard gravity of the rocket equation (m/s^2): exhaust speed = isp_s * kStandardGravityMs2.
inline constexpr double kStandardGravityMs2 = 9.80665;

/// Vehicle parameters. The mass is a state: the engine burns propellant at T / (Isp g0), and
/// lift, drag and thrust accelerate the current mass; when the propellant is gone the engine
/// produces no thrust. With constant_mass (the chapter's model) the mass never changes and
/// thrust costs nothing.
struct VehicleParams {
  double mass_kg = 2000.0;       ///< mass at the start, propellant included
  bool constant_mass = false;    ///< the chapter's model: no propellant, thrust is free
  double propellant_kg = 200.0;  ///< propellant at the start (part of mass_kg)
  double isp_s = 230.0;          ///< specific impulse (hydrazine monopropellant)
  double wetted_area_m2 = 10.0;
  double cd0 = 0.006;
  double aspect_ratio = 1.7;
  double oswald_efficiency = 0.8;
  double cl_alpha_per_rad = 6.283185307179586;  ///< 2 pi, flat plate
  ThrustDirection thrust_direction = ThrustDirection::kBodyAxis;
  HypersonicOptions hypersonic;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("mass_kg", &mass_kg);
    a("constant_mass", &constant_mass);
    a("propellant_kg", &propellant_kg);
    a("isp_s", &isp_s);
    a("wetted_area_m2", &wetted_area_m2);
    a("cd0", &cd0);
    a("aspect_ratio", &aspect_ratio);
    a("oswald_efficiency", &oswald_efficiency);
    a("cl_alpha_per_rad", &cl_alpha_per_rad);
    a("thrust_direction", &thrust_direction, ParseThrustDirection);
    a.Table("hypersonic", &hypersonic);
  }
  /// Whether the mass changes with the thrust (the propellant model is on).
  bool depletes_mass() const { return !constant_mass; }
  /// The mass when the propellant is gone (the whole mass with constant_mass).
  double dry_mass_kg() const { return constant_mass ? mass_kg : mass_kg - propellant_kg; }
  /// Effective exhaust speed Isp g0 (m/s).
  double exhaust_speed_ms() const { return isp_s * kStandardGravityMs2; }
};

/// Validates vehicle parameters; throws InputError naming the field.
void Validate(const VehicleParams& vehicle);
void Validate(const Planet& planet);

/// The touchdown of a soft landing: the optimizer's constraints, the environment's reward and
/// success, and the evaluator's success all use these limits.
struct TouchdownLimits {
  double max_vertical_speed_ms = 1.5;    ///< sink rate at touchdown at most this (m/s, down)
  double max_horizontal_speed_ms = 3.0;  ///< along-track speed at touchdown at most this, m/s
  /// Whether a touchdown at these speeds (vertical positive down) is soft.
  bool Soft(double vertical_ms, double horizontal_ms) const {
    return vertical_ms <= max_vertical_speed_ms &&
           std::fabs(horizontal_ms) <= max_horizontal_speed_ms;
  }
};
/// Throws InputError naming `section`.max_vertical_speed_ms or .max_horizontal_speed_ms.
void Validate(const TouchdownLimits& limits, const std::string& section);

/// The box of the controls a controller may set, and the thrust when it sets alpha alone
/// (the optimizer's [optimal_control] and the environment's [environment] keys).
struct ControlBounds {
  double alpha_min_deg = 0.0;
  double alpha_max_deg = 45.0;
  double thrust_min_n = 0.0;
  double thrust_max_n = 400.0;
  double fixed_thrust_n = 0.0;  ///< thrust when only alpha is set
};

/// The controls a controller sets: alpha alone (thrust held fixed) or alpha and
/// thrust (the optimizer's controls and the policy's actions).
enum class ControlSet { kAlpha, kAlphaThrust };
ControlSet ParseControlSet(const std::string& text, const std::string& field);
std::string ToString(ControlSet set);

/// Control inputs, held constant over an interval.
struct Controls {
  double alpha_rad = 0.0;  ///< angle of attack
  double thrust_n = 0.0;   ///< thrust magnitude
};

/// The widest controls any flight accepts (a constant control, a schedule, a solution file):
/// |alpha| <= pi/2 and thrust in [0, kMaxThrustN].
constexpr double kMaxAlphaRad = 1.5707963267948966;
constexpr double kMaxThrustN = 1e6;

/// Throws InputError naming `prefix` + "alpha_rad" or `prefix` + "thrust_n" unless `u` is
/// finite and within those bounds (`prefix` ends with its separator: "row 3 ", "segments[2].").
void ValidateControls(const Controls& u, const std::string& prefix);

/// Derived quantities at one state (the figures of merit of docs/model.md).
struct FlightPoint {
  double density_kgm3 = 0.0;
  double temperature_k = 0.0;
  double speed_of_sound_ms = 0.0;
  double speed_ms = 0.0;
  double mach = 0.0;
  double dynamic_pressure_pa = 0.0;
  double heating_rate = 0.0;  ///< sqrt(rho) v^3, rho kg/m^3, v m/s (equation 15.22)
  double stagnation_temperature_k = 0.0;
  double aero_force_n = 0.0;  ///< magnitude of lift plus drag (set by Forces; 0 from Point)
};

/// Recovery factor and ratio of specific heats of the stagnation temperature (equation 15.21).
inline constexpr double kRecoveryFactor = 0.88;
inline constexpr double kGamma = 1.4;

/// The along-track wind a flight meets: a profile times a case's factor (none by default).
struct Wind {
  std::shared_ptr<const WindProfile> profile;
  double scale = 0.0;
  bool active() const { return profile != nullptr && scale != 0.0; }
  /// The wind in km/s at altitude_km; `slope` (may be null) its altitude derivative (1/s).
  double AtKms(double altitude_km, double* slope_per_s = nullptr) const;
};

/// Everything the right-hand side needs, immutable once built. With a wind, lift, drag, the
/// body axis and the figures of merit (Mach, q, heating) use the air-relative velocity
/// (ur, ut - w); gravity, the kinematics and the state stay ground-relative.
class FlightModel {
 public:
  FlightModel(Planet planet, std::shared_ptr<const Atmosphere> atmosphere, VehicleParams vehicle,
              Wind wind = {});

  /// State derivative of x = [h km, ur km/s, ut km/s] (altitude rather than radius, so that the
  /// integrator's tolerances hold millimetres near the ground) for a vehicle of mass_kg
  /// producing u.thrust_n. Writes dx[3]; optionally the flight point. `hint` caches the
  /// atmosphere interval (may be null).
  void Derivatives(const double* x, double mass_kg, const Controls& u, double* dx,
                   FlightPoint* point, std::size_t* hint) const;
  /// The same at the vehicle's initial mass (vehicle().mass_kg).
  void Derivatives(const double* x, const Controls& u, double* dx, FlightPoint* point,
                   std::size_t* hint) const {
    Derivatives(x, vehicle_.mass_kg, u, dx, point, hint);
  }

  /// Mass rate (kg/s, <= 0) while producing thrust_n: -T / (Isp g0), 0 with constant mass.
  double MassRateKgS(double thrust_n) const {
    return vehicle_.constant_mass ? 0.0 : -thrust_n / vehicle_.exhaust_speed_ms();
  }

  /// Columns of Jacobian().
  static constexpr int kJacobianColumns = 6;  ///< h, ur, ut, alpha, thrust, mass
  /// Rows: h_dot, ur_dot, ut_dot, heating rate, dynamic pressure, stagnation temperature.
  static constexpr int kJacobianRows = 6;

  /// Exact derivatives of the state derivative and of the three integrands (rows) with
  /// respect to h km, ur km/s, ut km/s, alpha rad, thrust N and mass kg (columns), at state x
  /// and mass_kg. The atmosphere's derivative is one-sided at table nodes. Returns false (and
  /// leaves `jacobian` untouched) when the hypersonic blend is enabled: callers difference then.
  bool Jacobian(const double* x, double mass_kg, const Controls& u,
                double jacobian[kJacobianRows][kJacobianColumns], std::size_t* hint) const;

  /// Aerodynamic and thrust force in N, radial and tangential components, at state x.
  void Forces(const double* x, const Controls& u, double* force_n, FlightPoint* point,
              std::size_t* hint) const;

  /// Figures of merit at state x (no forces), from the air-relative speed.
  FlightPoint Point(const double* x, std::size_t* hint = nullptr) const;

  /// Induced-drag factor k(M) (docs/model.md).
  double InducedDragFactor(double mach) const;

  /// Circular-orbit speed at altitude (km/s).
  double CircularSpeedKms(double altitude_km) const;

  /// The rate of the ground distance flown at x = [h, ur, ut]: R ut / (R + h), km/s along the
  /// surface (the ground track's speed; ut is ground-relative).
  double DownrangeRateKms(const double* x) const {
    return planet_.radius_km * x[2] / (planet_.radius_km + x[0]);
  }

  const Planet& planet() const { return planet_; }
  const Atmosphere& atmosphere() const { return *atmosphere_; }
  const VehicleParams& vehicle() const { return vehicle_; }
  const Wind& wind() const { return wind_; }
  std::shared_ptr<const Atmosphere> atmosphere_ptr() const { return atmosphere_; }

 private:
  // Point and Forces of the air-relative state xa = (h, ur, ut - w)
  FlightPoint AirPoint(const double* xa, std::size_t* hint) const;
  void AirForces(const double* xa, const Controls& u, double* force_n, FlightPoint* point,
                 std::size_t* hint) const;
  Planet planet_;
  std::shared_ptr<const Atmosphere> atmosphere_;
  VehicleParams vehicle_;
  Wind wind_;
  double k0_;                  // 1 / (pi e AR)
  double reference_length_m_;  // for the hypersonic Reynolds number
};

/// The [atmosphere] section of a config: which table, how density is interpolated, and a
/// density scale (the dispersions' multiplier).
struct AtmosphereOptions {
  std::string table = "justus_braun_2007";  ///< built-in table name or CSV path
  DensityInterpolation density_interpolation = DensityInterpolation::kLogLinear;
  double density_scale = 1.0;  ///< multiplies the table's density (dispersions)

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("table", &table);
    a("density_interpolation", &density_interpolation, ParseDensityInterpolation);
    a("density_scale", &density_scale);
  }
};

/// The shared, immutable flight model of a planet, an atmosphere and a vehicle (loads the
/// table: InputError naming it when it is not a valid table).
std::shared_ptr<const FlightModel> BuildFlightModel(const Planet& planet,
                                                    const AtmosphereOptions& atmosphere,
                                                    const VehicleParams& vehicle);

}  // namespace titanrl
