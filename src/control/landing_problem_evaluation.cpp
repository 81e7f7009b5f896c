#include "control/optimal_control.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "control/problem_scales.h"
#include "util/error.h"
#include "util/parallel.h"

namespace titanrl {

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
  const double flare_km = FlareAltitudeM(x) / kMetersPerKm;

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
    RunWorkers(workers, work);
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
          for (int i = 0; i < 6; ++i) De[i][index_flare_] += r.dz_dtarget[i] / kMetersPerKm;
          d_duration[index_flare_] += r.dduration_dtarget / kMetersPerKm;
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
      for (double& v : grad) v *= kMetersPerKm;
      // clearance rows follow the continuity rows: remember them
      clearance_values.push_back(low_km * kMetersPerKm - o.clearance_m);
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
    push_final(0, kMetersPerKm);  // altitude, m
    push_final(1, kMetersPerKm);  // radial speed, m/s
    push_final(2, kMetersPerKm);  // tangential speed, m/s
  } else {
    for (std::size_t i = 0; i < clearance_values.size(); ++i) {
      push(clearance_values[i], derivatives ? &clearance_grads[i] : nullptr);
    }
    if (index_flare_ >= 0) {
      Row grad;
      if (derivatives) {
        grad = d_grid_end_h;
        for (double& v : grad) v *= kMetersPerKm;
        grad[index_flare_] -= 1.0;
      }
      push(x_grid_end[0] * kMetersPerKm - FlareAltitudeM(x), derivatives ? &grad : nullptr);
    }
    push_final(0, kMetersPerKm);   // touchdown altitude, m
    push_final(1, -kMetersPerKm);  // vertical speed, m/s down
    push_final(2, kMetersPerKm);   // horizontal speed, m/s
  }
  for (std::size_t i = 0; i < peaks.size(); ++i) {
    push(peaks[i] - x[index_peak_], derivatives ? &peak_grads[i] : nullptr);
  }

  // cost
  e->touchdown = last.end == SegmentEnd::kGround;
  e->touchdown_time_s = o.start_time_s + T;
  e->vertical_speed_ms = -kMetersPerKm * last.z[1];
  e->horizontal_speed_ms = kMetersPerKm * last.z[2];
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
                          (2.0 * a * (-kMetersPerKm * De[1][j]) / o.max_vertical_speed_ms +
                           2.0 * b * (kMetersPerKm * De[2][j]) / o.max_horizontal_speed_ms);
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

}  // namespace titanrl
