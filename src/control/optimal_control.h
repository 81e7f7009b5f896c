#pragma once
// Optimal landing trajectories (chapter 15.6) by direct shooting: piecewise-constant controls
// on a time grid, solved with IPOPT (or NLopt SLSQP as a cross-check) using exact first
// derivatives from per-segment CVODES sensitivities chained through the segment maps.
//
// Two terminal formulations:
//  - touchdown (default): the flight ends at ground contact, with inequality limits on the
//    touchdown speeds; optionally the last two segments are an approach that ends when the
//    altitude falls to a decision variable (the flare altitude) and a flare held to contact,
//    which tames the sensitivity of a metre-scale flare after hours of flight;
//  - book: the end of a fixed horizon must be the ground at zero speed (three equalities), as
//    the chapter poses it; with bounded alpha and thrust below the weight it is infeasible and
//    the solver must say so.
// Two transcriptions share the segment code: single shooting (controls only) and multiple
// shooting (node states as decisions, continuity as equality constraints).

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "control/segment_sensitivity.h"
#include "sim/landing_site.h"
#include "sim/simulator.h"

namespace titanrl {

enum class TimeGrid { kUniform, kLinear, kExponential };
enum class CostKind {
  kHeatLoad,
  kMeanHeatingRate,
  kMeanDynamicPressure,
  kMeanStagnationTemperature,
  kPeakHeatingRate,
  kMinDownrange,  ///< the touchdown's downrange (km): the footprint's near end
  kMaxDownrange,  ///< minus the touchdown's downrange (km): the footprint's far end
};
enum class TerminalCondition { kTouchdown, kBook };
enum class Transcription { kSingleShooting, kMultipleShooting };
enum class NlpSolver { kIpopt, kSlsqp };
enum class GradientMethod { kExact, kFiniteDifference };

TimeGrid ParseTimeGrid(const std::string& text, const std::string& field);
CostKind ParseCostKind(const std::string& text, const std::string& field);
TerminalCondition ParseTerminalCondition(const std::string& text, const std::string& field);
Transcription ParseTranscription(const std::string& text, const std::string& field);
NlpSolver ParseNlpSolver(const std::string& text, const std::string& field);
GradientMethod ParseGradientMethod(const std::string& text, const std::string& field);
std::string ToString(TimeGrid v);
std::string ToString(CostKind v);
std::string ToString(TerminalCondition v);
std::string ToString(Transcription v);
std::string ToString(NlpSolver v);
std::string ToString(GradientMethod v);

/// The [optimal_control] section.
struct OptimalControlOptions {
  double initial_altitude_km = 300.0;  ///< circular orbit at the start (without initial_state)
  /// A start anywhere instead: [r km, ur km/s, ut km/s] (radius, radial and tangential
  /// speed); empty: the circular orbit at initial_altitude_km
  std::vector<double> initial_state;
  double start_time_s = 0.0;  ///< the time of the start (segment times count from it)
  /// The mass at the start (kg; 0: the vehicle's full mass, vehicle.mass_kg): a re-plan passes
  /// the mass it has left, and the plan burns at most the propellant above the dry mass.
  double initial_mass_kg = 0.0;
  /// The plan keeps at least this much propellant (kg) at touchdown: a flight that samples the
  /// plan's controls on another grid (the policy's environment steps, a guidance cycle) burns
  /// up to a step's thrust more at each switch, and a plan that empties the tank exactly then
  /// runs dry short of the ground
  double propellant_reserve_kg = 5.0;
  /// The gridded segments' durations (s), one per segment before the approach and flare (all
  /// segments in the book formulation); empty: horizon_s spread by `grid`. A re-plan passes
  /// what remains of its plan here.
  std::vector<double> grid_durations_s;
  int segments = 20;  ///< control segments N
  ControlSet controls = ControlSet::kAlphaThrust;
  ControlBounds bounds;  ///< the control box; fixed_thrust_n when controls = "alpha"
  TimeGrid grid = TimeGrid::kExponential;
  double grid_factor = 4.0;    ///< exponential grid: dt_k ~ exp(-f k / (n - 1))
  double horizon_s = 17000.0;  ///< length of the time grid
  bool free_horizon = false;   ///< a scale factor on the grid is a decision variable
  double horizon_scale_min = 0.5;
  double horizon_scale_max = 1.5;
  CostKind cost = CostKind::kHeatLoad;
  double touchdown_speed_weight = 0.0;  ///< adds w ((vz/vz_max)^2 + (vx/vx_max)^2)
  TerminalCondition terminal = TerminalCondition::kTouchdown;
  TouchdownLimits touchdown;  ///< the touchdown constraints
  double clearance_m = 0.1;   ///< every altitude minimum before touchdown at least this high
  bool flare = true;          ///< last two segments: approach to a flare altitude, then flare
  double flare_altitude_min_m = 0.2;
  double flare_altitude_max_m = 10.0;
  double flare_altitude_guess_m = 3.0;
  double guess_alpha_deg = 45.0;  ///< initial guess: constant controls
  double guess_thrust_n = 400.0;
  double guess_approach_alpha_deg = 20.0;  ///< guess for the approach segment (flare only)
  double guess_flare_alpha_deg = 45.0;     ///< guess for the flare segment (flare only)
  std::string warm_start;  ///< solution.json of an earlier run (replaces the constant guess)
  Transcription transcription = Transcription::kSingleShooting;
  NlpSolver solver = NlpSolver::kIpopt;
  GradientMethod gradients = GradientMethod::kExact;
  double tolerance = 1e-6;  ///< IPOPT tol (scaled optimality)
  /// NLopt SLSQP stops when an iteration changes the objective by less than this, relative.
  /// A criterion of another kind than IPOPT's: at 1e-6 SLSQP stopped after 5 iterations
  /// 7e-5 above the optimum; at 1e-10 it converges (BENCHMARKS.md).
  double slsqp_ftol_rel = 1e-10;
  /// The solver sees inequality limits tightened by this much (m, m/s). Two reasons, both
  /// measured: IPOPT judges feasibility on gradient-scaled constraints, and the touchdown
  /// speeds (gradients near 1e4) otherwise end up to 6e-5 m/s outside the user's limits; and
  /// a replay of the solution by the simulator or the evaluator integrates with other steps,
  /// whose touchdown speeds differ by up to 2.3e-4 m/s. 0.5 mm/s keeps the replays inside.
  double constraint_margin = 5e-4;
  double constraint_tolerance = 1e-6;  ///< IPOPT constr_viol_tol (constraint units below)
  int max_iterations = 500;
  /// Wall-clock budget of an IPOPT solve (s; 0: none): it stops at the end of the iteration
  /// after which another one as long would end past it
  double max_wall_s = 0.0;
  double lbfgs_initial_hessian = 1000.0;  ///< IPOPT limited_memory_init_val
  /// The landing site ([target]; not one of this section's keys): when enabled, the touchdown
  /// must lie within target.plan_tolerance_m of it (a terminal constraint)
  LandingSite target;
  /// The ground distance already flown at the start (km): a re-plan's site is measured from
  /// the flight's start, not from the re-plan's
  double initial_downrange_km = 0.0;
  /// Further IPOPT options ([optimal_control.ipopt] table): name -> value as text; integers,
  /// reals and strings are passed as such. Unknown names are rejected by IPOPT at start.
  struct SolverOption {
    std::string name;
    enum class Type { kInteger, kNumber, kString } type;
    std::string text;
    double number;
  };
  std::vector<SolverOption> ipopt_options;
  /// Include the sensitivities in the integrator's error test: derivatives accurate to ~1e-7
  /// instead of ~1e-5 at 1.7x the cost of a gradient, and IPOPT then converges in fewer
  /// iterations (measured on the default problem: 120 instead of 235, BENCHMARKS.md).
  bool sensitivity_error_control = true;
  double max_approach_s = 100000.0;  ///< cap on the approach (or the final segment without flare)
  double max_flare_s = 100000.0;     ///< cap on the flare
  double finite_difference_step = 1e-7;  ///< relative forward-difference step
  /// Threads for the sensitivity runs of a gradient: the segments are integrated in parallel
  /// from the start states of the values run (results do not depend on the count).
  int threads = 2;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("initial_altitude_km", &initial_altitude_km);
    a.Clamped("segments", &segments, -1, 100000);
    a("controls", &controls, ParseControlSet);
    a("initial_state", &initial_state);
    a("start_time_s", &start_time_s);
    a("initial_downrange_km", &initial_downrange_km);
    a("initial_mass_kg", &initial_mass_kg);
    a("propellant_reserve_kg", &propellant_reserve_kg);
    a("grid_durations_s", &grid_durations_s);
    a("alpha_min_deg", &bounds.alpha_min_deg);
    a("alpha_max_deg", &bounds.alpha_max_deg);
    a("thrust_min_n", &bounds.thrust_min_n);
    a("thrust_max_n", &bounds.thrust_max_n);
    a("fixed_thrust_n", &bounds.fixed_thrust_n);
    a("grid", &grid, ParseTimeGrid);
    a("grid_factor", &grid_factor);
    a("horizon_s", &horizon_s);
    a("free_horizon", &free_horizon);
    a("horizon_scale_min", &horizon_scale_min);
    a("horizon_scale_max", &horizon_scale_max);
    a("cost", &cost, ParseCostKind);
    a("touchdown_speed_weight", &touchdown_speed_weight);
    a("terminal", &terminal, ParseTerminalCondition);
    a("max_vertical_speed_ms", &touchdown.max_vertical_speed_ms);
    a("max_horizontal_speed_ms", &touchdown.max_horizontal_speed_ms);
    a("clearance_m", &clearance_m);
    a("flare", &flare);
    a("flare_altitude_min_m", &flare_altitude_min_m);
    a("flare_altitude_max_m", &flare_altitude_max_m);
    a("flare_altitude_guess_m", &flare_altitude_guess_m);
    a("guess_alpha_deg", &guess_alpha_deg);
    a("guess_thrust_n", &guess_thrust_n);
    a("guess_approach_alpha_deg", &guess_approach_alpha_deg);
    a("guess_flare_alpha_deg", &guess_flare_alpha_deg);
    a("warm_start", &warm_start);
    a("transcription", &transcription, ParseTranscription);
    a("solver", &solver, ParseNlpSolver);
    a("gradients", &gradients, ParseGradientMethod);
    a("tolerance", &tolerance);
    a("slsqp_ftol_rel", &slsqp_ftol_rel);
    a("constraint_tolerance", &constraint_tolerance);
    a("constraint_margin", &constraint_margin);
    a.Clamped("max_iterations", &max_iterations, -1, 1000000);
    a("lbfgs_initial_hessian", &lbfgs_initial_hessian);
    a("sensitivity_error_control", &sensitivity_error_control);
    a("max_approach_s", &max_approach_s);
    a("max_flare_s", &max_flare_s);
    a("finite_difference_step", &finite_difference_step);
    a("threads", &threads);
    a("max_wall_s", &max_wall_s);
  }
};
void Validate(const OptimalControlOptions& options);

