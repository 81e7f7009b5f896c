#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <memory>

#include "control/guidance.h"
#include "util/enum_table.h"

namespace titanrl {

SpecificForces SpecificForcesOf(const FlightModel& model, const State& x, Controls u,
                                double propellant_burnt_kg) {
  double total_n[2], aero_n[2];
  model.Forces(x.data(), u, total_n, nullptr, nullptr);
  u.thrust_n = 0.0;
  model.Forces(x.data(), u, aero_n, nullptr, nullptr);
  const double v_kms = std::hypot(x[1], x[2]);
  if (!(v_kms > 0.0)) return {};
  const double ur_hat = x[1] / v_kms, ut_hat = x[2] / v_kms;
  const double mass_kg = model.vehicle().mass_kg - propellant_burnt_kg;
  auto frame = [&](double fr, double ft) {
    return SpecificForce{-(fr * ur_hat + ft * ut_hat) / mass_kg,
                         (fr * ut_hat - ft * ur_hat) / mass_kg};
  };
  return {frame(aero_n[0], aero_n[1]), frame(total_n[0] - aero_n[0], total_n[1] - aero_n[1])};
}

namespace {

constexpr double kLeastAirFactor = 0.2, kMostAirFactor = 5.0;

double Norm(const SpecificForce& f) { return std::hypot(f.drag_ms2, f.lift_ms2); }

// The air's factor and the inverse mass factor (sigma, mu) that explain the accelerometer's
// whole reading `total` as sigma `aero` + mu `thrust` (the nominal model's, per its mass);
// false where the two directions are too close to tell apart (under about 6 degrees).
bool SolveAeroAndMass(const SpecificForce& total, const SpecificForce& aero,
                      const SpecificForce& thrust, double* sigma, double* mu) {
  const double det = aero.lift_ms2 * thrust.drag_ms2 - thrust.lift_ms2 * aero.drag_ms2;
  if (!(std::fabs(det) >= 0.1 * Norm(aero) * Norm(thrust)) || det == 0.0) return false;
  *sigma = (total.lift_ms2 * thrust.drag_ms2 - thrust.lift_ms2 * total.drag_ms2) / det;
  *mu = (aero.lift_ms2 * total.drag_ms2 - aero.drag_ms2 * total.lift_ms2) / det;
  return *sigma > 0.0 && *mu > 0.0;
}

}  // namespace

void UpdateEstimate(const GuidanceOptions& options, const FlightModel& nominal,
                    const FlightModel* half_cd0, const SpecificForces& measured, const State& x,
                    Controls u, double dt_s, ModelEstimate* estimate, double propellant_burnt_kg) {
  const double gain = 1.0 - std::exp(-dt_s / options.density_filter_time_s);
  const double least = options.min_measured_acceleration_ms2;
  const SpecificForces predicted = SpecificForcesOf(nominal, x, u, propellant_burnt_kg);
  if (!options.estimate_drag) {
    const double p = Norm(predicted.aero);
    if (p >= least && p > 0.0) {
      estimate->density_factor += gain * (Norm(measured.aero) / p - estimate->density_factor);
    }
    return;
  }
  // the air's factor sigma (density over mass, against the nominal model's) and the drag's
  // part that scales with cD0: the drag is affine in cD0, per unit of the factor it grows by
  // twice what halving takes
  double sigma = estimate->density_factor / estimate->mass_factor;
  const double per_factor_ms2 =
      2.0 * (predicted.aero.drag_ms2 -
             SpecificForcesOf(*half_cd0, x, u, propellant_burnt_kg).aero.drag_ms2);
  SpecificForce air = measured.aero;
  if (options.estimate_mass) {
    const SpecificForce total{measured.aero.drag_ms2 + measured.thrust.drag_ms2,
                              measured.aero.lift_ms2 + measured.thrust.lift_ms2};
    SpecificForce aero = predicted.aero;
    aero.drag_ms2 += (estimate->cd0_factor - 1.0) * per_factor_ms2;
    double sigma_now = 0.0, mu_now = 0.0;
    if (Norm(predicted.thrust) >= least && Norm(aero) >= least &&
        SolveAeroAndMass(total, aero, predicted.thrust, &sigma_now, &mu_now) &&
        sigma_now >= kLeastAirFactor && sigma_now <= kMostAirFactor) {
      sigma += gain * (sigma_now - sigma);
      estimate->mass_factor += gain * (std::clamp(1.0 / mu_now, 0.5, 2.0) - estimate->mass_factor);
      estimate->density_factor = sigma * estimate->mass_factor;
      return;
    }
    // no thrust to weigh the vehicle by: the thrust the mass estimate implies is removed
    const double mu = 1.0 / estimate->mass_factor;
    air = {total.drag_ms2 - mu * predicted.thrust.drag_ms2,
           total.lift_ms2 - mu * predicted.thrust.lift_ms2};
  }
  // every aerodynamic force scales with the density; the lift alone does not depend on cD0
  if (std::fabs(predicted.aero.lift_ms2) < least || predicted.aero.lift_ms2 == 0.0) return;
  // a reading that no atmosphere explains (noise on a small lift; within 0.2-5 of the nominal
  // air every table and scale lies) is not a measurement
  const double sigma_now = air.lift_ms2 / predicted.aero.lift_ms2;
  if (!(sigma_now >= kLeastAirFactor && sigma_now <= kMostAirFactor)) return;
  sigma += gain * (sigma_now - sigma);
  estimate->density_factor = sigma * estimate->mass_factor;
  // cD0 is read only where it makes at least a tenth of the drag: at high alpha it makes a
  // thousandth, and in the hypersonic blend the drag does not scale with the lift's factor.
  // The drag is divided by this instant's factor, not the filtered one, whose lag would read
  // as cD0.
  if (predicted.aero.drag_ms2 >= least && per_factor_ms2 >= 0.1 * predicted.aero.drag_ms2 &&
      sigma_now > 0.0) {
    const double unexplained_ms2 = air.drag_ms2 / sigma_now - predicted.aero.drag_ms2;
    const double factor = std::clamp(1.0 + unexplained_ms2 / per_factor_ms2, 0.2, 5.0);
    estimate->cd0_factor += gain * (factor - estimate->cd0_factor);
  }
}

namespace {
const EnumTable<EstimatorKind> kEstimatorKinds = {{"filter", EstimatorKind::kFilter},
                                                  {"ekf", EstimatorKind::kEkf}};
}  // namespace

EstimatorKind ParseEstimatorKind(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kEstimatorKinds);
}
std::string ToString(EstimatorKind kind) { return EnumName(kind, kEstimatorKinds); }

