#include "control/guidance.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "util/error.h"

namespace titanrl {
namespace {

std::shared_ptr<const FlightModel> Model(double density_scale = 1.0, double cd0_scale = 1.0,
                                         double mass_scale = 1.0) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear, density_scale);
  // the chapter's constant mass: these tests are of the re-planning and the estimate (the
  // propellant budget's part is tested in optimal_control_test and the evaluate CLI tests)
  VehicleParams vehicle;
  vehicle.constant_mass = true;
  vehicle.cd0 *= cd0_scale;
  vehicle.mass_kg *= mass_scale;
  return std::make_shared<const FlightModel>(Planet{}, atm, vehicle);
}

// The guidance's model of an estimate: the nominal model scaled by it.
std::shared_ptr<const FlightModel> EstimateModel(const ModelEstimate& e) {
  return Model(e.density_factor, e.cd0_factor, e.mass_factor);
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
    ASSERT_TRUE(Replan(Model(), plan, t, x, 0.0, &warm));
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
  options.max_replan_s =
      0.0;  // no wall budget: every re-plan is adopted however loaded the machine
  const GuidedFlight guided = FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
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
  options.max_replan_s = 0.0;  // no wall budget: the same flight however fast the machine
  const GuidedFlight guided = FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
  ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
  ASSERT_FALSE(guided.replans.empty());
  // the same table, scaled: the ratio of the accelerations is the scale itself
  EXPECT_NEAR(guided.replans.back().density_scale, 1.05, 1e-3);
  EXPECT_LE(guided.run.vertical_speed_ms(), plan.options.touchdown.max_vertical_speed_ms);
}

// The accelerometer's split at a subsonic point: lift q S CL / m normal to the velocity, drag
// q S (cD0 + k CL^2) / m against it, and the body-axis thrust T (cos a, sin a) / m (along the
// velocity, which is negative drag, and normal to it).
TEST(GuidanceTest, SpecificForcesSplitLiftDragAndThrustByHand) {
  const std::shared_ptr<const FlightModel> model = Model();
  const State x = {5.0, -0.004, 0.05};  // 5 km, 50 m/s, sinking at 4 m/s
  const Controls u{0.2, 300.0};
  const FlightPoint p = model->Point(x.data());
  ASSERT_LT(p.mach, 1.0);
  const VehicleParams& v = model->vehicle();
  const double cl = v.cl_alpha_per_rad * u.alpha_rad;
  const double lift_ms2 = p.dynamic_pressure_pa * v.wetted_area_m2 * cl / v.mass_kg;
  const double drag_ms2 = p.dynamic_pressure_pa * v.wetted_area_m2 *
                          (v.cd0 + model->InducedDragFactor(p.mach) * cl * cl) / v.mass_kg;
  const SpecificForces f = SpecificForcesOf(*model, x, u);
  EXPECT_NEAR(f.aero.lift_ms2, lift_ms2, 1e-12 * lift_ms2);
  EXPECT_NEAR(f.aero.drag_ms2, drag_ms2, 1e-12 * drag_ms2);
  EXPECT_NEAR(f.thrust.drag_ms2, -300.0 * std::cos(0.2) / v.mass_kg, 1e-12);
  EXPECT_NEAR(f.thrust.lift_ms2, 300.0 * std::sin(0.2) / v.mass_kg, 1e-12);
}

