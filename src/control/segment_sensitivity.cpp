#include "control/segment_sensitivity.h"

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "sim/sundials_stepper.h"

namespace titanrl {

namespace {
// The mass the forces accelerate: the current mass, or the dry mass once a trial point has
// burnt more than the vehicle carries (SegmentIntegrator::Run); the vehicle's mass when it is
// constant.
double ForceMassKg(const VehicleParams& v, double mass_kg) {
  return v.depletes_mass() ? std::max(mass_kg, v.dry_mass_kg()) : v.mass_kg;
}
}  // namespace

SegmentState SegmentDerivative(const FlightModel& model, const SegmentState& z, const Controls& u) {
  SegmentState dz{};
  FlightPoint p;
  model.Derivatives(z.data(), ForceMassKg(model.vehicle(), z[kSegmentMass]), u, dz.data(), &p,
                    nullptr);
  dz[3] = p.heating_rate;
  dz[4] = p.dynamic_pressure_pa;
  dz[5] = p.stagnation_temperature_k;
  dz[kSegmentMass] = model.MassRateKgS(u.thrust_n);
  dz[kSegmentDownrange] = model.DownrangeRateKms(z.data());
  return dz;
}

namespace {
// The integrated values: the flight states, the integrands and the downrange (the Simulator's
// components; y[6] is z's kSegmentDownrange). The mass is not among them: at constant thrust it
// falls linearly, m(t) = m0 + mdot t, and is evaluated exactly.
constexpr int kValues = kIntegratedComponents;
static_assert(kValues == 7, "y = [h, ur, ut, heat, q, T0, downrange]");
// z's index of each integrated value
constexpr int kZIndex[kValues] = {0, 1, 2, 3, 4, 5, kSegmentDownrange};
// scales of the columns for error control: alpha ~ 1 rad, thrust ~ 100 N, h ~ 1 km, speeds ~ 0.1
// km/s, mass ~ 100 kg
constexpr double kColumnScale[kSensitivityColumns] = {1.0, 100.0, 1.0, 0.1, 0.1, 100.0};
// the sensitivity columns integrated: with constant mass none for the mass
int ColumnsOf(const FlightModel& model) {
  return model.vehicle().depletes_mass() ? kSensitivityColumns : kSensitivityColumns - 1;
}
// a segment of a sane trajectory takes a few thousand steps at most; a wild trial point of
// the optimizer fails fast instead of grinding (the solver then shortens its step)
constexpr long kMaxSegmentSteps = 50000;

void Check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("SUNDIALS setup failed in ") + what);
}
}  // namespace

// One integrator memory per system size: the values alone (6) or the values with their five
// sensitivity columns appended (36). The sensitivities are integrated as plain components of
// one system rather than through CVODES's sensitivity module: one fixed-point iteration and
// one set of vector operations per step instead of six, the Jacobian evaluated once per
// right-hand side (measured: 4x faster than CVODES staggered sensitivities here).
// The integrator is the Simulator's choice (IntegratorOptions::method): CVODES Adams or BDF,
// or ARKODE's explicit Dormand-Prince pair, behind the Simulator's SundialsStepper.
struct SegmentIntegrator::Sundials {
  SUNContext ctx = nullptr;
  struct System : SundialsStepper {
    N_Vector y = nullptr;
  };
  System values, augmented;
  ~Sundials() {
    for (System* system : {&values, &augmented}) {
      system->Free();  // before the vector and the context
      if (system->y != nullptr) N_VDestroy(system->y);
    }
    if (ctx != nullptr) SUNContext_Free(&ctx);
  }
};

