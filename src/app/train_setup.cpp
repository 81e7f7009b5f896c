#include "app/train_setup.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>

#include "app/solution_file.h"
#include "control/guidance.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/parallel.h"

namespace titanrl {

namespace {

// A solved plan as a demonstration flies it: its schedule, and the flare altitude (when >= 0)
// where the plan ends with an approach to the flare altitude and a flare to the ground.
DemonstrationPlan DemonstrationPlanOf(const std::vector<SolutionSegment>& segments,
                                      double flare_altitude_m) {
  DemonstrationPlan plan;
  plan.schedule = ScheduleOf(segments);
  const std::size_t n = segments.size();
  if (flare_altitude_m >= 0.0 && n >= 2 && segments[n - 1].ends == SegmentEnding::kGround &&
      segments[n - 2].ends == SegmentEnding::kFlareAltitude) {
    plan.flare_altitude_km = flare_altitude_m / kMetersPerKm;
  }
  return plan;
}

// training.demonstration_replanning: `plan` re-solved from the flight's state with `model` (the
// one the demonstration flies in) at the guidance's re-plan points, with its iterations and no
// wall limit; a converged re-plan is flown on, anything else keeps the current plan.
void FlyClosedLoop(const GuidanceOptions& guidance, std::shared_ptr<const FlightModel> model,
                   LandingPlan plan, Demonstration* demo) {
  plan.options.max_iterations = guidance.max_iterations;
  plan.options.max_wall_s = 0.0;
  const bool fit_grid = guidance.fit_grid;
  demo->replanner = [model, plan, fit_grid]() -> DemonstrationReplanner {
    auto current = std::make_shared<LandingPlan>(plan);
    return
        [model, current, fit_grid](double t_s, const State& x,
                                   double propellant_left_kg) -> std::optional<DemonstrationPlan> {
          LandingPlan next;
          try {
            if (!Replan(model, *current, t_s, x, propellant_left_kg, &next, fit_grid) ||
                !next.result.success)
              return {};
          } catch (const std::exception& e) {
            spdlog::debug("demonstration re-plan at t = {:.1f} s failed: {}", t_s, e.what());
            return {};
          }
          *current = std::move(next);
          return DemonstrationPlanOf(current->result.segments, current->result.flare_altitude_m);
        };
  };
  demo->replan_interval_s = guidance.replan_interval_s;
  demo->replan_altitudes_km.clear();
  for (double h_m : guidance.replan_altitudes_m) {
    demo->replan_altitudes_km.push_back(h_m / kMetersPerKm);
  }
}

// `plan` with its touchdown limits tightened by training.demonstration_touchdown_margin_ms.
LandingPlan WithDemonstrationMargin(const TrainingOptions& t, LandingPlan plan) {
  TouchdownLimits& limits = plan.options.touchdown;
  const double margin_ms = t.demonstration_touchdown_margin_ms;
  Require(margin_ms < limits.max_vertical_speed_ms && margin_ms < limits.max_horizontal_speed_ms,
          "training.demonstration_touchdown_margin_ms", margin_ms,
          "must be below the first demonstration's touchdown limits (" +
              Fixed(limits.max_vertical_speed_ms, 3) + " m/s down, " +
              Fixed(limits.max_horizontal_speed_ms, 3) + " m/s along)");
  limits.max_vertical_speed_ms -= margin_ms;
  limits.max_horizontal_speed_ms -= margin_ms;
  return plan;
}

// Whether a demonstration solve is flown: a success, or with
// training.demonstration_keep_feasible a flyable point within the constraint tolerance.
bool Usable(const TrainingOptions& t, const OptimalControlResult& r,
            const OptimalControlOptions& solved_options) {
  if (r.segments.empty()) return false;
  return r.success || (t.demonstration_keep_feasible &&
                       Adopts(ReplanAdoption::kFeasible, r, solved_options.constraint_tolerance));
}

// training.expert_label_flights: what remains of `reference` solved from a label flight's state
// with the case's model, to the limits the margin tightened, with expert_label_max_iterations
// and the guidance's grid fitting, and no wall limit (so that runs repeat); a usable solve
// (Usable) is the plan the label flies.
ExpertPlanner ExpertPlannerOf(const Config& config, LandingPlan reference) {
  reference.options.max_iterations = static_cast<int>(config.training.expert_label_max_iterations);
  reference.options.max_wall_s = 0.0;
  const bool fit_grid = config.guidance.fit_grid;
  const TrainingOptions t = config.training;
  return [reference, fit_grid, t](const std::shared_ptr<const FlightModel>& model, double t_s,
                                  const State& x,
                                  double propellant_left_kg) -> std::optional<DemonstrationPlan> {
    LandingPlan next;
    try {
      if (!Replan(model, reference, t_s, x, propellant_left_kg, &next, fit_grid)) return {};
    } catch (const std::exception& e) {
      spdlog::debug("expert label solve at t = {:.1f} s failed: {}", t_s, e.what());
      return {};
    }
    spdlog::debug("expert label solve at t = {:.1f} s: {} after {} iterations", t_s,
                  ToString(next.result.status), next.result.iterations);
    if (!Usable(t, next.result, next.options)) return {};
    return DemonstrationPlanOf(next.result.segments, next.result.flare_altitude_m);
  };
}

// The first demonstration's plan re-solved (nominal model, from the plan itself) to the limits
// that WithDemonstrationMargin tightened, so that it lands inside them as the cases do; the
// solved plan becomes `reference` (what the cases and re-plans start from) and `demo`'s plan.
// A solve that does not succeed keeps the plan as it is (logged). `solved` records the solve.
void ResolveInsideMargin(const TrainingOptions& t, const std::shared_ptr<const FlightModel>& model,
                         double initial_altitude_km, const FlightCase& nominal,
                         LandingPlan* reference, Demonstration* demo,
                         DemonstrationLibrary* solved) {
  const auto start = std::chrono::steady_clock::now();
  OptimalControlOptions solved_options;
  const OptimalControlResult r =
      SolveCaseOptimum(model, *reference, DispersedStart(*model, initial_altitude_km, 1.0),
                       static_cast<int>(t.demonstration_max_iterations), 0.0,
                       CaseSolves::kFittedFirst, &solved_options);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!Usable(t, r, solved_options)) {
    spdlog::warn(
        "first demonstration: not re-solved inside the margin ({} after {} iterations, {:.1f} "
        "s); its plan flies as it is",
        ToString(r.status), r.iterations, wall_s);
    return;
  }
  spdlog::info(
      "first demonstration: re-solved inside the margin ({} after {} iterations), heat load "
      "{:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along ({:.1f} s)",
      ToString(r.status), r.iterations, r.cost, r.touchdown_time_s, r.vertical_speed_ms,
      r.horizontal_speed_ms, wall_s);
  demo->plan = DemonstrationPlanOf(r.segments, r.flare_altitude_m);
  *reference = LandingPlan{solved_options, reference->integrator, r};
  solved->first = SolvedDemonstrationOf(nominal, r);
}

// training.demonstration_cases: cases of the demonstration stream, each one's optimum solved
// from `reference` (to its touchdown limits, which WithDemonstrationMargin tightened) with the
// case's model on both cores; a case whose solve does not succeed is left out (logged).
// `library` records the solves kept.
void AddDemonstrationCases(const Config& config, const LandingPlan& reference, TrainerSetup* setup,
                           DemonstrationLibrary* library) {
  const TrainingOptions& t = config.training;
  Validate(setup->dispersions, "evaluation");
  std::mt19937_64 rng = CaseRng(t.seed, CaseStream::kDemonstration);
  CaseModels models(setup->model->planet(), setup->density_interpolation, setup->model->vehicle());
  std::vector<FlightCase> cases;
  std::vector<std::shared_ptr<const FlightModel>> case_models;
  for (long k = 0; k < t.demonstration_cases; ++k) {
    cases.push_back(DrawCase(setup->dispersions, setup->nominal_case, rng));
    case_models.push_back(models.For(cases.back()));
  }
  std::vector<OptimalControlResult> solved(cases.size());
  std::vector<OptimalControlOptions> solved_options(cases.size());
  std::vector<double> wall_s(cases.size(), 0.0);
  const long threads = std::max(1u, std::thread::hardware_concurrency());
  ParallelFor(t.demonstration_cases, threads, [&](long k) {
    const State x0 =
        DispersedStart(*case_models[k], cases[k].initial_altitude_km, cases[k].along_track_scale);
    const auto start = std::chrono::steady_clock::now();
    solved[k] = SolveCaseOptimum(case_models[k], reference, x0,
                                 static_cast<int>(t.demonstration_max_iterations), 0.0,
                                 CaseSolves::kFittedFirst, &solved_options[k]);
    wall_s[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  });
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const OptimalControlResult& r = solved[k];
    spdlog::info(
        "demonstration case {}: {} x{:.3f}, start {:.2f} km: {} after {} iterations, heat load "
        "{:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along ({:.1f} s)",
        k + 1, cases[k].atmosphere_table, cases[k].density_scale, cases[k].initial_altitude_km,
        ToString(r.status), r.iterations, r.cost, r.touchdown_time_s, r.vertical_speed_ms,
        r.horizontal_speed_ms, wall_s[k]);
    if (!Usable(t, r, solved_options[k])) {
      spdlog::warn("demonstration case {}: not solved ({}), left out", k + 1, ToString(r.status));
      ++library->left_out;
      continue;
    }
    if (!r.success) {
      spdlog::info("demonstration case {}: kept, feasible at the iteration cap", k + 1);
    }
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(r.segments, r.flare_altitude_m);
    demo.flight_case = cases[k];
    if (t.demonstration_replanning) {
      FlyClosedLoop(config.guidance, case_models[k], {solved_options[k], reference.integrator, r},
                    &demo);
    }
    setup->demonstrations.push_back(demo);
    library->cases.push_back(SolvedDemonstrationOf(cases[k], r));
  }
}

// The demonstration cases of a library (training.demonstration_library), flown as the solves
// that wrote it would be.
void AddLibraryCases(const DemonstrationLibrary& library, TrainerSetup* setup) {
  for (std::size_t k = 0; k < library.cases.size(); ++k) {
    const SolvedDemonstration& d = library.cases[k];
    spdlog::info(
        "demonstration case {} (library, seed {}): {} x{:.3f}, start {:.2f} km: {} after {} "
        "iterations, heat load {:.4g}, touchdown at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s "
        "along",
        k + 1, library.seed, d.flight_case.atmosphere_table, d.flight_case.density_scale,
        d.flight_case.initial_altitude_km, d.status, d.iterations, d.cost, d.touchdown_time_s,
        d.vertical_speed_ms, d.horizontal_speed_ms);
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(d.segments, d.flare_altitude_m);
    demo.flight_case = d.flight_case;
    setup->demonstrations.push_back(demo);
  }
}

}  // namespace

