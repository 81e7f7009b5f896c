#pragma once
// Integrates the flight model with SUNDIALS CVODES (variable-order Adams with fixed-point
// iteration by default, the analogue of the book's ode113; BDF with Newton selectable) or
// with ARKODE's explicit Runge-Kutta stepper (Dormand-Prince 5(4)), which restarts at a
// control switch without losing its step size and is 3-4x faster with frequent switches.
// Controls are held constant between stop times (no stepping across a switch). Ground
// contact is exact: CVODES root finding on the altitude, plus roots of ur (altitude minima)
// so that a grazing dip below the ground inside one step is caught at its first crossing.
// The heating, dynamic-pressure and stagnation-temperature time integrals are quadratures.
// One Simulator is reused for any number of trajectories without reallocation.

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "sim/flight_model.h"

namespace titanrl {

enum class IntegratorMethod { kAdams, kBdf, kErk };
IntegratorMethod ParseIntegratorMethod(const std::string& text, const std::string& field);
std::string ToString(IntegratorMethod method);

/// Integrator settings.
struct IntegratorOptions {
  IntegratorMethod method = IntegratorMethod::kErk;  ///< erk, adams (fixed point), bdf
  double rtol = 1e-8;                                ///< relative tolerance
  double atol_altitude_km = 1e-9;                    ///< absolute tolerance on h (1 micrometre)
  double atol_speed_kms = 1e-8;                      ///< absolute tolerance on ur, ut (1e-5 m/s)
  long max_steps = 2000000;                          ///< integrator steps per trajectory
  double max_step_s = 0.0;                           ///< largest step; 0 = unlimited

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("method", &method, ParseIntegratorMethod);
    a("rtol", &rtol);
    a("atol_altitude_km", &atol_altitude_km);
    a("atol_speed_kms", &atol_speed_kms);
    a("max_steps", &max_steps);
    a("max_step_s", &max_step_s);
  }
};
void Validate(const IntegratorOptions& options);

/// The components the integrators carry: h, ur, ut, then the integrands of the heat load, the
/// dynamic-pressure and temperature integrals and the downrange.
inline constexpr int kIntegratedComponents = 7;

/// CVODE error weights of the three flight states h, ur, ut at x, written to w[0..2]:
/// sqrt(2) / (rtol |x_i| + atol_i). The integrals appended to the state get zero weight; the
/// norm leaves the downrange out (UseNormWithoutDownrange) and takes the other six, and the
/// sqrt(2) keeps the WRMS norm over six components equal to that of the three states.
void FlightStateErrorWeights(const IntegratorOptions& options, const double* x, double* w);

/// State x = [altitude km, ur km/s, ut km/s].
using State = std::array<double, 3>;

/// Circular orbit at altitude_km: ur = 0, ut = sqrt(mu / r).
State CircularOrbit(const FlightModel& model, double altitude_km);
/// A dispersed start: the circular orbit at altitude_km, its along-track speed x
/// along_track_scale, and a radial speed (m/s, positive up: an entry error) (every flight of a
/// case starts here: training, demonstrations, evaluation).
State DispersedStart(const FlightModel& model, double altitude_km, double along_track_scale,
                     double radial_speed_ms = 0.0);

/// How an integration ended.
enum class SimStatus {
  kRunning,            ///< reached the requested stop time; can continue
  kTouchdown,          ///< ground contact (h = 0)
  kTimeLimit,          ///< reached the trajectory's end time in the air
  kStepLimit,          ///< more than IntegratorOptions::max_steps steps
  kNonFinite,          ///< the state became NaN or infinite
  kIntegratorFailure,  ///< CVODES returned an error
};
std::string ToString(SimStatus status);

/// Time integrals along the trajectory (quadratures).
struct Integrals {
  double heat_load = 0.0;                   ///< integral of sqrt(rho) v^3 dt
  double dynamic_pressure_pa_s = 0.0;       ///< integral of q dt
  double stagnation_temperature_k_s = 0.0;  ///< integral of T0 dt
  /// the ground distance flown: the integral of R ut / r dt (km along the surface, the ground
  /// track of the two-dimensional flight; ut is ground-relative)
  double downrange_km = 0.0;
};

