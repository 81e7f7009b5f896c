#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <tuple>

#include "control/optimal_control.h"
#include "control/problem_scales.h"
#include "util/error.h"
#include "util/parallel.h"

namespace titanrl {

namespace {

using Row = std::vector<double>;

// sum_c dcol[c] * d(column c)/dx: a segment's sensitivity to its columns (alpha, thrust and
// the start state) chained into the decision vector. `alpha` and `thrust` are the segment's
// control columns in x (thrust -1 when it has none), `d_start` the gradients of the start
// state and mass.
void ColumnGradient(const double* dcol, int alpha, int thrust, double thrust_scale_n,
                    const std::array<Row, 4>& d_start, Row& out) {
  std::fill(out.begin(), out.end(), 0.0);
  out[alpha] += dcol[0];
  if (thrust >= 0) out[thrust] += dcol[1] * thrust_scale_n;
  for (int c = 2; c < kSensitivityColumns; ++c) {
    const double v = dcol[c];
    if (v == 0.0) continue;
    const Row& src = d_start[c - 2];
    for (std::size_t j = 0; j < out.size(); ++j) out[j] += v * src[j];
  }
}

}  // namespace

// The flight along the segments so far, with the gradients of each quantity with respect to
// the decision vector (empty rows without derivatives).
struct OptimalLandingProblem::Chain {
  explicit Chain(int n) {
    for (Row& r : d_start) r.assign(n, 0.0);
    for (Row& r : d_integrals) r.assign(n, 0.0);
    for (Row& r : d_end) r.assign(n, 0.0);
    d_duration.assign(n, 0.0);
    d_downrange.assign(n, 0.0);
    d_grid_end_altitude.assign(n, 0.0);
  }
  State start{};                                 ///< the current segment's start
  double start_mass_kg = 0.0;                    ///< and its mass
  std::array<Row, 4> d_start;                    ///< d (start, start mass) / dx
  std::array<Row, SegmentState{}.size()> d_end;  ///< d end z / dx of the segment just flown
  double integrals[3] = {0.0, 0.0, 0.0};  ///< heat load, dynamic pressure and temperature integrals
  std::array<Row, 3> d_integrals;
  double duration_s = 0.0;  ///< flight time so far
  Row d_duration;
  double downrange_km = 0.0;  ///< ground distance flown so far (from the problem's start)
  Row d_downrange;
  State grid_end{};  ///< end of the last gridded segment (the start when none)
  Row d_grid_end_altitude;
  SegmentResult last;  ///< the last segment flown
};

// One constraint row: its value and, with derivatives, its gradient.
struct OptimalLandingProblem::ConstraintRow {
  double value = 0.0;
  Row grad;
};

// The rows of an evaluation by block (the layout's blocks, in its order).
struct OptimalLandingProblem::ConstraintRows {
  std::vector<ConstraintRow> continuity, clearance, flare, terminal, peak;
};

std::vector<SegmentResult> OptimalLandingProblem::RunSegmentsInParallel(
    const std::vector<SegmentArgs>& args, double flare_km, const std::vector<State>& starts,
    const std::vector<double>& start_masses_kg) {
  const int N = static_cast<int>(args.size());
  std::vector<SegmentResult> results(N);
  const int workers = 1 + static_cast<int>(helpers_.size());
  RunWorkers(workers, [&](int worker) {
    SegmentIntegrator& integrator = worker == 0 ? integrator_ : *helpers_[worker - 1];
    for (int k = worker; k < N; k += workers) {
      const SegmentArgs& a = args[k];
      results[k] = integrator.Run(starts[k], start_masses_kg[k], a.u, a.end, a.duration_s, flare_km,
                                  a.cap_s, true);
    }
  });
  // segments of a flight that has ended (no right-hand side evaluated) are no simulations
  for (const SegmentResult& r : results) simulations_ += r.rhs_evaluations > 0 ? 1 : 0;
  return results;
}

void OptimalLandingProblem::ChainSegment(int k, int grid_index, const SegmentResult& r, Chain* c,
                                         Row* d_duration) const {
  const int alpha = k * n_controls_, thrust = n_controls_ == 2 ? alpha + 1 : -1;
  for (int i = 0; i < static_cast<int>(c->d_end.size()); ++i) {
    double dcol[kSensitivityColumns];
    for (int col = 0; col < kSensitivityColumns; ++col) dcol[col] = r.dz[col][i];
    ColumnGradient(dcol, alpha, thrust, thrust_scale_n_, c->d_start, c->d_end[i]);
  }
  if (kinds_[k] == Kind::kGridded && r.end == SegmentEnd::kDuration) {
    if (index_scale_ >= 0) {
      const double per_unit = grid_s_[grid_index] / kPercent;
      for (int i = 0; i < static_cast<int>(c->d_end.size()); ++i)
        c->d_end[i][index_scale_] += r.dz_dduration[i] * per_unit;
      (*d_duration)[index_scale_] = per_unit;
    }
  } else {
    ColumnGradient(r.dduration, alpha, thrust, thrust_scale_n_, c->d_start, *d_duration);
    if (kinds_[k] == Kind::kApproach && index_flare_ >= 0) {
      for (int i = 0; i < static_cast<int>(c->d_end.size()); ++i)
        c->d_end[i][index_flare_] += r.dz_dtarget[i] / kMetersPerKm;
      (*d_duration)[index_flare_] += r.dduration_dtarget / kMetersPerKm;
    }
  }
}

void OptimalLandingProblem::AppendSegmentRows(int k, const std::vector<double>& x,
                                              const SegmentResult& r, bool derivatives, Chain* c,
                                              ConstraintRows* rows) const {
  const int n = n_;
  // multiple shooting: continuity with the next node
  if (index_nodes_ >= 0 && k + 1 < options_.segments) {
    for (int i = 0; i < 3; ++i) {
      const int col = index_nodes_ + 3 * k + i;
      ConstraintRow row;
      row.value = (r.z[i] - x[col] * kNodeScale[i]) / kNodeScale[i];
      if (derivatives) {
        row.grad = c->d_end[i];
        row.grad[col] -= kNodeScale[i];
        for (double& v : row.grad) v /= kNodeScale[i];
      }
      rows->continuity.push_back(std::move(row));
    }
  }
  if (index_peak_ >= 0) {
    ConstraintRow row;
    row.value = model_->Point(r.z.data()).heating_rate /
                peak_reference_;  // the peak variable subtracted last
    if (derivatives) {
      // gradient of the heating rate with respect to the end state by central differences
      row.grad.assign(n, 0.0);
      for (int i = 0; i < 3; ++i) {
        SegmentState zp = r.z, zm = r.z;
        const double h = 1e-7 * std::max(std::fabs(r.z[i]), i == 0 ? 1.0 : 1e-3);
        zp[i] += h;
        zm[i] -= h;
        const double dp =
            (model_->Point(zp.data()).heating_rate - model_->Point(zm.data()).heating_rate) /
            (2.0 * h) / peak_reference_;
        for (int j = 0; j < n; ++j) row.grad[j] += dp * c->d_end[i][j];
      }
      row.grad[index_peak_] -= 1.0;
    }
    rows->peak.push_back(std::move(row));
  }
  // lowest point of a gridded segment: its end or an interior minimum
  if (options_.terminal == TerminalCondition::kTouchdown && kinds_[k] == Kind::kGridded) {
    ConstraintRow row;
    row.grad.assign(derivatives ? n : 0, 0.0);
    double low_km = r.z[0];
    if (r.has_minimum && r.minimum_altitude_km < low_km) {
      low_km = r.minimum_altitude_km;
      if (derivatives) {
        const int alpha = k * n_controls_, thrust = n_controls_ == 2 ? alpha + 1 : -1;
        ColumnGradient(r.dminimum, alpha, thrust, thrust_scale_n_, c->d_start, row.grad);
      }
    } else if (derivatives) {
      row.grad = c->d_end[0];
    }
    for (double& v : row.grad) v *= kMetersPerKm;
    row.value = low_km * kMetersPerKm - options_.clearance_m;
    rows->clearance.push_back(std::move(row));
    c->grid_end = {r.z[0], r.z[1], r.z[2]};
    if (derivatives) c->d_grid_end_altitude = c->d_end[0];
  }
}

void OptimalLandingProblem::AppendTerminalRows(const std::vector<double>& x, bool derivatives,
                                               const Chain& c, ConstraintRows* rows) const {
  // a component of the final state times a unit factor, with its gradient
  auto final_row = [&](int component, double factor) {
    ConstraintRow row;
    row.value = c.last.z[component] * factor;
    if (derivatives) {
      row.grad = c.d_end[component];
      for (double& v : row.grad) v *= factor;
    }
    rows->terminal.push_back(std::move(row));
  };
  if (options_.terminal == TerminalCondition::kBook) {
    final_row(0, kMetersPerKm);  // altitude, m
    final_row(1, kMetersPerKm);  // radial speed, m/s
    final_row(2, kMetersPerKm);  // tangential speed, m/s
    AppendPropellantRow(derivatives, c, rows);
    return;
  }
  if (index_flare_ >= 0) {
    ConstraintRow row;
    row.value = c.grid_end[0] * kMetersPerKm - FlareAltitudeM(x);
    if (derivatives) {
      row.grad = c.d_grid_end_altitude;
      for (double& v : row.grad) v *= kMetersPerKm;
      row.grad[index_flare_] -= 1.0;
    }
    rows->flare.push_back(std::move(row));
  }
  final_row(0, kMetersPerKm);   // touchdown altitude, m
  final_row(1, -kMetersPerKm);  // vertical speed, m/s down
  final_row(2, kMetersPerKm);   // horizontal speed, m/s
  AppendPropellantRow(derivatives, c, rows);
  if (options_.target.enabled) {
    // the touchdown's distance from the site along the ground track, m (positive beyond it)
    ConstraintRow row;
    row.value = options_.target.MissM(options_.initial_downrange_km + c.downrange_km);
    if (derivatives) {
      row.grad = c.d_downrange;
      for (double& v : row.grad) v *= kMetersPerKm;
    }
    rows->terminal.push_back(std::move(row));
  }
}

void OptimalLandingProblem::AppendPropellantRow(bool derivatives, const Chain& c,
                                                ConstraintRows* rows) const {
  if (!model_->vehicle().depletes_mass()) return;
  // the flight burns at most what the vehicle carries: the final mass at least the dry mass
  ConstraintRow row;
  row.value = c.start_mass_kg - model_->vehicle().dry_mass_kg();
  if (derivatives) row.grad = c.d_start[3];
  rows->terminal.push_back(std::move(row));
}

void OptimalLandingProblem::EvaluateCost(const std::vector<double>& x, bool derivatives,
                                         const Chain& c, Evaluation* e) const {
  const OptimalControlOptions& o = options_;
  const int n = n_;
  const double T = c.duration_s;
  const double* Q = c.integrals;
  e->touchdown = c.last.end == SegmentEnd::kGround;
  e->touchdown_time_s = o.start_time_s + T;
  e->vertical_speed_ms = -kMetersPerKm * c.last.z[1];
  e->horizontal_speed_ms = kMetersPerKm * c.last.z[2];
  e->heat_load = Q[0];
  Row grad(derivatives ? n : 0, 0.0);
  switch (o.cost) {
    case CostKind::kHeatLoad:
      e->cost = Q[0];
      if (derivatives) grad = c.d_integrals[0];
      break;
    case CostKind::kMeanHeatingRate:
    case CostKind::kMeanDynamicPressure:
    case CostKind::kMeanStagnationTemperature: {
      const int i = o.cost == CostKind::kMeanHeatingRate       ? 0
                    : o.cost == CostKind::kMeanDynamicPressure ? 1
                                                               : 2;
      e->cost = Q[i] / T;
      if (derivatives) {
        for (int j = 0; j < n; ++j)
          grad[j] = (c.d_integrals[i][j] * T - Q[i] * c.d_duration[j]) / (T * T);
      }
      break;
    }
    case CostKind::kPeakHeatingRate:
      e->cost = x[index_peak_] * peak_reference_;
      if (derivatives) grad[index_peak_] = peak_reference_;
      break;
    case CostKind::kMinDownrange:
    case CostKind::kMaxDownrange: {
      const double sign = o.cost == CostKind::kMinDownrange ? 1.0 : -1.0;
      e->cost = sign * (o.initial_downrange_km + c.downrange_km);
      if (derivatives) {
        for (int j = 0; j < n; ++j) grad[j] = sign * c.d_downrange[j];
      }
      break;
    }
  }
  e->objective = e->cost / cost_reference_;
  if (derivatives) {
    for (int j = 0; j < n; ++j) e->gradient[j] = grad[j] / cost_reference_;
  }
  if (o.touchdown_speed_weight > 0.0) {
    const double a = e->vertical_speed_ms / o.touchdown.max_vertical_speed_ms;
    const double b = e->horizontal_speed_ms / o.touchdown.max_horizontal_speed_ms;
    e->objective += o.touchdown_speed_weight * (a * a + b * b);
    if (derivatives) {
      for (int j = 0; j < n; ++j) {
        e->gradient[j] +=
            o.touchdown_speed_weight *
            (2.0 * a * (-kMetersPerKm * c.d_end[1][j]) / o.touchdown.max_vertical_speed_ms +
             2.0 * b * (kMetersPerKm * c.d_end[2][j]) / o.touchdown.max_horizontal_speed_ms);
      }
    }
  }
}

void OptimalLandingProblem::EvaluateExact(const std::vector<double>& x, bool derivatives,
                                          Evaluation* e, const std::vector<State>* starts,
                                          const std::vector<double>* start_masses_kg) {
  const OptimalControlOptions& o = options_;
  const int N = o.segments;
  const int n = n_;
  e->ok = false;
  e->g.clear();
  e->segments.clear();
  e->segment_starts.clear();
  e->segment_start_masses_kg.clear();
  if (derivatives) {
    e->gradient.assign(n, 0.0);
    e->jacobian.assign(static_cast<std::size_t>(m_) * n, 0.0);
  }
  const double flare_km = FlareAltitudeM(x) / kMetersPerKm;
  Chain c(derivatives ? n : 0);
  c.start = x0_;
  c.start_mass_kg = initial_mass_kg_;
  c.grid_end = x0_;  // the start when no segment is gridded (a re-plan of the approach)
  ConstraintRows rows;

  std::vector<SegmentArgs> args;  // controls, end and duration of each segment
  for (int k = 0, g = 0; k < N; ++k) {
    args.push_back(ArgsOf(x, k, g));
    if (kinds_[k] == Kind::kGridded) ++g;
  }
  // sensitivity runs of all segments at once, from the values run's start states
  std::vector<SegmentResult> parallel;
  if (derivatives && starts != nullptr && static_cast<int>(starts->size()) == N &&
      start_masses_kg != nullptr && static_cast<int>(start_masses_kg->size()) == N) {
    parallel = RunSegmentsInParallel(args, flare_km, *starts, *start_masses_kg);
  }
  int grid_index = 0;
  for (int k = 0; k < N; ++k) {
    // start state: the previous end, or a node (multiple shooting)
    if (k > 0 && index_nodes_ >= 0) {
      for (int i = 0; i < 3; ++i) {
        const int col = index_nodes_ + 3 * (k - 1) + i;
        c.start[i] = x[col] * kNodeScale[i];
        if (derivatives) {
          std::fill(c.d_start[i].begin(), c.d_start[i].end(), 0.0);
          c.d_start[i][col] = kNodeScale[i];
        }
      }
    }
    const SegmentArgs& a = args[k];
    e->segment_starts.push_back(c.start);
    e->segment_start_masses_kg.push_back(c.start_mass_kg);
    const SegmentResult r = parallel.empty()
                                ? integrator_.Run(c.start, c.start_mass_kg, a.u, a.end,
                                                  a.duration_s, flare_km, a.cap_s, derivatives)
                                : std::move(parallel[k]);
    if (parallel.empty() && r.rhs_evaluations > 0) ++simulations_;
    if (!r.ok) {
      e->message = "segment " + std::to_string(k) + ": " + r.message;
      return;
    }
    // derivatives of the end: the segment's sensitivities chained through the start state
    Row d_duration(derivatives ? n : 0, 0.0);
    if (derivatives) ChainSegment(k, grid_index, r, &c, &d_duration);
    SolutionSegment seg;
    seg.start_s = o.start_time_s + c.duration_s;
    seg.duration_s = r.duration_s;
    seg.controls = a.u;
    seg.ends = r.end == SegmentEnd::kGround || kinds_[k] == Kind::kLast ? SegmentEnding::kGround
               : kinds_[k] == Kind::kApproach ? SegmentEnding::kFlareAltitude
                                              : SegmentEnding::kTime;
    e->segments.push_back(seg);
    c.duration_s += r.duration_s;
    for (int i = 0; i < 3; ++i) c.integrals[i] += r.z[3 + i];
    c.downrange_km += r.z[kSegmentDownrange];
    if (derivatives) {
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < n; ++j) c.d_integrals[i][j] += c.d_end[3 + i][j];
      }
      for (int j = 0; j < n; ++j) c.d_downrange[j] += c.d_end[kSegmentDownrange][j];
      for (int j = 0; j < n; ++j) c.d_duration[j] += d_duration[j];
    }
    AppendSegmentRows(k, x, r, derivatives, &c, &rows);
    if (kinds_[k] == Kind::kGridded) ++grid_index;
    c.last = r;
    // the next segment starts where this one ended
    c.start = {r.z[0], r.z[1], r.z[2]};
    c.start_mass_kg = r.z[kSegmentMass];
    if (derivatives) {
      for (int i = 0; i < 3; ++i) c.d_start[i] = c.d_end[i];
      c.d_start[3] = c.d_end[kSegmentMass];
    }
  }
  e->final_mass_kg = c.start_mass_kg;
  e->downrange_km = options_.initial_downrange_km + c.downrange_km;
  AppendTerminalRows(x, derivatives, c, &rows);
  for (ConstraintRow& row : rows.peak) row.value -= x[index_peak_];
  EvaluateCost(x, derivatives, c, e);

  // the rows in the layout's order, each block checked against the layout's count
  std::string mismatch;
  for (const auto& [block, name, count] :
       {std::tuple{&rows.continuity, "continuity", layout_.continuity},
        {&rows.clearance, "clearance", layout_.clearance},
        {&rows.flare, "flare", layout_.flare},
        {&rows.terminal, "terminal", layout_.terminal},
        {&rows.peak, "peak", layout_.peak}}) {
    const bool skipped = initial_pass_ && block == &rows.continuity;  // single shooting: no nodes
    if (!skipped && static_cast<int>(block->size()) != count) {
      mismatch += std::string(mismatch.empty() ? "" : ", ") + name + " " +
                  std::to_string(block->size()) + " of " + std::to_string(count);
    }
    for (ConstraintRow& row : *block) {
      if (derivatives && static_cast<int>(e->g.size()) < m_) {
        row.grad.resize(n, 0.0);
        std::copy(row.grad.begin(), row.grad.end(),
                  e->jacobian.begin() + static_cast<std::ptrdiff_t>(e->g.size()) * n);
      }
      e->g.push_back(row.value);
    }
  }
  e->ok = mismatch.empty();
  if (!e->ok)
    e->message = "internal error: constraint rows (" + mismatch + ") do not match the layout";
}

}  // namespace titanrl
