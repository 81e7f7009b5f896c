#pragma once
// Closed-loop optimal guidance: the landing problem re-solved along the flight from the true
// state with the guidance's own model, warm-started from the plan it replaces, and its controls
// flown until the next re-plan point (a time interval high up, then a list of altitudes).
// Optionally the guidance's model carries a density scale estimated from the measured
// aerodynamic acceleration, as predictor-corrector entry guidance does.

#include <array>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "control/optimal_control.h"

namespace titanrl {

/// A solved landing problem: the options it was solved with and its result.
struct LandingPlan {
  OptimalControlOptions options;
  IntegratorOptions integrator;  ///< the problem's integrator (re-plans use it too)
  OptimalControlResult result;
  /// where its gridded segments end (the approach's start) on the model it was solved with,
  /// m; NaN where not known
  double grid_end_altitude_m = std::numeric_limits<double>::quiet_NaN();
};

/// What remains of `plan` from time t_s and state x [h km, ur km/s, ut km/s]: the problem's
/// options (start, the remaining gridded durations, the approach and the flare) and how many
/// gridded segments have passed. A gridded segment with less than `min_remaining_s` left is
/// counted as passed. Returns false when the flight is past the approach (nothing to re-plan)
/// or the plan is not a touchdown plan.
bool RemainingProblem(const LandingPlan& plan, double t_s, const State& x, double planet_radius_km,
                      OptimalControlOptions* options, int* dropped, double min_remaining_s = 1.0);

/// Warm-starts `problem` (what remains of `plan` after `dropped` gridded segments) from the
/// plan's solver point shifted to the new start, else from its remaining controls; returns
/// whether the point (with its multipliers, when it has them) was used.
bool WarmStartFromPlan(OptimalLandingProblem& problem, const OptimalControlResult& plan,
                       int dropped);

/// The factor (at most 1, at least `min_factor`) by which what remains of the grid in `options`
/// shrinks so that it ends where the plan's controls, flown from (t_s, x) on `model`, fall to
/// the altitude where the plan's grid ends (plan.grid_end_altitude_m: its approach starts as
/// high as planned); where that is not known, so that it leaves time for the plan's approach
/// and flare before the controls reach the ground. 1 when the controls stay above that
/// altitude (or aloft) through the grid.
double FittedGridFactor(const std::shared_ptr<const FlightModel>& model, const LandingPlan& plan,
                        int dropped, double t_s, const State& x,
                        const OptimalControlOptions& options, double min_factor);

/// Solves what remains of `plan` from (t_s, x) with `model`, warm-started from the plan's own
/// point shifted to the new start; the new plan is in *replanned. With `fit_grid` the remaining
/// grid first shrinks by FittedGridFactor (at least to 0.2 of itself). Where the shifted plan
/// no longer reaches the ground on `model` and the problem's constant guess does, the solve
/// starts from the guess. Returns false when there is nothing to re-plan (RemainingProblem);
/// the solver's verdict is in replanned->result. Preparing the solve (fitting the grid, trying
/// the starting points) counts against the plan's wall budget (optimal_control.max_wall_s) and
/// in the result's wall time. The new plan's grid_end_altitude_m is its own where it lands
/// within its limits on `model`, else the previous plan's.
/// The plan burns at most propellant_left_kg (what the vehicle has left: the re-plan starts
/// from `model`'s dry mass plus it; ignored with constant mass). With a site (the plan's
/// options.target) the re-plan lands there from `downrange_km`, the ground distance flown so
/// far.
bool Replan(const std::shared_ptr<const FlightModel>& model, const LandingPlan& plan, double t_s,
            const State& x, double propellant_left_kg, LandingPlan* replanned,
            bool fit_grid = false, double downrange_km = 0.0);
/// The mass at the start of `options`' problem on `model` (optimal_control.initial_mass_kg, 0:
/// the full mass).
double StartMassKg(const FlightModel& model, const OptimalControlOptions& options);

/// How long a re-plan of `plan` simulates its approach and its flare, each (s): `min_s`, or
/// three times the plan's own approach and flare where that is longer (the guidance's model is
/// not so far off that a re-plan's approach grows more), never more than `limit_s`.
double ReplanApproachCap(const LandingPlan& plan, double min_s, double limit_s);

/// Which solves SolveCaseOptimum runs.
enum class CaseSolves {
  kAll,          ///< the plain solve and, where the grid is fitted, the fitted one: the better
  kFittedFirst,  ///< the fitted-grid solve where there is one; the plain solve where it fails
};

/// The optimum of `reference`'s problem from x0 [h km, ur km/s, ut km/s] at t = 0 on `model` (a
/// case's own model, its dispersions known). The plain solve is warm-started from the
/// reference's point, and cold from the constant guess where that fails short of its budget;
/// where the reference's controls would reach the ground before its grid ends, the problem is
/// also solved on the grid shrunk to fit (FittedGridFactor, at least 0.2 of it), warm-started
/// from the reference. `solves` says which of them run; of two, the better (a success, then a
/// flyable point within the constraint tolerance, then the lower cost). Solver errors are a result
/// with status kError. `max_wall_s` 0: no wall limit. `solved_options`, when given, receives the
/// options of the problem the result solves (its grid), so that the result and they make a
/// LandingPlan to re-plan from.
OptimalControlResult SolveCaseOptimum(const std::shared_ptr<const FlightModel>& model,
                                      const LandingPlan& reference, const State& x0,
                                      int max_iterations, double max_wall_s,
                                      CaseSolves solves = CaseSolves::kAll,
                                      OptimalControlOptions* solved_options = nullptr);

/// Which re-plans the guidance flies. A re-plan that stops at its budget reports the best point
/// it evaluated (ipopt_driver.cpp: the feasible point of least cost, else the least violation;
/// the shifted previous plan is among the points considered).
enum class ReplanAdoption {
  kConverged,  ///< only a converged solve; otherwise the previous plan flies on
  kFeasible,   ///< also a point that lands within the (tightened) limits on the guidance's model
  kImproved,   ///< any touchdown point with less violation than the previous plan from here
};
ReplanAdoption ParseReplanAdoption(const std::string& text, const std::string& field);
std::string ToString(ReplanAdoption v);

/// Whether `rule` accepts the solve `r`; `tolerance` is its problem's constraint tolerance.
bool Adopts(ReplanAdoption rule, const OptimalControlResult& r, double tolerance);

/// How the guidance turns accelerometer readings into its estimate.
enum class EstimatorKind {
  kFilter,  ///< each reading solved for the factors, then a first-order filter (UpdateEstimate)
  kEkf,     ///< an extended Kalman filter over the factors with a covariance (AeroEkf)
};
EstimatorKind ParseEstimatorKind(const std::string& text, const std::string& field);
std::string ToString(EstimatorKind kind);

/// The [guidance] section: the re-planning contender of `titanrl evaluate`.
struct GuidanceOptions {
  double replan_interval_s = 1000.0;  ///< time between re-plans above the highest altitude below
  /// re-plans when the altitude falls through each of these (m, descending)
  std::vector<double> replan_altitudes_m = {20000, 10000, 5000, 2000, 1000, 500, 200, 100, 50, 20};
  /// estimate the density scale from the measured aerodynamic acceleration before each re-plan
  /// (the defaults of the estimate are the setting that measured best over dispersed cases:
  /// BENCHMARKS.md; without it the guidance re-plans on the nominal atmosphere)
  bool estimate_density = true;
  /// with estimate_density: compare the measured lift and drag apart, the density factor from
  /// the lift and a factor on the zero-lift drag coefficient from the drag the lift leaves
  /// unexplained (otherwise: the density factor from the acceleration's magnitude)
  bool estimate_drag = true;
  /// with estimate_drag: read the accelerometer whole, the thrust's acceleration included (its
  /// force is the commanded one). While the engine thrusts, the reading's two components give
  /// the air's factor and the vehicle's mass together (cD0's factor held); without thrust the
  /// mass estimate is held and the thrust it implies is removed from the reading
  bool estimate_mass = true;
  /// Lead the plan by the actuators' lag: with an alpha time constant tau (a design value the
  /// guidance knows; the per-flight thrust error it does not), fly the plan's controls of
  /// t + tau and enter the flare tau early (at the altitude the sink rate reaches tau later).
  /// Without lags nothing changes.
  bool actuator_lead = true;
  /// with estimate_density: 0, the density factor measured at the current altitude holds at
  /// every altitude below it; else it fades back to the nominal density over this scale below
  /// (the ratio of the Yelle tables to the nominal one at 200 km says little about it at 20 km)
  double density_fade_km = 100.0;
  /// time constant of the estimate's first-order filter: over dt it moves by
  /// (1 - exp(-dt / this)) of the way to the measured / predicted acceleration ratio
  double density_filter_time_s = 20.0;
  /// aerodynamic accelerations below this (m/s^2) are not measured (thin air high up)
  double min_measured_acceleration_ms2 = 1e-3;
  /// filter (UpdateEstimate) or ekf (AeroEkf)
  EstimatorKind estimator = EstimatorKind::kEkf;
  /// the ekf's accelerometer model: 1-sigma noise relative to the reading plus absolute
  double accelerometer_noise_relative = 0.02;
  double accelerometer_noise_ms2 = 1e-3;
  /// the ekf's random walk of the air's factor: its variance grows by this per second
  double density_process_noise_per_s = 1e-4;
  int max_iterations = 200;  ///< IPOPT iterations of a re-plan
  /// wall-clock budget of a re-plan (s): the guidance's compute budget; 0: none (max_iterations
  /// alone, so that guided flights repeat exactly)
  double max_replan_s = 0.14;
  ReplanAdoption adopt = ReplanAdoption::kImproved;
  /// The guidance plans to touchdown limits this much inside the success limits (m/s, both
  /// speeds), so that its model's errors over the last re-planned stretch leave room
  double touchdown_margin_ms = 0.2;
  /// Re-plans may scale what remains of the time grid (optimal_control.free_horizon, within
  /// its horizon_scale_min..max of the plan's grid): a thinner atmosphere comes down sooner
  bool free_horizon = false;
  /// A re-plan simulates its approach and its flare for at most this long each (s), or three
  /// times the previous plan's approach and flare where that is longer (ReplanApproachCap): an
  /// approach that cruises above its flare altitude on the guidance's model (thrust and lift
  /// can hold the vehicle up) ends there short of the ground, a violation the solver works
  /// on, instead of after optimal_control.max_approach_s of cruise in every evaluation. Plans
  /// in dense air fly approaches of minutes: 60 s cost them heat (BENCHMARKS.md)
  double max_approach_s = 1000.0;
  /// Before a re-plan, shrink what remains of the grid when the previous plan's controls, flown
  /// from the true state on the guidance's model, would reach the ground before it ends
  bool fit_grid = true;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("replan_interval_s", &replan_interval_s);
    a("replan_altitudes_m", &replan_altitudes_m);
    a("estimate_density", &estimate_density);
    a("estimate_drag", &estimate_drag);
    a("estimate_mass", &estimate_mass);
    a("actuator_lead", &actuator_lead);
    a("density_fade_km", &density_fade_km);
    a("density_filter_time_s", &density_filter_time_s);
    a("min_measured_acceleration_ms2", &min_measured_acceleration_ms2);
    a("estimator", &estimator, ParseEstimatorKind);
    a("accelerometer_noise_relative", &accelerometer_noise_relative);
    a("accelerometer_noise_ms2", &accelerometer_noise_ms2);
    a("density_process_noise_per_s", &density_process_noise_per_s);
    a("max_iterations", &max_iterations);
    a("max_replan_s", &max_replan_s);
    a("adopt", &adopt, ParseReplanAdoption);
    a("touchdown_margin_ms", &touchdown_margin_ms);
    a("free_horizon", &free_horizon);
    a("fit_grid", &fit_grid);
    a("max_approach_s", &max_approach_s);
  }
};
void Validate(const GuidanceOptions& options);
/// Whether the margin leaves positive touchdown limits inside `limits`.
bool TouchdownMarginFits(const GuidanceOptions& options, const TouchdownLimits& limits);

