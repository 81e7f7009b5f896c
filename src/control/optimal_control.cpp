#include "control/optimal_control.h"

#include <chrono>

#include "control/nlp_drivers.h"

namespace titanrl {

OptimalControlResult SolveOptimalLanding(OptimalLandingProblem& problem,
                                         const std::function<void(const IterationRecord&)>& log) {
  const auto start = std::chrono::steady_clock::now();
  double waited_s = 0.0;  // for another thread's IPOPT solve (not part of this solve's time)
  const OptimalControlOptions& o = problem.options();
  OptimalControlResult result;
  std::vector<double> x0 = problem.InitialPoint();
  double initial_violation = 0.0, initial_objective = 0.0;
  {
    const auto& e0 = problem.Evaluate(x0, false);
    result.initial_cost = e0.cost;
    result.initial_segments = e0.segments;
    initial_violation = problem.MaxViolation(e0.g);
    initial_objective = e0.objective;
  }
  std::vector<double> x = x0;
  if (o.solver == NlpSolver::kIpopt) {
    waited_s = RunIpopt(problem, log, x0, initial_violation, initial_objective, &x, &result);
  } else {
    RunSlsqp(problem, log, x, &result);
  }
  const auto& e = problem.Evaluate(x, false);
  if (!e.ok) {
    // the solver stopped at a point that cannot be flown: report the initial guess's numbers
    result.success = false;
    result.status = SolveStatus::kSimulationFailed;
    result.message += "; the final point cannot be simulated (" + e.message + ")";
  }
  result.cost = e.cost;
  result.objective = e.objective;
  result.max_violation = problem.MaxViolation(e.g);
  if (o.solver == NlpSolver::kSlsqp && result.status == SolveStatus::kSuccess) {
    // NLopt reports success on its own tolerances; hold it to the constraint tolerance
    result.success = result.max_violation <= 10.0 * o.constraint_tolerance;
    if (!result.success) {
      result.status = SolveStatus::kInfeasible;
      result.message += " but constraints are violated";
    }
  }
  if (result.success && result.max_violation > o.constraint_tolerance) {
    result.success = false;
    result.status = SolveStatus::kInfeasible;
  }
  result.final_point.x = x;
  result.final_point.cost_reference = problem.cost_reference();
  result.final_point.peak_reference = problem.peak_reference();
  result.segments = e.segments;
  result.touchdown = e.touchdown;
  result.touchdown_time_s = e.touchdown_time_s;
  result.vertical_speed_ms = e.vertical_speed_ms;
  result.horizontal_speed_ms = e.horizontal_speed_ms;
  result.horizon_scale = problem.HorizonScale(x);
  result.flare_altitude_m = problem.FlareAltitudeM(x);
  result.constraint_names = problem.constraint_names();
  result.constraint_values = e.g;
  result.simulations = problem.simulations();
  result.sensitivity_fallbacks = problem.sensitivity_fallbacks();
  result.gradient_evaluations = problem.gradient_evaluations();
  result.cost_evaluations = problem.value_evaluations() + problem.gradient_evaluations();
  result.constraint_evaluations = result.cost_evaluations;
  result.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() - waited_s;
  return result;
}

}  // namespace titanrl
