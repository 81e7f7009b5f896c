#include "sim/simulator.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

namespace titanrl {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kMu = 8978.14, kRadius = 2575.0;

std::shared_ptr<const FlightModel> Model(double density_scale = 1.0) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear, density_scale);
  return std::make_shared<const FlightModel>(Planet{}, atm, VehicleParams{});
}

// a vacuum: density scaled to nothing
std::shared_ptr<const FlightModel> Vacuum() { return Model(1e-300); }

// Every test runs with each integrator: ARKODE's explicit Runge-Kutta method (the default) and
// CVODES Adams; BDF is compared with Adams at the end.
class SimulatorTest : public ::testing::TestWithParam<IntegratorMethod> {
 protected:
  IntegratorOptions Options() const {
    IntegratorOptions options;
    options.method = GetParam();
    return options;
  }
  // tolerances far below the defaults, for tests of the model rather than of rtol
  IntegratorOptions Tight() const {
    IntegratorOptions tight = Options();
    tight.rtol = 1e-12;
    tight.atol_altitude_km = 1e-12;
    tight.atol_speed_kms = 1e-14;
    return tight;
  }
};

double Energy(const State& x) {
  const double r = kRadius + x[0];
  return 0.5 * (x[1] * x[1] + x[2] * x[2]) - kMu / r;
}

TEST_P(SimulatorTest, VacuumCircularOrbitKeepsRadiusAndEnergy) {
  // The circular orbit is a fixed point of (h, ur, ut): Adams sees a zero derivative and
  // keeps it to rounding. Runge-Kutta steps grow until rounding-level departures are
  // amplified to the local tolerance (measured: 3.9e-8 at rtol 1e-8, 2.4e-10 at 1e-10),
  // so the explicit method is held to 1e-9 at rtol 1e-10.
  IntegratorOptions options = Options();
  if (GetParam() == IntegratorMethod::kErk) options.rtol = 1e-10;
  Simulator sim(Vacuum(), options);
  const State x0 = CircularOrbit(sim.model(), 300.0);
  const double r0 = kRadius + 300.0;
  const double period_s = 2.0 * kPi * std::sqrt(r0 * r0 * r0 / kMu);
  sim.Reset(0.0, x0);
  TrajectoryRecorder rec(period_s / 50.0);
  ASSERT_EQ(sim.Advance(Controls{}, 10.0 * period_s, &rec), SimStatus::kRunning);
  for (const auto& s : rec.samples()) {
    EXPECT_NEAR((kRadius + s.x[0]) / r0, 1.0, 1e-9) << s.t_s;
    EXPECT_NEAR(Energy(s.x) / Energy(x0), 1.0, 1e-9) << s.t_s;
  }
  EXPECT_NEAR((kRadius + sim.state()[0]) / r0, 1.0, 1e-9);
}

TEST_P(SimulatorTest, EccentricOrbitPeriodMatchesKepler) {
  // start at periapsis 300 km with 5 % above circular speed; after one Kepler period the
  // state must return to the start (tight tolerances: this checks the model, not rtol)
  Simulator sim(Vacuum(), Tight());
  State x0 = CircularOrbit(sim.model(), 300.0);
  x0[2] *= 1.05;
  const double a = -kMu / (2.0 * Energy(x0));
  const double period_s = 2.0 * kPi * std::sqrt(a * a * a / kMu);
  sim.Reset(0.0, x0);
  ASSERT_EQ(sim.Advance(Controls{}, period_s), SimStatus::kRunning);
  EXPECT_NEAR(sim.state()[0], x0[0], 1e-6);  // 1 mm after ~3 h
  EXPECT_NEAR(sim.state()[1], 0.0, 1e-9);
  EXPECT_NEAR(sim.state()[2], x0[2], 1e-9);
  // energy over ten periods
  ASSERT_EQ(sim.Advance(Controls{}, 10.0 * period_s), SimStatus::kRunning);
  EXPECT_NEAR(Energy(sim.state()) / Energy(x0), 1.0, 1e-9);
}

