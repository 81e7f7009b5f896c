#include <algorithm>
#include <cmath>
#include <nlopt.hpp>
#include <string>

#include "control/nlp_drivers.h"

namespace titanrl {

void RunSlsqp(OptimalLandingProblem& problem,
              const std::function<void(const IterationRecord&)>& log, std::vector<double>& xs,
              OptimalControlResult* result) {
  const OptimalControlOptions& o = problem.options();
  // NLopt SLSQP on the same functions: bounds on g become one-sided inequalities
  const int n = problem.num_variables(), m = problem.num_constraints();
  nlopt::opt opt(nlopt::LD_SLSQP, n);
  opt.set_lower_bounds(problem.lower());
  opt.set_upper_bounds(problem.upper());
  struct Data {
    OptimalLandingProblem* problem;
    std::vector<int> rows;      // constraint index
    std::vector<double> signs;  // +1: g - upper <= 0, -1: lower - g <= 0
    std::vector<double> bounds;
    std::vector<double> scales;
    std::vector<IterationRecord>* records;
    const std::function<void(const IterationRecord&)>* log;
    int iteration = 0;
  };
  Data ineq{&problem, {}, {}, {}, {}, &result->iterations_log, &log}, eq = ineq;
  // SLSQP is sensitive to scaling: divide each constraint by its largest gradient entry at
  // the initial guess (IPOPT does the same internally)
  std::vector<double> row_scale(m, 1.0);
  {
    const auto& e0 = problem.Evaluate(xs, true);
    if (e0.ok) {
      for (int i = 0; i < m; ++i) {
        double big = 0.0;
        for (int j = 0; j < n; ++j) big = std::max(big, std::fabs(e0.jacobian[i * n + j]));
        row_scale[i] = 1.0 / std::max(1.0, big);
      }
    }
  }
  for (int i = 0; i < m; ++i) {
    const double lo = problem.solver_lower(i), hi = problem.solver_upper(i);
    if (lo == hi) {
      eq.rows.push_back(i);
      eq.signs.push_back(row_scale[i]);
      eq.bounds.push_back(lo);
      continue;
    }
    if (std::isfinite(hi)) {
      ineq.rows.push_back(i);
      ineq.signs.push_back(row_scale[i]);
      ineq.bounds.push_back(hi);
    }
    if (std::isfinite(lo)) {
      ineq.rows.push_back(i);
      ineq.signs.push_back(-row_scale[i]);
      ineq.bounds.push_back(lo);
    }
  }
  auto objective = [](unsigned n, const double* xv, double* grad, void* d) {
    auto* data = static_cast<Data*>(d);
    const auto& e = data->problem->Evaluate(std::vector<double>(xv, xv + n), grad != nullptr);
    if (!e.ok) throw nlopt::forced_stop();
    if (grad != nullptr) {
      std::copy(e.gradient.begin(), e.gradient.end(), grad);
      IterationRecord rec{++data->iteration, e.objective, data->problem->MaxViolation(e.g), 0.0};
      data->records->push_back(rec);
      if (*data->log) (*data->log)(rec);
    }
    return e.objective;
  };
  auto constraints = [](unsigned mc, double* out, unsigned n, const double* xv, double* grad,
                        void* d) {
    auto* data = static_cast<Data*>(d);
    const auto& e = data->problem->Evaluate(std::vector<double>(xv, xv + n), grad != nullptr);
    if (!e.ok) throw nlopt::forced_stop();
    for (unsigned r = 0; r < mc; ++r) {
      const int i = data->rows[r];
      out[r] = data->signs[r] * (e.g[i] - data->bounds[r]);
      if (grad != nullptr) {
        for (unsigned j = 0; j < n; ++j) grad[r * n + j] = data->signs[r] * e.jacobian[i * n + j];
      }
    }
  };
  opt.set_min_objective(objective, &ineq);
  if (!ineq.rows.empty()) {
    // tolerances in the scaled rows' units: constraint_tolerance of the unscaled constraint
    std::vector<double> tol(ineq.rows.size());
    for (std::size_t r = 0; r < tol.size(); ++r)
      tol[r] = 0.1 * o.constraint_tolerance * std::fabs(ineq.signs[r]);
    opt.add_inequality_mconstraint(constraints, &ineq, tol);
  }
  if (!eq.rows.empty()) {
    std::vector<double> tol(eq.rows.size());
    for (std::size_t r = 0; r < tol.size(); ++r)
      tol[r] = 0.1 * o.constraint_tolerance * std::fabs(eq.signs[r]);
    opt.add_equality_mconstraint(constraints, &eq, tol);
  }
  opt.set_ftol_rel(o.slsqp_ftol_rel);
  opt.set_maxeval(o.max_iterations * 5);
  double f = 0.0;
  try {
    const nlopt::result res = opt.optimize(xs, f);
    result->status =
        res == nlopt::MAXEVAL_REACHED ? SolveStatus::kMaxIterations : SolveStatus::kSuccess;
    result->message = "NLopt SLSQP finished with code " + std::to_string(static_cast<int>(res));
  } catch (const nlopt::forced_stop&) {
    result->status = SolveStatus::kSimulationFailed;
    result->message = "NLopt SLSQP stopped: a trajectory could not be simulated";
  } catch (const std::exception& ex) {
    result->status = SolveStatus::kSolverFailed;
    result->message = std::string("NLopt SLSQP failed: ") + ex.what();
  }
  result->iterations += ineq.iteration;
}

}  // namespace titanrl
