#include "rl/trainer.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rl/agent_archive.h"
#include "rl/tensor_rows.h"
#include "rl/training_curve.h"
#include "util/error.h"
#include "util/files.h"
#include "util/parse.h"
#include "util/plot.h"
#include "util/zip_archive.h"

namespace titanrl {

std::string ToString(StopReason reason) {
  switch (reason) {
    case StopReason::kNone:
      return "none";
    case StopReason::kMaxEpisodes:
      return "max_episodes";
    case StopReason::kAverageReward:
      return "average_reward";
    case StopReason::kWallBudget:
      return "wall_budget";
    case StopReason::kInterrupted:
      return "interrupted";
  }
  return "unknown";
}

std::string MetricsCsvHeader() {
  return "episode,steps,total_steps,total_updates,episode_reward,average_reward,episode_q0,outcome,"
         "touchdown_vertical_ms,touchdown_horizontal_ms,touchdown_speed_ms,flight_time_s,"
         "mean_heating_rate,actor_loss,critic_loss,noise_sigma,updates_per_s,env_steps_per_s,wall_"
         "s";
}

std::string MetricsCsvRow(const EpisodeMetrics& m) {
  std::ostringstream out;
  out << std::setprecision(10) << m.episode << ',' << m.steps << ',' << m.total_steps << ','
      << m.total_updates << ',' << m.reward << ',' << m.average_reward << ',' << m.q0 << ','
      << m.outcome << ',' << m.touchdown_vertical_ms << ',' << m.touchdown_horizontal_ms << ','
      << m.touchdown_speed_ms << ',' << m.flight_time_s << ',' << m.mean_heating_rate << ','
      << m.actor_loss << ',' << m.critic_loss << ',' << m.noise_sigma << ',' << std::setprecision(6)
      << m.updates_per_s << ',' << m.env_steps_per_s << ',' << m.wall_s;
  return out.str();
}

Trainer::Trainer(TrainerSetup setup)
    : setup_(std::move(setup)),
      rng_(setup_.training.seed),
      sample_generator_(at::make_generator<at::CPUGeneratorImpl>(setup_.training.seed)) {
  Validate(setup_.ddpg);
  Validate(setup_.noise);
  Validate(setup_.training);
  torch::set_num_threads(setup_.training.threads);
  for (long i = 0; i < setup_.training.num_envs; ++i) {
    envs_.push_back(
        std::make_unique<LanderEnv>(setup_.model, setup_.integrator, setup_.environment));
  }
  LanderEnvOptions nominal = setup_.environment;
  nominal.initial_altitude_spread_km = 0.0;
  nominal.along_track_speed_spread = 0.0;
  eval_env_ = std::make_unique<LanderEnv>(setup_.model, setup_.integrator, nominal);
  observations_ = static_cast<int>(envs_[0]->observation_spec().size());
  const TrainingOptions& t = setup_.training;
  if (t.dispersed_fraction > 0.0 || t.selection_cases > 0 || t.expert_label_flights > 0) {
    Validate(setup_.dispersions, "evaluation");
    case_models_ = std::make_unique<CaseModels>(
        setup_.model->planet(), setup_.density_interpolation, setup_.model->vehicle());
    case_rng_ = CaseRng(t.seed, CaseStream::kTraining);
    label_rng_ = CaseRng(t.seed, CaseStream::kLabel);
    std::mt19937_64 selection =
        CaseRng(setup_.selection_seed.value_or(t.seed), CaseStream::kSelection);
    // the selection cases, then (from the same stream) the tie-break ones
    auto draw = [&](long count, std::vector<FlightCase>* cases,
                    std::vector<std::shared_ptr<const FlightModel>>* models,
                    std::vector<std::unique_ptr<LanderEnv>>* envs) {
      for (long k = 0; k < count; ++k) {
        cases->push_back(DrawCase(setup_.dispersions, setup_.nominal_case, selection));
        models->push_back(case_models_->For(cases->back()));
        envs->push_back(std::make_unique<LanderEnv>(models->back(), setup_.integrator, nominal));
      }
    };
    draw(t.selection_cases, &selection_cases_, &selection_models_, &selection_envs_);
    draw(t.selection_tiebreak_cases, &tiebreak_cases_, &tiebreak_models_, &tiebreak_envs_);
  }
  const BoxSpec& actions = envs_[0]->action_spec();
  agent_ = MakeAgent(setup_.training.seed);
  replay_ =
      std::make_unique<ReplayBuffer>(setup_.training.replay_capacity, observations_,
                                     static_cast<int>(actions.size()), setup_.ddpg.n_step > 1);
  pending_.assign(setup_.training.num_envs,
                  NStepQueue(setup_.ddpg.n_step, setup_.ddpg.discount, observations_,
                             static_cast<int>(actions.size())));
  if (t.mode == TrainingMode::kConcurrent) {
    const PolicyScaling scaling =
        LandingScaling(setup_.model->planet().radius_km, actions.low, actions.high, observations_,
                       ObservesPropellant(setup_.environment.observations));
    acting_actor_ =
        Actor(observations_, static_cast<int>(actions.size()), setup_.ddpg.hidden, scaling);
    selection_actor_ =
        Actor(observations_, static_cast<int>(actions.size()), setup_.ddpg.hidden, scaling);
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
  wall_before_s_ = setup_.preparation_wall_s;  // a resume replaces it with the run's own time
  session_start_ = std::chrono::steady_clock::now();
}

Trainer::~Trainer() { StopLearner(); }

std::unique_ptr<DdpgAgent> Trainer::MakeAgent(std::uint64_t seed) const {
  // the initial weights come from libtorch's global generator, which the trainers of a run's
  // members share: seeding it and drawing from it is one step
  static std::mutex global_generator;
  std::lock_guard<std::mutex> lock(global_generator);
  torch::manual_seed(seed);
  const BoxSpec& actions = envs_[0]->action_spec();
  return std::make_unique<DdpgAgent>(
      observations_, static_cast<int>(actions.size()),
      LandingScaling(setup_.model->planet().radius_km, actions.low, actions.high, observations_,
                       ObservesPropellant(setup_.environment.observations)),
      setup_.ddpg);
}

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
  titanrl::WriteTrainingCurve(setup_.run_dir + "/training_curve.png",
                              setup_.run_dir + "/metrics.csv", setup_.run_dir + "/evaluations.csv",
                              "titanrl train: " + setup_.run_dir);
}

StopReason Trainer::Train(const std::atomic<bool>* interrupt, const ProgressCallback& progress) {
  const TrainingOptions& t = setup_.training;
  StopReason reason = StopReason::kNone;
  long since_checkpoint = 0;
  const bool fresh = episodes_ == 0 && total_steps_ == 0;
  if (!setup_.demonstrations.empty()) LearnFromDemonstrations(fresh, fresh);
  if (fresh && t.attempt_episodes > 0) {  // the replay buffer every attempt starts from
    torch::serialize::OutputArchive start;
    replay_->Save(start);
    attempt_start_ = ArchiveBytes(start);
  }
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
    if (AttemptDue()) StartAttempt();
    bool interrupted = false;
    const long before = episodes_;
    RunRound(std::min<long>(t.num_envs, t.max_episodes - episodes_), interrupt, progress,
             &interrupted);
    since_checkpoint += episodes_ - before;
    if (interrupted) {
      reason = StopReason::kInterrupted;
      break;
    }
    if (since_checkpoint >= t.checkpoint_every || AttemptDue()) {
      SaveCheckpoint(true);
      since_checkpoint = 0;
    }
  }
  StopLearner();
  // the end: unless the last round was just saved (a stop inside a round learned since)
  if (since_checkpoint > 0 || reason == StopReason::kInterrupted ||
      !std::filesystem::exists(checkpoint_path())) {
    SaveCheckpoint();
  }
  return reason;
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
  pending_[i].Push(*replay_, observation, action, reward, next_observation, terminal, end);
}

UpdateStats Trainer::UpdateOnce() {
  const UpdateStats s = agent_->Update(replay_->Sample(setup_.ddpg.minibatch, sample_generator_),
                                       &sample_generator_, total_updates_ - attempt_first_update_);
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
    pending_[i].Clear();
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
      actions = ActingActor()
                    ->forward(RowTensor(obs_flat, static_cast<long>(active.size()), no))
                    .contiguous();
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
        Store(i, obs_flat.data() + no * k, action_flat.data(), static_cast<float>(r.reward),
              next_flat.data(), terminal, r.done());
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
    const long window =
        std::min<long>(setup_.training.average_window, static_cast<long>(history_.size()));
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

}  // namespace titanrl
