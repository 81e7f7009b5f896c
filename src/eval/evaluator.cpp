#include "eval/evaluator.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>

#include "eval/record_exchange.h"
#include "rl/policy_file.h"
#include "util/error.h"
#include "util/mpi_world.h"
#include "util/parallel.h"

namespace titanrl {

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

void FillFromSimulator(const Simulator& sim, FlightRecord& r) {
  const double t = sim.time_s();
  r.flight_time_s = t;
  r.downrange_km = sim.downrange_km();
  r.heat_load = sim.integrals().heat_load;
  r.mean_heating_rate = t > 0.0 ? r.heat_load / t : 0.0;
  r.mean_dynamic_pressure_pa = t > 0.0 ? sim.integrals().dynamic_pressure_pa_s / t : 0.0;
  r.peak_heating_rate = sim.peaks().heating_rate;
  r.peak_dynamic_pressure_pa = sim.peaks().dynamic_pressure_pa;
  r.peak_deceleration_g = sim.peaks().aero_deceleration_g;
  r.descent_peak_heating_rate = sim.peaks().descent_heating_rate;
  r.descent_peak_dynamic_pressure_pa = sim.peaks().descent_dynamic_pressure_pa;
  r.peak_stagnation_temperature_k = sim.peaks().stagnation_temperature_k;
  r.touchdown_vertical_ms = -kMetersPerKm * sim.state()[1];
  r.touchdown_horizontal_ms = kMetersPerKm * sim.state()[2];
  r.touchdown_speed_ms = std::hypot(r.touchdown_vertical_ms, r.touchdown_horizontal_ms);
  r.propellant_used_kg = sim.initial_mass_kg() - sim.mass_kg();
  r.burnout_time_s = sim.burnout_time_s();
  // the impulse of the thrust produced (the commanded thrust stops at burnout)
  if (sim.model().vehicle().depletes_mass())
    r.thrust_impulse_ns = r.propellant_used_kg * sim.model().vehicle().exhaust_speed_ms();
}

void Judge(const EvaluationOptions& o, FlightRecord& r) {
  // a flight whose propellant ran out has failed, wherever it ended
  if (!std::isnan(r.burnout_time_s)) r.outcome = FlightOutcome::kRanDry;
  r.success = r.outcome == FlightOutcome::kTouchdown &&
              o.touchdown.Soft(r.touchdown_vertical_ms, r.touchdown_horizontal_ms);
  if (o.target.enabled && r.outcome == FlightOutcome::kTouchdown) {
    r.miss_m = o.target.MissM(r.downrange_km);
    r.on_target = r.success && o.target.OnTarget(r.downrange_km);
  }
}

FlightOutcome OutcomeOf(SimStatus status) {
  return status == SimStatus::kTouchdown   ? FlightOutcome::kTouchdown
         : status == SimStatus::kTimeLimit ? FlightOutcome::kTimeLimit
                                           : FlightOutcome::kFailure;
}

// How a policy's episode ended.
FlightOutcome OutcomeOf(EpisodeEnd end) {
  switch (end) {
    case EpisodeEnd::kTouchdown:
      return FlightOutcome::kTouchdown;
    case EpisodeEnd::kStepLimit:
      return FlightOutcome::kStepLimit;
    case EpisodeEnd::kOutOfBounds:
      return FlightOutcome::kOutOfBounds;
    default:
      return FlightOutcome::kFailure;
  }
}

// Lockstep groups: the nominal case alone, the dispersed ones in groups of consecutive
// indices, each on the same ranks and threads.
long GroupOf(const EvaluationCase& c) {
  if (c.scenario == Scenario::kNominal) return -1L;
  // a scenario's groups are numbered apart from every other scenario's
  constexpr long kGroupsPerScenario = 1000000000L / kLockstepGroup;
  return static_cast<long>(c.scenario) * kGroupsPerScenario + (c.index - 1) / kLockstepGroup;
}

// A group's batched forward has a fixed shape, one row per case of the group (a batch of one
// for the nominal case), each case always in its own row: a row's result depends on the
// batch's shape and the row's place in it (BLAS blocking, vectorised tails), never on the
// other rows, so that a flight is the same whatever is flown beside it (--only-cases, flights
// that ended, other ranks).
long BatchRowsOf(const EvaluationCase& c) {
  return c.scenario == Scenario::kNominal ? 1L : kLockstepGroup;
}
long BatchRowOf(const EvaluationCase& c) {
  return c.scenario == Scenario::kNominal ? 0L : (c.index - 1) % kLockstepGroup;
}

// The cases this process flies (its MPI rank's groups), their true models and what every
// contender's flight of them shares.
struct CaseSet {
  const EvaluationRequest* request = nullptr;
  CaseModels* models = nullptr;
  std::vector<EvaluationCase> cases;
  std::vector<std::shared_ptr<const FlightModel>> case_models;
  double sample_s = 10.0;
  double final_approach_sample_s = 0.5, final_approach_below_km = 1.0;
  double t_end_s = 0.0;