/// Largest values at the integrator's evaluation points on or above ground.
struct Peaks {
  double heating_rate = 0.0;
  double dynamic_pressure_pa = 0.0;
  double stagnation_temperature_k = 0.0;
  /// lift plus drag over the current mass, in units of g0 (what entry designers quote)
  double aero_deceleration_g = 0.0;
  /// From kDescentPeaksAfterS after the flight's start on: the start in a low orbit inside the
  /// atmosphere is where heating and dynamic pressure peak for every contender alike, and these
  /// tell contenders apart.
  double descent_heating_rate = 0.0;
  double descent_dynamic_pressure_pa = 0.0;
};
inline constexpr double kDescentPeaksAfterS = 600.0;

/// One sampled point: the time, the state, the flown controls (the thrust produced: zero once
/// the propellant is gone), the figures of merit, the mass and the ground distance flown.
struct TrajectorySample {
  double t_s;
  State x;
  Controls u;
  FlightPoint point;
  double mass_kg = 0.0;
  double downrange_km = 0.0;
};

/// Receives samples along a trajectory.
class TrajectoryObserver {
 public:
  virtual ~TrajectoryObserver() = default;
  /// Next time at which a sample is wanted (+inf for none).
  virtual double NextSampleTime() const = 0;
  /// A sample; `final` marks the trajectory's last point.
  virtual void Sample(const TrajectorySample& sample, bool final) = 0;
};

/// Passes samples on to another observer (may be null) and also catches the state at one
/// probe time inside an Advance (a sensor's latency: the state a stated delay before the step's
/// end), interpolated by the integrator like every sample.
class ProbeObserver : public TrajectoryObserver {
 public:
  ProbeObserver(TrajectoryObserver* inner, double probe_t_s)
      : inner_(inner), probe_t_s_(probe_t_s) {}
  double NextSampleTime() const override;
  void Sample(const TrajectorySample& sample, bool final) override;
  bool caught() const { return caught_; }
  const State& state() const { return x_; }
  double mass_kg() const { return mass_kg_; }
  double probe_time_s() const { return probe_t_s_; }

 private:
  TrajectoryObserver* inner_;
  double probe_t_s_;
  bool caught_ = false;
  State x_{};
  double mass_kg_ = 0.0;
};

class Simulator;

/// What a sensor with a latency sees of a flight: Advance flies an interval and catches on the
/// way the state `latency_s` before its end (the state a measurement at its end reads), and
/// Seen reads the recorded history `latency_s` back from the simulator's time. With no latency
/// both are the simulator's own.
class DelayedView {
 public:
  explicit DelayedView(double latency_s = 0.0) : latency_s_(latency_s) {}
  SimStatus Advance(Simulator& sim, const Controls& u, double t_stop_s,
                    TrajectoryObserver* observer);
  /// The true state and mass `latency_s` ago (records the simulator's present first).
  StateHistory::Point Seen(const Simulator& sim);

 private:
  double latency_s_;
  StateHistory history_;
};

/// Records samples every interval_s (0 = every call of Sample with a final point only).
class TrajectoryRecorder : public TrajectoryObserver {
 public:
  /// Samples every interval_s (<= 0: only the points the simulator always reports).
  explicit TrajectoryRecorder(double interval_s) : interval_s_(interval_s) {}
  /// Samples every interval_s, and every fine_interval_s from the first sample below
  /// fine_below_km on: the final approach, where a landing is decided, at a resolution a figure
  /// can show. The samples are interpolated by the integrator, so the flight is the same.
  TrajectoryRecorder(double interval_s, double fine_interval_s, double fine_below_km)
      : interval_s_(interval_s), fine_interval_s_(fine_interval_s), fine_below_km_(fine_below_km) {}
  double NextSampleTime() const override;
  void Sample(const TrajectorySample& sample, bool final) override;
  const std::vector<TrajectorySample>& samples() const { return samples_; }

 private:
  double interval_s_;
  double fine_interval_s_ = 0.0;
  double fine_below_km_ = 0.0;
  bool fine_ = false;  ///< a sample was below fine_below_km
  long next_index_ = 0, next_fine_index_ = 0;
  std::vector<TrajectorySample> samples_;
};

