#include "control/optimal_control.h"

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpTNLP.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <nlopt.hpp>
#include <thread>

#include "util/enum_table.h"
#include "util/error.h"

namespace titanrl {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// scales of the node states of multiple shooting: h / 100 km, ur / 0.1 km/s, ut / 1 km/s
constexpr double kNodeScale[3] = {100.0, 0.1, 1.0};
constexpr double kPercent = 100.0;

const std::vector<std::pair<const char*, ControlSet>> kControlSets = {
    {"alpha", ControlSet::kAlpha}, {"alpha_thrust", ControlSet::kAlphaThrust}};
const std::vector<std::pair<const char*, TimeGrid>> kGrids = {
    {"uniform", TimeGrid::kUniform}, {"linear", TimeGrid::kLinear},
    {"exponential", TimeGrid::kExponential}};
const std::vector<std::pair<const char*, CostKind>> kCosts = {
    {"heat_load", CostKind::kHeatLoad},
    {"mean_heating_rate", CostKind::kMeanHeatingRate},
    {"mean_dynamic_pressure", CostKind::kMeanDynamicPressure},
    {"mean_stagnation_temperature", CostKind::kMeanStagnationTemperature},
    {"peak_heating_rate", CostKind::kPeakHeatingRate}};
const std::vector<std::pair<const char*, TerminalCondition>> kTerminals = {
    {"touchdown", TerminalCondition::kTouchdown}, {"book", TerminalCondition::kBook}};
const std::vector<std::pair<const char*, Transcription>> kTranscriptions = {
    {"single_shooting", Transcription::kSingleShooting},
    {"multiple_shooting", Transcription::kMultipleShooting}};
const std::vector<std::pair<const char*, NlpSolver>> kSolvers = {{"ipopt", NlpSolver::kIpopt},
                                                                 {"slsqp", NlpSolver::kSlsqp}};
const std::vector<std::pair<const char*, GradientMethod>> kGradients = {
    {"exact", GradientMethod::kExact}, {"finite-difference", GradientMethod::kFiniteDifference}};

}  // namespace

ControlSet ParseControlSet(const std::string& t, const std::string& f) { return ParseEnum(t, f, kControlSets); }
TimeGrid ParseTimeGrid(const std::string& t, const std::string& f) { return ParseEnum(t, f, kGrids); }
CostKind ParseCostKind(const std::string& t, const std::string& f) { return ParseEnum(t, f, kCosts); }
TerminalCondition ParseTerminalCondition(const std::string& t, const std::string& f) { return ParseEnum(t, f, kTerminals); }
Transcription ParseTranscription(const std::string& t, const std::string& f) { return ParseEnum(t, f, kTranscriptions); }
NlpSolver ParseNlpSolver(const std::string& t, const std::string& f) { return ParseEnum(t, f, kSolvers); }
GradientMethod ParseGradientMethod(const std::string& t, const std::string& f) { return ParseEnum(t, f, kGradients); }
std::string ToString(ControlSet v) { return EnumName(v, kControlSets); }
std::string ToString(TimeGrid v) { return EnumName(v, kGrids); }
std::string ToString(CostKind v) { return EnumName(v, kCosts); }
std::string ToString(TerminalCondition v) { return EnumName(v, kTerminals); }
std::string ToString(Transcription v) { return EnumName(v, kTranscriptions); }
std::string ToString(NlpSolver v) { return EnumName(v, kSolvers); }
std::string ToString(GradientMethod v) { return EnumName(v, kGradients); }

void Validate(const OptimalControlOptions& o) {
  const std::string p = "optimal_control.";
  auto finite = [&](double v, const char* name) {
    Require(std::isfinite(v), p + name, v, "must be finite");
  };
  Require(std::isfinite(o.initial_altitude_km) && o.initial_altitude_km > 0.0,
          p + "initial_altitude_km", o.initial_altitude_km, "must be finite and > 0");
  // a re-plan near the ground keeps the approach and the flare only
  const int min_segments = o.terminal == TerminalCondition::kBook ? 1 : (o.flare ? 2 : 1);
  Require(o.segments >= min_segments && o.segments <= 500, p + "segments", o.segments,
          "must be in [" + std::to_string(min_segments) + ", 500] for this formulation");
  for (auto [v, name] : {std::pair{o.alpha_min_deg, "alpha_min_deg"}, {o.alpha_max_deg, "alpha_max_deg"}}) {
    finite(v, name);
    Require(std::fabs(v) <= 90.0, p + name, v, "must be in [-90, 90] deg");
  }
  Require(o.alpha_min_deg <= o.alpha_max_deg, p + "alpha_min_deg", o.alpha_min_deg,
          "must be <= alpha_max_deg (" + std::to_string(o.alpha_max_deg) + ")");
  finite(o.thrust_min_n, "thrust_min_n");
  finite(o.thrust_max_n, "thrust_max_n");
  Require(o.thrust_min_n >= 0.0, p + "thrust_min_n", o.thrust_min_n, "must be >= 0");
  Require(o.thrust_min_n <= o.thrust_max_n, p + "thrust_min_n", o.thrust_min_n,
          "must be <= thrust_max_n (" + std::to_string(o.thrust_max_n) + ")");
  Require(std::isfinite(o.fixed_thrust_n) && o.fixed_thrust_n >= 0.0, p + "fixed_thrust_n",
          o.fixed_thrust_n, "must be finite and >= 0");
  Require(std::isfinite(o.grid_factor) && o.grid_factor > 0.0, p + "grid_factor", o.grid_factor,
          "must be finite and > 0");
  Require(o.initial_state.empty() || o.initial_state.size() == 3, p + "initial_state",
          o.initial_state.size(), "must be empty or [r km, ur km/s, ut km/s] (3 numbers)");
  for (std::size_t i = 0; i < o.initial_state.size(); ++i) {
    Require(std::isfinite(o.initial_state[i]), p + "initial_state[" + std::to_string(i) + "]",
            o.initial_state[i], "must be finite");
  }
  Require(std::isfinite(o.start_time_s), p + "start_time_s", o.start_time_s, "must be finite");
  {
    const int gridded = o.terminal == TerminalCondition::kBook ? o.segments : (o.flare ? o.segments - 2 : o.segments - 1);
    Require(o.grid_durations_s.empty() || static_cast<int>(o.grid_durations_s.size()) == gridded,
            p + "grid_durations_s", o.grid_durations_s.size(),
            "must be empty or hold one duration per gridded segment (" + std::to_string(gridded) + " here)");
    for (std::size_t i = 0; i < o.grid_durations_s.size(); ++i) {
      Require(std::isfinite(o.grid_durations_s[i]) && o.grid_durations_s[i] > 0.0,
              p + "grid_durations_s[" + std::to_string(i) + "]", o.grid_durations_s[i], "must be finite and > 0");
    }
  }
  Require(std::isfinite(o.horizon_s) && o.horizon_s > 0.0, p + "horizon_s", o.horizon_s,
          "must be finite and > 0");
  Require(std::isfinite(o.horizon_scale_min) && o.horizon_scale_min > 0.0, p + "horizon_scale_min",
          o.horizon_scale_min, "must be finite and > 0");
  Require(std::isfinite(o.horizon_scale_max) && o.horizon_scale_max >= o.horizon_scale_min,
          p + "horizon_scale_max", o.horizon_scale_max, "must be finite and >= horizon_scale_min");
  Require(std::isfinite(o.touchdown_speed_weight) && o.touchdown_speed_weight >= 0.0,
          p + "touchdown_speed_weight", o.touchdown_speed_weight, "must be finite and >= 0");
  Require(std::isfinite(o.max_vertical_speed_ms) && o.max_vertical_speed_ms > 0.0,
          p + "max_vertical_speed_ms", o.max_vertical_speed_ms, "must be finite and > 0");
  Require(std::isfinite(o.max_horizontal_speed_ms) && o.max_horizontal_speed_ms > 0.0,
          p + "max_horizontal_speed_ms", o.max_horizontal_speed_ms, "must be finite and > 0");
  Require(std::isfinite(o.clearance_m) && o.clearance_m >= 0.0, p + "clearance_m", o.clearance_m,
          "must be finite and >= 0");
  Require(std::isfinite(o.flare_altitude_min_m) && o.flare_altitude_min_m > 0.0,
          p + "flare_altitude_min_m", o.flare_altitude_min_m, "must be finite and > 0");
  Require(std::isfinite(o.flare_altitude_max_m) && o.flare_altitude_max_m >= o.flare_altitude_min_m,
          p + "flare_altitude_max_m", o.flare_altitude_max_m, "must be >= flare_altitude_min_m");
  Require(o.flare_altitude_guess_m >= o.flare_altitude_min_m &&
              o.flare_altitude_guess_m <= o.flare_altitude_max_m,
          p + "flare_altitude_guess_m", o.flare_altitude_guess_m,
          "must lie within [flare_altitude_min_m, flare_altitude_max_m]");
  finite(o.guess_alpha_deg, "guess_alpha_deg");
  finite(o.guess_thrust_n, "guess_thrust_n");
  finite(o.guess_approach_alpha_deg, "guess_approach_alpha_deg");
  finite(o.guess_flare_alpha_deg, "guess_flare_alpha_deg");
  Require(std::isfinite(o.tolerance) && o.tolerance > 0.0, p + "tolerance", o.tolerance, "must be > 0");
  Require(std::isfinite(o.slsqp_ftol_rel) && o.slsqp_ftol_rel > 0.0, p + "slsqp_ftol_rel",
          o.slsqp_ftol_rel, "must be > 0");
  Require(std::isfinite(o.constraint_margin) && o.constraint_margin >= 0.0, p + "constraint_margin",
          o.constraint_margin, "must be finite and >= 0");
  Require(std::isfinite(o.constraint_tolerance) && o.constraint_tolerance > 0.0,
          p + "constraint_tolerance", o.constraint_tolerance, "must be > 0");
  Require(o.max_iterations > 0, p + "max_iterations", o.max_iterations, "must be > 0");
  Require(std::isfinite(o.lbfgs_initial_hessian) && o.lbfgs_initial_hessian > 0.0,
          p + "lbfgs_initial_hessian", o.lbfgs_initial_hessian, "must be finite and > 0");
  Require(std::isfinite(o.max_approach_s) && o.max_approach_s > 0.0, p + "max_approach_s",
          o.max_approach_s, "must be finite and > 0");
  Require(std::isfinite(o.max_flare_s) && o.max_flare_s > 0.0, p + "max_flare_s", o.max_flare_s,
          "must be finite and > 0");
  Require(std::isfinite(o.finite_difference_step) && o.finite_difference_step > 0.0 &&
              o.finite_difference_step < 0.1,
          p + "finite_difference_step", o.finite_difference_step, "must be in (0, 0.1)");
  Require(o.threads >= 1 && o.threads <= 64, p + "threads", o.threads, "must be in [1, 64]");
  Require(std::isfinite(o.max_wall_s) && o.max_wall_s >= 0.0, p + "max_wall_s", o.max_wall_s,
          "must be finite and >= 0 (0: no limit)");
}

