#include "sim/simulator.h"

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "sim/sundials_stepper.h"
#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {
const EnumTable<IntegratorMethod> kIntegratorMethods = {{"adams", IntegratorMethod::kAdams},
                                                        {"bdf", IntegratorMethod::kBdf},
                                                        {"erk", IntegratorMethod::kErk}};
}  // namespace

IntegratorMethod ParseIntegratorMethod(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kIntegratorMethods);
}

std::string ToString(IntegratorMethod method) { return EnumName(method, kIntegratorMethods); }

void Validate(const IntegratorOptions& o) {
  Require(std::isfinite(o.rtol) && o.rtol > 0.0 && o.rtol < 1.0, "integrator.rtol", o.rtol,
          "must be in (0, 1)");
  // an absolute tolerance of a kilometre or a km/s would accept any step: the flight would be
  // the integrator's noise
  Require(std::isfinite(o.atol_altitude_km) && o.atol_altitude_km > 0.0 && o.atol_altitude_km < 1.0,
          "integrator.atol_altitude_km", o.atol_altitude_km, "must be in (0, 1) km");
  Require(std::isfinite(o.atol_speed_kms) && o.atol_speed_kms > 0.0 && o.atol_speed_kms < 1.0,
          "integrator.atol_speed_kms", o.atol_speed_kms, "must be in (0, 1) km/s");
  Require(o.max_steps > 0, "integrator.max_steps", o.max_steps, "must be > 0");
  Require(std::isfinite(o.max_step_s) && o.max_step_s >= 0.0, "integrator.max_step_s", o.max_step_s,
          "must be finite and >= 0 (0 = unlimited)");
}

void FlightStateErrorWeights(const IntegratorOptions& o, const double* x, double* w) {
  constexpr double kSqrt2 = 1.4142135623730951;
  w[0] = kSqrt2 / (o.rtol * std::fabs(x[0]) + o.atol_altitude_km);
  w[1] = kSqrt2 / (o.rtol * std::fabs(x[1]) + o.atol_speed_kms);
  w[2] = kSqrt2 / (o.rtol * std::fabs(x[2]) + o.atol_speed_kms);
}

State CircularOrbit(const FlightModel& model, double altitude_km) {
  Require(std::isfinite(altitude_km) && altitude_km >= 0.0, "initial altitude_km", altitude_km,
          "must be finite and >= 0");
  return {altitude_km, 0.0, model.CircularSpeedKms(altitude_km)};
}

State DispersedStart(const FlightModel& model, double altitude_km, double along_track_scale,
                     double radial_speed_ms) {
  State x0 = CircularOrbit(model, altitude_km);
  x0[2] *= along_track_scale;
  if (radial_speed_ms != 0.0) x0[1] = radial_speed_ms / kMetersPerKm;
  return x0;
}

std::string ToString(SimStatus status) {
  switch (status) {
    case SimStatus::kRunning:
      return "running";
    case SimStatus::kTouchdown:
      return "touchdown";
    case SimStatus::kTimeLimit:
      return "time_limit";
    case SimStatus::kStepLimit:
      return "step_limit";
    case SimStatus::kNonFinite:
      return "non_finite_state";
    case SimStatus::kIntegratorFailure:
      return "integrator_failure";
  }
  return "unknown";
}

double TrajectoryRecorder::NextSampleTime() const {
  if (interval_s_ <= 0.0) return std::numeric_limits<double>::infinity();
  const double next = static_cast<double>(next_index_) * interval_s_;
  return fine_ ? std::min(next, static_cast<double>(next_fine_index_) * fine_interval_s_) : next;
}

void TrajectoryRecorder::Sample(const TrajectorySample& sample, bool final) {
  const double t_s = sample.t_s;
  const State& x = sample.x;
  // avoid a duplicate when the final point coincides with the last sample
  if (final && !samples_.empty() && samples_.back().t_s == t_s) samples_.pop_back();
  samples_.push_back(sample);
  if (interval_s_ > 0.0) {
    while (static_cast<double>(next_index_) * interval_s_ <= t_s) ++next_index_;
  }
  fine_ = fine_ || (fine_interval_s_ > 0.0 && x[0] < fine_below_km_);
  if (fine_) {
    next_fine_index_ =
        std::max(next_fine_index_, static_cast<long>(std::floor(t_s / fine_interval_s_)));
    while (static_cast<double>(next_fine_index_) * fine_interval_s_ <= t_s) ++next_fine_index_;
  }
}