TEST_P(SimulatorTest, BallisticLandingFrom100km) {
  Simulator sim(Model(), Options());
  const RunResult r = Fly(sim, 0.0, CircularOrbit(sim.model(), 100.0), MakeConstantLaw({}), 1e5);
  ASSERT_EQ(r.status, SimStatus::kTouchdown);
  EXPECT_GT(r.t_s, 900.0);
  EXPECT_LT(r.t_s, 1000.0);
  EXPECT_NEAR(r.x[0], 0.0, 1e-9);
  EXPECT_GT(r.vertical_speed_ms(), 50.0);
}

TEST_P(SimulatorTest, FifteenDegreeGlideFrom300kmLandsUnder10ms) {
  Simulator sim(Model(), Options());
  const RunResult r = Fly(sim, 0.0, CircularOrbit(sim.model(), 300.0),
                          MakeConstantLaw({15.0 * kPi / 180.0, 0.0}), 1.2e5);
  ASSERT_EQ(r.status, SimStatus::kTouchdown);
  EXPECT_NEAR(r.x[0], 0.0, 1e-9);
  EXPECT_LT(r.speed_ms(), 10.0);
  EXPECT_GT(r.t_s, 15000.0);
  EXPECT_LT(r.t_s, 18000.0);
}

TEST_P(SimulatorTest, OneCircularOrbitCoversTheCircumferenceOfTheGround) {
  // the ground track of one period of a circular orbit is 2 pi R, whatever its altitude
  IntegratorOptions options = Tight();
  Simulator sim(Vacuum(), options);
  for (const double altitude_km : {300.0, 1500.0}) {
    const State x0 = CircularOrbit(sim.model(), altitude_km);
    const double r0 = kRadius + altitude_km;
    const double period_s = 2.0 * kPi * std::sqrt(r0 * r0 * r0 / kMu);
    sim.Reset(0.0, x0);
    TrajectoryRecorder rec(period_s / 8.0);
    ASSERT_EQ(sim.Advance(Controls{}, period_s, &rec), SimStatus::kRunning);
    EXPECT_NEAR(sim.downrange_km() / (2.0 * kPi * kRadius), 1.0, 1e-9) << altitude_km;
    // the samples carry the ground distance so far: an eighth of the circumference each
    for (const TrajectorySample& sample : rec.samples()) {
      EXPECT_NEAR(sample.downrange_km, kRadius * 2.0 * kPi * sample.t_s / period_s, 1e-5)
          << sample.t_s;
    }
  }
}

TEST_P(SimulatorTest, AStraightFallCoversNoGroundAndAGlideSome) {
  // from rest in a vacuum the fall is radial: no ground is covered, exactly
  Simulator vacuum(Vacuum(), Options());
  const RunResult fall = Fly(vacuum, 0.0, State{100.0, 0.0, 0.0}, MakeConstantLaw({}), 1e5);
  ASSERT_EQ(fall.status, SimStatus::kTouchdown);
  EXPECT_EQ(fall.integrals.downrange_km, 0.0);
  // a glide covers ground at under its speed: between R / (R + h0) times the integral of ut
  // and that integral, which the trapezoid of dense samples approximates
  Simulator sim(Model(), Options());
  TrajectoryRecorder rec(1.0);
  const RunResult glide = Fly(sim, 0.0, CircularOrbit(sim.model(), 300.0),
                              MakeConstantLaw({15.0 * kPi / 180.0, 0.0}), 1.2e5, &rec);
  ASSERT_EQ(glide.status, SimStatus::kTouchdown);
  double ground_km = 0.0;
  const auto& v = rec.samples();
  for (std::size_t k = 1; k < v.size(); ++k) {
    auto rate = [](const TrajectorySample& s) { return kRadius * s.x[2] / (kRadius + s.x[0]); };
    ground_km += 0.5 * (rate(v[k]) + rate(v[k - 1])) * (v[k].t_s - v[k - 1].t_s);
  }
  EXPECT_NEAR(glide.integrals.downrange_km / ground_km, 1.0, 1e-4);
  EXPECT_EQ(v.back().downrange_km, glide.integrals.downrange_km);
}

