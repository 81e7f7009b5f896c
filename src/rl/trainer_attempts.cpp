// What the trainer keeps to start over: the best checkpoint's agent
// (training.revert_margin_flights puts the agent back to it) and the replay buffer before the
// first episode (training.attempt_episodes starts each attempt from it, with a fresh agent).
#include <spdlog/spdlog.h>

#include "rl/agent_archive.h"
#include "rl/trainer.h"
#include "util/error.h"

namespace titanrl {

std::string Trainer::AgentSnapshot() const {
  torch::serialize::OutputArchive a;
  WriteAgent(a, *agent_);
  return ArchiveBytes(a);
}

void Trainer::RestoreAgent(const std::string& snapshot) {
  torch::serialize::InputArchive a = ArchiveOf(snapshot);
  ReadAgent(a, *agent_);
}

void Trainer::KeepOrRevert(bool best, double score) {
  const double margin = setup_.training.revert_margin_flights;
  if (margin <= 0.0) return;
  if (best) {
    best_agent_ = AgentSnapshot();
  } else if (score < best_return_ - margin && !best_agent_.empty()) {
    RestoreAgent(best_agent_);
    ++reverts_;
    spdlog::info(
        "{}episode {}: selection score {:.3f} is more than {} below the best ({:.3f}, episode "
        "{}): the agent goes back to that checkpoint's",
        setup_.log_prefix, episodes_, score, margin, best_return_, best_episode_);
  }
}

bool Trainer::AttemptDue() const {
  const long every = setup_.training.attempt_episodes;
  return every > 0 && episodes_ - attempt_first_episode_ >= every;
}

void Trainer::StartAttempt() {
  const std::uint64_t agent_seed = rng_();
  agent_ = MakeAgent(agent_seed);
  torch::serialize::InputArchive start = ArchiveOf(attempt_start_);
  replay_->Load(start);
  if (!setup_.demonstrations.empty()) LearnFromDemonstrations(false, true);
  for (auto& n : noise_) {
    n.sigma = setup_.noise.sigma;
    n.Reset(n.state.size());
  }
  ++attempts_;
  attempt_first_episode_ = episodes_;
  attempt_first_update_ = total_updates_;
  evaluated_updates_ = -1;  // the next checkpoint judges the new attempt's agent
  spdlog::info(
      "{}episode {}: attempt {} starts: a fresh agent (weights seeded {}), the replay buffer as "
      "before the first episode",
      setup_.log_prefix, episodes_, attempts_, agent_seed);
}

void Trainer::WriteSnapshots(torch::serialize::OutputArchive& a) const {
  const TrainingOptions& t = setup_.training;
  if (t.revert_margin_flights > 0.0) {
    a.write("best.agent", BytesTensor(best_agent_));
    a.write("counters.reverts", torch::tensor({reverts_}, torch::kLong));
  }
  if (t.attempt_episodes > 0) {
    a.write("attempt.start", BytesTensor(attempt_start_));
    a.write(
        "attempt.counters",
        torch::tensor({attempts_, attempt_first_episode_, attempt_first_update_}, torch::kLong));
  }
}

void Trainer::ReadSnapshots(torch::serialize::InputArchive& a, const std::string& path) {
  const TrainingOptions& t = setup_.training;
  if (t.revert_margin_flights > 0.0) {
    torch::Tensor agent, reverts;
    a.read("best.agent", agent);
    a.read("counters.reverts", reverts);
    if (reverts.numel() != 1 || reverts[0].item<long>() < 0) {
      throw InputError(path + ": counters.reverts must be one count >= 0");
    }
    best_agent_ = TensorBytes(agent, "best.agent");
    reverts_ = reverts[0].item<long>();
    if (!best_agent_.empty()) {  // a bad snapshot fails now, not at the first revert
      const std::string own = AgentSnapshot();
      RestoreAgent(best_agent_);
      RestoreAgent(own);
    }
  }
  if (t.attempt_episodes > 0) {
    torch::Tensor start, counters;
    a.read("attempt.start", start);
    a.read("attempt.counters", counters);
    if (counters.numel() != 3 || counters[0].item<long>() < 1 || counters[1].item<long>() < 0 ||
        counters[1].item<long>() > episodes_ || counters[2].item<long>() < 0 ||
        counters[2].item<long>() > total_updates_) {
      throw InputError(path +
                       ": attempt.counters must be the attempts (>= 1), and the episode and "
                       "update the last one started at (at most the checkpoint's)");
    }
    attempt_start_ = TensorBytes(start, "attempt.start");
    attempts_ = counters[0].item<long>();
    attempt_first_episode_ = counters[1].item<long>();
    attempt_first_update_ = counters[2].item<long>();
    torch::serialize::InputArchive snapshot = ArchiveOf(attempt_start_);  // a bad one fails now
    ReplayBuffer probe(replay_->capacity(), observations_,
                       static_cast<int>(envs_[0]->action_spec().size()), setup_.ddpg.n_step > 1);
    probe.Load(snapshot);
  }
}

}  // namespace titanrl
