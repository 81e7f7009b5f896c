#include "app/footprint.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>

#include "control/footprint.h"
#include "eval/cases.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

namespace {

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

nlohmann::json EndJson(const ReachableEnd& end) {
  const OptimalControlResult& r = end.at_end;
  return {{"reached_km", end.reached_km},
          {"optimal", end.optimal},
          {"solves", end.solves},
          {"status", ToString(r.status)},
          {"iterations", r.iterations},
          {"heat_load", r.heat_load},
          {"touchdown_time_s", r.touchdown_time_s},
          {"vertical_speed_ms", r.vertical_speed_ms},
          {"horizontal_speed_ms", r.horizontal_speed_ms},
          {"propellant_used_kg", r.propellant_used_kg}};
}

}  // namespace

int RunFootprint(const Config& config, const FootprintRequest& request) {
  Require(request.sites >= 2 && request.sites <= 200, "--footprint", request.sites,
          "must be in [2, 200] sites");
  Require(request.dispersed_cases >= 0 && request.dispersed_cases <= 100000, "--footprint-cases",
          request.dispersed_cases, "must be in [0, 100000]");
  Require(config.optimal_control.terminal == TerminalCondition::kTouchdown, "--footprint",
          ToString(config.optimal_control.terminal), "needs optimal_control.terminal = touchdown");
  if (request.plot_format != "none") ValidatePlotPath("x." + request.plot_format, "--plot-format");
  StagedDirectory out(request.out_dir, "optimize", "--out");
  const auto start = std::chrono::steady_clock::now();
  OptimalControlOptions o = config.optimal_control;
  o.target.enabled = false;
  o.warm_start.clear();
  const auto model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  // the free heat optimum first: the guess of the ends and of the curve
  OptimalLandingProblem free_problem(model, config.integrator, o);
  const OptimalControlResult free_result = SolveOptimalLanding(free_problem, {});
  spdlog::info("footprint: free landing {} at {:.3f} km, heat load {:.6e}",
               ToString(free_result.status), free_result.downrange_km, free_result.cost);
  const OptimalControlResult* guess = free_result.success ? &free_result : nullptr;
  OptimalControlOptions site_options = o;
  site_options.target = config.target;
  ReachableSites reach;
  if (free_result.success) {
    reach = SolveReachableSites(model, config.integrator, site_options, free_result);
    spdlog::info(
        "footprint: nearest soft landing {:.3f} km ({}), farthest {:.3f} km ({}), {} solves",
        reach.near.reached_km, ToString(reach.near.at_end.status), reach.far.reached_km,
        ToString(reach.far.at_end.status), reach.near.solves + reach.far.solves);
  }
  std::vector<FootprintPoint> curve;
  if (free_result.success) {
    // the sites from the near end to the far end, the ends moved inside by half the plan
    // tolerance (at an extreme of the downrange the site's constraint leaves a single point)
    const double inset_km = 0.5 * site_options.target.plan_tolerance_m / kMetersPerKm;
    const double lo = reach.near.reached_km + inset_km, hi = reach.far.reached_km - inset_km;
    std::vector<double> sites;
    for (int i = 0; i < request.sites; ++i)
      sites.push_back(lo + (hi - lo) * i / (request.sites - 1));
    curve = SolveFootprintCurve(model, config.integrator, site_options, sites,
                                {guess, &reach.near.at_end, &reach.far.at_end});
    for (const FootprintPoint& p : curve) {
      spdlog::info("footprint: site {:.3f} km: {} heat load {:.6e} (x{:.4f} of free)", p.site_km,
                   ToString(p.result.status), p.result.heat_load,
                   free_result.success ? p.result.heat_load / free_result.cost : NAN);
    }
  }
  const double nominal_s = SecondsSince(start);

  // the reachable interval of dispersed cases
  nlohmann::json dispersed = nlohmann::json::array();
  std::vector<double> near_shift, far_shift;
  if (request.dispersed_cases > 0 && free_result.success) {
    const EvaluatorSetup setup = EvaluatorSetupOf(config);
    CaseModels models(setup.planet, setup.atmosphere.density_interpolation, setup.vehicle);
    const std::vector<EvaluationCase> cases =
        MakeCases(NominalCase(setup), setup.evaluation.dispersions, false, request.dispersed_cases,
                  setup.evaluation.seed);
    for (const EvaluationCase& c : cases) {
      const auto case_model = models.For(c);
      const State x0 = DispersedStart(*case_model, c.initial_altitude_km, c.along_track_scale,
                                      c.stress.initial_vertical_speed_ms);
      OptimalControlOptions co = site_options;
      co.initial_state = {x0[0] + case_model->planet().radius_km, x0[1], x0[2]};
      OptimalControlOptions free_case = co;
      free_case.target.enabled = false;
      OptimalLandingProblem case_problem(case_model, config.integrator, free_case);
      WarmStartFromControls(case_problem, free_result);
      const OptimalControlResult case_free = SolveOptimalLanding(case_problem, {});
      const ReachableSites r =
          case_free.success ? SolveReachableSites(case_model, config.integrator, co, case_free)
                            : ReachableSites{};
      nlohmann::json row = {{"case", c.index},
                            {"density_scale", c.density_scale},
                            {"mass_kg", c.mass_kg},
                            {"cd0", c.cd0},
                            {"initial_altitude_km", c.initial_altitude_km},
                            {"along_track_scale", c.along_track_scale},
                            {"free_status", ToString(case_free.status)},
                            {"free_downrange_km", case_free.downrange_km},
                            {"nearest", EndJson(r.near)},
                            {"farthest", EndJson(r.far)},
                            {"reaches_nominal_free_landing",
                             case_free.success && r.Reaches(free_result.downrange_km)}};
      if (case_free.success) {
        near_shift.push_back(r.near.reached_km - reach.near.reached_km);
        far_shift.push_back(r.far.reached_km - reach.far.reached_km);
      }
      spdlog::info("footprint: case {}: [{:.3f}, {:.3f}] km ({})", c.index, r.near.reached_km,
                   r.far.reached_km, ToString(case_free.status));
      dispersed.push_back(row);
    }
  }
  auto stats = [](std::vector<double> v) {
    if (v.empty()) return nlohmann::json(nullptr);
    std::sort(v.begin(), v.end());
    double mean = 0.0;
    for (double x : v) mean += x / static_cast<double>(v.size());
    return nlohmann::json{
        {"min", v.front()}, {"mean", mean}, {"max", v.back()}, {"count", v.size()}};
  };

  nlohmann::json j;
  j["start"] = o.initial_state.empty()
                   ? nlohmann::json{{"circular_orbit_altitude_km", o.initial_altitude_km}}
                   : nlohmann::json{{"r_km", o.initial_state[0]},
                                    {"ur_kms", o.initial_state[1]},
                                    {"ut_kms", o.initial_state[2]}};
  j["propellant_kg"] = config.vehicle.depletes_mass() ? nlohmann::json(config.vehicle.propellant_kg)
                                                      : nlohmann::json(nullptr);
  j["note"] =
      config.vehicle.depletes_mass()
          ? "the reachable interval of a soft touchdown within the propellant budget"
          : "constant mass: the thrust is free, so the far end is where the time grid ends, "
            "not a physical limit";
  j["free_landing"] = {{"status", ToString(free_result.status)},
                       {"downrange_km", free_result.downrange_km},
                       {"heat_load", free_result.cost}};
  j["nearest"] = EndJson(reach.near);
  j["farthest"] = EndJson(reach.far);
  j["reachable"] = free_result.success
                       ? nlohmann::json{{"near_km", reach.near.reached_km},
                                        {"far_km", reach.far.reached_km},
                                        {"width_km", reach.far.reached_km - reach.near.reached_km}}
                       : nlohmann::json(nullptr);
  nlohmann::json sites = nlohmann::json::array();
  for (const FootprintPoint& p : curve) {
    sites.push_back({{"site_km", p.site_km},
                     {"status", ToString(p.result.status)},
                     {"success", p.result.success},
                     {"heat_load", p.result.heat_load},
                     {"heat_ratio_to_free",
                      free_result.success ? nlohmann::json(p.result.heat_load / free_result.cost)
                                          : nlohmann::json(nullptr)},
                     {"touchdown_downrange_km", p.result.downrange_km},
                     {"miss_m", p.miss_m()},
                     {"vertical_speed_ms", p.result.vertical_speed_ms},
                     {"horizontal_speed_ms", p.result.horizontal_speed_ms},
                     {"propellant_used_kg", p.result.propellant_used_kg},
                     {"iterations", p.result.iterations},
                     {"solves", p.solves},
                     {"wall_time_s", p.result.wall_time_s}});
  }
  j["sites"] = sites;
  j["nominal_wall_time_s"] = nominal_s;
  j["dispersed_cases"] = dispersed;
  j["dispersed_shift_km"] = {{"near", stats(near_shift)}, {"far", stats(far_shift)}};
  j["wall_time_s"] = SecondsSince(start);
  WriteJson(out.File("footprint.json"), j);
  WriteFileAtomic(out.File("footprint.csv"), [&](std::ostream& os) {
    os << "site_km,status,heat_load,heat_ratio_to_free,touchdown_downrange_km,miss_m,"
          "vertical_speed_ms,horizontal_speed_ms,propellant_used_kg\n"
       << std::setprecision(12);
    for (const FootprintPoint& p : curve) {
      os << p.site_km << "," << ToString(p.result.status) << "," << p.result.heat_load << ",";
      if (free_result.success) os << p.result.heat_load / free_result.cost;
      os << "," << p.result.downrange_km << "," << p.miss_m() << "," << p.result.vertical_speed_ms
         << "," << p.result.horizontal_speed_ms << "," << p.result.propellant_used_kg << "\n";
    }
  });
  if (request.plot_format != "none" && free_result.success) {
    PlotSeries solved{"heat-optimal landing at the site", {}, {}, false, "linespoints lw 2 pt 7"};
    PlotSeries failed{"no solution", {}, {}, false, "points pt 2 ps 2 lc rgb 'red'"};
    double low = INFINITY, high = 0.0;
    for (const FootprintPoint& p : curve) {
      if (p.result.success) {
        solved.x.push_back(p.site_km);
        solved.y.push_back(p.result.heat_load);
        low = std::min(low, p.result.heat_load);
        high = std::max(high, p.result.heat_load);
      }
    }
    if (!std::isfinite(low)) low = high = free_result.cost;
    for (const FootprintPoint& p : curve) {
      if (!p.result.success) {
        failed.x.push_back(p.site_km);
        failed.y.push_back(low);
      }
    }
    PlotPanel panel;
    panel.title = "Heat load of the optimal landing against the site";
    panel.x_label = "site downrange (km along the ground track from the start)";
    panel.y_label = "heat load, sqrt(kg/m^3) (m/s)^3 s";
    panel.series = {solved};
    if (!failed.x.empty()) panel.series.push_back(failed);
    for (const auto& [name, km] : {std::pair{"nearest soft landing", reach.near.reached_km},
                                   std::pair{"farthest soft landing", reach.far.reached_km}}) {
      panel.series.push_back(
          PlotSeries{name, {km, km}, {low, high}, false, "lines dt 2 lw 2 lc rgb 'black'"});
    }
    if (free_result.success) {
      panel.series.push_back(PlotSeries{"free landing (the heat optimum)",
                                        {free_result.downrange_km},
                                        {free_result.cost},
                                        false,
                                        "points pt 9 ps 2.5 lc rgb 'dark-green'"});
    }
    panel.key = "top center box opaque";
    Figure fig;
    fig.title = "Landing footprint of the start: the reachable interval and what each site costs";
    fig.panels = {panel};
    WriteFigure(out.File("footprint." + request.plot_format), fig);
  }
  out.Commit();
  std::cout << "footprint: free landing at " << Fixed(free_result.downrange_km, 3) << " km ("
            << ToString(free_result.status) << ")\n";
  if (!free_result.success) {
    std::cerr << "titanrl: failure: the free landing was not solved ("
              << ToString(free_result.status) << "; files written in " << request.out_dir << ")\n";
    return 1;
  }
  auto bracket = [](const ReachableEnd& e) {
    return Fixed(e.reached_km, 1) + " km" +
           (e.optimal ? " (a converged extreme)"
                      : " (at least: the solve ended with " + ToString(e.at_end.status) + ")");
  };
  std::cout << "  reachable with a soft touchdown: " << bracket(reach.near) << " to "
            << bracket(reach.far) << "; " << reach.near.solves + reach.far.solves
            << " solves for the ends and " << curve.size() << " for the sites, "
            << Fixed(nominal_s, 1) << " s\n";
  for (const FootprintPoint& p : curve) {
    std::cout << "  site " << Fixed(p.site_km, 3) << " km: " << ToString(p.result.status)
              << ", heat x"
              << (free_result.success ? Fixed(p.result.heat_load / free_result.cost, 4) : "n/a")
              << ", miss " << Fixed(p.miss_m(), 2) << " m\n";
  }
  if (!near_shift.empty()) {
    const nlohmann::json near = stats(near_shift), far = stats(far_shift);
    std::cout << "  " << near_shift.size() << " dispersed cases: the near end moves "
              << Fixed(near["min"].get<double>(), 1) << " to "
              << Fixed(near["max"].get<double>(), 1) << " km, the far end "
              << Fixed(far["min"].get<double>(), 1) << " to " << Fixed(far["max"].get<double>(), 1)
              << " km\n";
  }
  std::cout << "  wrote " << request.out_dir << "/{footprint.json,footprint.csv"
            << (request.plot_format != "none" ? ",footprint." + request.plot_format : "") << "}\n";
  return 0;
}

}  // namespace titanrl
