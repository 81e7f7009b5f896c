#include "sim/sundials_stepper.h"

#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace titanrl {
namespace {
void Check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("SUNDIALS setup failed in ") + what);
}
// N_VWrmsNorm_Serial's arithmetic over the components that are not a downrange
realtype WrmsNormWithoutDownrange(N_Vector x, N_Vector w) {
  const sunindextype n = N_VGetLength_Serial(x);
  const realtype* xd = N_VGetArrayPointer_Serial(x);
  const realtype* wd = N_VGetArrayPointer_Serial(w);
  realtype sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) {
    if (i % kIntegratedComponents == kIntegratedComponents - 1) continue;
    const realtype product = xd[i] * wd[i];
    sum += product * product;
  }
  const sunindextype counted = n / kIntegratedComponents * (kIntegratedComponents - 1);
  return sum <= 0.0 ? 0.0 : std::sqrt(sum / static_cast<realtype>(counted));
}
}  // namespace

void UseNormWithoutDownrange(N_Vector v) {
  v->ops->nvwrmsnorm = WrmsNormWithoutDownrange;
  v->ops->nvwrmsnormvectorarray = nullptr;  // the fused form falls back to the norm above
}

void SundialsStepper::Create(const StepperSetup& setup, SUNContext ctx, N_Vector y) {
  Free();
  int directions[2] = {setup.root_directions[0], setup.root_directions[1]};
  if (setup.method == IntegratorMethod::kErk) {
    erk = ERKStepCreate(setup.rhs, 0.0, y, ctx);
    if (erk == nullptr) throw std::runtime_error("ERKStepCreate failed");
    Check(ERKStepSetTableNum(erk, ARKODE_DORMAND_PRINCE_7_4_5), "ERKStepSetTableNum");
    Check(ERKStepSetUserData(erk, setup.user_data), "ERKStepSetUserData");
    Check(ERKStepSetErrHandlerFn(erk, setup.error_handler, setup.user_data),
          "ERKStepSetErrHandlerFn");
    Check(ERKStepWFtolerances(erk, setup.error_weights), "ERKStepWFtolerances");
    Check(ERKStepRootInit(erk, 2, setup.roots), "ERKStepRootInit");
    Check(ERKStepSetRootDirection(erk, directions), "ERKStepSetRootDirection");
    Check(ERKStepSetNoInactiveRootWarn(erk), "ERKStepSetNoInactiveRootWarn");
    Check(ERKStepSetMaxNumSteps(erk, setup.max_steps), "ERKStepSetMaxNumSteps");
    if (setup.max_step_s > 0.0)
      Check(ERKStepSetMaxStep(erk, setup.max_step_s), "ERKStepSetMaxStep");
    return;
  }
  const bool adams = setup.method == IntegratorMethod::kAdams;
  cvode = CVodeCreate(adams ? CV_ADAMS : CV_BDF, ctx);
  if (cvode == nullptr) throw std::runtime_error("CVodeCreate failed");
  Check(CVodeInit(cvode, setup.rhs, 0.0, y), "CVodeInit");
  Check(CVodeSetUserData(cvode, setup.user_data), "CVodeSetUserData");
  Check(CVodeSetErrHandlerFn(cvode, setup.error_handler, setup.user_data), "CVodeSetErrHandlerFn");
  Check(CVodeWFtolerances(cvode, setup.error_weights), "CVodeWFtolerances");
  if (adams) {
    nls_ = SUNNonlinSol_FixedPoint(y, 0, ctx);
    Check(CVodeSetNonlinearSolver(cvode, nls_), "CVodeSetNonlinearSolver");
  } else {
    const sunindextype size = N_VGetLength(y);
    matrix_ = SUNDenseMatrix(size, size, ctx);
    ls_ = SUNLinSol_Dense(y, matrix_, ctx);
    Check(CVodeSetLinearSolver(cvode, ls_, matrix_), "CVodeSetLinearSolver");
  }
  Check(CVodeRootInit(cvode, 2, setup.roots), "CVodeRootInit");
  Check(CVodeSetRootDirection(cvode, directions), "CVodeSetRootDirection");
  Check(CVodeSetNoInactiveRootWarn(cvode), "CVodeSetNoInactiveRootWarn");
  Check(CVodeSetMaxNumSteps(cvode, setup.max_steps), "CVodeSetMaxNumSteps");
  if (setup.max_step_s > 0.0) Check(CVodeSetMaxStep(cvode, setup.max_step_s), "CVodeSetMaxStep");
}

void SundialsStepper::Free() {
  if (cvode != nullptr) CVodeFree(&cvode);
  if (erk != nullptr) ERKStepFree(&erk);
  if (nls_ != nullptr) SUNNonlinSolFree(nls_);
  if (ls_ != nullptr) SUNLinSolFree(ls_);
  if (matrix_ != nullptr) SUNMatDestroy(matrix_);
  nls_ = nullptr;
  ls_ = nullptr;
  matrix_ = nullptr;
}

}  // namespace titanrl