double ProbeObserver::NextSampleTime() const {
  const double inner =
      inner_ != nullptr ? inner_->NextSampleTime() : std::numeric_limits<double>::infinity();
  return caught_ ? inner : std::min(inner, probe_t_s_);
}

void ProbeObserver::Sample(const TrajectorySample& sample, bool final) {
  if (!caught_ && sample.t_s >= probe_t_s_) {
    caught_ = sample.t_s == probe_t_s_;
    x_ = sample.x;
    mass_kg_ = sample.mass_kg;
  }
  if (inner_ != nullptr && (final || sample.t_s >= inner_->NextSampleTime()))
    inner_->Sample(sample, final);
}

SimStatus DelayedView::Advance(Simulator& sim, const Controls& u, double t_stop_s,
                               TrajectoryObserver* observer) {
  if (!(latency_s_ > 0.0 && t_stop_s - latency_s_ > sim.time_s()))
    return sim.Advance(u, t_stop_s, observer);
  ProbeObserver probe(observer, t_stop_s - latency_s_);
  const SimStatus status = sim.Advance(u, t_stop_s, &probe);
  if (probe.caught())
    history_.Push(probe.probe_time_s(), probe.state(), probe.mass_kg(), latency_s_);
  return status;
}

StateHistory::Point DelayedView::Seen(const Simulator& sim) {
  if (!(latency_s_ > 0.0)) return {sim.time_s(), sim.state(), sim.mass_kg()};
  history_.Push(sim.time_s(), sim.state(), sim.mass_kg(), latency_s_);
  return history_.At(sim.time_s() - latency_s_);
}

// SUNDIALS objects owned by one simulator, created once; the stepper is CVODES (adams, bdf)
// or ARKODE's ERKStep (erk).
struct Simulator::Sundials : SundialsStepper {
  SUNContext ctx = nullptr;
  // y = [h, ur, ut, heat integral, q integral, T0 integral, downrange km]
  N_Vector y = nullptr, scratch = nullptr;

  ~Sundials() {
    Free();  // before the vectors and the context
    for (N_Vector v : {y, scratch}) {
      if (v != nullptr) N_VDestroy(v);
    }
    if (ctx != nullptr) SUNContext_Free(&ctx);
  }
};

struct SimulatorCallbacks {
  // the flight model plus the integrands of the three time integrals, from one evaluation
  static int Rhs(realtype t, N_Vector y, N_Vector ydot, void* user_data) {
    auto* sim = static_cast<Simulator*>(user_data);
    ++sim->rhs_evaluations_;
    double* dx = N_VGetArrayPointer(ydot);
    FlightPoint p;
    const double mass_kg = sim->MassAt(t);
    if (sim->actuators_.active()) {
      sim->model_->Derivatives(N_VGetArrayPointer(y), mass_kg, sim->ActuatedAt(t), dx, &p,
                               &sim->hint_);
    } else {
      sim->model_->Derivatives(N_VGetArrayPointer(y), mass_kg, sim->u_, dx, &p, &sim->hint_);
    }
    dx[3] = p.heating_rate;
    dx[4] = p.dynamic_pressure_pa;
    dx[5] = p.stagnation_temperature_k;
    dx[6] = sim->model_->DownrangeRateKms(N_VGetArrayPointer(y));
    // peaks over every evaluation point on or above the ground (these lie on the computed
    // trajectory to within the local error tolerance)
    if (N_VGetArrayPointer(y)[0] >= 0.0) {
      Peaks& peaks = sim->peaks_;
      peaks.heating_rate = std::max(peaks.heating_rate, p.heating_rate);
      peaks.dynamic_pressure_pa = std::max(peaks.dynamic_pressure_pa, p.dynamic_pressure_pa);
      peaks.stagnation_temperature_k =
          std::max(peaks.stagnation_temperature_k, p.stagnation_temperature_k);
      peaks.aero_deceleration_g =
          std::max(peaks.aero_deceleration_g, p.aero_force_n / (mass_kg * kStandardGravityMs2));
      if (t >= sim->start_time_s_ + kDescentPeaksAfterS) {
        peaks.descent_heating_rate = std::max(peaks.descent_heating_rate, p.heating_rate);
        peaks.descent_dynamic_pressure_pa =
            std::max(peaks.descent_dynamic_pressure_pa, p.dynamic_pressure_pa);
      }
    }
    return 0;
  }
  // Error weights of the flight states as CVODES's scalar-rtol / vector-atol rule would give
  // for a 3-vector (the sqrt(2) undoes the WRMS norm's division by 6 instead of 3); the
  // integrals get weight 0: they follow the states without steering the step size, exactly
  // as CVODES quadratures without error control, at half the vector-operation overhead.
  static int ErrorWeights(N_Vector y, N_Vector ewt, void* user_data) {
    auto* sim = static_cast<Simulator*>(user_data);
    double* w = N_VGetArrayPointer(ewt);
    FlightStateErrorWeights(sim->options_, N_VGetArrayPointer(y), w);
    w[3] = w[4] = w[5] = w[6] = 0.0;
    return 0;
  }
  // g[0] = h (falling through zero is contact); g[1] = ur (rising through zero is a minimum)
  static int Roots(realtype, N_Vector y, realtype* g, void*) {
    const double* x = N_VGetArrayPointer(y);
    g[0] = x[0];
    g[1] = x[1];
    return 0;
  }
  static void ErrorHandler(int, const char* module, const char* function, char* msg,
                           void* user_data) {
    auto* sim = static_cast<Simulator*>(user_data);
    sim->cvode_error_ = std::string(module) + " " + function + ": " + msg;
  }
};

