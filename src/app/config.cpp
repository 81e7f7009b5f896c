#include "app/config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "util/error.h"
#include "util/files.h"

namespace titanrl {

namespace {

// When set, every key a reader asks for is added here (ConfigKeys).
std::set<std::string>* known_keys = nullptr;

// Reads the keys of one TOML table, remembering which were used, so that leftovers
// (unknown keys, typos) can be reported.
class Section {
 public:
  const toml::table* table() const { return table_; }
  Section(const toml::table* table, std::string prefix)
      : table_(table), prefix_(std::move(prefix)) {}

  std::string Key(const std::string& key) const {
    return prefix_.empty() ? key : prefix_ + "." + key;
  }

  void Read(const std::string& key, double& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (auto v = node->value<double>(); v && (node->is_floating_point() || node->is_integer())) {
      out = *v;
      return;
    }
    throw InputError(FieldMessage(Key(key), Render(*node), "must be a number"));
  }
  void Read(const std::string& key, long& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (node->is_integer()) {
      out = static_cast<long>(*node->value<int64_t>());
      return;
    }
    throw InputError(FieldMessage(Key(key), Render(*node), "must be an integer"));
  }
  void Read(const std::string& key, bool& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (node->is_boolean()) {
      out = *node->value<bool>();
      return;
    }
    throw InputError(FieldMessage(Key(key), Render(*node), "must be true or false"));
  }
  void Read(const std::string& key, std::string& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    if (node->is_string()) {
      out = *node->value<std::string>();
      return;
    }
    throw InputError(FieldMessage(Key(key), Render(*node), "must be a string"));
  }
  void Read(const std::string& key, std::vector<std::string>& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    const toml::array* array = node->as_array();
    if (array == nullptr) throw InputError(FieldMessage(Key(key), Render(*node), "must be an array of strings"));
    std::vector<std::string> values;
    for (const auto& item : *array) {
      if (!item.is_string()) throw InputError(FieldMessage(Key(key), Render(item), "must be a string"));
      values.push_back(*item.value<std::string>());
    }
    out = values;
  }
  void Read(const std::string& key, std::vector<double>& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    const toml::array* array = node->as_array();
    if (array == nullptr) throw InputError(FieldMessage(Key(key), Render(*node), "must be an array of numbers"));
    std::vector<double> values;
    for (const auto& item : *array) {
      if (!(item.is_floating_point() || item.is_integer())) {
        throw InputError(FieldMessage(Key(key), Render(item), "must be a number"));
      }
      values.push_back(*item.value<double>());
    }
    out = values;
  }
  void Read(const std::string& key, int& out) {
    long v = out;
    Read(key, v);
    Require(v >= -2147483647L && v <= 2147483647L, Key(key), v, "must fit in 32 bits");
    out = static_cast<int>(v);
  }
  void Read(const std::string& key, std::uint64_t& out) {
    long v = static_cast<long>(out);
    Read(key, v);
    Require(v >= 0, Key(key), v, "must be >= 0");
    out = static_cast<std::uint64_t>(v);
  }
  template <typename Enum, typename Parser>
  void ReadEnum(const std::string& key, Enum& out, Parser parse) {
    std::string text;
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    Read(key, text);
    out = parse(text, Key(key));
  }

  /// A sub-table (may be absent: then every key keeps its default).
  Section Sub(const std::string& key) {
    const toml::node* node = Find(key);
    if (node == nullptr) return Section(nullptr, Key(key));
    if (!node->is_table()) throw InputError(FieldMessage(Key(key), Render(*node), "must be a table"));
    return Section(node->as_table(), Key(key));
  }

  /// Throws on the first key that no reader asked for.
  void Finish(const std::set<std::string>& also_known = {}) const {
    if (table_ == nullptr) return;
    for (const auto& [k, node] : *table_) {
      const std::string key(k.str());
      if (used_.count(key) == 0 && also_known.count(key) == 0) {
        throw InputError(FieldMessage(Key(key), Render(node), "unknown key"));
      }
    }
  }

