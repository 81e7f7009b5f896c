#include "sim/flight_model.h"

#include <cmath>
#include <sstream>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kMinSpeedKms = 1e-9;  // below this aerodynamic forces vanish (docs/model.md)

// Sutherland's law for nitrogen: dynamic viscosity in Pa s.
double NitrogenViscosityPas(double temperature_k) {
  constexpr double mu0 = 1.663e-5, t0 = 273.15, s = 106.7;
  return mu0 * std::pow(temperature_k / t0, 1.5) * (t0 + s) / (temperature_k + s);
}
}  // namespace

namespace {
const EnumTable<ControlSet> kControlSets = {{"alpha", ControlSet::kAlpha},
                                            {"alpha_thrust", ControlSet::kAlphaThrust}};
}  // namespace

ControlSet ParseControlSet(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kControlSets);
}

std::string ToString(ControlSet set) { return EnumName(set, kControlSets); }

namespace {
const EnumTable<ThrustDirection> kThrustDirections = {{"body_axis", ThrustDirection::kBodyAxis},
                                                      {"book_code", ThrustDirection::kBookCode}};
}  // namespace

ThrustDirection ParseThrustDirection(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kThrustDirections);
}

std::string ToString(ThrustDirection direction) { return EnumName(direction, kThrustDirections); }

void Validate(const TouchdownLimits& limits, const std::string& section) {
  Require(std::isfinite(limits.max_vertical_speed_ms) && limits.max_vertical_speed_ms > 0.0,
          section + ".max_vertical_speed_ms", limits.max_vertical_speed_ms,
          "must be finite and > 0");
  Require(std::isfinite(limits.max_horizontal_speed_ms) && limits.max_horizontal_speed_ms > 0.0,
          section + ".max_horizontal_speed_ms", limits.max_horizontal_speed_ms,
          "must be finite and > 0");
}

void Validate(const Planet& planet) {
  // Jupiter's mu is 1.3e8 km^3/s^2 and its radius 7e4 km: beyond 1e10 and 1e6 no body
  // this model describes (the integrator cannot start an orbit whose period is below a step)
  Require(std::isfinite(planet.mu_km3_s2) && planet.mu_km3_s2 > 0.0 && planet.mu_km3_s2 <= 1e10,
          "planet.mu_km3_s2", planet.mu_km3_s2, "must be in (0, 1e10] km^3/s^2");
  Require(std::isfinite(planet.radius_km) && planet.radius_km > 0.0 && planet.radius_km <= 1e6,
          "planet.radius_km", planet.radius_km, "must be in (0, 1e6] km");
}

void Validate(const VehicleParams& v) {
  // bounds far outside any vehicle this model flies, so that a typo (1e308) is an error and not
  // an integrator failure at the first step
  auto within = [](double x, bool zero_allowed, double high, const char* high_text,
                   const char* field, const char* unit) {
    Require(std::isfinite(x) && (zero_allowed ? x >= 0.0 : x > 0.0) && x <= high, field, x,
            std::string("must be in ") + (zero_allowed ? "[0, " : "(0, ") + high_text + "]" + unit);
  };
  within(v.mass_kg, false, 1e7, "1e7", "vehicle.mass_kg", " kg");
  if (!v.constant_mass) {
    Require(std::isfinite(v.propellant_kg) && v.propellant_kg >= 0.0 && v.propellant_kg < v.mass_kg,
            "vehicle.propellant_kg", v.propellant_kg,
            "must be finite, >= 0 and below vehicle.mass_kg (the mass at the start, propellant "
            "included)");
    Require(std::isfinite(v.isp_s) && v.isp_s > 0.0 && v.isp_s <= 1e4, "vehicle.isp_s", v.isp_s,
            "must be in (0, 1e4] s");
  }
  within(v.wetted_area_m2, false, 1e4, "1e4", "vehicle.wetted_area_m2", " m^2");
  within(v.cd0, true, 10.0, "10", "vehicle.cd0", "");
  within(v.aspect_ratio, false, 100.0, "100", "vehicle.aspect_ratio", "");
  Require(
      std::isfinite(v.oswald_efficiency) && v.oswald_efficiency > 0.0 && v.oswald_efficiency <= 1.0,
      "vehicle.oswald_efficiency", v.oswald_efficiency, "must be in (0, 1]");
  within(v.cl_alpha_per_rad, false, 100.0, "100", "vehicle.cl_alpha_per_rad", " per rad");
  const HypersonicOptions& h = v.hypersonic;
  within(h.blend_mach, false, 1e3, "1000", "vehicle.hypersonic.blend_mach", "");
  within(h.blend_width_mach, false, 1e3, "1000", "vehicle.hypersonic.blend_width_mach", "");
  within(h.cd_pi, true, 10.0, "10", "vehicle.hypersonic.cd_pi", "");
  within(h.reference_length_m, true, 1e3, "1000", "vehicle.hypersonic.reference_length_m",
         " m (0 = mean chord)");
}

