#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rl/agent_archive.h"
#include "rl/tensor_rows.h"
#include "rl/trainer.h"
#include "rl/training_curve.h"
#include "util/error.h"
#include "util/files.h"
#include "util/hash.h"
#include "util/parse.h"
#include "util/plot.h"
#include "util/zip_archive.h"

namespace titanrl {

namespace {

constexpr std::int64_t kCheckpointFormat = 1;

// Keys that may change between a run and its resumption: they decide when to stop, how often
// to save and how the work is spread, not what is learned. The [evaluation] dispersion ranges
// are what dispersed training and checkpoint selection draw from, so they stay.
bool ResumableChange(const std::string& key) {
  for (const char* free : {"simulation.", "optimal_control."}) {
    if (key.rfind(free, 0) == 0) return true;
  }
  return key == "training.max_episodes" || key == "training.wall_budget_s" ||
         key == "training.stop_on_average_reward" || key == "training.stop_average_reward" ||
         key == "training.checkpoint_every" || key == "training.threads" ||
         key == "training.mode" || key == "training.keep_best_policies" ||
         key == "evaluation.episodes" || key == "evaluation.seed" || key == "evaluation.threads";
}

std::map<std::string, std::string> TomlLines(const std::string& text) {
  std::map<std::string, std::string> out;
  std::istringstream in(text);
  std::string line, section;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (line[0] == '[') {
      section = line.substr(1, line.find(']') - 1);
      continue;
    }
    const auto eq = line.find(" = ");
    if (eq == std::string::npos) continue;
    out[(section.empty() ? "" : section + ".") + line.substr(0, eq)] = line.substr(eq + 3);
  }
  return out;
}

}  // namespace

std::string Trainer::PolicyMetadata() const {
  const BoxSpec& spec = envs_[0]->action_spec();
  nlohmann::json actions = nlohmann::json::array();
  const char* names[] = {"alpha_rad", "thrust_n"};
  for (std::size_t i = 0; i < spec.size(); ++i) {
    actions.push_back({{"name", names[i]}, {"low", spec.low[i]}, {"high", spec.high[i]}});
  }
  const LanderEnvOptions& e = setup_.environment;
  nlohmann::json j = {
      {"format", "titanrl-policy"},
      {"format_version", 1},
      {"observation",
       {{"names", ObservationNames(e.observations)},
        {"dtype", "float32 or float64"},
        {"shape", {-1, observations_}}}},
      {"algorithm", ToString(setup_.ddpg.algorithm)},
      {"actions", actions},
      {"action_set", ToString(e.actions)},
      {"fixed_thrust_n", e.bounds.fixed_thrust_n},
      {"control_interval",
       {{"interval_s", e.interval_s},
        {"shrink_below_km", e.shrink_below_km},
        {"min_interval_s", e.min_interval_s},
        {"grow_above_km", e.grow_above_km},
        {"max_interval_s", e.max_interval_s}}},
      {"config_hash", Hex(Fnv1a(setup_.config_toml))},
      {"config_source", setup_.config_source},
      {"config_toml", setup_.config_toml},
      {"episode", episodes_},
      {"training_step", total_steps_},
      {"gradient_updates", total_updates_.load()},
      {"seed", setup_.training.seed},
  };
  return j.dump();
}

void Trainer::ExportPolicy(const std::string& path) {
  titanrl::ExportPolicy(agent_->policy(), path, PolicyMetadata());
}