 private:
  const toml::node* Find(const std::string& key) {
    used_.insert(key);
    if (known_keys != nullptr) known_keys->insert(Key(key));
    return table_ == nullptr ? nullptr : table_->get(key);
  }
  // The value as a message shows it: tables by kind only, long values cut.
  static std::string Render(const toml::node& node) {
    if (node.is_table()) return "(a table)";
    std::string text;
    if (node.is_string()) {
      text = "\"" + *node.value<std::string>() + "\"";
    } else if (node.is_array() && node.as_array()->size() > 16) {
      text = "(an array of " + std::to_string(node.as_array()->size()) + " values)";
    } else {
      std::ostringstream out;
      node.visit([&](auto&& v) { out << v; });
      text = out.str();
    }
    for (char& c : text) {
      if (static_cast<unsigned char>(c) < 0x20) c = ' ';
    }
    return text.size() > 200 ? text.substr(0, 200) + "..." : text;
  }
  const toml::table* table_;
  std::string prefix_;
  std::set<std::string> used_;
};

// the [optimal_control.ipopt] sub-table, read as free-form options
const toml::node* root_table_for_ipopt(const Section& root, const std::string& section) {
  if (root.table() == nullptr) return nullptr;
  const toml::node* oc = root.table()->get(section);
  if (oc == nullptr || !oc->is_table()) return nullptr;
  return oc->as_table()->get("ipopt");
}

void ReadLearning(Section& root, Config& c) {
  Section env = root.Sub("environment");
  LanderEnvOptions& e = c.environment;
  env.Read("initial_altitude_km", e.initial_altitude_km);
  env.Read("initial_altitude_spread_km", e.initial_altitude_spread_km);
  env.Read("along_track_speed_spread", e.along_track_speed_spread);
  env.ReadEnum("actions", e.actions, ParseActionSet);
  env.ReadEnum("observations", e.observations, ParseObservationSet);
  env.Read("alpha_min_deg", e.alpha_min_deg);
  env.Read("alpha_max_deg", e.alpha_max_deg);
  env.Read("thrust_min_n", e.thrust_min_n);
  env.Read("thrust_max_n", e.thrust_max_n);
  env.Read("fixed_thrust_n", e.fixed_thrust_n);
  env.Read("interval_s", e.interval_s);
  env.Read("shrink_below_km", e.shrink_below_km);
  env.Read("min_interval_s", e.min_interval_s);
  env.Read("grow_above_km", e.grow_above_km);
  env.Read("max_interval_s", e.max_interval_s);
  env.Read("max_steps", e.max_steps);
  env.Read("max_altitude_km", e.max_altitude_km);
  env.Read("heat_weight", e.heat_weight);
  env.Read("heat_reference", e.heat_reference);
  env.Read("heat_rate_weight", e.heat_rate_weight);
  env.Read("touchdown_exp_weight", e.touchdown_exp_weight);
  env.Read("touchdown_exp_rate", e.touchdown_exp_rate);
  env.Read("soft_landing_bonus", e.soft_landing_bonus);
  env.Read("touchdown_speed_penalty", e.touchdown_speed_penalty);
  env.Read("max_vertical_speed_ms", e.max_vertical_speed_ms);
  env.Read("max_horizontal_speed_ms", e.max_horizontal_speed_ms);
  env.Read("failure_penalty", e.failure_penalty);
  env.Read("step_limit_penalty", e.step_limit_penalty);
  env.Finish();

  Section dd = root.Sub("ddpg");
  DdpgOptions& d = c.ddpg;
  dd.Read("hidden", d.hidden);
  dd.Read("discount", d.discount);
  dd.Read("tau", d.tau);
  dd.Read("actor_lr", d.actor_lr);
  dd.Read("critic_lr", d.critic_lr);
  dd.Read("minibatch", d.minibatch);
  dd.Read("grad_clip_norm", d.grad_clip_norm);
  dd.Read("preactivation_penalty", d.preactivation_penalty);
  dd.ReadEnum("algorithm", d.algorithm, ParseAlgorithm);
  dd.Read("policy_delay", d.policy_delay);
  dd.Read("target_noise", d.target_noise);
  dd.Read("target_noise_clip", d.target_noise_clip);
  dd.Read("n_step", d.n_step);
  dd.Read("actor_start_updates", d.actor_start_updates);
  dd.Read("smoothness_temporal_weight", d.smoothness_temporal_weight);
  dd.Read("smoothness_spatial_weight", d.smoothness_spatial_weight);
  dd.Read("smoothness_spatial_sigma", d.smoothness_spatial_sigma);
  dd.Finish();

  Section no = root.Sub("noise");
  NoiseOptions& n = c.noise;
  no.ReadEnum("type", n.type, ParseNoiseType);
  no.Read("theta", n.theta);
  no.Read("mean", n.mean);
  no.Read("sigma", n.sigma);
  no.Read("sigma_decay", n.sigma_decay);
  no.Read("sigma_min", n.sigma_min);
  no.Finish();

  Section tr = root.Sub("training");
  TrainingOptions& t = c.training;
  tr.Read("max_episodes", t.max_episodes);
  tr.Read("stop_on_average_reward", t.stop_on_average_reward);
  tr.Read("stop_average_reward", t.stop_average_reward);
  tr.Read("average_window", t.average_window);
  tr.Read("wall_budget_s", t.wall_budget_s);
  tr.Read("checkpoint_every", t.checkpoint_every);
  tr.Read("warmup_steps", t.warmup_steps);
  tr.Read("updates_per_step", t.updates_per_step);
  tr.Read("num_envs", t.num_envs);
  tr.Read("replay_capacity", t.replay_capacity);
  tr.Read("seed", t.seed);
  tr.Read("threads", t.threads);
  tr.ReadEnum("mode", t.mode, ParseTrainingMode);
  tr.Read("dispersed_fraction", t.dispersed_fraction);
  tr.Read("selection_cases", t.selection_cases);
  tr.Read("keep_best_policies", t.keep_best_policies);
  tr.Read("demonstrations", t.demonstrations);
  tr.Read("behaviour_cloning_steps", t.behaviour_cloning_steps);
  tr.Read("behaviour_cloning_lr", t.behaviour_cloning_lr);
  tr.Read("behaviour_cloning_weight", t.behaviour_cloning_weight);
  tr.Read("behaviour_cloning_half_life_updates", t.behaviour_cloning_half_life_updates);
  tr.Finish();

  Section ev = root.Sub("evaluation");
  EvaluationOptions& v = c.evaluation;
  ev.Read("episodes", v.episodes);
  ev.Read("seed", v.seed);
  ev.Read("max_vertical_speed_ms", v.max_vertical_speed_ms);
  ev.Read("max_horizontal_speed_ms", v.max_horizontal_speed_ms);
  ev.Read("atmosphere_tables", v.dispersions.atmosphere_tables);
  ev.Read("density_scale_min", v.dispersions.density_scale_min);
  ev.Read("density_scale_max", v.dispersions.density_scale_max);
  ev.Read("mass_spread", v.dispersions.mass_spread);
  ev.Read("cd0_spread", v.dispersions.cd0_spread);
  ev.Read("initial_altitude_spread_km", v.dispersions.initial_altitude_spread_km);
  ev.Read("along_track_speed_spread", v.dispersions.along_track_speed_spread);
  ev.Read("threads", v.threads);
  ev.Read("contenders", v.contenders);
  ev.Read("oracle", v.oracle);
  ev.Read("oracle_max_iterations", v.oracle_max_iterations);
  ev.Read("oracle_max_solve_s", v.oracle_max_solve_s);
  ev.Finish();
  Section gd = root.Sub("guidance");
  GuidanceOptions& gu = c.guidance;
  gd.Read("replan_interval_s", gu.replan_interval_s);
  gd.Read("replan_altitudes_m", gu.replan_altitudes_m);
  gd.Read("estimate_density", gu.estimate_density);
  gd.Read("density_filter_time_s", gu.density_filter_time_s);
  gd.Read("min_measured_acceleration_ms2", gu.min_measured_acceleration_ms2);
  gd.Read("max_iterations", gu.max_iterations);
  gd.Read("max_replan_s", gu.max_replan_s);
  gd.Finish();
}

void ReadModel(Section& root, Config& c) {
  Section planet = root.Sub("planet");
  planet.Read("mu_km3_s2", c.planet.mu_km3_s2);
  planet.Read("radius_km", c.planet.radius_km);
  planet.Finish();

  Section atm = root.Sub("atmosphere");
  atm.Read("table", c.atmosphere.table);
  atm.ReadEnum("density_interpolation", c.atmosphere.density_interpolation,
               ParseDensityInterpolation);
  atm.Read("density_scale", c.atmosphere.density_scale);
  atm.Finish();

  Section veh = root.Sub("vehicle");
  VehicleParams& v = c.vehicle;
  veh.Read("mass_kg", v.mass_kg);
  veh.Read("wetted_area_m2", v.wetted_area_m2);
  veh.Read("cd0", v.cd0);
  veh.Read("aspect_ratio", v.aspect_ratio);
  veh.Read("oswald_efficiency", v.oswald_efficiency);
  veh.Read("cl_alpha_per_rad", v.cl_alpha_per_rad);
  veh.ReadEnum("thrust_direction", v.thrust_direction, ParseThrustDirection);
  Section hyp = veh.Sub("hypersonic");
  hyp.Read("enabled", v.hypersonic.enabled);
  hyp.Read("blend_mach", v.hypersonic.blend_mach);
  hyp.Read("blend_width_mach", v.hypersonic.blend_width_mach);
  hyp.Read("cd_pi", v.hypersonic.cd_pi);
  hyp.Read("reference_length_m", v.hypersonic.reference_length_m);
  hyp.Finish();
  veh.Finish();

  Section integ = root.Sub("integrator");
  IntegratorOptions& o = c.integrator;
  integ.ReadEnum("method", o.method, ParseIntegratorMethod);
  integ.Read("rtol", o.rtol);
  integ.Read("atol_altitude_km", o.atol_altitude_km);
  integ.Read("atol_speed_kms", o.atol_speed_kms);
  integ.Read("max_steps", o.max_steps);
  integ.Read("max_step_s", o.max_step_s);
  integ.Finish();

  Section sim = root.Sub("simulation");
  SimulationOptions& s = c.simulation;
  sim.Read("initial_altitude_km", s.initial_altitude_km);
  sim.Read("alpha_deg", s.alpha_deg);
  sim.Read("thrust_n", s.thrust_n);
  sim.Read("t_end_s", s.t_end_s);
  sim.Read("sample_interval_s", s.sample_interval_s);
  sim.Finish();

  Section oc = root.Sub("optimal_control");
  OptimalControlOptions& q = c.optimal_control;
  oc.Read("initial_altitude_km", q.initial_altitude_km);
  long segments = q.segments;
  oc.Read("segments", segments);
  q.segments = static_cast<int>(std::clamp(segments, -1L, 100000L));
  oc.ReadEnum("controls", q.controls, ParseControlSet);
  oc.Read("initial_state", q.initial_state);
  oc.Read("start_time_s", q.start_time_s);
  oc.Read("grid_durations_s", q.grid_durations_s);
  oc.Read("alpha_min_deg", q.alpha_min_deg);
  oc.Read("alpha_max_deg", q.alpha_max_deg);
  oc.Read("thrust_min_n", q.thrust_min_n);
  oc.Read("thrust_max_n", q.thrust_max_n);
  oc.Read("fixed_thrust_n", q.fixed_thrust_n);
  oc.ReadEnum("grid", q.grid, ParseTimeGrid);
  oc.Read("grid_factor", q.grid_factor);
  oc.Read("horizon_s", q.horizon_s);
  oc.Read("free_horizon", q.free_horizon);
  oc.Read("horizon_scale_min", q.horizon_scale_min);
  oc.Read("horizon_scale_max", q.horizon_scale_max);
  oc.ReadEnum("cost", q.cost, ParseCostKind);
  oc.Read("touchdown_speed_weight", q.touchdown_speed_weight);
  oc.ReadEnum("terminal", q.terminal, ParseTerminalCondition);
  oc.Read("max_vertical_speed_ms", q.max_vertical_speed_ms);
  oc.Read("max_horizontal_speed_ms", q.max_horizontal_speed_ms);
  oc.Read("clearance_m", q.clearance_m);
  oc.Read("flare", q.flare);
  oc.Read("flare_altitude_min_m", q.flare_altitude_min_m);
  oc.Read("flare_altitude_max_m", q.flare_altitude_max_m);
  oc.Read("flare_altitude_guess_m", q.flare_altitude_guess_m);
  oc.Read("guess_alpha_deg", q.guess_alpha_deg);
  oc.Read("guess_thrust_n", q.guess_thrust_n);
  oc.Read("guess_approach_alpha_deg", q.guess_approach_alpha_deg);
  oc.Read("guess_flare_alpha_deg", q.guess_flare_alpha_deg);
  oc.Read("warm_start", q.warm_start);
  oc.ReadEnum("transcription", q.transcription, ParseTranscription);
  oc.ReadEnum("solver", q.solver, ParseNlpSolver);
  oc.ReadEnum("gradients", q.gradients, ParseGradientMethod);
  oc.Read("tolerance", q.tolerance);
  oc.Read("slsqp_ftol_rel", q.slsqp_ftol_rel);
  oc.Read("constraint_tolerance", q.constraint_tolerance);
  oc.Read("constraint_margin", q.constraint_margin);
  long iterations = q.max_iterations;
  oc.Read("max_iterations", iterations);
  q.max_iterations = static_cast<int>(std::clamp(iterations, -1L, 1000000L));
  oc.Read("lbfgs_initial_hessian", q.lbfgs_initial_hessian);
  oc.Read("sensitivity_error_control", q.sensitivity_error_control);
  oc.Read("max_approach_s", q.max_approach_s);
  oc.Read("max_flare_s", q.max_flare_s);
  oc.Read("finite_difference_step", q.finite_difference_step);
  oc.Read("threads", q.threads);
  oc.Read("max_wall_s", q.max_wall_s);
  oc.Finish({"ipopt"});
  ReadLearning(root, c);
  if (const toml::node* node = root_table_for_ipopt(root, "optimal_control")) {
    const toml::table* ipopt = node->as_table();
    Require(ipopt != nullptr, "optimal_control.ipopt", "(not a table)", "must be a table of IPOPT options");
    for (const auto& [key, value] : *ipopt) {
      OptimalControlOptions::SolverOption opt;
      opt.name = std::string(key.str());
      const std::string field = "optimal_control.ipopt." + opt.name;
      if (value.is_integer()) {
        opt.type = OptimalControlOptions::SolverOption::Type::kInteger;
        opt.number = static_cast<double>(*value.value<int64_t>());
        opt.text = std::to_string(*value.value<int64_t>());
      } else if (value.is_floating_point()) {
        opt.type = OptimalControlOptions::SolverOption::Type::kNumber;
        opt.number = *value.value<double>();
        opt.text = std::to_string(opt.number);
      } else if (value.is_string()) {
        opt.type = OptimalControlOptions::SolverOption::Type::kString;
        opt.text = *value.value<std::string>();
      } else {
        throw InputError(FieldMessage(field, "(value)", "must be an integer, a number or a string"));
      }
      q.ipopt_options.push_back(opt);
    }
  }
}

}  // namespace

void Validate(const SimulationOptions& s) {
  Require(std::isfinite(s.initial_altitude_km) && s.initial_altitude_km >= 0.0 && s.initial_altitude_km <= 1e5,
          "simulation.initial_altitude_km", s.initial_altitude_km, "must be in [0, 1e5] km");
  Require(std::isfinite(s.alpha_deg) && s.alpha_deg >= -90.0 && s.alpha_deg <= 90.0,
          "simulation.alpha_deg", s.alpha_deg, "must be in [-90, 90] deg");
  Require(std::isfinite(s.thrust_n) && s.thrust_n >= 0.0 && s.thrust_n <= 1e6, "simulation.thrust_n",
          s.thrust_n, "must be in [0, 1e6] N");
  Require(std::isfinite(s.t_end_s) && s.t_end_s > 0.0, "simulation.t_end_s", s.t_end_s,
          "must be finite and > 0");
  Require(std::isfinite(s.sample_interval_s) && s.sample_interval_s >= 0.0,
          "simulation.sample_interval_s", s.sample_interval_s,
          "must be finite and >= 0 (0 = endpoints only)");
  // trajectory.csv and the figures hold one row per sample
  Require(s.sample_interval_s == 0.0 || s.t_end_s / s.sample_interval_s <= 1e7, "simulation.sample_interval_s",
          s.sample_interval_s, "must leave at most 1e7 samples over simulation.t_end_s");
}

void Validate(const EvaluationOptions& v) {
  Require(v.episodes >= 1 && v.episodes <= 1000000, "evaluation.episodes", v.episodes, "must be in [1, 1e6]");
  Require(std::isfinite(v.max_vertical_speed_ms) && v.max_vertical_speed_ms > 0.0,
          "evaluation.max_vertical_speed_ms", v.max_vertical_speed_ms, "must be finite and > 0");
  Require(std::isfinite(v.max_horizontal_speed_ms) && v.max_horizontal_speed_ms > 0.0,
          "evaluation.max_horizontal_speed_ms", v.max_horizontal_speed_ms, "must be finite and > 0");
  Validate(v.dispersions, "evaluation");
  Require(v.threads >= 1 && v.threads <= 256, "evaluation.threads", v.threads, "must be in [1, 256]");
  Require(!v.contenders.empty(), "evaluation.contenders", "[]", "must name at least one of policy, replanning, open_loop");
  for (std::size_t i = 0; i < v.contenders.size(); ++i) {
    const std::string& name = v.contenders[i];
    Require(name == "policy" || name == "replanning" || name == "open_loop",
            "evaluation.contenders[" + std::to_string(i) + "]", "\"" + name + "\"", "must be policy, replanning or open_loop");
    Require(std::find(v.contenders.begin(), v.contenders.begin() + static_cast<long>(i), name) == v.contenders.begin() + static_cast<long>(i),
            "evaluation.contenders[" + std::to_string(i) + "]", "\"" + name + "\"", "must not repeat");
  }
  Require(v.oracle_max_iterations >= 1 && v.oracle_max_iterations <= 100000, "evaluation.oracle_max_iterations",
          v.oracle_max_iterations, "must be in [1, 100000]");
  Require(std::isfinite(v.oracle_max_solve_s) && v.oracle_max_solve_s > 0.0, "evaluation.oracle_max_solve_s",
          v.oracle_max_solve_s, "must be finite and > 0");
}

void Validate(const Config& c) {
  Validate(c.environment);
  Validate(c.ddpg);
  Validate(c.noise);
  Validate(c.training);
  Validate(c.evaluation);
  Validate(c.guidance);
  Require(c.environment.initial_altitude_km > c.evaluation.dispersions.initial_altitude_spread_km,
          "evaluation.initial_altitude_spread_km", c.evaluation.dispersions.initial_altitude_spread_km,
          "must be below environment.initial_altitude_km");
  Validate(c.planet);
  Validate(c.vehicle);
  Validate(c.integrator);
  Validate(c.simulation);
  Validate(c.optimal_control);
  Require(std::isfinite(c.atmosphere.density_scale) && c.atmosphere.density_scale > 0.0,
          "atmosphere.density_scale", c.atmosphere.density_scale, "must be finite and > 0");
  Require(!c.atmosphere.table.empty(), "atmosphere.table", "\"\"", "must name a table");
}

namespace {

// Bounds checked before parsing: toml++ recurses per nesting level, so a hostile file could
// otherwise exhaust the stack.
constexpr std::size_t kMaxConfigBytes = 1 << 20;
constexpr int kMaxConfigNesting = 32;

// The deepest nesting of arrays, inline tables and dotted header or key parts in `text`,
// outside strings and comments.
int ConfigNesting(const std::string& text) {
  int depth = 0, deepest = 0, dots = 0;
  char quote = 0;
  bool comment = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\n') {
      comment = false;
      dots = 0;
      continue;
    }
    if (comment) continue;
    if (quote != 0) {
      if (c == '\\' && quote == '"') {
        ++i;
      } else if (c == quote) {
        quote = 0;
      }
      continue;
    }
    if (c == '#') {
      comment = true;
    } else if (c == '"' || c == '\'') {
      quote = c;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth + dots);
    } else if (c == ']' || c == '}') {
      depth = std::max(0, depth - 1);
    } else if (c == '.') {
      deepest = std::max(deepest, depth + ++dots);
    }
  }
  return deepest;
}

}  // namespace