// One step of the filter with a gain of one recovers a world 5 % denser with a cD0 10 % higher:
// the lift gives the density, the drag it leaves unexplained gives cD0. The magnitude alone
// reads the two as one density factor, and its model misses the drag (at a low alpha, where
// cD0 makes about 60 % of it).
TEST(GuidanceTest, DragEstimateSeparatesCd0FromTheDensity) {
  const State x = {2.0, -0.003, 0.06};
  const Controls u{0.02, 0.0};
  const SpecificForces measured = SpecificForcesOf(*Model(1.05, 1.1), x, u);
  GuidanceOptions options;
  options.estimate_density = true;
  options.estimate_drag = true;
  options.density_filter_time_s = 1e-6;  // gain 1 - exp(-1e6)
  ModelEstimate estimate;
  UpdateEstimate(options, *Model(), Model(1.0, 0.5).get(), measured, x, u, 1.0, &estimate);
  EXPECT_NEAR(estimate.density_factor, 1.05, 1e-12);
  EXPECT_NEAR(estimate.cd0_factor, 1.1, 1e-9);
  EXPECT_EQ(estimate.mass_factor, 1.0);
  // half way with a gain of one half
  options.density_filter_time_s = 1.0 / std::log(2.0);
  ModelEstimate half;
  UpdateEstimate(options, *Model(), Model(1.0, 0.5).get(), measured, x, u, 1.0, &half);
  EXPECT_NEAR(half.density_factor, 1.025, 1e-12);
  options.estimate_drag = false;
  options.density_filter_time_s = 1e-6;
  ModelEstimate lumped;
  UpdateEstimate(options, *Model(), nullptr, measured, x, u, 1.0, &lumped);
  EXPECT_DOUBLE_EQ(lumped.cd0_factor, 1.0);
  const double drag_ms2 = measured.aero.drag_ms2;
  const double split_error =
      SpecificForcesOf(*EstimateModel(estimate), x, u).aero.drag_ms2 / drag_ms2 - 1.0;
  const double lumped_error =
      SpecificForcesOf(*EstimateModel(lumped), x, u).aero.drag_ms2 / drag_ms2 - 1.0;
  std::printf("model drag against the measured: split %+.2e, lumped %+.2e (density %.5f)\n",
              split_error, lumped_error, lumped.density_factor);
  EXPECT_NEAR(split_error, 0.0, 1e-9);
  EXPECT_GT(std::fabs(lumped_error), 0.01);
  // an unmeasurably small acceleration changes nothing
  options.estimate_drag = true;
  options.min_measured_acceleration_ms2 = 1e3;
  ModelEstimate unchanged;
  UpdateEstimate(options, *Model(), Model(1.0, 0.5).get(), measured, x, u, 1.0, &unchanged);
  EXPECT_EQ(unchanged.density_factor, 1.0);
  EXPECT_EQ(unchanged.cd0_factor, 1.0);
}

// A vehicle 4 % heavier in air 5 % denser: while it thrusts, the accelerometer's two components
// give the air's factor and the mass at once; without thrust the mass estimate is held and the
// air's factor follows the lift.
TEST(GuidanceTest, MassEstimateWeighsTheVehicleByItsThrust) {
  const State x = {1.0, -0.004, 0.04};
  const Controls thrusting{0.7, 400.0};
  const SpecificForces measured = SpecificForcesOf(*Model(1.05, 1.0, 1.04), x, thrusting);
  GuidanceOptions options;
  options.estimate_density = options.estimate_drag = options.estimate_mass = true;
  options.density_filter_time_s = 1e-6;
  ModelEstimate estimate;
  UpdateEstimate(options, *Model(), Model(1.0, 0.5).get(), measured, x, thrusting, 1.0, &estimate);
  EXPECT_NEAR(estimate.mass_factor, 1.04, 1e-9);
  EXPECT_NEAR(estimate.density_factor, 1.05, 1e-9);
  EXPECT_EQ(estimate.cd0_factor, 1.0);
  // the estimate's model then predicts the accelerometer's whole reading
  const SpecificForces model = SpecificForcesOf(*EstimateModel(estimate), x, thrusting);
  EXPECT_NEAR(model.aero.lift_ms2 + model.thrust.lift_ms2,
              measured.aero.lift_ms2 + measured.thrust.lift_ms2, 1e-9);
  EXPECT_NEAR(model.aero.drag_ms2 + model.thrust.drag_ms2,
              measured.aero.drag_ms2 + measured.thrust.drag_ms2, 1e-9);
  // gliding in air 10 % thinner: the mass is held, the density follows the lift
  const Controls gliding{0.1, 0.0};
  const SpecificForces glide = SpecificForcesOf(*Model(0.9, 1.0, 1.04), x, gliding);
  UpdateEstimate(options, *Model(), Model(1.0, 0.5).get(), glide, x, gliding, 1.0, &estimate);
  EXPECT_NEAR(estimate.mass_factor, 1.04, 1e-9);
  EXPECT_NEAR(estimate.density_factor, 0.9, 1e-9);
  EXPECT_NEAR(estimate.cd0_factor, 1.0, 1e-9);
}

