#include "control/optimal_control.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

namespace titanrl {
namespace {

// The vehicle burns its propellant: 1000 kg at 1000 s, so that the guesses' 400 N for
// 17,000 s (690 kg) change the mass by a third and stay within the budget (the forces
// accelerate the dry mass past it, a kink the differences would straddle).
std::shared_ptr<const FlightModel> Model(bool constant_mass = false) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear);
  VehicleParams vehicle;
  vehicle.constant_mass = constant_mass;
  vehicle.propellant_kg = 1000.0;
  vehicle.isp_s = 500.0;
  return std::make_shared<const FlightModel>(Planet{}, atm, vehicle);
}

// Every gradient and Jacobian entry of the exact derivatives against central differences.
// The sensitivities run at rtol 1e-11 with sensitivity error control; the differences run at
// rtol 1e-13 so that integration noise stays far below the difference step. The sensitivities
// use the integrator `method`; the differences always use Adams, whose results at 1e-13 vary
// smoothly with the decisions (Dormand-Prince's touchdown state, interpolated at the root,
// jitters by 4e-5 m/s per radian at the difference step: noise, not a derivative).
void CheckGradients(OptimalControlOptions options,
                    IntegratorMethod method = IntegratorMethod::kAdams,
                    double sensitivity_rtol = 1e-11) {
  IntegratorOptions sens;
  sens.method = method;
  sens.rtol = sensitivity_rtol;
  sens.atol_altitude_km = 1e-12;
  sens.atol_speed_kms = 1e-12;
  IntegratorOptions fine;
  fine.method = IntegratorMethod::kAdams;
  fine.rtol = 1e-13;
  fine.atol_altitude_km = 1e-14;
  fine.atol_speed_kms = 1e-14;
  options.sensitivity_error_control = true;
  OptimalLandingProblem exact(Model(), sens, options), diff(Model(), fine, options);
  const std::vector<double> x = exact.InitialPoint();
  diff.InitialPoint();
  const auto e = exact.Evaluate(x, true);
  ASSERT_TRUE(e.ok) << e.message;
  const int n = exact.num_variables(), m = exact.num_constraints();
  std::vector<double> fd_grad(n);
  std::vector<double> fd_jac(static_cast<std::size_t>(m) * n);
  // central differences with Richardson extrapolation, steps 1e-5 of a typical change: small,
  // since the table nodes and Mach 1 are kinks of the right-hand side (the flow is still
  // differentiable, but a larger step straddles the kinks)
  auto values = [&](const std::vector<double>& xv, std::vector<double>* g) {
    const auto ev = diff.Evaluate(xv, false);
    EXPECT_TRUE(ev.ok) << ev.message;
    *g = ev.g;
    return ev.objective;
  };
  const int first_node = options.transcription == Transcription::kMultipleShooting
                             ? n - 3 * (options.segments - 1)
                             : n;
  for (int j = 0; j < n; ++j) {
    // node states (multiple shooting) and the horizon scale move whole segments smoothly:
    // larger steps, above the integration noise, and one more Richardson level against the
    // larger truncation error (touchdown speeds are strongly nonlinear in the node states)
    const bool smooth = j >= first_node || j == exact.horizon_index();
    const double h = (smooth ? 3e-2 : 1e-5) * exact.typical_step()[j];
    const int levels = smooth ? 3 : 2;
    std::vector<double> d_obj(levels), gp, gm;
    std::vector<std::vector<double>> d_g(levels, std::vector<double>(m));
    for (int level = 0; level < levels; ++level) {
      const double step = h / static_cast<double>(1 << level);
      std::vector<double> xp = x, xm = x;
      xp[j] += step;
      xm[j] -= step;
      const double fp = values(xp, &gp), fm = values(xm, &gm);
      d_obj[level] = (fp - fm) / (2.0 * step);
      for (int i = 0; i < m; ++i) d_g[level][i] = (gp[i] - gm[i]) / (2.0 * step);
    }
    // Richardson: central differences have errors in h^2, h^4, ...
    auto extrapolate = [levels](std::vector<double> d) {
      double factor = 4.0;
      for (int round = 1; round < levels; ++round, factor *= 4.0) {
        for (int k = 0; k + round < levels; ++k) d[k] = (factor * d[k + 1] - d[k]) / (factor - 1.0);
      }
      return d[0];
    };
    fd_grad[j] = extrapolate(d_obj);
    for (int i = 0; i < m; ++i) {
      std::vector<double> column(levels);
      for (int level = 0; level < levels; ++level) column[level] = d_g[level][i];
      fd_jac[i * n + j] = extrapolate(column);
    }
  }
  // an entry counts as significant above 1e-2 of its row's largest entry (and above 1e-6
  // constraint units per unit of the variable): there the relative error must stay below
  // 1e-5. Smaller ("tiny") entries must agree to 1e-5 of the row's largest entry, plus the
  // finite differences' own noise floor of 1e-6 (a micrometre: the root tolerance of contact).
  auto check_row = [&](const std::string& name, const double* exact_row, const double* fd_row) {
    double row_max = 0.0;
    for (int j = 0; j < n; ++j) row_max = std::max(row_max, std::fabs(fd_row[j]));
    for (int j = 0; j < n; ++j) {
      const double err = std::fabs(exact_row[j] - fd_row[j]);
      if (std::fabs(fd_row[j]) > std::max(1e-2 * row_max, 1e-6)) {
        EXPECT_LT(err / std::fabs(fd_row[j]), 1e-5)
            << name << " / x[" << j << "]: exact " << exact_row[j] << " fd " << fd_row[j];
      } else {
        EXPECT_LT(err, 1e-5 * row_max + 1e-6)
            << name << " / x[" << j << "] (tiny): exact " << exact_row[j] << " fd " << fd_row[j];
      }
    }
  };
  check_row("objective", e.gradient.data(), fd_grad.data());
  for (int i = 0; i < m; ++i) {
    check_row(exact.constraint_names()[i], e.jacobian.data() + i * n, fd_jac.data() + i * n);
  }
}