/// The reusable integrator.
class Simulator {
 public:
  Simulator(std::shared_ptr<const FlightModel> model, IntegratorOptions options);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  /// Starts a new trajectory at (t_s, x) with the vehicle's full mass (vehicle().mass_kg):
  /// integrals, peaks and counters are zeroed.
  void Reset(double t_s, const State& x);
  /// The same with mass_kg at the start (a flight resumed with part of its propellant burnt):
  /// at least the dry mass, at most the vehicle's full mass.
  void Reset(double t_s, const State& x, double mass_kg);
  /// Flies another model from the next Reset on (a dispersed case); the integrator's memory
  /// is kept.
  void SetModel(std::shared_ptr<const FlightModel> model);
  /// How the flown controls follow the commanded ones from the next Reset on (docs/model.md,
  /// "Actuators"): alpha starts at its first command, the thrust at zero, and both follow their
  /// commands in closed form inside each interval, so that the flight and its touchdown stay
  /// exact. The default model flies the commands at once.
  void SetActuators(const ActuatorModel& actuators);
  const ActuatorModel& actuators() const { return actuators_; }

  /// Integrates with constant commanded controls until t_stop_s or ground contact. Returns
  /// kRunning at t_stop_s, kTouchdown at contact (time and state exactly there), or a failure
  /// status. The engine produces the commanded thrust while there is propellant: the time the
  /// propellant runs out is a stop of its own (burnout_time_s), and the thrust is zero after it.
  SimStatus Advance(const Controls& u, double t_stop_s, TrajectoryObserver* observer = nullptr);

  double time_s() const { return t_s_; }
  const State& state() const { return x_; }
  const Integrals& integrals() const { return integrals_; }
  const Peaks& peaks() const { return peaks_; }
  /// The controls flown now: the angle and the thrust produced (with lagging actuators, where
  /// they have got to on their way to the command).
  Controls controls() const { return actuators_.active() ? ActuatedAt(t_s_) : u_; }
  /// The current mass (kg) and the mass at the trajectory's start.
  double mass_kg() const { return mass_kg_; }
  double initial_mass_kg() const { return initial_mass_kg_; }
  /// Propellant left (kg): the mass above the dry mass; 0 with constant mass.
  double propellant_left_kg() const {
    return model_->vehicle().depletes_mass() ? mass_kg_ - model_->vehicle().dry_mass_kg() : 0.0;
  }
  /// When the propellant ran out on this trajectory (NaN while there is some, or never with
  /// constant mass).
  double burnout_time_s() const { return burnout_time_s_; }
  /// True when the last touchdown was a grazing contact: the integrator step that holds it
  /// starts and ends above ground, so only the altitude-minimum root (ur = 0) revealed it.
  bool grazing_contact() const { return grazing_contact_; }
  long steps() const { return steps_; }
  long rhs_evaluations() const { return rhs_evaluations_; }
  const std::string& message() const { return message_; }
  const FlightModel& model() const { return *model_; }
  const std::shared_ptr<const FlightModel>& model_ptr() const { return model_; }
  const IntegratorOptions& options() const { return options_; }

  /// Figures of merit at the current state.
  FlightPoint PointNow() const { return model_->Point(x_.data()); }
  /// The ground distance flown since Reset (km).
  double downrange_km() const { return integrals_.downrange_km; }
  /// The trajectory's point now, as an observer receives it.
  TrajectorySample SampleNow() const {
    return {t_s_, x_, controls(), PointNow(), mass_kg_, integrals_.downrange_km};
  }

 private:
  friend struct SimulatorCallbacks;
  bool FindGrazingContact(double* t_contact);
  SimStatus AdvanceFlown(const Controls& flown, double t_stop_s, TrajectoryObserver* observer);
  /// The mass at time t_s of the current integration (linear at constant thrust; in closed
  /// form with actuators).
  double MassAt(double t_s) const {
    if (actuators_.active()) return ActuatedMassAt(t_s);
    return segment_mass_kg_ + mass_rate_kgs_ * (t_s - segment_t_s_);
  }
  /// The flown controls at t_s of the current integration.
  Controls ControlsAt(double t_s) const { return actuators_.active() ? ActuatedAt(t_s) : u_; }
  // the actuators' closed form since the last command (act_t0_)
  Controls ActuatedAt(double t_s) const;
  double ThrustStateAt(double t_s) const;
  double ActuatedMassAt(double t_s) const;
  SimStatus AdvanceActuated(const Controls& command, double t_stop_s, TrajectoryObserver* observer);
  void UpdatePeaks();
  SimStatus Fail(SimStatus status, const std::string& message);

