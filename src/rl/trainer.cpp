#include "rl/trainer.h"
#include "rl/training_curve.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "util/error.h"
#include "util/files.h"
#include "util/parse.h"
#include "util/zip_archive.h"
#include "util/plot.h"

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
         key == "training.checkpoint_every" || key == "training.threads" || key == "training.mode" ||
         key == "training.keep_best_policies" ||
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

// Names the first key whose value differs between the checkpoint's config and this one.
void RequireSameConfig(const std::string& saved, const std::string& now, const std::string& path) {
  const auto a = TomlLines(saved), b = TomlLines(now);
  for (const auto& [key, value] : a) {
    if (ResumableChange(key)) continue;
    auto it = b.find(key);
    const std::string current = it == b.end() ? "(absent)" : it->second;
    if (current != value) {
      throw InputError(path + ": checkpoint was made with " + key + " = " + value +
                       ", the config now has " + current + "; resume needs the same config "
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

std::uint64_t Fnv1a(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::string Hex(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << v;
  return out.str();
}

torch::Tensor RowTensor(const std::vector<float>& v, std::int64_t rows, std::int64_t cols) {
  return torch::from_blob(const_cast<float*>(v.data()), {rows, cols}, torch::kFloat32).clone();
}

void WriteModule(torch::serialize::OutputArchive& a, const std::string& prefix,
                 const torch::nn::Module& m) {
  for (const auto& p : m.named_parameters(true)) a.write(prefix + "." + p.key(), p.value());
  for (const auto& b : m.named_buffers(true)) a.write(prefix + "." + b.key(), b.value(), true);
}

void ReadModule(torch::serialize::InputArchive& a, const std::string& prefix, torch::nn::Module& m) {
  torch::NoGradGuard no_grad;
  for (auto& p : m.named_parameters(true)) {
    torch::Tensor t;
    a.read(prefix + "." + p.key(), t);
    if (t.sizes() != p.value().sizes()) {
      throw InputError("checkpoint: " + prefix + "." + p.key() + " has the wrong shape");
    }
    if (!torch::isfinite(t).all().item<bool>()) {
      throw InputError("checkpoint: " + prefix + "." + p.key() + " holds non-finite values");
    }
    p.value().copy_(t);
  }
  for (auto& b : m.named_buffers(true)) {
    torch::Tensor t;
    a.read(prefix + "." + b.key(), t, true);
    b.value().copy_(t);
  }
}

}  // namespace

std::string ToString(StopReason reason) {
  switch (reason) {
    case StopReason::kNone: return "none";
    case StopReason::kMaxEpisodes: return "max_episodes";
    case StopReason::kAverageReward: return "average_reward";
    case StopReason::kWallBudget: return "wall_budget";
    case StopReason::kInterrupted: return "interrupted";
  }
  return "unknown";
}

std::string MetricsCsvHeader() {
  return "episode,steps,total_steps,total_updates,episode_reward,average_reward,episode_q0,outcome,"
         "touchdown_vertical_ms,touchdown_horizontal_ms,touchdown_speed_ms,flight_time_s,"
         "mean_heating_rate,actor_loss,critic_loss,noise_sigma,updates_per_s,env_steps_per_s,wall_s";
}

std::string MetricsCsvRow(const EpisodeMetrics& m) {
  std::ostringstream out;
  out << std::setprecision(10) << m.episode << ',' << m.steps << ',' << m.total_steps << ','
      << m.total_updates << ',' << m.reward << ',' << m.average_reward << ',' << m.q0 << ','
      << m.outcome << ',' << m.touchdown_vertical_ms << ',' << m.touchdown_horizontal_ms << ','
      << m.touchdown_speed_ms << ',' << m.flight_time_s << ',' << m.mean_heating_rate << ','
      << m.actor_loss << ',' << m.critic_loss << ',' << m.noise_sigma << ','
      << std::setprecision(6) << m.updates_per_s << ',' << m.env_steps_per_s << ',' << m.wall_s;
  return out.str();
}

Trainer::Trainer(TrainerSetup setup)
    : setup_(std::move(setup)), rng_(setup_.training.seed),
      sample_generator_(at::make_generator<at::CPUGeneratorImpl>(setup_.training.seed)) {
  Validate(setup_.ddpg);
  Validate(setup_.noise);
  Validate(setup_.training);
  torch::set_num_threads(setup_.training.threads);
  for (long i = 0; i < setup_.training.num_envs; ++i) {
    envs_.push_back(std::make_unique<LanderEnv>(setup_.model, setup_.integrator, setup_.environment));
  }
  LanderEnvOptions nominal = setup_.environment;
  nominal.initial_altitude_spread_km = 0.0;
  nominal.along_track_speed_spread = 0.0;
  eval_env_ = std::make_unique<LanderEnv>(setup_.model, setup_.integrator, nominal);
  observations_ = static_cast<int>(envs_[0]->observation_spec().size());
  const TrainingOptions& t = setup_.training;
  if (t.dispersed_fraction > 0.0 || t.selection_cases > 0) {
    Validate(setup_.dispersions, "evaluation");
    case_models_ = std::make_unique<CaseModels>(setup_.model->planet(), setup_.density_interpolation,
                                                setup_.model->vehicle());
    case_rng_ = CaseRng(t.seed, CaseStream::kTraining);
    std::mt19937_64 selection = CaseRng(t.seed, CaseStream::kSelection);
    for (long k = 0; k < t.selection_cases; ++k) {
      selection_cases_.push_back(DrawCase(setup_.dispersions, setup_.nominal_case, selection));
      selection_models_.push_back(case_models_->For(selection_cases_.back()));
      selection_envs_.push_back(std::make_unique<LanderEnv>(selection_models_.back(), setup_.integrator, nominal));
    }
  }
  const BoxSpec& actions = envs_[0]->action_spec();
  torch::manual_seed(setup_.training.seed);
  agent_ = std::make_unique<DdpgAgent>(
      observations_, static_cast<int>(actions.size()),
      LandingScaling(setup_.model->planet().radius_km, actions.low, actions.high, observations_), setup_.ddpg);
  replay_ = std::make_unique<ReplayBuffer>(setup_.training.replay_capacity, observations_,
                                           static_cast<int>(actions.size()), setup_.ddpg.n_step > 1);
  pending_.resize(setup_.training.num_envs);
  if (t.mode == TrainingMode::kConcurrent) {
    const PolicyScaling scaling =
        LandingScaling(setup_.model->planet().radius_km, actions.low, actions.high, observations_);
    acting_actor_ = Actor(observations_, static_cast<int>(actions.size()), setup_.ddpg.hidden, scaling);
    selection_actor_ = Actor(observations_, static_cast<int>(actions.size()), setup_.ddpg.hidden, scaling);
    acting_flat_ = FlattenParameters(acting_actor_->parameters());
    selection_flat_ = FlattenParameters(selection_actor_->parameters());
    learner_ = std::make_unique<Learner>();
  }
  for (long i = 0; i < setup_.training.num_envs; ++i) {
    OrnsteinUhlenbeck n;
    n.theta = setup_.noise.type == NoiseType::kGaussian ? 1.0 : setup_.noise.theta;
    n.mean = setup_.noise.mean;
    n.sigma = setup_.noise.sigma;
    n.sigma_decay = setup_.noise.sigma_decay;
    n.sigma_min = setup_.noise.sigma_min;
    n.Reset(actions.size());
    noise_.push_back(n);
  }
  EnsureDirectory(setup_.run_dir, "--run");
  session_start_ = std::chrono::steady_clock::now();
}

Trainer::~Trainer() { StopLearner(); }

Actor& Trainer::ActingActor() { return learner_ ? acting_actor_ : agent_->actor; }

void Trainer::StartLearner() {
  if (!learner_ || learner_->thread.joinable()) return;
  {
    torch::NoGradGuard no_grad;
    acting_flat_.copy_(agent_->actor_optimizer->flat_parameters());
  }
  learner_->stop = false;
  learner_->error = nullptr;
  learner_->thread = std::thread([this] { LearnerLoop(); });
}

void Trainer::StopLearner() {
  if (!learner_ || !learner_->thread.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(learner_->mutex);
    learner_->stop = true;
  }
  learner_->wake.notify_all();
  learner_->thread.join();
}

void Trainer::LearnerLoop() {
  Learner& l = *learner_;
  torch::set_num_threads(1);
  try {
    while (true) {
      {
        std::unique_lock<std::mutex> lock(l.mutex);
        l.wake.wait(lock, [&] { return l.stop || update_credit_ >= 1.0; });
        if (l.stop) return;
        update_credit_ -= 1.0;
      }
      Batch batch;
      {
        std::lock_guard<std::mutex> lock(l.replay_mutex);
        batch = replay_->Sample(setup_.ddpg.minibatch, sample_generator_);
      }
      UpdateStats stats;
      {
        std::lock_guard<std::mutex> lock(l.agent_mutex);
        stats = agent_->Update(batch, &sample_generator_, total_updates_.load());
        ++total_updates_;
      }
      {
        std::lock_guard<std::mutex> lock(l.acting_mutex);
        torch::NoGradGuard no_grad;
        acting_flat_.copy_(agent_->actor_optimizer->flat_parameters());
      }
      {
        std::lock_guard<std::mutex> lock(l.mutex);
        l.losses.Add(stats);
      }
      l.wake.notify_all();
    }
  } catch (...) {
    std::lock_guard<std::mutex> lock(l.mutex);
    l.error = std::current_exception();
    l.stop = true;
    l.wake.notify_all();
  }
}

void Trainer::LossTotals::Add(const UpdateStats& stats) {
  critic += stats.critic_loss;
  ++critic_updates;
  if (stats.actor_updated) {
    actor += stats.actor_loss;
    ++actor_updates;
  }
}

void Trainer::LossTotals::Take(LossTotals& other) {
  critic += other.critic;
  actor += other.actor;
  critic_updates += other.critic_updates;
  actor_updates += other.actor_updates;
  other = LossTotals{};
}

void Trainer::EarnUpdates(long steps, LossTotals* losses) {
  const double earned = setup_.training.updates_per_step * static_cast<double>(steps);
  if (!learner_) {
    update_credit_ += earned;
    while (update_credit_ >= 1.0) {
      update_credit_ -= 1.0;
      losses->Add(UpdateOnce());
    }
    return;
  }
  // the learner may lag this many updates behind the steps before the stepping waits: enough to
  // keep both threads busy, little enough to keep the data the updates see fresh
  constexpr double kMaxLag = 64.0;
  Learner& l = *learner_;
  std::unique_lock<std::mutex> lock(l.mutex);
  update_credit_ += earned;
  l.wake.notify_all();
  l.wake.wait(lock, [&] { return l.stop || update_credit_ <= kMaxLag; });
  if (l.error) std::rethrow_exception(l.error);
  losses->Take(l.losses);
}

double Trainer::wall_s() const {
  return wall_before_s_ +
         std::chrono::duration<double>(std::chrono::steady_clock::now() - session_start_).count();
}

namespace {
torch::Tensor ObservationRow(const Observation& o) {
  const std::vector<float> row(o.begin(), o.end());
  return RowTensor(row, 1, o.size);
}
}  // namespace

double Trainer::Q0(const Observation& o) {
  torch::NoGradGuard no_grad;
  std::unique_lock<std::mutex> lock;
  if (learner_) lock = std::unique_lock<std::mutex>(learner_->agent_mutex);
  const torch::Tensor obs = ObservationRow(o);
  return agent_->critic->forward(obs, agent_->actor->forward(obs)).item<double>();
}

void Trainer::AppendMetrics(const EpisodeMetrics& m) {
  const std::string path = metrics_path();
  const bool fresh = !std::filesystem::exists(path);
  std::ofstream out(path, std::ios::app);
  if (!out) throw std::runtime_error("cannot append to " + path);
  if (fresh) out << MetricsCsvHeader() << '\n';
  out << MetricsCsvRow(m) << '\n';
  out.flush();
  if (!out) throw std::runtime_error("write to " + path + " failed");
}

void Trainer::WriteTrainingCurve() {
  if (history_.empty() || !setup_.plots) return;
  titanrl::WriteTrainingCurve(setup_.run_dir + "/training_curve.png", setup_.run_dir + "/metrics.csv",
                              setup_.run_dir + "/evaluations.csv", "titanrl train: " + setup_.run_dir);
}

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
      {"observation", {{"names", ObservationNames(e.observations)},
                       {"dtype", "float32 or float64"},
                       {"shape", {-1, observations_}}}},
      {"algorithm", ToString(setup_.ddpg.algorithm)},
      {"actions", actions},
      {"action_set", ToString(e.actions)},
      {"fixed_thrust_n", e.fixed_thrust_n},
      {"control_interval", {{"interval_s", e.interval_s}, {"shrink_below_km", e.shrink_below_km},
                            {"min_interval_s", e.min_interval_s}, {"grow_above_km", e.grow_above_km},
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
  titanrl::ExportPolicy(agent_->actor, path, PolicyMetadata());
}

void Trainer::SaveCheckpoint() {
  if (evaluated_updates_ != total_updates_) {
    // the deterministic policy on the nominal start (and the selection cases): the best one
    // is kept as best_policy.pt. The concurrent mode flies a copy while the learner goes on.
    long updates = total_updates_;
    if (learner_) {
      std::lock_guard<std::mutex> lock(learner_->acting_mutex);
      torch::NoGradGuard no_grad;
      selection_flat_.copy_(acting_flat_);
      updates = total_updates_;
    }
    Actor& evaluated = learner_ ? selection_actor_ : agent_->actor;
    const SelectionResult e = EvaluateForSelection(evaluated);
    const RolloutResult& r = e.nominal;
    evaluated_updates_ = updates;
    const std::string path = setup_.run_dir + "/evaluations.csv";
    const bool fresh = !std::filesystem::exists(path);
    std::ofstream out(path, std::ios::app);
    if (fresh) {
      out << "episode,total_steps,episode_return,outcome,touchdown_vertical_ms,touchdown_horizontal_ms,"
             "flight_time_s,heat_load,selection_cases,selection_successes,selection_mean_return,"
             "selection_mean_heat_load,score,wall_s\n";
    }
    out << std::setprecision(10) << episodes_ << ',' << total_steps_ << ',' << r.reward << ',' << ToString(r.end)
        << ',' << r.touchdown_vertical_ms << ',' << r.touchdown_horizontal_ms << ',' << r.flight_time_s << ','
        << r.heat_load << ',' << e.cases << ',' << e.successes << ',' << e.mean_return << ','
        << e.mean_heat_load << ',' << e.score << ',' << wall_s() << '\n';
    out.flush();
    if (!out) throw std::runtime_error("write to " + path + " failed");
    if (e.score > best_return_) {
      best_return_ = e.score;
      best_episode_ = episodes_;
      titanrl::ExportPolicy(evaluated, best_policy_path(), PolicyMetadata());
      if (setup_.training.keep_best_policies) {
        titanrl::ExportPolicy(evaluated, setup_.run_dir + "/best_policy_episode" + std::to_string(episodes_) + ".pt",
                              PolicyMetadata());
      }
    }
  }
  std::unique_lock<std::mutex> agent_lock;
  if (learner_) agent_lock = std::unique_lock<std::mutex>(learner_->agent_mutex);
  torch::serialize::OutputArchive a;
  a.write("format", torch::tensor({kCheckpointFormat}, torch::kLong));
  a.write("config_toml", c10::IValue(setup_.config_toml));
  WriteModule(a, "actor", *agent_->actor);
  WriteModule(a, "actor_target", *agent_->actor_target);
  WriteModule(a, "critic", *agent_->critic);
  WriteModule(a, "critic_target", *agent_->critic_target);
  agent_->actor_optimizer->Save(a, "actor_optimizer");
  agent_->critic_optimizer->Save(a, "critic_optimizer");
  if (agent_->twin()) {
    WriteModule(a, "critic2", *agent_->critic2);
    WriteModule(a, "critic2_target", *agent_->critic2_target);
    agent_->critic2_optimizer->Save(a, "critic2_optimizer");
  }
  replay_->Save(a);
  const std::size_t na = noise_[0].state.size();
  std::vector<double> noise_state, noise_sigma;
  for (const auto& n : noise_) {
    noise_state.insert(noise_state.end(), n.state.begin(), n.state.end());
    noise_sigma.push_back(n.sigma);
  }
  a.write("noise.state", torch::tensor(noise_state, torch::kFloat64).reshape({-1, static_cast<long>(na)}));
  a.write("noise.sigma", torch::tensor(noise_sigma, torch::kFloat64));
  std::ostringstream rng;
  rng << rng_;
  a.write("rng.mt19937_64", c10::IValue(rng.str()));
  std::ostringstream case_rng;
  case_rng << case_rng_;
  a.write("rng.cases", c10::IValue(case_rng.str()));
  a.write("rng.sample_generator", sample_generator_.get_state());
  a.write("counters", torch::tensor({episodes_, total_steps_, total_updates_.load()}, torch::kLong));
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
    throw InputError(path + ": not a readable titanrl checkpoint (corrupt or truncated file: " + std::string(e.what()) + ")");
  }
  torch::serialize::InputArchive a;
  try {
    a.load_from(path);
  } catch (const c10::Error& e) {
    throw InputError(path + ": not a readable titanrl checkpoint (corrupt or truncated file)");
  }
  torch::Tensor format;
  if (!a.try_read("format", format) || format.numel() != 1 || format.item<std::int64_t>() != kCheckpointFormat) {
    throw InputError(path + ": not a titanrl checkpoint of format " + std::to_string(kCheckpointFormat));
  }
  return a;
}

}  // namespace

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
    ReadModule(a, "actor", *agent_->actor);
    ReadModule(a, "actor_target", *agent_->actor_target);
    ReadModule(a, "critic", *agent_->critic);
    ReadModule(a, "critic_target", *agent_->critic_target);
    agent_->actor_optimizer->Load(a, "actor_optimizer");
    agent_->critic_optimizer->Load(a, "critic_optimizer");
    if (agent_->twin()) {
      ReadModule(a, "critic2", *agent_->critic2);
      ReadModule(a, "critic2_target", *agent_->critic2_target);
      agent_->critic2_optimizer->Load(a, "critic2_optimizer");
    }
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
    for (auto [value, name] : {std::pair{episodes_, "episodes"}, {total_steps_, "environment steps"},
                               {total_updates_.load(), "updates"}}) {
      if (value < 0) throw InputError(path + ": checkpoint counter " + name + " = " + std::to_string(value) + ": must be >= 0");
    }
    if (!std::isfinite(update_credit_) || update_credit_ < 0.0 || update_credit_ > 1e6 ||
        !std::isfinite(wall_before_s_) || wall_before_s_ < 0.0) {
      throw InputError(path + ": checkpoint counters update_credit / wall_s must be finite and >= 0");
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
    // the metrics rows up to the checkpoint are the run's history; later rows (written after
    // the checkpoint by a run that was then killed) are dropped
    history_.clear();
    std::istringstream in(metrics.toStringRef());
    std::string line;
    std::string text = MetricsCsvHeader() + "\n";
    while (std::getline(in, line)) {
      text += line + "\n";
      std::istringstream row(line);
      EpisodeMetrics m;
      std::string cell;
      std::vector<std::string> cells;
      while (std::getline(row, cell, ',')) cells.push_back(cell);
      const std::string where = path + " history.metrics_csv row " + std::to_string(history_.size() + 1);
      Require(cells.size() >= 8, where, line, "must have at least 8 columns");
      m.episode = ParseIntegerCell(cells[0], where + " episode");
      m.steps = ParseIntegerCell(cells[1], where + " steps");
      m.total_steps = ParseIntegerCell(cells[2], where + " total_steps");
      m.total_updates = ParseIntegerCell(cells[3], where + " total_updates");
      m.reward = ParseNumberCell(cells[4], where + " reward");
      m.average_reward = ParseNumberCell(cells[5], where + " average_reward");
      m.q0 = ParseNumberCell(cells[6], where + " q0");
      m.outcome = cells.at(7);
      history_.push_back(m);
    }
    // the exact rewards (the CSV rows hold 10 digits), so that running averages repeat
    a.read("history.reward", rewards);
    if (rewards.numel() != static_cast<std::int64_t>(history_.size())) {
      throw InputError(path + ": history.reward has " + std::to_string(rewards.numel()) + " rewards for " +
                       std::to_string(history_.size()) + " metrics rows");
    }
    for (std::size_t k = 0; k < history_.size(); ++k) {
      history_[k].reward = rewards[static_cast<std::int64_t>(k)].item<double>();
    }
    WriteTextAtomic(metrics_path(), text);
    // evaluations written after the checkpoint are dropped too
    const std::string evaluations = setup_.run_dir + "/evaluations.csv";
    if (std::filesystem::exists(evaluations)) {
      std::ifstream in_eval(evaluations);
      std::string kept, row;
      if (std::getline(in_eval, row)) kept = row + "\n";
      for (int number = 2; std::getline(in_eval, row); ++number) {
        if (row.empty()) continue;
        const long episode = ParseIntegerCell(row.substr(0, row.find(',')),
                                        evaluations + " row " + std::to_string(number) + " episode");
        if (episode <= episodes_) kept += row + "\n";
      }
      WriteTextAtomic(evaluations, kept);
    }
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    throw InputError(path + ": checkpoint is incomplete or does not match this config (" + what + ")");
  }
}

StopReason Trainer::Train(const std::atomic<bool>* interrupt, const ProgressCallback& progress) {
  const TrainingOptions& t = setup_.training;
  StopReason reason = StopReason::kNone;
  long since_checkpoint = 0;
  if (!setup_.demonstrations.empty()) LearnFromDemonstrations(episodes_ == 0 && total_steps_ == 0);
  StartLearner();
  while (reason == StopReason::kNone) {
    if (episodes_ >= t.max_episodes) {
      reason = StopReason::kMaxEpisodes;
      break;
    }
    if (t.wall_budget_s > 0.0 && wall_s() >= t.wall_budget_s) {
      reason = StopReason::kWallBudget;
      break;
    }
    if (t.stop_on_average_reward && !history_.empty() &&
        history_.back().average_reward >= t.stop_average_reward) {
      reason = StopReason::kAverageReward;
      break;
    }
    bool interrupted = false;
    const long before = episodes_;
    RunRound(std::min<long>(t.num_envs, t.max_episodes - episodes_), interrupt, progress, &interrupted);
    since_checkpoint += episodes_ - before;
    if (interrupted) {
      reason = StopReason::kInterrupted;
      break;
    }
    if (since_checkpoint >= t.checkpoint_every) {
      SaveCheckpoint();
      since_checkpoint = 0;
    }
  }
  StopLearner();
  // the end: unless the last round was just saved (a stop inside a round learned since)
  if (since_checkpoint > 0 || reason == StopReason::kInterrupted || !std::filesystem::exists(checkpoint_path())) {
    SaveCheckpoint();
  }
  return reason;
}

void Trainer::LearnFromDemonstrations(bool seed_replay) {
  const BoxSpec& spec = envs_[0]->action_spec();
  const std::size_t na = spec.size();
  std::vector<float> demo_obs, demo_actions, next(observations_);
  long transitions = 0;
  for (std::size_t d = 0; d < setup_.demonstrations.size(); ++d) {
    const Demonstration& demo = setup_.demonstrations[d];
    const ControlSchedule& plan = demo.schedule;
    const std::size_t flare = plan.controls.size() - 1;
    LanderEnv& env = *eval_env_;
    Observation o = env.Reset(0);
    pending_[0].clear();
    bool flaring = false;
    while (true) {
      // the plan's controls at the start of the interval, as a normalised action
      Controls u = plan.At(env.time_s()).controls;
      if (demo.flare_altitude_km >= 0.0) {
        flaring = flaring || env.simulator().state()[0] <= demo.flare_altitude_km;
        const ControlSegment held = plan.At(env.time_s());
        if (flaring) {
          u = plan.controls[flare];
        } else if (std::isinf(held.until_s)) {
          u = plan.controls[flare - 1];  // the approach holds until the flare altitude
        }
      }
      const double physical[2] = {u.alpha_rad, u.thrust_n};
      std::vector<double> action(na);
      std::vector<float> normalised(na);
      for (std::size_t j = 0; j < na; ++j) {
        action[j] = std::clamp(physical[j], spec.low[j], spec.high[j]);
        normalised[j] = static_cast<float>(2.0 * (action[j] - spec.low[j]) / (spec.high[j] - spec.low[j]) - 1.0);
      }
      const std::vector<float> row(o.begin(), o.end());
      const StepResult r = env.Step(action);
      for (int j = 0; j < observations_; ++j) next[j] = static_cast<float>(r.observation[j]);
      const bool terminal = r.terminated;
      if (seed_replay) {
        Store(0, row.data(), normalised.data(), static_cast<float>(r.reward), next.data(), terminal, r.done());
      }
      demo_obs.insert(demo_obs.end(), row.begin(), row.end());
      demo_actions.insert(demo_actions.end(), normalised.begin(), normalised.end());
      ++transitions;
      o = r.observation;
      if (r.done() && seed_replay) {
        spdlog::info("demonstration {}: {} steps, {} at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along, "
                     "heat load {:.4g}", d + 1, env.steps(), ToString(r.end), env.time_s(),
                     r.touchdown_vertical_ms, r.touchdown_horizontal_ms,
                     env.simulator().integrals().heat_load);
      }
      if (r.done()) break;
    }
  }
  const torch::Tensor x = RowTensor(demo_obs, transitions, observations_);
  const torch::Tensor y = RowTensor(demo_actions, transitions, static_cast<std::int64_t>(na));
  agent_->SetDemonstrations(x, y, setup_.training.behaviour_cloning_weight,
                            setup_.training.behaviour_cloning_half_life_updates);
  const long steps = setup_.training.behaviour_cloning_steps;
  if (!seed_replay || steps == 0) return;
  torch::optim::Adam adam(agent_->actor->parameters(), torch::optim::AdamOptions(setup_.training.behaviour_cloning_lr));
  double loss = 0.0;
  for (long k = 0; k < steps; ++k) {
    adam.zero_grad();
    const torch::Tensor l = torch::mse_loss(agent_->actor->forward(x), y);
    l.backward();
    adam.step();
    loss = l.item<double>();
  }
  for (auto& p : agent_->actor->parameters()) p.mutable_grad() = torch::Tensor();
  HardUpdate(*agent_->actor_target, *agent_->actor);
  spdlog::info("behaviour cloning: {} Adam steps on {} demonstration transitions, final mean squared error {:.3g}",
               steps, transitions, loss);
}

Observation Trainer::ResetEpisode(long i) {
  LanderEnv& env = *envs_[i];
  const TrainingOptions& t = setup_.training;
  FlightCase flight_case = setup_.nominal_case;
  bool dispersed = false;
  if (t.dispersed_fraction > 0.0) {
    std::uniform_real_distribution<double> zero_one(0.0, 1.0);
    dispersed = zero_one(case_rng_) < t.dispersed_fraction;
    if (dispersed) flight_case = DrawCase(setup_.dispersions, setup_.nominal_case, case_rng_);
  }
  episode_cases_.push_back(flight_case);
  if (!dispersed) {
    if (case_models_) env.SetModel(setup_.model);
    return env.Reset(rng_());
  }
  rng_();  // the nominal starts' stream advances either way
  env.SetModel(case_models_->For(flight_case));
  return env.ResetAt(flight_case.initial_altitude_km, flight_case.along_track_scale);
}

void Trainer::Store(long i, const float* observation, const float* action, float reward,
                    const float* next_observation, bool terminal, bool end) {
  const int n = setup_.ddpg.n_step;
  if (n == 1) {
    replay_->Add(observation, action, reward, next_observation, terminal);
    return;
  }
  const std::size_t na = envs_[0]->action_spec().size();
  std::vector<Pending>& queue = pending_[i];
  queue.push_back({std::vector<float>(observation, observation + observations_),
                   std::vector<float>(action, action + na), reward});
  // the oldest pending transition: its n-step return and the bootstrap factor discount^m
  auto emit = [&] {
    double ret = 0.0, factor = 1.0;
    for (const Pending& p : queue) {
      ret += factor * p.reward;
      factor *= setup_.ddpg.discount;
    }
    replay_->Add(queue.front().observation.data(), queue.front().action.data(), static_cast<float>(ret),
                 next_observation, terminal, static_cast<float>(factor));
    queue.erase(queue.begin());
  };
  if (static_cast<int>(queue.size()) == n) emit();
  if (end) {
    while (!queue.empty()) emit();
  }
}

UpdateStats Trainer::UpdateOnce() {
  const UpdateStats s = agent_->Update(replay_->Sample(setup_.ddpg.minibatch, sample_generator_),
                                       &sample_generator_, total_updates_);
  ++total_updates_;
  return s;
}

void Trainer::RunRound(long count, const std::atomic<bool>* interrupt,
                       const ProgressCallback& progress, bool* interrupted) {
  const TrainingOptions& t = setup_.training;
  const auto round_start = std::chrono::steady_clock::now();
  const long steps_before = total_steps_, updates_before = total_updates_;
  const std::int64_t na = static_cast<std::int64_t>(envs_[0]->action_spec().size());
  const int no = observations_;
  const BoxSpec& spec = envs_[0]->action_spec();
  std::vector<Observation> obs(count);
  std::vector<double> reward(count, 0.0), q0(count, 0.0), heat(count, 0.0);
  std::vector<StepResult> last(count);
  std::vector<bool> done(count, false);
  const std::size_t first_case = episode_cases_.size();
  for (long i = 0; i < count; ++i) {
    pending_[i].clear();
    obs[i] = ResetEpisode(i);
    noise_[i].Reset(na);
    q0[i] = Q0(obs[i]);
  }
  LossTotals losses;
  long running = count;
  std::vector<float> obs_flat, action_flat(na), next_flat(no);
  std::vector<long> active;
  while (running > 0) {
    if (interrupt != nullptr && interrupt->load()) {
      *interrupted = true;
      break;
    }
    active.clear();
    obs_flat.clear();
    for (long i = 0; i < count; ++i) {
      if (done[i]) continue;
      active.push_back(i);
      for (double v : obs[i]) obs_flat.push_back(static_cast<float>(v));
    }
    torch::Tensor actions;
    {
      torch::NoGradGuard no_grad;
      std::unique_lock<std::mutex> lock;
      if (learner_) lock = std::unique_lock<std::mutex>(learner_->acting_mutex);
      actions = ActingActor()->forward(RowTensor(obs_flat, static_cast<long>(active.size()), no)).contiguous();
    }
    const float* a = actions.data_ptr<float>();
    for (std::size_t k = 0; k < active.size(); ++k) {
      const long i = active[k];
      const std::vector<double> n = noise_[i].Sample(rng_);
      std::vector<double> physical(na);
      for (std::int64_t j = 0; j < na; ++j) {
        const double normalised = std::clamp(a[k * na + j] + n[j], -1.0, 1.0);
        action_flat[j] = static_cast<float>(normalised);
        physical[j] = spec.low[j] + 0.5 * (normalised + 1.0) * (spec.high[j] - spec.low[j]);
      }
      const StepResult r = envs_[i]->Step(physical);
      for (int j = 0; j < no; ++j) next_flat[j] = static_cast<float>(r.observation[j]);
      // a step limit truncates the episode (its value still bootstraps from the next state),
      // unless the task penalises it as a failure
      const bool terminal = r.terminated;
      {
        std::unique_lock<std::mutex> lock;
        if (learner_) lock = std::unique_lock<std::mutex>(learner_->replay_mutex);
        Store(i, obs_flat.data() + no * k, action_flat.data(), static_cast<float>(r.reward), next_flat.data(),
              terminal, r.done());
      }
      reward[i] += r.reward;
      heat[i] += r.heat;
      obs[i] = r.observation;
      ++total_steps_;
      if (r.done()) {
        done[i] = true;
        last[i] = r;
        --running;
      }
    }
    if (replay_->size() >= std::max<long>(t.warmup_steps, setup_.ddpg.minibatch)) {
      EarnUpdates(static_cast<long>(active.size()), &losses);
    }
  }
  if (*interrupted) {
    episode_cases_.resize(first_case);
    return;
  }
  const double round_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - round_start).count();
  for (long i = 0; i < count; ++i) {
    EpisodeMetrics m;
    m.episode = ++episodes_;
    m.steps = envs_[i]->steps();
    m.total_steps = total_steps_;
    m.total_updates = total_updates_;
    m.reward = reward[i];
    m.q0 = q0[i];
    m.outcome = ToString(last[i].end);
    if (last[i].end == EpisodeEnd::kTouchdown) {
      m.touchdown_vertical_ms = last[i].touchdown_vertical_ms;
      m.touchdown_horizontal_ms = last[i].touchdown_horizontal_ms;
      m.touchdown_speed_ms = std::hypot(m.touchdown_vertical_ms, m.touchdown_horizontal_ms);
    }
    m.flight_time_s = envs_[i]->time_s();
    m.mean_heating_rate = m.flight_time_s > 0.0 ? heat[i] / m.flight_time_s : 0.0;
    m.actor_loss = losses.actor_updates > 0 ? losses.actor / losses.actor_updates : 0.0;
    m.critic_loss = losses.critic_updates > 0 ? losses.critic / losses.critic_updates : 0.0;
    m.noise_sigma = noise_[i].sigma;
    m.updates_per_s = (total_updates_ - updates_before) / round_s;
    m.env_steps_per_s = (total_steps_ - steps_before) / round_s;
    m.wall_s = wall_s();
    history_.push_back(m);
    const long window = std::min<long>(setup_.training.average_window, static_cast<long>(history_.size()));
    double sum = 0.0;
    for (long k = 0; k < window; ++k) sum += history_[history_.size() - 1 - k].reward;
    history_.back().average_reward = sum / window;
    AppendMetrics(history_.back());
    if (progress) {
      const double per_episode = m.wall_s / std::max<long>(episodes_, 1);
      progress(history_.back(), per_episode * (setup_.training.max_episodes - episodes_));
    }
  }
}

namespace {
// The end of a rollout: how the last step ended it and the flight's totals (the reward is summed
// by the caller).
void FinishRollout(const LanderEnv& env, const StepResult& last, RolloutResult* out) {
  out->end = last.end;
  out->touchdown_vertical_ms = last.touchdown_vertical_ms;
  out->touchdown_horizontal_ms = last.touchdown_horizontal_ms;
  out->soft = last.soft_landing;
  out->steps = env.steps();
  out->flight_time_s = env.time_s();
  out->heat_load = env.simulator().integrals().heat_load;
}
}  // namespace

std::vector<RolloutResult> Trainer::FlyDeterministic(Actor& actor, std::vector<std::unique_ptr<LanderEnv>>& envs,
                                                     const std::vector<Observation>& starts) {
  const std::size_t count = envs.size();
  std::vector<RolloutResult> out(count);
  std::vector<Observation> obs = starts;
  std::vector<bool> done(count, false);
  std::vector<std::size_t> active;
  std::vector<float> flat;
  const BoxSpec& spec = envs_[0]->action_spec();
  const std::size_t na = spec.size();
  torch::NoGradGuard no_grad;
  while (true) {
    active.clear();
    flat.clear();
    for (std::size_t k = 0; k < count; ++k) {
      if (done[k]) continue;
      active.push_back(k);
      for (double v : obs[k]) flat.push_back(static_cast<float>(v));
    }
    if (active.empty()) break;
    const torch::Tensor a =
        actor->ToPhysical(actor->forward(RowTensor(flat, static_cast<long>(active.size()), observations_)))
            .to(torch::kFloat64)
            .contiguous();
    const double* act = a.data_ptr<double>();
    for (std::size_t i = 0; i < active.size(); ++i) {
      const std::size_t k = active[i];
      const StepResult r = envs[k]->Step(std::vector<double>(act + i * na, act + (i + 1) * na));
      out[k].reward += r.reward;
      obs[k] = r.observation;
      if (r.done()) {
        done[k] = true;
        FinishRollout(*envs[k], r, &out[k]);
      }
    }
  }
  return out;
}

SelectionResult Trainer::EvaluateForSelection() { return EvaluateForSelection(agent_->actor); }

SelectionResult Trainer::EvaluateForSelection(Actor& actor) {
  SelectionResult e;
  e.nominal = RolloutWith(actor, nullptr);
  e.cases = static_cast<long>(selection_envs_.size());
  if (e.cases == 0) {
    e.score = e.nominal.reward;
    return e;
  }
  std::vector<Observation> starts;
  for (std::size_t k = 0; k < selection_envs_.size(); ++k) {
    starts.push_back(selection_envs_[k]->ResetAt(selection_cases_[k].initial_altitude_km,
                                                 selection_cases_[k].along_track_scale));
  }
  const std::vector<RolloutResult> flown = FlyDeterministic(actor, selection_envs_, starts);
  for (const RolloutResult& r : flown) {
    e.successes += r.soft;
    e.mean_return += r.reward / e.cases;
    e.mean_heat_load += r.heat_load / e.cases;
  }
  const double all_return = (e.nominal.reward + e.mean_return * e.cases) / (e.cases + 1);
  // a soft nominal landing first (it outweighs every dispersed case), then the dispersed ones
  e.score = static_cast<double>(e.successes + (e.nominal.soft ? e.cases + 1 : 0)) + all_return / 1000.0;
  return e;
}

RolloutResult Trainer::Rollout(TrajectoryObserver* observer) { return RolloutWith(agent_->actor, observer); }

RolloutResult Trainer::RolloutWith(Actor& actor, TrajectoryObserver* observer) {
  RolloutResult out;
  LanderEnv& env = *eval_env_;
  Observation o = env.Reset(0);
  const BoxSpec& spec = env.action_spec();
  torch::NoGradGuard no_grad;
  while (true) {
    const torch::Tensor obs = ObservationRow(o);
    const torch::Tensor a = actor->ToPhysical(actor->forward(obs)).reshape({-1});
    std::vector<double> physical(spec.size());
    for (std::size_t j = 0; j < spec.size(); ++j) physical[j] = a[j].item<double>();
    const StepResult r = env.Step(physical, observer);
    out.reward += r.reward;
    o = r.observation;
    if (r.done()) {
      FinishRollout(env, r, &out);
      return out;
    }
  }
}

}  // namespace titanrl