OptimalControlOptions Small() {
  OptimalControlOptions o;
  o.segments = 6;
  return o;
}

TEST(OptimalControlTest, GradientsSingleShootingAlphaThrust) { CheckGradients(Small()); }

// A site: the touchdown's miss row (the downrange integrated with its sensitivities) against
// differences, in both transcriptions.
TEST(OptimalControlTest, GradientsWithASite) {
  OptimalControlOptions o = Small();
  o.target.enabled = true;
  o.target.downrange_km = 900.0;
  CheckGradients(o);
  o.transcription = Transcription::kMultipleShooting;
  CheckGradients(o);
}

// The footprint's costs: the touchdown's downrange, or minus it, with the heat load reported
// beside it; their gradients against finite differences (one transcription each).
TEST(OptimalControlTest, DownrangeCostsAreTheTouchdownsDownrangeWithExactGradients) {
  OptimalControlOptions o = Small();
  OptimalLandingProblem heat(Model(true), IntegratorOptions{}, o);
  const auto h = heat.Evaluate(heat.InitialPoint(), false);
  ASSERT_TRUE(h.ok) << h.message;
  for (const CostKind cost : {CostKind::kMinDownrange, CostKind::kMaxDownrange}) {
    o.cost = cost;
    o.initial_downrange_km = 3.0;
    o.transcription = Transcription::kSingleShooting;
    OptimalLandingProblem p(Model(true), IntegratorOptions{}, o);
    const auto e = p.Evaluate(p.InitialPoint(), false);
    ASSERT_TRUE(e.ok) << e.message;
    const double sign = cost == CostKind::kMinDownrange ? 1.0 : -1.0;
    EXPECT_NEAR(e.cost, sign * (h.downrange_km + 3.0), 1e-9);
    EXPECT_EQ(e.heat_load, h.heat_load);  // the same flight
    EXPECT_EQ(e.heat_load, h.cost);
    if (cost == CostKind::kMaxDownrange) o.transcription = Transcription::kMultipleShooting;
    CheckGradients(o);
  }
  // a downrange cost with a site is refused: the site fixes the downrange
  o.target.enabled = true;
  o.target.downrange_km = 900.0;
  EXPECT_THROW(Validate(o), InputError);
}

