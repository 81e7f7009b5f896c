#include "control/guidance.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {

int GriddedCount(const OptimalControlOptions& o) {
  return o.terminal == TerminalCondition::kBook ? o.segments
                                                : (o.flare ? o.segments - 2 : o.segments - 1);
}

// The time a plan flies after its grid: its approach and flare (s).
double AfterGridS(const LandingPlan& plan) {
  const std::vector<SolutionSegment>& segments = plan.result.segments;
  double after_s = 0.0;
  for (int k = GriddedCount(plan.options); k < static_cast<int>(segments.size()); ++k)
    after_s += segments[k].duration_s;
  return after_s;
}

// Where an evaluation of a problem with `gridded` gridded segments leaves its grid (m); NaN
// where its flight did not get there.
double GridEndAltitudeM(const OptimalLandingProblem::Evaluation& e, int gridded) {
  return e.ok && static_cast<int>(e.segment_starts.size()) > gridded
             ? kMetersPerKm * e.segment_starts[gridded][0]
             : std::numeric_limits<double>::quiet_NaN();
}

const std::vector<std::pair<const char*, ReplanAdoption>> kAdoptions = {
    {"converged", ReplanAdoption::kConverged},
    {"feasible", ReplanAdoption::kFeasible},
    {"improved", ReplanAdoption::kImproved}};

}  // namespace

ReplanAdoption ParseReplanAdoption(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kAdoptions);
}
std::string ToString(ReplanAdoption v) { return EnumName(v, kAdoptions); }

bool RemainingProblem(const LandingPlan& plan, double t_s, const State& x, double planet_radius_km,
                      OptimalControlOptions* options, int* dropped, double min_remaining_s) {
  const OptimalControlOptions& o = plan.options;
  const std::vector<SolutionSegment>& segments = plan.result.segments;
  if (o.terminal != TerminalCondition::kTouchdown) return false;
  if (static_cast<int>(segments.size()) != o.segments) return false;
  const int gridded = GriddedCount(o);
  int passed = 0;
  while (passed < gridded &&
         segments[passed].start_s + segments[passed].duration_s - t_s < min_remaining_s) {
    ++passed;
  }
  // in the flare (below its altitude once the grid has passed) the plan is held to the ground
  if (passed == gridded && o.flare && kMetersPerKm * x[0] <= plan.result.flare_altitude_m)
    return false;
  if (passed == gridded && !o.flare) return false;
  OptimalControlOptions next = o;
  next.segments = o.segments - passed;
  next.initial_state = {x[0] + planet_radius_km, x[1], x[2]};
  next.start_time_s = t_s;
  next.warm_start.clear();
  next.grid_durations_s.clear();
  const double scale = plan.result.horizon_scale > 0.0 ? plan.result.horizon_scale : 1.0;
  for (int k = passed; k < gridded; ++k) {
    const SolutionSegment& s = segments[k];
    const double remaining_s = k == passed ? s.start_s + s.duration_s - t_s : s.duration_s;
    next.grid_durations_s.push_back(remaining_s / scale);
  }
  *options = next;
  *dropped = passed;
  return true;
}

bool WarmStartFromPlan(OptimalLandingProblem& problem, const OptimalControlResult& plan,
                       int dropped) {
  if (problem.SetShiftedWarmStartPoint(plan.final_point, dropped)) return true;
  std::vector<Controls> controls;
  for (std::size_t k = static_cast<std::size_t>(dropped); k < plan.segments.size(); ++k) {
    controls.push_back(plan.segments[k].controls);
  }
  problem.SetWarmStart(controls, plan.horizon_scale, plan.flare_altitude_m);
  return false;
}