AeroEkf::AeroEkf(const GuidanceOptions& options) : options_(options) {
  // prior: the air within about +-30 % (one sigma) of the nominal model's, cD0 within 30 %, the
  // mass within 15 %; what is not estimated is known
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> p(p_.data());
  p.setZero();
  p(0, 0) = 0.3 * 0.3;
  p(1, 1) = options.estimate_drag ? 0.3 * 0.3 : 0.0;
  p(2, 2) = options.estimate_drag && options.estimate_mass ? 0.15 * 0.15 : 0.0;
}

std::array<double, 3> AeroEkf::sigmas() const {
  return {std::sqrt(p_[0]), std::sqrt(p_[4]), std::sqrt(p_[8])};
}

void AeroEkf::Update(const FlightModel& nominal, const FlightModel* half_cd0,
                     const SpecificForces& measured, const State& x, Controls u, double dt_s,
                     double propellant_burnt_kg, ModelEstimate* estimate) {
  using Matrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  Eigen::Map<Matrix3> p(p_.data());
  Eigen::Map<Eigen::Vector3d> state(x_.data());
  const bool drag = options_.estimate_drag && half_cd0 != nullptr;
  const bool mass = drag && options_.estimate_mass;
  // the prediction: random walks
  p(0, 0) += options_.density_process_noise_per_s * dt_s;
  const SpecificForces predicted = SpecificForcesOf(nominal, x, u, propellant_burnt_kg);
  const double least = options_.min_measured_acceleration_ms2;
  if (Norm(predicted.aero) < least) return;  // thin air: nothing to read
  const double per_factor_ms2 =
      drag ? 2.0 * (predicted.aero.drag_ms2 -
                    SpecificForcesOf(*half_cd0, x, u, propellant_burnt_kg).aero.drag_ms2)
           : 0.0;
  const double s = state(0), c = state(1), mu = state(2);
  const SpecificForce& a = predicted.aero;
  const SpecificForce& t = predicted.thrust;
  // the reading: the whole accelerometer with the mass estimated, else the air's part after
  // the thrust the mass estimate implies
  Eigen::Vector2d z, h;
  Eigen::Matrix<double, 2, 3> jac;
  if (mass) {
    z << measured.aero.drag_ms2 + measured.thrust.drag_ms2,
        measured.aero.lift_ms2 + measured.thrust.lift_ms2;
    h << s * (a.drag_ms2 + (c - 1.0) * per_factor_ms2) + mu * t.drag_ms2,
        s * a.lift_ms2 + mu * t.lift_ms2;
    jac << a.drag_ms2 + (c - 1.0) * per_factor_ms2, s * per_factor_ms2, t.drag_ms2, a.lift_ms2, 0.0,
        t.lift_ms2;
  } else {
    z << measured.aero.drag_ms2, measured.aero.lift_ms2;
    h << s * (a.drag_ms2 + (c - 1.0) * per_factor_ms2), s * a.lift_ms2;
    jac << a.drag_ms2 + (c - 1.0) * per_factor_ms2, s * per_factor_ms2, 0.0, a.lift_ms2, 0.0, 0.0;
  }
  if (!drag) jac.col(1).setZero();
  if (!mass) jac.col(2).setZero();
  Eigen::Matrix2d r = Eigen::Matrix2d::Zero();
  for (int i = 0; i < 2; ++i) {
    const double sigma =
        options_.accelerometer_noise_relative * std::fabs(z(i)) + options_.accelerometer_noise_ms2;
    r(i, i) = sigma * sigma;
  }
  const Eigen::Vector2d innovation = z - h;
  const Eigen::Matrix2d covariance = jac * p * jac.transpose() + r;
  const Eigen::LDLT<Eigen::Matrix2d> solve(covariance);
  if (solve.info() != Eigen::Success) return;
  if (innovation.dot(solve.solve(innovation)) > 25.0) return;  // beyond 5 sigma: an outlier
  const Eigen::Matrix<double, 3, 2> gain =
      p * jac.transpose() * solve.solve(Eigen::Matrix2d::Identity());
  state += gain * innovation;
  // Joseph form: the covariance stays symmetric and positive
  const Matrix3 i_kh = Matrix3::Identity() - gain * jac;
  p = i_kh * p * i_kh.transpose() + gain * r * gain.transpose();
  state(0) = std::clamp(state(0), kLeastAirFactor, kMostAirFactor);
  state(1) = std::clamp(state(1), 0.2, 5.0);
  state(2) = std::clamp(state(2), 0.5, 2.0);
  estimate->density_factor = state(0) / state(2);
  estimate->cd0_factor = state(1);
  estimate->mass_factor = 1.0 / state(2);
}