TEST(OptimalControlTest, TheSiteIsATerminalConstraintOnTheDownrange) {
  OptimalControlOptions o = Small();
  // constant mass: the guess burns more than a budget would hold, and the problem flies on
  // past a burnout that the simulator would stop the engine at
  OptimalLandingProblem free(Model(true), IntegratorOptions{}, o);
  const auto e = free.Evaluate(free.InitialPoint(), false);
  ASSERT_TRUE(e.ok) << e.message;
  o.target.enabled = true;
  o.target.downrange_km = 123.0;
  o.initial_downrange_km = 7.0;  // a re-plan's start: the ground flown before it counts
  OptimalLandingProblem sited(Model(true), IntegratorOptions{}, o);
  const auto s = sited.Evaluate(sited.InitialPoint(), false);
  ASSERT_TRUE(s.ok) << s.message;
  ASSERT_EQ(sited.num_constraints(), free.num_constraints() + 1);
  int row = -1;
  for (int i = 0; i < sited.num_constraints(); ++i)
    if (sited.constraint_names()[i] == "touchdown_miss_m") row = i;
  ASSERT_GE(row, 0);
  EXPECT_EQ(sited.constraint_lower()[row], -o.target.plan_tolerance_m);
  EXPECT_EQ(sited.constraint_upper()[row], o.target.plan_tolerance_m);
  // the same flight: the miss is its downrange (plus the start's) less the site, in metres
  EXPECT_NEAR(s.downrange_km, e.downrange_km + 7.0, 1e-9);
  EXPECT_NEAR(s.g[row], 1000.0 * (e.downrange_km + 7.0 - 123.0), 1e-6);
  // a simulation of the same controls covers the same ground
  Simulator sim(Model(true), IntegratorOptions{});
  const RunResult run =
      Fly(sim, 0.0, free.initial_state(), MakeScheduleLaw(ScheduleOf(e.segments)), 1e6);
  ASSERT_EQ(run.status, SimStatus::kTouchdown);
  EXPECT_TRUE(e.touchdown);
  EXPECT_NEAR(run.t_s, e.touchdown_time_s, 1e-3);
  EXPECT_NEAR(run.integrals.downrange_km, e.downrange_km, 1e-3);  // a metre
}

// optimal_control.gradients = "finite-difference": forward differences of relative step
// finite_difference_step agree with the exact sensitivities to their own first-order error;
// a variable at its upper bound is differenced backwards, inside the bounds.
TEST(OptimalControlTest, FiniteDifferenceGradientsAgreeWithTheSensitivities) {
  OptimalControlOptions o = Small();
  IntegratorOptions fine;
  fine.rtol = 1e-12;
  fine.atol_altitude_km = 1e-13;
  fine.atol_speed_kms = 1e-13;
  o.sensitivity_error_control = true;
  OptimalLandingProblem exact(Model(), fine, o);
  o.gradients = GradientMethod::kFiniteDifference;
  o.finite_difference_step = 1e-5;
  OptimalLandingProblem diff(Model(), fine, o);
  std::vector<double> x = exact.InitialPoint();
  diff.InitialPoint();
  x[0] = exact.upper()[0];
  const auto e = exact.Evaluate(x, true);
  const auto d = diff.Evaluate(x, true);
  ASSERT_TRUE(e.ok) << e.message;
  ASSERT_TRUE(d.ok) << d.message;
  const int n = exact.num_variables(), m = exact.num_constraints();
  ASSERT_EQ(d.gradient.size(), static_cast<std::size_t>(n));
  auto check_row = [&](const std::string& name, const double* a, const double* b) {
    double row_max = 0.0;
    for (int j = 0; j < n; ++j) row_max = std::max(row_max, std::fabs(a[j]));
    for (int j = 0; j < n; ++j) {
      EXPECT_LT(std::fabs(a[j] - b[j]), 1e-3 * row_max + 1e-6)
          << name << " / x[" << j << "]: exact " << a[j] << " difference " << b[j];
    }
  };
  check_row("objective", e.gradient.data(), d.gradient.data());
  for (int i = 0; i < m; ++i) {
    check_row(exact.constraint_names()[i], e.jacobian.data() + i * n, d.jacobian.data() + i * n);
  }
}