TEST_P(SimulatorTest, TouchdownTimeAgreesWithBisectionOnSeparateRuns) {
  // bisect on the flight time limit: below the touchdown time the run ends in the air.
  // Each run has its own step sequence, so tolerances are tight enough that the runs'
  // global errors (millimetres at rtol 1e-8 after 100 km of descent) do not hide the root
  Simulator sim(Model(), Tight());
  const State x0 = CircularOrbit(sim.model(), 100.0);
  const RunResult contact = Fly(sim, 0.0, x0, MakeConstantLaw({}), 1e5);
  ASSERT_EQ(contact.status, SimStatus::kTouchdown);
  double lo = contact.t_s - 5.0, hi = contact.t_s + 5.0;
  for (int i = 0; i < 40; ++i) {
    const double mid = 0.5 * (lo + hi);
    const RunResult r = Fly(sim, 0.0, x0, MakeConstantLaw({}), mid);
    (r.status == SimStatus::kTimeLimit ? lo : hi) = mid;
  }
  EXPECT_NEAR(contact.t_s, 0.5 * (lo + hi), 1e-6);
  // the altitude just before contact is a few millimetres at most, never negative
  const RunResult before = Fly(sim, 0.0, x0, MakeConstantLaw({}), lo);
  EXPECT_GT(before.x[0], 0.0);
  EXPECT_LT(before.x[0], 1e-7);  // 0.1 mm, the time tolerance above times the speed
}

TEST_P(SimulatorTest, GrazingDipBelowTheGroundInsideOneStepIsCaught) {
  // vacuum Kepler ellipses from 10 km apoapsis whose periapsis lies millimetres below the
  // ground: they dip under and come back within a few seconds, usually inside one step
  int grazing = 0;
  for (double dip_mm : {1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0}) {
    const double dip_km = dip_mm * 1e-6;
    const double ra = kRadius + 10.0, rp = kRadius - dip_km;
    const double a = 0.5 * (ra + rp), e = (ra - rp) / (ra + rp);
    const double va = std::sqrt(kMu * rp / (a * ra));
    IntegratorOptions options = Options();
    options.rtol = 1e-11;
    Simulator sim(Vacuum(), options);
    const RunResult r = Fly(sim, 0.0, State{10.0, 0.0, va}, MakeConstantLaw({}), 1e5);
    ASSERT_EQ(r.status, SimStatus::kTouchdown) << dip_mm << " mm: " << r.message;
    EXPECT_NEAR(r.x[0], 0.0, 1e-9) << dip_mm;
    EXPECT_LT(r.x[1], 0.0) << dip_mm;  // the first crossing, still descending
    grazing += r.grazing_contact ? 1 : 0;
    // analytic crossing time from Kepler's equation, E measured from periapsis; the crossing
    // is shallow (mm/s down), so allow 0.1 mm of altitude error along the track
    const double n = std::sqrt(kMu / (a * a * a));
    const double big_e = 2.0 * kPi - std::acos((1.0 - kRadius / a) / e);
    const double t_cross = (big_e - e * std::sin(big_e) - kPi) / n;
    EXPECT_NEAR(r.t_s, t_cross, 1e-7 / std::fabs(r.x[1])) << dip_mm;
  }
  // most dips are shorter than a step: without the minimum check they would be missed
  EXPECT_GE(grazing, 4);
}