namespace {
void Check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("SUNDIALS setup failed in ") + what);
}
}  // namespace

Simulator::Simulator(std::shared_ptr<const FlightModel> model, IntegratorOptions options)
    : model_(std::move(model)), options_(options), sun_(std::make_unique<Sundials>()) {
  Validate(options_);
  Sundials& s = *sun_;
  Check(SUNContext_Create(nullptr, &s.ctx), "SUNContext_Create");
  s.y = N_VNew_Serial(kIntegratedComponents, s.ctx);
  s.scratch = N_VNew_Serial(kIntegratedComponents, s.ctx);
  // one loop per fused vector operation (the integrators' linear combinations of stages and
  // history) instead of a chain of generic ones: the same arithmetic in the same order
  Check(N_VEnableFusedOps_Serial(s.y, SUNTRUE), "N_VEnableFusedOps_Serial");
  UseNormWithoutDownrange(s.y);
  N_VConst(0.0, s.y);
  StepperSetup setup;
  setup.method = options_.method;
  setup.rhs = SimulatorCallbacks::Rhs;
  setup.error_weights = SimulatorCallbacks::ErrorWeights;
  setup.roots = SimulatorCallbacks::Roots;
  setup.root_directions[0] = -1;  // h falling through zero: contact
  setup.root_directions[1] = +1;  // ur rising through zero: an altitude minimum
  setup.error_handler = SimulatorCallbacks::ErrorHandler;
  setup.user_data = this;
  setup.max_step_s = options_.max_step_s;  // the step limit is set per call in Advance
  s.Create(setup, s.ctx, s.y);
}

Simulator::~Simulator() = default;

void Simulator::Reset(double t_s, const State& x) { Reset(t_s, x, model_->vehicle().mass_kg); }

void Simulator::Reset(double t_s, const State& x, double mass_kg) {
  const VehicleParams& v = model_->vehicle();
  Require(std::isfinite(mass_kg) && mass_kg >= v.dry_mass_kg() && mass_kg <= v.mass_kg,
          "initial mass_kg", mass_kg, "must be within the vehicle's dry and full mass");
  t_s_ = start_time_s_ = t_s;
  x_ = x;
  mass_kg_ = initial_mass_kg_ = mass_kg;
  segment_t_s_ = t_s;
  segment_mass_kg_ = mass_kg;
  mass_rate_kgs_ = 0.0;
  burnout_time_s_ = std::numeric_limits<double>::quiet_NaN();
  actuator_started_ = false;
  engine_dry_ = false;
  act_t0_ = t_s;
  act_alpha0_ = act_thrust0_ = 0.0;
  act_mass0_ = mass_kg;
  integrals_ = {};
  peaks_ = {};
  steps_ = 0;
  rhs_evaluations_ = 0;
  needs_reinit_ = true;
  fresh_ = true;
  grazing_contact_ = false;
  message_.clear();
  UpdatePeaks();
}

void Simulator::SetModel(std::shared_ptr<const FlightModel> model) {
  Require(model != nullptr, "Simulator::SetModel", "null", "needs a flight model");
  model_ = std::move(model);
  hint_ = 0;  // an interval of the previous model's table
  needs_reinit_ = true;
}