std::vector<double> GridWeights(TimeGrid grid, int count, double factor) {
  std::vector<double> w(count);
  for (int k = 0; k < count; ++k) {
    const double frac = count > 1 ? static_cast<double>(k) / (count - 1) : 0.0;
    switch (grid) {
      case TimeGrid::kUniform: w[k] = 1.0; break;
      case TimeGrid::kLinear: w[k] = count > 1 ? 1.0 - frac * (1.0 - 1.0 / (1.0 + factor)) : 1.0; break;
      case TimeGrid::kExponential: w[k] = std::exp(-factor * frac); break;
    }
  }
  double sum = 0.0;
  for (double v : w) sum += v;
  for (double& v : w) v /= sum;
  return w;
}

ControlSchedule ScheduleOf(const std::vector<SolutionSegment>& segments) {
  ControlSchedule s;
  for (const auto& seg : segments) {
    if (!s.start_s.empty() && !(seg.start_s > s.start_s.back())) {
      s.controls.back() = seg.controls;  // the previous segment had zero length
      continue;
    }
    s.start_s.push_back(seg.start_s);
    s.controls.push_back(seg.controls);
  }
  return s;
}

// --- problem -----------------------------------------------------------------------------

OptimalLandingProblem::OptimalLandingProblem(std::shared_ptr<const FlightModel> model,
                                             IntegratorOptions integrator,
                                             OptimalControlOptions options)
    : model_(std::move(model)), options_(std::move(options)), integrator_(model_, integrator) {
  Validate(options_);
  integrator_.SetSensitivityErrorControl(options_.sensitivity_error_control);
  for (int t = 1; t < options_.threads; ++t) {
    helpers_.push_back(std::make_unique<SegmentIntegrator>(model_, integrator));
    helpers_.back()->SetSensitivityErrorControl(options_.sensitivity_error_control);
  }
  const OptimalControlOptions& o = options_;
  const int N = o.segments;
  const bool book = o.terminal == TerminalCondition::kBook;
  const bool flare = !book && o.flare;
  kinds_.assign(N, Kind::kGridded);
  if (!book) {
    kinds_[N - 1] = Kind::kLast;
    if (flare) kinds_[N - 2] = Kind::kApproach;
  }
  const int gridded = book ? N : (flare ? N - 2 : N - 1);
  if (!o.grid_durations_s.empty()) {
    grid_s_ = o.grid_durations_s;
  } else {
    for (double v : GridWeights(o.grid, gridded, o.grid_factor)) grid_s_.push_back(v * o.horizon_s);
  }
  if (o.initial_state.empty()) {
    x0_ = CircularOrbit(*model_, o.initial_altitude_km);
  } else {
    x0_ = {o.initial_state[0] - model_->planet().radius_km, o.initial_state[1], o.initial_state[2]};
    Require(x0_[0] >= 0.0, "optimal_control.initial_state[0]", o.initial_state[0],
            "must be at least the planet's radius (" + std::to_string(model_->planet().radius_km) + " km)");
  }

  // decision vector
  n_controls_ = o.controls == ControlSet::kAlphaThrust ? 2 : 1;
  thrust_scale_n_ = std::max(o.thrust_max_n, 1.0);
  for (int k = 0; k < N; ++k) {
    x_lower_.push_back(o.alpha_min_deg * kDegToRad);
    x_upper_.push_back(o.alpha_max_deg * kDegToRad);
    if (n_controls_ == 2) {
      x_lower_.push_back(o.thrust_min_n / thrust_scale_n_);
      x_upper_.push_back(o.thrust_max_n / thrust_scale_n_);
    }
  }
  if (o.free_horizon) {
    // the decision is the horizon change in percent: a unit step of the solver is 1 % of the
    // grid (about 170 s, a few hundred metres of altitude near the ground)
    index_scale_ = static_cast<int>(x_lower_.size());
    x_lower_.push_back((o.horizon_scale_min - 1.0) * kPercent);
    x_upper_.push_back((o.horizon_scale_max - 1.0) * kPercent);
  }
  if (flare) {
    index_flare_ = static_cast<int>(x_lower_.size());
    x_lower_.push_back(o.flare_altitude_min_m);
    x_upper_.push_back(o.flare_altitude_max_m);
  }
  if (o.cost == CostKind::kPeakHeatingRate) {
    index_peak_ = static_cast<int>(x_lower_.size());
    x_lower_.push_back(0.0);
    x_upper_.push_back(1e3);
  }
  if (o.transcription == Transcription::kMultipleShooting && N > 1) {
    index_nodes_ = static_cast<int>(x_lower_.size());
    for (int k = 1; k < N; ++k) {
      // h in [0, 2000 km], ur in [-5, 5] km/s, ut in [0, 5] km/s (scaled)
      x_lower_.insert(x_lower_.end(), {0.0, -50.0, 0.0});
      x_upper_.insert(x_upper_.end(), {20.0, 50.0, 5.0});
    }
  }
  n_ = static_cast<int>(x_lower_.size());
  typical_.assign(n_, 1.0);
  if (index_nodes_ >= 0) {
    for (int k = 1; k < N; ++k) {
      typical_[index_nodes_ + 3 * (k - 1) + 0] = 1e-2 / kNodeScale[0];  // 10 m
      typical_[index_nodes_ + 3 * (k - 1) + 1] = 1e-3 / kNodeScale[1];  // 1 m/s
      typical_[index_nodes_ + 3 * (k - 1) + 2] = 1e-3 / kNodeScale[2];
    }
  }

  // constraints, in the order EvaluateExact appends them
  auto add = [&](const std::string& name, double lo, double hi) {
    g_names_.push_back(name);
    g_lower_.push_back(lo);
    g_upper_.push_back(hi);
  };
  if (index_nodes_ >= 0) {
    for (int k = 0; k + 1 < N; ++k) {
      for (const char* c : {"h", "ur", "ut"}) add("continuity[" + std::to_string(k) + "]." + c, 0.0, 0.0);
    }
  }
  if (book) {
    add("final_altitude_m", 0.0, 0.0);
    add("final_radial_speed_ms", 0.0, 0.0);
    add("final_tangential_speed_ms", 0.0, 0.0);
  } else {
    for (int k = 0; k < N; ++k) {
      if (kinds_[k] == Kind::kGridded) add("clearance_m[" + std::to_string(k) + "]", 0.0, kInf);
    }
    if (flare) add("grid_end_above_flare_m", 0.0, kInf);
    // the flight must have reached the ground (h = 0 at contact, so the row is flat there):
    // an inequality with room, not a degenerate equality with a zero gradient
    add("touchdown_altitude_m", -kInf, 0.01);
    add("touchdown_vertical_speed_ms", -kInf, o.max_vertical_speed_ms);
    add("touchdown_horizontal_speed_ms", -o.max_horizontal_speed_ms, o.max_horizontal_speed_ms);
  }
  if (index_peak_ >= 0) {
    for (int k = 0; k < N; ++k) add("peak_heating[" + std::to_string(k) + "]", -kInf, 0.0);
  }
  m_ = static_cast<int>(g_names_.size());
}