double FittedGridFactor(const std::shared_ptr<const FlightModel>& model, const LandingPlan& plan,
                        int dropped, double t_s, const State& x,
                        const OptimalControlOptions& options, double min_factor) {
  const std::vector<SolutionSegment>& segments = plan.result.segments;
  const int gridded = GriddedCount(plan.options);
  const double scale = plan.result.horizon_scale > 0.0 ? plan.result.horizon_scale : 1.0;
  double grid_s = 0.0;
  for (double d : options.grid_durations_s) grid_s += d * scale;
  const double after_grid_s = AfterGridS(plan);
  const double target_km = plan.grid_end_altitude_m / kMetersPerKm;  // NaN: not known
  Simulator sim(model, plan.integrator);
  sim.Reset(t_s, x, StartMassKg(*model, options));
  double end_s = t_s;
  for (int k = dropped; k < gridded; ++k) {
    const double start_s = sim.time_s();
    const State start = sim.state();
    const double start_mass_kg = sim.mass_kg();
    end_s += options.grid_durations_s[k - dropped] * scale;
    const SimStatus status = sim.Advance(segments[k].controls, end_s);
    if (target_km >= 0.0 && start[0] > target_km && sim.state()[0] <= target_km) {
      // the first fall through the target in this segment, stepped and interpolated
      sim.Reset(start_s, start, start_mass_kg);
      double t = start_s, h_km = start[0];
      while (sim.time_s() < end_s && sim.state()[0] > target_km) {
        t = sim.time_s();
        h_km = sim.state()[0];
        if (sim.Advance(segments[k].controls, std::min(end_s, t + 0.5)) != SimStatus::kRunning)
          break;
      }
      const double w = (h_km - target_km) / std::max(h_km - sim.state()[0], 1e-12);
      const double crossed_s = t + std::clamp(w, 0.0, 1.0) * (sim.time_s() - t);
      return std::clamp((crossed_s - t_s) / grid_s, min_factor, 1.0);
    }
    if (status == SimStatus::kTouchdown) {
      const double flown_s = sim.time_s() - t_s;
      return std::clamp(flown_s / (grid_s + after_grid_s), min_factor, 1.0);
    }
  }
  return 1.0;
}

namespace {

// A re-plan at debug level: its grid, where its starting point and its result leave the grid
// (the approach's start) and how they touch down.
void LogReplan(OptimalLandingProblem& problem, const OptimalControlOptions& o, double radius_km,
               double factor, const LandingPlan& replanned) {
  double grid_s = 0.0;
  for (double d : o.grid_durations_s) grid_s += d;
  const auto& start = problem.Evaluate(problem.InitialPoint(), false);
  const OptimalControlResult& r = replanned.result;
  const int gridded = GriddedCount(o);
  std::string worst = "none";  // the result's most violated constraint
  double worst_by = 0.0;
  for (std::size_t i = 0; i < r.constraint_values.size() && i < r.constraint_names.size(); ++i) {
    const double v = r.constraint_values[i];
    const double by =
        std::max(problem.constraint_lower()[i] - v, v - problem.constraint_upper()[i]);
    if (by > worst_by) {
      worst_by = by;
      worst = r.constraint_names[i];
    }
  }
  std::string tail;
  for (int k = std::max(0, gridded - 2); k < static_cast<int>(r.segments.size()); ++k) {
    const SolutionSegment& s = r.segments[k];
    tail += fmt::format(" [{:.1f} s {:.1f} deg {:.0f} N]", s.duration_s,
                        s.controls.alpha_rad / kDegToRad, s.controls.thrust_n);
  }
  spdlog::debug(
      "re-plan from {:.1f} s, {:.1f} m: grid {:.1f} s (fit x{:.3f}); start point: grid ends at "
      "{:.1f} m, touchdown {} at {:.3f} / {:.3f} m/s; result {}: touchdown {} at {:.3f} / {:.3f} "
      "m/s, most violated {} by {:.3g}, flare at {:.2f} m, last segments{}",
      o.start_time_s, kMetersPerKm * (o.initial_state[0] - radius_km), grid_s, factor,
      GridEndAltitudeM(start, gridded), start.touchdown, start.vertical_speed_ms,
      start.horizontal_speed_ms, ToString(r.status), r.touchdown, r.vertical_speed_ms,
      r.horizontal_speed_ms, worst, worst_by, r.flare_altitude_m, tail);
}

}  // namespace