/// One iteration of the solver's table.
struct IterationRecord {
  int iteration = 0;
  double objective = 0.0;
  double violation = 0.0;
  double step = 0.0;
};

/// A realized control segment of a solution.
/// How a segment of a solution ends: after its duration, at the flare altitude, or on the ground.
enum class SegmentEnding { kTime, kFlareAltitude, kGround };
SegmentEnding ParseSegmentEnding(const std::string& text, const std::string& field);
std::string ToString(SegmentEnding ending);  ///< "time", "flare_altitude", "ground"

struct SolutionSegment {
  double start_s = 0.0;
  double duration_s = 0.0;
  Controls controls;
  SegmentEnding ends = SegmentEnding::kTime;
};

/// Where a solver run ended, in the problem's own variables: the decision vector with the
/// scales of its objective and peak variable, and (IPOPT) the multipliers of the constraints
/// and of the variable bounds. Saved in solution.json: a warm start from it resumes there.
struct SolverPoint {
  std::vector<double> x;
  double cost_reference = 0.0, peak_reference = 0.0;
  std::vector<double> constraint_multipliers, lower_bound_multipliers, upper_bound_multipliers;
  bool has_multipliers() const { return !lower_bound_multipliers.empty(); }
};

/// How a solve ended: IPOPT's return codes, NLopt's outcomes and titanrl's own stops.
enum class SolveStatus {
  kSuccess,
  kAcceptable,
  kInfeasible,  ///< IPOPT's local infeasibility, or a final point outside the constraint tolerance
  kSearchDirectionTooSmall,
  kDiverging,
  kUserStop,
  kFeasiblePointFound,
  kMaxIterations,
  kRestorationFailed,
  kStepComputationError,
  kMaxCpuTime,
  kNotEnoughDegreesOfFreedom,
  kInvalidProblem,
  kInvalidOption,
  kInvalidNumber,
  kUnrecoverableException,
  kException,
  kInsufficientMemory,
  kInternalError,
  kUnknownIpoptStatus,
  kSimulationFailed,  ///< a trajectory of the solver's could not be simulated
  kSolverFailed,      ///< NLopt failed
  kMaxWallTime,       ///< stopped at optimal_control.max_wall_s
  kError,             ///< the problem could not be set up (a caller's catch)
};
/// The name solution.json and the reports give a status ("success", "max_wall_time", ...).
std::string ToString(SolveStatus status);

