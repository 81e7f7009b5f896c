#include "control/guidance.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "util/error.h"

namespace titanrl {
namespace {

std::shared_ptr<const FlightModel> Model(double density_scale = 1.0) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear, density_scale);
  return std::make_shared<const FlightModel>(Planet{}, atm, VehicleParams{});
}

// The problem of configs/optimal_landing.toml: the defaults, IPOPT's probing oracle and gradient
// scaling, Dormand-Prince.
LandingPlan Problem() {
  LandingPlan plan;
  plan.integrator.method = IntegratorMethod::kErk;
  using Option = OptimalControlOptions::SolverOption;
  plan.options.ipopt_options = {{"mu_oracle", Option::Type::kString, "probing", 0.0},
                                {"nlp_scaling_max_gradient", Option::Type::kNumber, "1", 1.0}};
  return plan;
}

// The nominal optimum, solved once for the suite.
const LandingPlan& Optimum() {
  static const LandingPlan plan = [] {
    LandingPlan p = Problem();
    OptimalLandingProblem problem(Model(), p.integrator, p.options);
    p.result = SolveOptimalLanding(problem, {});
    return p;
  }();
  return plan;
}

// The state and heat load of the optimum's replay at time t_s.
State StateAt(const LandingPlan& plan, double t_s, double* heat_load) {
  Simulator sim(Model(), plan.integrator);
  sim.Reset(0.0, CircularOrbit(sim.model(), plan.options.initial_altitude_km));
  const ControlSchedule schedule = ScheduleOf(plan.result.segments);
  for (std::size_t k = 0; k < schedule.start_s.size(); ++k) {
    const double end =
        k + 1 < schedule.start_s.size() ? std::min(schedule.start_s[k + 1], t_s) : t_s;
    if (end > sim.time_s()) sim.Advance(schedule.controls[k], end);
  }
  *heat_load = sim.integrals().heat_load;
  return sim.state();
}

TEST(GuidanceTest, RemainingProblemKeepsTheRestOfTheGrid) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  const std::vector<SolutionSegment>& s = plan.result.segments;
  const double t = s[5].start_s + 0.25 * s[5].duration_s;
  OptimalControlOptions o;
  int dropped = -1;
  ASSERT_TRUE(RemainingProblem(plan, t, {100.0, -0.01, 1.0}, 2575.0, &o, &dropped));
  EXPECT_EQ(dropped, 5);
  EXPECT_EQ(o.segments, 15);
  ASSERT_EQ(o.grid_durations_s.size(), 13u);
  EXPECT_NEAR(o.grid_durations_s[0], 0.75 * s[5].duration_s, 1e-9);
  EXPECT_DOUBLE_EQ(o.grid_durations_s[1], s[6].duration_s);
  EXPECT_DOUBLE_EQ(o.start_time_s, t);
  ASSERT_EQ(o.initial_state.size(), 3u);
  EXPECT_DOUBLE_EQ(o.initial_state[0], 2675.0);
  // past the grid: the approach and the flare; in the flare: nothing to re-plan
  const double approach_t = s[18].start_s + 1.0;
  ASSERT_TRUE(RemainingProblem(plan, approach_t, {0.05, -0.001, 0.01}, 2575.0, &o, &dropped));
  EXPECT_EQ(o.segments, 2);
  EXPECT_TRUE(o.grid_durations_s.empty());
  EXPECT_FALSE(RemainingProblem(plan, approach_t, {1e-3, -0.001, 0.01}, 2575.0, &o, &dropped));
}

