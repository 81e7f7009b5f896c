#include "app/sweep.h"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "app/config.h"
#include "app/evaluation.h"
#include "app/learning_commands.h"
#include "app/mpi_world.h"
#include "app/outputs.h"
#include "app/report.h"
#include "util/error.h"
#include "util/files.h"
#include "util/html.h"
#include "util/parse.h"
#include "util/plot.h"

namespace titanrl {

namespace fs = std::filesystem;

std::string SweepConfiguration::OverridesText() const {
  std::string text;
  for (const auto& [key, value] : overrides) text += (text.empty() ? "" : "; ") + key + "=" + value;
  return text;
}

namespace {

constexpr long kMaxConfigurations = 10000;
constexpr long kMaxSeeds = 1000;

// A value as TOML text (what `--set KEY=VALUE` takes).
std::string TomlText(const toml::node& node) {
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
void Flatten(const toml::table& table, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>* leaves) {
  for (const auto& [k, node] : table) {
    const std::string path = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (node.is_table()) {
      Flatten(*node.as_table(), path, leaves);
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
  bool Has(const std::string& key) const { return table_ != nullptr && table_->get(key) != nullptr; }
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
    Require(v >= low && v <= high, Field(key), v, "must be in [" + std::to_string(low) + ", " + std::to_string(high) + "]");
    return v;
  }
  double Number(const std::string& key, double fallback, double low, double high, bool open_low) {
    const toml::node* n = Get(key);
    if (n == nullptr) return fallback;
    Require(n->is_integer() || n->is_floating_point(), Field(key), Render(*n), "must be a number");
    const double v = *n->value<double>();
    std::ostringstream rule;
    rule << "must be finite and in " << (open_low ? "(" : "[") << low << ", " << high << "]";
    Require(std::isfinite(v) && (open_low ? v > low : v >= low) && v <= high, Field(key), v, rule.str());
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
      if (used_.count(key) == 0) throw InputError(FieldMessage(Field(key), Render(node), "unknown key"));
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
         name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-") == std::string::npos;
}

// An override's key: a config key, not one the sweep itself sets.
void CheckOverrideKey(const std::string& field, const std::string& key, const std::string& value) {
  if (key == "training.seed") {
    throw InputError(FieldMessage(field, value, "training.seed is set by the sweep's seeds list; remove it"));
  }
  if (key == "training.max_episodes" || key == "training.wall_budget_s") {
    throw InputError(FieldMessage(field, value, key + " is set by the sweep's [budget]; remove it"));
  }
  if (!IsConfigKey(key)) {
    throw InputError(FieldMessage(field, value, key + " is not a config key (configs/default.toml lists them)"));
  }
}

std::string Pad(long index, long count) {
  std::string digits = std::to_string(index);
  const std::size_t width = std::max<std::size_t>(2, std::to_string(count).size());
  return std::string(width > digits.size() ? width - digits.size() : 0, '0') + digits;
}

}  // namespace

SweepSpec ParseSweepSpec(const std::string& text, const std::string& source) {
  Require(text.size() <= (1 << 20), source + " size", text.size(), "must be at most 1048576 bytes");
  toml::table root_table;
  try {
    root_table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& where = e.source().begin;
    throw InputError(source + ":" + std::to_string(where.line) + ":" + std::to_string(where.column) +
                     ": TOML syntax error: " + std::string(e.description()));
  }
  SweepSpec spec;
  spec.source = source;
  SpecTable root(&root_table, source, "");
  Require(root.Has("config"), source + " config", "(missing)", "must name the base config file");
  spec.base_config = root.String("config", "");
  Require(!spec.base_config.empty(), source + " config", "\"\"", "must name the base config file");

  Require(root.Has("seeds"), source + " seeds", "(missing)", "must list the training seeds, e.g. seeds = [1, 2, 3]");
  {
    const toml::node* n = root.Get("seeds");
    Require(n->is_array(), root.Field("seeds"), SpecTable::Render(*n), "must be an array of integers");
    const toml::array& seeds = *n->as_array();
    Require(!seeds.empty(), root.Field("seeds"), "[]", "must list at least one seed");
    Require(static_cast<long>(seeds.size()) <= kMaxSeeds, root.Field("seeds"), seeds.size(), "must list at most 1000 seeds");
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
  {
    SpecTable ev(root.Table("evaluation"), source, "evaluation");
    spec.evaluation_cases = ev.Integer("cases", spec.evaluation_cases, 1, 1000000);
    spec.evaluation_seed = static_cast<std::uint64_t>(ev.Integer("seed", 7, 0, std::numeric_limits<long>::max()));
    spec.baseline = ev.String("baseline", spec.baseline);
    Require(!spec.baseline.empty(), ev.Field("baseline"), "\"\"", "must name an optimize solution.json");
    spec.policy = ev.String("policy", spec.policy);
    Require(spec.policy == "best" || spec.policy == "final", ev.Field("policy"), spec.policy,
            "must be best (best_policy.pt, the training's selection) or final (policy.pt)");
    if (const toml::node* n = ev.Get("contenders")) {
      Require(n->is_array(), ev.Field("contenders"), SpecTable::Render(*n), "must be an array of strings");
      spec.contenders.clear();
      for (const toml::node& c : *n->as_array()) {
        Require(c.is_string() && (*c.value<std::string>() == "policy" || *c.value<std::string>() == "baseline"),
                ev.Field("contenders"), SpecTable::Render(c), "must list policy and baseline");
        spec.contenders.push_back(*c.value<std::string>());
      }
      for (const char* needed : {"policy", "baseline"}) {
        Require(std::find(spec.contenders.begin(), spec.contenders.end(), needed) != spec.contenders.end(),
                ev.Field("contenders"), SpecTable::Render(*n),
                std::string("must include ") + needed +
                    " (the trial's policy is judged by its heat load against the baseline's)");
      }
    }
    spec.evaluation_threads = ev.Integer("threads", 0, 1, 256);
    ev.Finish();
  }
  {
    SpecTable th(root.Table("threshold"), source, "threshold");
    spec.threshold_heat_ratio = th.Number("heat_ratio", spec.threshold_heat_ratio, 0.0, 1e6, true);
    spec.threshold_success = th.Number("selection_success", spec.threshold_success, 0.0, 1.0, false);
    th.Finish();
  }
  spec.training_threads = root.Integer("training_threads", 0, 1, 256);

  const bool grid = root.Has("grid"), trials = root.Has("trials");
  Require(!(grid && trials), source + " grid", "(a table)", "give [grid] or [[trials]], not both");
  if (grid) {
    const toml::table* table = root.Table("grid");
    std::vector<std::pair<std::string, const toml::node*>> leaves;
    Flatten(*table, "", &leaves);
    Require(!leaves.empty(), source + " grid", "{}", "must name at least one SECTION.KEY = [values]");
    long combinations = 1;
    std::vector<std::vector<std::string>> values;
    for (const auto& [key, node] : leaves) {
      const std::string field = source + " grid." + key;
      CheckOverrideKey(field, key, SpecTable::Render(*node));
      Require(node->is_array(), field, SpecTable::Render(*node), "must be an array of the values to try");
      const toml::array& array = *node->as_array();
      Require(!array.empty(), field, "[]", "must list at least one value (an empty grid has no trials)");
      std::vector<std::string> texts;
      for (const toml::node& v : array) texts.push_back(TomlText(v));
      Require(combinations <= kMaxConfigurations / static_cast<long>(texts.size()), source + " grid", "(a table)",
              "must have at most 10000 configurations");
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
  } else if (trials) {
    const toml::node* n = root.Get("trials");
    Require(n->is_array_of_tables(), source + " trials", SpecTable::Render(*n),
            "must be an array of tables ([[trials]] sections)");
    const toml::array& list = *n->as_array();
    Require(!list.empty() && static_cast<long>(list.size()) <= kMaxConfigurations, source + " trials", list.size(),
            "must list 1 to 10000 trials");
    std::set<std::string> names;
    for (std::size_t i = 0; i < list.size(); ++i) {
      const std::string prefix = source + " trials[" + std::to_string(i + 1) + "]";
      SweepConfiguration configuration;
      configuration.name = "config" + Pad(static_cast<long>(i) + 1, static_cast<long>(list.size()));
      std::vector<std::pair<std::string, const toml::node*>> leaves;
      Flatten(*list[i].as_table(), "", &leaves);
      for (const auto& [key, node] : leaves) {
        if (key == "name") {
          Require(node->is_string() && SafeName(*node->value<std::string>()), prefix + ".name",
                  SpecTable::Render(*node), "must be 1-64 letters, digits, '_' or '-' (it names directories)");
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
  } else {
    spec.configurations.push_back({"base", {}});
  }
  root.Finish();
  return spec;
}

namespace {

using Clock = std::chrono::steady_clock;

// Lines of the sweep itself on the console (the trials' own output goes to their log.txt).
class Console {
 public:
  explicit Console(std::streambuf* buffer, int rank, int ranks) : out_(buffer), rank_(rank), ranks_(ranks) {}
  void Say(const std::string& line) {
    const std::time_t now = std::time(nullptr);
    std::tm tm{};
    localtime_r(&now, &tm);
    out_ << "[" << std::put_time(&tm, "%H:%M:%S") << "] " << (ranks_ > 1 ? "rank " + std::to_string(rank_) + ": " : "")
         << line << std::endl;
  }

 private:
  std::ostream out_;
  int rank_, ranks_;
};

// While alive: spdlog's default logger and std::cout write to a trial's log file.
class TrialLog {
 public:
  explicit TrialLog(const std::string& path) {
    previous_ = spdlog::default_logger();
    logger_ = spdlog::basic_logger_mt("trial-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++), path);
    logger_->set_pattern("[%H:%M:%S.%e] [%l] %v");
    logger_->set_level(previous_ ? previous_->level() : spdlog::level::info);
    logger_->flush_on(spdlog::level::info);
    spdlog::set_default_logger(logger_);
    file_.open(path, std::ios::app);
    cout_ = std::cout.rdbuf(file_.rdbuf());
  }
  ~TrialLog() {
    std::cout.flush();
    std::cout.rdbuf(cout_);
    if (previous_) spdlog::set_default_logger(previous_);
    spdlog::drop(logger_->name());
  }

 private:
  static inline int counter_ = 0;
  std::shared_ptr<spdlog::logger> previous_, logger_;
  std::ofstream file_;
  std::streambuf* cout_ = nullptr;
};

struct Trial {
  long index = 0;
  const SweepConfiguration* configuration = nullptr;
  std::uint64_t seed = 0;
  std::string Name() const { return configuration->name + "-seed" + std::to_string(seed); }
};

// One trial's outcome (its trial.json, or why it did not finish).
struct TrialOutcome {
  std::string status;  ///< "finished", "failed", "interrupted" or "not_run"
  bool input_error = false;
  std::string error;
  nlohmann::json record;  ///< the trial's numbers when finished
  bool kept = false;      ///< finished by an earlier run of the sweep
};

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream cells_in(line);
    for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    rows.push_back(cells);
  }
  return rows;
}

// The column `name` of a CSV header row (-1 when absent).
long Column(const std::vector<std::string>& header, const std::string& name) {
  const auto it = std::find(header.begin(), header.end(), name);
  return it == header.end() ? -1 : static_cast<long>(it - header.begin());
}

double JsonNumber(const nlohmann::json& j) { return j.is_number() ? j.get<double>() : std::nan(""); }

nlohmann::json NumberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

// The first checkpoint of a run whose selection flights meet the threshold: the nominal
// flight soft and within `heat_ratio` of the baseline's nominal heat load, and at least
// `success` of its selection cases soft. Returns {wall_s, episode} or NaNs.
std::pair<double, double> TimeToThreshold(const std::string& evaluations_csv, const SweepSpec& spec,
                                          double baseline_nominal_heat, double max_vertical_ms,
                                          double max_horizontal_ms) {
  const auto rows = ReadCsv(evaluations_csv);
  if (rows.size() < 2) return {std::nan(""), std::nan("")};
  const auto& h = rows[0];
  const long c_outcome = Column(h, "outcome"), c_v = Column(h, "touchdown_vertical_ms"),
             c_h = Column(h, "touchdown_horizontal_ms"), c_heat = Column(h, "heat_load"),
             c_cases = Column(h, "selection_cases"), c_soft = Column(h, "selection_successes"),
             c_wall = Column(h, "wall_s"), c_episode = Column(h, "episode");
  for (long c : {c_outcome, c_v, c_h, c_heat, c_cases, c_soft, c_wall, c_episode}) {
    if (c < 0) throw InputError(FieldMessage(evaluations_csv, "(header)", "lacks a column the sweep reads"));
  }
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    if (static_cast<long>(row.size()) != static_cast<long>(h.size())) continue;
    const std::string where = evaluations_csv + " row " + std::to_string(r + 1);
    const double v = ParseNumberCell(row[c_v], where), hz = ParseNumberCell(row[c_h], where);
    const double heat = ParseNumberCell(row[c_heat], where);
    const long cases = ParseIntegerCell(row[c_cases], where), soft = ParseIntegerCell(row[c_soft], where);
    const bool nominal_soft = row[c_outcome] == "touchdown" && v <= max_vertical_ms && std::fabs(hz) <= max_horizontal_ms;
    const bool cool = heat <= spec.threshold_heat_ratio * baseline_nominal_heat;
    const bool robust = cases == 0 || static_cast<double>(soft) >= spec.threshold_success * static_cast<double>(cases);
    if (nominal_soft && cool && robust) {
      return {ParseNumberCell(row[c_wall], where), ParseNumberCell(row[c_episode], where)};
    }
  }
  return {std::nan(""), std::nan("")};
}

class Sweep {
 public:
  Sweep(SweepSpec spec, std::string out_dir, const MpiWorld& world)
      : spec_(std::move(spec)), out_(std::move(out_dir)), world_(world),
        console_(std::cout.rdbuf(), world.rank(), world.size()) {
    long index = 0;
    for (const SweepConfiguration& c : spec_.configurations) {
      for (std::uint64_t seed : spec_.seeds) trials_.push_back({index++, &c, seed});
    }
  }

  int Run() {
    const auto start = Clock::now();
    // rank 0 prepares the directory; every rank learns its verdict before any work
    std::string verdict;
    if (world_.root()) {
      try {
        Prepare();
      } catch (const InputError& e) {
        verdict = std::string("2") + e.what();
      } catch (const std::exception& e) {
        verdict = std::string("1") + e.what();
      }
    }
    verdict = world_.Broadcast(verdict);
    if (!verdict.empty()) {
      if (verdict[0] == '2') throw InputError(verdict.substr(1));
      throw std::runtime_error(verdict.substr(1));
    }
    if (world_.root()) {
      console_.Say("sweep " + spec_.source + ": " + std::to_string(spec_.configurations.size()) + " configuration(s) x " +
                   std::to_string(spec_.seeds.size()) + " seed(s) = " + std::to_string(trials_.size()) + " trial(s) on " +
                   std::to_string(world_.size()) + " rank(s), into " + out_);
    }

    // this rank's trials, in turn
    nlohmann::json mine = nlohmann::json::array();
    bool interrupted = false;
    for (const Trial& trial : trials_) {
      if (trial.index % world_.size() != world_.rank()) continue;
      TrialOutcome outcome;
      if (interrupted) {
        outcome.status = "not_run";
      } else {
        outcome = RunTrial(trial);
        interrupted = outcome.status == "interrupted";
      }
      mine.push_back({{"index", trial.index}, {"status", outcome.status}, {"input_error", outcome.input_error},
                      {"error", outcome.error}, {"record", outcome.record}, {"kept", outcome.kept}});
    }
    const std::vector<std::string> parts = world_.Gather(mine.dump());
    std::string code = "0";
    if (world_.root()) code = std::to_string(Finish(parts, std::chrono::duration<double>(Clock::now() - start).count()));
    code = world_.Broadcast(code);
    return std::stoi(code);
  }

 private:
  std::string TrialDir(const Trial& t) const { return out_ + "/trials/" + t.Name(); }

  nlohmann::json Plan() const {
    nlohmann::json configurations = nlohmann::json::array();
    for (const SweepConfiguration& c : spec_.configurations) {
      nlohmann::json overrides = nlohmann::json::array();
      for (const auto& [k, v] : c.overrides) overrides.push_back({k, v});
      configurations.push_back({{"name", c.name}, {"overrides", overrides}});
    }
    return {{"base_config", spec_.base_config},
            {"seeds", spec_.seeds},
            {"configurations", configurations},
            {"budget", {{"episodes", spec_.budget_episodes}, {"wall_s", spec_.budget_wall_s}}},
            {"evaluation",
             {{"cases", spec_.evaluation_cases},
              {"seed", spec_.evaluation_seed},
              {"baseline", spec_.baseline},
              {"policy", spec_.policy},
              {"contenders", spec_.contenders}}},
            {"threshold", {{"heat_ratio", spec_.threshold_heat_ratio}, {"selection_success", spec_.threshold_success}}}};
  }

  // Creates the sweep directory, or checks that it holds this sweep.
  void Prepare() {
    Require(!out_.empty() && out_ != "/" && out_ != ".", "--out", out_, "must name a directory to create or resume");
    std::error_code ec;
    const std::string marker = out_ + "/" + StagedDirectory::Marker("sweep");
    const nlohmann::json plan = Plan();
    if (fs::exists(fs::symlink_status(out_, ec))) {
      Require(fs::is_directory(fs::symlink_status(out_, ec)), "--out", out_, "exists and is not a directory");
      if (fs::exists(marker)) {
        nlohmann::json before;
        try {
          before = nlohmann::json::parse(ReadTextFile(out_ + "/sweep.json", "--out"));
        } catch (const nlohmann::json::exception&) {
          throw InputError(FieldMessage("--out", out_, "holds a sweep whose sweep.json cannot be read"));
        }
        if (before != plan) {
          throw InputError(FieldMessage("--out", out_,
                                        "holds another sweep (its sweep.json differs from " + spec_.source +
                                            "): run that sweep file again to resume it, or choose another --out"));
        }
      } else {
        Require(fs::is_empty(out_, ec), "--out", out_,
                "holds files that no titanrl sweep wrote (no .titanrl-sweep): choose another --out");
      }
    }
    EnsureDirectory(out_ + "/trials", "--out");
    RemoveStaleTemporaries(out_);
    WriteJson(out_ + "/sweep.json", plan);
    WriteTextAtomic(out_ + "/sweep.toml", ReadTextFile(spec_.source, "--spec"));
    WriteTextAtomic(marker, "titanrl sweep\n");
  }

  TrialOutcome RunTrial(const Trial& trial) {
    TrialOutcome outcome;
    const std::string dir = TrialDir(trial), name = trial.Name();
    const std::string record_path = dir + "/trial.json";
    if (fs::exists(record_path)) {
      try {
        outcome.record = nlohmann::json::parse(ReadTextFile(record_path, "trial"));
        outcome.status = "finished";
        outcome.kept = true;
        console_.Say("trial " + name + ": finished earlier, kept");
        return outcome;
      } catch (const std::exception&) {
        // a record that cannot be read is redone
      }
    }
    const auto start = Clock::now();
    std::vector<std::string> overrides;
    for (const auto& [k, v] : trial.configuration->overrides) overrides.push_back(k + "=" + v);
    const std::string label = trial.configuration->OverridesText().empty() ? "base config"
                                                                            : trial.configuration->OverridesText();
    try {
      EnsureDirectory(dir, "trial " + name);
      TrialLog log(dir + "/log.txt");
      // the config first: an invalid override fails the trial before it trains
      Config config = LoadConfig(spec_.base_config, overrides);
      const std::string run_dir = dir + "/run";
      if (!fs::exists(dir + "/trained.json")) {
        TrainFlags train;
        train.config_path = spec_.base_config;
        train.overrides = overrides;
        train.run_dir = run_dir;
        train.seed = static_cast<long>(trial.seed);
        train.episodes = spec_.budget_episodes > 0 ? spec_.budget_episodes : 1000000000L;
        train.budget_s = spec_.budget_wall_s;
        if (spec_.training_threads > 0) train.threads = spec_.training_threads;
        train.resume = fs::exists(run_dir + "/checkpoint.pt");
        train.plot_format = GnuplotAvailable() ? "png" : "none";
        train.progress_line = false;
        {
          ConsoleLine(trial, std::string(train.resume ? "resuming" : "training") + " (" + label + ")");
        }
        bool interrupted = false;
        RunTrain(train, &interrupted);
        if (interrupted) {
          outcome.status = "interrupted";
          ConsoleLine(trial, "interrupted: its checkpoint is kept, the same command resumes it");
          return outcome;
        }
        WriteJson(dir + "/trained.json", {{"trained", true}});
      }
      const nlohmann::json training = nlohmann::json::parse(ReadTextFile(run_dir + "/summary.json", "trial run"))["training"];
      ConsoleLine(trial, "trained " + std::to_string(training["episodes"].get<long>()) + " episodes in " +
                             Fixed(training["wall_time_s"].get<double>(), 1) + " s; evaluating " +
                             std::to_string(spec_.evaluation_cases) + " dispersed cases");

      config.evaluation.episodes = spec_.evaluation_cases;
      config.evaluation.seed = spec_.evaluation_seed;
      config.evaluation.threads = spec_.evaluation_threads > 0 ? spec_.evaluation_threads
                                  : world_.size() > 1     ? 1
                                                          : config.evaluation.threads;
      Validate(config);
      EvaluationRequest request;
      request.config = config;
      request.policy_path = run_dir + (spec_.policy == "best" ? "/best_policy.pt" : "/policy.pt");
      request.baseline_path = spec_.baseline;
      request.nominal = true;
      request.dispersed = spec_.evaluation_cases;
      request.seed = spec_.evaluation_seed;
      request.threads = config.evaluation.threads;
      request.across_ranks = false;
      const auto evaluation_start = Clock::now();
      const EvaluationResult result = RunEvaluation(request);
      ReportContext context;
      context.out_dir = dir + "/evaluation";
      context.policy_path = request.policy_path;
      context.baseline_path = request.baseline_path;
      context.config_source = config.source;
      context.config_toml = ToToml(config);
      context.scenarios = {"nominal", "dispersed"};
      context.dispersed = request.dispersed;
      context.seed = request.seed;
      context.max_vertical_speed_ms = config.evaluation.max_vertical_speed_ms;
      context.max_horizontal_speed_ms = config.evaluation.max_horizontal_speed_ms;
      context.training_metrics_csv = run_dir + "/metrics.csv";
      context.command_line = "titanrl sweep --spec " + spec_.source + " --out " + out_ + " (trial " + name + ")";
      context.plot_format = GnuplotAvailable() ? "png" : "none";
      context.threads = request.threads;
      const nlohmann::json summary = WriteEvaluationReport(context, result);
      const double evaluation_wall_s = std::chrono::duration<double>(Clock::now() - evaluation_start).count();

      outcome.record = Record(trial, training, summary, config, run_dir, evaluation_wall_s);
      outcome.record["trial_wall_s"] = std::chrono::duration<double>(Clock::now() - start).count();
      WriteJson(record_path, outcome.record);
      outcome.status = "finished";
      const nlohmann::json& r = outcome.record;
      ConsoleLine(trial, "done: dispersed success " + Fixed(100.0 * r["dispersed_success"].get<double>(), 1) +
                             " %, nominal " + (r["nominal_soft"].get<bool>() ? "soft" : "hard") + ", heat " +
                             Fixed(JsonNumber(r["nominal_heat_ratio"]), 3) + "x the baseline's" +
                             (r["time_to_threshold_s"].is_number()
                                  ? ", threshold at " + Fixed(r["time_to_threshold_s"].get<double>(), 1) + " s"
                                  : std::string(", threshold not reached")));
    } catch (const InputError& e) {
      outcome.status = "failed";
      outcome.input_error = true;
      outcome.error = e.what();
    } catch (const std::exception& e) {
      outcome.status = "failed";
      outcome.error = e.what();
    }
    if (outcome.status == "failed") ConsoleLine(trial, "failed: " + outcome.error);
    return outcome;
  }

  void ConsoleLine(const Trial& trial, const std::string& text) {
    console_.Say("trial " + trial.Name() + " (" + std::to_string(trial.index + 1) + " of " +
                 std::to_string(trials_.size()) + "): " + text);
  }

  nlohmann::json Record(const Trial& trial, const nlohmann::json& training, const nlohmann::json& summary,
                        const Config& config, const std::string& run_dir, double evaluation_wall_s) const {
    const nlohmann::json& agg = summary["aggregates"];
    const nlohmann::json& np = agg["nominal"]["policy"];
    const nlohmann::json& nb = agg["nominal"]["baseline"];
    const nlohmann::json& dp = agg["dispersed"]["policy"];
    const nlohmann::json& db = agg["dispersed"]["baseline"];
    const double nominal_heat = Statistic(np["metrics"]["heat_load"], "mean");
    const double baseline_heat = Statistic(nb["metrics"]["heat_load"], "mean");
    const double dispersed_heat = Statistic(dp["metrics"]["heat_load"], "mean");
    const double baseline_dispersed_heat = Statistic(db["metrics"]["heat_load"], "mean");
    const auto [threshold_s, threshold_episode] =
        TimeToThreshold(run_dir + "/evaluations.csv", spec_, baseline_heat, config.evaluation.max_vertical_speed_ms,
                        config.evaluation.max_horizontal_speed_ms);
    const long cases = dp["flights"].get<long>();
    const long soft = static_cast<long>(std::llround(dp["success_rate"].get<double>() * cases));
    const auto [low, high] = WilsonInterval(soft, cases);
    return {{"configuration", trial.configuration->name},
            {"overrides", trial.configuration->OverridesText()},
            {"seed", trial.seed},
            {"status", "finished"},
            {"episodes", training["episodes"]},
            {"environment_steps", training["environment_steps"]},
            {"gradient_updates", training["gradient_updates"]},
            {"training_wall_s", training["wall_time_s"]},
            {"stop_reason", training["stop_reason"]},
            {"time_to_threshold_s", NumberOrNull(threshold_s)},
            {"threshold_episode", NumberOrNull(threshold_episode)},
            {"policy", spec_.policy == "best" ? "best_policy.pt" : "policy.pt"},
            {"policy_episode", spec_.policy == "best" ? training["best_policy_episode"] : training["episodes"]},
            {"nominal_soft", np["success_rate"].get<double>() > 0.5},
            {"nominal_touchdown_vertical_ms", NumberOrNull(Statistic(np["metrics"]["touchdown_vertical_ms"], "mean"))},
            {"nominal_touchdown_horizontal_ms", NumberOrNull(Statistic(np["metrics"]["touchdown_horizontal_ms"], "mean"))},
            {"nominal_heat_load", NumberOrNull(nominal_heat)},
            {"nominal_heat_ratio", NumberOrNull(nominal_heat / baseline_heat)},
            {"dispersed_cases", cases},
            {"dispersed_success", dp["success_rate"]},
            {"dispersed_success_ci95_low", low},
            {"dispersed_success_ci95_high", high},
            {"dispersed_touchdown_vertical_ms_mean", NumberOrNull(Statistic(dp["metrics"]["touchdown_vertical_ms"], "mean"))},
            {"dispersed_touchdown_vertical_ms_p95", NumberOrNull(Statistic(dp["metrics"]["touchdown_vertical_ms"], "p95"))},
            {"dispersed_touchdown_horizontal_ms_mean",
             NumberOrNull(Statistic(dp["metrics"]["touchdown_horizontal_ms"], "mean"))},
            {"dispersed_touchdown_horizontal_ms_p95", NumberOrNull(Statistic(dp["metrics"]["touchdown_horizontal_ms"], "p95"))},
            {"dispersed_heat_ratio", NumberOrNull(dispersed_heat / baseline_dispersed_heat)},
            {"baseline_dispersed_success", db["success_rate"]},
            {"evaluation_wall_s", evaluation_wall_s},
            {"run_dir", fs::relative(run_dir, out_).string()}};
  }

  int Finish(const std::vector<std::string>& parts, double wall_s);
  void WriteReport(const std::vector<nlohmann::json>& records, double wall_s);

  SweepSpec spec_;
  std::string out_;
  const MpiWorld& world_;
  Console console_;
  std::vector<Trial> trials_;
};

// The trials.csv columns, in order (every trial's record has them).
const std::vector<std::string>& TrialColumns() {
  static const std::vector<std::string> columns{
      "configuration", "overrides", "seed", "status", "error", "episodes", "environment_steps", "gradient_updates",
      "training_wall_s", "stop_reason", "time_to_threshold_s", "threshold_episode", "policy", "policy_episode",
      "nominal_soft", "nominal_touchdown_vertical_ms", "nominal_touchdown_horizontal_ms", "nominal_heat_load",
      "nominal_heat_ratio", "dispersed_cases", "dispersed_success", "dispersed_success_ci95_low",
      "dispersed_success_ci95_high", "dispersed_touchdown_vertical_ms_mean", "dispersed_touchdown_vertical_ms_p95",
      "dispersed_touchdown_horizontal_ms_mean", "dispersed_touchdown_horizontal_ms_p95", "dispersed_heat_ratio",
      "baseline_dispersed_success", "evaluation_wall_s", "trial_wall_s", "run_dir"};
  return columns;
}

// The summary.csv metrics: statistics over a configuration's finished seeds.
const std::vector<std::string>& SummaryMetrics() {
  static const std::vector<std::string> metrics{
      "dispersed_success", "nominal_heat_ratio", "dispersed_heat_ratio", "time_to_threshold_s", "training_wall_s",
      "episodes", "nominal_touchdown_vertical_ms", "nominal_touchdown_horizontal_ms",
      "dispersed_touchdown_vertical_ms_p95", "dispersed_touchdown_horizontal_ms_p95"};
  return metrics;
}

std::string CsvCell(const nlohmann::json& value) {
  std::string text;
  if (value.is_null()) return "";
  if (value.is_string()) {
    text = value.get<std::string>();
  } else if (value.is_boolean()) {
    text = value.get<bool>() ? "true" : "false";
  } else if (value.is_number_float()) {
    std::ostringstream out;
    out << std::setprecision(10) << value.get<double>();
    text = out.str();
  } else {
    text = value.dump();
  }
  if (text.find_first_of(",\"\n\r") != std::string::npos) {
    std::string quoted = "\"";
    for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
    return quoted + "\"";
  }
  return text;
}

struct Stats {
  long n = 0;
  double mean = std::nan(""), std = std::nan(""), min = std::nan(""), max = std::nan("");
};

Stats StatsOf(const std::vector<double>& values) {
  Stats s;
  std::vector<double> v;
  for (double x : values) {
    if (std::isfinite(x)) v.push_back(x);
  }
  s.n = static_cast<long>(v.size());
  if (v.empty()) return s;
  double sum = 0.0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  if (v.size() > 1) {
    double sq = 0.0;
    for (double x : v) sq += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(sq / (v.size() - 1));
  }
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  return s;
}

int Sweep::Finish(const std::vector<std::string>& parts, double wall_s) {
  std::vector<TrialOutcome> outcomes(trials_.size());
  for (const std::string& part : parts) {
    for (const nlohmann::json& o : nlohmann::json::parse(part)) {
      TrialOutcome& t = outcomes.at(o["index"].get<std::size_t>());
      t.status = o["status"].get<std::string>();
      t.input_error = o["input_error"].get<bool>();
      t.error = o["error"].get<std::string>();
      t.record = o["record"];
      t.kept = o["kept"].get<bool>();
    }
  }
  // trials.csv: every trial, finished or not
  std::ostringstream csv;
  for (std::size_t c = 0; c < TrialColumns().size(); ++c) csv << (c ? "," : "") << TrialColumns()[c];
  csv << "\n";
  std::vector<nlohmann::json> records;
  long finished = 0, kept = 0, failed = 0, unfinished = 0;
  bool only_input_errors = true;
  std::vector<std::string> failures;
  for (std::size_t i = 0; i < trials_.size(); ++i) {
    const Trial& trial = trials_[i];
    const TrialOutcome& o = outcomes[i];
    nlohmann::json row = o.status == "finished" ? o.record : nlohmann::json::object();
    if (o.status != "finished") {
      row["configuration"] = trial.configuration->name;
      row["overrides"] = trial.configuration->OverridesText();
      row["seed"] = trial.seed;
      row["status"] = o.status.empty() ? "not_run" : o.status;
      row["error"] = o.error;
    }
    for (std::size_t c = 0; c < TrialColumns().size(); ++c) {
      const std::string& key = TrialColumns()[c];
      csv << (c ? "," : "") << (row.contains(key) ? CsvCell(row[key]) : "");
    }
    csv << "\n";
    if (o.status == "finished") {
      ++finished;
      kept += o.kept ? 1 : 0;
      records.push_back(o.record);
    } else if (o.status == "failed") {
      ++failed;
      only_input_errors &= o.input_error;
      failures.push_back("trial " + trial.Name() + " (" +
                         (trial.configuration->OverridesText().empty() ? "base config"
                                                                       : trial.configuration->OverridesText()) +
                         "): " + o.error);
    } else {
      ++unfinished;
    }
  }
  WriteTextAtomic(out_ + "/trials.csv", csv.str());
  console_.Say(std::to_string(finished) + " of " + std::to_string(trials_.size()) + " trial(s) finished (" +
               std::to_string(kept) + " kept from an earlier run), " + std::to_string(failed) + " failed, " +
               std::to_string(unfinished) + " unfinished; wrote " + out_ + "/trials.csv");
  if (failed > 0 || unfinished > 0) {
    for (const std::string& f : failures) std::cerr << "titanrl: error: " << f << "\n";
    if (unfinished > 0) {
      std::cerr << "titanrl: sweep interrupted: " << unfinished
                << " trial(s) unfinished; the same command resumes them from their checkpoints\n";
    }
    std::cerr << "titanrl: summary.csv and report.html are written once every trial has finished\n";
    if (unfinished > 0) return 130;
    return only_input_errors ? 2 : 1;
  }
  WriteReport(records, wall_s);
  console_.Say("wrote " + out_ + "/{trials.csv,summary.csv,report.html}");
  return 0;
}

void Sweep::WriteReport(const std::vector<nlohmann::json>& records, double wall_s) {
  // summary.csv: per configuration, statistics over its seeds
  struct ConfigurationStats {
    const SweepConfiguration* configuration;
    std::vector<const nlohmann::json*> trials;
    std::map<std::string, Stats> stats;
    long reached = 0, nominal_soft = 0;
  };
  std::vector<ConfigurationStats> per;
  for (const SweepConfiguration& c : spec_.configurations) {
    ConfigurationStats s{&c, {}, {}, 0, 0};
    for (const nlohmann::json& r : records) {
      if (r["configuration"] == c.name) s.trials.push_back(&r);
    }
    for (const std::string& m : SummaryMetrics()) {
      std::vector<double> values;
      for (const nlohmann::json* r : s.trials) values.push_back(JsonNumber((*r)[m]));
      s.stats[m] = StatsOf(values);
    }
    for (const nlohmann::json* r : s.trials) {
      s.reached += (*r)["time_to_threshold_s"].is_number() ? 1 : 0;
      s.nominal_soft += (*r)["nominal_soft"].get<bool>() ? 1 : 0;
    }
    per.push_back(s);
  }
  auto num = [](double v) {
    if (!std::isfinite(v)) return std::string();
    std::ostringstream out;
    out << std::setprecision(8) << v;
    return out.str();
  };
  std::ostringstream csv;
  csv << "configuration,overrides,seeds,nominal_soft,threshold_reached";
  for (const std::string& m : SummaryMetrics()) csv << "," << m << "_mean," << m << "_std," << m << "_min," << m << "_max";
  csv << "\n";
  for (const ConfigurationStats& s : per) {
    csv << s.configuration->name << "," << CsvCell(s.configuration->OverridesText()) << "," << s.trials.size() << ","
        << s.nominal_soft << "," << s.reached;
    for (const std::string& m : SummaryMetrics()) {
      const Stats& st = s.stats.at(m);
      csv << "," << num(st.mean) << "," << num(st.std) << "," << num(st.min) << "," << num(st.max);
    }
    csv << "\n";
  }

  // the best configuration: the highest mean dispersed success, then the lowest heat ratio
  const ConfigurationStats* best = &per.front();
  for (const ConfigurationStats& s : per) {
    const double a = s.stats.at("dispersed_success").mean, b = best->stats.at("dispersed_success").mean;
    const double ha = s.stats.at("nominal_heat_ratio").mean, hb = best->stats.at("nominal_heat_ratio").mean;
    if (a > b + 1e-12 || (std::fabs(a - b) <= 1e-12 && ha < hb)) best = &s;
  }

  // figures: success against heat ratio, and the learning curves of every trial
  std::vector<std::pair<std::string, std::string>> images;  // caption, base64 PNG
  if (GnuplotAvailable()) {
    Figure scatter;
    scatter.width_px = 1000;
    scatter.height_px = 650;
    PlotPanel panel;
    panel.title = "Dispersed success against nominal heat load (one point per seed)";
    panel.x_label = "nominal heat load / the optimal baseline's";
    panel.y_label = "soft landings of the dispersed cases, %";
    Figure curves;
    curves.width_px = 1000;
    curves.height_px = 650;
    PlotPanel learning;
    learning.title = "Learning curves: average episode reward of every seed";
    learning.x_label = "episode";
    learning.y_label = "average reward";
    int colour = 1;
    for (const ConfigurationStats& s : per) {
      PlotSeries points;
      points.title = s.configuration->name;
      points.style = "points pt 7 ps 1.6 lc " + std::to_string(colour);
      bool first = true;
      for (const nlohmann::json* r : s.trials) {
        const double x = JsonNumber((*r)["nominal_heat_ratio"]);
        if (std::isfinite(x)) {
          points.x.push_back(x);
          points.y.push_back(100.0 * JsonNumber((*r)["dispersed_success"]));
        }
        const auto rows = ReadCsv(out_ + "/" + (*r)["run_dir"].get<std::string>() + "/metrics.csv");
        if (rows.size() < 2) continue;
        const long ce = Column(rows[0], "episode"), ca = Column(rows[0], "average_reward");
        if (ce < 0 || ca < 0) continue;
        PlotSeries curve;
        curve.title = first ? s.configuration->name : "";
        curve.style = "lines lw 1.5 lc " + std::to_string(colour);
        for (std::size_t k = 1; k < rows.size(); ++k) {
          if (rows[k].size() != rows[0].size()) continue;
          try {
            curve.x.push_back(ParseNumberCell(rows[k][ce], "metrics.csv"));
            curve.y.push_back(ParseNumberCell(rows[k][ca], "metrics.csv"));
          } catch (const InputError&) {
            curve.x.resize(curve.y.size());
          }
        }
        learning.series.push_back(curve);
        first = false;
      }
      panel.series.push_back(points);
      ++colour;
    }
    scatter.panels.push_back(panel);
    curves.panels.push_back(learning);
    for (const auto& [figure, caption] :
         {std::pair<const Figure*, std::string>{&scatter,
                                                "Each point is one seed's policy on the trial's evaluation: "
                                                "right is hotter, up is more robust."},
          {&curves, "Average episode reward against episode, every seed of every configuration (colour: "
                    "configuration)."}}) {
      const std::string path = TemporarySibling(out_ + "/.titanrl-plot") + ".png";
      try {
        WriteFigure(path, *figure);
        images.push_back({caption, Base64(ReadTextFile(path, "plot"))});
      } catch (const std::exception& e) {
        spdlog::warn("sweep report: a figure failed ({})", e.what());
      }
      std::error_code ec;
      fs::remove(path, ec);
    }
  }

  auto pct = [](double v) { return std::isfinite(v) ? Fixed(100.0 * v, 1) + " %" : std::string("n/a"); };
  auto fixed = [](double v, int digits) { return std::isfinite(v) ? Fixed(v, digits) : std::string("n/a"); };
  auto spread = [&](const Stats& st, const std::function<std::string(double)>& f) {
    if (st.n == 0) return std::string("n/a");
    std::string text = f(st.mean);
    if (st.n > 1) text += " &plusmn; " + f(st.std) + " (" + f(st.min) + " to " + f(st.max) + ")";
    return text;
  };
  auto pct_plain = [](double v) { return Fixed(100.0 * v, 1); };
  auto ratio = [](double v) { return Fixed(v, 3); };
  auto seconds = [](double v) { return Fixed(v, 0); };

  std::ostringstream html;
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>titanrl sweep report</title>"
       << "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}"
       << "table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:4px 8px;text-align:right}"
       << "th:first-child,td:first-child,td:nth-child(2){text-align:left}th{background:#f0f0f0}"
       << "img{max-width:100%;border:1px solid #ddd}figcaption{font-style:italic;margin-bottom:2em}"
       << "pre{background:#f6f6f6;padding:1em;overflow-x:auto}code{background:#f3f3f3}</style></head><body>\n"
       << "<h1>titanrl sweep report</h1>\n<p>Sweep <code>" << Html(spec_.source) << "</code> on <code>"
       << Html(spec_.base_config) << "</code>: " << spec_.configurations.size() << " configuration(s) x "
       << spec_.seeds.size() << " seed(s); training budget "
       << (spec_.budget_episodes > 0 ? std::to_string(spec_.budget_episodes) + " episodes" : std::string())
       << (spec_.budget_episodes > 0 && spec_.budget_wall_s > 0 ? " or " : "")
       << (spec_.budget_wall_s > 0 ? Fixed(spec_.budget_wall_s, 0) + " s" : std::string()) << " per trial; each "
       << "trial's " << (spec_.policy == "best" ? "best_policy.pt (the training's selection)" : "final policy.pt")
       << " flies the nominal case and " << spec_.evaluation_cases << " dispersed cases (evaluation seed "
       << spec_.evaluation_seed << ") beside the optimal-control baseline <code>" << Html(spec_.baseline)
       << "</code>; a landing is soft within the config's evaluation.max_vertical_speed_ms and "
       << "max_horizontal_speed_ms. Time to threshold: the training time of the "
       << "first checkpoint whose nominal flight landed softly within " << Fixed(spec_.threshold_heat_ratio, 2)
       << "x the baseline's nominal heat load and whose selection cases (the training's own stream, not these) "
       << "landed softly in at least " << Fixed(100.0 * spec_.threshold_success, 0) << " %. Wall time of this run: "
       << Fixed(wall_s, 0) << " s on " << world_.size() << " MPI rank(s).</p>\n";
  html << "<h2>Best configuration: " << Html(best->configuration->name) << "</h2>\n<p>"
       << (best->configuration->OverridesText().empty() ? "the base config"
                                                        : "<code>" + Html(best->configuration->OverridesText()) + "</code>")
       << ": the highest mean dispersed success (ties: the lower heat ratio).</p>\n<table><tr><th>seed</th>"
       << "<th>dispersed success (95 % CI)</th><th>nominal</th><th>nominal heat / baseline</th>"
       << "<th>time to threshold, s</th><th>training, s</th><th>episodes</th><th>policy</th></tr>\n";
  for (const nlohmann::json* r : best->trials) {
    html << "<tr><td>" << (*r)["seed"].get<std::uint64_t>() << "</td><td>" << pct(JsonNumber((*r)["dispersed_success"]))
         << " (" << pct(JsonNumber((*r)["dispersed_success_ci95_low"])) << " to "
         << pct(JsonNumber((*r)["dispersed_success_ci95_high"])) << ")</td><td>"
         << ((*r)["nominal_soft"].get<bool>() ? "soft" : "hard") << " ("
         << fixed(JsonNumber((*r)["nominal_touchdown_vertical_ms"]), 3) << " / "
         << fixed(JsonNumber((*r)["nominal_touchdown_horizontal_ms"]), 3) << " m/s)</td><td>"
         << fixed(JsonNumber((*r)["nominal_heat_ratio"]), 3) << "</td><td>"
         << ((*r)["time_to_threshold_s"].is_number() ? Fixed((*r)["time_to_threshold_s"].get<double>(), 0)
                                                     : std::string("not reached"))
         << "</td><td>" << fixed(JsonNumber((*r)["training_wall_s"]), 0) << "</td><td>" << (*r)["episodes"].dump()
         << "</td><td>" << Html((*r)["run_dir"].get<std::string>()) << "/" << Html((*r)["policy"].get<std::string>())
         << " (episode " << (*r)["policy_episode"].dump() << ")</td></tr>\n";
  }
  html << "</table>\n";
  for (const auto& [caption, data] : images) {
    html << "<figure><img alt=\"" << Html(caption) << "\" src=\"data:image/png;base64," << data
         << "\"><figcaption>" << Html(caption) << "</figcaption></figure>\n";
  }
  if (images.empty()) html << "<p>No figures: gnuplot is not installed.</p>\n";
  html << "<h2>Configurations</h2>\n<p>Mean &plusmn; standard deviation (min to max) over the seeds.</p>\n"
       << "<table><tr><th>configuration</th><th>overrides</th><th>seeds</th><th>dispersed success, %</th>"
       << "<th>nominal soft</th><th>nominal heat / baseline</th><th>dispersed heat / baseline</th>"
       << "<th>threshold reached</th><th>time to threshold, s</th><th>training, s</th></tr>\n";
  for (const ConfigurationStats& s : per) {
    html << "<tr><td>" << Html(s.configuration->name) << "</td><td>"
         << Html(s.configuration->OverridesText().empty() ? "(base config)" : s.configuration->OverridesText())
         << "</td><td>" << s.trials.size() << "</td><td>" << spread(s.stats.at("dispersed_success"), pct_plain)
         << "</td><td>" << s.nominal_soft << " of " << s.trials.size() << "</td><td>"
         << spread(s.stats.at("nominal_heat_ratio"), ratio) << "</td><td>"
         << spread(s.stats.at("dispersed_heat_ratio"), ratio) << "</td><td>" << s.reached << " of "
         << s.trials.size() << "</td><td>" << spread(s.stats.at("time_to_threshold_s"), seconds) << "</td><td>"
         << spread(s.stats.at("training_wall_s"), seconds) << "</td></tr>\n";
  }
  html << "</table>\n<h2>Trials</h2>\n<table><tr><th>configuration</th><th>seed</th><th>episodes</th>"
       << "<th>dispersed success</th><th>nominal down / along, m/s</th><th>nominal heat / baseline</th>"
       << "<th>dispersed p95 down / along, m/s</th><th>time to threshold, s</th><th>upd/s</th><th>steps/s</th></tr>\n";
  for (const nlohmann::json& r : records) {
    const double train_s = JsonNumber(r["training_wall_s"]);
    html << "<tr><td>" << Html(r["configuration"].get<std::string>()) << "</td><td>" << r["seed"].dump()
         << "</td><td>" << r["episodes"].dump() << "</td><td>" << pct(JsonNumber(r["dispersed_success"]))
         << "</td><td>" << fixed(JsonNumber(r["nominal_touchdown_vertical_ms"]), 3) << " / "
         << fixed(JsonNumber(r["nominal_touchdown_horizontal_ms"]), 3) << "</td><td>"
         << fixed(JsonNumber(r["nominal_heat_ratio"]), 3) << "</td><td>"
         << fixed(JsonNumber(r["dispersed_touchdown_vertical_ms_p95"]), 3) << " / "
         << fixed(JsonNumber(r["dispersed_touchdown_horizontal_ms_p95"]), 3) << "</td><td>"
         << (r["time_to_threshold_s"].is_number() ? Fixed(r["time_to_threshold_s"].get<double>(), 0)
                                                  : std::string("not reached"))
         << "</td><td>" << fixed(JsonNumber(r["gradient_updates"]) / train_s, 0) << "</td><td>"
         << fixed(JsonNumber(r["environment_steps"]) / train_s, 0) << "</td></tr>\n";
  }
  html << "</table>\n<p>Every trial's numbers are in trials.csv, the statistics in summary.csv; each trial's run "
       << "directory, evaluation report and log are under trials/.</p>\n<details><summary>Sweep file</summary><pre>"
       << Html(ReadTextFile(out_ + "/sweep.toml", "sweep file")) << "</pre></details>\n</body></html>\n";
  WriteTextAtomic(out_ + "/summary.csv", csv.str());
  WriteTextAtomic(out_ + "/report.html", html.str());
}

}  // namespace

CLI::App* AddSweepCommand(CLI::App& app, SweepFlags& f) {
  CLI::App* cmd = app.add_subcommand(
      "sweep", "Train and evaluate every configuration x seed of a sweep file (trials spread over MPI ranks); "
               "run again to resume");
  cmd->add_option("--spec", f.spec_path, "sweep file (TOML; see docs/sweeps.md)")->required();
  cmd->add_option("--out", f.out_dir, "sweep directory: trials/, trials.csv, summary.csv, report.html")->required();
  return cmd;
}

int RunSweep(const SweepFlags& f) {
  const MpiWorld& world = MpiWorld::Get();
  SweepSpec spec = ParseSweepSpec(ReadTextFile(f.spec_path, "--spec"), f.spec_path);
  // the base config must read before any work (the overrides are read by each trial)
  std::error_code ec;
  Require(fs::is_regular_file(spec.base_config, ec), f.spec_path + " config", spec.base_config,
          "no such file (paths are relative to the working directory)");
  LoadConfig(spec.base_config);
  Require(fs::is_regular_file(spec.baseline, ec), f.spec_path + " evaluation.baseline", spec.baseline,
          "no such file (paths are relative to the working directory)");
  ReadSolutionJson(spec.baseline, f.spec_path + " evaluation.baseline");
  Sweep sweep(std::move(spec), f.out_dir, world);
  return sweep.Run();
}

}  // namespace titanrl
