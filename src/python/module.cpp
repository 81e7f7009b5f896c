// The titanrl Python extension (_titanrl): the C++ landing environment, a vector of them
// stepped with the GIL released, the simulator, the atmosphere tables, exported policies and
// the evaluator's dispersed cases. It wraps the library; the Gymnasium-facing classes are in
// python/titanrl/__init__.py.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "app/config.h"
#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "rl/lander_env.h"
#include "rl/policy_file.h"
#include "sim/atmosphere.h"
#include "sim/dispersions.h"
#include "sim/simulator.h"
#include "util/error.h"

namespace py = pybind11;

namespace titanrl {
namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

py::dict FlightCaseDict(const FlightCase& c) {
  py::dict d;
  d["atmosphere_table"] = c.atmosphere_table;
  d["density_scale"] = c.density_scale;
  d["mass_kg"] = c.mass_kg;
  d["cd0"] = c.cd0;
  d["initial_altitude_km"] = c.initial_altitude_km;
  d["along_track_scale"] = c.along_track_scale;
  return d;
}

py::dict CaseDict(const EvaluationCase& c) {
  py::dict d;
  d["scenario"] = ToString(c.scenario);
  d["index"] = c.index;
  for (const auto& [key, value] : FlightCaseDict(c)) d[key] = value;
  return d;
}

// repr(value), for a message about a value of the wrong type
std::string Repr(const py::handle& value) { return py::str(py::repr(value)).cast<std::string>(); }

// `value` as a T, or InputError naming `field`, the value and `what` it must be
template <typename T>
T CastField(const py::handle& value, const std::string& field, const std::string& what) {
  try {
    return py::cast<T>(value);
  } catch (const py::cast_error&) {
    throw InputError(FieldMessage(field, Repr(value), "must be " + what));
  }
}

// The keys a case dict may hold: those evaluation_cases() gives (scenario and index name the
// case and do not change its model).
constexpr const char* kCaseKeys[] = {
    "scenario", "index", "atmosphere_table",    "density_scale",
    "mass_kg",  "cd0",   "initial_altitude_km", "along_track_scale"};

FlightCase CaseFromDict(const py::dict& d, const FlightCase& nominal) {
  std::string known;
  for (const char* key : kCaseKeys) known += (known.empty() ? "" : ", ") + std::string(key);
  for (const auto& item : d) {
    const std::string key = CastField<std::string>(item.first, "case key", "a string");
    Require(std::find(std::begin(kCaseKeys), std::end(kCaseKeys), key) != std::end(kCaseKeys),
            "case key", key, "must be one of " + known);
  }
  FlightCase c = nominal;
  auto number = [&](const char* key, double* value) {
    if (!d.contains(key)) return;
    const py::handle v = d[key];
    Require(!py::isinstance<py::bool_>(v) && !py::isinstance<py::str>(v),
            std::string("case.") + key, Repr(v), "must be a number");
    *value = CastField<double>(v, std::string("case.") + key, "a number");
    Require(std::isfinite(*value), std::string("case.") + key, *value, "must be finite");
  };
  if (d.contains("atmosphere_table"))
    c.atmosphere_table =
        CastField<std::string>(d["atmosphere_table"], "case.atmosphere_table", "a string");
  number("density_scale", &c.density_scale);
  number("mass_kg", &c.mass_kg);
  number("cd0", &c.cd0);
  number("initial_altitude_km", &c.initial_altitude_km);
  number("along_track_scale", &c.along_track_scale);
  Require(c.density_scale > 0.0, "case.density_scale", c.density_scale, "must be > 0");
  Require(c.mass_kg > 0.0, "case.mass_kg", c.mass_kg, "must be > 0");
  Require(c.cd0 >= 0.0, "case.cd0", c.cd0, "must be >= 0");
  return c;
}

py::array_t<double> ToArray(const Observation& o) {
  py::array_t<double> a(o.size);
  for (int j = 0; j < o.size; ++j) a.mutable_at(j) = o[j];
  return a;
}

py::dict StepInfo(const StepResult& r, const LanderEnv& env) {
  py::dict info;
  py::dict terms;
  terms["heat"] = r.terms.heat;
  terms["heat_rate"] = r.terms.heat_rate;
  terms["touchdown_exp"] = r.terms.touchdown_exp;
  terms["touchdown_speed"] = r.terms.touchdown_speed;
  terms["soft_landing_bonus"] = r.terms.soft_landing_bonus;
  terms["failure"] = r.terms.failure;
  terms["step_limit"] = r.terms.step_limit;
  terms["propellant"] = r.terms.propellant;
  info["reward_terms"] = terms;
  info["interval_s"] = r.dt_s;
  info["heat"] = r.heat;
  info["time_s"] = env.time_s();
  info["steps"] = env.steps();
  info["alpha_rad"] = r.controls.alpha_rad;
  info["thrust_n"] = r.controls.thrust_n;  // commanded (produced while there is propellant)
  info["action_clipped"] = r.action_clipped;
  info["mass_kg"] = env.simulator().mass_kg();
  info["propellant_left_kg"] = env.simulator().propellant_left_kg();
  info["end"] = r.done() ? ToString(r.end) : std::string();
  if (r.end == EpisodeEnd::kTouchdown) {
    info["touchdown_vertical_ms"] = r.touchdown_vertical_ms;
    info["touchdown_horizontal_ms"] = r.touchdown_horizontal_ms;
    info["soft_landing"] = r.soft_landing;
  }
  return info;
}

// The action's entries (LanderEnv::Step checks that they are finite).
std::vector<double> ActionVector(const Array& action, const LanderEnv& env) {
  const std::size_t n = env.action_spec().size();
  Require(static_cast<std::size_t>(action.size()) == n, "action size", action.size(),
          "must be " + std::to_string(n) + " (the action space's shape)");
  return std::vector<double>(action.data(), action.data() + n);
}

// One environment of a config with its own seed streams (Gymnasium's reset(seed) semantics):
// the starts, and the training dispersions as the C++ trainer draws them.
class Env {
 public:
  Env(const std::string& config_path, const std::vector<std::string>& overrides)
      : config_(LoadConfigOrDefaults(config_path, overrides)),
        nominal_model_(BuildFlightModel(config_.planet, config_.atmosphere, config_.vehicle)),
        nominal_case_(NominalCase(EvaluatorSetupOf(config_))),
        models_(config_.planet, config_.atmosphere.density_interpolation, config_.vehicle),
        env_(nominal_model_, config_.integrator, config_.environment),
        seeder_(std::random_device{}()),
        case_rng_(CaseRng(std::random_device{}(), CaseStream::kTraining)) {
    if (config_.training.dispersed_fraction > 0.0)
      Validate(config_.evaluation.dispersions, "evaluation");
  }