TrainerSetup TrainerSetupOf(const Config& config, const std::string& run_dir, bool plots,
                            DemonstrationLibrary* written) {
  TrainerSetup setup;
  setup.model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  setup.integrator = config.integrator;
  setup.environment = config.environment;
  setup.ddpg = config.ddpg;
  setup.noise = config.noise;
  setup.training = config.training;
  setup.dispersions = config.evaluation.dispersions;
  setup.nominal_case =
      NominalCase(config.atmosphere, config.vehicle, config.environment.initial_altitude_km);
  setup.density_interpolation = config.atmosphere.density_interpolation;
  // the first demonstration's plan, for the demonstration cases and closed-loop re-plans
  std::optional<LandingPlan> reference;
  const auto start = std::chrono::steady_clock::now();
  std::optional<DemonstrationLibrary> library;
  if (!config.training.demonstration_library.empty() && written == nullptr) {
    library = ReadDemonstrationLibrary(config.training.demonstration_library, config);
  }
  DemonstrationLibrary solved;
  for (const std::string& path : config.training.demonstrations) {
    const nlohmann::json solution = ReadSolutionJson(path, "training.demonstrations");
    const double h0 = solution["initial_altitude_km"].get<double>();
    Require(std::fabs(h0 - config.environment.initial_altitude_km) <= 1e-9,
            "training.demonstrations " + path + " initial_altitude_km", h0,
            "must equal environment.initial_altitude_km (" +
                Fixed(config.environment.initial_altitude_km, 3) +
                "): a demonstration is flown from the environment's start");
    const bool has_flare =
        solution.contains("flare_altitude_m") && solution["flare_altitude_m"].is_number();
    Demonstration demo;
    demo.plan = DemonstrationPlanOf(SolutionSegments(solution, "training.demonstrations"),
                                    has_flare ? solution["flare_altitude_m"].get<double>() : -1.0);
    demo.plan.schedule.Validate("training.demonstrations " + path);
    const bool first = setup.demonstrations.empty();
    if (first &&
        (config.training.demonstration_cases > 0 || config.training.demonstration_replanning ||
         config.training.expert_label_flights > 0)) {
      reference = WithDemonstrationMargin(
          config.training, LandingPlanFromSolution(solution, path, "training.demonstrations"));
      if (library) {
        if (library->first) {
          demo.plan =
              DemonstrationPlanOf(library->first->segments, library->first->flare_altitude_m);
        }
      } else if (config.training.demonstration_touchdown_margin_ms > 0.0) {
        ResolveInsideMargin(config.training, setup.model, h0, setup.nominal_case, &*reference,
                            &demo, &solved);
      }
      if (config.training.demonstration_replanning) {
        FlyClosedLoop(config.guidance, setup.model, *reference, &demo);
      }
    }
    setup.demonstrations.push_back(demo);
  }
  if (library) {
    AddLibraryCases(*library, &setup);
  } else if (reference && config.training.demonstration_cases > 0) {
    AddDemonstrationCases(config, *reference, &setup, &solved);
  }
  if (reference && config.training.expert_label_flights > 0) {
    setup.expert_planner = ExpertPlannerOf(config, *reference);
  }
  if (written != nullptr) {
    solved.key = DemonstrationKey(config);
    solved.seed = config.training.seed;
    *written = std::move(solved);
  }
  if (reference) {  // the solves count as training time
    setup.preparation_wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  setup.config_toml = ToToml(config);
  setup.config_source = config.source;
  setup.run_dir = run_dir;
  setup.plots = plots;
  return setup;
}

}  // namespace titanrl
