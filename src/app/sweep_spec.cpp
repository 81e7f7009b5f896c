#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "app/config.h"
#include "app/learning_commands.h"
#include "app/sweep.h"
#include "app/toml_document.h"
#include "util/csv.h"
#include "util/error.h"
#include "util/parse.h"

namespace titanrl {

std::string SweepConfiguration::OverridesText() const {
  std::string text;
  for (const auto& [key, value] : overrides) text += (text.empty() ? "" : "; ") + key + "=" + value;
  return text;
}

namespace {

constexpr long kMaxConfigurations = 10000;
constexpr long kMaxSeeds = 1000;

// A value as TOML text (what `--set KEY=VALUE` takes); floats in their shortest form that
// reads back to the same double (0.05, not 0.050000000000000003).
std::string TomlText(const toml::node& node) {
  if (node.is_floating_point()) {
    char buffer[64];
    const double v = *node.value<double>();
    const auto [end, error] = std::to_chars(buffer, buffer + sizeof buffer, v);
    std::string text(buffer, error == std::errc() ? end : buffer);
    if (std::isfinite(v) && text.find_first_of(".e") == std::string::npos) text += ".0";
    return text;
  }
  if (node.is_array()) {
    std::string text = "[";
    for (const toml::node& element : *node.as_array())
      text += (text.size() > 1 ? ", " : "") + TomlText(element);
    return text + "]";
  }
  toml::table t;
  node.visit([&](const auto& v) { t.insert("v", v); });
  std::ostringstream out;
  out << toml::toml_formatter(t, toml::format_flags::none);
  std::string text = out.str();
  const std::string prefix = "v = ";
  if (text.rfind(prefix, 0) == 0) text = text.substr(prefix.size());
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  return text;
}

// The leaves of a table as dotted paths, in the table's (sorted) key order.
void Flatten(const toml::table& table, const std::string& prefix, const std::string& where,
             std::vector<std::pair<std::string, const toml::node*>>* leaves, int depth = 0) {
  for (const auto& [k, node] : table) {
    const std::string path =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (node.is_table()) {
      Require(depth < 4, where + "." + path.substr(0, 200), "(a table)",
              "nests deeper than any config key (SECTION.SUBSECTION.KEY at most)");
      Flatten(*node.as_table(), path, where, leaves, depth + 1);
    } else {
      leaves->push_back({path, &node});
    }
  }
}

// Reads the keys of one table of the sweep file; leftovers are unknown keys.
class SpecTable {
 public:
  SpecTable(const toml::table* table, std::string source, std::string prefix)
      : table_(table), source_(std::move(source)), prefix_(std::move(prefix)) {}
  std::string Field(const std::string& key) const {
    return source_ + " " + (prefix_.empty() ? key : prefix_ + "." + key);
  }
  const toml::node* Get(const std::string& key) {
    used_.insert(key);
    return table_ == nullptr ? nullptr : table_->get(key);
  }
  bool Has(const std::string& key) const {
    return table_ != nullptr && table_->get(key) != nullptr;
  }
  std::string String(const std::string& key, const std::string& fallback) {
    const toml::node* n = Get(key);
    if (n == nullptr) return fallback;
    Require(n->is_string(), Field(key), Render(*n), "must be a string");
    return *n->value<std::string>();
  }
  long Integer(const std::string& key, long fallback, long low, long high) {
    const toml::node* n = Get(key);
    if (n == nullptr) return fallback;
    Require(n->is_integer(), Field(key), Render(*n), "must be an integer");
    const long v = static_cast<long>(*n->value<int64_t>());
    Require(v >= low && v <= high, Field(key), v,
            "must be in [" + std::to_string(low) + ", " + std::to_string(high) + "]");
    return v;
  }
  double Number(const std::string& key, double fallback, double low, double high, bool open_low) {
    const toml::node* n = Get(key);
    if (n == nullptr) return fallback;
    Require(n->is_integer() || n->is_floating_point(), Field(key), Render(*n), "must be a number");
    const double v = *n->value<double>();
    std::ostringstream rule;
    rule << "must be finite and in " << (open_low ? "(" : "[") << low << ", " << high << "]";
    Require(std::isfinite(v) && (open_low ? v > low : v >= low) && v <= high, Field(key), v,
            rule.str());
    return v;
  }
  const toml::table* Table(const std::string& key) {
    const toml::node* n = Get(key);
    if (n == nullptr) return nullptr;
    Require(n->is_table(), Field(key), Render(*n), "must be a table");
    return n->as_table();
  }
  void Finish() const {
    if (table_ == nullptr) return;
    for (const auto& [k, node] : *table_) {
      const std::string key(k.str());
      if (used_.count(key) == 0)
        throw InputError(FieldMessage(Field(key), Render(node), "unknown key"));
    }
  }
  static std::string Render(const toml::node& node) {
    if (node.is_table()) return "(a table)";
    if (node.is_array() && node.as_array()->size() > 8) return "(an array)";
    std::string text = TomlText(node);
    if (text.size() > 80) text = text.substr(0, 77) + "...";
    return text;
  }