struct OptimalControlResult {
  SolveStatus status = SolveStatus::kError;
  std::string message;  ///< the solver's own words
  bool success = false;
  int iterations = 0;
  long cost_evaluations = 0;
  long constraint_evaluations = 0;
  long gradient_evaluations = 0;
  long simulations = 0;            ///< trajectory integrations, sensitivities or not
  long sensitivity_fallbacks = 0;  ///< gradients differenced because sensitivities failed
  double cost = 0.0;               ///< physical cost (see cost_name) at the solution
  double initial_cost = 0.0;       ///< the same at the initial guess
  double objective = 0.0;          ///< scaled objective the solver minimised
  double max_violation = 0.0;      ///< largest constraint violation, constraint units
  double initial_violation = 0.0;  ///< the same at the initial guess (infinite: not flyable)
  /// True when the solution is not the solver's last iterate but the best point it
  /// evaluated (a run that ended without success): the feasible point of least cost, else
  /// the point of least constraint violation
  bool best_evaluated_point = false;
  double wall_time_s = 0.0;
  double horizon_scale = 1.0;
  double flare_altitude_m = 0.0;
  std::vector<SolutionSegment> segments;
  std::vector<SolutionSegment> initial_segments;
  double touchdown_time_s = 0.0;
  double vertical_speed_ms = 0.0;
  double horizontal_speed_ms = 0.0;
  bool touchdown = false;
  /// the ground distance at the end of the solution's flight (km from the flight's start)
  double downrange_km = 0.0;
  double heat_load = 0.0;  ///< the solution's heat load, whatever its cost
  /// The propellant of the solution's flight (kg): burnt and left (both 0 with constant mass).
  double propellant_used_kg = 0.0, propellant_left_kg = 0.0;
  bool depletes_mass = false;  ///< the vehicle burns propellant (not the chapter's constant mass)
  std::vector<IterationRecord> iterations_log;
  std::vector<std::string> constraint_names;
  std::vector<double> constraint_values;
  SolverPoint final_point;  ///< the reported point; multipliers when it is IPOPT's last iterate
};