void Trainer::SaveCheckpoint(bool periodic) {
  if (evaluated_updates_ != total_updates_) {
    // the deterministic policy on the nominal start (and the selection cases): the best one
    // is kept as best_policy.pt. The concurrent mode flies a copy while the learner goes on.
    long updates = total_updates_;
    if (learner_ && agent_->actor_average) {
      std::lock_guard<std::mutex> lock(learner_->agent_mutex);
      HardUpdate(*selection_actor_, *agent_->actor_average);
      updates = total_updates_;
    } else if (learner_) {
      std::lock_guard<std::mutex> lock(learner_->acting_mutex);
      torch::NoGradGuard no_grad;
      selection_flat_.copy_(acting_flat_);
      updates = total_updates_;
    }
    Actor& evaluated = learner_ ? selection_actor_ : agent_->policy();
    const SelectionResult e = EvaluateForSelection(evaluated);
    last_selection_ = e;
    const RolloutResult& r = e.nominal;
    evaluated_updates_ = updates;
    const std::string path = setup_.run_dir + "/evaluations.csv";
    const bool fresh = !std::filesystem::exists(path);
    std::ofstream out(path, std::ios::app);
    if (fresh) {
      out << "episode,total_steps,episode_return,outcome,touchdown_vertical_ms,touchdown_"
             "horizontal_ms,"
             "flight_time_s,heat_load,selection_cases,selection_successes,selection_mean_return,"
             "selection_mean_heat_load,tiebreak_cases,tiebreak_successes,score,wall_s\n";
    }
    out << std::setprecision(10) << episodes_ << ',' << total_steps_ << ',' << r.reward << ','
        << ToString(r.end) << ',' << r.touchdown_vertical_ms << ',' << r.touchdown_horizontal_ms
        << ',' << r.flight_time_s << ',' << r.heat_load << ',' << e.cases << ',' << e.successes
        << ',' << e.mean_return << ',' << e.mean_heat_load << ',' << e.tiebreak_cases << ','
        << e.tiebreak_successes << ',' << e.score << ',' << wall_s() << '\n';
    out.flush();
    if (!out) throw std::runtime_error("write to " + path + " failed");
    const bool best = e.score > best_return_;
    if (best) {
      best_return_ = e.score;
      best_episode_ = episodes_;
      titanrl::ExportPolicy(evaluated, best_policy_path(), PolicyMetadata());
      if (setup_.training.keep_best_policies) {
        titanrl::ExportPolicy(
            evaluated, setup_.run_dir + "/best_policy_episode" + std::to_string(episodes_) + ".pt",
            PolicyMetadata());
      }
    }
    KeepOrRevert(best, e.score);
    if (periodic) FlyExpertLabels();
  }
  std::unique_lock<std::mutex> agent_lock;
  if (learner_) agent_lock = std::unique_lock<std::mutex>(learner_->agent_mutex);
  torch::serialize::OutputArchive a;
  a.write("format", torch::tensor({kCheckpointFormat}, torch::kLong));
  a.write("config_toml", c10::IValue(setup_.config_toml));
  WriteAgent(a, *agent_);
  replay_->Save(a);
  const std::size_t na = noise_[0].state.size();
  std::vector<double> noise_state, noise_sigma;
  for (const auto& n : noise_) {
    noise_state.insert(noise_state.end(), n.state.begin(), n.state.end());
    noise_sigma.push_back(n.sigma);
  }
  a.write("noise.state",
          torch::tensor(noise_state, torch::kFloat64).reshape({-1, static_cast<long>(na)}));
  a.write("noise.sigma", torch::tensor(noise_sigma, torch::kFloat64));
  std::ostringstream rng;
  rng << rng_;
  a.write("rng.mt19937_64", c10::IValue(rng.str()));
  std::ostringstream case_rng;
  case_rng << case_rng_;
  a.write("rng.cases", c10::IValue(case_rng.str()));
  a.write("rng.sample_generator", sample_generator_.get_state());
  a.write("counters",
          torch::tensor({episodes_, total_steps_, total_updates_.load()}, torch::kLong));
  double credit = update_credit_;
  if (learner_) {
    std::lock_guard<std::mutex> lock(learner_->mutex);
    credit = update_credit_;
  }
  a.write("counters.update_credit", torch::tensor({credit}, torch::kFloat64));
  a.write("counters.wall_s", torch::tensor({wall_s()}, torch::kFloat64));
  std::vector<double> rewards;
  for (const auto& m : history_) rewards.push_back(m.reward);
  a.write("history.reward", torch::tensor(rewards, torch::kFloat64));
  std::ostringstream metrics;
  for (const auto& m : history_) metrics << MetricsCsvRow(m) << '\n';
  a.write("history.metrics_csv", c10::IValue(metrics.str()));
  a.write("best.return", torch::tensor({best_return_}, torch::kFloat64));
  a.write("best.episode", torch::tensor({best_episode_, evaluated_updates_}, torch::kLong));
  WriteSnapshots(a);
  WriteExpertLabels(a);

  // a stream that never fails towards libtorch's writer (which throws from its destructor when
  // its stream fails); a failed write is reported once the archive is complete
  ReplaceAtomically(checkpoint_path(), [&](const std::string& tmp) {
    WriteGuarded(tmp, [&](std::ostream& out) { a.save_to(out); });
  });
  ExportPolicy(policy_path());
  WriteTrainingCurve();
}