void Simulator::SetActuators(const ActuatorModel& a) {
  Require(std::isfinite(a.alpha_time_constant_s) && a.alpha_time_constant_s >= 0.0,
          "actuators.alpha_time_constant_s", a.alpha_time_constant_s, "must be finite and >= 0");
  Require(std::isfinite(a.alpha_rate_limit_rad_s) && a.alpha_rate_limit_rad_s >= 0.0 &&
              (a.alpha_rate_limit_rad_s == 0.0 || a.alpha_time_constant_s > 0.0),
          "actuators.alpha_rate_limit_rad_s", a.alpha_rate_limit_rad_s,
          "must be finite, >= 0, and 0 unless alpha lags");
  Require(std::isfinite(a.thrust_time_constant_s) && a.thrust_time_constant_s >= 0.0,
          "actuators.thrust_time_constant_s", a.thrust_time_constant_s, "must be finite and >= 0");
  Require(std::isfinite(a.thrust_scale) && a.thrust_scale > 0.0, "actuators.thrust_scale",
          a.thrust_scale, "must be finite and > 0");
  actuators_ = a;
  needs_reinit_ = true;
}

Controls Simulator::ActuatedAt(double t) const {
  Controls u;
  const double dt = std::max(t - act_t0_, 0.0);
  const double tau = actuators_.alpha_time_constant_s;
  const double target = u_.alpha_rad;
  if (!(tau > 0.0)) {
    u.alpha_rad = target;
  } else {
    const double e = target - act_alpha0_;
    const double rate = actuators_.alpha_rate_limit_rad_s;
    if (rate > 0.0 && std::fabs(e) > rate * tau) {
      // at the rate limit until the lag's own rate falls below it, then the lag
      const double t1 = (std::fabs(e) - rate * tau) / rate;
      u.alpha_rad = dt <= t1 ? act_alpha0_ + std::copysign(rate * dt, e)
                             : target - std::copysign(rate * tau, e) * std::exp(-(dt - t1) / tau);
    } else {
      u.alpha_rad = target - e * std::exp(-dt / tau);
    }
  }
  u.thrust_n = engine_dry_ ? 0.0 : actuators_.thrust_scale * ThrustStateAt(t);
  return u;
}

double Simulator::ThrustStateAt(double t) const {
  const double tau = actuators_.thrust_time_constant_s;
  if (!(tau > 0.0)) return u_.thrust_n;
  return u_.thrust_n + (act_thrust0_ - u_.thrust_n) * std::exp(-std::max(t - act_t0_, 0.0) / tau);
}

double Simulator::ActuatedMassAt(double t) const {
  const VehicleParams& v = model_->vehicle();
  if (!v.depletes_mass()) return act_mass0_;
  if (engine_dry_) return v.dry_mass_kg();
  const double dt = std::max(t - act_t0_, 0.0);
  const double tau = actuators_.thrust_time_constant_s;
  const double c = u_.thrust_n;
  // the thrust state's integral since act_t0_
  const double impulse_ns =
      tau > 0.0 ? c * dt + (act_thrust0_ - c) * tau * -std::expm1(-dt / tau) : c * dt;
  return act_mass0_ - actuators_.thrust_scale * impulse_ns / v.exhaust_speed_ms();
}

SimStatus Simulator::AdvanceActuated(const Controls& command, double t_stop_s,
                                     TrajectoryObserver* observer) {
  if (!actuator_started_ || command.alpha_rad != u_.alpha_rad || command.thrust_n != u_.thrust_n) {
    // a new command: the actuators start from where they are now
    if (actuator_started_) {
      act_alpha0_ = ActuatedAt(t_s_).alpha_rad;
      act_thrust0_ = ThrustStateAt(t_s_);
    } else {
      act_alpha0_ = command.alpha_rad;
      act_thrust0_ = 0.0;
      actuator_started_ = true;
    }
    act_t0_ = t_s_;
    act_mass0_ = mass_kg_;
    u_ = command;
    needs_reinit_ = true;
  }
  const VehicleParams& v = model_->vehicle();
  if (v.depletes_mass() && !engine_dry_ && ActuatedMassAt(t_stop_s) < v.dry_mass_kg()) {
    // the tank empties inside the interval: bisect the (falling) mass for the time it does
    double lo = t_s_, hi = t_stop_s;
    for (int i = 0; i < 200 && hi - lo > 1e-13 * std::max(1.0, std::fabs(hi)); ++i) {
      const double mid = 0.5 * (lo + hi);
      (ActuatedMassAt(mid) > v.dry_mass_kg() ? lo : hi) = mid;
    }
    const SimStatus status = AdvanceFlown(command, hi, observer);
    if (status != SimStatus::kRunning) return status;
    if (std::isnan(burnout_time_s_)) burnout_time_s_ = t_s_;
    engine_dry_ = true;
    mass_kg_ = v.dry_mass_kg();
    needs_reinit_ = true;  // the thrust stops: a jump of the right-hand side
  }
  return AdvanceFlown(command, t_stop_s, observer);
}

