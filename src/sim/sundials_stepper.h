#pragma once
// CVODES (adams, bdf) or ARKODE's ERKStep (erk) behind one set of calls, for the Simulator and
// the optimizer's segment integrator: whichever of the two memories is set is used. The return
// flags of the two packages agree (success 0, stop time 1, root 2, too much work -1). The owner
// creates and configures the memory and calls Free() before its SUNContext goes.

#include <arkode/arkode_erkstep.h>
#include <cvodes/cvodes.h>

namespace titanrl {

struct SundialsStepper {
  void* cvode = nullptr;
  void* erk = nullptr;
  static_assert(CV_SUCCESS == ARK_SUCCESS && CV_TSTOP_RETURN == ARK_TSTOP_RETURN &&
                CV_ROOT_RETURN == ARK_ROOT_RETURN && CV_TOO_MUCH_WORK == ARK_TOO_MUCH_WORK);

  SundialsStepper() = default;
  SundialsStepper(const SundialsStepper&) = delete;
  SundialsStepper& operator=(const SundialsStepper&) = delete;
  ~SundialsStepper() { Free(); }
  void Free() {
    if (cvode != nullptr) CVodeFree(&cvode);
    if (erk != nullptr) ERKStepFree(&erk);
  }

  // Restarts the integration at (t, y0). CVODES can only restart from order 1 with a fresh
  // step-size estimate (CVodeReInit); a Runge-Kutta method needs no history, so unless told
  // to forget the step size, ERKStepReset keeps the step-size controller's state and only
  // recomputes f at the new point.
  void Restart(bool forget_step_size, double t, N_Vector y0, ARKRhsFn rhs) {
    if (cvode != nullptr) {
      CVodeReInit(cvode, t, y0);
    } else if (forget_step_size) {
      ERKStepReInit(erk, rhs, t, y0);
    } else {
      ERKStepReset(erk, t, y0);
    }
  }
  long NumSteps() const {
    long n = 0;
    if (cvode != nullptr) CVodeGetNumSteps(cvode, &n);
    else ERKStepGetNumSteps(erk, &n);
    return n;
  }
  void SetStopTime(double t) {
    if (cvode != nullptr) CVodeSetStopTime(cvode, t);
    else ERKStepSetStopTime(erk, t);
  }
  void SetMaxNumSteps(long n) {
    if (cvode != nullptr) CVodeSetMaxNumSteps(cvode, n);
    else ERKStepSetMaxNumSteps(erk, n);
  }
  int Integrate(double t_out, N_Vector yout, double* t_ret) {
    if (cvode != nullptr) return CVode(cvode, t_out, yout, t_ret, CV_NORMAL);
    return ERKStepEvolve(erk, t_out, yout, t_ret, ARK_NORMAL);
  }
  void RootInfo(int* roots) {
    if (cvode != nullptr) CVodeGetRootInfo(cvode, roots);
    else ERKStepGetRootInfo(erk, roots);
  }
  // the dense output of the last step
  void Interpolate(double t, N_Vector out) {
    if (cvode != nullptr) CVodeGetDky(cvode, t, 0, out);
    else ERKStepGetDky(erk, t, 0, out);
  }
  double CurrentTime() const {
    double t = 0.0;
    if (cvode != nullptr) CVodeGetCurrentTime(cvode, &t);
    else ERKStepGetCurrentTime(erk, &t);
    return t;
  }
  double LastStep() const {
    double h = 0.0;
    if (cvode != nullptr) CVodeGetLastStep(cvode, &h);
    else ERKStepGetLastStep(erk, &h);
    return h;
  }
  const char* Package() const { return cvode != nullptr ? "CVODES" : "ARKODE"; }
};

}  // namespace titanrl
