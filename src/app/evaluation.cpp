#include "app/evaluation.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <limits>
#include <chrono>
#include <cstring>
#include <tuple>
#include <type_traits>
#include <cmath>
#include <future>
#include <map>
#include <mutex>
#include <optional>
#include <random>

#include "app/mpi_world.h"
#include "app/outputs.h"
#include "control/guidance.h"
#include "rl/lander_env.h"
#include "util/error.h"

namespace titanrl {

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

void FillFromSimulator(const Simulator& sim, FlightRecord& r) {
  const double t = sim.time_s();
  r.flight_time_s = t;
  r.heat_load = sim.integrals().heat_load;
  r.mean_heating_rate = t > 0.0 ? r.heat_load / t : 0.0;
  r.mean_dynamic_pressure_pa = t > 0.0 ? sim.integrals().dynamic_pressure_pa_s / t : 0.0;
  r.peak_heating_rate = sim.peaks().heating_rate;
  r.peak_dynamic_pressure_pa = sim.peaks().dynamic_pressure_pa;
  r.peak_stagnation_temperature_k = sim.peaks().stagnation_temperature_k;
  r.touchdown_vertical_ms = -1000.0 * sim.state()[1];
  r.touchdown_horizontal_ms = 1000.0 * sim.state()[2];
  r.touchdown_speed_ms = std::hypot(r.touchdown_vertical_ms, r.touchdown_horizontal_ms);
}

void Judge(const EvaluationOptions& o, FlightRecord& r) {
  r.success = r.outcome == "touchdown" && r.touchdown_vertical_ms <= o.max_vertical_speed_ms &&
              std::fabs(r.touchdown_horizontal_ms) <= o.max_horizontal_speed_ms;
}

// Runs body(k) for k in [0, n) on `threads` threads, contiguous chunks.
template <typename Body>
void ParallelFor(long n, long threads, const Body& body) {
  threads = std::max(1L, std::min(threads, n));
  if (threads == 1) {
    for (long k = 0; k < n; ++k) body(k);
    return;
  }
  std::vector<std::future<void>> jobs;
  const long chunk = (n + threads - 1) / threads;
  for (long t = 0; t < threads; ++t) {
    const long begin = t * chunk, end = std::min(n, begin + chunk);
    if (begin >= end) break;
    jobs.push_back(std::async(std::launch::async, [&, begin, end] {
      for (long k = begin; k < end; ++k) body(k);
    }));
  }
  for (auto& j : jobs) j.get();  // rethrows the first failure
}

struct PolicyFlight {
  std::unique_ptr<LanderEnv> env;
  std::unique_ptr<TrajectoryRecorder> recorder;
  Observation observation{};
  FlightRecord record;
  double last_alpha = NAN;
  bool done = false;
};

}  // namespace

FlightCase NominalCase(const Config& config) {
  FlightCase base;
  base.atmosphere_table = config.atmosphere.table;
  base.density_scale = config.atmosphere.density_scale;
  base.mass_kg = config.vehicle.mass_kg;
  base.cd0 = config.vehicle.cd0;
  base.initial_altitude_km = config.environment.initial_altitude_km;
  return base;
}

std::vector<EvaluationCase> MakeCases(const Config& config, bool nominal, long dispersed,
                                      std::uint64_t seed) {
  std::vector<EvaluationCase> cases;
  const FlightCase base = NominalCase(config);
  if (nominal) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = base;
    c.scenario = "nominal";
    cases.push_back(c);
  }
  std::mt19937_64 rng = CaseRng(seed, CaseStream::kEvaluation);
  for (long k = 1; k <= dispersed; ++k) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = DrawCase(config.evaluation.dispersions, base, rng);
    c.scenario = "dispersed";
    c.index = k;
    cases.push_back(c);
  }
  return cases;
}

