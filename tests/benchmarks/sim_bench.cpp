// Google Benchmark of the simulation core. The baseline is a plain CVODES loop in the same
// process (Adams, fixed point, same tolerances, no quadratures, no root finding, restarts at
// every control change with CVodeReInit), so results read as ratios on the same machine.
// The glides also report their errors against an rtol-1e-12 run of the same flight.
#include <benchmark/benchmark.h>
#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <cmath>

#include "sim/simulator.h"

namespace titanrl {
namespace {

constexpr double kAlphaRad = 15.0 * 3.14159265358979323846 / 180.0;
constexpr double kGlideEndS = 16550.23;  // touchdown time of the 15-degree glide from 300 km

std::shared_ptr<const FlightModel> Model() {
  static auto model = [] {
    auto atm = std::make_shared<const Atmosphere>(
        std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
        DensityInterpolation::kLogLinear);
    return std::make_shared<const FlightModel>(Planet{}, atm, VehicleParams{});
  }();
  return model;
}

// 10 s control intervals with a tiny alternation, so that every switch is a real change
ControlSegment TenSecondLaw(double t_s, const State&) {
  const long k = static_cast<long>(std::floor(t_s / 10.0 + 1e-9));
  ControlSegment seg;
  seg.controls = {kAlphaRad + (k % 2 ? 1e-6 : 0.0), 0.0};
  seg.until_s = 10.0 * static_cast<double>(k + 1);
  return seg;
}

void BM_RightHandSide(benchmark::State& state) {
  const auto model = Model();
  double x[3] = {50.0, -0.01, 0.3}, dx[3];
  std::size_t hint = 0;
  for (auto _ : state) {
    model->Derivatives(x, Controls{kAlphaRad, 100.0}, dx, nullptr, &hint);
    benchmark::DoNotOptimize(dx);
    x[0] = x[0] > 10.0 ? x[0] - 1e-3 : 50.0;
  }
}
BENCHMARK(BM_RightHandSide);

void Glide(benchmark::State& state, const ControlLaw& law,
           IntegratorMethod method = IntegratorMethod::kAdams) {
  IntegratorOptions options;
  options.method = method;
  Simulator sim(Model(), options);
  const State x0 = CircularOrbit(*Model(), 300.0);
  RunResult r;
  for (auto _ : state) {
    r = Fly(sim, 0.0, x0, law, 1.2e5);
    if (r.status != SimStatus::kTouchdown) state.SkipWithError("no touchdown");
  }
  // accuracy against an rtol-1e-12 run of the same flight (untimed), so that the methods
  // are compared at what they deliver, not only at the same rtol
  IntegratorOptions tight;
  tight.rtol = 1e-12;
  tight.atol_altitude_km = 1e-12;
  tight.atol_speed_kms = 1e-14;
  Simulator reference_sim(Model(), tight);
  const RunResult reference = Fly(reference_sim, 0.0, x0, law, 1.2e5);
  state.counters["rhs_evals"] = static_cast<double>(r.rhs_evaluations);
  state.counters["touchdown_time_error_s"] = std::fabs(r.t_s - reference.t_s);
  state.counters["vertical_speed_error_ms"] =
      std::fabs(r.vertical_speed_ms() - reference.vertical_speed_ms());
  state.counters["heat_load_rel_error"] =
      std::fabs(r.integrals.heat_load / reference.integrals.heat_load - 1.0);
}

void BM_GlideToTouchdown(benchmark::State& state) {
  Glide(state, MakeConstantLaw({kAlphaRad, 0.0}));
}
BENCHMARK(BM_GlideToTouchdown)->Unit(benchmark::kMillisecond);

void BM_GlideWith10sControlChanges(benchmark::State& state) { Glide(state, TenSecondLaw); }
BENCHMARK(BM_GlideWith10sControlChanges)->Unit(benchmark::kMillisecond);

// the same with integrator.method = "erk" (ARKODE, Dormand-Prince 5(4))
void BM_GlideToTouchdownErk(benchmark::State& state) {
  Glide(state, MakeConstantLaw({kAlphaRad, 0.0}), IntegratorMethod::kErk);
}
BENCHMARK(BM_GlideToTouchdownErk)->Unit(benchmark::kMillisecond);

void BM_GlideWith10sControlChangesErk(benchmark::State& state) {
  Glide(state, TenSecondLaw, IntegratorMethod::kErk);
}
BENCHMARK(BM_GlideWith10sControlChangesErk)->Unit(benchmark::kMillisecond);

// --- the baseline: a plain CVODES loop -----------------------------------------------------
struct PlainData {
  const FlightModel* model;
  Controls u;
};

int PlainRhs(realtype, N_Vector y, N_Vector ydot, void* data) {
  auto* d = static_cast<PlainData*>(data);
  d->model->Derivatives(N_VGetArrayPointer(y), d->u, N_VGetArrayPointer(ydot), nullptr, nullptr);
  return 0;
}

void PlainCvode(benchmark::State& state, double interval_s) {
  SUNContext ctx;
  SUNContext_Create(nullptr, &ctx);
  N_Vector y = N_VNew_Serial(3, ctx), atol = N_VNew_Serial(3, ctx);
  double* a = N_VGetArrayPointer(atol);
  a[0] = 1e-9;
  a[1] = a[2] = 1e-8;
  void* mem = CVodeCreate(CV_ADAMS, ctx);
  SUNNonlinearSolver nls = SUNNonlinSol_FixedPoint(y, 0, ctx);
  PlainData data{Model().get(), {kAlphaRad, 0.0}};
  const State x0 = CircularOrbit(*Model(), 300.0);
  N_VConst(0.0, y);
  CVodeInit(mem, PlainRhs, 0.0, y);
  CVodeSVtolerances(mem, 1e-8, atol);
  CVodeSetNonlinearSolver(mem, nls);
  CVodeSetUserData(mem, &data);
  CVodeSetMaxNumSteps(mem, -1);
  for (auto _ : state) {
    double* v = N_VGetArrayPointer(y);
    v[0] = x0[0];
    v[1] = x0[1];
    v[2] = x0[2];
    double t = 0.0;
    long k = 0;
    while (t < kGlideEndS) {
      const double stop = std::min(kGlideEndS, interval_s * static_cast<double>(k + 1));
      data.u.alpha_rad = kAlphaRad + (k % 2 ? 1e-6 : 0.0);
      CVodeReInit(mem, t, y);
      CVodeSetStopTime(mem, stop);
      CVode(mem, stop, y, &t, CV_NORMAL);
      ++k;
    }
    benchmark::DoNotOptimize(v[0]);
  }
  CVodeFree(&mem);
  SUNNonlinSolFree(nls);
  N_VDestroy(y);
  N_VDestroy(atol);
  SUNContext_Free(&ctx);
}

void BM_BaselinePlainCvodeGlide(benchmark::State& state) { PlainCvode(state, 1e9); }
BENCHMARK(BM_BaselinePlainCvodeGlide)->Unit(benchmark::kMillisecond);

void BM_BaselinePlainCvodeGlide10s(benchmark::State& state) { PlainCvode(state, 10.0); }
BENCHMARK(BM_BaselinePlainCvodeGlide10s)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace titanrl

// --- optimal control: one evaluation of the default problem at its initial guess ------------
#include "control/optimal_control.h"

namespace titanrl {
namespace {

// with the integrator `method` (erk is the default; adams the book's ode113)
void OptimalLanding(benchmark::State& state, bool derivatives, IntegratorMethod method) {
  IntegratorOptions integrator;
  integrator.method = method;
  OptimalLandingProblem problem(Model(), integrator, OptimalControlOptions{});
  std::vector<double> x = problem.InitialPoint();
  long sims = 0, timed_simulations = 0;
  for (auto _ : state) {
    x[0] += 1e-12;  // defeat the cache
    if (derivatives) {
      // as in the solvers, the values at a point come first (untimed), then its derivatives
      state.PauseTiming();
      problem.Evaluate(x, false);
      state.ResumeTiming();
    }
    const long before = problem.simulations();
    const auto& e = problem.Evaluate(x, derivatives);
    timed_simulations += problem.simulations() - before;
    if (!e.ok) state.SkipWithError("evaluation failed");
    ++sims;
  }
  state.counters["segments"] = static_cast<double>(timed_simulations) / static_cast<double>(sims);
}

void BM_OptimalLandingValues(benchmark::State& state, IntegratorMethod method) {
  OptimalLanding(state, false, method);
}
BENCHMARK_CAPTURE(BM_OptimalLandingValues, adams, IntegratorMethod::kAdams)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_OptimalLandingValues, erk, IntegratorMethod::kErk)
    ->Unit(benchmark::kMillisecond);

void BM_OptimalLandingExactGradient(benchmark::State& state, IntegratorMethod method) {
  OptimalLanding(state, true, method);
}
BENCHMARK_CAPTURE(BM_OptimalLandingExactGradient, adams, IntegratorMethod::kAdams)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_OptimalLandingExactGradient, erk, IntegratorMethod::kErk)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace titanrl
