#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rl/tensor_rows.h"
#include "rl/trainer.h"
#include "rl/training_curve.h"
#include "util/error.h"
#include "util/files.h"
#include "util/parse.h"
#include "util/plot.h"
#include "util/zip_archive.h"

namespace titanrl {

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

std::vector<RolloutResult> Trainer::FlyDeterministic(Actor& actor,
                                                     std::vector<std::unique_ptr<LanderEnv>>& envs,
                                                     const std::vector<FlightCase>& cases) {
  const std::size_t count = envs.size();
  std::vector<RolloutResult> out(count);
  std::vector<Observation> obs;
  for (std::size_t k = 0; k < count; ++k) {
    obs.push_back(envs[k]->ResetAt(cases[k].initial_altitude_km, cases[k].along_track_scale));
  }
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
    const torch::Tensor a = actor
                                ->ToPhysical(actor->forward(RowTensor(
                                    flat, static_cast<long>(active.size()), observations_)))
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

SelectionResult Trainer::EvaluateForSelection() { return EvaluateForSelection(agent_->policy()); }

SelectionResult Trainer::EvaluateForSelection(Actor& actor) {
  SelectionResult e;
  e.nominal = RolloutWith(actor, nullptr);
  e.cases = static_cast<long>(selection_envs_.size());
  if (e.cases == 0) {
    e.score = e.nominal.reward;
    return e;
  }
  for (const RolloutResult& r : FlyDeterministic(actor, selection_envs_, selection_cases_)) {
    e.successes += r.soft;
    e.mean_return += r.reward / e.cases;
    e.mean_heat_load += r.heat_load / e.cases;
  }
  if (e.nominal.soft && e.successes == e.cases && !tiebreak_envs_.empty()) {
    e.tiebreak_cases = static_cast<long>(tiebreak_envs_.size());
    for (const RolloutResult& r : FlyDeterministic(actor, tiebreak_envs_, tiebreak_cases_)) {
      e.tiebreak_successes += r.soft;
    }
  }
  const double all_return = (e.nominal.reward + e.mean_return * e.cases) / (e.cases + 1);
  // a soft nominal landing first (it outweighs every dispersed case), then the dispersed ones,
  // then the tie-break cases that only a checkpoint landing all of those flies
  e.score =
      static_cast<double>(e.successes + (e.nominal.soft ? e.cases + 1 : 0) + e.tiebreak_successes) +
      all_return / 1000.0;
  return e;
}

RolloutResult Trainer::Rollout(TrajectoryObserver* observer) {
  return RolloutWith(agent_->policy(), observer);
}

RolloutResult Trainer::RolloutWith(Actor& actor, TrajectoryObserver* observer) {
  RolloutResult out;
  LanderEnv& env = *eval_env_;
  Observation o = env.Reset(0);
  const StepResult last =
      FlyActor(actor, env, &o, -std::numeric_limits<double>::infinity(), &out.reward, observer);
  FinishRollout(env, last, &out);
  return out;
}

StepResult Trainer::FlyActor(Actor& actor, LanderEnv& env, Observation* o, double stop_altitude_km,
                             double* reward, TrajectoryObserver* observer) {
  const BoxSpec& spec = env.action_spec();
  torch::NoGradGuard no_grad;
  StepResult r;
  while (!(env.simulator().state()[0] <= stop_altitude_km)) {
    const torch::Tensor a = actor->ToPhysical(actor->forward(ObservationRow(*o))).reshape({-1});
    std::vector<double> physical(spec.size());
    for (std::size_t j = 0; j < spec.size(); ++j) physical[j] = a[j].item<double>();
    r = env.Step(physical, observer);
    *reward += r.reward;
    *o = r.observation;
    if (r.done()) break;
  }
  return r;
}

}  // namespace titanrl