double Wind::AtKms(double altitude_km, double* slope_per_s) const {
  if (!active()) {
    if (slope_per_s != nullptr) *slope_per_s = 0.0;
    return 0.0;
  }
  double slope_ms_per_km = 0.0;
  const double w_ms = profile->At(altitude_km, scale, &slope_ms_per_km);
  if (slope_per_s != nullptr) *slope_per_s = slope_ms_per_km / kMetersPerKm;
  return w_ms / kMetersPerKm;
}

FlightModel::FlightModel(Planet planet, std::shared_ptr<const Atmosphere> atmosphere,
                         VehicleParams vehicle, Wind wind)
    : planet_(planet), atmosphere_(std::move(atmosphere)), vehicle_(vehicle), wind_(wind) {
  Validate(planet_);
  Validate(vehicle_);
  if (!atmosphere_) throw InputError("atmosphere: a flight model needs an atmosphere");
  k0_ = 1.0 / (kPi * vehicle_.oswald_efficiency * vehicle_.aspect_ratio);
  reference_length_m_ = vehicle_.hypersonic.reference_length_m > 0.0
                            ? vehicle_.hypersonic.reference_length_m
                            : std::sqrt(vehicle_.wetted_area_m2 / vehicle_.aspect_ratio);
}

double FlightModel::InducedDragFactor(double mach) const {
  if (mach < 1.0) return k0_;
  return 0.25 * std::sqrt(mach * mach + 16.0 * k0_ * k0_ * mach - 1.0);
}

double FlightModel::CircularSpeedKms(double altitude_km) const {
  return std::sqrt(planet_.mu_km3_s2 / (planet_.radius_km + altitude_km));
}

FlightPoint FlightModel::Point(const double* x, std::size_t* hint) const {
  if (!wind_.active()) return AirPoint(x, hint);
  const double xa[3] = {x[0], x[1], x[2] - wind_.AtKms(x[0])};
  return AirPoint(xa, hint);
}

void FlightModel::Forces(const double* x, const Controls& u, double* force_n, FlightPoint* point,
                         std::size_t* hint) const {
  if (!wind_.active()) return AirForces(x, u, force_n, point, hint);
  const double xa[3] = {x[0], x[1], x[2] - wind_.AtKms(x[0])};
  AirForces(xa, u, force_n, point, hint);
}

FlightPoint FlightModel::AirPoint(const double* x, std::size_t* hint) const {
  FlightPoint p;
  const AtmosphereSample air = atmosphere_->At(x[0], hint);
  p.density_kgm3 = air.density_kgm3;
  p.temperature_k = air.temperature_k;
  p.speed_of_sound_ms = air.speed_of_sound_ms;
  const double v_kms = std::sqrt(x[1] * x[1] + x[2] * x[2]);
  p.speed_ms = kMetersPerKm * v_kms;
  p.mach = p.speed_ms / air.speed_of_sound_ms;
  p.dynamic_pressure_pa = 0.5 * air.density_kgm3 * p.speed_ms * p.speed_ms;
  p.heating_rate = std::sqrt(air.density_kgm3) * p.speed_ms * p.speed_ms * p.speed_ms;
  p.stagnation_temperature_k =
      air.temperature_k * (1.0 + 0.5 * kRecoveryFactor * (kGamma - 1.0) * p.mach * p.mach);
  return p;
}

