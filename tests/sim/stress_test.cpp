#include "sim/stress.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "sim/dispersions.h"
#include "sim/simulator.h"
#include "util/error.h"

namespace titanrl {
namespace {

std::shared_ptr<const AtmosphereTable> Table() {
  static const auto table =
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007"));
  return table;
}

std::shared_ptr<const FlightModel> Model(DensityPerturbation perturbation = {}, Wind wind = {},
                                         VehicleParams vehicle = {}) {
  auto atm = std::make_shared<const Atmosphere>(Table(), DensityInterpolation::kLogLinear, 1.0,
                                                perturbation);
  return std::make_shared<const FlightModel>(Planet{}, atm, vehicle, wind);
}

std::shared_ptr<const WindProfile> ConstantWind(double w_ms) {
  return std::make_shared<const WindProfile>("constant", std::vector<double>{0.0, 2000.0},
                                             std::vector<double>{w_ms, w_ms});
}

// A 15-degree glide from 300 km under a fixed control, flown in 10 s control steps.
RunResult Glide(Simulator& sim, double alpha_deg = 15.0, double thrust_n = 0.0) {
  return Fly(
      sim, 0.0, CircularOrbit(sim.model(), 300.0),
      [&](double t, const State&) {
        ControlSegment seg;
        seg.controls = {alpha_deg * kDegToRad, thrust_n};
        seg.until_s = t + 10.0;
        return seg;
      },
      1e5);
}

TEST(StressModelsTest, ZeroLevelsFlyTodaysFlightBitForBit) {
  const RunResult plain = [] {
    Simulator sim(Model(), IntegratorOptions{});
    return Glide(sim, 15.0, 50.0);
  }();
  // a zero-amplitude perturbation, a zero wind factor and instantaneous actuators
  Simulator sim(Model(DensityPerturbation(0.0, 10.0, 42), Wind{ConstantWind(30.0), 0.0}),
                IntegratorOptions{});
  sim.SetActuators(ActuatorModel{});
  const RunResult stressed = Glide(sim, 15.0, 50.0);
  EXPECT_EQ(plain.t_s, stressed.t_s);
  EXPECT_EQ(plain.x, stressed.x);
  EXPECT_EQ(plain.mass_kg, stressed.mass_kg);
  EXPECT_EQ(plain.integrals.heat_load, stressed.integrals.heat_load);
  // and a case with no stress draws builds the same model as the plain one
  CaseModels models(Planet{}, DensityInterpolation::kLogLinear, VehicleParams{});
  FlightCase c = NominalCase(AtmosphereOptions{}, VehicleParams{}, 300.0);
  std::mt19937_64 rng(5);
  c.stress = DrawStress(StressLevels{}, rng);
  EXPECT_FALSE(c.stress.active());
  Simulator from_case(models.For(c), IntegratorOptions{});
  const RunResult case_run = Glide(from_case, 15.0, 50.0);
  EXPECT_EQ(plain.t_s, case_run.t_s);
  EXPECT_EQ(plain.x, case_run.x);
}

TEST(StressModelsTest, AConstantWindChangesTheAirRelativeSpeedByExactlyTheWind) {
  const double w_ms = 40.0;
  const auto still = Model();
  const auto windy = Model({}, Wind{ConstantWind(w_ms), 1.0});
  const double x[3] = {60.0, -0.01, 1.2};
  const double xa[3] = {x[0], x[1], x[2] - w_ms / 1000.0};
  const FlightPoint p = windy->Point(x);
  EXPECT_NEAR(p.speed_ms, 1000.0 * std::hypot(x[1], x[2] - 0.04), 1e-9);
  EXPECT_EQ(p.speed_ms, still->Point(xa).speed_ms);
  EXPECT_EQ(p.heating_rate, still->Point(xa).heating_rate);
  // the forces are those of still air at the air-relative velocity; the kinematics are not
  const Controls u{0.2, 100.0};
  double fw[2], fs[2];
  windy->Forces(x, u, fw, nullptr, nullptr);
  still->Forces(xa, u, fs, nullptr, nullptr);
  EXPECT_EQ(fw[0], fs[0]);
  EXPECT_EQ(fw[1], fs[1]);
  double dw[3], ds[3];
  windy->Derivatives(x, u, dw, nullptr, nullptr);
  still->Derivatives(x, u, ds, nullptr, nullptr);
  EXPECT_EQ(dw[0], x[1]);  // h_dot is the ground-relative ur
  EXPECT_NE(dw[2], ds[2]);
  // a tailwind as fast as the vehicle: no air-relative speed, no heating
  const double with_air[3] = {60.0, 0.0, w_ms / 1000.0};
  EXPECT_EQ(windy->Point(with_air).heating_rate, 0.0);
}

TEST(StressModelsTest, HuygensProfileHasItsMeasuredShape) {
  const WindProfile w = WindProfile::HuygensZonal();
  EXPECT_GT(w.At(125.0, 1.0), 100.0);           // over 100 m/s near 125 km
  EXPECT_LT(std::fabs(w.At(80.0, 1.0)), 10.0);  // the slow layer between 60 and 100 km
  EXPECT_LT(w.At(3.0, 1.0), 0.0);               // weakly retrograde below 5 km
  EXPECT_LT(std::fabs(w.At(0.5, 1.0)), 2.0);    // a few m/s near the ground
  EXPECT_DOUBLE_EQ(w.At(125.0, -0.5), -0.5 * w.At(125.0, 1.0));  // a case's factor of any sign
  double slope = 0.0;
  w.At(45.0, 1.0, &slope);
  EXPECT_NEAR(slope, (45.0 - 35.0) / 10.0, 1e-12);
}

TEST(StressModelsTest, JacobianWithWindAndDensityProfileMatchesCentralDifferences) {
  VehicleParams vehicle;
  const auto model =
      Model(DensityPerturbation(0.1, 10.0, 7),
            Wind{std::make_shared<const WindProfile>(WindProfile::HuygensZonal()), -0.8}, vehicle);
  const double points[][3] = {
      {41.3, -0.05, 0.6}, {12.3, 0.01, 0.25}, {0.3, -0.0015, 0.004}, {127.0, -0.02, 1.5}};
  const Controls u{0.4, 300.0};
  const double mass_kg = 1900.0;
  auto rows = [&](const double* x, const Controls& c, double* out) {
    FlightPoint p;
    model->Derivatives(x, mass_kg, c, out, &p, nullptr);
    out[3] = p.heating_rate;
    out[4] = p.dynamic_pressure_pa;
    out[5] = p.stagnation_temperature_k;
  };
  for (const auto& x : points) {
    double jac[6][6];
    ASSERT_TRUE(model->Jacobian(x, mass_kg, u, jac, nullptr));
    const double speed = std::hypot(x[1], x[2]);
    const double steps[3] = {1e-4 * std::min(1.0, x[0]), 1e-5 * speed, 1e-5 * speed};
    for (int c = 0; c < 3; ++c) {
      double xp[3] = {x[0], x[1], x[2]}, xm[3] = {x[0], x[1], x[2]};
      xp[c] += steps[c];
      xm[c] -= steps[c];
      double fp[6], fm[6];
      rows(xp, u, fp);
      rows(xm, u, fm);
      for (int i = 0; i < 6; ++i) {
        const double difference = (fp[i] - fm[i]) / (2.0 * steps[c]);
        EXPECT_NEAR(jac[i][c], difference,
                    1e-5 * std::fabs(difference) + 1e-11 * (std::fabs(fp[i]) + 1e-9) / steps[c])
            << "row " << i << " column " << c << " at h " << x[0] << " km";
      }
    }
  }
}

TEST(StressModelsTest, DensityPerturbationHasItsStatedSigmaAndIsSmooth) {
  // over many profiles, delta at a fixed altitude has mean 0 and the stated sigma, and two
  // altitudes one correlation length apart correlate as exp(-1/2)
  const double sigma = 0.1, length_km = 10.0;
  const int n = 4000;
  double sum = 0.0, sum2 = 0.0, cross = 0.0;
  for (int k = 0; k < n; ++k) {
    const DensityPerturbation p(sigma, length_km, 1000 + k);
    const double a = p.Delta(50.0), b = p.Delta(60.0);
    sum += a;
    sum2 += a * a;
    cross += a * b;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 4.0 * sigma / std::sqrt(n));
  EXPECT_NEAR(sd, sigma, 0.05 * sigma);
  EXPECT_NEAR(cross / n / (sigma * sigma), std::exp(-0.5), 0.05);
  // the same seed, the same profile; the slope is the derivative
  const DensityPerturbation p(sigma, length_km, 3), q(sigma, length_km, 3);
  double slope = 0.0;
  EXPECT_EQ(p.Delta(33.3, &slope), q.Delta(33.3));
  EXPECT_NEAR(slope, (p.Delta(33.3 + 1e-5) - p.Delta(33.3 - 1e-5)) / 2e-5, 1e-8);
  // the atmosphere's density is the table's times exp(delta)
  const Atmosphere plain(Table(), DensityInterpolation::kLogLinear);
  const Atmosphere perturbed(Table(), DensityInterpolation::kLogLinear, 1.0, p);
  EXPECT_NEAR(perturbed.At(33.3).density_kgm3,
              plain.At(33.3).density_kgm3 * std::exp(p.Delta(33.3)),
              1e-15 * plain.At(33.3).density_kgm3);
}

// The flown controls of a simulator sampled every `interval_s` while it holds `command`.
std::vector<TrajectorySample> FlyCommand(Simulator& sim, const Controls& first,
                                         const Controls& command, double duration_s,
                                         double interval_s) {
  sim.Reset(0.0, CircularOrbit(sim.model(), 300.0));
  sim.Advance(first, 1e-9);
  TrajectoryRecorder recorder(interval_s);
  sim.Advance(command, duration_s, &recorder);
  return recorder.samples();
}

IntegratorOptions Tight() {
  IntegratorOptions tight;
  tight.rtol = 1e-12;
  tight.atol_altitude_km = 1e-12;
  tight.atol_speed_kms = 1e-14;
  return tight;
}

TEST(StressModelsTest, LaggedAlphaFollowsAStepAsOneMinusExp) {
  Simulator sim(Model(), Tight());
  ActuatorModel a;
  a.alpha_time_constant_s = 1.0;
  sim.SetActuators(a);
  const double step = 10.0 * kDegToRad;
  for (const TrajectorySample& s : FlyCommand(sim, {0.0, 0.0}, {step, 0.0}, 5.0, 0.25)) {
    EXPECT_NEAR(s.u.alpha_rad, step * -std::expm1(-s.t_s), 1e-12) << "t " << s.t_s;
  }
  // the flight is the one under that alpha(t): a fine staircase of the same curve lands close
  Simulator fine(Model(), Tight());
  fine.Reset(0.0, CircularOrbit(fine.model(), 300.0));
  const double dt = 1e-3;
  for (double t = 0.0; t < 5.0 - 1e-12; t += dt) {
    const double mid = t + 0.5 * dt;
    fine.Advance({step * -std::expm1(-mid), 0.0}, t + dt);
  }
  EXPECT_NEAR(fine.state()[1], sim.state()[1], 1e-9);
  EXPECT_NEAR(fine.state()[0], sim.state()[0], 1e-7);  // a tenth of a millimetre
}

TEST(StressModelsTest, TheRateLimitHolds) {
  Simulator sim(Model(), IntegratorOptions{});
  ActuatorModel a;
  a.alpha_time_constant_s = 1.0;
  a.alpha_rate_limit_rad_s = 10.0 * kDegToRad;
  sim.SetActuators(a);
  const double step = 40.0 * kDegToRad;
  const auto samples = FlyCommand(sim, {0.0, 0.0}, {step, 0.0}, 8.0, 0.05);
  double fastest = 0.0;
  for (std::size_t k = 1; k < samples.size(); ++k) {
    const double rate = (samples[k].u.alpha_rad - samples[k - 1].u.alpha_rad) /
                        (samples[k].t_s - samples[k - 1].t_s);
    fastest = std::max(fastest, rate);
  }
  EXPECT_LE(fastest, 10.0 * kDegToRad * (1.0 + 1e-9));
  // at the limit until 30 deg (3 s), then the lag's exponential
  for (const TrajectorySample& s : samples) {
    const double expected = s.t_s <= 3.0 ? 10.0 * kDegToRad * s.t_s
                                         : step - 10.0 * kDegToRad * std::exp(-(s.t_s - 3.0));
    EXPECT_NEAR(s.u.alpha_rad, expected, 1e-12) << "t " << s.t_s;
  }
}

TEST(StressModelsTest, LaggedThrustBurnsItsIntegralAndRunsDryExactly) {
  VehicleParams vehicle;
  vehicle.propellant_kg = 5.0;
  Simulator sim(Model({}, {}, vehicle), IntegratorOptions{});
  ActuatorModel a;
  a.thrust_time_constant_s = 0.5;
  a.thrust_scale = 1.05;
  sim.SetActuators(a);
  const double thrust_n = 400.0, ve = vehicle.exhaust_speed_ms();
  sim.Reset(0.0, CircularOrbit(sim.model(), 300.0));
  sim.Advance({0.1, thrust_n}, 2.0);
  const double burnt = 1.05 * (thrust_n * 2.0 - thrust_n * 0.5 * -std::expm1(-4.0)) / ve;
  EXPECT_NEAR(vehicle.mass_kg - sim.mass_kg(), burnt, 1e-12 * vehicle.mass_kg);
  EXPECT_NEAR(sim.controls().thrust_n, 1.05 * thrust_n * -std::expm1(-4.0), 1e-9);
  // on until the 5 kg are gone: the burnout time solves the mass equation
  sim.Advance({0.1, thrust_n}, 100.0);
  ASSERT_FALSE(std::isnan(sim.burnout_time_s()));
  const double tb = sim.burnout_time_s();
  const double at_tb = 1.05 * (thrust_n * tb - thrust_n * 0.5 * -std::expm1(-tb / 0.5)) / ve;
  EXPECT_NEAR(at_tb, 5.0, 1e-9);
  EXPECT_EQ(sim.mass_kg(), vehicle.dry_mass_kg());
  EXPECT_EQ(sim.controls().thrust_n, 0.0);
}

TEST(StressModelsTest, SensorNoiseAndBiasHaveTheStatedMeanAndSigma) {
  SensingLevels levels;
  levels.altitude_absolute_m = 2.0;  // sigma 2 m on the altitude in km
  Sensor exact_bias(levels, 11);
  const int n = 20000;
  double sum = 0.0, sum2 = 0.0;
  for (int k = 0; k < n; ++k) {
    const double e = 1000.0 * (exact_bias.Measure(Sensor::kAltitude, 10.0) - 10.0);
    sum += e;
    sum2 += e * e;
  }
  const double mean = sum / n;
  EXPECT_NEAR(mean, 0.0, 4.0 * 2.0 / std::sqrt(n));
  EXPECT_NEAR(std::sqrt(sum2 / n - mean * mean), 2.0, 0.04);
  // a bias per flight of half a sigma: constant within a flight, sigma 1 m across flights
  levels.bias_fraction = 0.5;
  levels.altitude_absolute_m = 2.0;
  double b_sum = 0.0, b_sum2 = 0.0;
  const int flights = 4000;
  for (int f = 0; f < flights; ++f) {
    Sensor s(levels, 100 + f);
    double m = 0.0;
    for (int k = 0; k < 64; ++k) m += 1000.0 * (s.Measure(Sensor::kAltitude, 0.0)) / 64.0;
    b_sum += m;
    b_sum2 += m * m;
  }
  const double b_mean = b_sum / flights;
  // the mean of 64 readings: the bias plus noise of sigma 2 / 8 m
  EXPECT_NEAR(std::sqrt(b_sum2 / flights - b_mean * b_mean), std::hypot(1.0, 0.25), 0.05);
  // relative noise scales with the value
  SensingLevels relative;
  relative.speed_relative = 0.01;
  Sensor r(relative, 3);
  double r2 = 0.0;
  for (int k = 0; k < n; ++k) r2 += std::pow(r.Measure(Sensor::kRadialSpeed, -2.0) + 2.0, 2);
  EXPECT_NEAR(std::sqrt(r2 / n), 0.02, 0.0005);
  // no levels: exact
  Sensor none;
  EXPECT_EQ(none.Measure(Sensor::kAltitude, 12.345), 12.345);
}

TEST(StressModelsTest, LatencyDelaysByTheStatedTime) {
  // the history of a glide at its 1 s steps, read 0.2 s back, against the flight sampled there
  Simulator sim(Model(), IntegratorOptions{});
  TrajectoryRecorder truth(0.2);
  sim.Reset(0.0, CircularOrbit(sim.model(), 300.0));
  StateHistory history;
  history.Push(0.0, sim.state(), sim.mass_kg(), 0.2);
  double worst_h = 0.0, worst_v = 0.0;
  double worst_interpolated = 0.0;
  for (int k = 1; k <= 200; ++k) {
    // every other step the probe catches the state 0.2 s before the step's end exactly
    const bool probed = k % 2 == 0;
    ProbeObserver probe(&truth, k - 0.2);
    TrajectoryObserver* observer = probed ? static_cast<TrajectoryObserver*>(&probe) : &truth;
    sim.Advance({0.25, 0.0}, static_cast<double>(k), observer);
    if (probed) {
      ASSERT_TRUE(probe.caught());
      history.Push(probe.probe_time_s(), probe.state(), probe.mass_kg(), 0.2);
    }
    history.Push(sim.time_s(), sim.state(), sim.mass_kg(), 0.2);
    const StateHistory::Point p = history.At(sim.time_s() - 0.2);
    for (const TrajectorySample& s : truth.samples()) {
      if (std::fabs(s.t_s - (sim.time_s() - 0.2)) > 1e-9) continue;
      const double h = std::fabs(p.x[0] - s.x[0]);
      const double v = std::max(std::fabs(p.x[1] - s.x[1]), std::fabs(p.x[2] - s.x[2]));
      if (probed) {
        // the very sample (the recorder's time is a multiple of 0.2 s, the probe's k - 0.2)
        EXPECT_LT(std::max(h, v), 1e-12) << "t " << s.t_s;
      } else {
        worst_h = std::max(worst_h, h);
        worst_v = std::max(worst_v, v);
        worst_interpolated += 1.0;
      }
    }
  }
  // between step ends 1 s apart: the altitude by Hermite, the speeds linearly
  EXPECT_GT(worst_interpolated, 50.0);
  EXPECT_LT(worst_h, 1e-6);  // a millimetre
  EXPECT_LT(worst_v, 1e-5);  // a centimetre per second
}

TEST(StressModelsTest, DrawsRepeatFromTheSeedAndBadLevelsNameTheField) {
  StressLevels levels;
  levels.wind_scale_max = 1.0;
  levels.density_profile_sigma = 0.1;
  levels.thrust_error = 0.05;
  levels.alpha_time_constant_s = 1.0;
  std::mt19937_64 a(9), b(9);
  const StressCase x = DrawStress(levels, a), y = DrawStress(levels, b);
  EXPECT_EQ(x.wind_scale, y.wind_scale);
  EXPECT_EQ(x.density_profile_seed, y.density_profile_seed);
  EXPECT_EQ(x.actuators.thrust_scale, y.actuators.thrust_scale);
  EXPECT_LE(std::fabs(x.wind_scale), 1.0);
  EXPECT_TRUE(x.active());
  auto message = [](StressLevels l) {
    try {
      Validate(l, "evaluation.wide");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  StressLevels bad;
  bad.density_profile_sigma = -0.1;
  EXPECT_NE(message(bad).find("evaluation.wide.density_profile_sigma = -0.1"), std::string::npos);
  bad = {};
  bad.sensing.altitude_absolute_m = std::nan("");
  EXPECT_NE(message(bad).find("evaluation.wide.altitude_noise_m = nan"), std::string::npos);
  bad = {};
  bad.alpha_rate_limit_deg_s = 10.0;  // a rate limit without the lag
  EXPECT_NE(message(bad).find("evaluation.wide.alpha_time_constant_s = 0"), std::string::npos);
  EXPECT_EQ(message(StressLevels{}), "(accepted)");
}

TEST(StressModelsTest, ACasesModelCarriesItsWindAndDensityProfile) {
  // every contender and the oracle fly CaseModels::For(case): the same model from the same case
  CaseModels models(Planet{}, DensityInterpolation::kLogLinear, VehicleParams{});
  FlightCase c = NominalCase(AtmosphereOptions{}, VehicleParams{}, 300.0);
  StressLevels levels;
  levels.wind_scale_max = 1.0;
  levels.density_profile_sigma = 0.1;
  std::mt19937_64 rng(21);
  c.stress = DrawStress(levels, rng);
  const auto a = models.For(c), b = models.For(c);
  EXPECT_EQ(a->wind().scale, c.stress.wind_scale);
  EXPECT_EQ(a->atmosphere().perturbation().seed(), c.stress.density_profile_seed);
  const double x[3] = {80.0, -0.02, 0.9};
  const Controls u{0.3, 50.0};
  double da[3], db[3];
  a->Derivatives(x, u, da, nullptr, nullptr);
  b->Derivatives(x, u, db, nullptr, nullptr);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(da[i], db[i]);
  // and the stress changes the flight
  const auto plain = models.For(NominalCase(AtmosphereOptions{}, VehicleParams{}, 300.0));
  double dp[3];
  plain->Derivatives(x, u, dp, nullptr, nullptr);
  EXPECT_NE(da[2], dp[2]);
}

}  // namespace
}  // namespace titanrl