void Simulator::UpdatePeaks() {
  const FlightPoint p = model_->Point(x_.data(), &hint_);
  peaks_.heating_rate = std::max(peaks_.heating_rate, p.heating_rate);
  peaks_.dynamic_pressure_pa = std::max(peaks_.dynamic_pressure_pa, p.dynamic_pressure_pa);
  peaks_.stagnation_temperature_k =
      std::max(peaks_.stagnation_temperature_k, p.stagnation_temperature_k);
}

SimStatus Simulator::Fail(SimStatus status, const std::string& message) {
  message_ = message;
  needs_reinit_ = true;
  return status;
}

bool Simulator::FindGrazingContact(double* t_contact) {
  // the altitude minimum lies below ground: bisect h(t) = 0 on the last step's interpolant
  // between its start (h > 0, else the h root would have fired) and the minimum
  Sundials& s = *sun_;
  double lo = std::max(s.CurrentTime() - s.LastStep(), t_s_), hi = *t_contact;
  auto altitude = [&](double t) {
    s.Interpolate(t, s.scratch);
    return N_VGetArrayPointer(s.scratch)[0];
  };
  if (altitude(lo) < 0.0) return false;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * std::max(1.0, std::fabs(hi)); ++i) {
    const double mid = 0.5 * (lo + hi);
    (altitude(mid) > 0.0 ? lo : hi) = mid;
  }
  *t_contact = hi;
  return true;
}

SimStatus Simulator::Advance(const Controls& u, double t_stop_s, TrajectoryObserver* observer) {
  if (!(t_stop_s > t_s_)) return SimStatus::kRunning;
  if (!std::isfinite(u.alpha_rad) || !std::isfinite(u.thrust_n)) {
    return Fail(SimStatus::kNonFinite, "controls are not finite");
  }
  if (actuators_.active()) return AdvanceActuated(u, t_stop_s, observer);
  const VehicleParams& v = model_->vehicle();
  Controls flown = u;
  if (!v.depletes_mass() || !(flown.thrust_n > 0.0)) return AdvanceFlown(flown, t_stop_s, observer);
  const double dry_kg = v.dry_mass_kg();
  const double burnout_s = t_s_ + (mass_kg_ - dry_kg) * v.exhaust_speed_ms() / flown.thrust_n;
  const double negligible =
      64.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::fabs(t_s_));
  if (burnout_s >= t_stop_s) return AdvanceFlown(flown, t_stop_s, observer);
  if (burnout_s - t_s_ > negligible) {
    const SimStatus status = AdvanceFlown(flown, burnout_s, observer);
    if (status != SimStatus::kRunning) return status;
  }
  // the propellant is gone: the engine stops (a control switch) and the mass is the dry mass
  if (std::isnan(burnout_time_s_)) burnout_time_s_ = t_s_;
  mass_kg_ = dry_kg;
  flown.thrust_n = 0.0;
  return AdvanceFlown(flown, t_stop_s, observer);
}