void FlightModel::AirForces(const double* x, const Controls& u, double* force_n, FlightPoint* point,
                            std::size_t* hint) const {
  const FlightPoint p = AirPoint(x, hint);
  if (point != nullptr) *point = p;
  const double v_kms = p.speed_ms / kMetersPerKm;
  const double ca = std::cos(u.alpha_rad), sa = std::sin(u.alpha_rad);
  double fr = 0.0, ft = 0.0;
  double ur_hat = 0.0, ut_hat = 1.0;  // at rest: b = (sin a, cos a)
  if (v_kms >= kMinSpeedKms) {
    ur_hat = x[1] / v_kms;
    ut_hat = x[2] / v_kms;
    const double s = vehicle_.wetted_area_m2;
    const double cl = vehicle_.cl_alpha_per_rad * u.alpha_rad;
    const double cd = vehicle_.cd0 + InducedDragFactor(p.mach) * cl * cl;
    double lift_n = p.dynamic_pressure_pa * cl * s;
    double drag_n = p.dynamic_pressure_pa * cd * s;
    const HypersonicOptions& hyp = vehicle_.hypersonic;
    if (hyp.enabled) {
      // Newtonian impact theory (equation 15.9), weighted in smoothly around blend_mach
      const double w = 0.5 * (1.0 + std::tanh((p.mach - hyp.blend_mach) / hyp.blend_width_mach));
      if (w > 0.0) {
        const double rho_v2_s = p.density_kgm3 * p.speed_ms * p.speed_ms * s;
        const double reynolds = p.density_kgm3 * p.speed_ms * reference_length_m_ /
                                NitrogenViscosityPas(p.temperature_k);
        const double friction = 0.075 / (std::pow(reynolds, 0.2) * std::sqrt(p.mach));
        const double lift_newton = rho_v2_s * sa * std::fabs(sa) * ca;
        const double drag_newton = rho_v2_s * (std::fabs(sa * sa * sa) + friction + hyp.cd_pi);
        lift_n = (1.0 - w) * lift_n + w * lift_newton;
        drag_n = (1.0 - w) * drag_n + w * drag_newton;
      }
    }
    if (point != nullptr) point->aero_force_n = std::hypot(lift_n, drag_n);
    // drag along -u_hat, lift along (u_hat_t, -u_hat_r)
    fr = -drag_n * ur_hat + lift_n * ut_hat;
    ft = -drag_n * ut_hat - lift_n * ur_hat;
  }
  double br, bt;
  if (vehicle_.thrust_direction == ThrustDirection::kBodyAxis) {
    br = ur_hat * ca + ut_hat * sa;
    bt = ut_hat * ca - ur_hat * sa;
  } else {
    br = ur_hat * ca - ut_hat * sa;
    bt = ut_hat * ca + ur_hat * sa;
  }
  force_n[0] = fr + u.thrust_n * br;
  force_n[1] = ft + u.thrust_n * bt;
}

void FlightModel::Derivatives(const double* x, double mass_kg, const Controls& u, double* dx,
                              FlightPoint* point, std::size_t* hint) const {
  double force_n[2];
  Forces(x, u, force_n, point, hint);
  const double r = planet_.radius_km + x[0];
  const double to_kms2 = 1.0 / (kMetersPerKm * mass_kg);
  dx[0] = x[1];
  dx[1] = x[2] * x[2] / r - planet_.mu_km3_s2 / (r * r) + force_n[0] * to_kms2;
  dx[2] = -x[1] * x[2] / r + force_n[1] * to_kms2;
}