double StartMassKg(const FlightModel& model, const OptimalControlOptions& options) {
  const VehicleParams& v = model.vehicle();
  if (!v.depletes_mass() || !(options.initial_mass_kg > 0.0)) return v.mass_kg;
  return std::clamp(options.initial_mass_kg, v.dry_mass_kg(), v.mass_kg);
}

bool Replan(const std::shared_ptr<const FlightModel>& model, const LandingPlan& plan, double t_s,
            const State& x, double propellant_left_kg, LandingPlan* replanned, bool fit_grid,
            double downrange_km) {
  const auto start = std::chrono::steady_clock::now();
  OptimalControlOptions o;
  int dropped = 0;
  if (!RemainingProblem(plan, t_s, x, model->planet().radius_km, &o, &dropped)) return false;
  o.initial_downrange_km = std::max(0.0, downrange_km);
  if (model->vehicle().depletes_mass()) {
    const VehicleParams& v = model->vehicle();
    o.initial_mass_kg =
        std::clamp(v.dry_mass_kg() + propellant_left_kg, v.dry_mass_kg(), v.mass_kg);
  }
  double factor = 1.0;
  if (fit_grid) {
    factor = FittedGridFactor(model, plan, dropped, t_s, x, o, 0.2);
    for (double& d : o.grid_durations_s) d *= factor;
  }
  // the point the solve starts from: the shifted plan, or the constant guess where the plan no
  // longer reaches the ground from here on this model (its approach levels off above the flare
  // altitude) and the guess does; the solve reuses the evaluation of its starting point
  auto problem = std::make_unique<OptimalLandingProblem>(model, plan.integrator, o);
  WarmStartFromPlan(*problem, plan.result, dropped);
  if (!problem->Evaluate(problem->InitialPoint(), false).touchdown) {
    auto cold = std::make_unique<OptimalLandingProblem>(model, plan.integrator, o);
    if (cold->Evaluate(cold->InitialPoint(), false).touchdown) problem = std::move(cold);
  }
  // preparing the solve counts against the re-plan's wall budget
  const double prepared_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (o.max_wall_s > 0.0) problem->set_max_wall_s(std::max(1e-3, o.max_wall_s - prepared_s));
  replanned->options = o;
  replanned->integrator = plan.integrator;
  replanned->result = SolveOptimalLanding(*problem, {});
  replanned->result.wall_time_s += prepared_s;
  // where the new plan's grid ends, from a plan that lands within its limits on this model (an
  // evaluation the solve has usually cached; its time counts in the re-plan's)
  const auto solved = std::chrono::steady_clock::now();
  replanned->grid_end_altitude_m = plan.grid_end_altitude_m;
  OptimalControlResult& r = replanned->result;
  if (r.touchdown && r.max_violation <= o.constraint_tolerance && !r.final_point.x.empty()) {
    const double h_m = GridEndAltitudeM(problem->Evaluate(r.final_point.x, false), GriddedCount(o));
    if (std::isfinite(h_m)) replanned->grid_end_altitude_m = h_m;
  }
  r.wall_time_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - solved).count();
  if (spdlog::should_log(spdlog::level::debug))
    LogReplan(*problem, o, model->planet().radius_km, factor, *replanned);
  return true;
}

bool Adopts(ReplanAdoption rule, const OptimalControlResult& r, double tolerance) {
  const bool flyable = r.touchdown && r.status != SolveStatus::kSimulationFailed &&
                       r.status != SolveStatus::kError && std::isfinite(r.max_violation);
  switch (rule) {
    case ReplanAdoption::kConverged:
      return r.success && r.touchdown;
    case ReplanAdoption::kFeasible:
      return flyable && (r.success || r.max_violation <= tolerance);
    case ReplanAdoption::kImproved:
      return flyable &&
             (r.success || r.max_violation <= tolerance || r.max_violation < r.initial_violation);
  }
  return false;
}