double OptimalLandingProblem::HorizonScale(const std::vector<double>& x) const {
  return index_scale_ >= 0 ? 1.0 + x[index_scale_] / kPercent : 1.0;
}

double OptimalLandingProblem::FlareAltitudeM(const std::vector<double>& x) const {
  return index_flare_ >= 0 ? x[index_flare_] : 0.0;
}

Controls OptimalLandingProblem::SegmentControls(const std::vector<double>& x, int k) const {
  Controls u;
  u.alpha_rad = x[k * n_controls_];
  u.thrust_n = n_controls_ == 2 ? x[k * n_controls_ + 1] * thrust_scale_n_ : options_.fixed_thrust_n;
  return u;
}

void OptimalLandingProblem::SetWarmStart(const std::vector<Controls>& controls,
                                         double horizon_scale, double flare_altitude_m) {
  Require(static_cast<int>(controls.size()) == options_.segments, "optimal_control.warm_start segments",
          controls.size(), "must equal optimal_control.segments (" + std::to_string(options_.segments) + ")");
  warm_controls_ = controls;
  warm_scale_ = horizon_scale;
  warm_flare_m_ = flare_altitude_m;
}

bool OptimalLandingProblem::SetWarmStartPoint(const SolverPoint& point) {
  const std::size_t n = static_cast<std::size_t>(n_), m = static_cast<std::size_t>(m_);
  if (point.x.size() != n || !(point.cost_reference > 0.0) || !(point.peak_reference > 0.0)) return false;
  if (point.has_multipliers() &&
      (point.constraint_multipliers.size() != m || point.lower_bound_multipliers.size() != n ||
       point.upper_bound_multipliers.size() != n)) {
    return false;
  }
  warm_point_ = point;
  return true;
}

bool OptimalLandingProblem::SetShiftedWarmStartPoint(const SolverPoint& point, int dropped) {
  const int N = options_.segments;
  const int gridded = static_cast<int>(grid_s_.size());
  if (dropped < 0) return false;
  const int old_n = n_ + dropped * (n_controls_ + (index_nodes_ >= 0 ? 3 : 0));
  if (static_cast<int>(point.x.size()) != old_n) return false;
  // the decision vector: controls of the dropped segments, then of the rest; the scalar
  // variables; nodes 1..N-1 of the old problem, whose first `dropped` are gone
  SolverPoint shifted = point;
  auto shift_x = [&](const std::vector<double>& v) {
    std::vector<double> out(v.begin() + dropped * n_controls_, v.begin() + (N + dropped) * n_controls_);
    const int scalars_end = index_nodes_ >= 0 ? index_nodes_ : n_;
    const int scalars = scalars_end - N * n_controls_;
    const auto scalars_begin = v.begin() + (N + dropped) * n_controls_;
    out.insert(out.end(), scalars_begin, scalars_begin + scalars);
    if (index_nodes_ >= 0) out.insert(out.end(), scalars_begin + scalars + 3 * dropped, v.end());
    return out;
  };
  shifted.x = shift_x(point.x);
  if (point.has_multipliers()) {
    const int old_m = m_ + dropped * ((index_nodes_ >= 0 ? 3 : 0) + (options_.terminal == TerminalCondition::kTouchdown ? 1 : 0) +
                                      (index_peak_ >= 0 ? 1 : 0));
    if (static_cast<int>(point.constraint_multipliers.size()) != old_m ||
        static_cast<int>(point.lower_bound_multipliers.size()) != old_n ||
        static_cast<int>(point.upper_bound_multipliers.size()) != old_n) {
      return false;
    }
    shifted.lower_bound_multipliers = shift_x(point.lower_bound_multipliers);
    shifted.upper_bound_multipliers = shift_x(point.upper_bound_multipliers);
    // rows: continuity (3 per joint), clearance (one per gridded segment), the rest; peak
    // rows (one per segment) last
    const std::vector<double>& g = point.constraint_multipliers;
    std::vector<double> out;
    std::size_t at = 0;
    if (index_nodes_ >= 0) {
      at = 3 * static_cast<std::size_t>(N + dropped - 1);
      out.insert(out.end(), g.begin() + 3 * dropped, g.begin() + at);
    }
    if (options_.terminal == TerminalCondition::kTouchdown) {
      const std::size_t rows = static_cast<std::size_t>(gridded + dropped);
      out.insert(out.end(), g.begin() + at + dropped, g.begin() + at + rows);
      at += rows;
    }
    const std::size_t peak_rows = index_peak_ >= 0 ? static_cast<std::size_t>(N + dropped) : 0;
    out.insert(out.end(), g.begin() + at, g.end() - peak_rows);
    if (peak_rows > 0) out.insert(out.end(), g.end() - peak_rows + dropped, g.end());
    shifted.constraint_multipliers = out;
  }
  if (!SetWarmStartPoint(shifted)) return false;
  rescale_warm_point_ = true;
  return true;
}

std::vector<double> OptimalLandingProblem::InitialPoint() {
  const OptimalControlOptions& o = options_;
  std::vector<double> x(n_, 0.0);
  for (int k = 0; k < o.segments; ++k) {
    x[k * n_controls_] = o.guess_alpha_deg * kDegToRad;
    if (n_controls_ == 2) x[k * n_controls_ + 1] = o.guess_thrust_n / thrust_scale_n_;
  }
  if (index_scale_ >= 0) x[index_scale_] = 0.0;
  if (index_flare_ >= 0) {
    x[index_flare_] = o.flare_altitude_guess_m;
    x[(o.segments - 2) * n_controls_] = o.guess_approach_alpha_deg * kDegToRad;
    x[(o.segments - 1) * n_controls_] = o.guess_flare_alpha_deg * kDegToRad;
  }
  if (!warm_controls_.empty()) {
    for (int k = 0; k < o.segments; ++k) {
      x[k * n_controls_] = warm_controls_[k].alpha_rad;
      if (n_controls_ == 2) x[k * n_controls_ + 1] = warm_controls_[k].thrust_n / thrust_scale_n_;
    }
    if (index_scale_ >= 0) x[index_scale_] = (warm_scale_ - 1.0) * kPercent;
    if (index_flare_ >= 0 && warm_flare_m_ > 0.0) x[index_flare_] = warm_flare_m_;
  }
  if (!warm_point_.x.empty()) x = warm_point_.x;
  for (int i = 0; i < n_; ++i) x[i] = std::clamp(x[i], x_lower_[i], x_upper_[i]);
  // nodes and references from a single-shooting pass of the guess
  const int saved_nodes = index_nodes_;
  index_nodes_ = -1;
  initial_pass_ = true;
  Evaluation e;
  cost_reference_ = peak_reference_ = 1.0;
  EvaluateExact(x, false, &e);
  index_nodes_ = saved_nodes;
  initial_pass_ = false;
  if (!e.ok) throw std::runtime_error("the initial guess cannot be simulated: " + e.message);
  if (!warm_point_.x.empty() && rescale_warm_point_) {
    // a shifted plan: the objective scale of this start (what remains of the cost), the
    // multipliers rescaled with it, the peak variable's scale kept
    const double reference = std::max(std::fabs(e.cost), 1e-300);
    const double factor = warm_point_.cost_reference / reference;
    for (auto* v : {&warm_point_.constraint_multipliers, &warm_point_.lower_bound_multipliers,
                    &warm_point_.upper_bound_multipliers}) {
      for (double& m : *v) m *= factor;
    }
    warm_point_.cost_reference = reference;
    rescale_warm_point_ = false;
  }
  if (!warm_point_.x.empty()) {
    // the earlier run's point as it was: its scales, its nodes, its peak variable
    cost_reference_ = warm_point_.cost_reference;
    peak_reference_ = warm_point_.peak_reference;
    cached_x_.clear();
    return x;
  }
  cost_reference_ = std::max(std::fabs(e.cost), 1e-300);
  peak_reference_ = 1.0;
  if (index_peak_ >= 0) {
    // the guess's peak over segment ends, through a fresh pass
    Simulator sim(model_, IntegratorOptions{});
    const RunResult r = Fly(sim, o.start_time_s, x0_, MakeScheduleLaw(ScheduleOf(e.segments)), o.start_time_s + 1e7);
    peak_reference_ = std::max(r.peaks.heating_rate, 1e-300);
    x[index_peak_] = 1.0;
  }
  if (index_nodes_ >= 0) {
    // node k is the state at the start of segment k of the single-shooting pass
    Simulator sim(model_, IntegratorOptions{});
    sim.Reset(o.start_time_s, x0_);
    for (int k = 1; k < o.segments; ++k) {
      const SolutionSegment& prev = e.segments[k - 1];
      sim.Advance(prev.controls, prev.start_s + prev.duration_s);
      for (int i = 0; i < 3; ++i) {
        x[index_nodes_ + 3 * (k - 1) + i] = sim.state()[i] / kNodeScale[i];
      }
    }
  }
  cached_x_.clear();
  return x;
}