namespace {

torch::serialize::InputArchive OpenCheckpoint(const std::string& path) {
  if (!std::filesystem::exists(path)) {
    throw InputError(path + ": no checkpoint to resume from (run without --resume first)");
  }
  try {
    VerifyZipArchive(path);
  } catch (const std::exception& e) {
    throw InputError(path + ": not a readable titanrl checkpoint (corrupt or truncated file: " +
                     std::string(e.what()) + ")");
  }
  torch::serialize::InputArchive a;
  try {
    a.load_from(path);
  } catch (const c10::Error& e) {
    throw InputError(path + ": not a readable titanrl checkpoint (corrupt or truncated file)");
  }
  torch::Tensor format;
  if (!a.try_read("format", format) || format.numel() != 1 ||
      format.item<std::int64_t>() != kCheckpointFormat) {
    throw InputError(path + ": not a titanrl checkpoint of format " +
                     std::to_string(kCheckpointFormat));
  }
  return a;
}

// The metrics rows of a checkpoint (the rows up to it are the run's history; later rows,
// written after the checkpoint by a run that was then killed, are not in it); *text is
// metrics.csv as it stood at the checkpoint.
std::vector<EpisodeMetrics> ParseHistory(const std::string& metrics_csv, const std::string& path,
                                         std::string* text) {
  std::vector<EpisodeMetrics> history;
  std::istringstream in(metrics_csv);
  std::string line;
  *text = MetricsCsvHeader() + "\n";
  while (std::getline(in, line)) {
    *text += line + "\n";
    std::istringstream row(line);
    EpisodeMetrics m;
    std::string cell;
    std::vector<std::string> cells;
    while (std::getline(row, cell, ',')) cells.push_back(cell);
    const std::string where =
        path + " history.metrics_csv row " + std::to_string(history.size() + 1);
    Require(cells.size() >= 8, where, line, "must have at least 8 columns");
    m.episode = ParseIntegerCell(cells[0], where + " episode");
    m.steps = ParseIntegerCell(cells[1], where + " steps");
    m.total_steps = ParseIntegerCell(cells[2], where + " total_steps");
    m.total_updates = ParseIntegerCell(cells[3], where + " total_updates");
    m.reward = ParseNumberCell(cells[4], where + " reward");
    m.average_reward = ParseNumberCell(cells[5], where + " average_reward");
    m.q0 = ParseNumberCell(cells[6], where + " q0");
    m.outcome = cells.at(7);
    history.push_back(m);
  }
  return history;
}

// Drops the rows of evaluations.csv after episode `episodes` (written after the checkpoint).
void DropEvaluationsAfter(const std::string& evaluations, long episodes) {
  if (std::filesystem::exists(evaluations)) {
    std::ifstream in_eval(evaluations);
    std::string kept, row;
    if (std::getline(in_eval, row)) kept = row + "\n";
    for (int number = 2; std::getline(in_eval, row); ++number) {
      if (row.empty()) continue;
      const long episode =
          ParseIntegerCell(row.substr(0, row.find(',')),
                           evaluations + " row " + std::to_string(number) + " episode");
      if (episode <= episodes) kept += row + "\n";
    }
    WriteTextAtomic(evaluations, kept);
  }
}

}  // namespace

// A config value as compared on resume: numbers by the double they read as (the effective
// config of an earlier version wrote 0.29999999999999999 where this one writes 0.3), arrays
// element by element, anything else as written.
namespace {

std::string ComparableValue(const std::string& value) {
  auto number = [](const std::string& text) {
    const char* begin = text.c_str();
    char* end = nullptr;
    const double v = std::strtod(begin, &end);
    if (text.empty() || end != begin + text.size()) return text;
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.17g", v);
    return std::string(buffer);
  };
  if (value.size() < 2 || value.front() != '[' || value.back() != ']') return number(value);
  std::string out = "[", item;
  std::istringstream in(value.substr(1, value.size() - 2));
  while (std::getline(in, item, ',')) {
    const auto first = item.find_first_not_of(' '), last = item.find_last_not_of(' ');
    out += number(first == std::string::npos ? "" : item.substr(first, last - first + 1)) + ",";
  }
  return out + "]";
}

}  // namespace

void RequireSameConfig(const std::string& saved, const std::string& now, const std::string& path) {
  const auto a = TomlLines(saved), b = TomlLines(now);
  for (const auto& [key, value] : a) {
    if (ResumableChange(key)) continue;
    auto it = b.find(key);
    const std::string current = it == b.end() ? "(absent)" : it->second;
    if (it == b.end() || ComparableValue(current) != ComparableValue(value)) {
      throw InputError(path + ": checkpoint was made with " + key + " = " + value +
                       ", the config now has " + current +
                       "; resume needs the same config "
                       "(only [training] stop rules, checkpoint_every and threads may change)");
    }
  }
  for (const auto& [key, value] : b) {
    if (!ResumableChange(key) && a.count(key) == 0) {
      throw InputError(path + ": checkpoint has no " + key + " (the config now sets " + value +
                       "); resume needs the same config");
    }
  }
}