TEST_P(SimulatorTest, ScheduledControlsEqualARunSplitByHand) {
  const auto model = Model();
  const State x0 = CircularOrbit(*model, 100.0);
  ControlSchedule schedule;
  schedule.start_s = {0.0, 120.0, 300.0, 450.5};
  schedule.controls = {{0.0, 0.0}, {0.1, 100.0}, {0.25, 0.0}, {0.05, 150.0}};
  Simulator sim(model, Options());
  const RunResult whole = Fly(sim, 0.0, x0, MakeScheduleLaw(schedule), 1e5);
  ASSERT_EQ(whole.status, SimStatus::kTouchdown);
  EXPECT_EQ(whole.control_changes, 4);
  // by hand: a fresh integrator per segment, started from the previous end state
  State x = x0;
  double t = 0.0, heat = 0.0, mass_kg = model->vehicle().mass_kg;
  SimStatus status = SimStatus::kRunning;
  for (std::size_t k = 0; k < schedule.start_s.size() && status == SimStatus::kRunning; ++k) {
    Simulator piece(model, Options());
    piece.Reset(t, x, mass_kg);
    const double stop = k + 1 < schedule.start_s.size() ? schedule.start_s[k + 1] : 1e5;
    status = piece.Advance(schedule.controls[k], stop);
    t = piece.time_s();
    x = piece.state();
    mass_kg = piece.mass_kg();
    heat += piece.integrals().heat_load;
  }
  ASSERT_EQ(status, SimStatus::kTouchdown);
  EXPECT_NEAR(t, whole.t_s, 1e-6 * whole.t_s);
  EXPECT_NEAR(x[1], whole.x[1], 1e-9);
  EXPECT_NEAR(x[2], whole.x[2], 1e-9);
  EXPECT_DOUBLE_EQ(mass_kg, whole.mass_kg);
  // Adams restarts from scratch at every switch, so the two runs take the same steps; the
  // explicit method keeps its step size across a switch and a fresh one does not, so the
  // two differ by integration error (3e-7 of the heat against an rtol-1e-12 reference)
  const double heat_tolerance = GetParam() == IntegratorMethod::kErk ? 2e-6 : 1e-7;
  EXPECT_NEAR(heat / whole.integrals.heat_load, 1.0, heat_tolerance);
}

// Samples are interpolated, never integrator output times: a flight is the same bit for bit
// whatever is recorded, and the final approach is sampled at its own spacing.
TEST_P(SimulatorTest, RecordingDoesNotChangeTheFlight) {
  const auto model = Model();
  const State x0 = CircularOrbit(*model, 100.0);
  ControlSchedule schedule;
  schedule.start_s = {0.0, 120.0, 300.0};
  schedule.controls = {{0.0, 0.0}, {0.3, 0.0}, {0.2, 150.0}};
  Simulator sim(model, Options());
  const RunResult bare = Fly(sim, 0.0, x0, MakeScheduleLaw(schedule), 1e5);
  ASSERT_EQ(bare.status, SimStatus::kTouchdown);
  TrajectoryRecorder coarse(10.0), dense(0.1), final_approach(10.0, 0.5, 2.0);
  for (TrajectoryRecorder* recorder : {&coarse, &dense, &final_approach}) {
    const RunResult r = Fly(sim, 0.0, x0, MakeScheduleLaw(schedule), 1e5, recorder);
    EXPECT_EQ(r.t_s, bare.t_s);
    EXPECT_EQ(r.x, bare.x);
    EXPECT_EQ(r.integrals.heat_load, bare.integrals.heat_load);
    EXPECT_EQ(r.steps, bare.steps);
    // the last sample is the touchdown itself
    ASSERT_FALSE(recorder->samples().empty());
    EXPECT_EQ(recorder->samples().back().t_s, bare.t_s);
    EXPECT_EQ(recorder->samples().back().x, bare.x);
  }
  // the samples lie on the flight: each one where a flight stopped there would be
  const TrajectorySample& probe = coarse.samples()[5];
  Simulator stop(model, Options());
  stop.Reset(0.0, x0);
  ASSERT_EQ(stop.Advance(schedule.controls[0], probe.t_s), SimStatus::kRunning);
  EXPECT_NEAR(probe.x[0], stop.state()[0], 1e-6);
  EXPECT_NEAR(probe.x[1], stop.state()[1], 1e-9);
  // every 10 s above 2 km, every 0.5 s from the first sample below it
  const auto& fa = final_approach.samples();
  std::size_t below = 0;
  while (below < fa.size() && fa[below].x[0] >= 2.0) ++below;
  ASSERT_LT(below + 3, fa.size());
  for (std::size_t k = 1; k < below; ++k) EXPECT_NEAR(fa[k].t_s - fa[k - 1].t_s, 10.0, 1e-9);
  for (std::size_t k = below + 2; k + 1 < fa.size(); ++k) {
    EXPECT_NEAR(fa[k].t_s - fa[k - 1].t_s, 0.5, 1e-9) << k;
  }
}