double OptimalLandingProblem::solver_lower(int i) const {
  const bool inequality = g_lower_[i] != g_upper_[i];
  return inequality && std::isfinite(g_lower_[i]) ? g_lower_[i] + options_.constraint_margin : g_lower_[i];
}

double OptimalLandingProblem::solver_upper(int i) const {
  const bool inequality = g_lower_[i] != g_upper_[i];
  return inequality && std::isfinite(g_upper_[i]) ? g_upper_[i] - options_.constraint_margin : g_upper_[i];
}

double OptimalLandingProblem::MaxViolation(const std::vector<double>& g) const {
  if (static_cast<int>(g.size()) != m_) return kInf;  // not evaluated
  double worst = 0.0;
  for (int i = 0; i < m_; ++i) {
    worst = std::max(worst, g_lower_[i] - g[i]);
    worst = std::max(worst, g[i] - g_upper_[i]);
  }
  return worst;
}

const OptimalLandingProblem::Evaluation& OptimalLandingProblem::Evaluate(
    const std::vector<double>& x, bool derivatives) {
  if (x == cached_x_ && (cached_derivatives_ || !derivatives)) return cached_;
  for (int i = 0; i < n_ && i < static_cast<int>(x.size()); ++i) {
    bound_excess_ = std::max({bound_excess_, x_lower_[i] - x[i], x[i] - x_upper_[i]});
  }
  Evaluation e;
  if (!derivatives) {
    EvaluateExact(x, false, &e);
    ++value_evaluations_;
  } else if (options_.gradients == GradientMethod::kExact) {
    // The values always come from the values-only integration, the derivatives from the
    // sensitivity run: with sensitivity error control the two take different steps, and their
    // touchdown speeds differ by integration error (~1e-5 m/s). Values that depended on
    // whether a gradient was asked for would let the solver accept a point on one set and be
    // judged on the other.
    if (x == cached_x_) {
      e = cached_;
    } else {
      EvaluateExact(x, false, &e);
      ++value_evaluations_;
    }
    if (e.ok) {
      Evaluation d;
      EvaluateExact(x, true, &d, &e.segment_starts);
      ++gradient_evaluations_;
      if (d.ok) {
        e.gradient = std::move(d.gradient);
        e.jacobian = std::move(d.jacobian);
      } else {
        // the sensitivities failed where the values did not (their corrector can stall on a
        // wild trial trajectory): difference this one point rather than stop the solver
        ++sensitivity_fallbacks_;
        e = DifferenceAt(x, std::move(e));
      }
    }
  } else {
    // forward differences of the whole problem, one simulation per variable
    EvaluateExact(x, false, &e);
    ++gradient_evaluations_;
    if (e.ok) e = DifferenceAt(x, std::move(e));
  }
  cached_x_ = x;
  cached_derivatives_ = derivatives;
  cached_ = std::move(e);
  return cached_;
}

OptimalLandingProblem::Evaluation OptimalLandingProblem::DifferenceAt(const std::vector<double>& x,
                                                                     Evaluation e) {
  e.gradient.assign(n_, 0.0);
  e.jacobian.assign(static_cast<std::size_t>(m_) * n_, 0.0);
  std::vector<double> xp = x;
  for (int j = 0; j < n_ && e.ok; ++j) {
    double step = options_.finite_difference_step * std::max(typical_[j], std::fabs(x[j]));
    if (x[j] + step > x_upper_[j]) step = -step;
    xp[j] = x[j] + step;
    Evaluation ep;
    EvaluateExact(xp, false, &ep);
    xp[j] = x[j];
    if (!ep.ok) {
      e.ok = false;
      e.message = "finite difference: " + ep.message;
      break;
    }
    e.gradient[j] = (ep.objective - e.objective) / step;
    for (int i = 0; i < m_; ++i) e.jacobian[i * n_ + j] = (ep.g[i] - e.g[i]) / step;
  }
  return e;
}

OptimalLandingProblem::SegmentArgs OptimalLandingProblem::ArgsOf(const std::vector<double>& x, int k,
                                                                 int grid_index) const {
  SegmentArgs a;
  a.u = SegmentControls(x, k);
  if (kinds_[k] == Kind::kGridded) {
    a.duration_s = HorizonScale(x) * grid_s_[grid_index];
    // the book formulation has no touchdown segment: its flight ends wherever it meets the
    // ground (MODEL.md), and the remaining segments have zero length
    if (options_.terminal == TerminalCondition::kBook) a.end = SegmentEnd::kDurationOrGround;
  } else if (kinds_[k] == Kind::kApproach) {
    a.end = SegmentEnd::kAltitude;
  } else {
    a.end = SegmentEnd::kGround;
  }
  // an approach or flare that never reaches its event (controls that cruise) stops here
  a.cap_s = kinds_[k] == Kind::kLast && index_flare_ >= 0 ? options_.max_flare_s : options_.max_approach_s;
  return a;
}

