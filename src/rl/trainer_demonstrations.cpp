#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "rl/tensor_rows.h"
#include "rl/trainer.h"

namespace titanrl {

namespace {
// The controls of `held` (a segment of current's schedule) before the flare: its own, except
// that where the plan ends with an approach and a flare, the last (open) segment is the
// flare's and the approach holds until the flare altitude.
Controls BeforeFlare(const DemonstrationPlan& current, const ControlSegment& held) {
  const std::vector<Controls>& controls = current.schedule.controls;
  if (current.flare_altitude_km >= 0.0 && std::isinf(held.until_s)) {
    return controls[controls.size() - 2];
  }
  return held.controls;
}

// The controls a demonstration's plan holds over the interval that starts at t_s at altitude
// h_km: its segment's, or, where the plan ends with an approach and a flare, the approach's
// until the flare altitude and the flare's from there on (*flaring latches).
Controls PlanControls(const DemonstrationPlan& current, double t_s, double h_km, bool* flaring) {
  if (current.flare_altitude_km >= 0.0) {
    *flaring = *flaring || h_km <= current.flare_altitude_km;
    if (*flaring) return current.schedule.controls.back();
  }
  return BeforeFlare(current, current.schedule.At(t_s));
}

// The time-weighted mean of the controls a demonstration's plan holds over [t_s, t_s + dt_s],
// its flare (where the plan has one) from the time the altitude, falling at ur_kms, crosses the
// flare altitude; that crossing latches *flaring once it falls inside the interval.
Controls MeanPlanControls(const DemonstrationPlan& current, double t_s, double dt_s, double h_km,
                          double ur_kms, bool* flaring) {
  const ControlSchedule& plan = current.schedule;
  const bool has_flare = current.flare_altitude_km >= 0.0;
  if (has_flare && (*flaring || h_km <= current.flare_altitude_km)) {
    *flaring = true;
    return plan.controls.back();
  }
  const double end_s = t_s + dt_s;
  double flare_s = end_s;  // where the flare starts inside the interval
  if (has_flare && ur_kms < 0.0) {
    flare_s = std::min(end_s, t_s + (h_km - current.flare_altitude_km) / -ur_kms);
  }
  Controls mean{0.0, 0.0};
  const auto add = [&](const Controls& u, double w) {
    mean.alpha_rad += w * u.alpha_rad;
    mean.thrust_n += w * u.thrust_n;
  };
  double t = t_s;
  while (t < flare_s) {
    const ControlSegment held = plan.At(t);
    double until = std::min(held.until_s, flare_s);
    if (!(until > t)) until = flare_s;  // a switch at t itself: the segment holds on
    add(BeforeFlare(current, held), (until - t) / dt_s);
    t = until;
  }
  if (flare_s < end_s) {
    add(plan.controls.back(), (end_s - flare_s) / dt_s);
    *flaring = true;
  }
  return mean;
}
}  // namespace

bool Trainer::FlyDemonstration(std::size_t d, bool seed_replay, CaseModels& models,
                               std::vector<float>* observations, std::vector<float>* actions) {
  const Demonstration& demo = setup_.demonstrations[d];
  LanderEnv& env = *eval_env_;
  Observation o;
  if (demo.flight_case) {
    env.SetModel(models.For(*demo.flight_case));
    o = env.ResetAt(demo.flight_case->initial_altitude_km, demo.flight_case->along_track_scale);
  } else {
    env.SetModel(setup_.model);
    o = env.Reset(0);
  }
  const StepResult r = FlyPlan(demo, env, o, seed_replay, observations, actions);
  if (seed_replay) {
    spdlog::info(
        "{}demonstration {}: {} steps, {} at t = {:.1f} s, {:.3f} m/s down, {:.3f} m/s along, "
        "heat load {:.4g}{}",
        setup_.log_prefix, d + 1, env.steps(), ToString(r.end), env.time_s(),
        r.touchdown_vertical_ms, r.touchdown_horizontal_ms, env.simulator().integrals().heat_load,
        demo.replanner ? " (closed loop)" : "");
  }
  return r.soft_landing;
}

StepResult Trainer::FlyPlan(const Demonstration& demo, LanderEnv& env, Observation o,
                            bool seed_replay, std::vector<float>* observations,
                            std::vector<float>* actions) {
  const BoxSpec& spec = envs_[0]->action_spec();
  const std::size_t na = spec.size();
  DemonstrationPlan current = demo.plan;
  const DemonstrationReplanner replan = demo.replanner ? demo.replanner() : nullptr;
  const std::vector<double>& altitudes_km = demo.replan_altitudes_km;
  std::size_t next_altitude = 0;
  double next_replan_s = env.time_s() + demo.replan_interval_s;  // the plan holds from the start
  pending_[0].Clear();
  bool flaring = false;
  std::vector<float> next(observations_);
  while (true) {
    const State& x = env.simulator().state();
    if (replan && !flaring) {
      // re-plan points: every interval above the first listed altitude, then each altitude
      const bool high = altitudes_km.empty() || x[0] > altitudes_km.front();
      bool due = high && env.time_s() >= next_replan_s;
      while (next_altitude < altitudes_km.size() && x[0] <= altitudes_km[next_altitude]) {
        due = true;
        ++next_altitude;
      }
      if (due) {
        if (std::optional<DemonstrationPlan> planned =
                replan(env.time_s(), x, env.simulator().propellant_left_kg()))
          current = *planned;
        next_replan_s = env.time_s() + demo.replan_interval_s;
      }
    }
    // the plan's controls over the interval (training.demonstration_hold), as a normalised action
    const Controls u =
        setup_.training.demonstration_hold == DemonstrationHold::kMean
            ? MeanPlanControls(current, env.time_s(), env.IntervalAt(x[0]), x[0], x[1], &flaring)
            : PlanControls(current, env.time_s(), x[0], &flaring);
    const double physical[2] = {u.alpha_rad, u.thrust_n};
    std::vector<double> action(na);
    std::vector<float> normalised(na);
    for (std::size_t j = 0; j < na; ++j) {
      action[j] = std::clamp(physical[j], spec.low[j], spec.high[j]);
      normalised[j] =
          static_cast<float>(2.0 * (action[j] - spec.low[j]) / (spec.high[j] - spec.low[j]) - 1.0);
    }
    const std::vector<float> row(o.begin(), o.end());
    const StepResult r = env.Step(action);
    for (int j = 0; j < observations_; ++j) next[j] = static_cast<float>(r.observation[j]);
    if (seed_replay) {
      Store(0, row.data(), normalised.data(), static_cast<float>(r.reward), next.data(),
            r.terminated, r.done());
    }
    observations->insert(observations->end(), row.begin(), row.end());
    actions->insert(actions->end(), normalised.begin(), normalised.end());
    o = r.observation;
    if (r.done()) return r;
  }
}

void Trainer::LearnFromDemonstrations(bool seed_replay, bool clone) {
  const std::size_t na = envs_[0]->action_spec().size();
  const bool soft_only = setup_.training.behaviour_cloning_soft_only;
  std::vector<float> demo_obs, demo_actions;
  CaseModels models(setup_.model->planet(), setup_.density_interpolation, setup_.model->vehicle());
  for (std::size_t d = 0; d < setup_.demonstrations.size(); ++d) {
    const std::size_t first_row = demo_obs.size() / observations_;
    if (!FlyDemonstration(d, seed_replay, models, &demo_obs, &demo_actions) && soft_only) {
      // the replay keeps the flight; cloning leaves it out
      demo_obs.resize(first_row * observations_);
      demo_actions.resize(first_row * na);
      if (seed_replay)
        spdlog::info("{}demonstration {}: not soft, not cloned", setup_.log_prefix, d + 1);
    }
  }
  eval_env_->SetModel(setup_.model);
  const long transitions = static_cast<long>(demo_obs.size() / observations_);
  if (transitions == 0 && soft_only) {
    throw std::runtime_error("training.behaviour_cloning_soft_only: none of the " +
                             std::to_string(setup_.demonstrations.size()) +
                             " demonstrations lands softly, so there is nothing to clone");
  }
  demo_observations_ = std::move(demo_obs);
  demo_actions_ = std::move(demo_actions);
  HoldToDemonstrations();
  if (clone && setup_.training.behaviour_cloning_steps > 0) {
    // the demonstrations alone: the expert labels join the cloning term only
    CloneActor(RowTensor(demo_observations_, transitions, observations_),
               RowTensor(demo_actions_, transitions, static_cast<std::int64_t>(na)));
  }
}

void Trainer::HoldToDemonstrations() {
  const auto na = static_cast<std::int64_t>(envs_[0]->action_spec().size());
  std::vector<float> x = demo_observations_, y = demo_actions_;
  x.insert(x.end(), label_observations_.begin(), label_observations_.end());
  y.insert(y.end(), label_actions_.begin(), label_actions_.end());
  const long rows = static_cast<long>(x.size() / observations_);
  agent_->SetDemonstrations(RowTensor(x, rows, observations_), RowTensor(y, rows, na),
                            setup_.training.behaviour_cloning_weight,
                            setup_.training.behaviour_cloning_half_life_updates);
}

void Trainer::CloneActor(const torch::Tensor& x, const torch::Tensor& y) {
  const long steps = setup_.training.behaviour_cloning_steps;
  const long transitions = x.size(0);
  torch::optim::Adam adam(agent_->actor->parameters(),
                          torch::optim::AdamOptions(setup_.training.behaviour_cloning_lr));
  double loss = 0.0;
  const long batch = setup_.training.behaviour_cloning_minibatch;
  for (long k = 0; k < steps; ++k) {
    adam.zero_grad();
    torch::Tensor l;
    if (batch > 0 && batch < transitions) {
      const torch::Tensor rows = torch::randint(transitions, {batch}, sample_generator_,
                                                torch::TensorOptions().dtype(torch::kLong));
      l = torch::mse_loss(agent_->actor->forward(x.index_select(0, rows)), y.index_select(0, rows));
    } else {
      l = torch::mse_loss(agent_->actor->forward(x), y);
    }
    l.backward();
    adam.step();
    loss = l.item<double>();
  }
  for (auto& p : agent_->actor->parameters()) p.mutable_grad() = torch::Tensor();
  HardUpdate(*agent_->actor_target, *agent_->actor);
  agent_->ResetPolicyAverage();
  spdlog::info(
      "{}behaviour cloning: {} Adam steps on {} demonstration transitions, final mean squared "
      "error {:.3g}",
      setup_.log_prefix, steps, transitions, loss);
}

}  // namespace titanrl