TEST_P(SimulatorTest, QuadraturesMatchADenseTrapezoid) {
  Simulator sim(Model(), Options());
  TrajectoryRecorder rec(0.01);
  const RunResult r =
      Fly(sim, 0.0, CircularOrbit(sim.model(), 100.0), MakeConstantLaw({}), 1e5, &rec);
  ASSERT_EQ(r.status, SimStatus::kTouchdown);
  double heat = 0.0, q = 0.0;
  const auto& s = rec.samples();
  for (std::size_t i = 1; i < s.size(); ++i) {
    const double dt = s[i].t_s - s[i - 1].t_s;
    heat += 0.5 * dt * (s[i].point.heating_rate + s[i - 1].point.heating_rate);
    q += 0.5 * dt * (s[i].point.dynamic_pressure_pa + s[i - 1].point.dynamic_pressure_pa);
  }
  EXPECT_NEAR(heat / r.integrals.heat_load, 1.0, 1e-5);
  EXPECT_NEAR(q / r.integrals.dynamic_pressure_pa_s, 1.0, 1e-5);
  EXPECT_EQ(s.back().t_s, r.t_s);  // the exact touchdown point is the last sample
  double peak = 0.0;
  for (const auto& p : s) peak = std::max(peak, p.point.heating_rate);
  EXPECT_NEAR(r.peaks.heating_rate / peak, 1.0, 1e-3);
}

// The peak deceleration of a ballistic fall (alpha 0: drag alone, q cD0 s / (m g0)) and the
// descent peaks (from 600 s on) against dense samples of the same flight.
TEST_P(SimulatorTest, PeakDecelerationAndDescentPeaksMatchDenseSamples) {
  Simulator sim(Model(), Options());
  TrajectoryRecorder rec(0.01);
  const RunResult r =
      Fly(sim, 0.0, CircularOrbit(sim.model(), 100.0), MakeConstantLaw({}), 1e5, &rec);
  ASSERT_EQ(r.status, SimStatus::kTouchdown);
  ASSERT_GT(r.t_s, 1.5 * kDescentPeaksAfterS);  // 954 s: a third of it after 600 s
  const VehicleParams& v = sim.model().vehicle();
  double deceleration = 0.0, heating = 0.0, q = 0.0;
  for (const auto& s : rec.samples()) {
    deceleration = std::max(deceleration, s.point.dynamic_pressure_pa * v.cd0 * v.wetted_area_m2 /
                                              (v.mass_kg * kStandardGravityMs2));
    if (s.t_s < kDescentPeaksAfterS) continue;
    heating = std::max(heating, s.point.heating_rate);
    q = std::max(q, s.point.dynamic_pressure_pa);
  }
  EXPECT_GT(deceleration, 0.1);  // tenths of a g: drag alone from 100 km
  // peaks are taken at the integrator's evaluation points: Dormand-Prince's long steps sample
  // the descent's heating peak within 1.5e-3 of the dense samples
  EXPECT_NEAR(r.peaks.aero_deceleration_g / deceleration, 1.0, 3e-3);
  EXPECT_NEAR(r.peaks.descent_heating_rate / heating, 1.0, 3e-3);
  EXPECT_NEAR(r.peaks.descent_dynamic_pressure_pa / q, 1.0, 3e-3);
  EXPECT_LE(r.peaks.descent_heating_rate, r.peaks.heating_rate);
}

TEST_P(SimulatorTest, ReusedSimulatorRepeatsExactly) {
  Simulator sim(Model(), Options());
  const State x0 = CircularOrbit(sim.model(), 100.0);
  const RunResult a = Fly(sim, 0.0, x0, MakeConstantLaw({0.1, 50.0}), 1e5);
  Fly(sim, 0.0, CircularOrbit(sim.model(), 300.0), MakeConstantLaw({0.2, 0.0}), 500.0);
  const RunResult b = Fly(sim, 0.0, x0, MakeConstantLaw({0.1, 50.0}), 1e5);
  EXPECT_EQ(a.t_s, b.t_s);
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.integrals.heat_load, b.integrals.heat_load);
  EXPECT_EQ(a.rhs_evaluations, b.rhs_evaluations);
}

