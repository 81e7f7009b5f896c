#include "app/config.h"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <type_traits>

#include "app/toml_document.h"
#include "app/toml_writer.h"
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
    if (array == nullptr)
      throw InputError(FieldMessage(Key(key), Render(*node), "must be an array of strings"));
    std::vector<std::string> values;
    for (const auto& item : *array) {
      if (!item.is_string())
        throw InputError(FieldMessage(Key(key), Render(item), "must be a string"));
      values.push_back(*item.value<std::string>());
    }
    out = values;
  }
  void Read(const std::string& key, std::vector<double>& out) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    const toml::array* array = node->as_array();
    if (array == nullptr)
      throw InputError(FieldMessage(Key(key), Render(*node), "must be an array of numbers"));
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
    if (!node->is_table())
      throw InputError(FieldMessage(Key(key), Render(*node), "must be a table"));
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

// Reads one section's fields through its Serialize list.
class TomlReader {
 public:
  explicit TomlReader(Section* section) : section_(section) {}
  template <typename T>
  void operator()(const char* key, T* value) {
    section_->Read(key, *value);
  }
  template <typename Enum, typename Parser>
  void operator()(const char* key, Enum* value, Parser parse) {
    section_->ReadEnum(key, *value, parse);
  }
  // an int read as any integer and clamped, so that Validate names the field's own range
  void Clamped(const char* key, int* value, long low, long high) {
    long wide = *value;
    section_->Read(key, wide);
    *value = static_cast<int>(std::clamp(wide, low, high));
  }
  template <typename Options>
  void Table(const char* key, Options* options) {
    Section sub = section_->Sub(key);
    TomlReader reader(&sub);
    options->Serialize(reader);
    sub.Finish();
  }

 private:
  Section* section_;
};

template <typename Options>
void ReadSection(Section& root, const char* name, Options* options,
                 const std::set<std::string>& also_known = {}) {
  Section section = root.Sub(name);
  TomlReader reader(&section);
  options->Serialize(reader);
  section.Finish(also_known);
}

// The sections of a config in the order the effective config writes them.
template <typename Visit>
void ForEachSection(Config& c, const Visit& visit) {
  visit("planet", &c.planet);
  visit("atmosphere", &c.atmosphere);
  visit("vehicle", &c.vehicle);
  visit("integrator", &c.integrator);
  visit("simulation", &c.simulation);
  visit("optimal_control", &c.optimal_control);
  visit("environment", &c.environment);
  visit("ddpg", &c.ddpg);
  visit("noise", &c.noise);
  visit("training", &c.training);
  visit("evaluation", &c.evaluation);
  visit("guidance", &c.guidance);
  visit("target", &c.target);
}

// [optimal_control.ipopt]: IPOPT's own options, passed through by type
void ReadIpoptOptions(Section& root, OptimalControlOptions& q) {
  if (const toml::node* node = root_table_for_ipopt(root, "optimal_control")) {
    const toml::table* ipopt = node->as_table();
    Require(ipopt != nullptr, "optimal_control.ipopt", "(not a table)",
            "must be a table of IPOPT options");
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
        throw InputError(
            FieldMessage(field, "(value)", "must be an integer, a number or a string"));
      }
      q.ipopt_options.push_back(opt);
    }
  }
}

void ReadModel(Section& root, Config& c) {
  ForEachSection(c, [&](const char* name, auto* options) {
    using Options = std::remove_pointer_t<decltype(options)>;
    if constexpr (std::is_same_v<Options, OptimalControlOptions>) {
      ReadSection(root, name, options, {"ipopt"});
    } else {
      ReadSection(root, name, options);
    }
  });
  ReadIpoptOptions(root, c.optimal_control);
}

}  // namespace

void Validate(const SimulationOptions& s) {
  Require(std::isfinite(s.initial_altitude_km) && s.initial_altitude_km >= 0.0 &&
              s.initial_altitude_km <= 1e5,
          "simulation.initial_altitude_km", s.initial_altitude_km, "must be in [0, 1e5] km");
  Require(std::isfinite(s.alpha_deg) && s.alpha_deg >= -90.0 && s.alpha_deg <= 90.0,
          "simulation.alpha_deg", s.alpha_deg, "must be in [-90, 90] deg");
  Require(std::isfinite(s.thrust_n) && s.thrust_n >= 0.0 && s.thrust_n <= kMaxThrustN,
          "simulation.thrust_n", s.thrust_n, "must be in [0, 1e6] N");
  Require(std::isfinite(s.t_end_s) && s.t_end_s > 0.0, "simulation.t_end_s", s.t_end_s,
          "must be finite and > 0");
  Require(std::isfinite(s.sample_interval_s) && s.sample_interval_s >= 0.0,
          "simulation.sample_interval_s", s.sample_interval_s,
          "must be finite and >= 0 (0 = endpoints only)");
  // trajectory.csv and the figures hold one row per sample
  Require(s.sample_interval_s == 0.0 || s.t_end_s / s.sample_interval_s <= 1e7,
          "simulation.sample_interval_s", s.sample_interval_s,
          "must leave at most 1e7 samples over simulation.t_end_s");
}