struct SegmentCallbacks {
  static void DifferenceJacobian(
      const FlightModel& model, const double* z, double mass_kg, const Controls& u,
      double jac[FlightModel::kJacobianRows][FlightModel::kJacobianColumns],
      SegmentIntegrator* self) {
    // h, ur, ut, alpha, thrust, mass
    constexpr double kTypical[6] = {1.0, 0.01, 0.01, 1.0, 100.0, 100.0};
    auto f = [&](const double* x, double m, const Controls& c, double* out) {
      FlightPoint p;
      model.Derivatives(x, m, c, out, &p, nullptr);
      out[3] = p.heating_rate;
      out[4] = p.dynamic_pressure_pa;
      out[5] = p.stagnation_temperature_k;
    };
    for (int c = 0; c < FlightModel::kJacobianColumns; ++c) {
      double zp[3] = {z[0], z[1], z[2]}, zm[3] = {z[0], z[1], z[2]};
      double mp = mass_kg, mm = mass_kg;
      Controls up = u, um = u;
      const double base = c < 3 ? z[c] : (c == 3 ? u.alpha_rad : (c == 4 ? u.thrust_n : mass_kg));
      const double step = 1e-5 * std::max(std::fabs(base), kTypical[c]);
      if (c < 3) {
        zp[c] += step;
        zm[c] -= step;
      } else if (c == 3) {
        up.alpha_rad += step;
        um.alpha_rad -= step;
      } else if (c == 4) {
        up.thrust_n += step;
        um.thrust_n -= step;
      } else {
        mp += step;
        mm -= step;
      }
      double fp[6], fm[6];
      f(zp, mp, up, fp);
      f(zm, mm, um, fm);
      self->rhs_evaluations_ += 2;
      for (int i = 0; i < 6; ++i) jac[i][c] = (fp[i] - fm[i]) / (2.0 * step);
    }
  }
  // z' = f(z, u); with the sensitivity columns appended, S_c' = J S_c (+ df/du for the two
  // control columns) with the model's exact Jacobian J. With the hypersonic blend (no exact
  // Jacobian) J comes from central differences, steps 1e-5 of a typical size (1 km,
  // 0.01 km/s, 1 rad, 100 N): truncation and rounding errors both near 1e-10 relative.
  // With a depleting mass m(t) = m0 + mdot t, the mass enters the columns of thrust
  // (dm/dT = -t / (Isp g0)) and of the initial mass (dm/dm0 = 1) through df/dm, while the
  // forces accelerate it (above the dry mass).
  static int Rhs(realtype t, N_Vector y, N_Vector ydot, void* data) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    ++self->rhs_evaluations_;
    const double* z = N_VGetArrayPointer(y);
    double* dz = N_VGetArrayPointer(ydot);
    const Controls& u = self->controls_;
    const VehicleParams& vehicle = self->model_->vehicle();
    const double mass_kg = self->mass0_kg_ + self->mass_rate_kgs_ * t;
    const double force_mass_kg = ForceMassKg(vehicle, mass_kg);
    FlightPoint p;
    self->model_->Derivatives(z, force_mass_kg, u, dz, &p, &self->hint_);
    dz[3] = p.heating_rate;
    dz[4] = p.dynamic_pressure_pa;
    dz[5] = p.stagnation_temperature_k;
    dz[6] = self->model_->DownrangeRateKms(z);
    if (N_VGetLength(y) == kValues) return 0;
    // d(z_dot) / d(h, ur, ut, alpha, thrust, mass); the downrange's row R ut / (R + h) by hand
    double jac[kValues][FlightModel::kJacobianColumns];
    static_assert(FlightModel::kJacobianRows == kValues - 1, "the model's rows, then downrange");
    if (!self->model_->Jacobian(z, force_mass_kg, u, jac, &self->hint_))
      DifferenceJacobian(*self->model_, z, force_mass_kg, u, jac, self);
    {  // the downrange's row
      const double radius_km = self->model_->planet().radius_km, r_km = radius_km + z[0];
      double* row = jac[kValues - 1];
      std::fill(row, row + FlightModel::kJacobianColumns, 0.0);
      row[0] = -radius_km * z[2] / (r_km * r_km);
      row[2] = radius_km / r_km;
    }
    const bool mass_acts = vehicle.depletes_mass() && mass_kg >= vehicle.dry_mass_kg();
    const int columns = static_cast<int>(N_VGetLength(y) / kValues) - 1;
    for (int c = 0; c < columns; ++c) {
      const double* v = z + kValues * (1 + c);
      double* out = dz + kValues * (1 + c);
      for (int i = 0; i < kValues; ++i) {
        out[i] = jac[i][0] * v[0] + jac[i][1] * v[1] + jac[i][2] * v[2];
      }
      if (c < 2) {  // columns 0 and 1: alpha and thrust
        for (int i = 0; i < kValues; ++i) out[i] += jac[i][3 + c];
      }
      if (mass_acts && (c == 1 || c == 5)) {
        const double dmass = c == 1 ? -t / vehicle.exhaust_speed_ms() : 1.0;
        for (int i = 0; i < kValues; ++i) out[i] += jac[i][5] * dmass;
      }
    }
    return 0;
  }
  // The Simulator's error weights: the integrals get none. The sensitivity columns get none
  // either, unless error control covers them (then CVODES's estimated weights: those of the
  // states for the column scaled by its typical size).
  static int ErrorWeights(N_Vector y, N_Vector ewt, void* data) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    const double* x = N_VGetArrayPointer(y);
    double* w = N_VGetArrayPointer(ewt);
    const sunindextype n = N_VGetLength(y);
    for (sunindextype i = 0; i < n; ++i) w[i] = 0.0;
    FlightStateErrorWeights(self->options_, x, w);
    if (n > kValues && self->sensitivity_error_control_) {
      for (int c = 0; c < n / kValues - 1; ++c) {
        // CVODES's estimated sensitivity weights: scale * w(scale * s)
        const double scale = kColumnScale[c];
        const double* column = x + kValues * (1 + c);
        const double scaled[3] = {scale * column[0], scale * column[1], scale * column[2]};
        double* wc = w + kValues * (1 + c);
        FlightStateErrorWeights(self->options_, scaled, wc);
        for (int i = 0; i < 3; ++i) wc[i] *= scale;
      }
    }
    return 0;
  }
  static void ErrorHandler(int, const char* module, const char* function, char* msg, void* data) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    self->error_ = std::string(module) + " " + function + ": " + msg;
  }
  // g[0] = ur (altitude minima, rising); g[1] = h - target (falling), when watched
  static int Roots(realtype, N_Vector y, realtype* g, void* data) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    const double* x = N_VGetArrayPointer(y);
    g[0] = x[1];
    g[1] = self->watch_altitude_ ? x[0] - self->target_km_ : 1.0;
    return 0;
  }
};