  // A seed starts the episode as LanderEnv::Reset(seed) does and seeds the streams that later
  // resets without a seed draw from. With training.dispersed_fraction > 0 that share of the
  // episodes flies a case drawn from the training stream (CaseStream::kTraining, never the
  // evaluation's) within the [evaluation] ranges, as the trainer's episodes do.
  Observation Reset(std::optional<std::uint64_t> seed, const std::optional<py::dict>& flight_case) {
    if (seed) {
      seeder_.seed(*seed);
      case_rng_ = CaseRng(*seed, CaseStream::kTraining);
    }
    const std::uint64_t draw = seed ? *seed : seeder_();
    done_ = false;
    episode_case_.reset();
    if (flight_case) {
      episode_case_ = CaseFromDict(*flight_case, nominal_case_);
    } else if (config_.training.dispersed_fraction > 0.0) {
      std::uniform_real_distribution<double> zero_one(0.0, 1.0);
      if (zero_one(case_rng_) < config_.training.dispersed_fraction)
        episode_case_ = DrawCase(config_.evaluation.dispersions, nominal_case_, case_rng_);
    }
    if (episode_case_) {
      env_.SetModel(models_.For(*episode_case_));
      return env_.ResetAt(episode_case_->initial_altitude_km, episode_case_->along_track_scale);
    }
    env_.SetModel(nominal_model_);
    return env_.Reset(draw);
  }

  /// The case this episode flies (reset's `case` or a training draw); none for the nominal model.
  const std::optional<FlightCase>& episode_case() const { return episode_case_; }

