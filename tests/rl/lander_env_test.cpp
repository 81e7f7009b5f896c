#include "rl/lander_env.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

namespace titanrl {
namespace {

constexpr double kRadius = 2575.0;

std::shared_ptr<const FlightModel> Model(bool constant_mass = false) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear);
  VehicleParams vehicle;
  vehicle.constant_mass = constant_mass;
  return std::make_shared<const FlightModel>(Planet{}, atm, vehicle);
}

LanderEnvOptions BookLike() {
  LanderEnvOptions o;
  o.actions = ControlSet::kAlpha;
  o.bounds.alpha_max_deg = 15.0;
  o.heat_rate_weight = 1.0;
  o.touchdown_exp_weight = 1000.0;
  o.shrink_below_km = 0.0;
  o.max_steps = 2520;
  return o;
}

TEST(LanderEnvTest, ResetAndStepContract) {
  LanderEnv env(Model(), IntegratorOptions{}, LanderEnvOptions{});
  const Observation obs = env.Reset(1);
  EXPECT_DOUBLE_EQ(obs[0], kRadius + 300.0);
  EXPECT_EQ(obs[1], 0.0);
  EXPECT_NEAR(obs[2], std::sqrt(8978.14 / (kRadius + 300.0)), 1e-15);
  EXPECT_EQ(env.observation_spec().size(), 3u);
  ASSERT_EQ(env.action_spec().size(), 2u);
  EXPECT_NEAR(env.action_spec().high[0], M_PI / 4, 1e-15);
  EXPECT_EQ(env.action_spec().high[1], 400.0);
  const StepResult r = env.Step({0.2, 100.0});
  EXPECT_FALSE(r.done());
  EXPECT_DOUBLE_EQ(r.dt_s, 10.0);
  EXPECT_EQ(env.steps(), 1);
  EXPECT_THROW(env.Step({0.2}), InputError);  // wrong action size
}

TEST(LanderEnvTest, TouchdownEndsTheEpisodeAtTheExactContact) {
  LanderEnvOptions o = BookLike();
  o.initial_altitude_km = 100.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  env.Reset(0);
  StepResult r;
  while (!r.done()) r = env.Step({0.0});
  ASSERT_EQ(r.end, EpisodeEnd::kTouchdown);
  EXPECT_NEAR(r.observation[0], kRadius, 1e-9);
  EXPECT_LT(r.dt_s, 10.0 + 1e-12);
  // the same flight through the plain simulator lands at the same time and speed
  Simulator sim(Model(), IntegratorOptions{});
  ControlSchedule s;
  for (long k = 0; k < env.steps(); ++k) {
    s.start_s.push_back(10.0 * static_cast<double>(k));
    s.controls.push_back({0.0, 0.0});
  }
  const RunResult plain = Fly(sim, 0.0, CircularOrbit(*Model(), 100.0), MakeScheduleLaw(s), 1e5);
  EXPECT_NEAR(env.time_s(), plain.t_s, 1e-9);
  EXPECT_NEAR(r.touchdown_vertical_ms, plain.vertical_speed_ms(), 1e-9);
  // the touchdown term by hand: 1000 exp(-13 |v| km/s), plus the last interval's heating term
  const double speed_kms = std::hypot(r.observation[1], r.observation[2]);
  EXPECT_NEAR(r.reward, 1000.0 * std::exp(-13.0 * speed_kms) - (r.heat / r.dt_s) / 6e7, 1e-9);
  EXPECT_THROW(env.Step({0.0}), InputError);  // the episode is over
}

TEST(LanderEnvTest, BookStepRewardIsTheIntervalMeanHeatingRate) {
  LanderEnv env(Model(), IntegratorOptions{}, BookLike());
  env.Reset(0);
  const StepResult r = env.Step({15.0 * M_PI / 180.0});
  // by hand: the heat integral of the same 10 s from the simulator, divided by 10 s and 6e7
  Simulator sim(Model(), IntegratorOptions{});
  sim.Reset(0.0, CircularOrbit(*Model(), 300.0));
  sim.Advance({15.0 * M_PI / 180.0, 0.0}, 10.0);
  EXPECT_NEAR(r.reward, -(sim.integrals().heat_load / 10.0) / 6e7, 1e-12);
  EXPECT_LT(r.reward, 0.0);
}

// The default task's terms by hand: the interval heat over 1e9, at touchdown
// -10 ln(1 + (vz/1.5)^2 + (vx/3)^2) and the bonus only inside the limits.
// The default vehicle carries 200 kg at 230 s: 400 N empties it in 1128 s, before a 45-degree
// descent from 40 km reaches the ground. The episode ends there, with the failure penalty,
// and the tank gauge (the last observation) reads empty.
TEST(LanderEnvTest, RunningDryEndsTheEpisodeWithTheFailurePenalty) {
  LanderEnvOptions o;
  o.initial_altitude_km = 40.0;
  o.observations = ObservationSet::kStateAeroPropellant;
  o.failure_penalty = 7.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  const Observation first = env.Reset(0);
  ASSERT_EQ(first.size, 5);
  EXPECT_EQ(first[4], 1.0);
  StepResult r;
  double last_fraction = 1.0;
  while (!r.done()) {
    r = env.Step({0.7, 400.0});
    EXPECT_LE(r.observation[4], last_fraction);
    last_fraction = r.observation[4];
  }
  ASSERT_EQ(r.end, EpisodeEnd::kRanDry);
  EXPECT_TRUE(r.terminated);
  EXPECT_EQ(r.terms.failure, -7.0);
  EXPECT_EQ(r.observation[4], 0.0);
  const double burn_s = 200.0 * 230.0 * 9.80665 / 400.0;
  EXPECT_NEAR(env.simulator().burnout_time_s(), burn_s, 1e-9 * burn_s);
  EXPECT_EQ(ObservationNames(o.observations).back(), "propellant_left_fraction");
}