  std::size_t size() const { return cases.size(); }
  const EvaluatorSetup& setup() const { return request->setup; }
  State InitialState(std::size_t k) const {
    return DispersedStart(*case_models[k], cases[k].initial_altitude_km, cases[k].along_track_scale,
                          cases[k].stress.initial_vertical_speed_ms);
  }
  // a recorder for a flight whose trajectory is kept (nominal flights, or all on request)
  std::unique_ptr<TrajectoryRecorder> Recorder(std::size_t k) const {
    if (!request->keep_trajectories && cases[k].scenario != Scenario::kNominal) return nullptr;
    return std::make_unique<TrajectoryRecorder>(sample_s, final_approach_sample_s,
                                                final_approach_below_km);
  }
  FlightRecord Record(Contender contender, std::size_t k) const {
    FlightRecord r;
    r.contender = contender;
    r.flight_case = cases[k];
    return r;
  }
};

// The policy's actions must be the environment's, within its bounds.
void CheckPolicy(const Policy& policy, const EvaluationRequest& request) {
  const LanderEnvOptions& env = request.setup.environment;
  const std::size_t env_actions = env.actions == ControlSet::kAlphaThrust ? 2 : 1;
  if (policy.action_names.size() != env_actions) {
    throw InputError(request.policy_path + ": the policy sets " +
                     std::to_string(policy.action_names.size()) +
                     " action(s) but environment.actions = \"" + ToString(env.actions) +
                     "\" needs " + std::to_string(env_actions));
  }
  const double env_low[] = {env.bounds.alpha_min_deg / kRadToDeg, env.bounds.thrust_min_n};
  const double env_high[] = {env.bounds.alpha_max_deg / kRadToDeg, env.bounds.thrust_max_n};
  for (std::size_t j = 0; j < env_actions; ++j) {
    const double slack = 1e-6 * std::max(1.0, env_high[j] - env_low[j]);
    if (policy.action_low[j] < env_low[j] - slack || policy.action_high[j] > env_high[j] + slack) {
      throw InputError(request.policy_path + ": metadata bounds of " + policy.action_names[j] +
                       " [" + std::to_string(policy.action_low[j]) + ", " +
                       std::to_string(policy.action_high[j]) + "] exceed the environment's [" +
                       std::to_string(env_low[j]) + ", " + std::to_string(env_high[j]) + "]");
    }
  }
}

// The policy's inference time at a batch of one (mean of repeated calls), microseconds.
double InferenceLatencyUs(Policy& policy, const CaseSet& set) {
  LanderEnvOptions options = set.setup().environment;
  options.observations = policy.observation_set;
  LanderEnv env(set.case_models[0], set.setup().integrator, options);
  const Observation o =
      env.ResetAt(set.cases[0].initial_altitude_km, set.cases[0].along_track_scale);
  policy.Act(o);  // warm-up
  const int calls = 2000;
  const auto t0 = Clock::now();
  for (int k = 0; k < calls; ++k) policy.Act(o);
  return 1e6 * Seconds(t0) / calls;
}

struct PolicyFlight {
  std::unique_ptr<LanderEnv> env;
  std::unique_ptr<TrajectoryRecorder> recorder;
  Observation observation{};
  FlightRecord record;
  double last_alpha = NAN;
  bool done = false;
};

// Steps one flight by one action (the group's batched forward gave it).
void StepPolicyFlight(const EvaluatorSetup& setup, PolicyFlight& f, const double* action,
                      std::size_t n) {
  const StepResult r = f.env->Step(std::vector<double>(action, action + n), f.recorder.get());
  f.observation = r.observation;
  f.record.episode_return += r.reward;
  f.record.thrust_impulse_ns += r.controls.thrust_n * r.dt_s;  // depleting: from the mass
  if (std::isfinite(f.last_alpha))
    f.record.alpha_variation_rad += std::fabs(r.controls.alpha_rad - f.last_alpha);
  f.last_alpha = r.controls.alpha_rad;
  ++f.record.control_steps;
  if (r.done()) {
    f.done = true;
    f.record.outcome = OutcomeOf(r.end);
    FillFromSimulator(f.env->simulator(), f.record);
    Judge(setup.evaluation, f.record);
    if (f.recorder) f.record.trajectory = f.recorder->samples();
  }
}

// The learned policy closed loop: each lockstep group's flights step together with one
// batched forward per tick, a group at a time on each worker thread (taken in turn as the
// threads come free), so that the threads never wait for each other between ticks.
std::vector<FlightRecord> FlyPolicy(Policy& policy, const CaseSet& set, long* actions_taken) {
  const EvaluatorSetup& setup = set.setup();
  std::vector<PolicyFlight> flights(set.size());
  LanderEnvOptions env_options = setup.environment;
  env_options.observations = policy.observation_set;
  env_options.initial_altitude_spread_km = 0.0;
  env_options.along_track_speed_spread = 0.0;
  // the groups: runs of consecutive cases of one lockstep group
  std::vector<std::pair<std::size_t, std::size_t>> groups;
  for (std::size_t k = 0; k < set.size();) {
    const std::size_t first = k;
    const long group = GroupOf(set.cases[k]);
    while (k < set.size() && GroupOf(set.cases[k]) == group) ++k;
    groups.emplace_back(first, k);
  }
  const std::size_t n = policy.action_names.size();
  std::vector<long> group_actions(groups.size(), 0);
  ParallelForDynamic(static_cast<long>(groups.size()), set.request->threads, [&](long g) {
    Policy::SetThreads(1);  // this worker's own BLAS: one thread, the same sums on any worker
    const auto [begin, end] = groups[g];
    for (std::size_t k = begin; k < end; ++k) {
      PolicyFlight& f = flights[k];
      f.env = std::make_unique<LanderEnv>(set.case_models[k], setup.integrator, env_options);
      f.env->SetStress(set.cases[k].stress);
      f.observation =
          f.env->ResetAt(set.cases[k].initial_altitude_km, set.cases[k].along_track_scale,
                         set.cases[k].stress.initial_vertical_speed_ms);
      f.recorder = set.Recorder(k);
      f.record = set.Record(Contender::kPolicy, k);
    }
    std::vector<Observation> batch;
    std::vector<double> actions;
    while (true) {
      std::size_t live = 0;
      // rows without a flight repeat a live flight's observation (any valid input)
      for (std::size_t k = begin; k < end; ++k) {
        if (flights[k].done) continue;
        if (live++ == 0) batch.assign(BatchRowsOf(set.cases[k]), flights[k].observation);
        batch[BatchRowOf(set.cases[k])] = flights[k].observation;
      }
      if (live == 0) break;
      policy.ActBatch(batch, actions);
      group_actions[g] += static_cast<long>(live);
      for (std::size_t k = begin; k < end; ++k) {
        if (flights[k].done) continue;
        StepPolicyFlight(setup, flights[k], actions.data() + BatchRowOf(set.cases[k]) * n, n);
      }
    }
    for (std::size_t k = begin; k < end; ++k) flights[k].env.reset();
  });
  for (const long a : group_actions) *actions_taken += a;
  std::vector<FlightRecord> records;
  for (PolicyFlight& f : flights) records.push_back(std::move(f.record));
  return records;
}

// The re-planning guidance: each case flown closed loop, re-solved from its true state with
// the guidance's model (the nominal one, its density, cD0 and mass scaled by the estimate when
// asked).
std::vector<FlightRecord> FlyReplanning(const CaseSet& set, const LandingPlan& reference) {
  const EvaluatorSetup& setup = set.setup();
  std::vector<FlightRecord> records(set.size());
  const FlightCase nominal_case = NominalCase(setup);
  std::mutex models_mutex;
  const GuidanceModel guidance_model = [&](const ModelEstimate& estimate) {
    FlightCase c = nominal_case;
    c.density_scale *= estimate.density_factor;
    c.cd0 *= estimate.cd0_factor;
    c.mass_kg *= estimate.mass_factor;
    std::lock_guard<std::mutex> lock(models_mutex);
    return set.models->For(c);
  };
  ParallelForDynamic(static_cast<long>(set.size()), set.request->threads, [&](long k) {
    Simulator sim(set.case_models[k], setup.integrator);
    sim.SetActuators(set.cases[k].stress.actuators);
    const StressCase& stress = set.cases[k].stress;
    Sensor sensor =
        stress.sensing.active() ? Sensor(stress.sensing, stress.sensing_seed) : Sensor();
    std::unique_ptr<TrajectoryRecorder> recorder = set.Recorder(k);
    const GuidedFlight g = FlyGuided(sim, 0.0, set.InitialState(k), guidance_model, reference,
                                     setup.guidance, set.t_end_s, recorder.get(), &sensor);
    FlightRecord& r = records[k];
    r = set.Record(Contender::kReplanning, k);
    r.outcome = OutcomeOf(g.run.status);
    FillFromSimulator(sim, r);
    Judge(setup.evaluation, r);
    if (!sim.model().vehicle().depletes_mass()) r.thrust_impulse_ns = g.thrust_impulse_ns;
    r.alpha_variation_rad = g.alpha_variation_rad;
    r.control_steps = g.control_changes;
    r.replans = static_cast<long>(g.replans.size());
    for (const ReplanRecord& rp : g.replans) {
      r.failed_replans += rp.adopted ? 0 : 1;
      r.unconverged_replans += rp.converged ? 0 : 1;
      r.replan_wall_s.push_back(rp.wall_time_s);
    }
    r.replan_log = g.replans;
    r.density_estimate = g.density_scale;
    r.cd0_estimate = g.cd0_scale;
    r.mass_estimate = g.mass_scale;
    if (recorder) r.trajectory = recorder->samples();
  });
  return records;
}

// One case's problem solved with its true model from its own start (SolveCaseOptimum).
OptimalControlResult SolveOracleCase(const CaseSet& set, std::size_t k,
                                     const LandingPlan& reference) {
  const EvaluationOptions& options = set.setup().evaluation;
  return SolveCaseOptimum(set.case_models[k], reference, set.InitialState(k),
                          options.oracle_max_iterations, options.oracle_max_solve_s);
}

// The oracle: each case's own optimum, its plan flown open loop in the case's model.
std::vector<FlightRecord> FlyOracle(const CaseSet& set, const LandingPlan& reference) {
  const EvaluatorSetup& setup = set.setup();
  std::vector<FlightRecord> records(set.size());
  ParallelForDynamic(static_cast<long>(set.size()), set.request->threads, [&](long k) {
    const OptimalControlResult solved = SolveOracleCase(set, k, reference);
    FlightRecord& r = records[k];
    r = set.Record(Contender::kOracle, k);
    r.solver_status = ToString(solved.status);
    Simulator sim(set.case_models[k], setup.integrator);
    std::unique_ptr<TrajectoryRecorder> recorder = set.Recorder(k);
    if (solved.segments.empty()) {
      r.outcome = FlightOutcome::kFailure;
      FillFromSimulator(sim, r);
    } else {
      const ControlSchedule plan = ScheduleOf(solved.segments);
      const RunResult run =
          Fly(sim, 0.0, set.InitialState(k), MakeScheduleLaw(plan), set.t_end_s, recorder.get());
      r.outcome = OutcomeOf(run.status);
      FillFromSimulator(sim, r);
      if (!sim.model().vehicle().depletes_mass()) {
        for (const SolutionSegment& seg : solved.segments)
          r.thrust_impulse_ns += seg.controls.thrust_n * seg.duration_s;
      }
      r.control_steps += static_cast<long>(solved.segments.size());
      for (std::size_t i = 1; i < solved.segments.size(); ++i) {
        r.alpha_variation_rad += std::fabs(solved.segments[i].controls.alpha_rad -
                                           solved.segments[i - 1].controls.alpha_rad);
      }
    }
    // landable: the solver met the touchdown limits (inside its constraint margin) in its own
    // integration; the replay's speeds are reported as flown (they can differ from the
    // solver's by fractions of a mm/s, and an optimum sits on the limits)
    r.success = solved.success && solved.touchdown;
    const LandingSite& site = setup.evaluation.target;
    if (site.enabled && r.outcome == FlightOutcome::kTouchdown) {
      r.miss_m = site.MissM(r.downrange_km);
      r.on_target = r.success && site.OnTarget(r.downrange_km);
    }
    if (recorder) r.trajectory = recorder->samples();
  });
  return records;
}

// The baseline: its schedule replayed open-loop on every case (the time limit of `titanrl
// simulate`, so that the nominal replay is that command's flight).
std::vector<FlightRecord> FlyOpenLoop(const CaseSet& set) {
  const EvaluatorSetup& setup = set.setup();
  const ControlSchedule& schedule = set.request->baseline.schedule;
  std::vector<FlightRecord> records(set.size());
  ParallelForDynamic(static_cast<long>(set.size()), set.request->threads, [&](long k) {
    Simulator sim(set.case_models[k], setup.integrator);
    sim.SetActuators(set.cases[k].stress.actuators);  // the plan's commands through the actuators
    std::unique_ptr<TrajectoryRecorder> recorder = set.Recorder(k);
    const RunResult run =
        Fly(sim, 0.0, set.InitialState(k), MakeScheduleLaw(schedule), set.t_end_s, recorder.get());
    FlightRecord& r = records[k];
    r = set.Record(Contender::kBaseline, k);
    r.outcome = OutcomeOf(run.status);
    FillFromSimulator(sim, r);
    Judge(setup.evaluation, r);
    // control effort of the schedule over the flight
    double last_alpha = NAN;
    for (std::size_t s = 0; s < schedule.start_s.size(); ++s) {
      const double begin = std::max(0.0, schedule.start_s[s]);
      const double end =
          std::min(run.t_s, s + 1 < schedule.start_s.size() ? schedule.start_s[s + 1] : run.t_s);
      if (end <= begin) continue;
      if (!sim.model().vehicle().depletes_mass())
        r.thrust_impulse_ns += schedule.controls[s].thrust_n * (end - begin);
      if (std::isfinite(last_alpha))
        r.alpha_variation_rad += std::fabs(schedule.controls[s].alpha_rad - last_alpha);
      last_alpha = schedule.controls[s].alpha_rad;
      ++r.control_steps;
    }
    if (recorder) r.trajectory = recorder->samples();
  });
  return records;
}

void Append(std::vector<FlightRecord>&& records, std::vector<FlightRecord>* all) {
  for (FlightRecord& r : records) all->push_back(std::move(r));
}

// The worst failed flights of the policy and the open-loop plan (WorstFailedFlights) flown
// again with their trajectories kept, for the report's figure of them: these flights are
// deterministic and recording does not change them, so the second flight is the first one
// (checked). Re-planning and the oracle are not flown again: their solves are bounded in wall
// time, so a second flight could differ.
void KeepWorstTrajectories(Policy* policy, const EvaluationRequest& request, const CaseSet& flown,
                           EvaluationResult* result) {
  EvaluationRequest keep = request;
  keep.keep_trajectories = true;
  for (const auto& [name, worst] : WorstFailedFlights(result->flights)) {
    const bool is_policy = name == ToString(Contender::kPolicy);
    if (!(is_policy && policy != nullptr) && name != ToString(Contender::kBaseline)) continue;
    CaseSet again = flown;  // its settings, with these cases
    again.request = &keep;
    again.cases.clear();
    again.case_models.clear();
    for (const FlightRecord* f : worst) {
      if (!f->trajectory.empty()) continue;
      again.cases.push_back(f->flight_case);
      again.case_models.push_back(flown.models->For(f->flight_case));
    }
    if (again.cases.empty()) continue;
    long actions = 0;
    std::vector<FlightRecord> records =
        is_policy ? FlyPolicy(*policy, again, &actions) : FlyOpenLoop(again);
    for (FlightRecord& r : records) {
      for (FlightRecord& f : result->flights) {
        if (f.contender != r.contender || f.flight_case.scenario != r.flight_case.scenario ||
            f.flight_case.index != r.flight_case.index)
          continue;
        if (f.outcome == r.outcome && f.flight_time_s == r.flight_time_s &&
            f.heat_load == r.heat_load) {
          f.trajectory = std::move(r.trajectory);
        }
      }
    }
  }
}

}  // namespace