  std::shared_ptr<const FlightModel> model_;
  IntegratorOptions options_;
  struct Sundials;
  std::unique_ptr<Sundials> sun_;

  double t_s_ = 0.0;
  State x_{};
  Controls u_{};
  double mass_kg_ = 0.0, initial_mass_kg_ = 0.0;
  // the mass is integrated exactly: at constant thrust it falls linearly from the restart
  double segment_t_s_ = 0.0, segment_mass_kg_ = 0.0, mass_rate_kgs_ = 0.0;
  double burnout_time_s_ = std::numeric_limits<double>::quiet_NaN();
  ActuatorModel actuators_;
  bool actuator_started_ = false;  ///< alpha has had its first command
  bool engine_dry_ = false;        ///< the propellant is gone (with actuators)
  double act_t0_ = 0.0, act_alpha0_ = 0.0, act_thrust0_ = 0.0, act_mass0_ = 0.0;
  double start_time_s_ = 0.0;  ///< of the flight (Reset), for the descent peaks
  Integrals integrals_{};
  Peaks peaks_{};
  long steps_ = 0;
  long steps_offset_ = 0;  ///< steps_ minus the integrator's own step counter
  long rhs_evaluations_ = 0;
  bool needs_reinit_ = true;
  bool fresh_ = true;
  std::size_t hint_ = 0;
  bool grazing_contact_ = false;
  std::string message_;
  std::string cvode_error_;
};

/// A control value held from start time until the next switch.
struct ControlSegment {
  Controls controls;
  double until_s = std::numeric_limits<double>::infinity();  ///< next switch time
};

/// Chooses the controls at time t_s from the state (schedules and policies).
using ControlLaw = std::function<ControlSegment(double t_s, const State& x)>;

/// Piecewise-constant controls: controls[k] holds on [start_s[k], start_s[k+1]).
struct ControlSchedule {
  std::vector<double> start_s;
  std::vector<Controls> controls;
  /// Throws InputError if empty, unsorted, non-finite or outside ValidateControls' bounds.
  void Validate(const std::string& what) const;
  ControlSegment At(double t_s) const;
};
ControlLaw MakeScheduleLaw(ControlSchedule schedule);
ControlLaw MakeConstantLaw(Controls controls);

/// Everything reported about one trajectory.
struct RunResult {
  SimStatus status = SimStatus::kRunning;
  std::string message;
  double t_s = 0.0;                 ///< final time (touchdown time at contact)
  State x{};                        ///< final state
  double mass_kg = 0.0;             ///< final mass
  double propellant_used_kg = 0.0;  ///< mass at the start minus the final mass
  /// when the propellant ran out (NaN: it did not, or the mass is constant)
  double burnout_time_s = std::numeric_limits<double>::quiet_NaN();
  bool ran_dry() const { return !std::isnan(burnout_time_s); }
  Integrals integrals;
  Peaks peaks;
  long steps = 0;
  long rhs_evaluations = 0;
  long control_changes = 0;
  bool grazing_contact = false;  ///< touchdown found at an altitude minimum inside a step
  double wall_time_s = 0.0;

  double vertical_speed_ms() const { return -1000.0 * x[1]; }
  double horizontal_speed_ms() const { return 1000.0 * x[2]; }
  double speed_ms() const { return 1000.0 * std::sqrt(x[1] * x[1] + x[2] * x[2]); }
};

/// The RunResult of the simulator's current trajectory ending with `status` (wall time 0).
RunResult ResultOf(const Simulator& sim, SimStatus status);

/// Flies from (t0_s, x0) under `law` until touchdown, t_end_s or failure, from mass0_kg (NaN:
/// the vehicle's full mass).
RunResult Fly(Simulator& sim, double t0_s, const State& x0, const ControlLaw& law, double t_end_s,
              TrajectoryObserver* observer = nullptr,
              double mass0_kg = std::numeric_limits<double>::quiet_NaN());

}  // namespace titanrl