// The segment integrator runs the Simulator's method: the sensitivities are as exact with
// ARKODE's explicit Runge-Kutta pair and with CVODES BDF (Newton on the whole system).
TEST(OptimalControlTest, GradientsSingleShootingAlphaThrustErk) {
  CheckGradients(Small(), IntegratorMethod::kErk);
}

TEST(OptimalControlTest, GradientsSingleShootingAlphaThrustBdf) {
  CheckGradients(Small(), IntegratorMethod::kBdf);
}

TEST(OptimalControlTest, GradientsMultipleShootingAlphaThrustErk) {
  OptimalControlOptions o = Small();
  o.transcription = Transcription::kMultipleShooting;
  CheckGradients(o, IntegratorMethod::kErk);
}

TEST(OptimalControlTest, GradientsSingleShootingAlphaOnly) {
  OptimalControlOptions o = Small();
  o.controls = ControlSet::kAlpha;
  o.bounds.fixed_thrust_n = 0.0;
  o.horizon_s = 14000.0;  // an unpowered 45-degree glide lands after about 15,200 s
  CheckGradients(o);
}

TEST(OptimalControlTest, GradientsMultipleShootingAlphaThrust) {
  OptimalControlOptions o = Small();
  o.transcription = Transcription::kMultipleShooting;
  CheckGradients(o);
}

TEST(OptimalControlTest, GradientsMultipleShootingAlphaOnly) {
  OptimalControlOptions o = Small();
  o.transcription = Transcription::kMultipleShooting;
  o.controls = ControlSet::kAlpha;
  o.bounds.fixed_thrust_n = 0.0;
  o.horizon_s = 14000.0;
  CheckGradients(o);
}

TEST(OptimalControlTest, GradientsFreeHorizonAndMeanCost) {
  OptimalControlOptions o = Small();
  o.free_horizon = true;
  o.cost = CostKind::kMeanDynamicPressure;
  o.touchdown_speed_weight = 0.5;
  CheckGradients(o);
}

// A small book-formulation problem: terminal equalities, alpha only, heating-rate mean.
OptimalControlOptions SmallBook() {
  OptimalControlOptions o;
  o.segments = 8;
  o.terminal = TerminalCondition::kBook;
  o.controls = ControlSet::kAlpha;
  o.bounds.alpha_max_deg = 15.0;
  o.horizon_s = 3000.0;  // the end stays in the air (below ground the model is not smooth)
  o.cost = CostKind::kMeanHeatingRate;
  o.guess_alpha_deg = 5.0;
  return o;
}

TEST(OptimalControlTest, GradientsBookFormulation) { CheckGradients(SmallBook()); }

