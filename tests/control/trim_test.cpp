#include "control/trim.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/simulator.h"

namespace titanrl {
namespace {

std::shared_ptr<const FlightModel> Model(double wetted_area_m2 = 10.0) {
  auto atm = std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear);
  VehicleParams v;
  v.constant_mass = true;  // a trim is a steady state of a constant mass
  v.wetted_area_m2 = wetted_area_m2;
  return std::make_shared<const FlightModel>(Planet{}, atm, v);
}

TEST(TrimTest, MaxLiftToDragMatchesTheClosedForm) {
  // subsonic at 1 km: k = k0, cL = sqrt(cD0 / k0), and lift + T sin(a) = m (g - v^2 / r)
  const auto model = Model();
  const TrimResult t = TrimLevelFlight(*model, 1.0, TrimMethod::kMaxLiftToDrag);
  ASSERT_TRUE(t.converged);
  EXPECT_LT(t.residual_ms2, 1e-12);
  const VehicleParams v;
  const double k0 = 1.0 / (M_PI * v.oswald_efficiency * v.aspect_ratio);
  const double cl = std::sqrt(v.cd0 / k0), cd = 2.0 * v.cd0;
  const double alpha = cl / v.cl_alpha_per_rad;
  EXPECT_NEAR(t.alpha_rad, alpha, 1e-14);
  const double rho = model->atmosphere().At(1.0).density_kgm3;
  const double r_m = (2575.0 + 1.0) * 1000.0, g = 8978.14e9 / (r_m * r_m);
  const double v2 = v.mass_kg * g /
                    (0.5 * rho * v.wetted_area_m2 * (cl + cd * std::tan(alpha)) + v.mass_kg / r_m);
  EXPECT_NEAR(t.speed_ms, std::sqrt(v2), 1e-9);
  EXPECT_NEAR(t.thrust_n, 0.5 * rho * v2 * cd * v.wetted_area_m2 / std::cos(alpha), 1e-8);
}

TEST(TrimTest, AnHourFromTheTrimStaysLevel) {
  const auto model = Model();
  Simulator sim(model, IntegratorOptions{});
  for (double h : {1.0, 100.0}) {
    const TrimResult t = TrimLevelFlight(*model, h, TrimMethod::kMaxLiftToDrag);
    EXPECT_LT(t.residual_ms2, 1e-12) << h;
    const RunResult r = Fly(sim, 0.0, State{h, 0.0, t.speed_ms / 1000.0},
                            MakeConstantLaw({t.alpha_rad, t.thrust_n}), 3600.0);
    EXPECT_EQ(r.status, SimStatus::kTimeLimit);
    EXPECT_LT(std::fabs(r.x[0] - h) * 1000.0, 1.0) << "drift over an hour at " << h << " km";
  }
}

TEST(TrimTest, BookNelderMeadFindsAnEquilibrium) {
  // the book's search with the level-flight script's 20 m^2 wing
  const auto model = Model(20.0);
  const TrimResult t = TrimLevelFlight(*model, 1.0, TrimMethod::kNelderMead);
  EXPECT_LT(t.residual_ms2, 1e-6) << t.message;
  EXPECT_GT(t.speed_ms, 1.0);
  EXPECT_GT(t.thrust_n, 0.0);
  EXPECT_NEAR(t.residual_ms2,
              LevelFlightResidualMs2(*model, 1.0, t.speed_ms, t.alpha_rad, t.thrust_n), 1e-18);
}

}  // namespace
}  // namespace titanrl