void OptimalLandingProblem::EvaluateExact(const std::vector<double>& x, bool derivatives,
                                          Evaluation* e, const std::vector<State>* starts) {
  const OptimalControlOptions& o = options_;
  const int N = o.segments;
  const int n = n_;
  using Row = std::vector<double>;
  e->ok = false;
  e->g.clear();
  e->segments.clear();
  e->segment_starts.clear();
  if (derivatives) {
    e->gradient.assign(n, 0.0);
    e->jacobian.assign(static_cast<std::size_t>(m_) * n, 0.0);
  }
  std::vector<Row> grad_g;  // rows of the Jacobian, appended with g
  auto push = [&](double value, const Row* grad) {
    e->g.push_back(value);
    if (derivatives) grad_g.push_back(grad != nullptr ? *grad : Row(n, 0.0));
  };
  const double flare_km = FlareAltitudeM(x) / 1000.0;

  State xs = x0_;
  std::array<Row, 3> Ds;  // d start state / dx
  for (auto& r : Ds) r.assign(derivatives ? n : 0, 0.0);
  double Q[3] = {0.0, 0.0, 0.0}, T = 0.0;
  std::array<Row, 3> dQ;
  for (auto& r : dQ) r.assign(derivatives ? n : 0, 0.0);
  Row dT(derivatives ? n : 0, 0.0);
  std::array<Row, 6> De;  // d end z / dx of the current segment
  for (auto& r : De) r.assign(derivatives ? n : 0, 0.0);
  State x_grid_end = x0_;  // the start when no segment is gridded (a re-plan of the approach)
  Row d_grid_end_h(derivatives ? n : 0, 0.0);
  SegmentResult last;
  std::array<Row, 3> last_start;      // d start state / dx of the last segment
  std::vector<double> clearance_values;
  std::vector<Row> clearance_grads;
  std::vector<double> peaks;          // heating at segment ends (peak cost)
  std::vector<Row> peak_grads;
  int grid_index = 0;

  std::vector<SegmentArgs> args;  // controls, end and duration of each segment
  for (int k = 0, g = 0; k < N; ++k) {
    args.push_back(ArgsOf(x, k, g));
    if (kinds_[k] == Kind::kGridded) ++g;
  }
  // sensitivity runs of all segments at once, from the values run's start states
  std::vector<SegmentResult> parallel;
  if (derivatives && starts != nullptr && static_cast<int>(starts->size()) == N) {
    parallel.resize(N);
    const int workers = 1 + static_cast<int>(helpers_.size());
    auto work = [&](int worker) {
      SegmentIntegrator& integrator = worker == 0 ? integrator_ : *helpers_[worker - 1];
      for (int k = worker; k < N; k += workers) {
        const SegmentArgs& a = args[k];
        parallel[k] = integrator.Run((*starts)[k], a.u, a.end, a.duration_s, flare_km, a.cap_s, true);
      }
    };
    std::vector<std::thread> pool;
    for (int w = 1; w < workers; ++w) pool.emplace_back(work, w);
    work(0);
    for (auto& t : pool) t.join();
    // segments of a flight that has ended (no right-hand side evaluated) are no simulations
    for (const SegmentResult& r : parallel) simulations_ += r.rhs_evaluations > 0 ? 1 : 0;
  }

  for (int k = 0; k < N; ++k) {
    // start state: the previous end, or a node (multiple shooting)
    if (k > 0 && index_nodes_ >= 0) {
      for (int i = 0; i < 3; ++i) {
        const int col = index_nodes_ + 3 * (k - 1) + i;
        xs[i] = x[col] * kNodeScale[i];
        if (derivatives) {
          std::fill(Ds[i].begin(), Ds[i].end(), 0.0);
          Ds[i][col] = kNodeScale[i];
        }
      }
    }
    const SegmentArgs& a = args[k];
    const Controls u = a.u;
    if (k == N - 1 && derivatives) last_start = Ds;
    e->segment_starts.push_back(xs);
    const SegmentResult r = parallel.empty()
                                ? integrator_.Run(xs, u, a.end, a.duration_s, flare_km, a.cap_s, derivatives)
                                : std::move(parallel[k]);
    if (parallel.empty() && r.rhs_evaluations > 0) ++simulations_;
    if (!r.ok) {
      e->message = "segment " + std::to_string(k) + ": " + r.message;
      return;
    }
    // derivatives of the end: chain the segment's sensitivities through the start state
    const int ia = k * n_controls_, it = n_controls_ == 2 ? ia + 1 : -1;
    auto column_gradient = [&](const double* dcol, Row& out) {  // sum_c dcol[c] * d(col c)/dx
      std::fill(out.begin(), out.end(), 0.0);
      out[ia] += dcol[0];
      if (it >= 0) out[it] += dcol[1] * thrust_scale_n_;
      for (int c = 2; c < kSensitivityColumns; ++c) {
        const double v = dcol[c];
        if (v == 0.0) continue;
        const Row& src = Ds[c - 2];
        for (int j = 0; j < n; ++j) out[j] += v * src[j];
      }
    };
    Row d_duration(derivatives ? n : 0, 0.0);
    if (derivatives) {
      for (int i = 0; i < 6; ++i) {
        double dcol[kSensitivityColumns];
        for (int c = 0; c < kSensitivityColumns; ++c) dcol[c] = r.dz[c][i];
        column_gradient(dcol, De[i]);
      }
      if (kinds_[k] == Kind::kGridded && r.end == SegmentEnd::kDuration) {
        if (index_scale_ >= 0) {
          const double per_unit = grid_s_[grid_index] / kPercent;
          for (int i = 0; i < 6; ++i) De[i][index_scale_] += r.dz_dduration[i] * per_unit;
          d_duration[index_scale_] = per_unit;
        }
      } else {
        column_gradient(r.dduration, d_duration);
        if (kinds_[k] == Kind::kApproach && index_flare_ >= 0) {
          for (int i = 0; i < 6; ++i) De[i][index_flare_] += r.dz_dtarget[i] / 1000.0;
          d_duration[index_flare_] += r.dduration_dtarget / 1000.0;
        }
      }
    }
    SolutionSegment seg;
    seg.start_s = o.start_time_s + T;
    seg.duration_s = r.duration_s;
    seg.controls = u;
    seg.ends = r.end == SegmentEnd::kGround || kinds_[k] == Kind::kLast ? "ground"
               : kinds_[k] == Kind::kApproach ? "flare_altitude" : "time";
    e->segments.push_back(seg);
    T += r.duration_s;
    for (int i = 0; i < 3; ++i) Q[i] += r.z[3 + i];
    if (derivatives) {
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < n; ++j) dQ[i][j] += De[3 + i][j];
      }
      for (int j = 0; j < n; ++j) dT[j] += d_duration[j];
    }
    // multiple shooting: continuity with the next node
    if (index_nodes_ >= 0 && k + 1 < N) {
      for (int i = 0; i < 3; ++i) {
        const int col = index_nodes_ + 3 * k + i;
        Row grad;
        if (derivatives) {
          grad = De[i];
          grad[col] -= kNodeScale[i];
          for (double& v : grad) v /= kNodeScale[i];
        }
        // pushed later in constraint order: store now
        e->g.push_back((r.z[i] - x[col] * kNodeScale[i]) / kNodeScale[i]);
        if (derivatives) grad_g.push_back(grad);
      }
    }
    if (index_peak_ >= 0) {
      const FlightPoint p = model_->Point(r.z.data());
      peaks.push_back(p.heating_rate / peak_reference_);
      if (derivatives) {
        // gradient of the heating rate with respect to the end state by central differences
        Row grad(n, 0.0);
        for (int i = 0; i < 3; ++i) {
          SegmentState zp = r.z, zm = r.z;
          const double h = 1e-7 * std::max(std::fabs(r.z[i]), i == 0 ? 1.0 : 1e-3);
          zp[i] += h;
          zm[i] -= h;
          const double dp = (model_->Point(zp.data()).heating_rate -
                             model_->Point(zm.data()).heating_rate) / (2.0 * h) / peak_reference_;
          for (int j = 0; j < n; ++j) grad[j] += dp * De[i][j];
        }
        grad[index_peak_] -= 1.0;
        peak_grads.push_back(grad);
      }
    }
    // per-segment altitude constraints (stored for the constraint order below)
    if (kinds_[k] == Kind::kGridded) ++grid_index;
    last = r;
    // lowest point of a gridded segment: its end or an interior minimum
    if (o.terminal == TerminalCondition::kTouchdown && kinds_[k] == Kind::kGridded) {
      Row grad(derivatives ? n : 0, 0.0);
      double low_km = r.z[0];
      if (r.has_minimum && r.minimum_altitude_km < low_km) {
        low_km = r.minimum_altitude_km;
        if (derivatives) column_gradient(r.dminimum, grad);
      } else if (derivatives) {
        grad = De[0];
      }
      for (double& v : grad) v *= 1000.0;
      // clearance rows follow the continuity rows: remember them
      clearance_values.push_back(low_km * 1000.0 - o.clearance_m);
      if (derivatives) clearance_grads.push_back(grad);
      x_grid_end = {r.z[0], r.z[1], r.z[2]};
      if (derivatives) d_grid_end_h = De[0];
    }
    // the next segment starts where this one ended
    xs = {r.z[0], r.z[1], r.z[2]};
    if (derivatives) {
      for (int i = 0; i < 3; ++i) Ds[i] = De[i];
    }
  }
  // continuity rows were pushed first; now the terminal constraints
  // a component of the final state times a unit factor, with its gradient
  auto push_final = [&](int component, double factor) {
    Row grad;
    if (derivatives) {
      grad = De[component];
      for (double& v : grad) v *= factor;
    }
    push(last.z[component] * factor, derivatives ? &grad : nullptr);
  };
  if (o.terminal == TerminalCondition::kBook) {
    push_final(0, 1000.0);  // altitude, m
    push_final(1, 1000.0);  // radial speed, m/s
    push_final(2, 1000.0);  // tangential speed, m/s
  } else {
    for (std::size_t i = 0; i < clearance_values.size(); ++i) {
      push(clearance_values[i], derivatives ? &clearance_grads[i] : nullptr);
    }
    if (index_flare_ >= 0) {
      Row grad;
      if (derivatives) {
        grad = d_grid_end_h;
        for (double& v : grad) v *= 1000.0;
        grad[index_flare_] -= 1.0;
      }
      push(x_grid_end[0] * 1000.0 - FlareAltitudeM(x), derivatives ? &grad : nullptr);
    }
    push_final(0, 1000.0);   // touchdown altitude, m
    push_final(1, -1000.0);  // vertical speed, m/s down
    push_final(2, 1000.0);   // horizontal speed, m/s
  }
  for (std::size_t i = 0; i < peaks.size(); ++i) {
    push(peaks[i] - x[index_peak_], derivatives ? &peak_grads[i] : nullptr);
  }

  // cost
  e->touchdown = last.end == SegmentEnd::kGround;
  e->touchdown_time_s = o.start_time_s + T;
  e->vertical_speed_ms = -1000.0 * last.z[1];
  e->horizontal_speed_ms = 1000.0 * last.z[2];
  Row grad(derivatives ? n : 0, 0.0);
  switch (o.cost) {
    case CostKind::kHeatLoad:
      e->cost = Q[0];
      if (derivatives) grad = dQ[0];
      break;
    case CostKind::kMeanHeatingRate:
    case CostKind::kMeanDynamicPressure:
    case CostKind::kMeanStagnationTemperature: {
      const int i = o.cost == CostKind::kMeanHeatingRate ? 0
                    : o.cost == CostKind::kMeanDynamicPressure ? 1 : 2;
      e->cost = Q[i] / T;
      if (derivatives) {
        for (int j = 0; j < n; ++j) grad[j] = (dQ[i][j] * T - Q[i] * dT[j]) / (T * T);
      }
      break;
    }
    case CostKind::kPeakHeatingRate:
      e->cost = x[index_peak_] * peak_reference_;
      if (derivatives) grad[index_peak_] = peak_reference_;
      break;
  }
  e->objective = e->cost / cost_reference_;
  if (derivatives) {
    for (int j = 0; j < n; ++j) e->gradient[j] = grad[j] / cost_reference_;
  }
  if (o.touchdown_speed_weight > 0.0) {
    const double a = e->vertical_speed_ms / o.max_vertical_speed_ms;
    const double b = e->horizontal_speed_ms / o.max_horizontal_speed_ms;
    e->objective += o.touchdown_speed_weight * (a * a + b * b);
    if (derivatives) {
      for (int j = 0; j < n; ++j) {
        e->gradient[j] += o.touchdown_speed_weight *
                          (2.0 * a * (-1000.0 * De[1][j]) / o.max_vertical_speed_ms +
                           2.0 * b * (1000.0 * De[2][j]) / o.max_horizontal_speed_ms);
      }
    }
  }
  if (derivatives) {
    for (int i = 0; i < m_; ++i) {
      std::copy(grad_g[i].begin(), grad_g[i].end(), e->jacobian.begin() + static_cast<std::ptrdiff_t>(i) * n);
    }
  }
  e->ok = static_cast<int>(e->g.size()) == m_ || initial_pass_;
  if (!e->ok) e->message = "internal error: constraint count mismatch";
}