 private:
  const toml::table* table_;
  std::string source_, prefix_;
  std::set<std::string> used_;
};

bool SafeName(const std::string& name) {
  return !name.empty() && name.size() <= 64 &&
         name.find_first_not_of(
             "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-") ==
             std::string::npos;
}

// An override's key: a config key, not one the sweep itself sets.
void CheckOverrideKey(const std::string& field, const std::string& key, const std::string& value) {
  if (key == "training.seed") {
    throw InputError(
        FieldMessage(field, value, "training.seed is set by the sweep's seeds list; remove it"));
  }
  if (key == "training.max_episodes" || key == "training.wall_budget_s") {
    throw InputError(
        FieldMessage(field, value, key + " is set by the sweep's [budget]; remove it"));
  }
  if (!IsConfigKey(key)) {
    throw InputError(
        FieldMessage(field, value, key + " is not a config key (configs/default.toml lists them)"));
  }
}

std::string Pad(long index, long count) {
  std::string digits = std::to_string(index);
  const std::size_t width = std::max<std::size_t>(2, std::to_string(count).size());
  return std::string(width > digits.size() ? width - digits.size() : 0, '0') + digits;
}

}  // namespace

namespace {

// [evaluation]: how each trial is evaluated.
void ParseSweepEvaluation(SpecTable& root, const std::string& source, SweepSpec* out) {
  SweepSpec& spec = *out;
  SpecTable ev(root.Table("evaluation"), source, "evaluation");
  spec.evaluation_cases = ev.Integer("cases", spec.evaluation_cases, 1, 1000000);
  spec.evaluation_seed =
      static_cast<std::uint64_t>(ev.Integer("seed", 7, 0, std::numeric_limits<long>::max()));
  spec.baseline = ev.String("baseline", spec.baseline);
  Require(!spec.baseline.empty(), ev.Field("baseline"), "\"\"",
          "must name an optimize solution.json");
  spec.policy = ev.String("policy", spec.policy);
  Require(spec.policy == "best" || spec.policy == "final", ev.Field("policy"), spec.policy,
          "must be best (best_policy.pt, the training's selection) or final (policy.pt)");
  if (const toml::node* n = ev.Get("contenders")) {
    Require(n->is_array(), ev.Field("contenders"), SpecTable::Render(*n),
            "must be an array of strings");
    spec.contenders.clear();
    for (const toml::node& c : *n->as_array()) {
      Require(c.is_string() &&
                  (*c.value<std::string>() == "policy" || *c.value<std::string>() == "baseline" ||
                   *c.value<std::string>() == "replanning"),
              ev.Field("contenders"), SpecTable::Render(c),
              "must list policy, baseline and optionally replanning");
      spec.contenders.push_back(*c.value<std::string>());
    }
    for (const char* needed : {"policy", "baseline"}) {
      Require(std::find(spec.contenders.begin(), spec.contenders.end(), needed) !=
                  spec.contenders.end(),
              ev.Field("contenders"), SpecTable::Render(*n),
              std::string("must include ") + needed +
                  " (the trial's policy is judged by its heat load against the baseline's)");
    }
  }
  spec.evaluation_threads = ev.Integer("threads", 0, 1, 256);
  ev.Finish();
}

// [grid]: every combination of the listed values, one configuration each.
void ParseSweepGrid(SpecTable& root, const std::string& source, SweepSpec* out) {
  SweepSpec& spec = *out;
  const toml::table* table = root.Table("grid");
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  Flatten(*table, "", source + " grid", &leaves);
  Require(!leaves.empty(), source + " grid", "{}", "must name at least one SECTION.KEY = [values]");
  long combinations = 1;
  std::vector<std::vector<std::string>> values;
  for (const auto& [key, node] : leaves) {
    const std::string field = source + " grid." + key;
    CheckOverrideKey(field, key, SpecTable::Render(*node));
    Require(node->is_array(), field, SpecTable::Render(*node),
            "must be an array of the values to try");
    const toml::array& array = *node->as_array();
    Require(!array.empty(), field, "[]",
            "must list at least one value (an empty grid has no trials)");
    std::vector<std::string> texts;
    for (const toml::node& v : array) texts.push_back(TomlText(v));
    Require(combinations <= kMaxConfigurations / static_cast<long>(texts.size()), source + " grid",
            "(a table)", "must have at most 10000 configurations");
    combinations *= static_cast<long>(texts.size());
    values.push_back(texts);
  }
  for (long c = 0; c < combinations; ++c) {
    SweepConfiguration configuration;
    configuration.name = "config" + Pad(c + 1, combinations);
    long rest = c;
    std::vector<std::pair<std::string, std::string>> reversed;
    for (std::size_t k = leaves.size(); k-- > 0;) {
      const long n = static_cast<long>(values[k].size());
      reversed.push_back({leaves[k].first, values[k][rest % n]});
      rest /= n;
    }
    configuration.overrides.assign(reversed.rbegin(), reversed.rend());
    spec.configurations.push_back(configuration);
  }
}

// [[trials]]: the configurations listed one by one, each optionally named.
void ParseSweepTrials(SpecTable& root, const std::string& source, SweepSpec* out) {
  SweepSpec& spec = *out;
  const toml::node* n = root.Get("trials");
  Require(n->is_array_of_tables(), source + " trials", SpecTable::Render(*n),
          "must be an array of tables ([[trials]] sections)");
  const toml::array& list = *n->as_array();
  Require(!list.empty() && static_cast<long>(list.size()) <= kMaxConfigurations, source + " trials",
          list.size(), "must list 1 to 10000 trials");
  std::set<std::string> names;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string prefix = source + " trials[" + std::to_string(i + 1) + "]";
    SweepConfiguration configuration;
    configuration.name = "config" + Pad(static_cast<long>(i) + 1, static_cast<long>(list.size()));
    std::vector<std::pair<std::string, const toml::node*>> leaves;
    Flatten(*list[i].as_table(), "", prefix, &leaves);
    for (const auto& [key, node] : leaves) {
      if (key == "name") {
        Require(node->is_string() && SafeName(*node->value<std::string>()), prefix + ".name",
                SpecTable::Render(*node),
                "must be 1-64 letters, digits, '_' or '-' (it names directories)");
        configuration.name = *node->value<std::string>();
        continue;
      }
      CheckOverrideKey(prefix + "." + key, key, SpecTable::Render(*node));
      configuration.overrides.push_back({key, TomlText(*node)});
    }
    Require(names.insert(configuration.name).second, prefix + ".name", configuration.name,
            "names another trial already");
    spec.configurations.push_back(configuration);
  }
}

}  // namespace