// Integrates with the controls flown (Advance has already cut the thrust of an empty tank).
SimStatus Simulator::AdvanceFlown(const Controls& u, double t_stop_s,
                                  TrajectoryObserver* observer) {
  Sundials& s = *sun_;
  if (!(t_stop_s > t_s_)) return SimStatus::kRunning;
  // an interval at the rounding level of t (a switch time computed two ways) is no interval
  auto negligible = [this](double dt) {
    return dt <= 64.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::fabs(t_s_));
  };
  if (negligible(t_stop_s - t_s_)) {
    t_s_ = t_stop_s;
    return SimStatus::kRunning;
  }
  // a control switch is a discontinuity of the right-hand side: restart the integrator there
  if (u.alpha_rad != u_.alpha_rad || u.thrust_n != u_.thrust_n) needs_reinit_ = true;
  u_ = u;
  double* y = N_VGetArrayPointer(s.y);
  if (needs_reinit_) {
    y[0] = x_[0];
    y[1] = x_[1];
    y[2] = x_[2];
    y[3] = integrals_.heat_load;
    y[4] = integrals_.dynamic_pressure_pa_s;
    y[5] = integrals_.stagnation_temperature_k_s;
    y[6] = integrals_.downrange_km;
    segment_t_s_ = t_s_;
    segment_mass_kg_ = mass_kg_;
    mass_rate_kgs_ = model_->MassRateKgS(u_.thrust_n);
    s.Restart(fresh_, t_s_, s.y, SimulatorCallbacks::Rhs);
    steps_offset_ = steps_ - s.NumSteps();
    needs_reinit_ = false;
  }
  if (fresh_ && observer != nullptr) {
    observer->Sample(SampleNow(), false);
  }
  fresh_ = false;
  s.SetStopTime(t_stop_s);
  SimStatus status = SimStatus::kRunning;
  // Samples are interpolated inside each internal step, never asked of the integrator as
  // output times: with output times the flight changed (at the tolerance's level) with what
  // was recorded.
  const bool sampling = observer != nullptr && std::isfinite(observer->NextSampleTime());
  // the samples in (t_s_, t], or in (t_s_, t) when the trajectory ends at t
  auto sample_up_to = [&](double t, bool inclusive) {
    while (sampling) {
      const double ts = observer->NextSampleTime();
      if (!(ts > t_s_) || ts > t || (!inclusive && ts == t)) break;
      s.Interpolate(ts, s.scratch);
      const double* v = N_VGetArrayPointer(s.scratch);
      const State xs = {v[0], v[1], v[2]};
      observer->Sample({ts, xs, ControlsAt(ts), model_->Point(xs.data()), MassAt(ts), v[6]}, false);
    }
  };
  while (true) {
    double t_ret = t_s_;
    cvode_error_.clear();
    int flag = 0;
    if (sampling) {
      if (steps_ >= options_.max_steps) {
        return Fail(SimStatus::kStepLimit,
                    "integrator step limit " + std::to_string(options_.max_steps) + " reached");
      }
      s.SetMaxNumSteps(1);
      flag = s.Step(t_stop_s, s.y, &t_ret);
    } else {
      s.SetMaxNumSteps(std::max(1L, options_.max_steps - steps_));
      flag = s.Integrate(t_stop_s, s.y, &t_ret);
    }
    steps_ = steps_offset_ + s.NumSteps();
    if (flag == CV_TOO_MUCH_WORK) {
      return Fail(SimStatus::kStepLimit,
                  "integrator step limit " + std::to_string(options_.max_steps) + " reached");
    }
    if (flag < 0) {
      return Fail(SimStatus::kIntegratorFailure,
                  std::string(s.Package()) + " flag " + std::to_string(flag) +
                      (cvode_error_.empty() ? "" : ": ") + cvode_error_);
    }
    if (!std::isfinite(y[0]) || !std::isfinite(y[1]) || !std::isfinite(y[2])) {
      return Fail(SimStatus::kNonFinite, "state became non-finite at t = " + std::to_string(t_ret));
    }
    bool contact = false;
    if (flag == CV_ROOT_RETURN) {
      int roots[2] = {0, 0};
      s.RootInfo(roots);
      if (roots[0] != 0) {
        contact = true;
      } else if (roots[1] != 0 && y[0] < 0.0) {
        // CVODES's root search over a step with an ur sign change also watches h, so this
        // is only a fallback for a crossing its search could not bracket
        contact = FindGrazingContact(&t_ret);
        if (contact) s.Interpolate(t_ret, s.y);
      }
      if (contact) {
        // grazing: the step that holds the contact ends above ground again, so only the
        // altitude-minimum root (ur = 0) made the root search look inside it
        s.Interpolate(s.CurrentTime(), s.scratch);
        grazing_contact_ = N_VGetArrayPointer(s.scratch)[0] > 0.0;
      }
    }
    sample_up_to(t_ret, !contact);
    t_s_ = t_ret;
    x_ = {y[0], y[1], y[2]};
    mass_kg_ = MassAt(t_ret);
    if (contact) {
      status = SimStatus::kTouchdown;
      needs_reinit_ = true;
      break;
    }
    if (t_ret >= t_stop_s) break;
  }
  integrals_ = {y[3], y[4], y[5], y[6]};
  if (observer != nullptr && status == SimStatus::kTouchdown) {
    observer->Sample(SampleNow(), true);
  }
  return status;
}