void Validate(const EvaluationOptions& v) {
  Require(v.episodes >= 1 && v.episodes <= 1000000, "evaluation.episodes", v.episodes,
          "must be in [1, 1e6]");
  Validate(v.touchdown, "evaluation");
  Validate(v.dispersions, "evaluation");
  Require(v.threads >= 1 && v.threads <= 256, "evaluation.threads", v.threads,
          "must be in [1, 256]");
  Require(!v.contenders.empty(), "evaluation.contenders", "[]",
          "must name at least one of policy, replanning, open_loop");
  for (std::size_t i = 0; i < v.contenders.size(); ++i) {
    const std::string& name = v.contenders[i];
    Require(name == "policy" || name == "replanning" || name == "open_loop",
            "evaluation.contenders[" + std::to_string(i) + "]", "\"" + name + "\"",
            "must be policy, replanning or open_loop");
    Require(std::find(v.contenders.begin(), v.contenders.begin() + static_cast<long>(i), name) ==
                v.contenders.begin() + static_cast<long>(i),
            "evaluation.contenders[" + std::to_string(i) + "]", "\"" + name + "\"",
            "must not repeat");
  }
  Require(v.oracle_max_iterations >= 1 && v.oracle_max_iterations <= 100000,
          "evaluation.oracle_max_iterations", v.oracle_max_iterations, "must be in [1, 100000]");
  Require(std::isfinite(v.oracle_max_solve_s) && v.oracle_max_solve_s >= 0.0,
          "evaluation.oracle_max_solve_s", v.oracle_max_solve_s,
          "must be finite and >= 0 (0: no wall budget)");
  Require(std::isfinite(v.final_approach_below_km) && v.final_approach_below_km >= 0.0 &&
              v.final_approach_below_km <= 1e4,
          "evaluation.final_approach_below_km", v.final_approach_below_km,
          "must be in [0, 1e4] km (0: no finer sampling)");
  Require(std::isfinite(v.final_approach_sample_interval_s) &&
              v.final_approach_sample_interval_s >= 0.01 &&
              v.final_approach_sample_interval_s <= 1e4,
          "evaluation.final_approach_sample_interval_s", v.final_approach_sample_interval_s,
          "must be in [0.01, 1e4] s");
  for (Scenario family : AllScenarios()) {
    if (IsStressFamily(family)) Validate(v.Family(family), "evaluation." + ToString(family));
  }
}

