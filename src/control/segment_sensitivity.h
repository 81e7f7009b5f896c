#pragma once
// One constant-control segment of a trajectory and the exact first derivatives of its end
// with respect to its initial state and its controls: forward sensitivities integrated with
// the state by the Simulator's integrator (CVODES Adams or BDF, or ARKODE's explicit
// Dormand-Prince pair; right-hand sides from the model's exact Jacobian). A segment ends after
// a duration, when the altitude falls to a target (the start of a flare), or at ground
// contact; at a state-dependent end the event-time correction is applied. The optimal-control
// transcriptions chain these per-segment maps, so a full gradient costs a few simulations
// instead of one simulation per decision variable.

#include <array>
#include <memory>
#include <string>

#include "sim/simulator.h"

namespace titanrl {

/// z = [h km, ur km/s, ut km/s, heat load, q integral Pa s, T0 integral K s, mass kg,
/// downrange km] of the segment (the integrals and the downrange start at zero with each
/// segment).
using SegmentState = std::array<double, 8>;
/// The indices of the mass and of the downrange in z.
inline constexpr int kSegmentMass = 6;
inline constexpr int kSegmentDownrange = 7;

/// Derivative columns: 0 alpha (rad), 1 thrust (N), 2..4 initial h, ur, ut, 5 initial mass (kg).
inline constexpr int kSensitivityColumns = 6;

enum class SegmentEnd {
  kDuration,  ///< after a fixed time
  kAltitude,  ///< when the altitude falls through a target
  kGround,    ///< at ground contact
  /// after a fixed time, or at ground contact if that comes first (the book formulation,
  /// whose flight also ends on the ground); a start at or below the ground is a contact of
  /// zero length
  kDurationOrGround,
  kNone,  ///< internal: event not reached before the time cap
};

struct SegmentResult {
  bool ok = false;
  std::string message;
  SegmentEnd end = SegmentEnd::kNone;  ///< how it actually ended
  double duration_s = 0.0;
  SegmentState z{};  ///< at the end
  /// dz/d(column): dz[column][component]
  std::array<SegmentState, kSensitivityColumns> dz{};
  SegmentState dz_dduration{};                 ///< for kDuration ends: f at the end
  SegmentState dz_dtarget{};                   ///< for kAltitude ends: per km of target altitude
  double dduration[kSensitivityColumns] = {};  ///< d duration / d column (event ends)
  double dduration_dtarget = 0.0;
  /// the lowest interior altitude minimum (a root of ur), if any
  bool has_minimum = false;
  double minimum_altitude_km = 0.0;
  double dminimum[kSensitivityColumns] = {};
  long rhs_evaluations = 0;
};

/// Integrates segments with or without sensitivities; reused across calls.
class SegmentIntegrator {
 public:
  SegmentIntegrator(std::shared_ptr<const FlightModel> model, IntegratorOptions options);
  ~SegmentIntegrator();
  SegmentIntegrator(const SegmentIntegrator&) = delete;
  SegmentIntegrator& operator=(const SegmentIntegrator&) = delete;

  /// Flies x0 with constant u. `end` kDuration: for `duration_s`; kAltitude: until h falls
  /// through target_km (or max_duration_s); kGround: until contact (or max_duration_s);
  /// kDurationOrGround: for `duration_s` unless contact comes first (then `end` is kGround).
  /// A grazing dip through the target inside one step ends the segment at its first
  /// crossing: the altitude minimum (a root of ur) makes the root search look inside the
  /// step, where it watches h as well.
  /// With sensitivities, fills dz, dz_dduration / dz_dtarget and the minimum's derivatives.
  /// The mass starts at mass0_kg and falls at the model's mass rate; the forces accelerate it,
  /// or the dry mass once it is below that (a trial point that burns more than the vehicle
  /// carries flies on, and the optimizer's propellant constraint sees the deficit).
  SegmentResult Run(const State& x0, double mass0_kg, const Controls& u, SegmentEnd end,
                    double duration_s, double target_km, double max_duration_s, bool sensitivities);
  /// The same from the vehicle's full mass.
  SegmentResult Run(const State& x0, const Controls& u, SegmentEnd end, double duration_s,
                    double target_km, double max_duration_s, bool sensitivities) {
    return Run(x0, model_->vehicle().mass_kg, u, end, duration_s, target_km, max_duration_s,
               sensitivities);
  }

  const FlightModel& model() const { return *model_; }

  /// With error control the sensitivities also steer the step size: more accurate
  /// derivatives (relative error ~1e-7 instead of ~1e-5 here) at about twice the cost.
  void SetSensitivityErrorControl(bool on);

 private:
  friend struct SegmentCallbacks;
  std::shared_ptr<const FlightModel> model_;
  IntegratorOptions options_;
  struct Sundials;
  std::unique_ptr<Sundials> sun_;
  Controls controls_;
  double mass0_kg_ = 0.0, mass_rate_kgs_ = 0.0;
  bool sensitivity_error_control_ = false;
  double target_km_ = 0.0;
  bool watch_altitude_ = false;
  std::size_t hint_ = 0;
  long rhs_evaluations_ = 0;
  std::string error_;
};

/// Right-hand side of z (flight states, integrands and mass) at z with controls u.
SegmentState SegmentDerivative(const FlightModel& model, const SegmentState& z, const Controls& u);

}  // namespace titanrl
