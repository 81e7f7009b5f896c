#include "control/segment_sensitivity.h"

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace titanrl {

SegmentState SegmentDerivative(const FlightModel& model, const SegmentState& z, const Controls& u) {
  SegmentState dz{};
  FlightPoint p;
  model.Derivatives(z.data(), u, dz.data(), &p, nullptr);
  dz[3] = p.heating_rate;
  dz[4] = p.dynamic_pressure_pa;
  dz[5] = p.stagnation_temperature_k;
  return dz;
}

struct SegmentIntegrator::Sundials {
  SUNContext ctx = nullptr;
  void* cvode = nullptr;
  N_Vector y = nullptr, atol = nullptr;
  N_Vector* yS = nullptr;
  SUNNonlinearSolver nls = nullptr, nls_sens = nullptr;
  ~Sundials() {
    if (cvode != nullptr) CVodeFree(&cvode);
    if (nls != nullptr) SUNNonlinSolFree(nls);
    if (nls_sens != nullptr) SUNNonlinSolFree(nls_sens);
    if (yS != nullptr) N_VDestroyVectorArray(yS, kSensitivityColumns);
    if (y != nullptr) N_VDestroy(y);
    if (atol != nullptr) N_VDestroy(atol);
    if (ctx != nullptr) SUNContext_Free(&ctx);
  }
};

struct SegmentCallbacks {
  static int Rhs(realtype, N_Vector y, N_Vector ydot, void* data) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    ++self->rhs_evaluations_;
    double* dz = N_VGetArrayPointer(ydot);
    FlightPoint p;
    // the controls are read from p_, which CVODES perturbs for its difference quotients
    self->model_->Derivatives(N_VGetArrayPointer(y), Controls{self->p_[0], self->p_[1]}, dz, &p,
                              &self->hint_);
    dz[3] = p.heating_rate;
    dz[4] = p.dynamic_pressure_pa;
    dz[5] = p.stagnation_temperature_k;
    return 0;
  }
  // All sensitivity right-hand sides at once: S' = J S + df/dp with the Jacobian of the
  // flight model by central differences, steps 1e-5 of a typical size (1 km, 0.01 km/s,
  // 1 rad, 100 N): truncation and rounding errors both near 1e-10 relative, where CVODES's
  // own difference quotients scale their steps by the state tolerances and lose ~1e-7.
  static int SensRhs(int ns, realtype, N_Vector y, N_Vector, N_Vector* yS, N_Vector* ySdot,
                     void* data, N_Vector, N_Vector) {
    auto* self = static_cast<SegmentIntegrator*>(data);
    const FlightModel& model = *self->model_;
    const double* z = N_VGetArrayPointer(y);
    const Controls u{self->p_[0], self->p_[1]};
    constexpr double kTypical[5] = {1.0, 0.01, 0.01, 1.0, 100.0};  // h, ur, ut, alpha, thrust
    double jac[6][5];  // d(z_dot) / d(h, ur, ut, alpha, thrust)
    for (int c = 0; c < 5; ++c) {
      SegmentState zp{}, zm{};
      for (int i = 0; i < 3; ++i) zp[i] = zm[i] = z[i];
      Controls up = u, um = u;
      const double base = c < 3 ? z[c] : (c == 3 ? u.alpha_rad : u.thrust_n);
      const double step = 1e-5 * std::max(std::fabs(base), kTypical[c]);
      if (c < 3) {
        zp[c] += step;
        zm[c] -= step;
      } else if (c == 3) {
        up.alpha_rad += step;
        um.alpha_rad -= step;
      } else {
        up.thrust_n += step;
        um.thrust_n -= step;
      }
      const SegmentState fp = SegmentDerivative(model, zp, up), fm = SegmentDerivative(model, zm, um);
      self->rhs_evaluations_ += 2;
      for (int i = 0; i < 6; ++i) jac[i][c] = (fp[i] - fm[i]) / (2.0 * step);
    }
    for (int s = 0; s < ns; ++s) {
      const double* v = N_VGetArrayPointer(yS[s]);
      double* out = N_VGetArrayPointer(ySdot[s]);
      for (int i = 0; i < 6; ++i) {
        out[i] = jac[i][0] * v[0] + jac[i][1] * v[1] + jac[i][2] * v[2];
        if (s == 0) out[i] += jac[i][3];  // column 0: alpha
        if (s == 1) out[i] += jac[i][4];  // column 1: thrust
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

namespace {
void Check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("CVODES setup failed in ") + what);
}
constexpr double kSqrt2 = 1.4142135623730951;
}  // namespace

SegmentIntegrator::SegmentIntegrator(std::shared_ptr<const FlightModel> model,
                                     IntegratorOptions options)
    : model_(std::move(model)), options_(options), sun_(std::make_unique<Sundials>()) {
  Validate(options_);
  Sundials& s = *sun_;
  Check(SUNContext_Create(nullptr, &s.ctx), "SUNContext_Create");
  s.y = N_VNew_Serial(6, s.ctx);
  s.atol = N_VNew_Serial(6, s.ctx);
  N_VConst(0.0, s.y);
  // the same error weights as the Simulator: the integrals get (practically) no weight, the
  // sqrt(2) keeps the WRMS norm of the three flight states as for a 3-vector
  double* atol = N_VGetArrayPointer(s.atol);
  atol[0] = options_.atol_altitude_km / kSqrt2;
  atol[1] = atol[2] = options_.atol_speed_kms / kSqrt2;
  atol[3] = atol[4] = atol[5] = 1e300;
  s.yS = N_VCloneVectorArray(kSensitivityColumns, s.y);
  for (int i = 0; i < kSensitivityColumns; ++i) N_VConst(0.0, s.yS[i]);
  s.cvode = CVodeCreate(CV_ADAMS, s.ctx);
  if (s.cvode == nullptr) throw std::runtime_error("CVodeCreate failed");
  Check(CVodeInit(s.cvode, SegmentCallbacks::Rhs, 0.0, s.y), "CVodeInit");
  Check(CVodeSetUserData(s.cvode, this), "CVodeSetUserData");
  Check(CVodeSetErrHandlerFn(s.cvode, SegmentCallbacks::ErrorHandler, this), "CVodeSetErrHandlerFn");
  Check(CVodeSVtolerances(s.cvode, options_.rtol / kSqrt2, s.atol), "CVodeSVtolerances");
  s.nls = SUNNonlinSol_FixedPoint(s.y, 0, s.ctx);
  Check(CVodeSetNonlinearSolver(s.cvode, s.nls), "CVodeSetNonlinearSolver");
  // a segment of a sane trajectory takes a few thousand steps at most; a wild trial point of
  // the optimizer fails fast instead of grinding (the solver then shortens its step)
  Check(CVodeSetMaxNumSteps(s.cvode, std::min(options_.max_steps, 50000L)), "CVodeSetMaxNumSteps");
  Check(CVodeSetMaxHnilWarns(s.cvode, -1), "CVodeSetMaxHnilWarns");
  Check(CVodeRootInit(s.cvode, 2, SegmentCallbacks::Roots), "CVodeRootInit");
  int directions[2] = {+1, -1};
  Check(CVodeSetRootDirection(s.cvode, directions), "CVodeSetRootDirection");
  Check(CVodeSetNoInactiveRootWarn(s.cvode), "CVodeSetNoInactiveRootWarn");
  Check(CVodeSensInit(s.cvode, kSensitivityColumns, CV_STAGGERED, SegmentCallbacks::SensRhs, s.yS),
        "CVodeSensInit");
  // scales of the columns: alpha ~ 1 rad, thrust ~ 100 N, h ~ 1 km, speeds ~ 0.1 km/s
  static double pbar[kSensitivityColumns] = {1.0, 100.0, 1.0, 0.1, 0.1};
  static int plist[kSensitivityColumns] = {0, 1, 2, 3, 4};
  Check(CVodeSetSensParams(s.cvode, p_, pbar, plist), "CVodeSetSensParams");
  Check(CVodeSensEEtolerances(s.cvode), "CVodeSensEEtolerances");
  SetSensitivityErrorControl(false);
  s.nls_sens = SUNNonlinSol_FixedPointSens(kSensitivityColumns, s.y, 0, s.ctx);
  Check(CVodeSetNonlinearSolverSensStg(s.cvode, s.nls_sens), "CVodeSetNonlinearSolverSensStg");
}

SegmentIntegrator::~SegmentIntegrator() = default;

void SegmentIntegrator::SetSensitivityErrorControl(bool on) {
  Check(CVodeSetSensErrCon(sun_->cvode, on ? SUNTRUE : SUNFALSE), "CVodeSetSensErrCon");
}

SegmentResult SegmentIntegrator::Run(const State& x0, const Controls& u, SegmentEnd end,
                                     double duration_s, double target_km, double max_duration_s,
                                     bool sensitivities) {
  Sundials& s = *sun_;
  SegmentResult r;
  rhs_evaluations_ = 0;
  error_.clear();
  p_[0] = u.alpha_rad;
  p_[1] = u.thrust_n;
  p_[2] = p_[3] = p_[4] = 0.0;  // dummies: f does not depend on them
  target_km_ = end == SegmentEnd::kGround ? 0.0 : target_km;
  watch_altitude_ = end != SegmentEnd::kDuration;
  const double t_stop = end == SegmentEnd::kDuration ? duration_s : max_duration_s;
  if (!(t_stop > 0.0)) {
    r.message = "segment duration must be > 0";
    return r;
  }
  double* y = N_VGetArrayPointer(s.y);
  y[0] = x0[0];
  y[1] = x0[1];
  y[2] = x0[2];
  y[3] = y[4] = y[5] = 0.0;
  CVodeReInit(s.cvode, 0.0, s.y);
  if (sensitivities) {
    for (int i = 0; i < kSensitivityColumns; ++i) {
      N_VConst(0.0, s.yS[i]);
      if (i >= 2) N_VGetArrayPointer(s.yS[i])[i - 2] = 1.0;
    }
    CVodeSensReInit(s.cvode, CV_STAGGERED, s.yS);
  } else {
    CVodeSensToggleOff(s.cvode);
  }
  CVodeSetStopTime(s.cvode, t_stop);
  double t = 0.0;
  while (true) {
    const int flag = CVode(s.cvode, t_stop, s.y, &t, CV_NORMAL);
    if (flag < 0) {
      r.message = "CVODES failed with flag " + std::to_string(flag) + " at t = " + std::to_string(t) +
                  (error_.empty() ? "" : ": " + error_);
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
      CVodeGetRootInfo(s.cvode, roots);
      if (roots[1] != 0) {  // the altitude event ends the segment
        r.end = end;
        break;
      }
      if (roots[0] != 0 && (!r.has_minimum || y[0] < r.minimum_altitude_km)) {
        r.has_minimum = true;
        r.minimum_altitude_km = y[0];
        if (sensitivities) {
          // at a minimum ur = 0, so the time shift of the minimum drops out: dh_min = S_h
          CVodeGetSensDky(s.cvode, t, 0, s.yS);
          for (int i = 0; i < kSensitivityColumns; ++i) r.dminimum[i] = N_VGetArrayPointer(s.yS[i])[0];
        }
      }
      continue;
    }
    r.end = end == SegmentEnd::kDuration ? SegmentEnd::kDuration : SegmentEnd::kNone;
    break;
  }
  r.ok = true;
  r.duration_s = t;
  for (int i = 0; i < 6; ++i) r.z[i] = y[i];
  r.rhs_evaluations = rhs_evaluations_;
  if (!sensitivities) return r;
  double t_s = t;
  CVodeGetSens(s.cvode, &t_s, s.yS);
  for (int c = 0; c < kSensitivityColumns; ++c) {
    const double* v = N_VGetArrayPointer(s.yS[c]);
    for (int i = 0; i < 6; ++i) r.dz[c][i] = v[i];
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
      for (int i = 0; i < 6; ++i) r.dz[c][i] += f[i] * dtau;
    }
    if (r.end == SegmentEnd::kAltitude) {
      r.dduration_dtarget = 1.0 / h_dot;
      for (int i = 0; i < 6; ++i) r.dz_dtarget[i] = f[i] / h_dot;
    }
  }
  return r;
}

}  // namespace titanrl