const StressFamily& EvaluationOptions::Family(Scenario family) const {
  switch (family) {
    case Scenario::kWide:
      return wide;
    case Scenario::kProfile:
      return profile;
    case Scenario::kWinds:
      return winds;
    case Scenario::kSensing:
      return sensing;
    case Scenario::kActuation:
      return actuation;
    case Scenario::kAll:
      return all;
    default:
      throw std::logic_error("EvaluationOptions::Family: not a stress family");
  }
}

FlightCase NominalCase(const EvaluatorSetup& setup) {
  return NominalCase(setup.atmosphere, setup.vehicle, setup.environment.initial_altitude_km);
}

ContenderSelection SelectContenders(const std::vector<std::string>& names, bool have_policy,
                                    bool oracle) {
  auto wants = [&](const char* name) {
    return std::find(names.begin(), names.end(), name) != names.end();
  };
  for (const std::string& name : names) {
    Require(name == "policy" || name == "replanning" || name == "open_loop", "--contenders", name,
            "must be policy, replanning or open_loop");
  }
  if (wants("policy") && !have_policy) {
    throw InputError(
        "--policy: (missing): the contender policy needs a policy file (or leave policy out of "
        "--contenders)");
  }
  ContenderSelection selection;
  selection.policy = wants("policy");
  selection.replanning = wants("replanning");
  selection.open_loop = wants("open_loop");
  selection.oracle = oracle;
  return selection;
}