// --- solvers -------------------------------------------------------------------------------

namespace {

// IPOPT's return codes, one table
const std::map<Ipopt::ApplicationReturnStatus, std::pair<const char*, bool>>& IpoptStatusTable() {
  using namespace Ipopt;
  static const std::map<ApplicationReturnStatus, std::pair<const char*, bool>> table = {
      {Solve_Succeeded, {"success", true}},
      {Solved_To_Acceptable_Level, {"acceptable", true}},
      {Infeasible_Problem_Detected, {"infeasible", false}},
      {Search_Direction_Becomes_Too_Small, {"search_direction_too_small", false}},
      {Diverging_Iterates, {"diverging", false}},
      {User_Requested_Stop, {"user_stop", false}},
      {Feasible_Point_Found, {"feasible_point_found", false}},
      {Maximum_Iterations_Exceeded, {"max_iterations", false}},
      {Restoration_Failed, {"restoration_failed", false}},
      {Error_In_Step_Computation, {"step_computation_error", false}},
      {Maximum_CpuTime_Exceeded, {"max_cpu_time", false}},
      {Not_Enough_Degrees_Of_Freedom, {"not_enough_degrees_of_freedom", false}},
      {Invalid_Problem_Definition, {"invalid_problem", false}},
      {Invalid_Option, {"invalid_option", false}},
      {Invalid_Number_Detected, {"invalid_number", false}},
      {Unrecoverable_Exception, {"unrecoverable_exception", false}},
      {NonIpopt_Exception_Thrown, {"exception", false}},
      {Insufficient_Memory, {"insufficient_memory", false}},
      {Internal_Error, {"internal_error", false}},
  };
  return table;
}

const char* IpoptMessage(Ipopt::ApplicationReturnStatus s) {
  using namespace Ipopt;
  switch (s) {
    case Solve_Succeeded: return "optimal solution found";
    case Solved_To_Acceptable_Level: return "solved to acceptable level";
    case Infeasible_Problem_Detected: return "converged to a point of local infeasibility: the constraints cannot be met";
    case Maximum_Iterations_Exceeded: return "maximum number of iterations exceeded";
    case Restoration_Failed: return "restoration phase failed (likely infeasible)";
    case Search_Direction_Becomes_Too_Small: return "search direction became too small";
    default: return "IPOPT stopped";
  }
}

// Whether a point (violation, objective) is better than another: a feasible point (to the
// tolerance) beats an infeasible one, feasible points compare by objective, infeasible ones
// by violation.
bool BetterPoint(double violation, double objective, double other_violation,
                 double other_objective, double tolerance) {
  if (violation > tolerance) return violation < other_violation;
  return other_violation > tolerance || objective < other_objective;
}

class LandingTnlp : public Ipopt::TNLP {
 public:
  LandingTnlp(OptimalLandingProblem& problem, std::vector<double> x0,
              const std::function<void(const IterationRecord&)>& log,
              std::vector<IterationRecord>* records)
      : problem_(problem), x_(std::move(x0)), log_(log), records_(records) {}

