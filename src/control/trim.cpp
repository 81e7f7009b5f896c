#include "control/trim.h"

#include <cmath>
#include <nlopt.hpp>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {
const EnumTable<TrimMethod> kTrimMethods = {{"max-lift-to-drag", TrimMethod::kMaxLiftToDrag},
                                            {"nelder-mead", TrimMethod::kNelderMead}};
}  // namespace

TrimMethod ParseTrimMethod(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kTrimMethods);
}

std::string ToString(TrimMethod method) { return EnumName(method, kTrimMethods); }

namespace {

void LevelDerivatives(const FlightModel& model, double altitude_km, double speed_ms,
                      double alpha_rad, double thrust_n, double* dx) {
  const double x[3] = {altitude_km, 0.0, speed_ms / kMetersPerKm};
  model.Derivatives(x, Controls{alpha_rad, thrust_n}, dx, nullptr, nullptr);
}

// Max-L/D alpha at a speed (k depends on Mach) and the thrust that cancels drag along track.
void MaxLiftToDragControls(const FlightModel& model, double altitude_km, double speed_ms,
                           double* alpha_rad, double* thrust_n) {
  const VehicleParams& v = model.vehicle();
  const AtmosphereSample air = model.atmosphere().At(altitude_km);
  const double mach = speed_ms / air.speed_of_sound_ms;
  const double k = model.InducedDragFactor(mach);
  const double cl = std::sqrt(v.cd0 / k);
  *alpha_rad = cl / v.cl_alpha_per_rad;
  const double q = 0.5 * air.density_kgm3 * speed_ms * speed_ms;
  const double drag_n = q * (v.cd0 + k * cl * cl) * v.wetted_area_m2;
  *thrust_n = drag_n / std::cos(*alpha_rad);  // level flight: b_t = cos(alpha) either direction
}

}  // namespace

double LevelFlightResidualMs2(const FlightModel& model, double altitude_km, double speed_ms,
                              double alpha_rad, double thrust_n) {
  double dx[3];
  LevelDerivatives(model, altitude_km, speed_ms, alpha_rad, thrust_n, dx);
  return kMetersPerKm * std::hypot(dx[1], dx[2]);
}

TrimResult TrimLevelFlight(const FlightModel& model, double altitude_km, TrimMethod method) {
  Require(std::isfinite(altitude_km) && altitude_km >= 0.0, "--altitude-km", altitude_km,
          "must be finite and >= 0");
  TrimResult r;
  r.altitude_km = altitude_km;
  const double v_circular_ms = kMetersPerKm * model.CircularSpeedKms(altitude_km);
  if (method == TrimMethod::kMaxLiftToDrag) {
    // radial acceleration as a function of speed: -g at rest, > 0 at orbital speed
    auto radial = [&](double speed_ms) {
      double alpha, thrust, dx[3];
      MaxLiftToDragControls(model, altitude_km, speed_ms, &alpha, &thrust);
      LevelDerivatives(model, altitude_km, speed_ms, alpha, thrust, dx);
      ++r.evaluations;
      return dx[1];
    };
    double lo = 1e-6, hi = v_circular_ms;
    if (!(radial(lo) < 0.0 && radial(hi) > 0.0)) {
      r.message = "no sign change of the radial acceleration between rest and orbital speed";
      return r;
    }
    // bisection to the last representable speed: the residual is then at rounding level
    for (int i = 0; i < 200 && std::nextafter(lo, hi) < hi; ++i) {
      const double mid = 0.5 * (lo + hi);
      (radial(mid) < 0.0 ? lo : hi) = mid;
    }
    const double flo = std::fabs(radial(lo)), fhi = std::fabs(radial(hi));
    r.speed_ms = flo < fhi ? lo : hi;
    MaxLiftToDragControls(model, altitude_km, r.speed_ms, &r.alpha_rad, &r.thrust_n);
    r.converged = true;
    r.message = "alpha at maximum lift-to-drag (equation 15.11); speed by bisection";
  } else {
    // the book's search: fminsearch over [thrust N, speed km/s, alpha rad] minimising |x_dot|
    struct Data {
      const FlightModel* model;
      double altitude_km;
      long* evaluations;
    } data{&model, altitude_km, &r.evaluations};
    auto cost = [](unsigned, const double* p, double*, void* d) {
      auto* data = static_cast<Data*>(d);
      ++*data->evaluations;
      double dx[3];
      LevelDerivatives(*data->model, data->altitude_km, kMetersPerKm * p[1], p[2], p[0], dx);
      return std::sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]);
    };
    nlopt::opt opt(nlopt::LN_NELDERMEAD, 3);
    opt.set_min_objective(cost, &data);
    opt.set_lower_bounds({0.0, 1e-6, -M_PI / 2});
    opt.set_upper_bounds({1e5, v_circular_ms / kMetersPerKm, M_PI / 2});
    opt.set_xtol_rel(1e-14);
    opt.set_ftol_abs(1e-18);
    opt.set_maxeval(20000);
    opt.set_initial_step({100.0, 0.01, 0.01});
    std::vector<double> p = {400.0, 0.06, 0.0};
    double f = 0.0;
    try {
      const nlopt::result res = opt.optimize(p, f);
      r.converged = res > 0;
      r.message = "NLopt Nelder-Mead finished with code " + std::to_string(static_cast<int>(res));
    } catch (const std::exception& e) {
      r.message = std::string("NLopt Nelder-Mead failed: ") + e.what();
    }
    r.thrust_n = p[0];
    r.speed_ms = kMetersPerKm * p[1];
    r.alpha_rad = p[2];
  }
  r.residual_ms2 = LevelFlightResidualMs2(model, altitude_km, r.speed_ms, r.alpha_rad, r.thrust_n);
  return r;
}

}  // namespace titanrl