/// The transcribed problem: decision vector, bounds, cost and constraints with gradients.
class OptimalLandingProblem {
 public:
  OptimalLandingProblem(std::shared_ptr<const FlightModel> model, IntegratorOptions integrator,
                        OptimalControlOptions options);

  int num_variables() const { return n_; }
  int num_constraints() const { return m_; }
  const std::vector<double>& lower() const { return x_lower_; }
  const std::vector<double>& upper() const { return x_upper_; }
  const std::vector<double>& constraint_lower() const { return g_lower_; }
  const std::vector<double>& constraint_upper() const { return g_upper_; }
  /// The bounds the solver sees: inequalities tightened by constraint_margin.
  double solver_lower(int i) const;
  double solver_upper(int i) const;
  const std::vector<std::string>& constraint_names() const { return g_names_; }
  /// A typical change of each variable (for difference steps): 1 rad, 400 N, 1 % of the
  /// horizon, 1 m of flare altitude, 10 m and 1 m/s of node states.
  const std::vector<double>& typical_step() const { return typical_; }
  /// Index of the horizon variable (percent change of the grid), or -1.
  int horizon_index() const { return index_scale_; }
  const OptimalControlOptions& options() const { return options_; }
  /// The wall-clock budget of the next solve (options().max_wall_s), which nothing else in the
  /// problem reads: a caller that has already spent time on it sets what is left.
  void set_max_wall_s(double seconds) { options_.max_wall_s = seconds; }

  /// The initial guess (constant controls or the warm start; nodes from its simulation).
  std::vector<double> InitialPoint();

