#include "app/optimize_command.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <utility>

#include "app/budget_sweep.h"
#include "app/cli_options.h"
#include "app/config.h"
#include "app/footprint.h"
#include "app/solution_file.h"
#include "control/footprint.h"
#include "control/guidance.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

namespace {

// replays segments with the ordinary simulator, sampled every interval_s
RunResult Replay(const std::shared_ptr<const FlightModel>& model,
                 const IntegratorOptions& integrator, double t0_s, const State& x0,
                 const std::vector<SolutionSegment>& segments, TrajectoryRecorder* recorder) {
  Simulator sim(model, integrator);
  double t_end = t0_s;
  for (const auto& s : segments) t_end = std::max(t_end, s.start_s + s.duration_s);
  const double length_s = t_end - t0_s;
  return Fly(sim, t0_s, x0, MakeScheduleLaw(ScheduleOf(segments)),
             t0_s + std::max(2.0 * length_s, length_s + 3600.0), recorder);
}

// --replan-from: what remains of an earlier plan from --start-time, from --initial-state or
// else the plan's own state then (its replay); sets config.optimal_control to that problem
// (this command's solver settings) and returns the plan and how many gridded segments passed.
std::pair<LandingPlan, int> RemainingOfPlan(const OptimizeFlags& f,
                                            const std::shared_ptr<const FlightModel>& model,
                                            Config& config) {
  OptimalControlOptions& o = config.optimal_control;
  int dropped = 0;
  std::optional<LandingPlan> previous;
  Require(o.warm_start.empty(), "--warm-start", o.warm_start,
          "can not be given with --replan-from");
  Require(f.start_time_s.has_value(), "--start-time", "(missing)", "is needed with --replan-from");
  const nlohmann::json j = ReadSolutionJson(*f.replan_from, "--replan-from");
  previous = LandingPlanFromSolution(j, *f.replan_from, "--replan-from");
  State x{};
  if (!o.initial_state.empty()) {
    x = {o.initial_state[0] - model->planet().radius_km, o.initial_state[1], o.initial_state[2]};
  } else {
    Simulator sim(model, config.integrator);
    sim.Reset(previous->options.start_time_s,
              previous->options.initial_state.empty()
                  ? CircularOrbit(*model, previous->options.initial_altitude_km)
                  : State{previous->options.initial_state[0] - model->planet().radius_km,
                          previous->options.initial_state[1], previous->options.initial_state[2]});
    const ControlSchedule schedule = ScheduleOf(previous->result.segments);
    for (std::size_t k = 0; k < schedule.start_s.size() && sim.time_s() < o.start_time_s; ++k) {
      const double end = k + 1 < schedule.start_s.size()
                             ? std::min(schedule.start_s[k + 1], o.start_time_s)
                             : o.start_time_s;
      if (end > sim.time_s() && sim.Advance(schedule.controls[k], end) != SimStatus::kRunning)
        break;
    }
    Require(std::fabs(sim.time_s() - o.start_time_s) < 1e-9, "--start-time", o.start_time_s,
            "must lie before the plan's touchdown (its replay ended at " +
                std::to_string(sim.time_s()) + " s)");
    x = sim.state();
  }
  OptimalControlOptions remaining;
  Require(RemainingProblem(*previous, o.start_time_s, x, model->planet().radius_km, &remaining,
                           &dropped),
          "--start-time", o.start_time_s,
          "must lie before the plan's flare (nothing of it remains to re-plan)");
  // the plan's problem from the new start; this command's solver settings
  remaining.max_iterations = o.max_iterations;
  remaining.threads = o.threads;
  remaining.max_wall_s = o.max_wall_s;
  o = remaining;
  spdlog::info("re-plan of {} from {} s: {} segments remain ({} gridded segments passed)",
               *f.replan_from, o.start_time_s, o.segments, dropped);
  return {*previous, dropped};
}

// optimal_control.warm_start: the controls of an earlier solution and, when it has one and
// the problems match, its solver point.
void WarmStartFromFile(const OptimalControlOptions& o, OptimalLandingProblem& problem) {
  const nlohmann::json j = ReadSolutionJson(o.warm_start, "optimal_control.warm_start");
  std::vector<Controls> controls;
  for (const auto& s : SolutionSegments(j, "optimal_control.warm_start"))
    controls.push_back(s.controls);
  const std::string where = "optimal_control.warm_start " + o.warm_start;
  const double horizon_scale = SolutionNumber(j, "horizon_scale", 1.0, where);
  Require(horizon_scale > 0.0, where + " horizon_scale", horizon_scale, "must be > 0");
  problem.SetWarmStart(controls, horizon_scale, SolutionNumber(j, "flare_altitude_m", 0.0, where));
  if (j.contains("solver_point")) {
    const SolverPoint point =
        SolverPointFromJson(j["solver_point"], "optimal_control.warm_start " + o.warm_start);
    if (problem.SetWarmStartPoint(point)) {
      spdlog::info("warm start: the earlier run's point{}",
                   point.has_multipliers() ? " and IPOPT multipliers" : "");
    } else {
      spdlog::info(
          "warm start: the earlier run's point has {} variables, this problem {}: its controls "
          "only",
          point.x.size(), problem.num_variables());
    }
  }
}

// The result in a few lines: status, cost, touchdown (or the horizon's end), the work done.
void PrintOptimizeResult(const OptimizeFlags& f, const OptimalControlOptions& o,
                         const OptimalControlResult& r) {
  std::cout << BriefReport(r, o) << "  wrote " << f.out_dir
            << "/{solution.json,solver.log,trajectory.csv"
            << (f.plot_format != "none" ? ",optimum." + f.plot_format : "") << "}\n";
}

}  // namespace