  /// The best point evaluated (BetterPoint: the feasible one of least objective, else the
  /// one of least constraint violation), its violation and objective.
  const std::vector<double>& best_x() const { return best_x_; }
  /// Stops the solve at the first iteration after `deadline`.
  void SetDeadline(std::chrono::steady_clock::time_point deadline) {
    deadline_ = deadline;
    has_deadline_ = true;
  }
  bool deadline_hit() const { return deadline_hit_; }
  double best_violation() const { return best_violation_; }
  double best_objective() const { return best_objective_; }

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac, Ipopt::Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = problem_.num_variables();
    m = problem_.num_constraints();
    nnz_jac = n * m;
    nnz_h = 0;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* xl, Ipopt::Number* xu, Ipopt::Index m,
                       Ipopt::Number* gl, Ipopt::Number* gu) override {
    auto finite = [](double v) { return std::isfinite(v) ? v : (v > 0 ? 2e19 : -2e19); };
    for (int i = 0; i < n; ++i) {
      xl[i] = finite(problem_.lower()[i]);
      xu[i] = finite(problem_.upper()[i]);
    }
    for (int i = 0; i < m; ++i) {
      gl[i] = finite(problem_.solver_lower(i));
      gu[i] = finite(problem_.solver_upper(i));
    }
    return true;
  }
  bool get_starting_point(Ipopt::Index, bool, Ipopt::Number* x, bool init_z, Ipopt::Number* z_L,
                          Ipopt::Number* z_U, Ipopt::Index, bool init_lambda,
                          Ipopt::Number* lambda) override {
    std::copy(x_.begin(), x_.end(), x);
    const SolverPoint* warm = problem_.warm_point();
    // warm_start_init_point asks for multipliers: the earlier run's, else zeros (IPOPT pushes
    // them to warm_start_mult_bound_push)
    const SolverPoint* known = warm != nullptr && warm->has_multipliers() ? warm : nullptr;
    auto fill = [](const std::vector<double>* from, int count, Ipopt::Number* to) {
      if (from != nullptr) std::copy(from->begin(), from->end(), to);
      else std::fill(to, to + count, 0.0);
    };
    const int n = problem_.num_variables(), m = problem_.num_constraints();
    if (init_z) {
      fill(known ? &known->lower_bound_multipliers : nullptr, n, z_L);
      fill(known ? &known->upper_bound_multipliers : nullptr, n, z_U);
    }
    if (init_lambda) fill(known ? &known->constraint_multipliers : nullptr, m, lambda);
    return true;
  }
  /// Keeps x when it is better than the best point so far (BetterPoint). The solver offers
  /// its initial point too, so a warm start that wanders off never reports a worse point than
  /// where it started.
  void Consider(const std::vector<double>& x, double violation, double objective) {
    if (!BetterPoint(violation, objective, best_violation_, best_objective_,
                     problem_.options().constraint_tolerance)) {
      return;
    }
    best_x_ = x;
    best_violation_ = violation;
    best_objective_ = objective;
  }
  // IPOPT relaxes the variable bounds by bound_relax_factor (1e-8) while it iterates and
  // projects its final point back into them. The problem is evaluated in the bounds
  // themselves, so that the reported point is one that was evaluated: 1e-8 rad of a flare
  // control can decide whether the flight lands at all (measured: IPOPT's "optimal" point on
  // 40 segments, projected, cruised to the flare's time cap 1.8 m/s outside the limits).
  const std::vector<double>& InBounds(const Ipopt::Number* x) {
    in_bounds_.assign(x, x + problem_.num_variables());
    for (std::size_t i = 0; i < in_bounds_.size(); ++i) {
      in_bounds_[i] = std::clamp(in_bounds_[i], problem_.lower()[i], problem_.upper()[i]);
    }
    return in_bounds_;
  }
  const OptimalLandingProblem::Evaluation& Eval(const Ipopt::Number* x, bool derivatives) {
    return problem_.Evaluate(InBounds(x), derivatives);
  }
  bool eval_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number& f) override {
    const auto& e = Eval(x, false);
    f = e.objective;
    return e.ok && std::isfinite(f);
  }
  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number* g) override {
    const auto& e = Eval(x, true);
    if (!e.ok) return false;
    std::copy(e.gradient.begin(), e.gradient.end(), g);
    return true;
  }
  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Number* g) override {
    const auto& e = Eval(x, false);
    if (!e.ok) return false;
    std::copy(e.g.begin(), e.g.end(), g);
    Consider(in_bounds_, problem_.MaxViolation(e.g), e.objective);  // in_bounds_: set by Eval
    return true;
  }
  bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Index m, Ipopt::Index,
                  Ipopt::Index* rows, Ipopt::Index* cols, Ipopt::Number* values) override {
    if (values == nullptr) {
      for (int i = 0; i < m; ++i) {
        for (int j = 0; j < n; ++j) {
          rows[i * n + j] = i;
          cols[i * n + j] = j;
        }
      }
      return true;
    }
    const auto& e = Eval(x, true);
    if (!e.ok) return false;
    std::copy(e.jacobian.begin(), e.jacobian.end(), values);
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number* z_L, const Ipopt::Number* z_U, Ipopt::Index m,
                         const Ipopt::Number*, const Ipopt::Number* lambda, Ipopt::Number,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    x_ = InBounds(x);  // projected by IPOPT already (honor_original_bounds); clamped for sure
    z_lower_.assign(z_L, z_L + n);
    z_upper_.assign(z_U, z_U + n);
    lambda_.assign(lambda, lambda + m);
  }
  const std::vector<double>& z_lower() const { return z_lower_; }
  const std::vector<double>& z_upper() const { return z_upper_; }
  const std::vector<double>& lambda() const { return lambda_; }
  bool intermediate_callback(Ipopt::AlgorithmMode, Ipopt::Index iter, Ipopt::Number obj,
                             Ipopt::Number inf_pr, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number d_norm, Ipopt::Number, Ipopt::Number, Ipopt::Number,
                             Ipopt::Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    IterationRecord rec{static_cast<int>(iter), obj, inf_pr, d_norm};
    records_->push_back(rec);
    if (log_) log_(rec);
    if (has_deadline_ && std::chrono::steady_clock::now() > deadline_) {
      deadline_hit_ = true;
      return false;
    }
    return true;
  }
  const std::vector<double>& x() const { return x_; }

 private:
  std::chrono::steady_clock::time_point deadline_{};
  bool has_deadline_ = false, deadline_hit_ = false;
  OptimalLandingProblem& problem_;
  std::vector<double> x_, z_lower_, z_upper_, lambda_, in_bounds_;
  std::vector<double> best_x_;
  double best_violation_ = std::numeric_limits<double>::infinity();
  double best_objective_ = std::numeric_limits<double>::infinity();
  const std::function<void(const IterationRecord&)>& log_;
  std::vector<IterationRecord>* records_;
};

}  // namespace