SegmentIntegrator::SegmentIntegrator(std::shared_ptr<const FlightModel> model,
                                     IntegratorOptions options)
    : model_(std::move(model)), options_(options), sun_(std::make_unique<Sundials>()) {
  Validate(options_);
  Sundials& s = *sun_;
  Check(SUNContext_Create(nullptr, &s.ctx), "SUNContext_Create");
  const int augmented = kValues * (1 + ColumnsOf(*model_));  // z and dz/d(column)
  for (auto [system, size] : {std::pair{&s.values, kValues}, std::pair{&s.augmented, augmented}}) {
    system->y = N_VNew_Serial(size, s.ctx);
    N_VConst(0.0, system->y);
    UseNormWithoutDownrange(system->y);
    StepperSetup setup;
    setup.method = options_.method;
    setup.rhs = SegmentCallbacks::Rhs;
    // the same error weights as the Simulator (the sqrt(2) keeps the WRMS norm of the three
    // flight states as for a 3-vector)
    setup.error_weights = SegmentCallbacks::ErrorWeights;
    setup.roots = SegmentCallbacks::Roots;
    setup.root_directions[0] = +1;  // ur rising through zero: an altitude minimum
    setup.root_directions[1] = -1;  // h falling through the target
    setup.error_handler = SegmentCallbacks::ErrorHandler;
    setup.user_data = this;
    setup.max_steps = std::min(options_.max_steps, kMaxSegmentSteps);
    system->Create(setup, s.ctx, system->y);
    if (system->cvode != nullptr) {
      Check(CVodeSetMaxHnilWarns(system->cvode, -1), "CVodeSetMaxHnilWarns");
    }
  }
}

SegmentIntegrator::~SegmentIntegrator() = default;

void SegmentIntegrator::SetSensitivityErrorControl(bool on) { sensitivity_error_control_ = on; }

