// Expert labels on the states the policy visits (training.expert_label_flights): at each
// periodic checkpoint the deterministic policy flies cases of the label stream down to a drawn
// hand-over altitude, the case's optimum is solved from the state it reached, and that plan's
// flight joins the replay buffer and, where it lands softly, the demonstrations that the cloning
// term holds the actor to.

#include <spdlog/spdlog.h>

#include <chrono>
#include <sstream>
#include <stdexcept>
#include <string>

#include "rl/tensor_rows.h"
#include "rl/trainer.h"
#include "util/error.h"

namespace titanrl {

void Trainer::FlyExpertLabels() {
  const TrainingOptions& t = setup_.training;
  if (t.expert_label_flights == 0 || episodes_ <= t.expert_label_start_episode) return;
  if (!setup_.expert_planner) {
    throw std::logic_error("training.expert_label_flights: the trainer has no expert planner");
  }
  const std::size_t na = envs_[0]->action_spec().size();
  const std::size_t rows_before = label_observations_.size();
  LanderEnv& env = *eval_env_;
  Actor& actor = agent_->policy();
  std::uniform_real_distribution<double> handover(t.expert_label_min_altitude_km,
                                                  t.expert_label_max_altitude_km);
  for (long k = 0; k < t.expert_label_flights; ++k) {
    const FlightCase flight_case = DrawCase(setup_.dispersions, setup_.nominal_case, label_rng_);
    const double handover_km = handover(label_rng_);
    const long number = ++label_flights_;
    const std::shared_ptr<const FlightModel> model = case_models_->For(flight_case);
    env.SetModel(model);
    Observation o = env.ResetAt(flight_case.initial_altitude_km, flight_case.along_track_scale);
    double reward = 0.0;
    const EpisodeEnd ended = FlyActor(actor, env, &o, handover_km, &reward).end;
    const std::string what =
        fmt::format("{} x{:.3f}, hand-over at {:.2f} km", flight_case.atmosphere_table,
                    flight_case.density_scale, handover_km);
    if (ended != EpisodeEnd::kNone) {
      spdlog::info(
          "{}expert label {} ({}): the policy's flight ended above it ({} at t = {:.1f} s)",
          setup_.log_prefix, number, what, ToString(ended), env.time_s());
      continue;
    }
    const double t_s = env.time_s();
    const State x = env.simulator().state();
    const auto start = std::chrono::steady_clock::now();
    std::optional<DemonstrationPlan> plan =
        setup_.expert_planner(model, t_s, x, env.simulator().propellant_left_kg());
    const double solve_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!plan) {
      spdlog::info("{}expert label {} ({}, t = {:.1f} s): no usable solve ({:.1f} s)",
                   setup_.log_prefix, number, what, t_s, solve_s);
      continue;
    }
    Demonstration label;
    label.plan = std::move(*plan);
    const std::size_t first_row = label_observations_.size() / observations_;
    const StepResult r = FlyPlan(label, env, o, true, &label_observations_, &label_actions_);
    const std::size_t steps = label_observations_.size() / observations_ - first_row;
    if (r.soft_landing) {
      ++labels_cloned_;
    } else {  // the replay keeps the flight; cloning leaves it out
      label_observations_.resize(first_row * observations_);
      label_actions_.resize(first_row * na);
    }
    spdlog::info(
        "{}expert label {} ({}, t = {:.1f} s): solved in {:.1f} s; its plan flies {} steps, {} "
        "at {:.3f} m/s down, {:.3f} m/s along{}",
        setup_.log_prefix, number, what, t_s, solve_s, steps, ToString(r.end),
        r.touchdown_vertical_ms, r.touchdown_horizontal_ms,
        r.soft_landing ? "" : ": not soft, not cloned");
  }
  env.SetModel(setup_.model);
  if (label_observations_.size() > rows_before) HoldToDemonstrations();
}

void Trainer::WriteExpertLabels(torch::serialize::OutputArchive& a) const {
  if (setup_.training.expert_label_flights == 0) return;
  const auto na = static_cast<std::int64_t>(envs_[0]->action_spec().size());
  const auto rows = static_cast<std::int64_t>(label_observations_.size() / observations_);
  a.write("expert_labels.observations", RowTensor(label_observations_, rows, observations_));
  a.write("expert_labels.actions", RowTensor(label_actions_, rows, na));
  a.write("expert_labels.counters", torch::tensor({label_flights_, labels_cloned_}, torch::kLong));
  std::ostringstream rng;
  rng << label_rng_;
  a.write("rng.labels", c10::IValue(rng.str()));
}

void Trainer::ReadExpertLabels(torch::serialize::InputArchive& a, const std::string& path) {
  if (setup_.training.expert_label_flights == 0) return;
  const auto na = static_cast<std::int64_t>(envs_[0]->action_spec().size());
  torch::Tensor x, y, counters;
  a.read("expert_labels.observations", x);
  a.read("expert_labels.actions", y);
  a.read("expert_labels.counters", counters);
  if (x.dim() != 2 || x.size(1) != observations_ || y.dim() != 2 || y.size(1) != na ||
      x.size(0) != y.size(0) || x.scalar_type() != torch::kFloat32 ||
      y.scalar_type() != torch::kFloat32 || counters.numel() != 2 ||
      counters.scalar_type() != torch::kLong) {
    throw InputError(path + ": expert_labels must hold rows of " + std::to_string(observations_) +
                     " observations and " + std::to_string(na) +
                     " actions (float32) and 2 counters");
  }
  if (x.size(0) > 0 &&
      (!torch::isfinite(x).all().item<bool>() || !torch::isfinite(y).all().item<bool>() ||
       y.abs().max().item<float>() > 1.0f)) {
    throw InputError(path + ": expert_labels must be finite, with actions in [-1, 1]");
  }
  const torch::Tensor xc = x.contiguous(), yc = y.contiguous();
  label_observations_.assign(xc.data_ptr<float>(), xc.data_ptr<float>() + xc.numel());
  label_actions_.assign(yc.data_ptr<float>(), yc.data_ptr<float>() + yc.numel());
  label_flights_ = counters[0].item<long>();
  labels_cloned_ = counters[1].item<long>();
  if (labels_cloned_ < 0 || label_flights_ < labels_cloned_) {
    throw InputError(path + ": expert_labels.counters must be flights >= cloned >= 0");
  }
  c10::IValue rng;
  a.read("rng.labels", rng);
  std::istringstream(rng.toStringRef()) >> label_rng_;
}

}  // namespace titanrl