// From a state on the optimum, the remaining problem's optimum is the rest of the optimum
// (Bellman): the same controls and the remaining cost, found from the shifted plan in few
// iterations.
TEST(GuidanceTest, ResolvingFromTheOptimumReproducesTheRemainingOptimum) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  for (int at : {6, 12}) {
    const SolutionSegment& seg = plan.result.segments[at];
    const double t = seg.start_s + 0.5 * seg.duration_s;
    double heat_so_far = 0.0;
    const State x = StateAt(plan, t, &heat_so_far);
    LandingPlan warm;
    ASSERT_TRUE(Replan(Model(), plan, t, x, &warm));
    ASSERT_TRUE(warm.result.success) << warm.result.message;
    std::printf("re-plan at %.0f s (segment %d): warm start %d iterations %.3f s\n", t, at,
                warm.result.iterations, warm.result.wall_time_s);
    if (at == 12) {
      // a cold start of the same problem (constant controls) for comparison; from segment 6
      // it takes 114 iterations and 22 s
      OptimalLandingProblem cold_problem(Model(), plan.integrator, warm.options);
      const OptimalControlResult cold = SolveOptimalLanding(cold_problem, {});
      std::printf("  cold start: %d iterations %.3f s (%s)\n", cold.iterations, cold.wall_time_s,
                  ToString(cold.status).c_str());
      EXPECT_TRUE(cold.success) << cold.message;
      EXPECT_NEAR(cold.cost, warm.result.cost, 1e-4 * plan.result.cost);
    }
    const double remaining = plan.result.cost - heat_so_far;
    EXPECT_NEAR(warm.result.cost, remaining, 1e-4 * plan.result.cost) << "at " << t << " s";
    ASSERT_EQ(warm.result.segments.size(), plan.result.segments.size() - at);
    for (std::size_t k = 0; k < warm.result.segments.size(); ++k) {
      const Controls& a = warm.result.segments[k].controls;
      const Controls& b = plan.result.segments[k + at].controls;
      // the flare's controls are pinned by the touchdown limits only to a few mrad
      EXPECT_NEAR(a.alpha_rad, b.alpha_rad, 0.02) << "segment " << k + at;
      EXPECT_NEAR(a.thrust_n, b.thrust_n, 10.0) << "segment " << k + at;
    }
    EXPECT_NEAR(warm.result.touchdown_time_s, plan.result.touchdown_time_s, 5.0);
    EXPECT_LE(warm.result.vertical_speed_ms, plan.options.touchdown.max_vertical_speed_ms);
  }
}

// With the true model equal to the guidance's and the success limits planned to (no margin),
// re-planning changes nothing: the guided flight lands where the open-loop optimum lands.
TEST(GuidanceTest, GuidanceOnTheNominalModelLandsWhereTheOptimumLands) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  Simulator open_loop(Model(), plan.integrator);
  const State x0 = CircularOrbit(open_loop.model(), plan.options.initial_altitude_km);
  const RunResult replay =
      Fly(open_loop, 0.0, x0, MakeScheduleLaw(ScheduleOf(plan.result.segments)), 1e5);
  ASSERT_EQ(replay.status, SimStatus::kTouchdown);
  Simulator truth(Model(), plan.integrator);
  GuidanceOptions options;
  options.touchdown_margin_ms = 0.0;
  const GuidedFlight guided = FlyGuided(
      truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5);
  ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
  int adopted = 0;
  double worst_s = 0.0;
  for (const ReplanRecord& r : guided.replans) {
    adopted += r.adopted ? 1 : 0;
    worst_s = std::max(worst_s, r.wall_time_s);
  }
  std::printf(
      "guided nominal flight: %zu re-plans (%d adopted, slowest %.3f s); touchdown %.2f s %.4f m/s "
      "down "
      "(open loop %.2f s %.4f m/s); heat load %.6g (open loop %.6g)\n",
      guided.replans.size(), adopted, worst_s, guided.run.t_s, guided.run.vertical_speed_ms(),
      replay.t_s, replay.vertical_speed_ms(), guided.run.integrals.heat_load,
      replay.integrals.heat_load);
  EXPECT_GE(guided.replans.size(), 20u);  // 17 every 1000 s high up, 10 altitudes
  EXPECT_EQ(adopted, static_cast<int>(guided.replans.size()));
  EXPECT_NEAR(guided.run.integrals.heat_load, replay.integrals.heat_load,
              1e-3 * replay.integrals.heat_load);
  EXPECT_NEAR(guided.run.t_s, replay.t_s, 10.0);
  EXPECT_LE(guided.run.vertical_speed_ms(), plan.options.touchdown.max_vertical_speed_ms);
  EXPECT_LE(std::fabs(guided.run.horizontal_speed_ms()),
            plan.options.touchdown.max_horizontal_speed_ms);
  EXPECT_DOUBLE_EQ(guided.density_scale, 1.0);
}