// A factor of 1.5 measured at 100 km fading over 20 km: below, the model's density is the
// nominal one times 1 + 0.5 exp(-(100 - h) / 20) (at the new nodes, every 5 km, exactly);
// unchanged above.
TEST(GuidanceTest, DensityFadeReturnsTowardsTheNominalBelow) {
  const std::shared_ptr<const FlightModel> nominal = Model(), scaled = Model(1.5);
  DensityProfile profile;
  profile.altitude_km = 100.0;
  profile.factor = 1.5;
  profile.fade_km = 20.0;
  const std::shared_ptr<const FlightModel> faded = WithDensityProfile(*scaled, profile);
  auto density = [](const FlightModel& m, double h_km) {
    return m.atmosphere().At(h_km).density_kgm3;
  };
  for (double h : {100.0, 150.0, 300.0}) {
    EXPECT_NEAR(density(*faded, h), density(*scaled, h), 1e-12 * density(*scaled, h)) << h;
  }
  for (double h : {95.0, 80.0, 40.0, 0.0}) {
    const double expected = density(*nominal, h) * (1.0 + 0.5 * std::exp(-(100.0 - h) / 20.0));
    EXPECT_NEAR(density(*faded, h), expected, 1e-12 * expected) << h;
  }
}

// In flight the guidance's factors converge to a truth 5 % denser and, with the mass estimated
// too, a vehicle 3 % heavier. The truth's cD0 is 10 % higher, but the optimum flies at alphas
// where cD0 makes under a tenth of the drag, so its factor is not read and stays nominal.
TEST(GuidanceTest, DensityAndMassEstimatesConvergeToTheTruth) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  for (EstimatorKind kind : {EstimatorKind::kFilter, EstimatorKind::kEkf})
    for (bool mass : {false, true}) {
      Simulator truth(Model(1.05, 1.1, mass ? 1.03 : 1.0), plan.integrator);
      const State x0 = CircularOrbit(truth.model(), plan.options.initial_altitude_km);
      GuidanceOptions options;
      options.estimator = kind;
      options.estimate_density = true;
      options.estimate_drag = true;
      options.estimate_mass = mass;
      options.max_replan_s = 0.0;  // no wall budget: the same flight however loaded the machine
      const GuidedFlight guided = FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
      ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
      ASSERT_FALSE(guided.replans.empty());
      const ReplanRecord& last = guided.replans.back();
      std::printf(
          "last re-plan at %.0f m: density factor %.5f, cD0 %.5f, mass %.5f; touchdown %.3f m/s\n",
          last.altitude_m, last.density_scale, last.cd0_scale, last.mass_scale,
          guided.run.vertical_speed_ms());
      // within 0.2 %: the filter lags where the reading's split between air and mass moves
      EXPECT_NEAR(last.density_scale, 1.05, 2e-3);
      if (kind == EstimatorKind::kFilter) {
        // the filter reads cD0 only where it makes a tenth of the drag: never on this flight
        EXPECT_EQ(last.cd0_scale, 1.0);
      } else {
        // the EKF reads what little the drag says of it, on its way from 1 to the true 1.1
        EXPECT_GE(last.cd0_scale, 1.0);
        EXPECT_LE(last.cd0_scale, 1.12);
      }
      EXPECT_NEAR(last.mass_scale, mass ? 1.03 : 1.0, 2e-3);
      EXPECT_NEAR(guided.mass_scale, last.mass_scale, 1e-3);
      EXPECT_LE(guided.run.vertical_speed_ms(), plan.options.touchdown.max_vertical_speed_ms);
    }
}