namespace {

// Whether a solve is better than another: a success first, then a flyable point within the
// constraint `tolerance` (a solve stopped at its budget), then the lower cost.
bool BetterSolve(const OptimalControlResult& a, const OptimalControlResult& b, double tolerance) {
  if (a.success != b.success) return a.success;
  const bool a_feasible = Adopts(ReplanAdoption::kFeasible, a, tolerance);
  const bool b_feasible = Adopts(ReplanAdoption::kFeasible, b, tolerance);
  if (a_feasible != b_feasible) return a_feasible;
  return a_feasible && a.cost < b.cost;
}

}  // namespace

OptimalControlResult SolveCaseOptimum(const std::shared_ptr<const FlightModel>& model,
                                      const LandingPlan& reference, const State& x0,
                                      int max_iterations, double max_wall_s, CaseSolves solves,
                                      OptimalControlOptions* solved_options) {
  OptimalControlOptions o = reference.options;
  o.initial_state = {x0[0] + model->planet().radius_km, x0[1], x0[2]};
  o.max_iterations = max_iterations;
  o.max_wall_s = max_wall_s;
  // one solve, logged at debug level with its wall time
  const auto attempt = [](const char* name, OptimalLandingProblem& problem) {
    const auto start = std::chrono::steady_clock::now();
    OptimalControlResult r = SolveOptimalLanding(problem, {});
    spdlog::debug(
        "case optimum, {} solve: {} after {} iterations, cost {:.4g}, largest violation {:.3g} "
        "({:.1f} s)",
        name, ToString(r.status), r.iterations, r.cost, r.max_violation,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    return r;
  };
  const auto plain = [&] {
    OptimalLandingProblem problem(model, reference.integrator, o);
    WarmStartFromPlan(problem, reference.result, 0);
    OptimalControlResult first = attempt("warm-started", problem);
    if (!first.success && first.status != SolveStatus::kMaxWallTime) {
      OptimalLandingProblem cold(model, reference.integrator, o);
      const OptimalControlResult second = attempt("cold", cold);
      if (second.success || !first.touchdown) first = second;
    }
    return first;
  };
  // the fitted-grid solve, where the reference's controls come down before the grid ends
  OptimalControlOptions f;  // the fitted grid's problem
  const auto fitted = [&]() -> std::optional<OptimalControlResult> {
    int dropped = 0;
    if (!RemainingProblem(reference, 0.0, x0, model->planet().radius_km, &f, &dropped)) return {};
    const double factor = FittedGridFactor(model, reference, dropped, 0.0, x0, f, 0.2);
    if (factor >= 1.0) return {};
    for (double& d : f.grid_durations_s) d *= factor;
    f.max_iterations = o.max_iterations;
    f.max_wall_s = o.max_wall_s;
    OptimalLandingProblem shrunk(model, reference.integrator, f);
    WarmStartFromPlan(shrunk, reference.result, dropped);
    return attempt("fitted-grid", shrunk);
  };
  OptimalControlResult solved;
  const auto keep = [&](const OptimalControlResult& r, const OptimalControlOptions& options) {
    solved = r;
    if (solved_options != nullptr) *solved_options = options;
  };
  try {
    if (solves == CaseSolves::kFittedFirst) {
      const std::optional<OptimalControlResult> first = fitted();
      if (first && first->success) {
        keep(*first, f);
        return solved;
      }
      keep(plain(), o);
      if (first && BetterSolve(*first, solved, o.constraint_tolerance)) keep(*first, f);
    } else {
      keep(plain(), o);
      const std::optional<OptimalControlResult> second = fitted();
      if (second && BetterSolve(*second, solved, o.constraint_tolerance)) keep(*second, f);
    }
  } catch (const std::exception& e) {
    solved.success = false;
    solved.status = SolveStatus::kError;
    solved.message = e.what();
  }
  return solved;
}

void Validate(const GuidanceOptions& o) {
  const std::string p = "guidance.";
  Require(std::isfinite(o.replan_interval_s) && o.replan_interval_s > 0.0, p + "replan_interval_s",
          o.replan_interval_s, "must be finite and > 0");
  for (std::size_t i = 0; i < o.replan_altitudes_m.size(); ++i) {
    const double h = o.replan_altitudes_m[i];
    Require(std::isfinite(h) && h > 0.0, p + "replan_altitudes_m[" + std::to_string(i) + "]", h,
            "must be finite and > 0");
    if (i > 0) {
      Require(h < o.replan_altitudes_m[i - 1], p + "replan_altitudes_m[" + std::to_string(i) + "]",
              h, "must be below the altitude before it (the list descends)");
    }
  }
  Require(std::isfinite(o.density_filter_time_s) && o.density_filter_time_s > 0.0,
          p + "density_filter_time_s", o.density_filter_time_s, "must be finite and > 0");
  Require(std::isfinite(o.min_measured_acceleration_ms2) && o.min_measured_acceleration_ms2 >= 0.0,
          p + "min_measured_acceleration_ms2", o.min_measured_acceleration_ms2,
          "must be finite and >= 0");
  Require(std::isfinite(o.accelerometer_noise_relative) && o.accelerometer_noise_relative >= 0.0 &&
              o.accelerometer_noise_relative <= 1.0,
          p + "accelerometer_noise_relative", o.accelerometer_noise_relative, "must be in [0, 1]");
  Require(std::isfinite(o.accelerometer_noise_ms2) && o.accelerometer_noise_ms2 > 0.0 &&
              o.accelerometer_noise_ms2 <= 100.0,
          p + "accelerometer_noise_ms2", o.accelerometer_noise_ms2,
          "must be in (0, 100] m/s^2 (the ekf divides by it)");
  Require(std::isfinite(o.density_process_noise_per_s) && o.density_process_noise_per_s >= 0.0 &&
              o.density_process_noise_per_s <= 1.0,
          p + "density_process_noise_per_s", o.density_process_noise_per_s, "must be in [0, 1]");
  Require(o.max_iterations > 0, p + "max_iterations", o.max_iterations, "must be > 0");
  Require(std::isfinite(o.max_replan_s) && o.max_replan_s >= 0.0, p + "max_replan_s",
          o.max_replan_s, "must be finite and >= 0 (0: no wall budget)");
  Require(std::isfinite(o.touchdown_margin_ms) && o.touchdown_margin_ms >= 0.0,
          p + "touchdown_margin_ms", o.touchdown_margin_ms, "must be finite and >= 0");
  Require(!o.estimate_drag || o.estimate_density, p + "estimate_drag", "true",
          "needs guidance.estimate_density = true");
  Require(!o.estimate_mass || o.estimate_drag, p + "estimate_mass", "true",
          "needs guidance.estimate_drag = true");
  Require(std::isfinite(o.density_fade_km) && o.density_fade_km >= 0.0, p + "density_fade_km",
          o.density_fade_km, "must be finite and >= 0 (0: the factor holds at every altitude)");
  Require(std::isfinite(o.max_approach_s) && o.max_approach_s > 0.0, p + "max_approach_s",
          o.max_approach_s, "must be finite and > 0");
}

bool TouchdownMarginFits(const GuidanceOptions& o, const TouchdownLimits& limits) {
  return o.touchdown_margin_ms < limits.max_vertical_speed_ms &&
         o.touchdown_margin_ms < limits.max_horizontal_speed_ms;
}

double ReplanApproachCap(const LandingPlan& plan, double min_s, double limit_s) {
  return std::min(std::max(min_s, 3.0 * AfterGridS(plan)), limit_s);
}

namespace {

// The solver's verdict on a re-plan into its record, and whether `rule` adopts it.
void JudgeReplan(ReplanAdoption rule, const OptimalControlResult& r, double tolerance,
                 ReplanRecord* record) {
  record->status = r.status;
  record->iterations = r.iterations;
  record->planned_cost = r.cost;
  record->converged = r.success;
  record->touchdown = r.touchdown;
  record->violation = r.max_violation;
  record->initial_violation = r.initial_violation;
  record->adopted = Adopts(rule, r, tolerance);
}

// The plan's controls at time t and altitude h_m: its gridded segments by time, then the
// approach to the flare altitude and the flare held to the ground (entering it sets
// *in_flare). Sets when gridded controls end (*until_s) and the plan's next altitude event
// (*target_m, the flare altitude during the approach).
Controls PlanControls(const LandingPlan& plan, double t, double h_m, bool* in_flare,
                      double* until_s, double* target_m) {
  const OptimalControlOptions& o = plan.options;
  const std::vector<SolutionSegment>& segs = plan.result.segments;
  const int gridded = GriddedCount(o);
  int k = 0;
  while (k < gridded && t >= segs[k].start_s + segs[k].duration_s) ++k;
  if (k < gridded) {
    *until_s = segs[k].start_s + segs[k].duration_s;
    return segs[k].controls;
  }
  if (o.flare && !*in_flare && h_m > plan.result.flare_altitude_m + 1e-3) {
    *target_m = plan.result.flare_altitude_m;
    return segs[o.segments - 2].controls;
  }
  *in_flare = *in_flare || o.flare;
  return segs[o.segments - 1].controls;
}

// The guidance's estimate of the world along a flight (GuidanceOptions) and the models it makes.
class WorldEstimate {
 public:
  WorldEstimate(const GuidanceModel& guidance_model, const GuidanceOptions& options)
      : guidance_model_(guidance_model),
        options_(options),
        nominal_(guidance_model(ModelEstimate{})),
        half_cd0_(options.estimate_drag ? guidance_model(ModelEstimate{1.0, 0.5, 1.0}) : nullptr) {}

  // The guidance's model for a re-plan at altitude_km; the factors it carries go to *record.
  std::shared_ptr<const FlightModel> ModelAt(double altitude_km, ReplanRecord* record) const {
    record->density_scale = estimate_.density_factor;
    record->cd0_scale = estimate_.cd0_factor;
    record->mass_scale = estimate_.mass_factor;
    if (!options_.estimate_density) return nominal_;
    std::shared_ptr<const FlightModel> model = guidance_model_(estimate_);
    if (options_.density_fade_km == 0.0) return model;
    DensityProfile profile;
    profile.altitude_km = altitude_km;
    profile.factor = estimate_.density_factor;
    profile.fade_km = options_.density_fade_km;
    return WithDensityProfile(*model, profile);
  }

  // One measurement after a step of dt_s commanded with u: the accelerometer at the true
  // state `true_x` (the simulator's, or its latency ago) under the controls flown, against the
  // nominal model's forces at the measured state `x` under the commanded ones.
  void Measure(const Simulator& sim, Controls u, double dt_s, const State& true_x, const State& x,
               Sensor* sensor) {
    if (!options_.estimate_density) return;
    // the accelerometer reads the forces over the true mass; the guidance knows what it burnt
    const double burnt_kg = sim.initial_mass_kg() - sim.mass_kg();
    Controls commanded = u;
    if (!std::isnan(sim.burnout_time_s())) commanded.thrust_n = 0.0;  // the tank gauge reads empty
    SpecificForces measured = SpecificForcesOf(sim.model(), true_x, sim.controls(), burnt_kg);
    if (sensor != nullptr && sensor->active()) {
      for (SpecificForce* f : {&measured.aero, &measured.thrust}) {
        f->drag_ms2 = sensor->Measure(Sensor::kAcceleration, f->drag_ms2);
        f->lift_ms2 = sensor->Measure(Sensor::kAcceleration, f->lift_ms2);
      }
    }
    if (options_.estimator == EstimatorKind::kEkf) {
      ekf_.Update(*nominal_, half_cd0_.get(), measured, x, commanded, dt_s, burnt_kg, &estimate_);
    } else {
      UpdateEstimate(options_, *nominal_, half_cd0_.get(), measured, x, commanded, dt_s, &estimate_,
                     burnt_kg);
    }
  }

  const ModelEstimate& estimate() const { return estimate_; }

 private:
  const GuidanceModel& guidance_model_;
  const GuidanceOptions& options_;
  std::shared_ptr<const FlightModel> nominal_, half_cd0_;
  ModelEstimate estimate_;
  AeroEkf ekf_{options_};
};

}  // namespace

GuidedFlight FlyGuided(Simulator& sim, double t0_s, const State& x0,
                       const GuidanceModel& guidance_model, const LandingPlan& reference,
                       const GuidanceOptions& options, double t_end_s, TrajectoryObserver* observer,
                       Sensor* sensor) {
  using Clock = std::chrono::steady_clock;
  const auto flight_start = Clock::now();
  GuidedFlight flight;
  sim.Reset(t0_s, x0);
  LandingPlan plan = reference;
  plan.options.max_iterations = options.max_iterations;
  plan.options.max_wall_s = options.max_replan_s;
  Require(TouchdownMarginFits(options, plan.options.touchdown), "guidance.touchdown_margin_ms",
          options.touchdown_margin_ms, "must be below the plan's touchdown limits");
  plan.options.touchdown.max_vertical_speed_ms -= options.touchdown_margin_ms;
  plan.options.touchdown.max_horizontal_speed_ms -= options.touchdown_margin_ms;
  plan.options.free_horizon = plan.options.free_horizon || options.free_horizon;
  const double limit_s = std::min(reference.options.max_approach_s, reference.options.max_flare_s);
  const std::vector<double>& altitudes = options.replan_altitudes_m;
  std::size_t next_altitude = 0;
  while (next_altitude < altitudes.size() && altitudes[next_altitude] >= kMetersPerKm * x0[0])
    ++next_altitude;
  double next_replan_s = t0_s;  // the first re-plan: at the start, from the true state
  WorldEstimate world(guidance_model, options);
  bool in_flare = false;
  double last_alpha = std::numeric_limits<double>::quiet_NaN();

  // the ground distance flown as the guidance knows it: the true one plus what dead reckoning
  // on the measured speeds has added to it (zero without sensor errors)
  double navigation_error_km = 0.0;
  auto replan = [&](double t_s, const State& x) {
    ReplanRecord record;
    record.t_s = t_s;
    record.altitude_m = kMetersPerKm * x[0];
    LandingPlan next;
    const auto start = Clock::now();
    bool attempted = true;
    const double cap_s = ReplanApproachCap(plan, options.max_approach_s, limit_s);
    plan.options.max_approach_s = cap_s;
    plan.options.max_flare_s = cap_s;
    try {
      attempted = Replan(world.ModelAt(x[0], &record), plan, t_s, x, sim.propellant_left_kg(),
                         &next, options.fit_grid, sim.downrange_km() + navigation_error_km);
    } catch (const std::exception& e) {
      spdlog::warn("re-plan at {:.1f} s, {:.1f} m: {}", t_s, record.altitude_m, e.what());
      next.result.success = false;
      next.result.status = SolveStatus::kError;
      next.result.message = e.what();
    }
    if (!attempted) return;
    // the solve's own time, without waiting for another thread's solve (one IPOPT at a time)
    record.wall_time_s = next.result.wall_time_s > 0.0
                             ? next.result.wall_time_s
                             : std::chrono::duration<double>(Clock::now() - start).count();
    JudgeReplan(options.adopt, next.result, plan.options.constraint_tolerance, &record);
    if (record.adopted) plan = std::move(next);
    flight.replans.push_back(record);
  };

  const bool sensing = sensor != nullptr && sensor->active();
  const double lead_s = options.actuator_lead ? sim.actuators().alpha_time_constant_s : 0.0;
  const double rate_rad_s = sim.actuators().alpha_rate_limit_rad_s;
  DelayedView delayed(sensing ? sensor->latency_s() : 0.0);
  // the true state the sensors see now (their latency ago) and what they measure of it
  State seen = sim.state();
  auto measure = [&]() {
    seen = sim.state();
    if (!sensing) return seen;
    seen = delayed.Seen(sim).x;
    State measured{sensor->Measure(Sensor::kAltitude, seen[0]),
                   sensor->Measure(Sensor::kRadialSpeed, seen[1]),
                   sensor->Measure(Sensor::kAlongTrackSpeed, seen[2])};
    // the latency is a design value: the altitude is carried forward over it at the measured
    // sink rate
    measured[0] += measured[1] * sensor->latency_s();
    return measured;
  };
  State x = measure();
  SimStatus status = SimStatus::kRunning;
  while (status == SimStatus::kRunning) {
    const double t = sim.time_s();
    const double h_m = kMetersPerKm * x[0];
    if (t >= t_end_s) {
      status = SimStatus::kTimeLimit;
      if (observer != nullptr) observer->Sample(sim.SampleNow(), true);
      break;
    }
    // re-plan points: every interval above the highest listed altitude, then each altitude
    const bool high = altitudes.empty() || h_m > altitudes.front();
    bool due = high && t >= next_replan_s;
    while (next_altitude < altitudes.size() && h_m <= altitudes[next_altitude] + 1e-3) {
      due = true;
      ++next_altitude;
    }
    if (due && !in_flare) {
      replan(t, x);
      next_replan_s = t + options.replan_interval_s;
    }
    double until_s = std::numeric_limits<double>::infinity();
    double target_m = -std::numeric_limits<double>::infinity();  // the next altitude event
    const double sink_ms = -kMetersPerKm * x[1];
    // the plan as it will be once the lagging actuators have followed (lead_s = 0: as it is);
    // the flare is entered earlier still by half the rate-limited ramp between its alpha and the
    // approach's
    double flare_lead_s = lead_s;
    const std::vector<SolutionSegment>& segs = plan.result.segments;
    if (lead_s > 0.0 && plan.options.flare && segs.size() >= 2 && rate_rad_s > 0.0) {
      flare_lead_s +=
          0.5 *
          std::fabs(segs.back().controls.alpha_rad - segs[segs.size() - 2].controls.alpha_rad) /
          rate_rad_s;
    }
    const double lead_m = std::max(sink_ms, 0.0) * flare_lead_s;
    const Controls u = PlanControls(plan, t + lead_s, h_m - lead_m, &in_flare, &until_s, &target_m);
    if (lead_s > 0.0) {
      until_s = std::max(until_s - lead_s, t + 1e-6);
      target_m += lead_m;
    }
    if (!in_flare && next_altitude < altitudes.size())
      target_m = std::max(target_m, altitudes[next_altitude]);
    // the guidance cycle: up to 10 s, closing on the next altitude event a quarter of the
    // remaining time at a time (a millimetre at the event)
    double step_s = 10.0;
    if (std::isfinite(target_m) && sink_ms > 0.0) {
      step_s = std::clamp((h_m - target_m) / (4.0 * sink_ms), 1e-5, 10.0);
    }
    double stop_s = std::min({t + step_s, until_s, t_end_s});
    if (high) stop_s = std::min(stop_s, std::max(next_replan_s, t + 1e-3));
    if (std::isfinite(last_alpha) && u.alpha_rad != last_alpha)
      flight.alpha_variation_rad += std::fabs(u.alpha_rad - last_alpha);
    if (!(u.alpha_rad == last_alpha && u.thrust_n == sim.controls().thrust_n))
      ++flight.control_changes;
    last_alpha = u.alpha_rad;
    const State seen_at_start = seen;
    status = delayed.Advance(sim, u, stop_s, observer);
    flight.thrust_impulse_ns += u.thrust_n * (sim.time_s() - t);
    if (sensing) {
      navigation_error_km += (sim.model().DownrangeRateKms(x.data()) -
                              sim.model().DownrangeRateKms(seen_at_start.data())) *
                             (sim.time_s() - t);
    }
    if (status == SimStatus::kRunning) {
      x = measure();
      world.Measure(sim, u, sim.time_s() - t, seen, x, sensor);
    }
  }
  if (observer != nullptr && status != SimStatus::kTouchdown && status != SimStatus::kTimeLimit) {
    observer->Sample(sim.SampleNow(), true);
  }
  flight.run = ResultOf(sim, status);
  flight.run.control_changes = flight.control_changes;
  flight.run.wall_time_s = std::chrono::duration<double>(Clock::now() - flight_start).count();
  flight.density_scale = world.estimate().density_factor;
  flight.cd0_scale = world.estimate().cd0_factor;
  flight.mass_scale = world.estimate().mass_factor;
  return flight;
}

}  // namespace titanrl