/// One re-plan of a guided flight.
struct ReplanRecord {
  double t_s = 0.0;
  double altitude_m = 0.0;
  double density_scale = 1.0;  ///< the guidance model's density factor at this re-plan
  double cd0_scale = 1.0;      ///< the guidance model's factor on cD0 at this re-plan
  double mass_scale = 1.0;     ///< the guidance model's factor on the mass at this re-plan
  SolveStatus status = SolveStatus::kError;  ///< the solver's status
  bool converged = false;                    ///< the solver succeeded
  bool touchdown = false;  ///< the new plan ends on the ground on the guidance's model
  bool adopted = false;    ///< the new plan replaced the previous one (see ReplanAdoption)
  double violation = 0.0;  ///< the new plan's largest constraint violation on the guidance model
  /// the same of the point the re-plan started from: the previous plan flown from here, or
  /// the problem's constant guess where that plan no longer reaches the ground (Replan)
  double initial_violation = 0.0;
  int iterations = 0;
  double wall_time_s = 0.0;
  double planned_cost = 0.0;  ///< the re-plan's remaining cost
};

/// A flight under re-planning guidance.
struct GuidedFlight {
  RunResult run;
  std::vector<ReplanRecord> replans;
  double density_scale = 1.0;  ///< the final estimate (1 without estimation)
  double cd0_scale = 1.0;      ///< the final estimate of the cD0 factor (1 without it)
  double mass_scale = 1.0;     ///< the final estimate of the mass factor (1 without it)
  double thrust_impulse_ns = 0.0;
  double alpha_variation_rad = 0.0;
  long control_changes = 0;
};

