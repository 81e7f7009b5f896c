#pragma once
// CVODES (adams, bdf) or ARKODE's ERKStep (erk) behind one set of calls, for the Simulator and
// the optimizer's segment integrator: whichever of the two memories is set is used. The return
// flags of the two packages agree (success 0, stop time 1, root 2, too much work -1). The owner
// keeps the SUNContext and the state vector and calls Free() before they go.

#include <arkode/arkode_erkstep.h>
#include <cvodes/cvodes.h>

#include "sim/simulator.h"

namespace titanrl {

/// The callbacks and settings of one integrator memory. The function types of the two
/// packages are the same (ARKODE's names are used).
struct StepperSetup {
  IntegratorMethod method = IntegratorMethod::kAdams;
  ARKRhsFn rhs = nullptr;
  ARKEwtFn error_weights = nullptr;
  ARKRootFn roots = nullptr;  ///< two root functions
  int root_directions[2] = {0, 0};
  ARKErrHandlerFn error_handler = nullptr;
  void* user_data = nullptr;
  long max_steps = -1;      ///< per integrator call; -1: unlimited
  double max_step_s = 0.0;  ///< largest step; 0: unlimited
};

/// Gives `v` (and the vectors the integrators clone from it) a WRMS norm that leaves out the
/// downrange, the last of every block of kIntegratedComponents values: the norm of the other
/// six of each block, divided by their count. The downrange is a quadrature that follows the
/// flight without steering the step size, and with it left out of the norm the steps and the
/// flight are those of the six components alone, bit for bit.
void UseNormWithoutDownrange(N_Vector v);

struct SundialsStepper {
  void* cvode = nullptr;
  void* erk = nullptr;
  static_assert(CV_SUCCESS == ARK_SUCCESS && CV_TSTOP_RETURN == ARK_TSTOP_RETURN &&
                CV_ROOT_RETURN == ARK_ROOT_RETURN && CV_TOO_MUCH_WORK == ARK_TOO_MUCH_WORK);

  SundialsStepper() = default;
  SundialsStepper(const SundialsStepper&) = delete;
  SundialsStepper& operator=(const SundialsStepper&) = delete;
  ~SundialsStepper() { Free(); }
  /// Creates the memory for y (its length sets the system size): Adams with fixed-point
  /// iteration, BDF with Newton iterations on a dense difference-quotient Jacobian, or
  /// ERKStep with the Dormand-Prince 5(4) table (the pair of MATLAB's ode45; ARKODE's other
  /// 4th/5th-order pairs were within the timing noise of it on the glides of BENCHMARKS.md).
  /// Throws std::runtime_error when SUNDIALS refuses a setting.
  void Create(const StepperSetup& setup, SUNContext ctx, N_Vector y);
  void Free();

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
    if (cvode != nullptr)
      CVodeGetNumSteps(cvode, &n);
    else
      ERKStepGetNumSteps(erk, &n);
    return n;
  }
  void SetStopTime(double t) {
    if (cvode != nullptr)
      CVodeSetStopTime(cvode, t);
    else
      ERKStepSetStopTime(erk, t);
  }
  void SetMaxNumSteps(long n) {
    if (cvode != nullptr)
      CVodeSetMaxNumSteps(cvode, n);
    else
      ERKStepSetMaxNumSteps(erk, n);
  }
  int Integrate(double t_out, N_Vector yout, double* t_ret) {
    if (cvode != nullptr) return CVode(cvode, t_out, yout, t_ret, CV_NORMAL);
    return ERKStepEvolve(erk, t_out, yout, t_ret, ARK_NORMAL);
  }
  // One internal step towards t_out (or the rest of the last step after a root return): the
  // same steps and root searches as Integrate(t_out), returned one at a time.
  int Step(double t_out, N_Vector yout, double* t_ret) {
    if (cvode != nullptr) return CVode(cvode, t_out, yout, t_ret, CV_ONE_STEP);
    return ERKStepEvolve(erk, t_out, yout, t_ret, ARK_ONE_STEP);
  }
  void RootInfo(int* roots) {
    if (cvode != nullptr)
      CVodeGetRootInfo(cvode, roots);
    else
      ERKStepGetRootInfo(erk, roots);
  }
  // the dense output of the last step
  void Interpolate(double t, N_Vector out) {
    if (cvode != nullptr)
      CVodeGetDky(cvode, t, 0, out);
    else
      ERKStepGetDky(erk, t, 0, out);
  }
  double CurrentTime() const {
    double t = 0.0;
    if (cvode != nullptr)
      CVodeGetCurrentTime(cvode, &t);
    else
      ERKStepGetCurrentTime(erk, &t);
    return t;
  }
  double LastStep() const {
    double h = 0.0;
    if (cvode != nullptr)
      CVodeGetLastStep(cvode, &h);
    else
      ERKStepGetLastStep(erk, &h);
    return h;
  }
  const char* Package() const { return cvode != nullptr ? "CVODES" : "ARKODE"; }

 private:
  SUNNonlinearSolver nls_ = nullptr;  // Adams
  SUNMatrix matrix_ = nullptr;        // BDF
  SUNLinearSolver ls_ = nullptr;      // BDF
};

}  // namespace titanrl
