#include "app/budget_sweep.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>

#include "control/optimal_control.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

namespace {

// One budget's solve.
struct BudgetPoint {
  double budget_kg = 0.0;
  OptimalControlResult result;
  bool soft = false;  ///< lands within the limits with at most the budget burnt
};

// The problem of `config` with budget_kg of the vehicle's mass as propellant. A budget of 0
// flies alpha alone (no thrust to spend).
BudgetPoint SolveBudget(const Config& config, double budget_kg,
                        const std::optional<OptimalControlResult>& warm, bool cold = true) {
  Config c = config;
  c.vehicle.propellant_kg = budget_kg;
  c.optimal_control.propellant_reserve_kg = 0.0;  // what the landing itself needs
  OptimalControlOptions& o = c.optimal_control;
  if (budget_kg == 0.0) {
    o.controls = ControlSet::kAlpha;
    o.bounds.fixed_thrust_n = 0.0;
  }
  BudgetPoint p;
  p.budget_kg = budget_kg;
  const auto model = BuildFlightModel(c.planet, c.atmosphere, c.vehicle);
  auto solve = [&](bool warm_started) {
    OptimalLandingProblem problem(model, c.integrator, o);
    if (warm_started) {
      // the neighbour's controls, its thrust scaled to burn at most this budget
      const double scale =
          warm->propellant_used_kg > budget_kg ? budget_kg / warm->propellant_used_kg : 1.0;
      std::vector<Controls> controls;
      for (const SolutionSegment& s : warm->segments) {
        controls.push_back(s.controls);
        controls.back().thrust_n *= scale;
      }
      problem.SetWarmStart(controls, warm->horizon_scale, warm->flare_altitude_m);
    }
    return SolveOptimalLanding(problem, nullptr);
  };
  auto soft = [&](const OptimalControlResult& r) { return IsFeasibleLanding(r, o); };
  const bool warm_usable = warm && !warm->segments.empty();
  if (cold || !warm_usable) p.result = solve(false);
  // also from the neighbouring budget's optimum, the better of the two kept
  if (warm_usable) {
    OptimalControlResult second = solve(true);
    const bool better = !cold || (soft(second) && !soft(p.result)) ||
                        (soft(second) == soft(p.result) && second.cost < p.result.cost);
    if (better) p.result = std::move(second);
  }
  p.soft = soft(p.result);
  spdlog::info("budget {:.1f} kg: {} after {} iterations, heat load {:.6e}, {:.2f} kg used, {}",
               budget_kg, ToString(p.result.status), p.result.iterations, p.result.cost,
               p.result.propellant_used_kg, p.soft ? "soft" : "does not land softly");
  return p;
}

}  // namespace