// The book formulation's flight also ends on the ground (docs/model.md): here inside the grid, so
// the contact segment carries the event-time correction and the later segments have zero
// length (their controls act on nothing). A ballistic entry from 100 km (contact after about
// 950 s, 134 m/s down): a short flight whose end is smooth in the controls. Its sensitivities
// need rtol 1e-13 to agree to 1e-5 (at 1e-11 the first segment's entries are 1.5e-5 off).
TEST(OptimalControlTest, GradientsBookFormulationEndingOnTheGround) {
  OptimalControlOptions o = SmallBook();
  o.initial_altitude_km = 100.0;
  o.guess_alpha_deg = 0.0;
  o.horizon_s = 1700.0;
  o.grid = TimeGrid::kUniform;
  OptimalLandingProblem problem(Model(), IntegratorOptions{}, o);
  const auto e = problem.Evaluate(problem.InitialPoint(), false);
  ASSERT_TRUE(e.ok) << e.message;
  ASSERT_TRUE(e.touchdown);
  int contact = -1;
  for (int k = 0; k < o.segments; ++k) {
    if (e.segments[k].ends == SegmentEnding::kGround && contact < 0) contact = k;
  }
  // the contact lies well inside a middle segment, not at a boundary
  ASSERT_GT(contact, 0);
  ASSERT_LT(contact, o.segments - 1);
  EXPECT_GT(e.segments[contact].duration_s, 0.1 * o.horizon_s / o.segments);
  EXPECT_LT(e.segments[contact].duration_s, 0.9 * o.horizon_s / o.segments);
  EXPECT_EQ(e.segments.back().duration_s, 0.0);
  EXPECT_EQ(e.g[0], 0.0);  // the end of the horizon is on the ground
  CheckGradients(o, IntegratorMethod::kAdams, 1e-13);
}

// The sensitivity runs of a gradient go in parallel from the values run's start states: the
// numbers must not depend on the thread count.
TEST(OptimalControlTest, GradientsDoNotDependOnTheThreadCount) {
  for (Transcription transcription :
       {Transcription::kSingleShooting, Transcription::kMultipleShooting}) {
    OptimalControlOptions one = Small(), three = Small();
    one.transcription = three.transcription = transcription;
    one.threads = 1;
    three.threads = 3;
    OptimalLandingProblem a(Model(), IntegratorOptions{}, one),
        b(Model(), IntegratorOptions{}, three);
    const std::vector<double> x = a.InitialPoint();
    b.InitialPoint();
    const auto ea = a.Evaluate(x, true);
    const auto eb = b.Evaluate(x, true);
    ASSERT_TRUE(ea.ok && eb.ok) << ea.message << eb.message;
    EXPECT_EQ(ea.g, eb.g);
    EXPECT_EQ(ea.gradient, eb.gradient);
    EXPECT_EQ(ea.jacobian, eb.jacobian);
    EXPECT_EQ(a.simulations(), b.simulations());
  }
}

// The step limit holds for a whole segment, whatever the integrator, not per integrator call:
// the integration returns at every altitude minimum, and a wild trial point of the solver that
// skips along the ground must not get a fresh 50,000 steps at each (minutes for one segment).
TEST(OptimalControlTest, SegmentStepLimitHoldsForTheWholeSegment) {
  for (IntegratorMethod method : {IntegratorMethod::kAdams, IntegratorMethod::kErk}) {
    IntegratorOptions limited;
    limited.method = method;
    limited.max_steps = 200;
    SegmentIntegrator integrator(Model(), limited);
    const State orbit = CircularOrbit(integrator.model(), 300.0);
    const Controls u{45.0 * M_PI / 180.0, 400.0};
    const SegmentResult r = integrator.Run(orbit, u, SegmentEnd::kGround, 0.0, 0.0, 1e5, false);
    EXPECT_FALSE(r.ok) << ToString(method);
    EXPECT_NE(r.message.find("more than 200 integrator steps in one segment"), std::string::npos)
        << r.message;
    limited.max_steps = IntegratorOptions{}.max_steps;
    SegmentIntegrator unlimited(Model(), limited);
    const SegmentResult full = unlimited.Run(orbit, u, SegmentEnd::kGround, 0.0, 0.0, 1e5, false);
    EXPECT_TRUE(full.ok) << full.message;
    EXPECT_EQ(full.end, SegmentEnd::kGround) << ToString(method);
  }
}