  StepResult Step(const std::vector<double>& action) {
    if (done_) throw std::logic_error("step() after the episode ended: call reset() first");
    StepResult r = env_.Step(action);
    done_ = r.done();
    return r;
  }

  LanderEnv& env() { return env_; }
  const Config& config() const { return config_; }
  bool done() const { return done_; }

 private:
  Config config_;
  std::shared_ptr<const FlightModel> nominal_model_;
  FlightCase nominal_case_;  ///< what cases are drawn around and given cases default to
  CaseModels models_;
  LanderEnv env_;
  std::mt19937_64 seeder_;
  std::mt19937_64 case_rng_;
  std::optional<FlightCase> episode_case_;
  bool done_ = true;
};

// N environments stepped in C++; a finished one is reset at once (Gymnasium's same-step
// autoreset: the returned observation is the new episode's first, the last one is in
// final_observation)
class VectorEnv {
 public:
  VectorEnv(int n, const std::string& config_path, const std::vector<std::string>& overrides) {
    Require(n >= 1 && n <= 4096, "num_envs", n, "must be in [1, 4096]");
    for (int k = 0; k < n; ++k) envs_.push_back(std::make_unique<Env>(config_path, overrides));
  }

  py::array_t<double> Reset(std::optional<std::uint64_t> seed) {
    const std::size_t n = envs_.size(), width = observation_width();
    py::array_t<double> obs({n, width});
    double* o = obs.mutable_data();
    {
      // the environments are this object's state: one thread at a time steps or resets them,
      // and the lock is taken and given back while the GIL is released (never held across it)
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t k = 0; k < n; ++k) {
        const Observation x = envs_[k]->Reset(
            seed ? std::optional<std::uint64_t>(*seed + k) : std::nullopt, std::nullopt);
        for (std::size_t j = 0; j < width; ++j) o[k * width + j] = x[j];
      }
    }
    return obs;
  }

  py::tuple Step(const Array& actions) {
    const std::size_t n = envs_.size(), width = observation_width();
    const std::size_t na = envs_[0]->env().action_spec().size();
    Require(actions.ndim() == 2 && static_cast<std::size_t>(actions.shape(0)) == n &&
                static_cast<std::size_t>(actions.shape(1)) == na,
            "actions shape",
            actions.ndim() == 2
                ? std::to_string(actions.shape(0)) + "x" + std::to_string(actions.shape(1))
                : std::to_string(actions.ndim()) + " dimensions",
            "must be (" + std::to_string(n) + ", " + std::to_string(na) + ")");
    py::array_t<double> obs({n, width}), final_obs({n, width});
    py::array_t<double> rewards(n);
    py::array_t<bool> terminated(n), truncated(n);
    std::vector<StepResult> results(n);
    const double* a = actions.data();
    double* o = obs.mutable_data();
    double* fo = final_obs.mutable_data();
    // every row is checked before any environment steps: a bad row leaves all of them as they were
    std::vector<std::vector<double>> rows(n);
    for (std::size_t k = 0; k < n; ++k) {
      rows[k].assign(a + k * na, a + (k + 1) * na);
      try {
        envs_[k]->env().ValidateAction(rows[k]);
      } catch (const InputError& e) {
        throw InputError("actions row " + std::to_string(k) + ": " + e.what());
      }
    }
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t k = 0; k < n; ++k) {
        results[k] = envs_[k]->Step(rows[k]);
        const Observation& x = results[k].observation;
        for (std::size_t j = 0; j < width; ++j) fo[k * width + j] = x[j];
        const Observation next =
            results[k].done() ? envs_[k]->Reset(std::nullopt, std::nullopt) : x;
        for (std::size_t j = 0; j < width; ++j) o[k * width + j] = next[j];
      }
    }
    std::vector<std::string> ends(n);
    py::array_t<double> vertical(n), horizontal(n);
    py::array_t<bool> clipped(n);
    for (std::size_t k = 0; k < n; ++k) {
      clipped.mutable_at(k) = results[k].action_clipped;
      rewards.mutable_at(k) = results[k].reward;
      terminated.mutable_at(k) = results[k].terminated;
      truncated.mutable_at(k) = results[k].truncated;
      ends[k] = results[k].done() ? ToString(results[k].end) : "";
      vertical.mutable_at(k) =
          results[k].end == EpisodeEnd::kTouchdown ? results[k].touchdown_vertical_ms : NAN;
      horizontal.mutable_at(k) =
          results[k].end == EpisodeEnd::kTouchdown ? results[k].touchdown_horizontal_ms : NAN;
    }
    py::dict info;
    info["end"] = ends;
    info["final_observation"] = final_obs;
    info["touchdown_vertical_ms"] = vertical;
    info["touchdown_horizontal_ms"] = horizontal;
    info["action_clipped"] = clipped;
    return py::make_tuple(obs, rewards, terminated, truncated, info);
  }

  std::size_t size() const { return envs_.size(); }
  Env& at(std::size_t k) { return *envs_.at(k); }

 private:
  std::size_t observation_width() const { return envs_[0]->env().observation_spec().size(); }
  std::vector<std::unique_ptr<Env>> envs_;
  std::mutex mutex_;
};

