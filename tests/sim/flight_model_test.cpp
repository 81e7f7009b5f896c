#include "sim/flight_model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

namespace titanrl {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::shared_ptr<const Atmosphere> BookAtmosphere(double density_scale = 1.0) {
  return std::make_shared<const Atmosphere>(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
      DensityInterpolation::kLogLinear, density_scale);
}

FlightModel Model(VehicleParams vehicle = {}, double density_scale = 1.0) {
  return FlightModel(Planet{}, BookAtmosphere(density_scale), vehicle);
}

TEST(FlightModelTest, InducedDragFactorIsContinuousAtMachOne) {
  const FlightModel m = Model();
  const double k0 = 1.0 / (kPi * 0.8 * 1.7);
  EXPECT_DOUBLE_EQ(m.InducedDragFactor(0.5), k0);
  EXPECT_NEAR(m.InducedDragFactor(1.0), k0, 1e-15);
  EXPECT_NEAR(m.InducedDragFactor(1.0 + 1e-12), k0, 1e-11);
  EXPECT_NEAR(m.InducedDragFactor(3.0), 0.25 * std::sqrt(9.0 + 16.0 * k0 * k0 * 3.0 - 1.0), 1e-15);
}

TEST(FlightModelTest, VacuumFreeFallIsInverseSquareGravity) {
  const FlightModel m = Model({}, 1e-300);
  const double x[3] = {500.0, 0.0, 0.0};
  double dx[3];
  m.Derivatives(x, Controls{}, dx, nullptr, nullptr);
  const double r = 2575.0 + 500.0;
  EXPECT_EQ(dx[0], 0.0);
  EXPECT_NEAR(dx[1], -8978.14 / (r * r), 1e-18);
  EXPECT_EQ(dx[2], 0.0);
}

TEST(FlightModelTest, LevelFlightLiftIsUpAndDragIsBack) {
  const FlightModel m = Model();
  const double alpha = 0.1;
  const double x[3] = {10.0, 0.0, 0.1};  // 100 m/s horizontal
  double f[2];
  FlightPoint p;
  m.Forces(x, Controls{alpha, 0.0}, f, &p, nullptr);
  const VehicleParams v;
  const double q = 0.5 * p.density_kgm3 * 100.0 * 100.0;
  const double cl = v.cl_alpha_per_rad * alpha;
  const double cd = v.cd0 + m.InducedDragFactor(p.mach) * cl * cl;
  EXPECT_NEAR(f[0], q * cl * v.wetted_area_m2, 1e-9 * std::fabs(f[0]));
  EXPECT_NEAR(f[1], -q * cd * v.wetted_area_m2, 1e-9 * std::fabs(f[1]));
  EXPECT_NEAR(p.dynamic_pressure_pa, q, 1e-12 * q);
  EXPECT_NEAR(p.aero_force_n, q * v.wetted_area_m2 * std::hypot(cl, cd), 1e-9 * p.aero_force_n);
  EXPECT_NEAR(p.heating_rate, std::sqrt(p.density_kgm3) * 1e6, 1e-9 * p.heating_rate);
  const double mach = 100.0 / p.speed_of_sound_ms;
  EXPECT_NEAR(p.stagnation_temperature_k, p.temperature_k * (1.0 + 0.5 * 0.88 * 0.4 * mach * mach),
              1e-9);
}

TEST(FlightModelTest, ThrustIsOnTheBodyAxis) {
  const FlightModel m = Model({}, 1e-300);  // no aerodynamics
  const double alpha = 0.3, thrust = 100.0;
  // level flight: b = (sin a, cos a), equation 15.18
  const double level[3] = {10.0, 0.0, 0.2};
  double f[2];
  m.Forces(level, Controls{alpha, thrust}, f, nullptr, nullptr);
  EXPECT_NEAR(f[0], thrust * std::sin(alpha), 1e-12);
  EXPECT_NEAR(f[1], thrust * std::cos(alpha), 1e-12);
  // descending flight: thrust makes angle alpha with the velocity, rotated nose-up
  const double ur = -0.05, ut = 0.12, v = std::hypot(ur, ut);
  const double diving[3] = {10.0, ur, ut};
  m.Forces(diving, Controls{alpha, thrust}, f, nullptr, nullptr);
  EXPECT_NEAR((f[0] * ur + f[1] * ut) / (thrust * v), std::cos(alpha), 1e-12);
  const double cross = (ut * f[0] - ur * f[1]) / (thrust * v);  // positive = towards "up"
  EXPECT_NEAR(cross, std::sin(alpha), 1e-12);
  // the book's released code rotates the other way: thrust tilts down in level flight
  VehicleParams book;
  book.thrust_direction = ThrustDirection::kBookCode;
  const FlightModel mb = Model(book, 1e-300);
  mb.Forces(level, Controls{alpha, thrust}, f, nullptr, nullptr);
  EXPECT_NEAR(f[0], -thrust * std::sin(alpha), 1e-12);
  EXPECT_NEAR(f[1], thrust * std::cos(alpha), 1e-12);
}

TEST(FlightModelTest, AtRestThereIsNoAerodynamicForce) {
  const FlightModel m = Model();
  const double rest[3] = {0.0, 0.0, 0.0};
  double f[2];
  m.Forces(rest, Controls{0.2, 50.0}, f, nullptr, nullptr);
  EXPECT_NEAR(f[0], 50.0 * std::sin(0.2), 1e-12);
  EXPECT_NEAR(f[1], 50.0 * std::cos(0.2), 1e-12);
}

TEST(FlightModelTest, HypersonicBlendIsNewtonianAtHighMachAndPolarAtLow) {
  VehicleParams hyp;
  hyp.hypersonic.enabled = true;
  const FlightModel on = Model(hyp), off = Model();
  const double alpha = 0.2;
  // subsonic: weight 0.5 (1 + tanh((0.5 - 4) / 0.5)) ~ 1e-6, the polar model holds
  const double slow[3] = {50.0, 0.0, 0.1};
  double f_on[2], f_off[2];
  on.Forces(slow, Controls{alpha, 0.0}, f_on, nullptr, nullptr);
  off.Forces(slow, Controls{alpha, 0.0}, f_off, nullptr, nullptr);
  EXPECT_NEAR(f_on[0] / f_off[0], 1.0, 1e-4);
  // Mach ~ 10: Newtonian lift rho S V^2 sin^2 a cos a (equation 15.9)
  FlightPoint p;
  const double fast[3] = {300.0, 0.0, 2.6};
  on.Forces(fast, Controls{alpha, 0.0}, f_on, &p, nullptr);
  ASSERT_GT(p.mach, 8.0);
  const double lift = p.density_kgm3 * 10.0 * p.speed_ms * p.speed_ms *
                      std::pow(std::sin(alpha), 2) * std::cos(alpha);
  EXPECT_NEAR(f_on[0] / lift, 1.0, 1e-6);
  EXPECT_LT(f_on[1], 0.0);
}

// The exact Jacobian against central differences of Derivatives and the integrands, at
// states between table nodes (where the interpolant is smooth), sub- and supersonic, with both
// thrust directions and both density interpolations.
TEST(FlightModelTest, JacobianMatchesCentralDifferences) {
  struct Case {
    double x[3];
    Controls u;
    ThrustDirection direction;
    DensityInterpolation mode;
  };
  const Case cases[] = {
      {{301.3, -0.002, 1.73},
       {0.3, 250.0},
       ThrustDirection::kBodyAxis,
       DensityInterpolation::kLogLinear},
      {{40.7, -0.05, 0.6},
       {0.7, 400.0},
       ThrustDirection::kBodyAxis,
       DensityInterpolation::kLogLinear},
      {{0.0123, -0.0015, 0.003},
       {0.5, 380.0},
       ThrustDirection::kBodyAxis,
       DensityInterpolation::kLogLinear},
      {{12.3, 0.01, 0.25}, {0.2, 100.0}, ThrustDirection::kBookCode, DensityInterpolation::kLinear},
      {{1502.0, -0.3, 1.2},
       {0.0, 0.0},
       ThrustDirection::kBodyAxis,
       DensityInterpolation::kLogLinear},
  };
  for (const Case& k : cases) {
    VehicleParams vehicle;
    vehicle.thrust_direction = k.direction;
    const FlightModel m(
        Planet{},
        std::make_shared<const Atmosphere>(
            std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
            k.mode),
        vehicle);
    const double mass_kg = 1850.0;  // part of the propellant burnt
    auto rows = [&](const double* x, double mass, const Controls& u, double* out) {
      FlightPoint p;
      m.Derivatives(x, mass, u, out, &p, nullptr);
      out[3] = p.heating_rate;
      out[4] = p.dynamic_pressure_pa;
      out[5] = p.stagnation_temperature_k;
    };
    double jac[6][6];
    ASSERT_TRUE(m.Jacobian(k.x, mass_kg, k.u, jac, nullptr));
    // steps well inside the local scales: altitude, speed, alpha, thrust and mass
    const double speed = std::hypot(k.x[1], k.x[2]);
    const double typical[6] = {
        1e-3 * std::min(1.0, std::max(k.x[0], 1e-3)), 1e-5 * speed, 1e-5 * speed, 1e-4, 1e-2, 1e-2};
    for (int c = 0; c < 6; ++c) {
      double xp[3] = {k.x[0], k.x[1], k.x[2]}, xm[3] = {k.x[0], k.x[1], k.x[2]};
      Controls up = k.u, um = k.u;
      double mp = mass_kg, mm = mass_kg;
      const double step = typical[c];
      if (c < 3) {
        xp[c] += step;
        xm[c] -= step;
      } else if (c == 3) {
        up.alpha_rad += step;
        um.alpha_rad -= step;
      } else if (c == 4) {
        up.thrust_n += step;
        um.thrust_n -= step;
      } else {
        mp += step;
        mm -= step;
      }
      double fp[6], fm[6];
      rows(xp, mp, up, fp);
      rows(xm, mm, um, fm);
      for (int i = 0; i < 6; ++i) {
        const double difference = (fp[i] - fm[i]) / (2.0 * step);
        const double tolerance =
            1e-6 * std::fabs(difference) + 1e-12 * (std::fabs(fp[i]) + 1e-9) / step;
        EXPECT_NEAR(jac[i][c], difference, tolerance)
            << "row " << i << " column " << c << " at h " << k.x[0] << " km";
      }
    }
  }
  VehicleParams hypersonic;
  hypersonic.hypersonic.enabled = true;
  double jac[6][6];
  const double x[3] = {100.0, 0.0, 1.0};
  EXPECT_FALSE(Model(hypersonic).Jacobian(x, 2000.0, Controls{}, jac, nullptr));
}

TEST(FlightModelTest, ValidationNamesTheField) {
  VehicleParams v;
  v.mass_kg = -5.0;
  try {
    Validate(v);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "vehicle.mass_kg = -5: must be in (0, 1e7] kg");
  }
  VehicleParams defaults;
  EXPECT_NO_THROW(Validate(defaults));
  EXPECT_NO_THROW(Validate(Planet{}));
}

}  // namespace
}  // namespace titanrl