CLI::App* AddOptimizeCommand(CLI::App& app, OptimizeFlags& flags) {
  CLI::App* cmd = app.add_subcommand(
      "optimize", "Optimal landing trajectory (chapter 15.6): direct shooting with IPOPT");
  cmd->add_option("--config", flags.config_path, "problem config ([optimal_control] section)")
      ->capture_default_str();
  AddSetOption(cmd, &flags.overrides);
  cmd->add_option("--out", flags.out_dir, "output directory")->capture_default_str();
  cmd->add_option("--solver", flags.solver, "ipopt or slsqp (NLopt cross-check)");
  cmd->add_option("--gradients", flags.gradients,
                  "exact (CVODES sensitivities) or finite-difference (forward differences)");
  cmd->add_option("--transcription", flags.transcription, "single_shooting or multiple_shooting");
  cmd->add_option("--segments", flags.segments, "override optimal_control.segments");
  cmd->add_option("--max-iterations", flags.max_iterations,
                  "override optimal_control.max_iterations");
  cmd->add_option("--threads", flags.threads,
                  "threads for a gradient's segment sensitivity runs (override "
                  "optimal_control.threads, default 2; results do not depend on it)");
  cmd->add_option("--method", flags.method,
                  "integrator of the segments and their sensitivities: adams, bdf or erk "
                  "(override integrator.method)");
  cmd->add_option("--warm-start", flags.warm_start, "start from this solution.json");
  cmd->add_option("--initial-state", flags.initial_state,
                  "start from this state instead of the circular orbit: r km, ur km/s, ut km/s "
                  "(optimal_control.initial_state)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--start-time", flags.start_time_s,
                  "time of the start, s (optimal_control.start_time_s)");
  cmd->add_option("--target-km", flags.target_km,
                  "land at this site, km along the ground track from the start ([target] "
                  "enabled, target.downrange_km): the touchdown within target.plan_tolerance_m "
                  "of it, and what the site costs in heat against the free landing");
  cmd->add_option("--replan-from", flags.replan_from,
                  "solve what remains of this solution.json from --start-time (its remaining grid, "
                  "the approach "
                  "and the flare), from --initial-state or else the plan's own state then, "
                  "warm-started from it");
  cmd->add_option(
         "--budget-sweep", flags.budget_sweep_kg,
         "solve for each of these propellant budgets (kg, ascending; part of vehicle.mass_kg) "
         "and bracket the smallest that lands softly: budget_sweep.{csv,json} and a "
         "figure in --out")
      ->delimiter(',');
  cmd->add_option("--budget-resolution", flags.budget_resolution_kg,
                  "how finely --budget-sweep brackets the smallest soft-landing budget (kg, "
                  "0.01-1e4, default 5)");
  cmd->add_option("--footprint", flags.footprint_sites,
                  "the landing footprint instead of one solve: the nearest and farthest soft "
                  "touchdown within the propellant budget and the heat-optimal landing to this "
                  "many sites between them (2-200): footprint.{json,csv} and a figure in --out");
  cmd->add_option("--footprint-cases", flags.footprint_cases,
                  "with --footprint: also the reachable interval of this many dispersed cases "
                  "(evaluation dispersions and seed; a free solve and two to four downrange solves "
                  "each)");
  AddPlotFormatOption(cmd, &flags.plot_format, "the optimum figure");
  return cmd;
}