void Validate(const Config& c) {
  Validate(c.environment);
  Validate(c.ddpg);
  Validate(c.noise);
  Validate(c.training);
  Validate(c.evaluation);
  Validate(c.guidance);
  Require(TouchdownMarginFits(c.guidance, c.evaluation.touchdown), "guidance.touchdown_margin_ms",
          c.guidance.touchdown_margin_ms,
          "must be below evaluation.max_vertical_speed_ms and max_horizontal_speed_ms");
  Require(c.environment.initial_altitude_km > c.evaluation.dispersions.initial_altitude_spread_km,
          "evaluation.initial_altitude_spread_km",
          c.evaluation.dispersions.initial_altitude_spread_km,
          "must be below environment.initial_altitude_km");
  for (Scenario family : AllScenarios()) {
    if (!IsStressFamily(family)) continue;
    const double spread_km = c.evaluation.Family(family).dispersions.initial_altitude_spread_km;
    Require(c.environment.initial_altitude_km > spread_km,
            "evaluation." + ToString(family) + ".initial_altitude_spread_km", spread_km,
            "must be below environment.initial_altitude_km");
  }
  Validate(c.planet);
  Validate(c.vehicle);
  Validate(c.integrator);
  Validate(c.simulation);
  Validate(c.optimal_control);
  Validate(c.target);
  Require(!c.target.enabled || c.optimal_control.terminal == TerminalCondition::kTouchdown,
          "target.enabled", "true",
          "needs optimal_control.terminal = \"touchdown\" (a site is where the flight lands)");
  Require(std::isfinite(c.atmosphere.density_scale) && c.atmosphere.density_scale > 0.0 &&
              c.atmosphere.density_scale <= 100.0,
          "atmosphere.density_scale", c.atmosphere.density_scale, "must be in (0, 100]");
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
    Require(!key.empty() &&
                key.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") == std::string::npos,
            "override " + item, path, "must be SECTION.KEY in lower-case letters, digits and _");
  }
  Require(keys.size() >= 2, "override " + item, path,
          "must name a section and a key (SECTION.KEY)");
  Require(!value.empty() && value.size() <= 4096, "override " + path, value,
          "must be a value of at most 4096 characters");
  Require(std::none_of(value.begin(), value.end(),
                       [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; }),
          "override " + path, value,
          "must be one value on one line (no newline or other control character)");
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    parsed = toml::table{{"v", value}};  // a bare word: a string
  }
  Require(parsed.size() == 1 && parsed.contains("v"), "override " + path, value,
          "must be a single TOML value");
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

toml::table ParseTomlDocument(const std::string& text, const std::string& source) {
  Require(text.size() <= kMaxConfigBytes, source + " size", text.size(),
          "must be at most " + std::to_string(kMaxConfigBytes) + " bytes");
  const int nesting = ConfigNesting(text);
  Require(nesting <= kMaxConfigNesting, source + " nesting depth", nesting,
          "must be at most " + std::to_string(kMaxConfigNesting) +
              " (arrays, inline tables and dotted names)");
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& where = e.source().begin;
    throw InputError(source + ":" + std::to_string(where.line) + ":" +
                     std::to_string(where.column) +
                     ": TOML syntax error: " + std::string(e.description()));
  }
}

Config ParseConfig(const std::string& text, const std::string& source,
                   const std::vector<std::string>& overrides) {
  toml::table root_table = ParseTomlDocument(text, source);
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
  return path.empty()
             ? (overrides.empty() ? Config{} : ParseConfig("", "(built-in defaults)", overrides))
             : LoadConfig(path, overrides);
}

std::string ToToml(const Config& config) {
  Config c = config;  // Serialize visits mutable fields
  std::string source = c.source;
  for (char& ch : source) {
    if (static_cast<unsigned char>(ch) < 0x20) ch = ' ';
  }
  std::string out = "# effective configuration (source: " + source + ")\n";
  bool first = true;
  ForEachSection(c, [&](const char* name, auto* options) {
    TomlWriter writer(name);
    options->Serialize(writer);
    out += (first ? "" : "\n") + writer.Text();
    first = false;
  });
  const OptimalControlOptions& q = c.optimal_control;
  if (!q.ipopt_options.empty()) {
    out += "\n[optimal_control.ipopt]\n";
    for (const auto& opt : q.ipopt_options) {
      out +=
          opt.name + " = " +
          (opt.type == OptimalControlOptions::SolverOption::Type::kString   ? TomlString(opt.text)
           : opt.type == OptimalControlOptions::SolverOption::Type::kNumber ? TomlNumber(opt.number)
                                                                            : opt.text) +
          "\n";
    }
  }
  return out;
}

void ValidateWithFlags(const Config& config,
                       const std::vector<std::pair<std::string, std::string>>& flag_fields) {
  try {
    Validate(config);
  } catch (const InputError& e) {
    const std::string message = e.what();
    for (const auto& [field, flag] : flag_fields) {
      if (message.rfind(field + " = ", 0) == 0)
        throw InputError(flag + message.substr(field.size()));
    }
    throw;
  }
}

EvaluatorSetup EvaluatorSetupOf(const Config& config) {
  EvaluatorSetup setup;
  setup.planet = config.planet;
  setup.atmosphere = config.atmosphere;
  setup.vehicle = config.vehicle;
  setup.integrator = config.integrator;
  setup.environment = config.environment;
  setup.guidance = config.guidance;
  setup.evaluation = config.evaluation;
  setup.evaluation.target = config.target;
  setup.sample_interval_s = config.simulation.sample_interval_s;
  setup.t_end_s = config.simulation.t_end_s;
  return setup;
}

}  // namespace titanrl