py::dict Spec(const BoxSpec& spec) {
  py::dict d;
  d["low"] = spec.low;
  d["high"] = spec.high;
  return d;
}

py::object Json(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump());
}

py::dict Simulate(const std::string& config_path, const std::vector<std::string>& overrides,
                  const std::optional<Array>& controls, std::optional<double> sample_interval_s) {
  const Config config = LoadConfigOrDefaults(config_path, overrides);
  ControlLaw law;
  if (controls) {
    const Array& c = *controls;
    Require(c.ndim() == 2 && c.shape(1) == 3 && c.shape(0) >= 1, "controls", c.ndim(),
            "must be an (n, 3) array of rows t_s, alpha_rad, thrust_n");
    ControlSchedule schedule;
    for (py::ssize_t k = 0; k < c.shape(0); ++k) {
      schedule.start_s.push_back(c.at(k, 0));
      schedule.controls.push_back({c.at(k, 1), c.at(k, 2)});
    }
    schedule.Validate("controls");
    Require(schedule.start_s.front() <= 0.0, "controls row 1 t_s", schedule.start_s.front(),
            "the first control must start at t_s <= 0");
    law = MakeScheduleLaw(schedule);
  } else {
    law = MakeConstantLaw({config.simulation.alpha_deg / kRadToDeg, config.simulation.thrust_n});
  }
  if (sample_interval_s) {
    Require(std::isfinite(*sample_interval_s) && *sample_interval_s >= 0.0, "sample_interval_s",
            *sample_interval_s,
            "must be a finite number >= 0 s (0: the endpoints only; None: the config's)");
  }
  const double interval = sample_interval_s.value_or(config.simulation.sample_interval_s);
  Require(std::isfinite(interval) && interval >= 0.0 &&
              (interval == 0.0 || config.simulation.t_end_s / interval <= 1e7),
          "sample_interval_s", interval, "must be >= 0 and leave at most 1e7 samples");
  const auto model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  Simulator sim(model, config.integrator);
  TrajectoryRecorder recorder(interval);
  const State x0 = CircularOrbit(*model, config.simulation.initial_altitude_km);
  RunResult result;
  {
    py::gil_scoped_release release;
    result = Fly(sim, 0.0, x0, law, config.simulation.t_end_s, &recorder);
  }
  nlohmann::json summary = FlightSummary(result, 0.0, config.simulation.initial_altitude_km);
  summary["config_source"] = config.source;
  const auto& samples = recorder.samples();
  const std::size_t n = samples.size();
  std::vector<std::pair<const char*, std::function<double(const TrajectorySample&)>>> columns = {
      {"t_s", [](const TrajectorySample& s) { return s.t_s; }},
      {"altitude_km", [](const TrajectorySample& s) { return s.x[0]; }},
      {"r_km", [&](const TrajectorySample& s) { return model->planet().radius_km + s.x[0]; }},
      {"ur_kms", [](const TrajectorySample& s) { return s.x[1]; }},
      {"ut_kms", [](const TrajectorySample& s) { return s.x[2]; }},
      {"alpha_rad", [](const TrajectorySample& s) { return s.u.alpha_rad; }},
      {"thrust_n", [](const TrajectorySample& s) { return s.u.thrust_n; }},
      {"mass_kg", [](const TrajectorySample& s) { return s.mass_kg; }},
      {"downrange_km", [](const TrajectorySample& s) { return s.downrange_km; }},
      {"density_kgm3", [](const TrajectorySample& s) { return s.point.density_kgm3; }},
      {"speed_ms", [](const TrajectorySample& s) { return s.point.speed_ms; }},
      {"mach", [](const TrajectorySample& s) { return s.point.mach; }},
      {"dynamic_pressure_pa",
       [](const TrajectorySample& s) { return s.point.dynamic_pressure_pa; }},
      {"heating_rate", [](const TrajectorySample& s) { return s.point.heating_rate; }},
      {"stagnation_temperature_k",
       [](const TrajectorySample& s) { return s.point.stagnation_temperature_k; }},
  };
  py::dict trajectory;
  for (const auto& [name, get] : columns) {
    py::array_t<double> a(n);
    for (std::size_t k = 0; k < n; ++k) a.mutable_at(k) = get(samples[k]);
    trajectory[name] = a;
  }
  py::dict out;
  out["trajectory"] = trajectory;
  out["summary"] = Json(summary);
  return out;
}