// A denser atmosphere than the guidance's model: with the estimate the guidance's density
// factor converges to the truth's scale.
TEST(GuidanceTest, DensityEstimateConvergesToTheTruth) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  Simulator truth(Model(1.05), plan.integrator);
  const State x0 = CircularOrbit(truth.model(), plan.options.initial_altitude_km);
  GuidanceOptions options;
  options.estimate_density = true;
  const GuidedFlight guided = FlyGuided(
      truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5);
  ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
  ASSERT_FALSE(guided.replans.empty());
  // the same table, scaled: the ratio of the accelerations is the scale itself
  EXPECT_NEAR(guided.replans.back().density_scale, 1.05, 1e-3);
  EXPECT_LE(guided.run.vertical_speed_ms(), plan.options.touchdown.max_vertical_speed_ms);
}

// The remaining grid is kept where the plan's controls stay aloft through it (the true model is
// the plan's) and shrinks where a thinner atmosphere brings them down before it ends.
TEST(GuidanceTest, FittedGridShrinksWhereThePlanWouldComeDownEarly) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  const double t = 3000.0;
  double heat = 0.0;
  const State x = StateAt(plan, t, &heat);
  OptimalControlOptions o;
  int dropped = 0;
  ASSERT_TRUE(RemainingProblem(plan, t, x, Model()->planet().radius_km, &o, &dropped));
  EXPECT_DOUBLE_EQ(FittedGridFactor(Model(), plan, dropped, t, x, o, 0.2), 1.0);
  const double thin = FittedGridFactor(Model(0.5), plan, dropped, t, x, o, 0.2);
  std::printf("grid factor in half the density from %.0f s: %.3f\n", t, thin);
  EXPECT_LT(thin, 0.9);
  EXPECT_GE(thin, 0.2);
}

// Re-plans stopped after one iteration in a thinner atmosphere than the guidance's model: each
// adoption rule flies exactly the re-plans it names.
TEST(GuidanceTest, AdoptionRulesFlyTheRePlansTheyName) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  const double tolerance = plan.options.constraint_tolerance;
  for (ReplanAdoption rule :
       {ReplanAdoption::kConverged, ReplanAdoption::kFeasible, ReplanAdoption::kImproved}) {
    Simulator truth(Model(0.8), plan.integrator);
    const State x0 = CircularOrbit(truth.model(), plan.options.initial_altitude_km);
    GuidanceOptions options;
    options.adopt = rule;
    options.max_iterations = 1;
    options.max_replan_s = 30.0;
    const GuidedFlight guided = FlyGuided(
        truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5);
    ASSERT_FALSE(guided.replans.empty());
    int adopted = 0, unconverged = 0;
    for (const ReplanRecord& r : guided.replans) {
      const bool feasible = r.converged || r.violation <= tolerance;
      bool expected = r.converged && r.touchdown;
      if (rule == ReplanAdoption::kFeasible) expected = r.touchdown && feasible;
      if (rule == ReplanAdoption::kImproved)
        expected = r.touchdown && (feasible || r.violation < r.initial_violation);
      EXPECT_EQ(r.adopted, expected) << ToString(rule) << " at " << r.t_s << " s: violation "
                                     << r.violation << ", before " << r.initial_violation;
      adopted += r.adopted ? 1 : 0;
      unconverged += r.converged ? 0 : 1;
    }
    std::printf("%s: %zu re-plans, %d not converged, %d adopted; touchdown %.3f m/s down\n",
                ToString(rule).c_str(), guided.replans.size(), unconverged, adopted,
                guided.run.vertical_speed_ms());
    EXPECT_GT(unconverged, 0) << "one iteration should leave re-plans unconverged";
  }
}