// Kepler ellipses from 10 km apoapsis in a vacuum whose periapsis lies millimetres below the
// ground dip under and come back, often inside one integrator step: the segment still ends at
// the first crossing (analytic time from Kepler's equation; the altitude minimum makes the
// root search look inside the step, where it also watches h), for a ground end and for the
// book's duration-or-ground end; a segment that starts on the ground does not move.
TEST(OptimalControlTest, SegmentsEndAtTheFirstCrossingOfAGrazingDip) {
  constexpr double kMu = 8978.14, kRadius = 2575.0;
  auto vacuum = std::make_shared<const FlightModel>(
      Planet{},
      std::make_shared<const Atmosphere>(
          std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
          DensityInterpolation::kLogLinear, 1e-300),
      VehicleParams{});
  IntegratorOptions options;
  options.rtol = 1e-11;
  SegmentIntegrator integrator(vacuum, options);
  for (SegmentEnd end : {SegmentEnd::kGround, SegmentEnd::kDurationOrGround}) {
    for (double dip_mm : {1.0, 2.0, 3.0, 5.0, 8.0}) {
      const double ra = kRadius + 10.0, rp = kRadius - dip_mm * 1e-6;
      const double a = 0.5 * (ra + rp), e = (ra - rp) / (ra + rp);
      const double va = std::sqrt(kMu * rp / (a * ra));
      const double big_e = 2.0 * M_PI - std::acos((1.0 - kRadius / a) / e);
      const double t_cross = (big_e - e * std::sin(big_e) - M_PI) / std::sqrt(kMu / (a * a * a));
      for (bool sensitivities : {false, true}) {
        const SegmentResult r = integrator.Run(State{10.0, 0.0, va}, Controls{}, end, 2.0 * t_cross,
                                               0.0, 1e5, sensitivities);
        ASSERT_TRUE(r.ok) << r.message;
        EXPECT_EQ(r.end, SegmentEnd::kGround) << dip_mm << " mm";
        EXPECT_NEAR(r.z[0], 0.0, 1e-9) << dip_mm;
        EXPECT_LT(r.z[1], 0.0) << dip_mm;  // still descending: the first crossing
        EXPECT_NEAR(r.duration_s, t_cross, 1e-7 / std::fabs(r.z[1])) << dip_mm << " mm";
      }
    }
  }
  const SegmentResult still = integrator.Run(State{0.0, -0.01, 0.1}, Controls{},
                                             SegmentEnd::kDurationOrGround, 10.0, 0.0, 1e5, true);
  ASSERT_TRUE(still.ok);
  EXPECT_EQ(still.end, SegmentEnd::kGround);
  EXPECT_EQ(still.duration_s, 0.0);
  EXPECT_EQ(still.z[1], -0.01);
  EXPECT_EQ(still.dz[3][1], 1.0);  // d ur_end / d ur_start
  EXPECT_EQ(still.dz[0][1], 0.0);  // the controls act on nothing
}

// IPOPT relaxes the bounds by 1e-8 while it iterates and projects its final point back: the
// problem must only ever be evaluated inside the bounds, so that the reported point is one
// that was evaluated (1e-8 of a flare control can decide whether the flight lands).
TEST(OptimalControlTest, IpoptEvaluatesOnlyInsideTheBounds) {
  // the default problem as configs/optimal_landing.toml poses it (erk, probing, scaling 1)
  OptimalControlOptions o;
  using Option = OptimalControlOptions::SolverOption;
  o.ipopt_options = {Option{"mu_oracle", Option::Type::kString, "probing", 0.0},
                     Option{"nlp_scaling_max_gradient", Option::Type::kNumber, "1", 1.0}};
  IntegratorOptions erk;
  erk.method = IntegratorMethod::kErk;
  OptimalLandingProblem problem(Model(), erk, o);
  const OptimalControlResult r = SolveOptimalLanding(problem, nullptr);
  EXPECT_EQ(ToString(r.status), "success");
  EXPECT_EQ(problem.largest_bound_excess(), 0.0);  // 1e-8 without the clamp (measured)
  // the test means something: the run ends with variables on their bounds
  int on_bounds = 0;
  for (int i = 0; i < problem.num_variables(); ++i) {
    const double v = r.final_point.x[i];
    on_bounds +=
        std::fabs(v - problem.lower()[i]) < 1e-7 || std::fabs(v - problem.upper()[i]) < 1e-7;
  }
  EXPECT_GT(on_bounds, 0);
}