  /// Starts from an earlier solution instead of constant controls (one control per segment).
  void SetWarmStart(const std::vector<Controls>& controls, double horizon_scale,
                    double flare_altitude_m);
  /// Starts from an earlier run's own point (and IPOPT from its multipliers) when it has this
  /// problem's shape; returns false, changing nothing, when its sizes differ.
  bool SetWarmStartPoint(const SolverPoint& point);
  /// Starts from the point of an earlier run of this problem with `dropped` more gridded
  /// segments at its front (a plan re-solved later along its own flight): the controls,
  /// nodes, constraint rows and multipliers of the dropped segments are removed, the rest
  /// kept, the objective scale taken from this problem's start (multipliers rescaled with
  /// it). Returns false, changing nothing, when the point does not have that shape.
  bool SetShiftedWarmStartPoint(const SolverPoint& point, int dropped);
  /// The start state [h km, ur km/s, ut km/s] and time.
  const State& initial_state() const { return x0_; }
  /// The mass at the start (kg), the dry mass and whether the mass changes at all.
  double initial_mass_kg() const { return initial_mass_kg_; }
  double dry_mass_kg() const { return model_->vehicle().dry_mass_kg(); }
  bool depletes_mass() const { return model_->vehicle().depletes_mass(); }
  /// The gridded segments' durations (s) before any horizon scaling.
  const std::vector<double>& grid_durations_s() const { return grid_s_; }
  /// Whether the initial point comes from an earlier solution (controls or point).
  bool warm_started() const { return !warm_controls_.empty() || !warm_point_.x.empty(); }
  /// The warm-start point in use, or nullptr.
  const SolverPoint* warm_point() const { return warm_point_.x.empty() ? nullptr : &warm_point_; }
  /// The scales of the objective (the initial guess's cost) and of the peak variable.
  double cost_reference() const { return cost_reference_; }
  double peak_reference() const { return peak_reference_; }

  struct Evaluation {
    bool ok = false;
    std::string message;
    double objective = 0.0;  ///< scaled
    double cost = 0.0;       ///< physical
    std::vector<double> g;
    std::vector<double> gradient;  ///< n
    std::vector<double> jacobian;  ///< m x n, row-major
    std::vector<SolutionSegment> segments;
    bool touchdown = false;
    double touchdown_time_s = 0.0, vertical_speed_ms = 0.0, horizontal_speed_ms = 0.0;
    std::vector<State> segment_starts;            ///< the state each segment started from
    std::vector<double> segment_start_masses_kg;  ///< and its mass
    double final_mass_kg = 0.0;                   ///< the mass at the end of the flight
    /// the ground distance at the end of the flight (km, initial_downrange_km included)
    double downrange_km = 0.0;
    double heat_load = 0.0;  ///< the flight's heat load, whatever the cost
  };
  /// Values (and, with derivatives, gradient and Jacobian: exact or by forward differences
  /// as configured). Cached on x.
  const Evaluation& Evaluate(const std::vector<double>& x, bool derivatives);

  /// Largest violation of the bounds of g (constraint units).
  double MaxViolation(const std::vector<double>& g) const;

  /// The farthest any point passed to Evaluate lay outside the variable bounds (0 when all
  /// were inside): the solvers evaluate the problem inside its bounds only.
  double largest_bound_excess() const { return bound_excess_; }
  long simulations() const { return simulations_; }
  /// Points where the sensitivities failed and forward differences stood in.
  long sensitivity_fallbacks() const { return sensitivity_fallbacks_; }
  long gradient_evaluations() const { return gradient_evaluations_; }
  long value_evaluations() const { return value_evaluations_; }

  /// Physical controls and grid of a decision vector.
  double HorizonScale(const std::vector<double>& x) const;
  double FlareAltitudeM(const std::vector<double>& x) const;

