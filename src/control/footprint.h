#pragma once
// The landing footprint of a start: the nearest and the farthest touchdown on the ground track
// with a soft landing inside the propellant budget (optimal control with the downrange as the
// cost), and the heat-optimal landing to sites across that interval. With a constant mass (free
// thrust) a vehicle that can hold its altitude cruises on: the far end then stops at the time
// grid's end, not at a physical limit.

#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "control/optimal_control.h"

namespace titanrl {

/// One end of the reachable interval: the soft touchdown nearest to the start (direction -1)
/// or farthest from it (+1) within the budget, solved as the optimal control with the
/// downrange as its cost (from the free heat optimum's controls, then from the constant guess).
/// `reached_km` is the downrange of the furthest feasible soft landing the solves found, so
/// the interval reaches at least that far; `optimal` says that a solve converged within 1 km
/// of it, a local extreme of the downrange (no proof that no landing lies beyond it). Without
/// a feasible point it is the free landing.
struct ReachableEnd {
  double reached_km = 0.0;
  bool optimal = false;
  int solves = 0;
  OptimalControlResult at_end;  ///< the feasible landing at reached_km
};
ReachableEnd SolveReachableEnd(const std::shared_ptr<const FlightModel>& model,
                               const IntegratorOptions& integrator,
                               const OptimalControlOptions& options,
                               const OptimalControlResult& free, double direction);

struct ReachableSites {
  ReachableEnd near, far;
  bool Reaches(double site_km) const {
    return site_km >= near.reached_km && site_km <= far.reached_km;
  }
  /// Beyond an end the solver converged to: no solve found a soft landing there
  bool Unreachable(double site_km) const {
    return (near.optimal && site_km < near.reached_km) || (far.optimal && site_km > far.reached_km);
  }
};
ReachableSites SolveReachableSites(const std::shared_ptr<const FlightModel>& model,
                                   const IntegratorOptions& integrator,
                                   const OptimalControlOptions& options,
                                   const OptimalControlResult& free);

/// The heat-optimal landing (options' own cost) at the site options.target names: from the
/// solved landing among `seeds` whose touchdown is nearest the site, then by continuation
/// (sites stepping from that landing towards the site in `steps` equal steps, each
/// warm-started from the last, those short of the site at most 150 iterations), then from the
/// constant guess. It stops at the first converged solve or the
/// first landing at the site that meets every constraint (a solve stopped at its iteration
/// limit: its heat load bounds the site's optimum from above). Each solve's iterations go to
/// `log` when it is set.
struct SiteSolve {
  OptimalControlResult result;
  int solves = 0;
};
SiteSolve SolveSite(const std::shared_ptr<const FlightModel>& model,
                    const IntegratorOptions& integrator, const OptimalControlOptions& options,
                    const std::vector<const OptimalControlResult*>& seeds, int steps = 4,
                    const std::function<void(const IterationRecord&)>& log = {});

/// One site of the footprint curve: the heat-optimal landing within plan_tolerance_m of it.
struct FootprintPoint {
  double site_km = 0.0;
  OptimalControlResult result;
  int solves = 0;
  /// the solution's touchdown miss of the site (m, positive beyond it)
  double miss_m() const { return kMetersPerKm * (result.downrange_km - site_km); }
};

/// The heat-optimal landing (options' own cost) to each site, solved outwards from the first
/// seed's touchdown, each from the solved landing nearest to it (seeds included; one attempt
/// and the constant guess, no continuation). Returned in the order of `sites_km`.
std::vector<FootprintPoint> SolveFootprintCurve(
    const std::shared_ptr<const FlightModel>& model, const IntegratorOptions& integrator,
    const OptimalControlOptions& options, const std::vector<double>& sites_km,
    const std::vector<const OptimalControlResult*>& seeds);

/// Warm-starts `problem` from a solution's controls, horizon scale and flare altitude (the
/// same segment count), leaving the solver's point to the problem's own scales.
void WarmStartFromControls(OptimalLandingProblem& problem, const OptimalControlResult& solution);

}  // namespace titanrl