/// What the guidance estimates of the world: factors on its nominal model's density,
/// zero-lift drag coefficient and mass (all 1: the nominal model).
struct ModelEstimate {
  double density_factor = 1.0;
  double cd0_factor = 1.0;
  double mass_factor = 1.0;
};

/// The guidance's model of the world for an estimate.
using GuidanceModel = std::function<std::shared_ptr<const FlightModel>(const ModelEstimate&)>;

/// A specific force (m/s^2) in the velocity's frame: drag against the velocity, lift normal to
/// it (positive for positive alpha).
struct SpecificForce {
  double drag_ms2 = 0.0;
  double lift_ms2 = 0.0;
};

/// The specific forces at (x, u) on `model`, per its mass: the air's and the thrust's. An
/// accelerometer on the vehicle reads their sum; with the commanded thrust removed, the air's.
struct SpecificForces {
  SpecificForce aero, thrust;
};
/// The vehicle's mass is `model`'s full mass less propellant_burnt_kg.
SpecificForces SpecificForcesOf(const FlightModel& model, const State& x, Controls u,
                                double propellant_burnt_kg = 0.0);

/// One step of the guidance's estimate over dt_s from the specific forces `measured` at (x, u)
/// (GuidanceOptions: what is estimated, the filter's time constant, the smallest acceleration
/// measured). `nominal` is the guidance's model at the nominal estimate and `half_cd0` the same
/// with half its cD0 (the drag's part that scales with cD0; read with estimate_drag only).
/// The cD0 factor stays within 0.2..5 and the mass factor within 0.5..2. The predictions are
/// for the nominal vehicle less the propellant burnt so far (propellant_burnt_kg, known).
void UpdateEstimate(const GuidanceOptions& options, const FlightModel& nominal,
                    const FlightModel* half_cd0, const SpecificForces& measured, const State& x,
                    Controls u, double dt_s, ModelEstimate* estimate,
                    double propellant_burnt_kg = 0.0);