EvaluationResult RunEvaluation(const EvaluationRequest& request) {
  const EvaluatorSetup& setup = request.setup;
  const ContenderSelection& run = request.contenders;
  const Baseline& baseline = request.baseline;
  EvaluationResult result;
  for (const auto& [flies, name] : {std::pair{run.policy, "policy"},
                                    {run.replanning, "replanning"},
                                    {run.open_loop, "baseline"},
                                    {run.oracle, "oracle"}}) {
    (flies ? result.contenders_run : result.contenders_not_run).push_back(name);
  }
  if ((run.replanning || run.oracle) && !baseline.plan) {
    throw std::logic_error("RunEvaluation: re-planning and the oracle need the baseline's plan");
  }
  // inputs first: nothing is flown (or written) unless the policy and the baseline are sound
  std::optional<Policy> loaded;
  if (run.policy) {
    loaded = Policy::Load(request.policy_path, "--policy");
    Policy::SetThreads(1);
  }
  Require(std::fabs(baseline.initial_altitude_km - setup.environment.initial_altitude_km) <= 1e-9,
          "--baseline " + baseline.path + " initial_altitude_km", baseline.initial_altitude_km,
          "must equal the environment's initial_altitude_km (" +
              std::to_string(setup.environment.initial_altitude_km) +
              "): both must fly the same cases");
  if (loaded) {
    CheckPolicy(*loaded, request);
    result.policy_metadata = loaded->metadata;
  }
  result.baseline_summary = baseline.summary;
  {
    std::string names;
    for (const std::string& c : result.contenders_run) names += (names.empty() ? "" : ", ") + c;
    std::string families;
    for (Scenario f : request.families) families += (families.empty() ? "" : ", ") + ToString(f);
    const long family_cases = request.family_cases > 0 ? request.family_cases : request.dispersed;
    spdlog::info("evaluate {} ({}) against {}: {}{} dispersed flights each{}, {} thread(s)",
                 run.policy ? request.policy_path : "no policy", names, baseline.path,
                 request.nominal ? "1 nominal + " : "",
                 request.only_cases.empty() ? request.dispersed
                                            : static_cast<long>(request.only_cases.size()),
                 families.empty()
                     ? std::string()
                     : " + " +
                           std::to_string(request.only_cases.empty()
                                              ? family_cases
                                              : static_cast<long>(request.only_cases.size())) +
                           " in each stress family (" + families + ")",
                 request.threads);
  }
  // The cases are dealt to the MPI ranks (rank 0 flies the nominal case): the policy's in
  // lockstep groups, in turn; the other contenders fly each case alone, so their cases are
  // dealt one by one (a re-planning or oracle case costs seconds: a campaign of a few dozen
  // cases still spreads over every rank).
  const MpiWorld& world = MpiWorld::Get();
  const int ranks = request.across_ranks ? world.size() : 1,
            rank = request.across_ranks ? world.rank() : 0;
  CaseModels models(setup.planet, setup.atmosphere.density_interpolation, setup.vehicle);
  CaseSet set, per_case;
  std::vector<EvaluationCase> all_cases =
      MakeCases(NominalCase(setup), setup.evaluation.dispersions, request.nominal,
                request.dispersed, request.seed);
  for (Scenario family : request.families) {
    const long count = request.family_cases > 0 ? request.family_cases : request.dispersed;
    for (EvaluationCase& c :
         MakeFamilyCases(NominalCase(setup), family, setup.evaluation.Family(family), count,
                         request.seed, request.family_level))
      all_cases.push_back(std::move(c));
  }
  for (const EvaluationCase& c : all_cases) {
    const std::vector<long>& only = request.only_cases;
    if (c.scenario != Scenario::kNominal && !only.empty() &&
        std::find(only.begin(), only.end(), c.index) == only.end())
      continue;
    const long g = GroupOf(c);
    if ((g < 0 ? 0 : g % ranks) == rank) set.cases.push_back(c);
    if ((c.scenario == Scenario::kNominal ? 0 : c.index % ranks) == rank) {
      per_case.cases.push_back(c);
    }
  }
  for (CaseSet* s : {&set, &per_case}) {
    s->request = &request;
    s->models = &models;
    for (const auto& c : s->cases) s->case_models.push_back(models.For(c));
    s->sample_s = setup.sample_interval_s > 0.0 ? setup.sample_interval_s : 10.0;
    s->final_approach_sample_s = setup.evaluation.final_approach_sample_interval_s;
    s->final_approach_below_km = setup.evaluation.final_approach_below_km;
    s->t_end_s = std::max(setup.t_end_s, 4.0 * baseline.schedule.start_s.back());
  }

  std::vector<FlightRecord> policy, replanning, open_loop, oracle;
  if (run.policy) {
    if (!set.cases.empty()) result.inference_us_per_action = InferenceLatencyUs(*loaded, set);
    const auto start = Clock::now();
    policy = FlyPolicy(*loaded, set, &result.policy_actions);
    result.policy_wall_s = Seconds(start);
  }
  // with a site, the guidance re-plans to it and the oracle solves each case to it
  std::optional<LandingPlan> reference;
  if (baseline.plan) {
    reference = *baseline.plan;
    reference->options.target = setup.evaluation.target;
  }
  if (run.replanning) {
    const auto start = Clock::now();
    replanning = FlyReplanning(per_case, *reference);
    result.replanning_wall_s = Seconds(start);
  }
  if (run.oracle) {
    const auto start = Clock::now();
    oracle = FlyOracle(per_case, *reference);
    result.oracle_wall_s = Seconds(start);
  }
  if (run.open_loop) {
    const auto start = Clock::now();
    open_loop = FlyOpenLoop(per_case);
    result.baseline_wall_s = Seconds(start);
  }
  Append(std::move(policy), &result.flights);
  Append(std::move(replanning), &result.flights);
  Append(std::move(open_loop), &result.flights);
  Append(std::move(oracle), &result.flights);
  if (ranks > 1) GatherOnRoot(world, &result);
  if (world.root() || ranks == 1) {
    KeepWorstTrajectories(loaded ? &*loaded : nullptr, request, set, &result);
  }
  return result;
}

}  // namespace titanrl
