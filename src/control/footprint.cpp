#include "control/footprint.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace titanrl {

void WarmStartFromControls(OptimalLandingProblem& problem, const OptimalControlResult& solution) {
  if (static_cast<int>(solution.segments.size()) != problem.options().segments) return;
  std::vector<Controls> controls;
  for (const SolutionSegment& s : solution.segments) controls.push_back(s.controls);
  problem.SetWarmStart(controls, solution.horizon_scale, solution.flare_altitude_m);
}

namespace {

// iterations of a continuation step short of the site
constexpr int kContinuationIterations = 150;
// a feasible landing at most this much beyond a converged extreme of the downrange leaves
// that extreme the end
constexpr double kEndToleranceKm = 1.0;

// One solve, from a solution's controls or (guess null) from the constant guess
OptimalControlResult SolveOnce(const std::shared_ptr<const FlightModel>& model,
                               const IntegratorOptions& integrator,
                               const OptimalControlOptions& options,
                               const OptimalControlResult* guess,
                               const std::function<void(const IterationRecord&)>& log) {
  OptimalLandingProblem problem(model, integrator, options);
  if (guess != nullptr) WarmStartFromControls(problem, *guess);
  return SolveOptimalLanding(problem, log);
}

OptimalControlOptions AtSite(const OptimalControlOptions& options, double site_km) {
  OptimalControlOptions o = options;
  o.warm_start.clear();
  o.target.enabled = true;
  o.target.downrange_km = site_km;
  return o;
}

// the seed whose touchdown lies nearest the site (null when there is none)
const OptimalControlResult* NearestSeed(const std::vector<const OptimalControlResult*>& seeds,
                                        double site_km) {
  const OptimalControlResult* best = nullptr;
  for (const OptimalControlResult* s : seeds) {
    if (s == nullptr || s->segments.empty()) continue;
    if (best == nullptr ||
        std::fabs(s->downrange_km - site_km) < std::fabs(best->downrange_km - site_km)) {
      best = s;
    }
  }
  return best;
}

}  // namespace

ReachableEnd SolveReachableEnd(const std::shared_ptr<const FlightModel>& model,
                               const IntegratorOptions& integrator,
                               const OptimalControlOptions& options,
                               const OptimalControlResult& free, double direction) {
  OptimalControlOptions o = options;
  o.warm_start.clear();
  o.target.enabled = false;
  o.cost = direction < 0.0 ? CostKind::kMinDownrange : CostKind::kMaxDownrange;
  ReachableEnd end;
  end.reached_km = free.downrange_km;
  end.at_end = free;
  // the furthest feasible landing is the end; it is optimal where a converged solve landed
  // within kEndToleranceKm of it
  double converged_km = NAN;
  auto consider = [&](OptimalControlResult r) {
    ++end.solves;
    if (!IsFeasibleLanding(r, o)) return;
    if (r.success &&
        (std::isnan(converged_km) || direction * (r.downrange_km - converged_km) > 0.0)) {
      converged_km = r.downrange_km;
    }
    if (direction * (r.downrange_km - end.reached_km) >= 0.0) {
      end.reached_km = r.downrange_km;
      end.at_end = std::move(r);
    }
    end.optimal = std::fabs(end.reached_km - converged_km) <= kEndToleranceKm;
  };
  consider(SolveOnce(model, integrator, o, free.segments.empty() ? nullptr : &free, {}));
  // not converged from the free landing's controls (the heat optimum can hold the solve in
  // its neighbourhood): from the constant guess too, the further of the two kept
  if (!end.optimal) consider(SolveOnce(model, integrator, o, nullptr, {}));
  return end;
}

ReachableSites SolveReachableSites(const std::shared_ptr<const FlightModel>& model,
                                   const IntegratorOptions& integrator,
                                   const OptimalControlOptions& options,
                                   const OptimalControlResult& free) {
  ReachableSites sites;
  sites.near = SolveReachableEnd(model, integrator, options, free, -1.0);
  sites.far = SolveReachableEnd(model, integrator, options, free, +1.0);
  return sites;
}

SiteSolve SolveSite(const std::shared_ptr<const FlightModel>& model,
                    const IntegratorOptions& integrator, const OptimalControlOptions& options,
                    const std::vector<const OptimalControlResult*>& seeds, int steps,
                    const std::function<void(const IterationRecord&)>& log) {
  const double site_km = options.target.downrange_km;
  const OptimalControlOptions o = AtSite(options, site_km);
  SiteSolve s;
  // a converged solve, else the first landing at the site that meets every constraint
  const auto usable = [&](const OptimalControlResult& r) {
    return r.success || IsFeasibleLanding(r, o);
  };
  const OptimalControlResult* from = NearestSeed(seeds, site_km);
  s.result = SolveOnce(model, integrator, o, from, log);
  ++s.solves;
  if (usable(s.result)) return s;
  if (from != nullptr && steps > 1) {
    // continuation: the site stepped out from the seed's touchdown, each step from the last
    // (the steps short of the site only need a landing there, not its optimum)
    OptimalControlResult held = *from;
    const double from_km = from->downrange_km;
    for (int i = 1; i <= steps; ++i) {
      OptimalControlOptions step = AtSite(options, from_km + (site_km - from_km) * i / steps);
      if (i < steps) step.max_iterations = std::min(step.max_iterations, kContinuationIterations);
      OptimalControlResult r = SolveOnce(model, integrator, step, &held, log);
      ++s.solves;
      if (!usable(r)) break;
      if (i == steps) {
        s.result = std::move(r);
        return s;
      }
      held = std::move(r);
    }
  }
  if (from == nullptr) return s;  // the first solve was from the constant guess
  OptimalControlResult cold = SolveOnce(model, integrator, o, nullptr, log);
  ++s.solves;
  if (usable(cold)) s.result = std::move(cold);
  return s;
}

std::vector<FootprintPoint> SolveFootprintCurve(
    const std::shared_ptr<const FlightModel>& model, const IntegratorOptions& integrator,
    const OptimalControlOptions& options, const std::vector<double>& sites_km,
    const std::vector<const OptimalControlResult*>& seeds) {
  std::vector<FootprintPoint> points(sites_km.size());
  // outwards from the first seed's touchdown, so that each site starts from a solved neighbour
  const double centre_km = seeds.empty() || seeds.front() == nullptr
                               ? (sites_km.empty() ? 0.0 : sites_km.front())
                               : seeds.front()->downrange_km;
  std::vector<std::size_t> order(sites_km.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return std::fabs(sites_km[a] - centre_km) < std::fabs(sites_km[b] - centre_km);
  });
  std::vector<const OptimalControlResult*> solved = seeds;
  for (const std::size_t i : order) {
    SiteSolve s = SolveSite(model, integrator, AtSite(options, sites_km[i]), solved, 0);
    points[i] = {sites_km[i], std::move(s.result), s.solves};
    if (points[i].result.success) solved.push_back(&points[i].result);
  }
  return points;
}

}  // namespace titanrl