// A warm start takes an earlier run's point only when it has this problem's shape, and then
// as it was: the same decision vector, the same objective scale.
TEST(OptimalControlTest, WarmStartPointNeedsTheProblemsShape) {
  OptimalControlOptions o = Small();
  OptimalLandingProblem cold(Model(), IntegratorOptions{}, o);
  const std::vector<double> x = cold.InitialPoint();
  SolverPoint point;
  point.x = x;
  for (double& v : point.x) v *= 0.9;  // inside the bounds, and not the guess
  point.cost_reference = 2.0 * cold.cost_reference();
  point.peak_reference = 1.0;
  OptimalLandingProblem warm(Model(), IntegratorOptions{}, o);
  ASSERT_TRUE(warm.SetWarmStartPoint(point));
  EXPECT_EQ(warm.InitialPoint(), point.x);
  EXPECT_EQ(warm.cost_reference(), point.cost_reference);
  SolverPoint short_point = point;
  short_point.x.pop_back();
  EXPECT_FALSE(
      OptimalLandingProblem(Model(), IntegratorOptions{}, o).SetWarmStartPoint(short_point));
  SolverPoint bad_multipliers = point;
  bad_multipliers.lower_bound_multipliers.assign(x.size(), 0.0);  // the others missing
  EXPECT_FALSE(
      OptimalLandingProblem(Model(), IntegratorOptions{}, o).SetWarmStartPoint(bad_multipliers));
}

// A zero-length segment hands its start to the next one: the replay flies the later controls.
TEST(OptimalControlTest, ScheduleSkipsZeroLengthSegments) {
  std::vector<SolutionSegment> segments(3);
  segments[0] = {0.0, 100.0, Controls{0.1, 0.0}, SegmentEnding::kTime};
  segments[1] = {100.0, 0.0, Controls{0.2, 100.0}, SegmentEnding::kFlareAltitude};
  segments[2] = {100.0, 5.0, Controls{0.7, 400.0}, SegmentEnding::kGround};
  const ControlSchedule s = ScheduleOf(segments);
  ASSERT_EQ(s.start_s.size(), 2u);
  EXPECT_EQ(s.start_s[1], 100.0);
  EXPECT_EQ(s.controls[1].alpha_rad, 0.7);
  EXPECT_EQ(s.controls[1].thrust_n, 400.0);
}

// A run that ends without success reports the least violation it reached (the point of it
// when that is not the last iterate): never more than the initial guess's.
TEST(OptimalControlTest, UnsuccessfulRunReportsTheLeastViolationReached) {
  OptimalControlOptions o = SmallBook();
  o.max_iterations = 25;
  OptimalLandingProblem problem(Model(), IntegratorOptions{}, o);
  const std::vector<double> x0 = problem.InitialPoint();
  const double initial_violation = problem.MaxViolation(problem.Evaluate(x0, false).g);
  const OptimalControlResult r = SolveOptimalLanding(problem, nullptr);
  EXPECT_FALSE(r.success);
  EXPECT_GT(r.max_violation, o.constraint_tolerance);
  EXPECT_LE(r.max_violation, initial_violation);
  if (r.best_evaluated_point) {
    EXPECT_NE(r.message.find("least constraint violation"), std::string::npos) << r.message;
  }
}