TEST(LanderEnvTest, LandingTaskTouchdownTermsByHand) {
  LanderEnvOptions o;
  o.initial_altitude_km = 40.0;
  o.heat_weight = 1.0;
  o.touchdown_speed_penalty = 10.0;
  o.soft_landing_bonus = 10.0;
  for (const double vz_max : {1.5, 1000.0}) {  // a hard landing, then the same judged soft
    o.touchdown.max_vertical_speed_ms = vz_max;
    o.touchdown.max_horizontal_speed_ms = 2.0 * vz_max;
    LanderEnv env(Model(true), IntegratorOptions{}, o);  // 400 N to the ground: free thrust
    env.Reset(0);
    StepResult r;
    while (!r.done()) r = env.Step({0.7, 400.0});
    ASSERT_EQ(r.end, EpisodeEnd::kTouchdown);
    const double a = r.touchdown_vertical_ms / o.touchdown.max_vertical_speed_ms;
    const double b = r.touchdown_horizontal_ms / o.touchdown.max_horizontal_speed_ms;
    const bool soft = r.touchdown_vertical_ms <= o.touchdown.max_vertical_speed_ms &&
                      std::fabs(r.touchdown_horizontal_ms) <= o.touchdown.max_horizontal_speed_ms;
    EXPECT_EQ(soft, vz_max > 100.0);
    EXPECT_EQ(r.soft_landing, soft);
    EXPECT_NEAR(r.reward,
                -r.heat / 1e9 - 10.0 * std::log(1.0 + a * a + b * b) + (soft ? 10.0 : 0.0), 1e-12);
  }
}

TEST(LanderEnvTest, StepLimitPenaltyEndsAnEpisodeInTheAir) {
  LanderEnvOptions o;
  o.max_steps = 3;
  o.step_limit_penalty = 100.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  env.Reset(0);
  StepResult r;
  for (int k = 0; k < 3; ++k) r = env.Step({0.2, 0.0});
  EXPECT_EQ(r.end, EpisodeEnd::kStepLimit);
  EXPECT_NEAR(r.reward, -100.0, 1e-9);  // no heat term configured
}

TEST(LanderEnvTest, StepLimitIsATruncationUnlessPenalised) {
  for (double penalty : {0.0, 100.0}) {
    LanderEnvOptions o;
    o.max_steps = 2;
    o.step_limit_penalty = penalty;
    LanderEnv env(Model(), IntegratorOptions{}, o);
    env.Reset(0);
    EXPECT_FALSE(env.Step({0.2, 0.0}).done());
    const StepResult r = env.Step({0.2, 0.0});
    EXPECT_EQ(r.end, EpisodeEnd::kStepLimit);
    EXPECT_EQ(r.truncated, penalty == 0.0);
    EXPECT_EQ(r.terminated, penalty > 0.0);
    EXPECT_EQ(r.terms.step_limit, -penalty);
  }
}

// A climb above environment.max_altitude_km ends the episode out of bounds with the failure
// penalty, terminated (a failure, not a truncation).
TEST(LanderEnvTest, OutOfBoundsEndsWithTheFailurePenalty) {
  LanderEnvOptions o;
  o.initial_altitude_km = 290.0;
  o.max_altitude_km = 300.0;
  o.failure_penalty = 50.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  env.ResetAt(299.9, 1.05);  // 5 % above circular speed: it climbs
  StepResult r;
  for (int k = 0; k < 100 && !r.done(); ++k) r = env.Step({0.0, 0.0});
  ASSERT_EQ(r.end, EpisodeEnd::kOutOfBounds);
  EXPECT_GT(r.observation[0] - kRadius, 300.0);
  EXPECT_EQ(r.terms.failure, -50.0);
  EXPECT_NEAR(r.reward, -50.0, 1e-12);  // no heat term configured
  EXPECT_TRUE(r.terminated);
  EXPECT_FALSE(r.truncated);
  EXPECT_THROW(env.Step({0.0, 0.0}), InputError);  // the episode is over
}

