#pragma once
// `titanrl optimize --budget-sweep`: what a soft landing costs in propellant. The heat-optimal
// landing is solved for each propellant budget of a list (the vehicle's mass held: the budget
// is the part of it that is propellant), the smallest budget that still lands softly within
// the limits is bracketed to --budget-resolution, and the table and the figure (heat load
// against the propellant used, the budgets that do not land marked) are written.

#include <string>
#include <vector>

#include "app/config.h"

namespace titanrl {

struct BudgetSweepRequest {
  std::vector<double> budgets_kg;  ///< ascending, each >= 0
  double resolution_kg = 5.0;      ///< the minimum is bracketed this finely
  std::string out_dir;
  std::string plot_format = "png";
};

/// Runs the sweep; returns the exit status (0 when some budget landed softly).
int RunBudgetSweep(const Config& config, const BudgetSweepRequest& request);

}  // namespace titanrl
