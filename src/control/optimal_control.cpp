#include "control/optimal_control.h"

#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>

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
    result.initial_violation = e0.ok ? initial_violation : std::numeric_limits<double>::infinity();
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
  result.downrange_km = e.downrange_km;
  result.heat_load = e.heat_load;
  result.vertical_speed_ms = e.vertical_speed_ms;
  result.horizontal_speed_ms = e.horizontal_speed_ms;
  if (problem.depletes_mass()) {
    result.depletes_mass = true;
    result.propellant_used_kg = problem.initial_mass_kg() - e.final_mass_kg;
    result.propellant_left_kg = e.final_mass_kg - problem.dry_mass_kg();
  }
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

namespace {
std::string Fixed(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}
}  // namespace

std::string BriefReport(const OptimalControlResult& r, const OptimalControlOptions& o) {
  std::ostringstream out;
  out << "optimize: " << ToString(r.status) << " (" << r.message << ") after " << r.iterations
      << " iterations, " << Fixed(r.wall_time_s, 2) << " s\n";
  out << "  " << ToString(o.cost) << " " << std::setprecision(7) << r.cost << " (initial guess "
      << r.initial_cost << "), max constraint violation " << std::scientific << std::setprecision(2)
      << r.max_violation << std::defaultfloat << "\n";
  if (o.terminal == TerminalCondition::kTouchdown) {
    out << "  touchdown " << (r.touchdown ? "at " : "NOT reached, end at ")
        << Fixed(r.touchdown_time_s, 2) << " s: " << Fixed(r.vertical_speed_ms, 4) << " m/s down, "
        << Fixed(r.horizontal_speed_ms, 4) << " m/s along; flare at "
        << Fixed(r.flare_altitude_m, 3) << " m\n";
  } else {
    // the three terminal rows, by name (continuity rows come before them, peak rows after)
    auto row = [&r](const std::string& name) {
      for (std::size_t i = 0; i < r.constraint_names.size(); ++i) {
        if (r.constraint_names[i] == name) return r.constraint_values[i];
      }
      return std::nan("");
    };
    const std::string speeds = "radial speed " + Fixed(row("final_radial_speed_ms"), 4) +
                               " m/s, tangential speed " +
                               Fixed(row("final_tangential_speed_ms"), 4) + " m/s";
    if (r.touchdown) {
      out << "  the flight met the ground at " << Fixed(r.touchdown_time_s, 2)
          << " s, before the end of the horizon: " << speeds << "\n";
    } else {
      out << "  end of horizon: altitude " << Fixed(row("final_altitude_m"), 3) << " m, " << speeds
          << "\n";
    }
  }
  if (r.depletes_mass) {
    out << "  propellant " << Fixed(r.propellant_used_kg, 3) << " kg used, "
        << Fixed(r.propellant_left_kg, 3) << " kg left\n";
  }
  out << "  " << r.simulations << " segment simulations, " << r.gradient_evaluations
      << " gradient evaluations\n";
  return out.str();
}

bool IsFeasibleLanding(const OptimalControlResult& r, const OptimalControlOptions& options) {
  return r.touchdown && r.max_violation <= options.constraint_tolerance;
}

}  // namespace titanrl