bool FlightModel::Jacobian(const double* x, double mass_kg, const Controls& u,
                           double jac[kJacobianRows][kJacobianColumns], std::size_t* hint) const {
  if (vehicle_.hypersonic.enabled) return false;
  enum { kH, kUr, kUt, kAlpha, kThrust, kMass };
  for (int i = 0; i < kJacobianRows; ++i) {
    for (int c = 0; c < kJacobianColumns; ++c) jac[i][c] = 0.0;
  }
  AtmosphereSlopes slope;
  const AtmosphereSample air = atmosphere_->At(x[0], hint, &slope);
  // the forces and integrands depend on the air-relative velocity (ur, ut - w(h)); the
  // kinematics on the ground-relative ut_ground
  double wind_slope = 0.0;
  const double ur = x[1], ut_ground = x[2];
  const double ut = wind_.active() ? ut_ground - wind_.AtKms(x[0], &wind_slope) : ut_ground;
  const double v = std::sqrt(ur * ur + ut * ut);  // km/s
  const double ca = std::cos(u.alpha_rad), sa = std::sin(u.alpha_rad);
  // force derivatives d(F_r, F_t)/d(h, ur, ut, alpha, thrust), N per unit
  double dfr[kJacobianColumns] = {}, dft[kJacobianColumns] = {};
  // thrust along b = (ur_hat ca + sigma ut_hat sa, ut_hat ca - sigma ur_hat sa)
  const double sigma = vehicle_.thrust_direction == ThrustDirection::kBodyAxis ? 1.0 : -1.0;
  double ur_hat = 0.0, ut_hat = 1.0;
  if (v >= kMinSpeedKms) {
    ur_hat = ur / v;
    ut_hat = ut / v;
    // speeds: M = 1000 v / a; aerodynamic force = P v (-cd ur + cl ut, -cd ut - cl ur) with
    // P = 0.5 rho S 1e6 (N per (km/s)^2), which is q S (-cd u_hat + cl n_hat)
    const double s = vehicle_.wetted_area_m2;
    const double p = 0.5e6 * air.density_kgm3 * s;
    const double dp_dh = 0.5e6 * slope.density_kgm3_per_km * s;
    const double mach = kMetersPerKm * v / air.speed_of_sound_ms;
    const double dmach[3] = {-mach * slope.speed_of_sound_ms_per_km / air.speed_of_sound_ms,
                             kMetersPerKm * ur_hat / air.speed_of_sound_ms,
                             kMetersPerKm * ut_hat / air.speed_of_sound_ms};
    double k = k0_, dk_dmach = 0.0;
    if (mach >= 1.0) {
      const double root = std::sqrt(mach * mach + 16.0 * k0_ * k0_ * mach - 1.0);
      k = 0.25 * root;
      dk_dmach = (2.0 * mach + 16.0 * k0_ * k0_) / (8.0 * root);
    }
    const double cl = vehicle_.cl_alpha_per_rad * u.alpha_rad;
    const double cd = vehicle_.cd0 + k * cl * cl;
    const double ar = -cd * ur + cl * ut, at = -cd * ut - cl * ur;  // force / (P v)
    const double dv[3] = {0.0, ur_hat, ut_hat};
    for (int c = kH; c <= kUt; ++c) {
      const double dcd = dk_dmach * dmach[c] * cl * cl;
      const double dp = c == kH ? dp_dh : 0.0;
      double dar = -dcd * ur, dat = -dcd * ut;
      if (c == kUr) {
        dar -= cd;
        dat -= cl;
      } else if (c == kUt) {
        dar += cl;
        dat -= cd;
      }
      dfr[c] = dp * v * ar + p * dv[c] * ar + p * v * dar;
      dft[c] = dp * v * at + p * dv[c] * at + p * v * dat;
    }
    const double dcl = vehicle_.cl_alpha_per_rad, dcd = 2.0 * k * cl * dcl;
    dfr[kAlpha] = p * v * (-dcd * ur + dcl * ut);
    dft[kAlpha] = p * v * (-dcd * ut - dcl * ur);
    // the thrust direction turns with the velocity: d(u_hat)/d(ur, ut)
    const double v3 = v * v * v;
    const double dur_hat[2] = {ut * ut / v3, -ur * ut / v3};
    const double dut_hat[2] = {-ur * ut / v3, ur * ur / v3};
    for (int j = 0; j < 2; ++j) {
      dfr[kUr + j] += u.thrust_n * (dur_hat[j] * ca + sigma * dut_hat[j] * sa);
      dft[kUr + j] += u.thrust_n * (dut_hat[j] * ca - sigma * dur_hat[j] * sa);
    }
    // integrands: heating sqrt(rho) (1000 v)^3, q = 0.5 rho (1000 v)^2, T0 = T (1 + c M^2)
    const double heat = std::sqrt(air.density_kgm3) * 1e9 * v * v * v;
    const double q = 0.5e6 * air.density_kgm3 * v * v;
    const double c0 = 0.5 * kRecoveryFactor * (kGamma - 1.0);
    jac[3][kH] = 0.5 * heat * slope.density_kgm3_per_km / air.density_kgm3;
    jac[4][kH] = q * slope.density_kgm3_per_km / air.density_kgm3;
    jac[5][kH] = slope.temperature_k_per_km * (1.0 + c0 * mach * mach) +
                 air.temperature_k * 2.0 * c0 * mach * dmach[0];
    for (int c = kUr; c <= kUt; ++c) {
      jac[3][c] = 3.0 * heat * dv[c] / v;
      jac[4][c] = 2.0 * q * dv[c] / v;
      jac[5][c] = air.temperature_k * 2.0 * c0 * mach * dmach[c];
    }
  } else {
    jac[5][kH] = slope.temperature_k_per_km;
  }
  dfr[kAlpha] += u.thrust_n * (-ur_hat * sa + sigma * ut_hat * ca);
  dft[kAlpha] += u.thrust_n * (-ut_hat * sa - sigma * ur_hat * ca);
  dfr[kThrust] = ur_hat * ca + sigma * ut_hat * sa;
  dft[kThrust] = ut_hat * ca - sigma * ur_hat * sa;
  if (wind_.active()) {
    // d/dh at constant ground speed = d/dh at constant airspeed - w'(h) d/d(ut_air)
    dfr[kH] -= wind_slope * dfr[kUt];
    dft[kH] -= wind_slope * dft[kUt];
    for (int i = 3; i < kJacobianRows; ++i) jac[i][kH] -= wind_slope * jac[i][kUt];
  }
  const double r = planet_.radius_km + x[0];
  const double to_kms2 = 1.0 / (kMetersPerKm * mass_kg);
  jac[0][kUr] = 1.0;
  for (int c = 0; c < kMass; ++c) {
    jac[1][c] = dfr[c] * to_kms2;
    jac[2][c] = dft[c] * to_kms2;
  }
  jac[1][kH] += -ut_ground * ut_ground / (r * r) + 2.0 * planet_.mu_km3_s2 / (r * r * r);
  jac[1][kUt] += 2.0 * ut_ground / r;
  jac[2][kH] += ur * ut_ground / (r * r);
  jac[2][kUr] += -ut_ground / r;
  jac[2][kUt] += -ur / r;
  // the forces accelerate the current mass: d(F / m)/dm = -F / m^2
  double force_n[2];
  Forces(x, u, force_n, nullptr, hint);
  jac[1][kMass] = -force_n[0] * to_kms2 / mass_kg;
  jac[2][kMass] = -force_n[1] * to_kms2 / mass_kg;
  return true;
}

std::shared_ptr<const FlightModel> BuildFlightModel(const Planet& planet,
                                                    const AtmosphereOptions& atmosphere,
                                                    const VehicleParams& vehicle) {
  auto table = std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(atmosphere.table));
  auto model_atmosphere = std::make_shared<const Atmosphere>(
      table, atmosphere.density_interpolation, atmosphere.density_scale);
  return std::make_shared<const FlightModel>(planet, model_atmosphere, vehicle);
}

void ValidateControls(const Controls& u, const std::string& prefix) {
  Require(std::isfinite(u.alpha_rad) && std::fabs(u.alpha_rad) <= kMaxAlphaRad,
          prefix + "alpha_rad", u.alpha_rad, "must be finite and within +-pi/2 rad");
  Require(std::isfinite(u.thrust_n) && u.thrust_n >= 0.0 && u.thrust_n <= kMaxThrustN,
          prefix + "thrust_n", u.thrust_n, "must be finite and in [0, 1e6] N");
}

}  // namespace titanrl