int RunBudgetSweep(const Config& config, const BudgetSweepRequest& request) {
  Require(config.vehicle.depletes_mass(), "--budget-sweep", "vehicle.constant_mass = true",
          "needs a vehicle that burns propellant (vehicle.constant_mass = false)");
  Require(!request.budgets_kg.empty(), "--budget-sweep", "(empty)", "needs at least one budget");
  for (std::size_t i = 0; i < request.budgets_kg.size(); ++i) {
    const double b = request.budgets_kg[i];
    Require(std::isfinite(b) && b >= 0.0 && b < config.vehicle.mass_kg,
            "--budget-sweep[" + std::to_string(i) + "]", b,
            "must be >= 0 and below vehicle.mass_kg (the budget is part of the vehicle's mass)");
    Require(i == 0 || b > request.budgets_kg[i - 1], "--budget-sweep[" + std::to_string(i) + "]", b,
            "budgets must increase");
  }
  Require(std::isfinite(request.resolution_kg) && request.resolution_kg >= 0.01 &&
              request.resolution_kg <= 1e4,
          "--budget-resolution", request.resolution_kg, "must be in [0.01, 1e4] kg");
  if (request.plot_format != "none") ValidatePlotPath("x." + request.plot_format, "--plot-format");
  StagedDirectory out(request.out_dir, "optimize", "--out");

  // from the largest budget down, each solve also started from the optimum above it (its
  // thrust scaled into the smaller budget): a continuation that follows one family of optima
  std::vector<BudgetPoint> points;
  std::optional<OptimalControlResult> warm;
  for (auto b = request.budgets_kg.rbegin(); b != request.budgets_kg.rend(); ++b) {
    points.push_back(SolveBudget(config, *b, warm));
    if (points.back().soft) warm = points.back().result;
  }
  std::reverse(points.begin(), points.end());
  // and up again: a smaller budget's optimum is a flight a larger budget may fly, so each solve
  // also starts from the one below; the better kept (a larger budget never costs more heat)
  for (std::size_t i = 1; i < points.size(); ++i) {
    if (!points[i - 1].soft) continue;
    BudgetPoint up = SolveBudget(config, points[i].budget_kg, points[i - 1].result, false);
    if (up.soft && (!points[i].soft || up.result.cost < points[i].result.cost))
      points[i] = std::move(up);
  }
  // the smallest budget that lands softly, bracketed between the largest budget below it that
  // does not and itself
  auto first_soft =
      std::find_if(points.begin(), points.end(), [](const auto& p) { return p.soft; });
  std::optional<double> minimum_kg;
  double bracket_low_kg = std::numeric_limits<double>::quiet_NaN();
  if (first_soft != points.end()) {
    double high = first_soft->budget_kg;
    std::optional<OptimalControlResult> high_result = first_soft->result;
    if (first_soft != points.begin()) {
      double low = std::prev(first_soft)->budget_kg;
      while (high - low > request.resolution_kg) {
        const double mid = 0.5 * (low + high);
        BudgetPoint p = SolveBudget(config, mid, high_result);
        const bool soft = p.soft;
        if (soft) {
          high = mid;
          high_result = p.result;
        } else {
          low = mid;
        }
        points.push_back(std::move(p));
      }
      bracket_low_kg = low;
    }
    minimum_kg = high;
  }
  std::sort(points.begin(), points.end(),
            [](const auto& a, const auto& b) { return a.budget_kg < b.budget_kg; });

  WriteFileAtomic(out.File("budget_sweep.csv"), [&](std::ostream& os) {
    os << "budget_kg,dry_mass_kg,status,soft,heat_load,propellant_used_kg,propellant_left_kg,"
          "touchdown_time_s,vertical_speed_ms,horizontal_speed_ms,max_violation,iterations,"
          "wall_time_s\n"
       << std::setprecision(10);
    for (const BudgetPoint& p : points) {
      const OptimalControlResult& r = p.result;
      os << p.budget_kg << "," << config.vehicle.mass_kg - p.budget_kg << "," << ToString(r.status)
         << "," << (p.soft ? 1 : 0) << "," << r.cost << "," << r.propellant_used_kg << ","
         << r.propellant_left_kg << "," << r.touchdown_time_s << "," << r.vertical_speed_ms << ","
         << r.horizontal_speed_ms << "," << r.max_violation << "," << r.iterations << ","
         << r.wall_time_s << "\n";
    }
  });
  nlohmann::json summary;
  summary["mass_kg"] = config.vehicle.mass_kg;
  summary["isp_s"] = config.vehicle.isp_s;
  summary["resolution_kg"] = request.resolution_kg;
  summary["minimum_soft_budget_kg"] = minimum_kg ? nlohmann::json(*minimum_kg) : nullptr;
  summary["largest_budget_not_soft_kg"] =
      std::isnan(bracket_low_kg) ? nlohmann::json(nullptr) : nlohmann::json(bracket_low_kg);
  summary["budgets"] = nlohmann::json::array();
  for (const BudgetPoint& p : points) {
    summary["budgets"].push_back({{"budget_kg", p.budget_kg},
                                  {"soft", p.soft},
                                  {"status", ToString(p.result.status)},
                                  {"heat_load", p.result.cost},
                                  {"propellant_used_kg", p.result.propellant_used_kg}});
  }
  WriteJson(out.File("budget_sweep.json"), summary);
  if (request.plot_format != "none") {
    PlotSeries soft{"lands softly (heat-optimal)", {}, {}, false, "linespoints lw 2 pt 7"};
    PlotSeries budget{"budget (the most it may burn)", {}, {}, false, "points pt 6 ps 1.5"};
    PlotSeries hard{
        "does not land softly (infeasible)", {}, {}, false, "points pt 2 ps 2 lc rgb 'red'"};
    double low_heat = std::numeric_limits<double>::infinity(), high_heat = 0.0;
    for (const BudgetPoint& p : points) {
      if (p.soft) {
        low_heat = std::min(low_heat, p.result.cost);
        high_heat = std::max(high_heat, p.result.cost);
      }
    }
    std::vector<const BudgetPoint*> by_use;
    for (const BudgetPoint& p : points) by_use.push_back(&p);
    std::sort(by_use.begin(), by_use.end(), [](const BudgetPoint* a, const BudgetPoint* b) {
      return a->result.propellant_used_kg < b->result.propellant_used_kg;
    });
    for (const BudgetPoint* q : by_use) {
      if (q->soft) {
        soft.x.push_back(q->result.propellant_used_kg);
        soft.y.push_back(q->result.cost);
      }
    }
    for (const BudgetPoint& p : points) {
      if (p.soft) {
        budget.x.push_back(p.budget_kg);
        budget.y.push_back(p.result.cost);
      } else {
        hard.x.push_back(p.budget_kg);
        hard.y.push_back(std::isfinite(low_heat) ? low_heat : 0.0);
      }
    }
    PlotPanel panel;
    panel.title = "Heat load of the optimal landing against the propellant it burns";
    panel.x_label = "propellant (kg)";
    panel.y_label = "heat load, sqrt(kg/m^3) (m/s)^3 s";
    panel.series = {soft, budget};
    if (!hard.x.empty()) panel.series.push_back(hard);
    if (minimum_kg) {
      const double top = std::isfinite(high_heat) ? high_heat : 1.0;
      const double bottom = std::isfinite(low_heat) ? low_heat : 0.0;
      panel.series.push_back(PlotSeries{"smallest soft-landing budget",
                                        {*minimum_kg, *minimum_kg},
                                        {bottom, top},
                                        false,
                                        "lines dt 2 lc rgb 'black'"});
    }
    panel.key = "top right box opaque";
    Figure fig;
    fig.title = "What a soft landing costs (a " +
                std::to_string(static_cast<long>(std::lround(config.vehicle.mass_kg))) +
                " kg vehicle, the budget part of its mass, Isp " +
                std::to_string(static_cast<long>(std::lround(config.vehicle.isp_s))) + " s)";
    fig.panels = {panel};
    WriteFigure(out.File("budget_sweep." + request.plot_format), fig);
  }
  out.Commit();
  std::cout << "budget sweep: " << points.size() << " solves\n";
  for (const BudgetPoint& p : points) {
    std::cout << "  " << std::setw(8) << std::fixed << std::setprecision(1) << p.budget_kg
              << " kg: " << (p.soft ? "soft  " : "NOT soft") << "  heat load " << std::scientific
              << std::setprecision(6) << p.result.cost << std::fixed << std::setprecision(2)
              << "  used " << p.result.propellant_used_kg << " kg  (" << ToString(p.result.status)
              << ")\n";
  }
  std::cout << std::setprecision(1);
  if (minimum_kg) {
    std::cout << "  smallest budget that lands softly: " << *minimum_kg << " kg";
    if (!std::isnan(bracket_low_kg)) std::cout << " (" << bracket_low_kg << " kg does not)";
    std::cout << "\n";
  } else {
    std::cout << "  no budget in the list lands softly\n";
  }
  if (!minimum_kg) {
    std::cerr << "titanrl: failure: no budget of --budget-sweep lands softly (its files are "
                 "written in "
              << request.out_dir << ")\n";
  }
  std::cout << std::defaultfloat << std::setprecision(6) << "  wrote " << request.out_dir
            << "/{budget_sweep.csv,budget_sweep.json"
            << (request.plot_format != "none" ? ",budget_sweep." + request.plot_format : "")
            << "}\n";
  return minimum_kg ? 0 : 1;
}

}  // namespace titanrl