void ControlSchedule::Validate(const std::string& what) const {
  Require(!start_s.empty(), what, "(empty)", "needs at least one control segment");
  Require(start_s.size() == controls.size(), what, start_s.size(),
          "needs one control per start time");
  // messages are built only for a failing row (schedules can have thousands of rows)
  for (std::size_t k = 0; k < start_s.size(); ++k) {
    const bool time_ok = std::isfinite(start_s[k]) && (k == 0 || start_s[k] > start_s[k - 1]);
    const Controls& u = controls[k];
    const bool controls_ok = std::isfinite(u.alpha_rad) && std::fabs(u.alpha_rad) <= kMaxAlphaRad &&
                             std::isfinite(u.thrust_n) && u.thrust_n >= 0.0 &&
                             u.thrust_n <= kMaxThrustN;
    if (time_ok && controls_ok) continue;
    const std::string row = what + " row " + std::to_string(k + 1);
    Require(std::isfinite(start_s[k]), row + " t_s", start_s[k], "must be finite");
    Require(k == 0 || start_s[k] > start_s[k - 1], row + " t_s", start_s[k], "times must increase");
    ValidateControls(u, row + " ");
  }
}

ControlSegment ControlSchedule::At(double t_s) const {
  const auto it = std::upper_bound(start_s.begin(), start_s.end(), t_s);
  std::size_t k = it == start_s.begin() ? 0 : static_cast<std::size_t>(it - start_s.begin()) - 1;
  ControlSegment seg;
  seg.controls = controls[k];
  seg.until_s = k + 1 < start_s.size() ? start_s[k + 1] : std::numeric_limits<double>::infinity();
  return seg;
}

ControlLaw MakeScheduleLaw(ControlSchedule schedule) {
  return [schedule = std::move(schedule)](double t_s, const State&) { return schedule.At(t_s); };
}

ControlLaw MakeConstantLaw(Controls controls) {
  return [controls](double, const State&) { return ControlSegment{controls}; };
}

RunResult ResultOf(const Simulator& sim, SimStatus status) {
  RunResult r;
  r.status = status;
  r.message = sim.message();
  r.t_s = sim.time_s();
  r.x = sim.state();
  r.mass_kg = sim.mass_kg();
  r.propellant_used_kg = sim.initial_mass_kg() - sim.mass_kg();
  r.burnout_time_s = sim.burnout_time_s();
  r.integrals = sim.integrals();
  r.peaks = sim.peaks();
  r.steps = sim.steps();
  r.grazing_contact = sim.grazing_contact();
  r.rhs_evaluations = sim.rhs_evaluations();
  return r;
}

RunResult Fly(Simulator& sim, double t0_s, const State& x0, const ControlLaw& law, double t_end_s,
              TrajectoryObserver* observer, double mass0_kg) {
  const auto start = std::chrono::steady_clock::now();
  if (std::isnan(mass0_kg)) {
    sim.Reset(t0_s, x0);
  } else {
    sim.Reset(t0_s, x0, mass0_kg);
  }
  RunResult result;
  SimStatus status = SimStatus::kRunning;
  while (status == SimStatus::kRunning) {
    if (sim.time_s() >= t_end_s) {
      status = SimStatus::kTimeLimit;
      if (observer != nullptr) {
        observer->Sample(sim.SampleNow(), true);
      }
      break;
    }
    const ControlSegment seg = law(sim.time_s(), sim.state());
    const double stop = std::min(seg.until_s, t_end_s);
    ++result.control_changes;
    if (!(stop > sim.time_s())) {
      status = SimStatus::kIntegratorFailure;
      result.message = "control law returned a switch time that does not advance time";
      break;
    }
    status = sim.Advance(seg.controls, stop, observer);
  }
  if (observer != nullptr && status != SimStatus::kTouchdown && status != SimStatus::kTimeLimit) {
    observer->Sample(sim.SampleNow(), true);
  }
  const long control_changes = result.control_changes;
  const std::string message = result.message;
  result = ResultOf(sim, status);
  result.control_changes = control_changes;
  if (!message.empty()) result.message = message;
  result.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace titanrl
