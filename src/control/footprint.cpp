#include "control/footprint.h"

#include <cmath>

namespace titanrl {

void WarmStartFromControls(OptimalLandingProblem& problem, const OptimalControlResult& solution) {
  if (static_cast<int>(solution.segments.size()) != problem.options().segments) return;
  std::vector<Controls> controls;
  for (const SolutionSegment& s : solution.segments) controls.push_back(s.controls);
  problem.SetWarmStart(controls, solution.horizon_scale, solution.flare_altitude_m);
}

namespace {
OptimalControlResult SolveFrom(const std::shared_ptr<const FlightModel>& model,
                               const IntegratorOptions& integrator,
                               const OptimalControlOptions& options,
                               const OptimalControlResult* guess) {
  OptimalLandingProblem problem(model, integrator, options);
  if (guess != nullptr && !guess->segments.empty()) WarmStartFromControls(problem, *guess);
  OptimalControlResult r = SolveOptimalLanding(problem, {});
  if (!r.success && guess != nullptr) {
    // from the constant guess instead: a warm start far from this problem's optimum can stall
    OptimalLandingProblem cold(model, integrator, options);
    OptimalControlResult second = SolveOptimalLanding(cold, {});
    if (second.success) r = std::move(second);
  }
  return r;
}
}  // namespace

ReachableEnd BracketReachableEnd(const std::shared_ptr<const FlightModel>& model,
                                 const IntegratorOptions& integrator,
                                 const OptimalControlOptions& options,
                                 const OptimalControlResult& free, double direction,
                                 const BracketOptions& bracket) {
  ReachableEnd end;
  end.reached_km = free.downrange_km;
  end.at_end = free;
  double step_km = bracket.first_step_km;
  auto solve_at = [&](double site_km) {
    OptimalControlOptions o = options;
    o.warm_start.clear();
    o.target.enabled = true;
    o.target.downrange_km = site_km;
    o.max_iterations = std::min(o.max_iterations, bracket.probe_iterations);
    ++end.solves;
    return SolveFrom(model, integrator, o, &end.at_end);
  };
  // outwards, doubling the step, until a site cannot be reached
  while (end.solves < bracket.max_solves) {
    const double site_km = end.reached_km + direction * step_km;
    if (site_km < 0.0) break;
    OptimalControlResult r = solve_at(site_km);
    if (!r.success) {
      end.failed_km = site_km;
      break;
    }
    end.reached_km = site_km;
    end.at_end = std::move(r);
    step_km *= 2.0;
  }
  // then the gap between the last success and the failure, halved
  while (std::isfinite(end.failed_km) &&
         std::fabs(end.failed_km - end.reached_km) > bracket.resolution_km &&
         end.solves < bracket.max_solves) {
    const double site_km = 0.5 * (end.reached_km + end.failed_km);
    OptimalControlResult r = solve_at(site_km);
    if (r.success) {
      end.reached_km = site_km;
      end.at_end = std::move(r);
    } else {
      end.failed_km = site_km;
    }
  }
  return end;
}

ReachableSites BracketReachableSites(const std::shared_ptr<const FlightModel>& model,
                                     const IntegratorOptions& integrator,
                                     const OptimalControlOptions& options,
                                     const OptimalControlResult& free,
                                     const BracketOptions& bracket) {
  ReachableSites sites;
  sites.near = BracketReachableEnd(model, integrator, options, free, -1.0, bracket);
  sites.far = BracketReachableEnd(model, integrator, options, free, +1.0, bracket);
  return sites;
}

std::vector<FootprintPoint> SolveFootprintCurve(const std::shared_ptr<const FlightModel>& model,
                                                const IntegratorOptions& integrator,
                                                const OptimalControlOptions& options,
                                                const std::vector<double>& sites_km,
                                                const OptimalControlResult* guess) {
  std::vector<FootprintPoint> points;
  for (const double site_km : sites_km) {
    OptimalControlOptions o = options;
    o.warm_start.clear();
    o.target.enabled = true;
    o.target.downrange_km = site_km;
    // the solved neighbour nearest to this site, else the caller's guess
    const OptimalControlResult* from = guess;
    double best = INFINITY;
    for (const FootprintPoint& p : points) {
      if (p.result.success && std::fabs(p.site_km - site_km) < best) {
        best = std::fabs(p.site_km - site_km);
        from = &p.result;
      }
    }
    points.push_back({site_km, SolveFrom(model, integrator, o, from)});
  }
  return points;
}

}  // namespace titanrl