TEST_P(SimulatorTest, FailuresComeBackAsStatus) {
  IntegratorOptions few = Options();
  few.max_steps = 10;
  Simulator sim(Model(), few);
  const RunResult r = Fly(sim, 0.0, CircularOrbit(sim.model(), 100.0), MakeConstantLaw({}), 1e5);
  EXPECT_EQ(r.status, SimStatus::kStepLimit);
  EXPECT_FALSE(r.message.empty());
  Simulator ok(Model(), Options());
  ok.Reset(0.0, CircularOrbit(ok.model(), 100.0));
  EXPECT_EQ(ok.Advance(Controls{std::nan(""), 0.0}, 10.0), SimStatus::kNonFinite);
  const RunResult normal = Fly(ok, 0.0, CircularOrbit(ok.model(), 100.0), MakeConstantLaw({}), 1e5);
  EXPECT_EQ(normal.status, SimStatus::kTouchdown);
  EXPECT_FALSE(normal.grazing_contact);
  const RunResult limited =
      Fly(ok, 0.0, CircularOrbit(ok.model(), 100.0), MakeConstantLaw({}), 100.0);
  EXPECT_EQ(limited.status, SimStatus::kTimeLimit);
  EXPECT_DOUBLE_EQ(limited.t_s, 100.0);
}

TEST_P(SimulatorTest, SwitchTimesAtRoundingDistanceAreNotIntervals) {
  Simulator sim(Model(), Options());
  ControlSchedule s;
  s.start_s = {0.0, 16999.999999999993, 17000.0};
  s.controls = {{0.2, 0.0}, {0.3, 0.0}, {0.25, 0.0}};
  TrajectoryRecorder rec(10.0);  // a sample falls at 17000 s, a rounding error after a switch
  const RunResult r =
      Fly(sim, 0.0, CircularOrbit(sim.model(), 300.0), MakeScheduleLaw(s), 1e5, &rec);
  EXPECT_EQ(r.status, SimStatus::kTouchdown) << r.message;
}

INSTANTIATE_TEST_SUITE_P(Methods, SimulatorTest,
                         ::testing::Values(IntegratorMethod::kAdams, IntegratorMethod::kErk),
                         [](const ::testing::TestParamInfo<IntegratorMethod>& info) {
                           return ToString(info.param);
                         });

// A rocket far from any mass and air: Titan's gravitational parameter scaled to nothing, the
// density to nothing, the vehicle 10,000 km up moving radially with the thrust along its
// velocity (alpha 0): the speed gained is the rocket equation's Isp g0 ln(m0 / m1), the
// propellant is gone at exactly m_prop Isp g0 / T, and the thrust is zero after it.
std::shared_ptr<const FlightModel> FreeSpace(bool constant_mass) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear, 1e-300);
  Planet planet;
  planet.mu_km3_s2 = 1e-12;
  VehicleParams vehicle;  // 2000 kg with 200 kg of propellant at 230 s
  vehicle.constant_mass = constant_mass;
  return std::make_shared<const FlightModel>(planet, atm, vehicle);
}