// The extended Kalman filter reads the air's factor, cD0 and the mass from noisy readings of
// the accelerometer at a few states (thrust on and off, low and high alpha), and its sigmas
// cover its errors.
TEST(GuidanceTest, EkfEstimatesConvergeFromNoisyReadings) {
  const auto truth = Model(1.2, 1.15, 1.06);
  const auto nominal = Model(), half = Model(1.0, 0.5, 1.0);
  GuidanceOptions options;
  options.estimator = EstimatorKind::kEkf;
  options.density_process_noise_per_s = 0.0;  // a constant truth
  AeroEkf ekf(options);
  SensingLevels levels;
  levels.acceleration_relative = 0.02;
  levels.acceleration_absolute_ms2 = 1e-3;
  Sensor sensor(levels, 17);
  ModelEstimate estimate;
  // the final approach, where the thrust is a good part of the reading
  const State states[] = {{1.0, -0.003, 0.01}, {0.5, -0.002, 0.006}, {0.1, -0.0015, 0.004}};
  const Controls controls[] = {{0.1, 0.0}, {0.5, 300.0}, {0.25, 150.0}, {0.7, 0.0}};
  for (int k = 0; k < 600; ++k) {
    const State& x = states[k % 3];
    const Controls& u = controls[(k / 3) % 4];
    SpecificForces z = SpecificForcesOf(*truth, x, u);
    for (SpecificForce* f : {&z.aero, &z.thrust}) {
      f->drag_ms2 = sensor.Measure(Sensor::kAcceleration, f->drag_ms2);
      f->lift_ms2 = sensor.Measure(Sensor::kAcceleration, f->lift_ms2);
    }
    ekf.Update(*nominal, half.get(), z, x, u, 1.0, 0.0, &estimate);
  }
  const auto sigmas = ekf.sigmas();
  std::printf("ekf: density %.4f, cD0 %.4f, mass %.4f; sigmas %.2e %.2e %.2e\n",
              estimate.density_factor, estimate.cd0_factor, estimate.mass_factor, sigmas[0],
              sigmas[1], sigmas[2]);
  // the bias of the accelerometer (none here) aside, within a few percent and its own 4 sigma
  EXPECT_NEAR(estimate.density_factor, 1.2, 0.03);
  EXPECT_NEAR(estimate.cd0_factor, 1.15, 0.05);
  EXPECT_NEAR(estimate.mass_factor, 1.06, 0.02);
  EXPECT_LT(sigmas[0], 0.3);
  EXPECT_LT(sigmas[2], 0.15);
  // without estimate_mass the mass's factor is held at 1
  GuidanceOptions held = options;
  held.estimate_mass = false;
  AeroEkf no_mass(held);
  ModelEstimate e2;
  for (int k = 0; k < 50; ++k) {
    no_mass.Update(*nominal, half.get(), SpecificForcesOf(*truth, states[0], controls[1]),
                   states[0], controls[1], 1.0, 0.0, &e2);
  }
  EXPECT_EQ(e2.mass_factor, 1.0);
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

// A re-plan's approach and flare are cut at the option's time, or at three times the plan's
// own where that is longer, within the problem's own cap.
TEST(GuidanceTest, ReplanApproachCapFollowsThePlansApproach) {
  const LandingPlan& plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  const int gridded = plan.options.segments - 2;
  const double planned_s =
      plan.result.segments[gridded].duration_s + plan.result.segments[gridded + 1].duration_s;
  EXPECT_GT(planned_s, 5.0);
  EXPECT_DOUBLE_EQ(ReplanApproachCap(plan, 1000.0, 1e5), 1000.0);
  EXPECT_DOUBLE_EQ(ReplanApproachCap(plan, 1.0, 1e5), 3.0 * planned_s);
  EXPECT_DOUBLE_EQ(ReplanApproachCap(plan, 1000.0, 500.0), 500.0);
}

// Where the plan's grid-end altitude is known, the grid shrinks so that the plan's controls end
// it there: unchanged on the plan's own model, and sooner in a thinner atmosphere, where the
// shrunk grid flown ends near that altitude instead of below it.
TEST(GuidanceTest, FittedGridEndsAtThePlansApproachAltitude) {
  LandingPlan plan = Optimum();
  ASSERT_TRUE(plan.result.success) << plan.result.message;
  const int gridded = plan.options.segments - 2;
  const double grid_end_s = plan.result.segments[gridded].start_s;
  double heat = 0.0;
  plan.grid_end_altitude_m = kMetersPerKm * StateAt(plan, grid_end_s, &heat)[0] + 1.0;
  const double t = grid_end_s - 400.0;  // about 1.2 km up, in the last gridded segments
  const State x = StateAt(plan, t, &heat);
  OptimalControlOptions o;
  int dropped = 0;
  ASSERT_TRUE(RemainingProblem(plan, t, x, Model()->planet().radius_km, &o, &dropped));
  const double own = FittedGridFactor(Model(), plan, dropped, t, x, o, 0.2);
  EXPECT_LT(own, 1.0);  // a metre above the grid's end: a second or so sooner
  EXPECT_NEAR(own, 1.0, 2e-3);
  const auto thin = Model(0.97);
  const double factor = FittedGridFactor(thin, plan, dropped, t, x, o, 0.2);
  // the shrunk grid flown on the thin model, and the plain one
  const auto end_altitude_m = [&](double f) {
    Simulator sim(thin, plan.integrator);
    sim.Reset(t, x);
    double end_s = t;
    for (int k = dropped; k < gridded; ++k) {
      end_s += f * o.grid_durations_s[k - dropped];
      if (sim.Advance(plan.result.segments[k].controls, end_s) != SimStatus::kRunning) break;
    }
    return kMetersPerKm * sim.state()[0];
  };
  std::printf(
      "grid factor in 3 %% thinner air from %.0f m: %.4f; the grid ends at %.1f m "
      "(%.1f m unshrunk) for a target of %.1f m\n",
      kMetersPerKm * x[0], factor, end_altitude_m(factor), end_altitude_m(1.0),
      plan.grid_end_altitude_m);
  EXPECT_LT(factor, own);
  EXPECT_LT(end_altitude_m(1.0), plan.grid_end_altitude_m - 10.0);
  EXPECT_NEAR(end_altitude_m(factor), plan.grid_end_altitude_m, 2.0);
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
    const GuidedFlight guided = FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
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
    return FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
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
  const GuidedFlight guided = FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5);
  ASSERT_EQ(guided.run.status, SimStatus::kTouchdown) << guided.run.message;
  EXPECT_LE(guided.run.vertical_speed_ms(), 1.2 + 1e-3);
  EXPECT_LE(std::fabs(guided.run.horizontal_speed_ms()), 2.7 + 1e-3);
  options.touchdown_margin_ms = 1.5;
  EXPECT_FALSE(TouchdownMarginFits(options, plan.options.touchdown));
  EXPECT_THROW(FlyGuided(truth, 0.0, x0, EstimateModel, plan, options, 1e5), InputError);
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
  o = GuidanceOptions{};
  Validate(o);  // the defaults: the estimate of density, cD0 and mass
  o.estimate_density = o.estimate_mass = false;
  o.estimate_drag = true;  // without estimate_density
  try {
    Validate(o);
    FAIL() << "accepted estimate_drag without estimate_density";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("guidance.estimate_drag = true", 0), 0u) << e.what();
  }
  o.estimate_density = true;
  o.estimate_mass = true;
  Validate(o);
  o.estimate_drag = false;
  EXPECT_THROW(Validate(o), InputError);
  o = GuidanceOptions{};
  o.density_fade_km = -1.0;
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