// An integrator that cannot finish the interval ends the episode as a failure with the
// failure penalty.
TEST(LanderEnvTest, IntegratorFailureEndsWithTheFailurePenalty) {
  LanderEnvOptions o;
  o.failure_penalty = 7.0;
  IntegratorOptions integrator;
  integrator.max_steps = 3;  // far too few steps for a 10 s interval at rtol 1e-8
  LanderEnv env(Model(), integrator, o);
  env.Reset(0);
  const StepResult r = env.Step({0.2, 100.0});
  ASSERT_EQ(r.end, EpisodeEnd::kIntegratorFailure);
  EXPECT_EQ(r.terms.failure, -7.0);
  EXPECT_NEAR(r.reward, -7.0, 1e-12);
  EXPECT_TRUE(r.terminated);
}

TEST(LanderEnvTest, NonFiniteActionsAreErrorsNamingTheAction) {
  LanderEnv env(Model(), IntegratorOptions{}, LanderEnvOptions{});
  env.Reset(0);
  for (const std::vector<double>& bad :
       {std::vector<double>{NAN, 100.0}, {0.2, INFINITY}, {-INFINITY, 0.0}}) {
    try {
      env.Step(bad);
      ADD_FAILURE() << "a non-finite action stepped";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(std::isfinite(bad[0]) ? "action thrust_n"
                                                                 : "action alpha_rad"),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_FALSE(env.Step({0.2, 100.0}).done());  // the refused actions left the episode running
}

TEST(LanderEnvTest, ActionsAreClippedToTheSpec) {
  LanderEnv a(Model(), IntegratorOptions{}, LanderEnvOptions{}),
      b(Model(), IntegratorOptions{}, LanderEnvOptions{});
  a.Reset(0);
  b.Reset(0);
  const StepResult ra = a.Step({10.0, 1e6});  // far outside: clipped to 45 deg, 400 N
  const StepResult rb = b.Step({M_PI / 4, 400.0});
  EXPECT_EQ(ra.observation, rb.observation);
}

TEST(LanderEnvTest, SeedsRepeatAndDiffer) {
  LanderEnvOptions o;
  o.initial_altitude_spread_km = 20.0;
  o.along_track_speed_spread = 0.01;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  const Observation a = env.Reset(7), b = env.Reset(7), c = env.Reset(8);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_LE(std::fabs(a[0] - kRadius - 300.0), 20.0);
}

TEST(LanderEnvTest, IntervalShrinksNearTheGround) {
  LanderEnvOptions o;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  EXPECT_DOUBLE_EQ(env.IntervalAt(50.0), 10.0);
  EXPECT_DOUBLE_EQ(env.IntervalAt(0.5), 5.0);
  EXPECT_DOUBLE_EQ(env.IntervalAt(1e-3), 0.05);  // 1 m: the floor
}

TEST(LanderEnvTest, IntervalGrowsHighUpWhenAsked) {
  LanderEnvOptions o;
  o.grow_above_km = 20.0;
  o.max_interval_s = 60.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  EXPECT_DOUBLE_EQ(env.IntervalAt(10.0), 10.0);
  EXPECT_DOUBLE_EQ(env.IntervalAt(20.0), 10.0);
  EXPECT_DOUBLE_EQ(env.IntervalAt(50.0), 25.0);
  EXPECT_DOUBLE_EQ(env.IntervalAt(300.0), 60.0);  // the cap
  EXPECT_DOUBLE_EQ(env.IntervalAt(0.5), 5.0);     // the shrink near the ground is unchanged
}

// The fourth observation is what an accelerometer reads: |lift + drag| / mass under the
// controls just held, by hand from the flight model's forces at the state.
TEST(LanderEnvTest, AeroObservationIsTheMeasuredAerodynamicAcceleration) {
  LanderEnvOptions o;
  o.observations = ObservationSet::kStateAero;
  o.initial_altitude_km = 60.0;
  LanderEnv env(Model(), IntegratorOptions{}, o);
  const Observation start = env.ResetAt(60.0);
  ASSERT_EQ(start.size, 4);
  const State x0 = env.simulator().state();
  double f0[2];
  env.simulator().model().Forces(x0.data(), Controls{}, f0, nullptr, nullptr);
  EXPECT_NEAR(start[3], std::hypot(f0[0], f0[1]) / 2000.0, 1e-12);
  EXPECT_GT(start[3], 0.0);
  const StepResult r = env.Step({0.2, 300.0});
  const State x = env.simulator().state();
  double f[2];
  env.simulator().model().Forces(x.data(), Controls{0.2, 0.0}, f, nullptr, nullptr);
  // per the current mass: 300 N for 10 s burnt 1.3 kg
  EXPECT_LT(env.simulator().mass_kg(), 2000.0);
  EXPECT_NEAR(r.observation[3], std::hypot(f[0], f[1]) / env.simulator().mass_kg(), 1e-12);
  EXPECT_EQ(env.observation_spec().size(), 4u);
  // the thinner the air, the smaller the reading at the same state
  EXPECT_LT(LanderEnv(Model(), IntegratorOptions{}, o).ResetAt(120.0)[3], start[3]);
}

TEST(LanderEnvTest, BadOptionsNameTheField) {
  LanderEnvOptions o;
  o.interval_s = -1.0;
  try {
    Validate(o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "environment.interval_s = -1: must be finite and > 0");
  }
}

}  // namespace
}  // namespace titanrl
