#pragma once
// The landing footprint of a start: the nearest and the farthest touchdown on the ground track
// with a soft landing inside the propellant budget (optimal control with the downrange as the
// cost), and the heat-optimal landing to sites across that interval. With a constant mass (free
// thrust) a vehicle that can hold its altitude cruises on: the far end then stops at the time
// grid's end, not at a physical limit.

#include <cmath>
#include <memory>
#include <vector>

#include "control/optimal_control.h"

namespace titanrl {

/// One end of the reachable interval, bracketed: the farthest site from the free landing on
/// that side that a heat-optimal solve lands at (soft, within the budget, within the site's
/// plan tolerance), and the nearest one beyond it that no solve could (NaN when the probes
/// stopped first).
struct ReachableEnd {
  double reached_km = 0.0;
  double failed_km = NAN;
  int solves = 0;
  OptimalControlResult at_end;  ///< the solve at reached_km
};

/// The reachable interval of one start: each end found by solving the heat-optimal landing at
/// sites stepping away from the free landing (`free`, a solved heat optimum), the step doubling
/// while the solves succeed, then halving the gap between the last success and the first
/// failure until it is below `resolution_km` (each solve warm-started from the nearest success).
/// At most `max_solves` solves an end; a failing probe stops at `probe_iterations`.
struct ReachableSites {
  ReachableEnd near, far;
  bool Reaches(double site_km) const {
    return site_km >= near.reached_km && site_km <= far.reached_km;
  }
  /// Outside the bracket of an end: a site beyond a failed probe
  bool Unreachable(double site_km) const {
    return (std::isfinite(near.failed_km) && site_km <= near.failed_km) ||
           (std::isfinite(far.failed_km) && site_km >= far.failed_km);
  }
};
struct BracketOptions {
  double first_step_km = 25.0;
  double resolution_km = 5.0;
  int max_solves = 10;
  int probe_iterations = 200;
};
ReachableEnd BracketReachableEnd(const std::shared_ptr<const FlightModel>& model,
                                 const IntegratorOptions& integrator,
                                 const OptimalControlOptions& options,
                                 const OptimalControlResult& free, double direction,
                                 const BracketOptions& bracket);
ReachableSites BracketReachableSites(const std::shared_ptr<const FlightModel>& model,
                                     const IntegratorOptions& integrator,
                                     const OptimalControlOptions& options,
                                     const OptimalControlResult& free,
                                     const BracketOptions& bracket = {});

/// One site of the footprint curve: the heat-optimal landing within plan_tolerance_m of it.
struct FootprintPoint {
  double site_km = 0.0;
  OptimalControlResult result;
  /// the solution's touchdown miss of the site (m, positive beyond it)
  double miss_m() const { return kMetersPerKm * (result.downrange_km - site_km); }
};

/// The heat-optimal landing (options' own cost) to each site, each warm-started from the
/// solved neighbour nearest to it (the first from `guess`).
std::vector<FootprintPoint> SolveFootprintCurve(const std::shared_ptr<const FlightModel>& model,
                                                const IntegratorOptions& integrator,
                                                const OptimalControlOptions& options,
                                                const std::vector<double>& sites_km,
                                                const OptimalControlResult* guess = nullptr);

/// Warm-starts `problem` from a solution's controls, horizon scale and flare altitude (the
/// same segment count), leaving the solver's point to the problem's own scales.
void WarmStartFromControls(OptimalLandingProblem& problem, const OptimalControlResult& solution);

}  // namespace titanrl