namespace {

// "SECTION.KEY=VALUE": VALUE is a TOML value (a number, a boolean, a quoted string, an array);
// a bare word that is not one is taken as a string. Sets the key in `root`, creating its tables.
void ApplyOverride(const std::string& item, toml::table& root) {
  const std::size_t eq = item.find('=');
  Require(eq != std::string::npos && eq > 0, "override", item, "must read SECTION.KEY=VALUE");
  auto trim = [](std::string text) {
    const std::size_t a = text.find_first_not_of(" \t"), b = text.find_last_not_of(" \t");
    return a == std::string::npos ? std::string() : text.substr(a, b - a + 1);
  };
  const std::string path = trim(item.substr(0, eq)), value = trim(item.substr(eq + 1));
  std::vector<std::string> keys;
  for (std::size_t start = 0;;) {
    const std::size_t dot = path.find('.', start);
    keys.push_back(path.substr(start, dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  for (const std::string& key : keys) {
    Require(!key.empty() && key.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") == std::string::npos,
            "override " + item, path, "must be SECTION.KEY in lower-case letters, digits and _");
  }
  Require(keys.size() >= 2, "override " + item, path, "must name a section and a key (SECTION.KEY)");
  Require(!value.empty() && value.size() <= 4096, "override " + path, value, "must be a value of at most 4096 characters");
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    parsed = toml::table{{"v", value}};  // a bare word: a string
  }
  toml::table* table = &root;
  for (std::size_t k = 0; k + 1 < keys.size(); ++k) {
    toml::node* child = table->get(keys[k]);
    if (child == nullptr) child = &table->insert_or_assign(keys[k], toml::table{}).first->second;
    Require(child->is_table(), "override " + path, keys[k], "is not a section");
    table = child->as_table();
  }
  table->insert_or_assign(keys.back(), *parsed.get("v"));
}

}  // namespace

Config ParseConfig(const std::string& text, const std::string& source, const std::vector<std::string>& overrides) {
  Require(text.size() <= kMaxConfigBytes, source + " size", text.size(),
          "must be at most " + std::to_string(kMaxConfigBytes) + " bytes");
  const int nesting = ConfigNesting(text);
  Require(nesting <= kMaxConfigNesting, source + " nesting depth", nesting,
          "must be at most " + std::to_string(kMaxConfigNesting) + " (arrays, inline tables and dotted names)");
  toml::table root_table;
  try {
    root_table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& where = e.source().begin;
    throw InputError(source + ":" + std::to_string(where.line) + ":" +
                     std::to_string(where.column) + ": TOML syntax error: " +
                     std::string(e.description()));
  }
  for (const std::string& item : overrides) ApplyOverride(item, root_table);
  Config c;
  c.source = source;
  Section root(&root_table, "");
  ReadModel(root, c);
  root.Finish();
  Validate(c);
  return c;
}

bool IsConfigKey(const std::string& key) {
  static const std::set<std::string> keys = [] {
    std::set<std::string> all;
    known_keys = &all;
    toml::table empty;
    Config c;
    Section root(&empty, "");
    ReadModel(root, c);
    known_keys = nullptr;
    // sections are read by name too: keep the leaves only
    std::set<std::string> leaves;
    for (const std::string& key : all) {
      const auto next = all.upper_bound(key + ".");
      if (next == all.end() || next->rfind(key + ".", 0) != 0) leaves.insert(key);
    }
    return leaves;
  }();
  // IPOPT's own options pass through unchecked (optimal_control.ipopt.NAME)
  return keys.count(key) > 0 || (key.rfind("optimal_control.ipopt.", 0) == 0 && key.size() > 22);
}

Config LoadConfig(const std::string& path, const std::vector<std::string>& overrides) {
  return ParseConfig(ReadTextFile(path, "--config"), path, overrides);
}

Config LoadConfigOrDefaults(const std::string& path, const std::vector<std::string>& overrides) {
  return path.empty() ? (overrides.empty() ? Config{} : ParseConfig("", "(built-in defaults)", overrides))
                      : LoadConfig(path, overrides);
}

std::string ToToml(const Config& c) {
  std::ostringstream out;
  out.precision(17);
  // a TOML basic string: quotes, backslashes and control characters escaped
  auto str = [](const std::string& s) {
    std::string out = "\"";
    for (char ch : s) {
      const unsigned char u = static_cast<unsigned char>(ch);
      if (ch == '"' || ch == '\\') {
        out += '\\';
        out += ch;
      } else if (ch == '\n') {
        out += "\\n";
      } else if (ch == '\t') {
        out += "\\t";
      } else if (u < 0x20 || u == 0x7f) {
        char buffer[8];
        std::snprintf(buffer, sizeof buffer, "\\u%04x", u);
        out += buffer;
      } else {
        out += ch;
      }
    }
    return out + "\"";
  };
  std::string source = c.source;
  for (char& ch : source) {
    if (static_cast<unsigned char>(ch) < 0x20) ch = ' ';
  }
  out << "# effective configuration (source: " << source << ")\n";
  out << "[planet]\nmu_km3_s2 = " << c.planet.mu_km3_s2 << "\nradius_km = " << c.planet.radius_km
      << "\n\n";
  out << "[atmosphere]\ntable = " << str(c.atmosphere.table)
      << "\ndensity_interpolation = " << str(ToString(c.atmosphere.density_interpolation))
      << "\ndensity_scale = " << c.atmosphere.density_scale << "\n\n";
  const VehicleParams& v = c.vehicle;
  out << "[vehicle]\nmass_kg = " << v.mass_kg << "\nwetted_area_m2 = " << v.wetted_area_m2
      << "\ncd0 = " << v.cd0 << "\naspect_ratio = " << v.aspect_ratio
      << "\noswald_efficiency = " << v.oswald_efficiency
      << "\ncl_alpha_per_rad = " << v.cl_alpha_per_rad
      << "\nthrust_direction = " << str(ToString(v.thrust_direction)) << "\n\n";
  out << "[vehicle.hypersonic]\nenabled = " << (v.hypersonic.enabled ? "true" : "false")
      << "\nblend_mach = " << v.hypersonic.blend_mach
      << "\nblend_width_mach = " << v.hypersonic.blend_width_mach
      << "\ncd_pi = " << v.hypersonic.cd_pi
      << "\nreference_length_m = " << v.hypersonic.reference_length_m << "\n\n";
  const IntegratorOptions& o = c.integrator;
  out << "[integrator]\nmethod = " << str(ToString(o.method)) << "\nrtol = " << o.rtol
      << "\natol_altitude_km = " << o.atol_altitude_km << "\natol_speed_kms = " << o.atol_speed_kms
      << "\nmax_steps = " << o.max_steps << "\nmax_step_s = " << o.max_step_s << "\n\n";
  const SimulationOptions& s = c.simulation;
  out << "[simulation]\ninitial_altitude_km = " << s.initial_altitude_km
      << "\nalpha_deg = " << s.alpha_deg << "\nthrust_n = " << s.thrust_n
      << "\nt_end_s = " << s.t_end_s << "\nsample_interval_s = " << s.sample_interval_s << "\n\n";
  const OptimalControlOptions& q = c.optimal_control;
  auto b = [](bool v) { return v ? "true" : "false"; };
  auto numbers = [](const std::vector<double>& values) {
    std::ostringstream list;
    list.precision(17);
    list << "[";
    for (std::size_t i = 0; i < values.size(); ++i) list << (i ? ", " : "") << values[i];
    return list.str() + "]";
  };
  out << "[optimal_control]\ninitial_altitude_km = " << q.initial_altitude_km
      << "\ninitial_state = " << numbers(q.initial_state) << "\nstart_time_s = " << q.start_time_s
      << "\ngrid_durations_s = " << numbers(q.grid_durations_s)
      << "\nsegments = " << q.segments << "\ncontrols = " << str(ToString(q.controls))
      << "\nalpha_min_deg = " << q.alpha_min_deg << "\nalpha_max_deg = " << q.alpha_max_deg
      << "\nthrust_min_n = " << q.thrust_min_n << "\nthrust_max_n = " << q.thrust_max_n
      << "\nfixed_thrust_n = " << q.fixed_thrust_n << "\ngrid = " << str(ToString(q.grid))
      << "\ngrid_factor = " << q.grid_factor << "\nhorizon_s = " << q.horizon_s
      << "\nfree_horizon = " << b(q.free_horizon) << "\nhorizon_scale_min = " << q.horizon_scale_min
      << "\nhorizon_scale_max = " << q.horizon_scale_max << "\ncost = " << str(ToString(q.cost))
      << "\ntouchdown_speed_weight = " << q.touchdown_speed_weight
      << "\nterminal = " << str(ToString(q.terminal))
      << "\nmax_vertical_speed_ms = " << q.max_vertical_speed_ms
      << "\nmax_horizontal_speed_ms = " << q.max_horizontal_speed_ms
      << "\nclearance_m = " << q.clearance_m << "\nflare = " << b(q.flare)
      << "\nflare_altitude_min_m = " << q.flare_altitude_min_m
      << "\nflare_altitude_max_m = " << q.flare_altitude_max_m
      << "\nflare_altitude_guess_m = " << q.flare_altitude_guess_m
      << "\nguess_alpha_deg = " << q.guess_alpha_deg << "\nguess_thrust_n = " << q.guess_thrust_n
      << "\nguess_approach_alpha_deg = " << q.guess_approach_alpha_deg
      << "\nguess_flare_alpha_deg = " << q.guess_flare_alpha_deg
      << "\nwarm_start = " << str(q.warm_start)
      << "\ntranscription = " << str(ToString(q.transcription))
      << "\nsolver = " << str(ToString(q.solver)) << "\ngradients = " << str(ToString(q.gradients))
      << "\ntolerance = " << q.tolerance << "\nslsqp_ftol_rel = " << q.slsqp_ftol_rel
      << "\nconstraint_tolerance = " << q.constraint_tolerance
      << "\nconstraint_margin = " << q.constraint_margin
      << "\nmax_iterations = " << q.max_iterations
      << "\nlbfgs_initial_hessian = " << q.lbfgs_initial_hessian
      << "\nsensitivity_error_control = " << b(q.sensitivity_error_control)
      << "\nmax_approach_s = " << q.max_approach_s << "\nmax_flare_s = " << q.max_flare_s
      << "\nfinite_difference_step = " << q.finite_difference_step
      << "\nthreads = " << q.threads << "\nmax_wall_s = " << q.max_wall_s << "\n";
  const LanderEnvOptions& e = c.environment;
  out << "\n[environment]\ninitial_altitude_km = " << e.initial_altitude_km
      << "\ninitial_altitude_spread_km = " << e.initial_altitude_spread_km
      << "\nalong_track_speed_spread = " << e.along_track_speed_spread
      << "\nactions = " << str(ToString(e.actions))
      << "\nobservations = " << str(ToString(e.observations)) << "\nalpha_min_deg = " << e.alpha_min_deg
      << "\nalpha_max_deg = " << e.alpha_max_deg << "\nthrust_min_n = " << e.thrust_min_n
      << "\nthrust_max_n = " << e.thrust_max_n << "\nfixed_thrust_n = " << e.fixed_thrust_n
      << "\ninterval_s = " << e.interval_s << "\nshrink_below_km = " << e.shrink_below_km
      << "\nmin_interval_s = " << e.min_interval_s << "\ngrow_above_km = " << e.grow_above_km
      << "\nmax_interval_s = " << e.max_interval_s << "\nmax_steps = " << e.max_steps
      << "\nmax_altitude_km = " << e.max_altitude_km << "\nheat_weight = " << e.heat_weight
      << "\nheat_reference = " << e.heat_reference << "\nheat_rate_weight = " << e.heat_rate_weight
      << "\ntouchdown_exp_weight = " << e.touchdown_exp_weight
      << "\ntouchdown_exp_rate = " << e.touchdown_exp_rate
      << "\nsoft_landing_bonus = " << e.soft_landing_bonus
      << "\ntouchdown_speed_penalty = " << e.touchdown_speed_penalty
      << "\nmax_vertical_speed_ms = " << e.max_vertical_speed_ms
      << "\nmax_horizontal_speed_ms = " << e.max_horizontal_speed_ms
      << "\nfailure_penalty = " << e.failure_penalty
      << "\nstep_limit_penalty = " << e.step_limit_penalty << "\n";
  const DdpgOptions& d = c.ddpg;
  out << "\n[ddpg]\nhidden = " << d.hidden << "\ndiscount = " << d.discount << "\ntau = " << d.tau
      << "\nactor_lr = " << d.actor_lr << "\ncritic_lr = " << d.critic_lr
      << "\nminibatch = " << d.minibatch << "\ngrad_clip_norm = " << d.grad_clip_norm
      << "\npreactivation_penalty = " << d.preactivation_penalty
      << "\nalgorithm = " << str(ToString(d.algorithm)) << "\npolicy_delay = " << d.policy_delay
      << "\ntarget_noise = " << d.target_noise << "\ntarget_noise_clip = " << d.target_noise_clip
      << "\nn_step = " << d.n_step << "\nactor_start_updates = " << d.actor_start_updates
      << "\nsmoothness_temporal_weight = " << d.smoothness_temporal_weight
      << "\nsmoothness_spatial_weight = " << d.smoothness_spatial_weight
      << "\nsmoothness_spatial_sigma = " << d.smoothness_spatial_sigma << "\n";
  const NoiseOptions& n = c.noise;
  out << "\n[noise]\ntype = " << str(ToString(n.type)) << "\ntheta = " << n.theta
      << "\nmean = " << n.mean << "\nsigma = " << n.sigma << "\nsigma_decay = " << n.sigma_decay
      << "\nsigma_min = " << n.sigma_min << "\n";
  const TrainingOptions& t = c.training;
  out << "\n[training]\nmax_episodes = " << t.max_episodes
      << "\nstop_on_average_reward = " << b(t.stop_on_average_reward)
      << "\nstop_average_reward = " << t.stop_average_reward
      << "\naverage_window = " << t.average_window << "\nwall_budget_s = " << t.wall_budget_s
      << "\ncheckpoint_every = " << t.checkpoint_every << "\nwarmup_steps = " << t.warmup_steps
      << "\nupdates_per_step = " << t.updates_per_step << "\nnum_envs = " << t.num_envs
      << "\nreplay_capacity = " << t.replay_capacity << "\nseed = " << t.seed
      << "\nthreads = " << t.threads << "\nmode = " << str(ToString(t.mode))
      << "\ndispersed_fraction = " << t.dispersed_fraction
      << "\nselection_cases = " << t.selection_cases
      << "\nkeep_best_policies = " << b(t.keep_best_policies) << "\ndemonstrations = [";
  for (std::size_t i = 0; i < t.demonstrations.size(); ++i) out << (i ? ", " : "") << str(t.demonstrations[i]);
  out << "]\nbehaviour_cloning_steps = " << t.behaviour_cloning_steps
      << "\nbehaviour_cloning_lr = " << t.behaviour_cloning_lr
      << "\nbehaviour_cloning_weight = " << t.behaviour_cloning_weight
      << "\nbehaviour_cloning_half_life_updates = " << t.behaviour_cloning_half_life_updates << "\n";
  const EvaluationOptions& ev = c.evaluation;
  out << "\n[evaluation]\nepisodes = " << ev.episodes << "\nseed = " << ev.seed
      << "\nmax_vertical_speed_ms = " << ev.max_vertical_speed_ms
      << "\nmax_horizontal_speed_ms = " << ev.max_horizontal_speed_ms << "\natmosphere_tables = [";
  for (std::size_t i = 0; i < ev.dispersions.atmosphere_tables.size(); ++i) {
    out << (i ? ", " : "") << str(ev.dispersions.atmosphere_tables[i]);
  }
  out << "]\ndensity_scale_min = " << ev.dispersions.density_scale_min
      << "\ndensity_scale_max = " << ev.dispersions.density_scale_max << "\nmass_spread = " << ev.dispersions.mass_spread
      << "\ncd0_spread = " << ev.dispersions.cd0_spread
      << "\ninitial_altitude_spread_km = " << ev.dispersions.initial_altitude_spread_km
      << "\nalong_track_speed_spread = " << ev.dispersions.along_track_speed_spread
      << "\nthreads = " << ev.threads << "\ncontenders = [";
  for (std::size_t i = 0; i < ev.contenders.size(); ++i) out << (i ? ", " : "") << str(ev.contenders[i]);
  out << "]\noracle = " << b(ev.oracle) << "\noracle_max_iterations = " << ev.oracle_max_iterations
      << "\noracle_max_solve_s = " << ev.oracle_max_solve_s << "\n";
  const GuidanceOptions& gu = c.guidance;
  out << "\n[guidance]\nreplan_interval_s = " << gu.replan_interval_s
      << "\nreplan_altitudes_m = " << numbers(gu.replan_altitudes_m)
      << "\nestimate_density = " << b(gu.estimate_density)
      << "\ndensity_filter_time_s = " << gu.density_filter_time_s
      << "\nmin_measured_acceleration_ms2 = " << gu.min_measured_acceleration_ms2
      << "\nmax_iterations = " << gu.max_iterations << "\nmax_replan_s = " << gu.max_replan_s << "\n";
  if (!q.ipopt_options.empty()) {
    out << "\n[optimal_control.ipopt]\n";
    for (const auto& opt : q.ipopt_options) {
      out << opt.name << " = "
          << (opt.type == OptimalControlOptions::SolverOption::Type::kString ? str(opt.text) : opt.text)
          << "\n";
    }
  }
  return out.str();
}

std::shared_ptr<const FlightModel> BuildFlightModel(const Config& c) {
  auto table = std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(c.atmosphere.table));
  auto atmosphere = std::make_shared<const Atmosphere>(table, c.atmosphere.density_interpolation,
                                                       c.atmosphere.density_scale);
  return std::make_shared<const FlightModel>(c.planet, atmosphere, c.vehicle);
}

}  // namespace titanrl