namespace {

// A byte image of flight records for the gather: every rank runs the same binary on one kind
// of machine, so doubles travel as their bytes (NaN included) and samples as their structs.
class Packer {
 public:
  template <class T>
  void Put(const T& value) {
    static_assert(std::is_trivially_copyable<T>::value, "raw bytes only");
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void PutString(const std::string& text) {
    Put<std::uint64_t>(text.size());
    bytes_ += text;
  }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

class Unpacker {
 public:
  explicit Unpacker(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  T Get() {
    T value;
    if (at_ + sizeof(T) > bytes_.size()) throw std::runtime_error("truncated flight records from a rank");
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }
  std::string GetString() {
    const auto n = Get<std::uint64_t>();
    if (at_ + n > bytes_.size()) throw std::runtime_error("truncated flight records from a rank");
    std::string text = bytes_.substr(at_, n);
    at_ += n;
    return text;
  }
  bool done() const { return at_ == bytes_.size(); }

 private:
  const std::string& bytes_;
  std::size_t at_ = 0;
};

void Pack(const FlightRecord& f, Packer& p) {
  p.PutString(f.contender);
  const EvaluationCase& c = f.flight_case;
  p.PutString(c.scenario);
  p.Put(c.index);
  p.PutString(c.atmosphere_table);
  for (double v : {c.density_scale, c.mass_kg, c.cd0, c.initial_altitude_km, c.along_track_scale}) p.Put(v);
  p.PutString(f.outcome);
  p.Put(f.success);
  for (const MetricInfo& m : FlightMetrics()) p.Put(f.*m.field);
  p.Put(f.episode_return);
  p.Put(f.control_steps);
  p.Put(f.replans);
  p.Put(f.failed_replans);
  p.Put<std::uint64_t>(f.replan_wall_s.size());
  for (double v : f.replan_wall_s) p.Put(v);
  p.Put(f.density_estimate);
  p.PutString(f.solver_status);
  p.Put<std::uint64_t>(f.trajectory.size());
  for (const TrajectorySample& s : f.trajectory) p.Put(s);
}

FlightRecord Unpack(Unpacker& u) {
  FlightRecord f;
  f.contender = u.GetString();
  EvaluationCase& c = f.flight_case;
  c.scenario = u.GetString();
  c.index = u.Get<long>();
  c.atmosphere_table = u.GetString();
  for (double* v : {&c.density_scale, &c.mass_kg, &c.cd0, &c.initial_altitude_km, &c.along_track_scale}) {
    *v = u.Get<double>();
  }
  f.outcome = u.GetString();
  f.success = u.Get<bool>();
  for (const MetricInfo& m : FlightMetrics()) f.*m.field = u.Get<double>();
  f.episode_return = u.Get<double>();
  f.control_steps = u.Get<long>();
  f.replans = u.Get<long>();
  f.failed_replans = u.Get<long>();
  f.replan_wall_s.resize(u.Get<std::uint64_t>());
  for (double& v : f.replan_wall_s) v = u.Get<double>();
  f.density_estimate = u.Get<double>();
  f.solver_status = u.GetString();
  f.trajectory.resize(u.Get<std::uint64_t>());
  for (TrajectorySample& s : f.trajectory) s = u.Get<TrajectorySample>();
  return f;
}

// Rank 0 receives every rank's flights and orders them as one process flies them: by
// contender (ContenderNames), each nominal first and then by case index. Wall times are
// the slowest rank's; the action count is the sum.
void GatherOnRoot(const MpiWorld& world, EvaluationResult* result) {
  Packer p;
  p.Put(result->policy_wall_s);
  p.Put(result->baseline_wall_s);
  p.Put(result->replanning_wall_s);
  p.Put(result->oracle_wall_s);
  p.Put(result->policy_actions);
  p.Put<std::uint64_t>(result->flights.size());
  for (const FlightRecord& f : result->flights) Pack(f, p);
  const std::vector<std::string> parts = world.Gather(p.bytes());
  if (!world.root()) return;
  result->flights.clear();
  result->policy_actions = 0;
  for (const std::string& part : parts) {
    Unpacker u(part);
    result->policy_wall_s = std::max(result->policy_wall_s, u.Get<double>());
    result->baseline_wall_s = std::max(result->baseline_wall_s, u.Get<double>());
    result->replanning_wall_s = std::max(result->replanning_wall_s, u.Get<double>());
    result->oracle_wall_s = std::max(result->oracle_wall_s, u.Get<double>());
    result->policy_actions += u.Get<long>();
    const auto n = u.Get<std::uint64_t>();
    for (std::uint64_t k = 0; k < n; ++k) result->flights.push_back(Unpack(u));
    if (!u.done()) throw std::runtime_error("flight records from a rank have trailing bytes");
  }
  std::stable_sort(result->flights.begin(), result->flights.end(), [](const FlightRecord& a, const FlightRecord& b) {
    auto key = [](const FlightRecord& f) {
      const auto& names = ContenderNames();
      return std::make_tuple(std::find(names.begin(), names.end(), f.contender) - names.begin(),
                             f.flight_case.scenario != "nominal", f.flight_case.index);
    };
    return key(a) < key(b);
  });
}

}  // namespace

EvaluationResult RunEvaluation(const EvaluationRequest& request) {
  const Config& config = request.config;
  EvaluationResult result;
  // who flies: the request's contenders, else the config's; the policy only with --policy
  const bool explicit_contenders = !request.contenders.empty();
  const std::vector<std::string>& wanted = explicit_contenders ? request.contenders : config.evaluation.contenders;
  auto wants = [&](const char* name) { return std::find(wanted.begin(), wanted.end(), name) != wanted.end(); };
  for (const std::string& name : wanted) {
    Require(name == "policy" || name == "replanning" || name == "open_loop", "--contenders", name,
            "must be policy, replanning or open_loop");
  }
  if (explicit_contenders && wants("policy") && request.policy_path.empty()) {
    throw InputError("--policy: (missing): the contender policy needs a policy file (or leave policy out of --contenders)");
  }
  const bool run_policy = wants("policy") && !request.policy_path.empty();
  const bool run_replanning = wants("replanning"), run_open_loop = wants("open_loop"), run_oracle = request.oracle;
  for (const auto& [run, name] : {std::pair{run_policy, "policy"}, {run_replanning, "replanning"},
                                  {run_open_loop, "baseline"}, {run_oracle, "oracle"}}) {
    (run ? result.contenders_run : result.contenders_not_run).push_back(name);
  }
  // inputs first: nothing is flown (or written) unless the policy and the baseline are sound
  std::optional<Policy> loaded;
  if (run_policy) {
    loaded = Policy::Load(request.policy_path, "--policy");
    Policy::SetThreads(1);
  }
  const nlohmann::json solution = ReadSolutionJson(request.baseline_path, "--baseline");
  const ControlSchedule schedule = SolutionSchedule(solution, request.baseline_path, "--baseline");
  const double baseline_h0 = solution["initial_altitude_km"].get<double>();
  Require(std::fabs(baseline_h0 - config.environment.initial_altitude_km) <= 1e-9,
          "--baseline " + request.baseline_path + " initial_altitude_km", baseline_h0,
          "must equal the environment's initial_altitude_km (" +
              std::to_string(config.environment.initial_altitude_km) + "): both must fly the same cases");
  // the re-planning guidance and the oracle solve the baseline's own problem
  LandingPlan reference;
  if (run_replanning || run_oracle) reference = LandingPlanFromSolution(solution, request.baseline_path, "--baseline");
  if (run_policy) {
    Policy& policy = *loaded;
    const std::size_t env_actions = config.environment.actions == ActionSet::kAlphaThrust ? 2 : 1;
    if (policy.action_names.size() != env_actions) {
      throw InputError(request.policy_path + ": the policy sets " + std::to_string(policy.action_names.size()) +
                       " action(s) but environment.actions = \"" + ToString(config.environment.actions) +
                       "\" needs " + std::to_string(env_actions));
    }
    const double env_low[] = {config.environment.alpha_min_deg / kDegPerRad, config.environment.thrust_min_n};
    const double env_high[] = {config.environment.alpha_max_deg / kDegPerRad, config.environment.thrust_max_n};
    for (std::size_t j = 0; j < env_actions; ++j) {
      const double slack = 1e-6 * std::max(1.0, env_high[j] - env_low[j]);
      if (policy.action_low[j] < env_low[j] - slack || policy.action_high[j] > env_high[j] + slack) {
        throw InputError(request.policy_path + ": metadata bounds of " + policy.action_names[j] + " [" +
                         std::to_string(policy.action_low[j]) + ", " + std::to_string(policy.action_high[j]) +
                         "] exceed the environment's [" + std::to_string(env_low[j]) + ", " +
                         std::to_string(env_high[j]) + "]");
      }
    }
    result.policy_metadata = policy.metadata;
  }
  result.baseline_summary = {{"path", request.baseline_path},
                             {"cost_name", solution.value("cost_name", "")},
                             {"cost", solution.value("cost", 0.0)},
                             {"success", solution.value("success", false)},
                             {"touchdown", solution.value("touchdown", nlohmann::json())},
                             {"segments", solution["segments"].size()}};

  {
    std::string names;
    for (const std::string& c : result.contenders_run) names += (names.empty() ? "" : ", ") + c;
    spdlog::info("evaluate {} ({}) against {}: {}{} dispersed flights each, {} thread(s)",
                 run_policy ? request.policy_path : "no policy", names, request.baseline_path,
                 request.nominal ? "1 nominal + " : "", request.dispersed, request.threads);
  }
  // lockstep groups: the nominal case alone, the dispersed ones in groups of consecutive
  // indices. A batched forward can differ from another batch's in the last bits (BLAS
  // blocking), so a case's flight depends on its group only: the same on any number of ranks.
  // Groups are dealt to the MPI ranks in turn (rank 0 flies the nominal case).
  const MpiWorld& world = MpiWorld::Get();
  const int ranks = request.across_ranks ? world.size() : 1, rank = request.across_ranks ? world.rank() : 0;
  const std::vector<EvaluationCase> all_cases = MakeCases(config, request.nominal, request.dispersed, request.seed);
  auto group_of = [](const EvaluationCase& c) { return c.scenario == "nominal" ? -1L : (c.index - 1) / kLockstepGroup; };
  std::vector<EvaluationCase> cases;
  for (const EvaluationCase& c : all_cases) {
    const long g = group_of(c);
    if ((g < 0 ? 0 : g % ranks) == rank) cases.push_back(c);
  }
  CaseModels models(config.planet, config.atmosphere.density_interpolation, config.vehicle);
  std::vector<std::shared_ptr<const FlightModel>> case_models;
  for (const auto& c : cases) case_models.push_back(models.For(c));
  const double sample_s = config.simulation.sample_interval_s > 0.0 ? config.simulation.sample_interval_s : 10.0;

  const double t_end_s = std::max(config.simulation.t_end_s, 4.0 * schedule.start_s.back());
  auto initial_state = [&](std::size_t k) {
    State x0 = CircularOrbit(*case_models[k], cases[k].initial_altitude_km);
    x0[2] *= cases[k].along_track_scale;
    return x0;
  };
  auto keep_trajectory = [&](std::size_t k) { return request.keep_trajectories || cases[k].scenario == "nominal"; };
  auto outcome_of = [](SimStatus status) {
    return status == SimStatus::kTouchdown ? "touchdown" : status == SimStatus::kTimeLimit ? "time_limit" : "failure";
  };
  std::vector<PolicyFlight> flights;
  if (run_policy) {
  Policy& policy = *loaded;
  // inference latency at a batch of one
  if (!cases.empty()) {
    LanderEnvOptions latency_options = config.environment;
    latency_options.observations = policy.observation_set;
    LanderEnv env(case_models[0], config.integrator, latency_options);
    const Observation o = env.ResetAt(cases[0].initial_altitude_km, cases[0].along_track_scale);
    policy.Act(o);  // warm-up
    const int calls = 2000;
    const auto t0 = Clock::now();
    for (int k = 0; k < calls; ++k) policy.Act(o);
    result.inference_us_per_action = 1e6 * Seconds(t0) / calls;
  }

  // the policy: every case in lockstep, one batched forward per tick, environments stepped
  // on the worker threads
  const auto policy_start = Clock::now();
  flights.resize(cases.size());
  LanderEnvOptions env_options = config.environment;
  env_options.observations = policy.observation_set;
  env_options.initial_altitude_spread_km = 0.0;
  env_options.along_track_speed_spread = 0.0;
  for (std::size_t k = 0; k < cases.size(); ++k) {
    PolicyFlight& f = flights[k];
    f.env = std::make_unique<LanderEnv>(case_models[k], config.integrator, env_options);
    f.observation = f.env->ResetAt(cases[k].initial_altitude_km, cases[k].along_track_scale);
    if (request.keep_trajectories || cases[k].scenario == "nominal") {
      f.recorder = std::make_unique<TrajectoryRecorder>(sample_s);
    }
    f.record.contender = "policy";
    f.record.flight_case = cases[k];
  }
  // every group flies in lockstep with one batched forward per group and tick (the groups'
  // flights step together on the worker threads)
  std::vector<std::size_t> active;
  std::vector<Observation> batch;
  std::vector<double> actions, group_actions;
  while (true) {
    active.clear();
    actions.clear();
    for (std::size_t k = 0; k < flights.size();) {
      const long group = group_of(cases[k]);
      batch.clear();
      for (; k < flights.size() && group_of(cases[k]) == group; ++k) {
        if (flights[k].done) continue;
        active.push_back(k);
        batch.push_back(flights[k].observation);
      }
      if (batch.empty()) continue;
      policy.ActBatch(batch, group_actions);
      actions.insert(actions.end(), group_actions.begin(), group_actions.end());
    }
    if (active.empty()) break;
    result.policy_actions += static_cast<long>(active.size());
    const std::size_t n = policy.action_names.size();
    ParallelFor(static_cast<long>(active.size()), request.threads, [&](long i) {
      PolicyFlight& f = flights[active[i]];
      const std::vector<double> action(actions.begin() + i * n, actions.begin() + (i + 1) * n);
      const StepResult r = f.env->Step(action, f.recorder.get());
      f.observation = r.observation;
      f.record.episode_return += r.reward;
      f.record.thrust_impulse_ns += r.controls.thrust_n * r.dt_s;
      if (std::isfinite(f.last_alpha)) f.record.alpha_variation_rad += std::fabs(r.controls.alpha_rad - f.last_alpha);
      f.last_alpha = r.controls.alpha_rad;
      ++f.record.control_steps;
      if (r.done()) {
        f.done = true;
        f.record.outcome = r.end == EpisodeEnd::kIntegratorFailure ? "failure" : ToString(r.end);
        FillFromSimulator(f.env->simulator(), f.record);
        Judge(config.evaluation, f.record);
        if (f.recorder) f.record.trajectory = f.recorder->samples();
      }
    });
  }
  result.policy_wall_s = Seconds(policy_start);
  }

  // the re-planning guidance: each case flown closed loop, re-solved from its true state with
  // the guidance's model (the nominal one, its density scaled by the estimate when asked)
  std::vector<FlightRecord> guided;
  if (run_replanning) {
    const auto start = Clock::now();
    guided.resize(cases.size());
    const FlightCase nominal_case = NominalCase(config);
    std::mutex models_mutex;
    const GuidanceModel guidance_model = [&](double factor) {
      FlightCase c = nominal_case;
      c.density_scale *= factor;
      std::lock_guard<std::mutex> lock(models_mutex);
      return models.For(c);
    };
    ParallelFor(static_cast<long>(cases.size()), request.threads, [&](long k) {
      Simulator sim(case_models[k], config.integrator);
      std::unique_ptr<TrajectoryRecorder> recorder;
      if (keep_trajectory(k)) recorder = std::make_unique<TrajectoryRecorder>(sample_s);
      const GuidedFlight g = FlyGuided(sim, 0.0, initial_state(k), guidance_model, reference, config.guidance, t_end_s,
                                       recorder.get());
      FlightRecord& r = guided[k];
      r.contender = "replanning";
      r.flight_case = cases[k];
      r.outcome = outcome_of(g.run.status);
      FillFromSimulator(sim, r);
      Judge(config.evaluation, r);
      r.thrust_impulse_ns = g.thrust_impulse_ns;
      r.alpha_variation_rad = g.alpha_variation_rad;
      r.control_steps = g.control_changes;
      r.replans = static_cast<long>(g.replans.size());
      for (const ReplanRecord& rp : g.replans) {
        r.failed_replans += rp.adopted ? 0 : 1;
        r.replan_wall_s.push_back(rp.wall_time_s);
      }
      r.density_estimate = g.density_scale;
      if (recorder) r.trajectory = recorder->samples();
    });
    result.replanning_wall_s = Seconds(start);
  }

  // the oracle: each case's problem solved with its own true model from its own start,
  // warm-started from the baseline, and its plan flown open loop in that model
  std::vector<FlightRecord> oracle;
  if (run_oracle) {
    const auto start = Clock::now();
    oracle.resize(cases.size());
    ParallelFor(static_cast<long>(cases.size()), request.threads, [&](long k) {
      OptimalControlOptions o = reference.options;
      const State x0 = initial_state(k);
      o.initial_state = {x0[0] + case_models[k]->planet().radius_km, x0[1], x0[2]};
      o.max_iterations = config.evaluation.oracle_max_iterations;
      o.max_wall_s = config.evaluation.oracle_max_solve_s;
      OptimalControlResult solved;
      try {
        OptimalLandingProblem problem(case_models[k], reference.integrator, o);
        WarmStartFromPlan(problem, reference.result, 0);
        solved = SolveOptimalLanding(problem, {});
        if (!solved.success && solved.status != "max_wall_time") {
          // a cold start from the constant guess before the case is called unlandable
          OptimalLandingProblem cold(case_models[k], reference.integrator, o);
          const OptimalControlResult second = SolveOptimalLanding(cold, {});
          if (second.success || !solved.touchdown) solved = second;
        }
      } catch (const std::exception& e) {
        solved.success = false;
        solved.status = "error";
      }
      FlightRecord& r = oracle[k];
      r.contender = "oracle";
      r.flight_case = cases[k];
      r.solver_status = solved.status;
      Simulator sim(case_models[k], config.integrator);
      std::unique_ptr<TrajectoryRecorder> recorder;
      if (keep_trajectory(k)) recorder = std::make_unique<TrajectoryRecorder>(sample_s);
      if (solved.segments.empty()) {
        r.outcome = "failure";
        FillFromSimulator(sim, r);
      } else {
        const ControlSchedule plan = ScheduleOf(solved.segments);
        const RunResult run = Fly(sim, 0.0, x0, MakeScheduleLaw(plan), t_end_s, recorder.get());
        r.outcome = outcome_of(run.status);
        FillFromSimulator(sim, r);
        for (const SolutionSegment& seg : solved.segments) {
          r.thrust_impulse_ns += seg.controls.thrust_n * seg.duration_s;
          ++r.control_steps;
        }
        for (std::size_t i = 1; i < solved.segments.size(); ++i) {
          r.alpha_variation_rad += std::fabs(solved.segments[i].controls.alpha_rad - solved.segments[i - 1].controls.alpha_rad);
        }
      }
      // landable: the solver met the touchdown limits (inside its constraint margin) in its own
      // integration; the replay's speeds are reported as flown (they can differ from the
      // solver's by fractions of a mm/s, and an optimum sits on the limits)
      r.success = solved.success && solved.touchdown;
      if (recorder) r.trajectory = recorder->samples();
    });
    result.oracle_wall_s = Seconds(start);
  }

  // the baseline: its schedule replayed open-loop on every case (the time limit of `titanrl
  // simulate`, so that the nominal replay is that command's flight)
  const auto baseline_start = Clock::now();
  std::vector<FlightRecord> baseline(run_open_loop ? cases.size() : 0);
  if (run_open_loop) ParallelFor(static_cast<long>(cases.size()), request.threads, [&](long k) {
    auto sim = std::make_unique<Simulator>(case_models[k], config.integrator);
    std::unique_ptr<TrajectoryRecorder> recorder;
    if (request.keep_trajectories || cases[k].scenario == "nominal") {
      recorder = std::make_unique<TrajectoryRecorder>(sample_s);
    }
    const RunResult run = Fly(*sim, 0.0, initial_state(k), MakeScheduleLaw(schedule), t_end_s, recorder.get());
    FlightRecord& r = baseline[k];
    r.contender = "baseline";
    r.flight_case = cases[k];
    r.outcome = outcome_of(run.status);
    FillFromSimulator(*sim, r);
    Judge(config.evaluation, r);
    // control effort of the schedule over the flight
    double last_alpha = NAN;
    for (std::size_t s = 0; s < schedule.start_s.size(); ++s) {
      const double begin = std::max(0.0, schedule.start_s[s]);
      const double end = std::min(run.t_s, s + 1 < schedule.start_s.size() ? schedule.start_s[s + 1] : run.t_s);
      if (end <= begin) continue;
      r.thrust_impulse_ns += schedule.controls[s].thrust_n * (end - begin);
      if (std::isfinite(last_alpha)) r.alpha_variation_rad += std::fabs(schedule.controls[s].alpha_rad - last_alpha);
      last_alpha = schedule.controls[s].alpha_rad;
      ++r.control_steps;
    }
    if (recorder) r.trajectory = recorder->samples();
  });
  result.baseline_wall_s = run_open_loop ? Seconds(baseline_start) : 0.0;
  for (auto& f : flights) result.flights.push_back(std::move(f.record));
  for (auto& g : guided) result.flights.push_back(std::move(g));
  for (auto& b : baseline) result.flights.push_back(std::move(b));
  for (auto& o : oracle) result.flights.push_back(std::move(o));
  if (ranks > 1) GatherOnRoot(world, &result);
  return result;
}

std::string ContenderTitle(const std::string& contender) {
  if (contender == "policy") return "learned policy (closed loop)";
  if (contender == "replanning") return "optimal guidance (re-planning)";
  if (contender == "baseline") return "optimal-control plan (open loop)";
  if (contender == "oracle") return "oracle (the case's true model)";
  return contender;
}

const std::vector<MetricInfo>& FlightMetrics() {
  static const std::vector<MetricInfo> metrics = {
      {"touchdown_vertical_ms", "m/s", "sink rate at touchdown (positive down); the final state when there was no touchdown", &FlightRecord::touchdown_vertical_ms},
      {"touchdown_horizontal_ms", "m/s", "along-track speed at touchdown", &FlightRecord::touchdown_horizontal_ms},
      {"touchdown_speed_ms", "m/s", "total speed at touchdown", &FlightRecord::touchdown_speed_ms},
      {"flight_time_s", "s", "time from the start to touchdown (or the end of the flight)", &FlightRecord::flight_time_s},
      {"heat_load", "sqrt(kg/m^3) (m/s)^3 s", "time integral of the heating-rate indicator sqrt(rho) v^3: what the optimal control minimises", &FlightRecord::heat_load},
      {"mean_heating_rate", "sqrt(kg/m^3) (m/s)^3", "heat load divided by flight time (the chapter's cost)", &FlightRecord::mean_heating_rate},
      {"peak_heating_rate", "sqrt(kg/m^3) (m/s)^3", "largest heating-rate indicator along the flight", &FlightRecord::peak_heating_rate},
      {"mean_dynamic_pressure_pa", "Pa", "time mean of the dynamic pressure rho v^2 / 2", &FlightRecord::mean_dynamic_pressure_pa},
      {"peak_dynamic_pressure_pa", "Pa", "largest dynamic pressure", &FlightRecord::peak_dynamic_pressure_pa},
      {"peak_stagnation_temperature_k", "K", "largest stagnation temperature", &FlightRecord::peak_stagnation_temperature_k},
      {"thrust_impulse_ns", "N s", "control effort: thrust integrated over time", &FlightRecord::thrust_impulse_ns},
      {"alpha_variation_rad", "rad", "control activity: sum of |changes| of the angle of attack", &FlightRecord::alpha_variation_rad},
  };
  return metrics;
}

double MetricValue(const FlightRecord& f, const std::string& name) {
  for (const MetricInfo& m : FlightMetrics()) {
    if (name == m.name) return f.*m.field;
  }
  throw std::logic_error("unknown metric " + name);
}

namespace {
double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  if (v.size() == 1) return v[0];
  const double x = p / 100.0 * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(std::floor(x));
  const double w = x - i;
  return i + 1 < v.size() ? v[i] * (1.0 - w) + v[i + 1] * w : v[i];
}
}  // namespace

std::pair<double, double> WilsonInterval(long successes, long trials) {
  if (trials <= 0) return {0.0, 1.0};
  constexpr double z = 1.959963984540054;  // the 97.5 % quantile of the standard normal
  const double n = static_cast<double>(trials), p = successes / n;
  const double denominator = 1.0 + z * z / n;
  const double center = (p + z * z / (2.0 * n)) / denominator;
  const double half = z * std::sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denominator;
  return {std::max(0.0, center - half), std::min(1.0, center + half)};
}

nlohmann::json DispersionBreakdown(const std::vector<FlightRecord>& flights) {
  std::vector<const FlightRecord*> dispersed;
  std::vector<std::string> contenders;
  for (const FlightRecord& f : flights) {
    if (f.flight_case.scenario != "dispersed") continue;
    dispersed.push_back(&f);
    if (std::find(contenders.begin(), contenders.end(), f.contender) == contenders.end()) {
      contenders.push_back(f.contender);
    }
  }
  nlohmann::json out = nlohmann::json::object();
  if (dispersed.empty()) return out;
  auto group = [](const std::vector<const FlightRecord*>& members) {
    long soft = 0;
    for (const FlightRecord* f : members) soft += f->success ? 1 : 0;
    const long n = static_cast<long>(members.size());
    return nlohmann::json{{"flights", n}, {"successes", soft},
                          {"success_rate", n > 0 ? static_cast<double>(soft) / n : 0.0}};
  };
  // the atmosphere tables, in the order they first appear
  std::vector<std::string> tables;
  for (const FlightRecord* f : dispersed) {
    if (std::find(tables.begin(), tables.end(), f->flight_case.atmosphere_table) == tables.end()) {
      tables.push_back(f->flight_case.atmosphere_table);
    }
  }
  // tercile bounds of a case parameter over the cases (each case counted once)
  struct Parameter {
    const char* name;
    double FlightCase::*field;
  };
  const std::vector<Parameter> parameters{{"density_scale", &FlightCase::density_scale},
                                          {"mass_kg", &FlightCase::mass_kg},
                                          {"cd0", &FlightCase::cd0}};
  std::map<std::string, std::pair<double, double>> bounds;
  for (const Parameter& p : parameters) {
    std::map<long, double> per_case;
    for (const FlightRecord* f : dispersed) per_case[f->flight_case.index] = f->flight_case.*(p.field);
    std::vector<double> v;
    for (const auto& [index, value] : per_case) v.push_back(value);
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    bounds[p.name] = {v[(n - 1) / 3], v[(2 * (n - 1)) / 3]};
  }
  for (const std::string& contender : contenders) {
    std::vector<const FlightRecord*> mine;
    for (const FlightRecord* f : dispersed) {
      if (f->contender == contender) mine.push_back(f);
    }
    nlohmann::json c;
    c["atmosphere_table"] = nlohmann::json::array();
    for (const std::string& table : tables) {
      std::vector<const FlightRecord*> members;
      for (const FlightRecord* f : mine) {
        if (f->flight_case.atmosphere_table == table) members.push_back(f);
      }
      nlohmann::json g = group(members);
      g["group"] = table;
      c["atmosphere_table"].push_back(g);
    }
    for (const Parameter& p : parameters) {
      const auto [t1, t2] = bounds[p.name];
      c[p.name] = nlohmann::json::array();
      const char* names[] = {"lowest third", "middle third", "highest third"};
      for (int k = 0; k < 3; ++k) {
        std::vector<const FlightRecord*> members;
        double low = std::numeric_limits<double>::infinity(), high = -low;
        for (const FlightRecord* f : mine) {
          const double v = f->flight_case.*(p.field);
          const int tercile = v <= t1 ? 0 : v <= t2 ? 1 : 2;
          if (tercile != k) continue;
          members.push_back(f);
          low = std::min(low, v);
          high = std::max(high, v);
        }
        nlohmann::json g = group(members);
        g["group"] = names[k];
        g["low"] = members.empty() ? nlohmann::json() : nlohmann::json(low);
        g["high"] = members.empty() ? nlohmann::json() : nlohmann::json(high);
        c[p.name].push_back(g);
      }
    }
    out[contender] = c;
  }
  return out;
}

nlohmann::json WorstFlights(const std::vector<FlightRecord>& flights, std::size_t count) {
  std::map<std::string, std::vector<const FlightRecord*>> failed;
  for (const FlightRecord& f : flights) {
    if (f.flight_case.scenario == "dispersed" && !f.success) failed[f.contender].push_back(&f);
  }
  nlohmann::json out = nlohmann::json::object();
  for (auto& [contender, list] : failed) {
    std::stable_sort(list.begin(), list.end(), [](const FlightRecord* a, const FlightRecord* b) {
      const bool air_a = a->outcome != "touchdown", air_b = b->outcome != "touchdown";
      if (air_a != air_b) return air_a;
      if (air_a) return a->flight_case.index < b->flight_case.index;
      return a->touchdown_speed_ms > b->touchdown_speed_ms;
    });
    nlohmann::json worst = nlohmann::json::array();
    for (std::size_t k = 0; k < list.size() && k < count; ++k) {
      const FlightRecord& f = *list[k];
      nlohmann::json w{{"case", f.flight_case.index},
                       {"outcome", f.outcome},
                       {"atmosphere_table", f.flight_case.atmosphere_table},
                       {"density_scale", f.flight_case.density_scale},
                       {"mass_kg", f.flight_case.mass_kg},
                       {"cd0", f.flight_case.cd0},
                       {"initial_altitude_km", f.flight_case.initial_altitude_km},
                       {"along_track_scale", f.flight_case.along_track_scale},
                       {"flight_time_s", f.flight_time_s},
                       {"heat_load", f.heat_load}};
      if (f.outcome == "touchdown") {
        w["touchdown_vertical_ms"] = f.touchdown_vertical_ms;
        w["touchdown_horizontal_ms"] = f.touchdown_horizontal_ms;
      }
      worst.push_back(w);
    }
    out[contender] = worst;
  }
  return out;
}

nlohmann::json Aggregate(const std::vector<FlightRecord>& flights) {
  nlohmann::json out = nlohmann::json::object();
  std::map<std::pair<std::string, std::string>, std::vector<const FlightRecord*>> groups;
  for (const auto& f : flights) groups[{f.flight_case.scenario, f.contender}].push_back(&f);
  for (const auto& [key, group] : groups) {
    nlohmann::json g;
    long touchdowns = 0, successes = 0;
    for (const FlightRecord* f : group) {
      touchdowns += f->outcome == "touchdown";
      successes += f->success;
    }
    g["flights"] = group.size();
    g["touchdowns"] = touchdowns;
    g["successes"] = successes;
    g["success_rate"] = static_cast<double>(successes) / group.size();
    const auto [low, high] = WilsonInterval(successes, static_cast<long>(group.size()));
    g["success_rate_ci95"] = {low, high};
    // how the flights ended: a touchdown is soft (a success) or hard
    nlohmann::json outcomes = nlohmann::json::object();
    for (const FlightRecord* f : group) {
      const std::string key = f->outcome == "touchdown" ? (f->success ? "touchdown_soft" : "touchdown_hard") : f->outcome;
      outcomes[key] = outcomes.value(key, 0L) + 1;
    }
    g["outcomes"] = outcomes;
    for (const MetricInfo& m : FlightMetrics()) {
      // touchdown speeds are over the flights that touched down (null when none did)
      const bool touchdown_metric = std::string(m.name).rfind("touchdown_", 0) == 0;
      std::vector<double> v;
      for (const FlightRecord* f : group) {
        if (!touchdown_metric || f->outcome == "touchdown") v.push_back(MetricValue(*f, m.name));
      }
      if (v.empty()) {
        g["metrics"][m.name] = {{"mean", nullptr}, {"std", nullptr}, {"p5", nullptr}, {"p50", nullptr},
                                {"p95", nullptr}, {"flights", 0}};
        continue;
      }
      double mean = 0.0;
      for (double x : v) mean += x;
      mean /= v.size();
      double var = 0.0;
      for (double x : v) var += (x - mean) * (x - mean);
      const double std_dev = v.size() > 1 ? std::sqrt(var / (v.size() - 1)) : 0.0;
      g["metrics"][m.name] = {{"mean", mean}, {"std", std_dev}, {"p5", Percentile(v, 5)},
                              {"p50", Percentile(v, 50)}, {"p95", Percentile(v, 95)}, {"flights", v.size()}};
    }
    if (key.second == "policy") {
      double mean_return = 0.0;
      for (const FlightRecord* f : group) mean_return += f->episode_return;
      g["mean_episode_return"] = mean_return / group.size();
    }
    out[key.first][key.second] = g;
  }
  return out;
}

}  // namespace titanrl