SegmentResult SegmentIntegrator::Run(const State& x0, double mass0_kg, const Controls& u,
                                     SegmentEnd end, double duration_s, double target_km,
                                     double max_duration_s, bool sensitivities) {
  Sundials::System& system = sensitivities ? sun_->augmented : sun_->values;
  const VehicleParams& vehicle = model_->vehicle();
  const int columns = ColumnsOf(*model_);
  SegmentResult r;
  rhs_evaluations_ = 0;
  error_.clear();
  controls_ = u;
  mass0_kg_ = vehicle.depletes_mass() ? mass0_kg : vehicle.mass_kg;
  mass_rate_kgs_ = model_->MassRateKgS(u.thrust_n);
  if (!std::isfinite(mass0_kg_)) {
    r.message = "segment start mass is not finite";
    return r;
  }
  const bool ground = end == SegmentEnd::kGround || end == SegmentEnd::kDurationOrGround;
  const bool timed = end == SegmentEnd::kDuration || end == SegmentEnd::kDurationOrGround;
  // how the segment ends when the altitude event comes first
  const SegmentEnd event_end = end == SegmentEnd::kDurationOrGround ? SegmentEnd::kGround : end;
  target_km_ = ground ? 0.0 : target_km;
  watch_altitude_ = end != SegmentEnd::kDuration;
  const double t_stop = timed ? duration_s : max_duration_s;
  if (!(t_stop > 0.0)) {
    r.message = "segment duration must be > 0";
    return r;
  }
  if (end == SegmentEnd::kDurationOrGround && x0[0] <= 0.0) {
    // on the ground already (the flight ended in an earlier segment): nothing moves
    r.ok = true;
    r.end = SegmentEnd::kGround;
    for (int i = 0; i < 3; ++i) r.z[i] = x0[i];
    r.z[kSegmentMass] = mass0_kg_;
    for (int c = 2; c < 5; ++c) r.dz[c][c - 2] = 1.0;
    r.dz[5][kSegmentMass] = 1.0;
    return r;
  }
  double* y = N_VGetArrayPointer(system.y);
  N_VConst(0.0, system.y);
  y[0] = x0[0];
  y[1] = x0[1];
  y[2] = x0[2];
  if (sensitivities) {
    for (int c = 2; c < 5; ++c) y[kValues * (1 + c) + (c - 2)] = 1.0;
  }
  // every segment starts afresh (also the step-size estimate), so a segment's numbers do not
  // depend on which segments the same integrator ran before (threads = any count)
  system.Restart(true, 0.0, system.y, SegmentCallbacks::Rhs);
  system.SetStopTime(t_stop);
  // the step limit holds for the whole segment: the integrators count it per call, and a wild
  // trial point can return at altitude minima (ur roots) over and over
  const long first_step = system.NumSteps();
  const long max_steps = std::min(options_.max_steps, kMaxSegmentSteps);
  double t = 0.0;
  while (true) {
    const int flag = system.Integrate(t_stop, system.y, &t);
    if (flag == CV_TOO_MUCH_WORK || system.NumSteps() - first_step > max_steps) {
      r.message = "more than " + std::to_string(max_steps) +
                  " integrator steps in one segment (t = " + std::to_string(t) + " s)";
      r.rhs_evaluations = rhs_evaluations_;
      return r;
    }
    if (flag < 0) {
      r.message = std::string(system.Package()) + " failed with flag " + std::to_string(flag) +
                  " at t = " + std::to_string(t) + (error_.empty() ? "" : ": " + error_);
      r.rhs_evaluations = rhs_evaluations_;
      return r;
    }
    if (!std::isfinite(y[0]) || !std::isfinite(y[1]) || !std::isfinite(y[2])) {
      r.message = "non-finite state at t = " + std::to_string(t);
      r.rhs_evaluations = rhs_evaluations_;
      return r;
    }
    if (flag == CV_ROOT_RETURN) {
      int roots[2] = {0, 0};
      system.RootInfo(roots);
      if (roots[1] != 0) {  // the altitude event ends the segment
        r.end = event_end;
        break;
      }
      if (roots[0] != 0 && (!r.has_minimum || y[0] < r.minimum_altitude_km)) {
        r.has_minimum = true;
        r.minimum_altitude_km = y[0];
        if (sensitivities) {
          // at a minimum ur = 0, so the time shift of the minimum drops out: dh_min = S_h
          for (int c = 0; c < columns; ++c) r.dminimum[c] = y[kValues * (1 + c)];
        }
      }
      continue;
    }
    r.end = timed ? SegmentEnd::kDuration : SegmentEnd::kNone;
    break;
  }
  r.ok = true;
  r.duration_s = t;
  for (int i = 0; i < kValues; ++i) r.z[kZIndex[i]] = y[i];
  r.z[kSegmentMass] = mass0_kg_ + mass_rate_kgs_ * t;
  // the flight ends on the ground: exactly there (the root is found to ~1e-12 km), so that the
  // next segment sees a flight that has ended
  if (end == SegmentEnd::kDurationOrGround && r.end == SegmentEnd::kGround) r.z[0] = 0.0;
  r.rhs_evaluations = rhs_evaluations_;
  if (!sensitivities) return r;
  for (int c = 0; c < columns; ++c) {
    for (int i = 0; i < kValues; ++i) r.dz[c][kZIndex[i]] = y[kValues * (1 + c) + i];
  }
  if (vehicle.depletes_mass()) {  // m = m0 - T t / (Isp g0) at the segment's (fixed) end
    r.dz[1][kSegmentMass] = -t / vehicle.exhaust_speed_ms();
    r.dz[5][kSegmentMass] = 1.0;
  }
  const SegmentState f = SegmentDerivative(*model_, r.z, u);
  if (r.end == SegmentEnd::kDuration || r.end == SegmentEnd::kNone) {
    r.dz_dduration = f;
  } else {
    // event-time correction: the end time moves so that h stays on the target,
    // d tau / d c = -(S_h - d target / d c) / h_dot
    const double h_dot = f[0];
    for (int c = 0; c < kSensitivityColumns; ++c) {
      const double dtau = -r.dz[c][0] / h_dot;
      r.dduration[c] = dtau;
      for (int i = 0; i < static_cast<int>(SegmentState{}.size()); ++i) r.dz[c][i] += f[i] * dtau;
    }
    if (r.end == SegmentEnd::kAltitude) {
      r.dduration_dtarget = 1.0 / h_dot;
      for (int i = 0; i < static_cast<int>(SegmentState{}.size()); ++i)
        r.dz_dtarget[i] = f[i] / h_dot;
    }
  }
  return r;
}

}  // namespace titanrl