SweepSpec ParseSweepSpec(const std::string& text, const std::string& source) {
  const toml::table root_table = ParseTomlDocument(text, source);
  SweepSpec spec;
  spec.source = source;
  SpecTable root(&root_table, source, "");
  Require(root.Has("config"), source + " config", "(missing)", "must name the base config file");
  spec.base_config = root.String("config", "");
  Require(!spec.base_config.empty(), source + " config", "\"\"", "must name the base config file");

  Require(root.Has("seeds"), source + " seeds", "(missing)",
          "must list the training seeds, e.g. seeds = [1, 2, 3]");
  {
    const toml::node* n = root.Get("seeds");
    Require(n->is_array(), root.Field("seeds"), SpecTable::Render(*n),
            "must be an array of integers");
    const toml::array& seeds = *n->as_array();
    Require(!seeds.empty(), root.Field("seeds"), "[]", "must list at least one seed");
    Require(static_cast<long>(seeds.size()) <= kMaxSeeds, root.Field("seeds"), seeds.size(),
            "must list at most 1000 seeds");
    std::set<std::uint64_t> seen;
    for (const toml::node& s : seeds) {
      Require(s.is_integer() && *s.value<int64_t>() >= 0, root.Field("seeds"), SpecTable::Render(s),
              "must be integers >= 0");
      const auto seed = static_cast<std::uint64_t>(*s.value<int64_t>());
      Require(seen.insert(seed).second, root.Field("seeds"), seed, "lists this seed twice");
      spec.seeds.push_back(seed);
    }
  }

  {
    Require(root.Has("budget"), source + " budget", "(missing)",
            "must give the training budget: [budget] episodes = N and/or wall_s = S");
    SpecTable budget(root.Table("budget"), source, "budget");
    spec.budget_episodes = budget.Integer("episodes", 0, 1, 1000000000);
    spec.budget_wall_s = budget.Number("wall_s", 0.0, 0.0, 3.2e7, true);
    budget.Finish();
    Require(spec.budget_episodes > 0 || spec.budget_wall_s > 0.0, source + " budget", "(a table)",
            "must give episodes or wall_s (or both)");
  }
  ParseSweepEvaluation(root, source, &spec);
  {
    SpecTable th(root.Table("threshold"), source, "threshold");
    spec.threshold_heat_ratio = th.Number("heat_ratio", spec.threshold_heat_ratio, 0.0, 1e6, true);
    spec.threshold_success =
        th.Number("selection_success", spec.threshold_success, 0.0, 1.0, false);
    th.Finish();
  }
  spec.training_threads = root.Integer("training_threads", 0, 1, 256);

  const bool grid = root.Has("grid"), trials = root.Has("trials");
  Require(!(grid && trials), source + " grid", "(a table)", "give [grid] or [[trials]], not both");
  if (grid) {
    ParseSweepGrid(root, source, &spec);
  } else if (trials) {
    ParseSweepTrials(root, source, &spec);
  } else {
    spec.configurations.push_back({"base", {}});
  }
  root.Finish();
  return spec;
}

