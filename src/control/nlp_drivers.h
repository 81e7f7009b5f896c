#pragma once
// The two NLP solvers of the landing problem (SolveOptimalLanding picks one). Each runs from a
// start point and fills the solver's part of the result: status, message, iterations, the
// iteration log and (IPOPT) the multipliers.

#include <functional>
#include <vector>

#include "control/optimal_control.h"

namespace titanrl {

/// IPOPT (interior point, limited-memory Hessian) from x0; *x is the point it reports (its last
/// iterate, or the best point it evaluated when it failed and that point is better). One IPOPT
/// solve runs at a time in a process (MUMPS is not thread-safe); returns the seconds this call
/// waited for another thread's solve.
double RunIpopt(OptimalLandingProblem& problem,
                const std::function<void(const IterationRecord&)>& log,
                const std::vector<double>& x0, double initial_violation, double initial_objective,
                std::vector<double>* x, OptimalControlResult* result);

/// NLopt SLSQP on the same functions from xs (updated in place): bounds on the constraints
/// become one-sided inequalities, each row scaled by its largest gradient entry at the start.
void RunSlsqp(OptimalLandingProblem& problem,
              const std::function<void(const IterationRecord&)>& log, std::vector<double>& xs,
              OptimalControlResult* result);

}  // namespace titanrl