// Without a wall budget a re-plan stops at its iteration limit alone, so a guided flight in a
// model other than the guidance's repeats exactly (with a budget, where it stops depends on
// the machine's load).
TEST(GuidanceTest, WithoutAWallBudgetGuidedFlightsRepeatExactly) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  GuidanceOptions options;
  options.max_iterations = 3;
  options.max_replan_s = 0.0;
  options.estimate_density = true;
  Validate(options);
  auto fly = [&] {
    Simulator truth(Model(0.8), plan.integrator);
    const State x0 = CircularOrbit(truth.model(), plan.options.initial_altitude_km);
    return FlyGuided(
        truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5);
  };
  const GuidedFlight a = fly(), b = fly();
  ASSERT_FALSE(a.replans.empty());
  ASSERT_EQ(a.replans.size(), b.replans.size());
  for (std::size_t k = 0; k < a.replans.size(); ++k) {
    EXPECT_EQ(a.replans[k].t_s, b.replans[k].t_s);
    EXPECT_EQ(a.replans[k].iterations, b.replans[k].iterations);
    EXPECT_EQ(a.replans[k].violation, b.replans[k].violation);
    EXPECT_EQ(a.replans[k].planned_cost, b.replans[k].planned_cost);
    EXPECT_EQ(a.replans[k].adopted, b.replans[k].adopted);
  }
  EXPECT_EQ(a.run.status, b.run.status);
  EXPECT_EQ(a.run.vertical_speed_ms(), b.run.vertical_speed_ms());
  EXPECT_EQ(a.run.horizontal_speed_ms(), b.run.horizontal_speed_ms());
  EXPECT_EQ(a.density_scale, b.density_scale);
}

// A touchdown margin makes the guidance plan inside the limits: on the nominal model it lands
// below the tightened sink rate.
TEST(GuidanceTest, TouchdownMarginTightensThePlannedLimits) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  Simulator truth(Model(), plan.integrator);
  const State x0 = CircularOrbit(truth.model(), plan.options.initial_altitude_km);
  GuidanceOptions options;
  options.touchdown_margin_ms = 0.3;
  options.max_replan_s = 30.0;
  const GuidedFlight guided = FlyGuided(
      truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5);
  ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
  EXPECT_LE(guided.run.vertical_speed_ms(), 1.2 + 1e-3);
  EXPECT_LE(std::fabs(guided.run.horizontal_speed_ms()), 2.7 + 1e-3);
  options.touchdown_margin_ms = 1.5;
  EXPECT_FALSE(TouchdownMarginFits(options, plan.options.touchdown));
  EXPECT_THROW(FlyGuided(
                   truth, 0.0, x0, [](double f) { return Model(f); }, plan, options, 1e5),
               InputError);
}

TEST(GuidanceTest, ValidateNamesTheField) {
  GuidanceOptions o;
  o.replan_altitudes_m = {100.0, 200.0};
  try {
    Validate(o);
    FAIL() << "accepted ascending altitudes";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("guidance.replan_altitudes_m[1] = 200", 0), 0u)
        << e.what();
  }
  o = GuidanceOptions{};
  o.touchdown_margin_ms = -0.1;
  EXPECT_THROW(Validate(o), InputError);
  EXPECT_EQ(ParseReplanAdoption("improved", "guidance.adopt"), ReplanAdoption::kImproved);
  try {
    ParseReplanAdoption("always", "guidance.adopt");
    FAIL() << "accepted an unknown rule";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("guidance.adopt"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace titanrl