long InspectCheckpoint(const std::string& path) {
  torch::serialize::InputArchive a = OpenCheckpoint(path);
  torch::Tensor counters;
  try {
    a.read("counters", counters);
  } catch (const c10::Error&) {
    throw InputError(path + ": checkpoint has no counters");
  }
  return counters[0].item<long>();
}

void Trainer::Resume() {
  const std::string path = checkpoint_path();
  torch::serialize::InputArchive a = OpenCheckpoint(path);
  try {
    c10::IValue config;
    a.read("config_toml", config);
    RequireSameConfig(config.toStringRef(), setup_.config_toml, path);
    ReadAgent(a, *agent_);
    replay_->Load(a);
    torch::Tensor noise_state, noise_sigma, counters, credit, wall, rewards;
    a.read("noise.state", noise_state);
    a.read("noise.sigma", noise_sigma);
    for (std::size_t i = 0; i < noise_.size(); ++i) {
      for (std::size_t j = 0; j < noise_[i].state.size(); ++j) {
        noise_[i].state[j] = noise_state[i][j].item<double>();
      }
      noise_[i].sigma = noise_sigma[i].item<double>();
    }
    c10::IValue rng;
    a.read("rng.mt19937_64", rng);
    std::istringstream(rng.toStringRef()) >> rng_;
    c10::IValue case_rng;
    a.read("rng.cases", case_rng);
    std::istringstream(case_rng.toStringRef()) >> case_rng_;
    torch::Tensor generator_state;
    a.read("rng.sample_generator", generator_state);
    sample_generator_.set_state(generator_state);
    a.read("counters", counters);
    if (counters.numel() != 3) throw InputError(path + ": counters must hold 3 values");
    episodes_ = counters[0].item<long>();
    total_steps_ = counters[1].item<long>();
    total_updates_ = counters[2].item<long>();
    a.read("counters.update_credit", credit);
    update_credit_ = credit[0].item<double>();
    a.read("counters.wall_s", wall);
    wall_before_s_ = wall[0].item<double>();
    for (auto [value, name] : {std::pair{episodes_, "episodes"},
                               {total_steps_, "environment steps"},
                               {total_updates_.load(), "updates"}}) {
      if (value < 0)
        throw InputError(path + ": checkpoint counter " + name + " = " + std::to_string(value) +
                         ": must be >= 0");
    }
    if (!std::isfinite(update_credit_) || update_credit_ < 0.0 || update_credit_ > 1e6 ||
        !std::isfinite(wall_before_s_) || wall_before_s_ < 0.0) {
      throw InputError(path +
                       ": checkpoint counters update_credit / wall_s must be finite and >= 0");
    }
    session_start_ = std::chrono::steady_clock::now();
    c10::IValue metrics;
    a.read("history.metrics_csv", metrics);
    torch::Tensor best_return, best_episode;
    a.read("best.return", best_return);
    a.read("best.episode", best_episode);
    best_return_ = best_return[0].item<double>();
    best_episode_ = best_episode[0].item<long>();
    evaluated_updates_ = best_episode[1].item<long>();
    ReadSnapshots(a, path);
    ReadExpertLabels(a, path);
    // the metrics rows up to the checkpoint are the run's history; later rows (written after
    // the checkpoint by a run that was then killed) are dropped
    std::string text;
    history_ = ParseHistory(metrics.toStringRef(), path, &text);
    // the exact rewards (the CSV rows hold 10 digits), so that running averages repeat
    a.read("history.reward", rewards);
    if (rewards.numel() != static_cast<std::int64_t>(history_.size())) {
      throw InputError(path + ": history.reward has " + std::to_string(rewards.numel()) +
                       " rewards for " + std::to_string(history_.size()) + " metrics rows");
    }
    for (std::size_t k = 0; k < history_.size(); ++k) {
      history_[k].reward = rewards[static_cast<std::int64_t>(k)].item<double>();
    }
    WriteTextAtomic(metrics_path(), text);
    // evaluations written after the checkpoint are dropped too
    DropEvaluationsAfter(setup_.run_dir + "/evaluations.csv", episodes_);
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    throw InputError(path + ": checkpoint is incomplete or does not match this config (" + what +
                     ")");
  }
}

}  // namespace titanrl