TEST_P(SimulatorTest, ConstantThrustFollowsTheRocketEquationAndStopsWhenDry) {
  Simulator sim(FreeSpace(false), Tight());
  const VehicleParams& v = sim.model().vehicle();
  const double thrust_n = 1000.0, c_ms = v.isp_s * 9.80665;
  const double burn_s = v.propellant_kg * c_ms / thrust_n;  // 451.1 s
  const State x0 = {10000.0, 1.0, 0.0};
  sim.Reset(0.0, x0);
  TrajectoryRecorder rec(10.0);
  // halfway through the burn
  ASSERT_EQ(sim.Advance(Controls{0.0, thrust_n}, 0.5 * burn_s, &rec), SimStatus::kRunning);
  const double m_half = v.mass_kg - 0.5 * v.propellant_kg;
  EXPECT_NEAR(sim.mass_kg(), m_half, 1e-9);
  EXPECT_NEAR(1000.0 * (sim.state()[1] - x0[1]), c_ms * std::log(v.mass_kg / m_half), 1e-6);
  EXPECT_TRUE(std::isnan(sim.burnout_time_s()));
  // on past the burnout: the same command, no thrust left
  ASSERT_EQ(sim.Advance(Controls{0.0, thrust_n}, 600.0, &rec), SimStatus::kRunning);
  EXPECT_NEAR(sim.burnout_time_s(), burn_s, 1e-9 * burn_s);
  EXPECT_DOUBLE_EQ(sim.mass_kg(), v.dry_mass_kg());
  EXPECT_DOUBLE_EQ(sim.propellant_left_kg(), 0.0);
  EXPECT_EQ(sim.controls().thrust_n, 0.0);
  const double dv_ms = c_ms * std::log(v.mass_kg / v.dry_mass_kg());  // 237.6 m/s
  EXPECT_NEAR(1000.0 * (sim.state()[1] - x0[1]), dv_ms, 1e-6);
  EXPECT_NEAR(sim.state()[2], 0.0, 1e-15);
  // the coast: every sample after the burnout has no thrust and the dry mass
  for (const TrajectorySample& s : rec.samples()) {
    if (s.t_s > burn_s + 1e-6) {
      EXPECT_EQ(s.u.thrust_n, 0.0) << s.t_s;
      EXPECT_DOUBLE_EQ(s.mass_kg, v.dry_mass_kg()) << s.t_s;
    } else if (s.t_s < burn_s - 1e-6) {
      EXPECT_EQ(s.u.thrust_n, thrust_n) << s.t_s;
      EXPECT_NEAR(s.mass_kg, v.mass_kg - thrust_n * s.t_s / c_ms, 1e-9) << s.t_s;
    }
  }
  // a dry engine stays dry, and Fly reports the burnout
  const RunResult r = Fly(sim, 0.0, x0, MakeConstantLaw(Controls{0.0, thrust_n}), 600.0);
  EXPECT_TRUE(r.ran_dry());
  EXPECT_NEAR(r.burnout_time_s, burn_s, 1e-9 * burn_s);
  EXPECT_NEAR(r.propellant_used_kg, v.propellant_kg, 1e-9);
  // with the chapter's constant mass the same thrust never runs out and gains T t / m
  Simulator free_thrust(FreeSpace(true), Tight());
  const RunResult c = Fly(free_thrust, 0.0, x0, MakeConstantLaw(Controls{0.0, thrust_n}), 600.0);
  EXPECT_FALSE(c.ran_dry());
  EXPECT_EQ(c.mass_kg, 2000.0);
  EXPECT_NEAR(1000.0 * (c.x[1] - x0[1]), thrust_n * 600.0 / 2000.0, 1e-6);
}

// A flight resumed with part of its propellant: the mass must lie within the dry and full mass.
TEST_P(SimulatorTest, ResetTakesTheMassLeftWithinTheVehicle) {
  Simulator sim(FreeSpace(false), Options());
  sim.Reset(0.0, {10000.0, 1.0, 0.0}, 1900.0);
  EXPECT_DOUBLE_EQ(sim.propellant_left_kg(), 100.0);
  EXPECT_THROW(sim.Reset(0.0, {10000.0, 1.0, 0.0}, 1700.0), InputError);
  EXPECT_THROW(sim.Reset(0.0, {10000.0, 1.0, 0.0}, 2100.0), InputError);
}

TEST(SimulatorMethodsTest, BdfAgreesWithAdams) {
  IntegratorOptions bdf;
  bdf.method = IntegratorMethod::kBdf;
  Simulator a(Model(), IntegratorOptions{}), b(Model(), bdf);
  const State x0 = CircularOrbit(a.model(), 100.0);
  const RunResult ra = Fly(a, 0.0, x0, MakeConstantLaw({}), 1e5);
  const RunResult rb = Fly(b, 0.0, x0, MakeConstantLaw({}), 1e5);
  ASSERT_EQ(rb.status, SimStatus::kTouchdown);
  EXPECT_NEAR(ra.t_s, rb.t_s, 1e-4);
  EXPECT_NEAR(ra.vertical_speed_ms(), rb.vertical_speed_ms(), 1e-3);
}

}  // namespace
}  // namespace titanrl