namespace {

// The first checkpoint in `evaluations_csv` whose selection flights meet the threshold: the
// nominal flight soft and within `heat_ratio` of the baseline's nominal heat load, and at least
// `success` of its selection cases soft. Returns {wall_s, episode} or NaNs.
std::pair<double, double> TimeToThreshold(const std::string& evaluations_csv, const SweepSpec& spec,
                                          double baseline_nominal_heat, double max_vertical_ms,
                                          double max_horizontal_ms) {
  const auto rows = ReadCsvRows(evaluations_csv);
  if (rows.size() < 2) return {std::nan(""), std::nan("")};
  const auto& h = rows[0];
  const long c_outcome = CsvColumn(h, "outcome"), c_v = CsvColumn(h, "touchdown_vertical_ms"),
             c_h = CsvColumn(h, "touchdown_horizontal_ms"), c_heat = CsvColumn(h, "heat_load"),
             c_cases = CsvColumn(h, "selection_cases"),
             c_soft = CsvColumn(h, "selection_successes"), c_wall = CsvColumn(h, "wall_s"),
             c_episode = CsvColumn(h, "episode");
  for (long c : {c_outcome, c_v, c_h, c_heat, c_cases, c_soft, c_wall, c_episode}) {
    if (c < 0)
      throw InputError(FieldMessage(evaluations_csv, "(header)", "lacks a column the sweep reads"));
  }
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    if (static_cast<long>(row.size()) != static_cast<long>(h.size())) continue;
    const std::string where = evaluations_csv + " row " + std::to_string(r + 1);
    const double v = ParseNumberCell(row[c_v], where), hz = ParseNumberCell(row[c_h], where);
    const double heat = ParseNumberCell(row[c_heat], where);
    const long cases = ParseIntegerCell(row[c_cases], where),
               soft = ParseIntegerCell(row[c_soft], where);
    const bool nominal_soft =
        row[c_outcome] == "touchdown" && v <= max_vertical_ms && std::fabs(hz) <= max_horizontal_ms;
    const bool cool = heat <= spec.threshold_heat_ratio * baseline_nominal_heat;
    const bool robust = cases == 0 || static_cast<double>(soft) >=
                                          spec.threshold_success * static_cast<double>(cases);
    if (nominal_soft && cool && robust) {
      return {ParseNumberCell(row[c_wall], where), ParseNumberCell(row[c_episode], where)};
    }
  }
  return {std::nan(""), std::nan("")};
}

}  // namespace

std::array<double, 3> RunTimeToThreshold(const std::string& run_dir, const nlohmann::json& training,
                                         const SweepSpec& spec, double baseline_nominal_heat,
                                         const TouchdownLimits& l) {
  const long members = training.contains("members") && training["members"].is_array()
                           ? static_cast<long>(training["members"].size())
                           : 1;
  const std::vector<std::string> dirs = TrainerDirs(run_dir, members);
  std::array<double, 3> first{std::nan(""), std::nan(""), std::nan("")};
  for (std::size_t k = 0; k < dirs.size(); ++k) {
    const auto [wall_s, episode] =
        TimeToThreshold(dirs[k] + "/evaluations.csv", spec, baseline_nominal_heat,
                        l.max_vertical_speed_ms, l.max_horizontal_speed_ms);
    if (std::isfinite(wall_s) && (std::isnan(first[0]) || wall_s < first[0])) {
      first = {wall_s, episode, members > 1 ? static_cast<double>(k + 1) : 0.0};
    }
  }
  return first;
}

}  // namespace titanrl