// A wall budget stops IPOPT at an iteration's end, before its iteration limit, with status
// max_wall_time and the best point it evaluated (a cold start of the default problem needs
// about 114 iterations and 20 s here).
TEST(OptimalControlTest, WallBudgetStopsTheSolveWithItsOwnStatus) {
  OptimalControlOptions o;
  o.max_wall_s = 0.5;
  OptimalLandingProblem problem(Model(), IntegratorOptions{}, o);
  const OptimalControlResult r = SolveOptimalLanding(problem, nullptr);
  EXPECT_EQ(ToString(r.status), "max_wall_time") << r.message;
  EXPECT_FALSE(r.success);
  EXPECT_LT(r.iterations, o.max_iterations);
  EXPECT_NE(r.message.find("max_wall_s"), std::string::npos) << r.message;
}

TEST(OptimalControlTest, ExponentialGridMatchesTheBook) {
  const std::vector<double> w = GridWeights(TimeGrid::kExponential, 5, 4.0);
  double sum = 0.0;
  for (double v : w) sum += v;
  EXPECT_NEAR(sum, 1.0, 1e-15);
  EXPECT_NEAR(w[4] / w[0], std::exp(-4.0), 1e-14);
  EXPECT_NEAR(w[1] / w[0], std::exp(-1.0), 1e-14);
}

TEST(OptimalControlTest, BadOptionsNameTheField) {
  auto error = [](OptimalControlOptions o) {
    try {
      Validate(o);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  OptimalControlOptions o;
  o.segments = 0;
  EXPECT_EQ(error(o).rfind("optimal_control.segments = 0: must be in [2, 500]", 0), 0u) << error(o);
  o = {};
  o.bounds.alpha_min_deg = 30.0;
  o.bounds.alpha_max_deg = 10.0;
  EXPECT_NE(error(o).find("optimal_control.alpha_min_deg = 30: must be <= alpha_max_deg"),
            std::string::npos);
  o = {};
  o.horizon_s = -5.0;
  EXPECT_EQ(error(o), "optimal_control.horizon_s = -5: must be finite and > 0");
  o = {};
  o.bounds.thrust_min_n = 500.0;
  EXPECT_NE(error(o).find("optimal_control.thrust_min_n = 500: must be <= thrust_max_n"),
            std::string::npos);
  o = {};
  o.threads = 0;
  EXPECT_EQ(error(o), "optimal_control.threads = 0: must be in [1, 64]");
  o = {};
  o.target.enabled = true;
  o.target.downrange_km = NAN;
  EXPECT_EQ(error(o), "target.downrange_km = nan: must be in [0, 1e5] km");
  o.target.downrange_km = 500.0;
  o.target.tolerance_m = -1.0;
  EXPECT_EQ(error(o), "target.tolerance_m = -1: must be in (0, 1e7] m");
  o.target.tolerance_m = 5.0;
  EXPECT_EQ(error(o).rfind("target.plan_tolerance_m = 10: must be > 0 m and at most", 0), 0u)
      << error(o);
  o.target.tolerance_m = 250.0;
  o.terminal = TerminalCondition::kBook;
  EXPECT_NE(error(o).find("target.enabled = true: needs optimal_control.terminal"),
            std::string::npos)
      << error(o);
  o = {};
  o.initial_downrange_km = -1.0;
  EXPECT_EQ(error(o), "optimal_control.initial_downrange_km = -1: must be finite and >= 0");
  EXPECT_THROW(ParseCostKind("fuel", "optimal_control.cost"), InputError);
  try {
    ParseCostKind("fuel", "optimal_control.cost");
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("optimal_control.cost = \"fuel\": must be one of"),
              std::string::npos);
  }
  EXPECT_NO_THROW(Validate(OptimalControlOptions{}));
}

}  // namespace
}  // namespace titanrl
