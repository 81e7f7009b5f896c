#include "app/evaluation.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <map>
#include <random>

#include "app/outputs.h"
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

EvaluationResult RunEvaluation(const EvaluationRequest& request) {
  const Config& config = request.config;
  EvaluationResult result;
  // inputs first: nothing is flown (or written) unless the policy and the baseline are sound
  Policy policy = Policy::Load(request.policy_path, "--policy");
  Policy::SetThreads(1);
  const nlohmann::json solution = ReadSolutionJson(request.baseline_path, "--baseline");
  const ControlSchedule schedule = SolutionSchedule(solution, request.baseline_path, "--baseline");
  const double baseline_h0 = solution["initial_altitude_km"].get<double>();
  Require(std::fabs(baseline_h0 - config.environment.initial_altitude_km) <= 1e-9,
          "--baseline " + request.baseline_path + " initial_altitude_km", baseline_h0,
          "must equal the environment's initial_altitude_km (" +
              std::to_string(config.environment.initial_altitude_km) + "): both must fly the same cases");
  const std::size_t env_actions = config.environment.actions == ActionSet::kAlphaThrust ? 2 : 1;
  if (policy.action_names.size() != env_actions) {
    throw InputError(request.policy_path + ": the policy sets " + std::to_string(policy.action_names.size()) +
                     " action(s) but environment.actions = \"" + ToString(config.environment.actions) +
                     "\" needs " + std::to_string(env_actions));
  }
  {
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
  }
  result.policy_metadata = policy.metadata;
  result.baseline_summary = {{"path", request.baseline_path},
                             {"cost_name", solution.value("cost_name", "")},
                             {"cost", solution.value("cost", 0.0)},
                             {"success", solution.value("success", false)},
                             {"touchdown", solution.value("touchdown", nlohmann::json())},
                             {"segments", solution["segments"].size()}};

  spdlog::info("evaluate {} against {}: {}{} dispersed flights each, {} thread(s)", request.policy_path,
               request.baseline_path, request.nominal ? "1 nominal + " : "", request.dispersed, request.threads);
  const std::vector<EvaluationCase> cases = MakeCases(config, request.nominal, request.dispersed, request.seed);
  CaseModels models(config.planet, config.atmosphere.density_interpolation, config.vehicle);
  std::vector<std::shared_ptr<const FlightModel>> case_models;
  for (const auto& c : cases) case_models.push_back(models.For(c));
  const double sample_s = config.simulation.sample_interval_s > 0.0 ? config.simulation.sample_interval_s : 10.0;

  // inference latency at a batch of one
  {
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
  std::vector<PolicyFlight> flights(cases.size());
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
  std::vector<std::size_t> active;
  std::vector<Observation> batch;
  std::vector<double> actions;
  // the nominal flight is a batch of its own: a batched forward can differ from a batch of
  // one in the last bits (BLAS blocking), and the nominal result must not depend on how many
  // dispersed cases fly beside it
  for (const bool nominal_group : {true, false}) {
  while (true) {
    active.clear();
    batch.clear();
    for (std::size_t k = 0; k < flights.size(); ++k) {
      if ((cases[k].scenario == "nominal") != nominal_group) continue;
      if (!flights[k].done) {
        active.push_back(k);
        batch.push_back(flights[k].observation);
      }
    }
    if (active.empty()) break;
    policy.ActBatch(batch, actions);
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
  }
  result.policy_wall_s = Seconds(policy_start);

  // the baseline: its schedule replayed open-loop on every case
  const auto baseline_start = Clock::now();
  std::vector<FlightRecord> baseline(cases.size());
  // the time limit of `titanrl simulate`, so that the nominal replay is that command's flight
  const double t_end_s = std::max(config.simulation.t_end_s, 4.0 * schedule.start_s.back());
  ParallelFor(static_cast<long>(cases.size()), request.threads, [&](long k) {
    auto sim = std::make_unique<Simulator>(case_models[k], config.integrator);
    std::unique_ptr<TrajectoryRecorder> recorder;
    if (request.keep_trajectories || cases[k].scenario == "nominal") {
      recorder = std::make_unique<TrajectoryRecorder>(sample_s);
    }
    State x0 = CircularOrbit(*case_models[k], cases[k].initial_altitude_km);
    x0[2] *= cases[k].along_track_scale;
    const RunResult run = Fly(*sim, 0.0, x0, MakeScheduleLaw(schedule), t_end_s, recorder.get());
    FlightRecord& r = baseline[k];
    r.contender = "baseline";
    r.flight_case = cases[k];
    r.outcome = run.status == SimStatus::kTouchdown ? "touchdown"
                : run.status == SimStatus::kTimeLimit ? "time_limit" : "failure";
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
  result.baseline_wall_s = Seconds(baseline_start);
  for (auto& f : flights) result.flights.push_back(std::move(f.record));
  for (auto& b : baseline) result.flights.push_back(std::move(b));
  return result;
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
    for (const MetricInfo& m : FlightMetrics()) {
      std::vector<double> v;
      for (const FlightRecord* f : group) v.push_back(MetricValue(*f, m.name));
      double mean = 0.0;
      for (double x : v) mean += x;
      mean /= v.size();
      double var = 0.0;
      for (double x : v) var += (x - mean) * (x - mean);
      const double std_dev = v.size() > 1 ? std::sqrt(var / (v.size() - 1)) : 0.0;
      g["metrics"][m.name] = {{"mean", mean}, {"std", std_dev}, {"p5", Percentile(v, 5)},
                              {"p50", Percentile(v, 50)}, {"p95", Percentile(v, 95)}};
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