std::shared_ptr<const FlightModel> WithDensityProfile(const FlightModel& model,
                                                      const DensityProfile& profile) {
  const Atmosphere& air = model.atmosphere();
  const AtmosphereTable& table = air.table();
  const double top_km = profile.altitude_km;
  const double lowest_km = table.altitude_km().front();
  std::vector<double> nodes = table.altitude_km();
  for (int k = 0; k <= 20; ++k) nodes.push_back(top_km - profile.fade_km * k / 4.0);
  std::sort(nodes.begin(), nodes.end());
  // the factor on the model's density at h
  auto factor = [&](double h) {
    if (h >= top_km || profile.fade_km <= 0.0) return 1.0;
    const double fading = std::exp(-(top_km - h) / profile.fade_km);
    return (1.0 + (profile.factor - 1.0) * fading) / profile.factor;
  };
  std::vector<double> h_km, density, temperature, sound;
  for (double h : nodes) {
    if (h < lowest_km || (!h_km.empty() && h - h_km.back() < 1e-9)) continue;
    const AtmosphereSample s = air.At(h);
    h_km.push_back(h);
    density.push_back(s.density_kgm3 * factor(h));
    temperature.push_back(s.temperature_k);
    sound.push_back(s.speed_of_sound_ms);
  }
  auto shaped = std::make_shared<const AtmosphereTable>(table.name() + " with a density profile",
                                                        h_km, density, temperature, sound);
  return std::make_shared<const FlightModel>(
      model.planet(), std::make_shared<const Atmosphere>(shaped, air.mode()), model.vehicle());
}

}  // namespace titanrl