OptimalControlResult SolveOptimalLanding(OptimalLandingProblem& problem,
                                         const std::function<void(const IterationRecord&)>& log) {
  const auto start = std::chrono::steady_clock::now();
  double waited_s = 0.0;  // for another thread's IPOPT solve (not part of this solve's time)
  const OptimalControlOptions& o = problem.options();
  OptimalControlResult result;
  std::vector<double> x0 = problem.InitialPoint();
  double initial_violation = 0.0, initial_objective = 0.0;
  {
    const auto& e0 = problem.Evaluate(x0, false);
    result.initial_cost = e0.cost;
    result.initial_segments = e0.segments;
    initial_violation = problem.MaxViolation(e0.g);
    initial_objective = e0.objective;
  }
  // NLopt SLSQP from xs (updated in place); sets status, message and iterations
  auto run_slsqp = [&](std::vector<double>& xs) {
    // NLopt SLSQP on the same functions: bounds on g become one-sided inequalities
    const int n = problem.num_variables(), m = problem.num_constraints();
    nlopt::opt opt(nlopt::LD_SLSQP, n);
    opt.set_lower_bounds(problem.lower());
    opt.set_upper_bounds(problem.upper());
    struct Data {
      OptimalLandingProblem* problem;
      std::vector<int> rows;      // constraint index
      std::vector<double> signs;  // +1: g - upper <= 0, -1: lower - g <= 0
      std::vector<double> bounds;
      std::vector<double> scales;
      std::vector<IterationRecord>* records;
      const std::function<void(const IterationRecord&)>* log;
      int iteration = 0;
    };
    Data ineq{&problem, {}, {}, {}, {}, &result.iterations_log, &log}, eq = ineq;
    // SLSQP is sensitive to scaling: divide each constraint by its largest gradient entry at
    // the initial guess (IPOPT does the same internally)
    std::vector<double> row_scale(m, 1.0);
    {
      const auto& e0 = problem.Evaluate(xs, true);
      if (e0.ok) {
        for (int i = 0; i < m; ++i) {
          double big = 0.0;
          for (int j = 0; j < n; ++j) big = std::max(big, std::fabs(e0.jacobian[i * n + j]));
          row_scale[i] = 1.0 / std::max(1.0, big);
        }
      }
    }
    for (int i = 0; i < m; ++i) {
      const double lo = problem.solver_lower(i), hi = problem.solver_upper(i);
      if (lo == hi) {
        eq.rows.push_back(i);
        eq.signs.push_back(row_scale[i]);
        eq.bounds.push_back(lo);
        continue;
      }
      if (std::isfinite(hi)) {
        ineq.rows.push_back(i);
        ineq.signs.push_back(row_scale[i]);
        ineq.bounds.push_back(hi);
      }
      if (std::isfinite(lo)) {
        ineq.rows.push_back(i);
        ineq.signs.push_back(-row_scale[i]);
        ineq.bounds.push_back(lo);
      }
    }
    auto objective = [](unsigned n, const double* xv, double* grad, void* d) {
      auto* data = static_cast<Data*>(d);
      const auto& e = data->problem->Evaluate(std::vector<double>(xv, xv + n), grad != nullptr);
      if (!e.ok) throw nlopt::forced_stop();
      if (grad != nullptr) {
        std::copy(e.gradient.begin(), e.gradient.end(), grad);
        IterationRecord rec{++data->iteration, e.objective, data->problem->MaxViolation(e.g), 0.0};
        data->records->push_back(rec);
        if (*data->log) (*data->log)(rec);
      }
      return e.objective;
    };
    auto constraints = [](unsigned mc, double* out, unsigned n, const double* xv, double* grad,
                          void* d) {
      auto* data = static_cast<Data*>(d);
      const auto& e = data->problem->Evaluate(std::vector<double>(xv, xv + n), grad != nullptr);
      if (!e.ok) throw nlopt::forced_stop();
      for (unsigned r = 0; r < mc; ++r) {
        const int i = data->rows[r];
        out[r] = data->signs[r] * (e.g[i] - data->bounds[r]);
        if (grad != nullptr) {
          for (unsigned j = 0; j < n; ++j) grad[r * n + j] = data->signs[r] * e.jacobian[i * n + j];
        }
      }
    };
    opt.set_min_objective(objective, &ineq);
    if (!ineq.rows.empty()) {
      // tolerances in the scaled rows' units: constraint_tolerance of the unscaled constraint
      std::vector<double> tol(ineq.rows.size());
      for (std::size_t r = 0; r < tol.size(); ++r) tol[r] = 0.1 * o.constraint_tolerance * std::fabs(ineq.signs[r]);
      opt.add_inequality_mconstraint(constraints, &ineq, tol);
    }
    if (!eq.rows.empty()) {
      std::vector<double> tol(eq.rows.size());
      for (std::size_t r = 0; r < tol.size(); ++r) tol[r] = 0.1 * o.constraint_tolerance * std::fabs(eq.signs[r]);
      opt.add_equality_mconstraint(constraints, &eq, tol);
    }
    opt.set_ftol_rel(o.slsqp_ftol_rel);
    opt.set_maxeval(o.max_iterations * 5);
    double f = 0.0;
    try {
      const nlopt::result res = opt.optimize(xs, f);
      result.status = res == nlopt::MAXEVAL_REACHED ? "max_iterations" : "success";
      result.message = "NLopt SLSQP finished with code " + std::to_string(static_cast<int>(res));
    } catch (const nlopt::forced_stop&) {
      result.status = "simulation_failed";
      result.message = "NLopt SLSQP stopped: a trajectory could not be simulated";
    } catch (const std::exception& ex) {
      result.status = "solver_failed";
      result.message = std::string("NLopt SLSQP failed: ") + ex.what();
    }
    result.iterations += ineq.iteration;
  };
  std::vector<double> x = x0;
  if (o.solver == NlpSolver::kIpopt) {
    // one IPOPT solve at a time in a process: MUMPS, its linear solver, keeps state in
    // Fortran module variables and is not thread-safe (the gradients' segment integrations
    // still run on options.threads threads). The lock outlives the application and the NLP.
    static std::mutex ipopt_mutex;
    const auto wait_start = std::chrono::steady_clock::now();
    std::lock_guard<std::mutex> ipopt_lock(ipopt_mutex);
    waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wait_start).count();
    // no console journal: IPOPT would print option documentation on stdout for a rejected option
    Ipopt::SmartPtr<Ipopt::IpoptApplication> app = new Ipopt::IpoptApplication(/*create_console_out=*/false);
    app->Options()->SetIntegerValue("print_level", 0);
    app->Options()->SetStringValue("sb", "yes");
    app->Options()->SetStringValue("hessian_approximation", "limited-memory");
    app->Options()->SetNumericValue("tol", o.tolerance);
    app->Options()->SetNumericValue("constr_viol_tol", o.constraint_tolerance);
    app->Options()->SetNumericValue("acceptable_constr_viol_tol", o.constraint_tolerance);
    app->Options()->SetIntegerValue("max_iter", o.max_iterations);
    app->Options()->SetStringValue("mu_strategy", "adaptive");
    // the first quasi-Newton steps are 1 / init_val of the gradient: small, since the touchdown
    // speeds are sharply nonlinear in the flare controls (1 gives steps of a radian)
    app->Options()->SetNumericValue("limited_memory_init_val", o.lbfgs_initial_hessian);
    if (problem.warm_started()) {
      // resume where the earlier run ended: its multipliers (zeros when the solution has
      // none), the point left where it is instead of pushed 1 % into the bounds (IPOPT's
      // warm-start settings; the config's [optimal_control.ipopt] table may override them)
      app->Options()->SetStringValue("warm_start_init_point", "yes");
      for (const char* name : {"warm_start_bound_push", "warm_start_bound_frac", "warm_start_slack_bound_push",
                               "warm_start_slack_bound_frac", "warm_start_mult_bound_push"}) {
        app->Options()->SetNumericValue(name, 1e-9);
      }
      app->Options()->SetNumericValue("mu_init", 1e-6);
    }
    for (const auto& opt : o.ipopt_options) {
      bool ok = false;
      switch (opt.type) {
        case OptimalControlOptions::SolverOption::Type::kInteger:
          ok = app->Options()->SetIntegerValue(opt.name, static_cast<int>(opt.number));
          break;
        case OptimalControlOptions::SolverOption::Type::kNumber:
          ok = app->Options()->SetNumericValue(opt.name, opt.number);
          break;
        case OptimalControlOptions::SolverOption::Type::kString:
          ok = app->Options()->SetStringValue(opt.name, opt.text);
          break;
      }
      Require(ok, "optimal_control.ipopt." + opt.name, opt.text, "IPOPT rejected this option or value");
    }
    if (app->Initialize() != Ipopt::Solve_Succeeded) {
      throw std::runtime_error("IPOPT failed to initialise");
    }
    Ipopt::SmartPtr<LandingTnlp> nlp = new LandingTnlp(problem, x0, log, &result.iterations_log);
    if (o.max_wall_s > 0.0) {
      nlp->SetDeadline(std::chrono::steady_clock::now() +
                       std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(o.max_wall_s)));
    }
    nlp->Consider(x0, initial_violation, initial_objective);
    const Ipopt::ApplicationReturnStatus status = app->OptimizeTNLP(nlp);
    x = nlp->x();
    bool last_iterate = true;  // whether x is IPOPT's own last iterate (its multipliers' point)
    result.iterations = static_cast<int>(result.iterations_log.size()) - 1;
    const auto it = IpoptStatusTable().find(status);
    result.status = it != IpoptStatusTable().end() ? it->second.first : "ipopt_status_" + std::to_string(status);
    result.success = it != IpoptStatusTable().end() && it->second.second;
    result.message = std::string("IPOPT: ") + IpoptMessage(status);
    if (nlp->deadline_hit()) {
      result.status = "max_wall_time";
      result.message = "IPOPT: stopped at optimal_control.max_wall_s (" + std::to_string(o.max_wall_s) + " s)";
    }
    // a run without success reports the best point it evaluated (the feasible one of least
    // cost, else the least violation it reached) when that is better than its last iterate
    if (!result.success && !nlp->best_x().empty()) {
      const auto& last = problem.Evaluate(x, false);
      if (BetterPoint(nlp->best_violation(), nlp->best_objective(), problem.MaxViolation(last.g),
                      last.objective, o.constraint_tolerance)) {
        x = nlp->best_x();
        last_iterate = false;
        result.best_evaluated_point = true;
        result.message += nlp->best_violation() <= o.constraint_tolerance
                              ? "; the solution reported is the feasible point of least cost evaluated"
                              : "; the solution reported is the point of least constraint violation";
      }
    }
    if (last_iterate && nlp->lambda().size() == static_cast<std::size_t>(problem.num_constraints())) {
      result.final_point.constraint_multipliers = nlp->lambda();
      result.final_point.lower_bound_multipliers = nlp->z_lower();
      result.final_point.upper_bound_multipliers = nlp->z_upper();
    }
  } else {
    run_slsqp(x);
  }
  const auto& e = problem.Evaluate(x, false);
  if (!e.ok) {
    // the solver stopped at a point that cannot be flown: report the initial guess's numbers
    result.success = false;
    result.status = "simulation_failed";
    result.message += "; the final point cannot be simulated (" + e.message + ")";
  }
  result.cost = e.cost;
  result.objective = e.objective;
  result.max_violation = problem.MaxViolation(e.g);
  if (o.solver == NlpSolver::kSlsqp && result.status == "success") {
    // NLopt reports success on its own tolerances; hold it to the constraint tolerance
    result.success = result.max_violation <= 10.0 * o.constraint_tolerance;
    if (!result.success) {
      result.status = "infeasible";
      result.message += " but constraints are violated";
    }
  }
  if (result.success && result.max_violation > o.constraint_tolerance) {
    result.success = false;
    result.status = "infeasible";
  }
  result.final_point.x = x;
  result.final_point.cost_reference = problem.cost_reference();
  result.final_point.peak_reference = problem.peak_reference();
  result.segments = e.segments;
  result.touchdown = e.touchdown;
  result.touchdown_time_s = e.touchdown_time_s;
  result.vertical_speed_ms = e.vertical_speed_ms;
  result.horizontal_speed_ms = e.horizontal_speed_ms;
  result.horizon_scale = problem.HorizonScale(x);
  result.flare_altitude_m = problem.FlareAltitudeM(x);
  result.constraint_names = problem.constraint_names();
  result.constraint_values = e.g;
  result.simulations = problem.simulations();
  result.sensitivity_fallbacks = problem.sensitivity_fallbacks();
  result.gradient_evaluations = problem.gradient_evaluations();
  result.cost_evaluations = problem.value_evaluations() + problem.gradient_evaluations();
  result.constraint_evaluations = result.cost_evaluations;
  result.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() - waited_s;
  return result;
}

}  // namespace titanrl