py::dict AtmosphereAt(const std::string& table, const Array& altitudes_km,
                      const std::string& interpolation) {
  const Atmosphere atm(std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(table)),
                       ParseDensityInterpolation(interpolation, "interpolation"));
  const py::ssize_t n = altitudes_km.size();
  py::array_t<double> rho(n), temp(n), sound(n), scale(n);
  for (py::ssize_t k = 0; k < n; ++k) {
    const double h = altitudes_km.data()[k];
    Require(std::isfinite(h), "altitudes_km[" + std::to_string(k) + "]", h, "must be finite");
    const AtmosphereSample s = atm.At(h);
    rho.mutable_at(k) = s.density_kgm3;
    temp.mutable_at(k) = s.temperature_k;
    sound.mutable_at(k) = s.speed_of_sound_ms;
    scale.mutable_at(k) = atm.ScaleHeightKm(h);
  }
  py::dict d;
  d["density_kgm3"] = rho;
  d["temperature_k"] = temp;
  d["speed_of_sound_ms"] = sound;
  d["scale_height_km"] = scale;
  return d;
}

py::list EvaluationCases(const std::string& config_path, const std::vector<std::string>& overrides,
                         std::optional<std::uint64_t> seed, std::optional<long> n, bool nominal) {
  const Config config = LoadConfigOrDefaults(config_path, overrides);
  const long count = n ? *n : config.evaluation.episodes;
  Require(count >= 0 && count <= 10000000, "n", count, "must be in [0, 1e7]");
  py::list list;
  for (const EvaluationCase& c :
       MakeCases(NominalCase(EvaluatorSetupOf(config)), config.evaluation.dispersions, nominal,
                 count, seed ? *seed : config.evaluation.seed)) {
    list.append(CaseDict(c));
  }
  return list;
}

// The C++ stepping rate of the same environment in the same process (for the Python benchmark)
double CppStepsPerSecond(const std::string& config_path, const std::vector<std::string>& overrides,
                         const Array& action, long steps) {
  Env env(config_path, overrides);
  const std::vector<double> a = ActionVector(action, env.env());
  py::gil_scoped_release release;
  env.Reset(1, std::nullopt);
  const auto t0 = std::chrono::steady_clock::now();
  for (long k = 0; k < steps; ++k) {
    if (env.Step(a).done()) env.Reset(std::nullopt, std::nullopt);
  }
  return steps / std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace
}  // namespace titanrl

