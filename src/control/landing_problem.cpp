#include <algorithm>
#include <cmath>
#include <limits>

#include "control/optimal_control.h"
#include "control/problem_scales.h"
#include "util/error.h"
#include "util/parallel.h"

namespace titanrl {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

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
            "must be at least the planet's radius (" + std::to_string(model_->planet().radius_km) +
                " km)");
  }

  const VehicleParams& vehicle = model_->vehicle();
  initial_mass_kg_ = o.initial_mass_kg > 0.0 ? o.initial_mass_kg : vehicle.mass_kg;
  if (vehicle.depletes_mass()) {
    Require(initial_mass_kg_ >= vehicle.dry_mass_kg() && initial_mass_kg_ <= vehicle.mass_kg,
            "optimal_control.initial_mass_kg", o.initial_mass_kg,
            "must be 0 (the vehicle's full mass) or within the dry mass (" +
                std::to_string(vehicle.dry_mass_kg()) + " kg) and vehicle.mass_kg");
  } else {
    initial_mass_kg_ = vehicle.mass_kg;  // the chapter's constant mass
  }

  // decision vector
  n_controls_ = o.controls == ControlSet::kAlphaThrust ? 2 : 1;
  thrust_scale_n_ = std::max(o.bounds.thrust_max_n, 1.0);
  for (int k = 0; k < N; ++k) {
    x_lower_.push_back(o.bounds.alpha_min_deg * kDegToRad);
    x_upper_.push_back(o.bounds.alpha_max_deg * kDegToRad);
    if (n_controls_ == 2) {
      x_lower_.push_back(o.bounds.thrust_min_n / thrust_scale_n_);
      x_upper_.push_back(o.bounds.thrust_max_n / thrust_scale_n_);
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

  LayOutConstraints();
}

// The constraint rows, block by block (RowLayout), with their names and bounds; EvaluateExact
// fills each block.
void OptimalLandingProblem::LayOutConstraints() {
  const OptimalControlOptions& o = options_;
  const int N = o.segments;
  const bool book = o.terminal == TerminalCondition::kBook;
  const bool flare = !book && o.flare;
  int* block = nullptr;
  auto add = [&](const std::string& name, double lo, double hi) {
    ++*block;
    g_names_.push_back(name);
    g_lower_.push_back(lo);
    g_upper_.push_back(hi);
  };
  block = &layout_.continuity;
  if (index_nodes_ >= 0) {
    for (int k = 0; k + 1 < N; ++k) {
      for (const char* c : {"h", "ur", "ut"})
        add("continuity[" + std::to_string(k) + "]." + c, 0.0, 0.0);
    }
  }
  block = &layout_.terminal;
  if (book) {
    add("final_altitude_m", 0.0, 0.0);
    add("final_radial_speed_ms", 0.0, 0.0);
    add("final_tangential_speed_ms", 0.0, 0.0);
    if (model_->vehicle().depletes_mass()) add("propellant_left_kg", o.propellant_reserve_kg, kInf);
  } else {
    block = &layout_.clearance;
    for (int k = 0; k < N; ++k) {
      if (kinds_[k] == Kind::kGridded) add("clearance_m[" + std::to_string(k) + "]", 0.0, kInf);
    }
    block = &layout_.flare;
    if (flare) add("grid_end_above_flare_m", 0.0, kInf);
    block = &layout_.terminal;
    // the flight must have reached the ground (h = 0 at contact, so the row is flat there):
    // an inequality with room, not a degenerate equality with a zero gradient
    add("touchdown_altitude_m", -kInf, 0.01);
    add("touchdown_vertical_speed_ms", -kInf, o.touchdown.max_vertical_speed_ms);
    add("touchdown_horizontal_speed_ms", -o.touchdown.max_horizontal_speed_ms,
        o.touchdown.max_horizontal_speed_ms);
    if (model_->vehicle().depletes_mass()) add("propellant_left_kg", o.propellant_reserve_kg, kInf);
    if (o.target.enabled)
      add("touchdown_miss_m", -o.target.plan_tolerance_m, o.target.plan_tolerance_m);
  }
  block = &layout_.peak;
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
  u.thrust_n =
      n_controls_ == 2 ? x[k * n_controls_ + 1] * thrust_scale_n_ : options_.bounds.fixed_thrust_n;
  return u;
}

void OptimalLandingProblem::SetWarmStart(const std::vector<Controls>& controls,
                                         double horizon_scale, double flare_altitude_m) {
  Require(static_cast<int>(controls.size()) == options_.segments,
          "optimal_control.warm_start segments", controls.size(),
          "must equal optimal_control.segments (" + std::to_string(options_.segments) + ")");
  warm_controls_ = controls;
  warm_scale_ = horizon_scale;
  warm_flare_m_ = flare_altitude_m;
}

bool OptimalLandingProblem::SetWarmStartPoint(const SolverPoint& point) {
  const std::size_t n = static_cast<std::size_t>(n_), m = static_cast<std::size_t>(m_);
  if (point.x.size() != n || !(point.cost_reference > 0.0) || !(point.peak_reference > 0.0))
    return false;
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
    std::vector<double> out(v.begin() + dropped * n_controls_,
                            v.begin() + (N + dropped) * n_controls_);
    const int scalars_end = index_nodes_ >= 0 ? index_nodes_ : n_;
    const int scalars = scalars_end - N * n_controls_;
    const auto scalars_begin = v.begin() + (N + dropped) * n_controls_;
    out.insert(out.end(), scalars_begin, scalars_begin + scalars);
    if (index_nodes_ >= 0) out.insert(out.end(), scalars_begin + scalars + 3 * dropped, v.end());
    return out;
  };
  shifted.x = shift_x(point.x);
  if (point.has_multipliers()) {
    const int old_m = m_ + dropped * ((index_nodes_ >= 0 ? 3 : 0) +
                                      (options_.terminal == TerminalCondition::kTouchdown ? 1 : 0) +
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
    const RunResult r = Fly(sim, o.start_time_s, x0_, MakeScheduleLaw(ScheduleOf(e.segments)),
                            o.start_time_s + 1e7, nullptr, initial_mass_kg_);
    peak_reference_ = std::max(r.peaks.heating_rate, 1e-300);
    x[index_peak_] = 1.0;
  }
  if (index_nodes_ >= 0) {
    // node k is the state at the start of segment k of the single-shooting pass (the
    // problem's own integration, so that the guess is continuous in it)
    for (int k = 1; k < o.segments; ++k) {
      for (int i = 0; i < 3; ++i) {
        x[index_nodes_ + 3 * (k - 1) + i] = e.segment_starts[k][i] / kNodeScale[i];
      }
    }
  }
  cached_x_.clear();
  return x;
}

double OptimalLandingProblem::solver_lower(int i) const {
  const bool inequality = g_lower_[i] != g_upper_[i];
  return inequality && std::isfinite(g_lower_[i]) ? g_lower_[i] + options_.constraint_margin
                                                  : g_lower_[i];
}

double OptimalLandingProblem::solver_upper(int i) const {
  const bool inequality = g_lower_[i] != g_upper_[i];
  return inequality && std::isfinite(g_upper_[i]) ? g_upper_[i] - options_.constraint_margin
                                                  : g_upper_[i];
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
      EvaluateExact(x, true, &d, &e.segment_starts, &e.segment_start_masses_kg);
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

OptimalLandingProblem::SegmentArgs OptimalLandingProblem::ArgsOf(const std::vector<double>& x,
                                                                 int k, int grid_index) const {
  SegmentArgs a;
  a.u = SegmentControls(x, k);
  if (kinds_[k] == Kind::kGridded) {
    a.duration_s = HorizonScale(x) * grid_s_[grid_index];
    // the book formulation has no touchdown segment: its flight ends wherever it meets the
    // ground (docs/model.md), and the remaining segments have zero length
    if (options_.terminal == TerminalCondition::kBook) a.end = SegmentEnd::kDurationOrGround;
  } else if (kinds_[k] == Kind::kApproach) {
    a.end = SegmentEnd::kAltitude;
  } else {
    a.end = SegmentEnd::kGround;
  }
  // an approach or flare that never reaches its event (controls that cruise) stops here
  a.cap_s = kinds_[k] == Kind::kLast && index_flare_ >= 0 ? options_.max_flare_s
                                                          : options_.max_approach_s;
  return a;
}

}  // namespace titanrl