/// The guidance's estimate as an extended Kalman filter (GuidanceOptions::estimator = "ekf"):
/// the state is the air's factor s (density over mass, against the nominal model's), cD0's
/// factor c and the inverse mass factor mu, and the accelerometer reads
///   z = s (A + (c - 1) D_c e_drag) + mu T
/// (A the nominal model's aerodynamic specific force, D_c the drag per unit of cD0's factor,
/// T the commanded thrust's specific force, all at the measured state and the nominal vehicle
/// less the propellant burnt). The factors follow random walks (density_process_noise per
/// second on s, whose density varies along the descent; cD0 and the mass are constants), the
/// reading has the noise of the guidance's accelerometer model (relative plus absolute), and a
/// reading whose innovation lies beyond 5 sigma is discarded. What estimate_drag and
/// estimate_mass leave out is held at 1. The linear algebra is Eigen's.
class AeroEkf {
 public:
  explicit AeroEkf(const GuidanceOptions& options);
  /// One reading after dt_s; updates *estimate (density = s / mu, mass = 1 / mu, cD0 = c).
  void Update(const FlightModel& nominal, const FlightModel* half_cd0,
              const SpecificForces& measured, const State& x, Controls u, double dt_s,
              double propellant_burnt_kg, ModelEstimate* estimate);
  /// The standard deviations of (s, c, mu).
  std::array<double, 3> sigmas() const;

 private:
  const GuidanceOptions& options_;
  std::array<double, 3> x_{1.0, 1.0, 1.0};
  std::array<double, 9> p_{};  // row-major covariance (Eigen maps it)
};

/// How the guidance's model departs below the altitude where its density factor was measured.
struct DensityProfile {
  double altitude_km = 0.0;  ///< where the factor was measured; the model is unchanged above
  double factor = 1.0;       ///< the model's density factor
  /// 0: the factor holds at every altitude below; else it fades back towards the nominal
  /// density, to 1 + (factor - 1) exp(-(altitude_km - h) / fade_km)
  double fade_km = 0.0;
};

/// `model` (its density already scaled by profile.factor) with the profile applied below
/// profile.altitude_km: a new table whose nodes are the model's plus 21 every fade_km / 4 below
/// it, so that the model is unchanged above the altitude.
std::shared_ptr<const FlightModel> WithDensityProfile(const FlightModel& model,
                                                      const DensityProfile& profile);

/// Flies from (t0_s, x0) on the simulator's (true) model and actuators under re-planning
/// guidance, starting with a re-plan of `reference` (the baseline plan). Stops at touchdown,
/// t_end_s or an integrator failure. With a `sensor` the guidance reads what it measures (the
/// state its latency ago with noise and bias, the accelerometer likewise) instead of the
/// true state, and knows the thrust it commands, not the thrust produced.
GuidedFlight FlyGuided(Simulator& sim, double t0_s, const State& x0,
                       const GuidanceModel& guidance_model, const LandingPlan& reference,
                       const GuidanceOptions& options, double t_end_s,
                       TrajectoryObserver* observer = nullptr, Sensor* sensor = nullptr);

}  // namespace titanrl