PYBIND11_MODULE(_titanrl, m) {
  using namespace titanrl;
  m.doc() = "titanrl's C++ core: the landing environment, the simulator, atmospheres, policies";
  // bad input is a ValueError with the CLI's one-line message
  py::register_exception<InputError>(m, "InputError", PyExc_ValueError);

  py::class_<Env>(m, "Env")
      .def(py::init<const std::string&, const std::vector<std::string>&>(), py::arg("config"),
           py::arg("overrides"))
      .def(
          "reset",
          [](Env& e, std::optional<std::uint64_t> seed, std::optional<py::dict> flight_case) {
            return ToArray(e.Reset(seed, flight_case));
          },
          py::arg("seed") = py::none(), py::arg("case") = py::none())
      .def("step",
           [](Env& e, const Array& action) {
             const StepResult r = e.Step(ActionVector(action, e.env()));
             return py::make_tuple(ToArray(r.observation), r.reward, r.terminated, r.truncated,
                                   StepInfo(r, e.env()));
           })
      .def_property_readonly("observation_spec",
                             [](Env& e) { return Spec(e.env().observation_spec()); })
      .def_property_readonly("action_spec", [](Env& e) { return Spec(e.env().action_spec()); })
      .def_property_readonly(
          "observation_names",
          [](Env& e) { return ObservationNames(e.config().environment.observations); })
      .def_property_readonly("config_toml", [](Env& e) { return ToToml(e.config()); })
      .def_property_readonly("done", &Env::done)
      .def_property_readonly("episode_case", [](Env& e) -> py::object {
        if (!e.episode_case()) return py::none();
        return FlightCaseDict(*e.episode_case());
      });

  py::class_<VectorEnv>(m, "VectorEnv")
      .def(py::init<int, const std::string&, const std::vector<std::string>&>(), py::arg("n"),
           py::arg("config"), py::arg("overrides"))
      .def("reset", &VectorEnv::Reset, py::arg("seed") = py::none())
      .def("step", &VectorEnv::Step)
      .def("__len__", &VectorEnv::size)
      .def_property_readonly("observation_spec",
                             [](VectorEnv& v) { return Spec(v.at(0).env().observation_spec()); })
      .def_property_readonly("action_spec",
                             [](VectorEnv& v) { return Spec(v.at(0).env().action_spec()); });

  py::class_<Policy>(m, "Policy")
      .def(py::init([](const std::string& path) { return Policy::Load(path, "path"); }),
           py::arg("path"))
      .def("__call__",
           [](Policy& p, const Array& observation) {
             if (observation.ndim() == 1) {
               Observation o;
               o.size = static_cast<int>(observation.size());
               Require(o.size >= 1 && o.size <= kMaxObservations, "observation size", o.size,
                       "must be in [1, " + std::to_string(kMaxObservations) + "]");
               for (int j = 0; j < o.size; ++j) o[j] = observation.data()[j];
               return py::array_t<double>(py::cast(p.Act(o)));
             }
             Require(observation.ndim() == 2, "observation dimensions", observation.ndim(),
                     "must be 1 or 2");
             std::vector<Observation> batch(static_cast<std::size_t>(observation.shape(0)));
             for (std::size_t k = 0; k < batch.size(); ++k) {
               batch[k].size = static_cast<int>(observation.shape(1));
               Require(batch[k].size >= 1 && batch[k].size <= kMaxObservations, "observation width",
                       batch[k].size, "must be in [1, " + std::to_string(kMaxObservations) + "]");
               for (int j = 0; j < batch[k].size; ++j) batch[k][j] = observation.at(k, j);
             }
             std::vector<double> out;
             p.ActBatch(batch, out);
             py::array_t<double> a({batch.size(), p.action_names.size()});
             std::copy(out.begin(), out.end(), a.mutable_data());
             return a;
           })
      .def_property_readonly("metadata", [](const Policy& p) { return Json(p.metadata); })
      .def_property_readonly("action_names", [](const Policy& p) { return p.action_names; })
      .def_property_readonly("observation_names",
                             [](const Policy& p) { return ObservationNames(p.observation_set); })
      .def_readonly("path", &Policy::path);

  m.def("simulate", &Simulate, py::arg("config"), py::arg("overrides"),
        py::arg("controls") = py::none(), py::arg("sample_interval_s") = py::none());
  m.def("atmosphere", &AtmosphereAt, py::arg("table"), py::arg("altitudes_km"),
        py::arg("interpolation") = "log");
  m.def("evaluation_cases", &EvaluationCases, py::arg("config"), py::arg("overrides"),
        py::arg("seed") = py::none(), py::arg("n") = py::none(), py::arg("nominal") = false);
  m.def("builtin_tables", &BuiltinAtmosphereTables);
  m.def("cpp_steps_per_second", &CppStepsPerSecond, py::arg("config"), py::arg("overrides"),
        py::arg("action"), py::arg("steps"));
}