int RunOptimize(const OptimizeFlags& f) {
  Config config = LoadConfig(f.config_path, f.overrides);
  OptimalControlOptions& o = config.optimal_control;
  if (f.solver) o.solver = ParseNlpSolver(*f.solver, "--solver");
  if (f.gradients) o.gradients = ParseGradientMethod(*f.gradients, "--gradients");
  if (f.transcription) o.transcription = ParseTranscription(*f.transcription, "--transcription");
  FlagFields flags;
  flags.Apply(f.segments, o.segments, "optimal_control.segments", "--segments");
  flags.Apply(f.max_iterations, o.max_iterations, "optimal_control.max_iterations",
              "--max-iterations");
  flags.Apply(f.threads, o.threads, "optimal_control.threads", "--threads");
  flags.Apply(f.start_time_s, o.start_time_s, "optimal_control.start_time_s", "--start-time");
  if (f.warm_start) o.warm_start = *f.warm_start;
  if (f.method) config.integrator.method = ParseIntegratorMethod(*f.method, "--method");
  if (!f.initial_state.empty()) {
    Require(f.initial_state.size() == 3, "--initial-state", f.initial_state.size(),
            "must give 3 numbers: r km, ur km/s, ut km/s");
    o.initial_state = f.initial_state;
  }
  if (!f.initial_state.empty()) flags.Set("optimal_control.initial_state", "--initial-state");
  if (f.target_km) {
    config.target.enabled = true;
    config.target.downrange_km = *f.target_km;
    flags.Set("target.downrange_km", "--target-km");
  }
  o.target = config.target;
  flags.Validate(config);
  if (f.plot_format != "none") ValidatePlotPath("x." + f.plot_format, "--plot-format");
  if (f.budget_resolution_kg) {
    Require(!f.budget_sweep_kg.empty(), "--budget-resolution", *f.budget_resolution_kg,
            "needs --budget-sweep");
    Require(std::isfinite(*f.budget_resolution_kg) && *f.budget_resolution_kg >= 0.01 &&
                *f.budget_resolution_kg <= 1e4,
            "--budget-resolution", *f.budget_resolution_kg, "must be in [0.01, 1e4] kg");
  }
  Require(!f.footprint_cases || f.footprint_sites, "--footprint-cases", *f.footprint_cases,
          "needs --footprint");
  if (f.footprint_sites) {
    Require(!f.replan_from, "--footprint", "with --replan-from", "solves from the start only");
    Require(f.budget_sweep_kg.empty(), "--footprint", "with --budget-sweep",
            "is a mode of its own");
    return RunFootprint(
        config, {*f.footprint_sites, f.footprint_cases.value_or(0), f.out_dir, f.plot_format});
  }
  if (!f.budget_sweep_kg.empty()) {
    Require(!f.replan_from, "--budget-sweep", "with --replan-from", "solves from the start only");
    return RunBudgetSweep(config, {f.budget_sweep_kg, f.budget_resolution_kg.value_or(5.0),
                                   f.out_dir, f.plot_format});
  }
  const auto model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  std::optional<LandingPlan> previous;
  int dropped = 0;
  if (f.replan_from) {
    auto [plan, passed] = RemainingOfPlan(f, model, config);
    previous = std::move(plan);
    dropped = passed;
  }
  // the warm starts of the command line: the plan re-solved, or a solution file
  const auto warm_start = [&](OptimalLandingProblem& p) {
    if (previous && WarmStartFromPlan(p, previous->result, dropped)) {
      spdlog::info(
          "warm start: the plan's point shifted to the new start{}",
          previous->result.final_point.has_multipliers() ? ", with its IPOPT multipliers" : "");
    }
    if (!o.warm_start.empty()) WarmStartFromFile(o, p);
  };
  const bool user_warm_start = previous.has_value() || !o.warm_start.empty();
  // with a site, the free landing first: what the site costs against it, and the site's solve
  // starts from its controls (unless the command line gives a warm start)
  OptimalControlResult free_result;
  if (o.target.enabled) {
    OptimalControlOptions free = o;
    free.target.enabled = false;
    OptimalLandingProblem free_problem(model, config.integrator, free);
    warm_start(free_problem);
    free_result = SolveOptimalLanding(free_problem, {});
    spdlog::info("free landing: {} at {:.3f} km, {} {:.6e}", ToString(free_result.status),
                 free_result.downrange_km, ToString(o.cost), free_result.cost);
  }
  OptimalLandingProblem problem(model, config.integrator, o);
  if (user_warm_start) warm_start(problem);
  StagedDirectory out(f.out_dir, "optimize", "--out");
  const std::string headline =
      fmt::format("optimize: {} variables, {} constraints, {} / {} / {} gradients, cost {}",
                  problem.num_variables(), problem.num_constraints(), ToString(o.transcription),
                  ToString(o.solver), ToString(o.gradients), ToString(o.cost));
  spdlog::info("{}", headline);
  // the iteration log: in solver.log and solution.json, on the console with --log-level debug
  std::string solver_log = headline + "\n";
  auto log_line = [&](const std::string& line) {
    spdlog::debug("{}", line);
    solver_log += line + "\n";
  };
  log_line(fmt::format("{:>5} {:>16} {:>12} {:>12}", "iter", "objective", "violation", "step"));
  const auto log_iteration = [&](const IterationRecord& it) {
    log_line(fmt::format("{:>5} {:>16.9f} {:>12.3e} {:>12.3e}", it.iteration, it.objective,
                         it.violation, it.step));
  };
  OptimalControlResult r;
  ReachableEnd end;  // with a site the free landing's solves do not reach: that side's end
  bool end_solved = false;
  if (o.target.enabled && !user_warm_start && free_result.success) {
    // from the free landing, by continuation from it, from the constant guess; where none
    // lands at the site, from the soft landing nearest to or farthest from the start
    log_line("from the free landing:");
    r = SolveSite(model, config.integrator, o, {&free_result}, 4, log_iteration).result;
    if (!r.success && !IsFeasibleLanding(r, o)) {
      const double direction = o.target.downrange_km < free_result.downrange_km ? -1.0 : 1.0;
      end = SolveReachableEnd(model, config.integrator, o, free_result, direction);
      end_solved = true;
      spdlog::info("the {} soft landing: {:.3f} km ({})", direction < 0.0 ? "nearest" : "farthest",
                   end.reached_km, ToString(end.at_end.status));
      if (direction * (o.target.downrange_km - end.reached_km) <= 0.0) {
        log_line(fmt::format("from the {} soft landing at {:.3f} km:",
                             direction < 0.0 ? "nearest" : "farthest", end.reached_km));
        OptimalControlResult second =
            SolveSite(model, config.integrator, o, {&end.at_end}, 4, log_iteration).result;
        if (second.success || IsFeasibleLanding(second, o)) r = std::move(second);
      }
    }
  } else {
    r = SolveOptimalLanding(problem, log_iteration);
  }
  solver_log += BriefReport(r, o);
  // with a site: what it costs against the free landing, or why there is no landing there
  nlohmann::json site_json;
  if (o.target.enabled) {
    if (!r.success && end_solved && end.optimal &&
        (o.target.downrange_km - end.reached_km) * (end.reached_km - free_result.downrange_km) >
            0.0) {
      const bool near = end.reached_km < free_result.downrange_km;
      std::cerr << "titanrl: unreachable: target.downrange_km = " << o.target.downrange_km
                << ": from this start the " << (near ? "nearest" : "farthest")
                << " soft touchdown within the propellant budget that the solver finds lands at "
                << Fixed(end.reached_km, 1)
                << " km (a converged optimum of the downrange, a local one: no proof that no "
                   "landing exists beyond it; nothing written)\n";
      return 1;
    }
    site_json = {{"downrange_km", o.target.downrange_km},
                 {"tolerance_m", o.target.tolerance_m},
                 {"plan_tolerance_m", o.target.plan_tolerance_m},
                 {"touchdown_downrange_km", r.downrange_km},
                 {"miss_m", o.target.MissM(r.downrange_km)},
                 {"free_status", ToString(free_result.status)},
                 {"free_cost", free_result.cost},
                 {"free_touchdown_downrange_km", free_result.downrange_km},
                 {"cost_ratio_to_free", free_result.success && free_result.cost != 0.0
                                            ? nlohmann::json(r.cost / free_result.cost)
                                            : nlohmann::json(nullptr)}};
    solver_log += fmt::format(
        "  site {:.3f} km: touchdown at {:.3f} km (miss {:.1f} m); {} {:.6g} against {:.6g} for "
        "the free landing at {:.3f} km ({}): x{:.4f}\n",
        o.target.downrange_km, r.downrange_km, o.target.MissM(r.downrange_km), ToString(o.cost),
        r.cost, free_result.cost, free_result.downrange_km, ToString(free_result.status),
        free_result.cost != 0.0 ? r.cost / free_result.cost : NAN);
  }
  // replay the optimum and the guess with the ordinary simulator (what evaluate will do)
  TrajectoryRecorder best(10.0), guess(10.0);
  const State x0 = problem.initial_state();
  const RunResult replay = Replay(model, config.integrator, o.start_time_s, x0, r.segments, &best);
  Replay(model, config.integrator, o.start_time_s, x0, r.initial_segments, &guess);

  nlohmann::json j = SolutionJson(problem, r, config, replay);
  if (!site_json.is_null()) j["target"] = site_json;
  WriteTrajectoryCsv(out.File("trajectory.csv"), best.samples());
  if (f.plot_format != "none") {
    TrajectoryRecorder best_dense(0.1), guess_dense(0.1);
    Replay(model, config.integrator, o.start_time_s, x0, r.segments, &best_dense);
    Replay(model, config.integrator, o.start_time_s, x0, r.initial_segments, &guess_dense);
    WriteOptimumPlot(out.File("optimum." + f.plot_format), best.samples(), guess.samples(),
                     best_dense.samples(), guess_dense.samples(),
                     "Optimal landing (" + ToString(o.cost) + ", " + ToString(r.status) + ")");
  }
  WriteJson(out.File("solution.json"), j);
  WriteFileAtomic(out.File("solver.log"), [&](std::ostream& os) { os << solver_log; });
  out.Commit();
  PrintOptimizeResult(f, o, r);
  if (!site_json.is_null()) {
    std::cout << fmt::format(
        "  site {:.3f} km: touchdown {:.1f} m from it; {} x{:.4f} of the free landing's (at "
        "{:.3f} km)\n",
        o.target.downrange_km, site_json["miss_m"].get<double>(), ToString(o.cost),
        site_json["cost_ratio_to_free"].is_null() ? NAN
                                                  : site_json["cost_ratio_to_free"].get<double>(),
        site_json["free_touchdown_downrange_km"].get<double>());
  }
  if (!r.success && o.target.enabled && IsFeasibleLanding(r, o)) {
    std::cerr << "titanrl: not converged: the solve ended in " << ToString(r.status)
              << " at a landing that meets every constraint, the site's included (its heat "
                 "load bounds the site's optimum from above; its files are written in "
              << f.out_dir << ")\n";
  } else if (!r.success) {  // the solution files are written either way
    std::cerr << "titanrl: failure: the solve ended in " << ToString(r.status)
              << ", not a solution (its files are written in " << f.out_dir << ")\n";
  }
  return r.success ? 0 : 1;
}

}  // namespace titanrl