 private:
  enum class Kind { kGridded, kApproach, kLast };
  /// With derivatives and `starts` (the values run's segment_starts), the segments'
  /// sensitivity runs start from those states and run in parallel (options.threads).
  void EvaluateExact(const std::vector<double>& x, bool derivatives, Evaluation* e,
                     const std::vector<State>* starts = nullptr,
                     const std::vector<double>* start_masses_kg = nullptr);
  struct SegmentArgs {
    Controls u;
    SegmentEnd end = SegmentEnd::kDuration;
    double duration_s = 0.0, cap_s = 0.0;
  };
  SegmentArgs ArgsOf(const std::vector<double>& x, int k, int grid_index) const;
  void LayOutConstraints();
  // the steps of EvaluateExact (landing_problem_evaluation.cpp)
  struct Chain;
  struct ConstraintRow;
  struct ConstraintRows;
  std::vector<SegmentResult> RunSegmentsInParallel(const std::vector<SegmentArgs>& args,
                                                   double flare_km,
                                                   const std::vector<State>& starts,
                                                   const std::vector<double>& start_masses_kg);
  void AppendPropellantRow(bool derivatives, const Chain& c, ConstraintRows* rows) const;
  void ChainSegment(int k, int grid_index, const SegmentResult& r, Chain* c,
                    std::vector<double>* d_duration) const;
  void AppendSegmentRows(int k, const std::vector<double>& x, const SegmentResult& r,
                         bool derivatives, Chain* c, ConstraintRows* rows) const;
  void AppendTerminalRows(const std::vector<double>& x, bool derivatives, const Chain& c,
                          ConstraintRows* rows) const;
  void EvaluateCost(const std::vector<double>& x, bool derivatives, const Chain& c,
                    Evaluation* e) const;
  Evaluation DifferenceAt(const std::vector<double>& x, Evaluation values);
  Controls SegmentControls(const std::vector<double>& x, int k) const;

  std::shared_ptr<const FlightModel> model_;
  OptimalControlOptions options_;
  SegmentIntegrator integrator_;
  std::vector<std::unique_ptr<SegmentIntegrator>> helpers_;  ///< one per extra thread
  int n_ = 0, m_ = 0, n_controls_ = 0;
  int index_scale_ = -1, index_flare_ = -1, index_peak_ = -1, index_nodes_ = -1;
  std::vector<Kind> kinds_;
  std::vector<double> grid_s_;  ///< unscaled durations of the gridded segments
  std::vector<double> x_lower_, x_upper_, g_lower_, g_upper_, typical_;
  std::vector<std::string> g_names_;
  /// The constraint rows by block, in this order: continuity (multiple shooting), clearance
  /// (each gridded segment), flare (the grid's end above the flare altitude), terminal (the
  /// final altitude and speeds), peak (heating at each segment end).
  struct RowLayout {
    int continuity = 0, clearance = 0, flare = 0, terminal = 0, peak = 0;
  } layout_;
  double thrust_scale_n_ = 1.0;
  double cost_reference_ = 1.0, peak_reference_ = 1.0;
  State x0_{};
  double initial_mass_kg_ = 0.0;
  bool rescale_warm_point_ = false;  ///< the warm point's scales are recomputed at the start
  std::vector<Controls> warm_controls_;
  double warm_scale_ = 1.0, warm_flare_m_ = 0.0;
  SolverPoint warm_point_;
  std::vector<double> cached_x_;
  bool cached_derivatives_ = false;
  bool initial_pass_ = false;  // single-shooting pass of InitialPoint (no continuity rows)
  Evaluation cached_;
  long simulations_ = 0, gradient_evaluations_ = 0, value_evaluations_ = 0;
  long sensitivity_fallbacks_ = 0;
  double bound_excess_ = 0.0;
};

/// The result in a few lines, as `titanrl optimize` prints it (Ceres's Summary::BriefReport):
/// status and solver message, iterations and time, cost against the initial guess, the largest
/// violation, the touchdown (or the end of the horizon) and the work done.
std::string BriefReport(const OptimalControlResult& result, const OptimalControlOptions& options);

/// Whether a solve's reported point is a touchdown that meets every constraint: a converged
/// optimum, or the best feasible point of a solve stopped at its iteration limit.
bool IsFeasibleLanding(const OptimalControlResult& r, const OptimalControlOptions& options);

/// Solves the problem; `log` receives one line per iteration (may be empty).
OptimalControlResult SolveOptimalLanding(OptimalLandingProblem& problem,
                                         const std::function<void(const IterationRecord&)>& log);

/// The time grid weights (sum 1) of `count` segments.
std::vector<double> GridWeights(TimeGrid grid, int count, double factor);

/// A schedule that replays solution segments in time.
ControlSchedule ScheduleOf(const std::vector<SolutionSegment>& segments);

}  // namespace titanrl
