// The evaluation layer without flights: seeded cases, aggregates of known vectors, success by
// dispersion, the worst flights and the contender selection.

#include <gtest/gtest.h>

#include <cmath>

#include "eval/cases.h"
#include "eval/evaluator.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "eval/metrics.h"
#include "util/error.h"

namespace titanrl {
namespace {

FlightCase Nominal() { return NominalCase(AtmosphereOptions{}, VehicleParams{}, 300.0); }

FlightRecord Flight(Contender contender, long index, FlightOutcome outcome, bool success,
                    double vertical_ms, double heat_load) {
  FlightRecord f;
  f.contender = contender;
  f.flight_case.scenario = index == 0 ? Scenario::kNominal : Scenario::kDispersed;
  f.flight_case.index = index;
  f.outcome = outcome;
  f.success = success;
  f.touchdown_vertical_ms = vertical_ms;
  f.touchdown_speed_ms = vertical_ms;
  f.heat_load = heat_load;
  return f;
}

TEST(EvaluationCasesTest, NominalFirstThenSeededDrawsThatRepeat) {
  const DispersionOptions dispersions;
  const auto a = MakeCases(Nominal(), dispersions, true, 40, 7);
  const auto b = MakeCases(Nominal(), dispersions, true, 40, 7);
  ASSERT_EQ(a.size(), 41u);
  EXPECT_EQ(a[0].scenario, Scenario::kNominal);
  EXPECT_EQ(a[0].index, 0);
  EXPECT_EQ(a[0].atmosphere_table, "justus_braun_2007");
  EXPECT_EQ(a[0].mass_kg, 2000.0);
  EXPECT_EQ(a[0].initial_altitude_km, 300.0);
  for (std::size_t k = 1; k < a.size(); ++k) {
    EXPECT_EQ(a[k].scenario, Scenario::kDispersed);
    EXPECT_EQ(a[k].index, static_cast<long>(k));
    EXPECT_EQ(a[k].atmosphere_table, b[k].atmosphere_table);
    EXPECT_EQ(a[k].density_scale, b[k].density_scale);
    EXPECT_EQ(a[k].mass_kg, b[k].mass_kg);
    EXPECT_EQ(a[k].cd0, b[k].cd0);
    EXPECT_EQ(a[k].initial_altitude_km, b[k].initial_altitude_km);
    EXPECT_EQ(a[k].along_track_scale, b[k].along_track_scale);
  }
  // the first cases of a longer run are the cases of a shorter one; the nominal case draws nothing
  const auto shorter = MakeCases(Nominal(), dispersions, false, 10, 7);
  ASSERT_EQ(shorter.size(), 10u);
  for (std::size_t k = 0; k < shorter.size(); ++k) EXPECT_EQ(shorter[k].mass_kg, a[k + 1].mass_kg);
  // another seed, other cases
  const auto other = MakeCases(Nominal(), dispersions, false, 10, 8);
  int same = 0;
  for (std::size_t k = 0; k < other.size(); ++k) same += other[k].mass_kg == shorter[k].mass_kg;
  EXPECT_EQ(same, 0);
}

TEST(EvaluationMetricsTest, AggregateOfAKnownVector) {
  // five dispersed policy flights: heat loads 1..5; three touch down (one hard), two do not
  std::vector<FlightRecord> flights = {
      Flight(Contender::kPolicy, 1, FlightOutcome::kTouchdown, true, 1.0, 1.0),
      Flight(Contender::kPolicy, 2, FlightOutcome::kTouchdown, true, 1.4, 2.0),
      Flight(Contender::kPolicy, 3, FlightOutcome::kTouchdown, false, 4.0, 3.0),
      Flight(Contender::kPolicy, 4, FlightOutcome::kOutOfBounds, false, -400.0, 4.0),
      Flight(Contender::kPolicy, 5, FlightOutcome::kStepLimit, false, 90.0, 5.0),
      Flight(Contender::kBaseline, 0, FlightOutcome::kTouchdown, true, 0.5, 7.0)};
  const nlohmann::json a = Aggregate(flights);
  const nlohmann::json& p = a["dispersed"]["policy"];
  EXPECT_EQ(p["flights"], 5);
  EXPECT_EQ(p["touchdowns"], 3);
  EXPECT_EQ(p["successes"], 2);
  EXPECT_DOUBLE_EQ(p["success_rate"].get<double>(), 0.4);
  EXPECT_EQ(p["outcomes"]["touchdown_soft"], 2);
  EXPECT_EQ(p["outcomes"]["touchdown_hard"], 1);
  EXPECT_EQ(p["outcomes"]["out_of_bounds"], 1);
  EXPECT_EQ(p["outcomes"]["step_limit"], 1);
  // heat load over all five: mean 3, sample std sqrt(2.5), median 3, p5 = 1 + 0.05 * 4 * 1
  const nlohmann::json& heat = p["metrics"]["heat_load"];
  EXPECT_DOUBLE_EQ(heat["mean"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(heat["std"].get<double>(), std::sqrt(2.5));
  EXPECT_DOUBLE_EQ(heat["p50"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(heat["p5"].get<double>(), 1.2);
  EXPECT_DOUBLE_EQ(heat["p95"].get<double>(), 4.8);
  EXPECT_EQ(heat["flights"], 5);
  // touchdown speeds over the three touchdowns only: 1, 1.4, 4
  const nlohmann::json& sink = p["metrics"]["touchdown_vertical_ms"];
  EXPECT_EQ(sink["flights"], 3);
  EXPECT_DOUBLE_EQ(sink["mean"].get<double>(), 6.4 / 3.0);
  EXPECT_DOUBLE_EQ(sink["p50"].get<double>(), 1.4);
  // the nominal baseline is its own group
  EXPECT_EQ(a["nominal"]["baseline"]["flights"], 1);
  EXPECT_EQ(a["nominal"]["baseline"]["metrics"]["heat_load"]["std"], 0.0);
  // a group without touchdowns has null touchdown statistics
  const nlohmann::json none =
      Aggregate({Flight(Contender::kPolicy, 1, FlightOutcome::kOutOfBounds, false, -400.0, 1.0)});
  EXPECT_TRUE(none["dispersed"]["policy"]["metrics"]["touchdown_vertical_ms"]["mean"].is_null());
  EXPECT_EQ(none["dispersed"]["policy"]["metrics"]["touchdown_vertical_ms"]["flights"], 0);
  EXPECT_TRUE(std::isnan(
      Statistic(none["dispersed"]["policy"]["metrics"]["touchdown_vertical_ms"], "mean")));
}

TEST(EvaluationMetricsTest, WilsonIntervalsOfKnownCounts) {
  // p = 1/2 of 4: centre 0.5, half-width z sqrt(1/16 + z^2/64) / (1 + z^2/4)
  const double z = 1.959963984540054;
  const auto [low, high] = WilsonInterval(2, 4);
  const double half = z * std::sqrt(0.25 / 4 + z * z / 64.0) / (1.0 + z * z / 4.0);
  EXPECT_NEAR(low, 0.5 - half, 1e-9);
  EXPECT_NEAR(high, 0.5 + half, 1e-9);
  const auto [none_low, none_high] = WilsonInterval(0, 0);
  EXPECT_EQ(none_low, 0.0);
  EXPECT_EQ(none_high, 1.0);
}

TEST(EvaluationMetricsTest, DispersionBreakdownCountsPerTableAndTercile) {
  std::vector<FlightRecord> flights;
  const char* tables[] = {"yelle1997_min", "yelle1997_avg", "yelle1997_max"};
  for (long k = 1; k <= 9; ++k) {
    // successes: the max table always, the min table never, the avg table once
    const bool success = k % 3 == 0 || k == 2;
    FlightRecord f = Flight(Contender::kPolicy, k, FlightOutcome::kTouchdown, success, 1.0, 1.0);
    f.flight_case.atmosphere_table = tables[(k - 1) % 3];
    f.flight_case.density_scale = 0.9 + 0.02 * k;
    f.flight_case.mass_kg = 2000.0 + k;
    f.flight_case.cd0 = 0.006;
    flights.push_back(f);
  }
  flights.push_back(Flight(Contender::kPolicy, 0, FlightOutcome::kTouchdown, false, 9.0,
                           1.0));  // nominal: not counted
  const nlohmann::json b = DispersionBreakdown(flights)["policy"];
  const nlohmann::json& by_table = b["atmosphere_table"];
  ASSERT_EQ(by_table.size(), 3u);
  EXPECT_EQ(by_table[0]["group"], "yelle1997_min");
  EXPECT_EQ(by_table[0]["flights"], 3);
  EXPECT_EQ(by_table[0]["successes"], 0);
  EXPECT_EQ(by_table[1]["group"], "yelle1997_avg");
  EXPECT_EQ(by_table[1]["successes"], 1);
  EXPECT_EQ(by_table[2]["group"], "yelle1997_max");
  EXPECT_EQ(by_table[2]["successes"], 3);
  // density-scale terciles of 9 distinct values: 3 flights each
  ASSERT_EQ(b["density_scale"].size(), 3u);
  const long successes[] = {2, 1, 1};  // cases 1-3: 2 and 3; 4-6: 6; 7-9: 9
  for (int t = 0; t < 3; ++t) {
    EXPECT_EQ(b["density_scale"][t]["flights"], 3);
    EXPECT_EQ(b["density_scale"][t]["successes"], successes[t]);
  }
  EXPECT_NEAR(b["density_scale"][0]["low"].get<double>(), 0.92, 1e-12);
  EXPECT_NEAR(b["density_scale"][2]["high"].get<double>(), 1.08, 1e-12);
}

TEST(EvaluationMetricsTest, WorstFlightsAreThoseInTheAirThenTheHardestTouchdowns) {
  const std::vector<FlightRecord> flights = {
      Flight(Contender::kPolicy, 1, FlightOutcome::kTouchdown, false, 2.0, 1.0),
      Flight(Contender::kPolicy, 2, FlightOutcome::kTouchdown, false, 8.0, 1.0),
      Flight(Contender::kPolicy, 3, FlightOutcome::kOutOfBounds, false, -400.0, 1.0),
      Flight(Contender::kPolicy, 4, FlightOutcome::kTouchdown, true, 1.0, 1.0),
      Flight(Contender::kPolicy, 5, FlightOutcome::kTouchdown, false, 5.0, 1.0)};
  const nlohmann::json w = WorstFlights(flights, 3)["policy"];
  ASSERT_EQ(w.size(), 3u);
  EXPECT_EQ(w[0]["case"], 3);
  EXPECT_EQ(w[1]["case"], 2);
  EXPECT_EQ(w[2]["case"], 5);
  EXPECT_FALSE(w[0].contains("touchdown_vertical_ms"));
}

// A speed beside its limit shows which side it lies on.
TEST(EvaluationReportTest, NumbersBesideALimitShowTheirSide) {
  EXPECT_EQ(FixedBeside(2.99996, 3.0, 3), "2.99996");
  EXPECT_EQ(FixedBeside(3.0004, 3.0, 3), "3.0004");
  EXPECT_EQ(FixedBeside(2.99999999, 3.0, 3), "2.99999999");
  EXPECT_EQ(FixedBeside(3.0, 3.0, 3), "3.000");        // on the limit: as it is
  EXPECT_EQ(FixedBeside(2.37, 3.0, 3), "2.370");       // far from it: three digits
  EXPECT_EQ(FixedBeside(1.49996, 1.5, 3), "1.49996");  // 1.500 would hide a soft landing
  EXPECT_EQ(FixedBeside(NAN, 3.0, 3), "n/a");
}

// The 3-sigma ellipse of a known covariance: (+-1, 0) and (0, +-2) have variances 2/3 and 8/3
// (n - 1 = 3) and no correlation, so its semi-axes are 3 sqrt(2/3) along x and 3 sqrt(8/3)
// along y, about the mean (0, 0).
TEST(EvaluationReportTest, CovarianceEllipseOfAKnownCovariance) {
  const PlotSeries e = CovarianceEllipse({1.0, -1.0, 0.0, 0.0}, {0.0, 0.0, 2.0, -2.0}, 3.0);
  ASSERT_GT(e.x.size(), 8u);
  double x_max = 0.0, y_max = 0.0;
  for (std::size_t k = 0; k < e.x.size(); ++k) {
    x_max = std::max(x_max, std::fabs(e.x[k]));
    y_max = std::max(y_max, std::fabs(e.y[k]));
    // every point lies on the ellipse (x / a)^2 + (y / b)^2 = 1
    const double a = 3.0 * std::sqrt(2.0 / 3.0), b = 3.0 * std::sqrt(8.0 / 3.0);
    EXPECT_NEAR(std::pow(e.x[k] / a, 2) + std::pow(e.y[k] / b, 2), 1.0, 1e-12);
  }
  EXPECT_NEAR(x_max, 3.0 * std::sqrt(2.0 / 3.0), 1e-3);
  EXPECT_NEAR(y_max, 3.0 * std::sqrt(8.0 / 3.0), 1e-12);
  EXPECT_NEAR(e.x.front(), e.x.back(), 1e-12);  // closed
  EXPECT_NEAR(e.y.front(), e.y.back(), 1e-12);
}

TEST(EvaluationSelectionTest, ContendersByNameAndThePolicyNeedsItsFile) {
  const ContenderSelection s = SelectContenders({"policy", "open_loop"}, true, false);
  EXPECT_TRUE(s.policy);
  EXPECT_TRUE(s.open_loop);
  EXPECT_FALSE(s.replanning);
  EXPECT_FALSE(s.oracle);
  EXPECT_TRUE(SelectContenders({"replanning"}, false, true).oracle);
  EXPECT_THROW(SelectContenders({"policy"}, false, false), InputError);
  EXPECT_THROW(SelectContenders({"pilot"}, true, false), InputError);
}

}  // namespace
}  // namespace titanrl
