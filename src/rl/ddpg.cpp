#include "rl/ddpg.h"

#include <cmath>

namespace titanrl {

ReplayBuffer::ReplayBuffer(std::int64_t capacity, int observations, int actions)
    : capacity_(capacity) {
  const auto f = torch::TensorOptions().dtype(torch::kFloat32);
  observation_ = torch::zeros({capacity, observations}, f);
  action_ = torch::zeros({capacity, actions}, f);
  reward_ = torch::zeros({capacity, 1}, f);
  next_observation_ = torch::zeros({capacity, observations}, f);
  done_ = torch::zeros({capacity, 1}, f);
}

void ReplayBuffer::Add(const float* observation, const float* action, float reward,
                       const float* next_observation, bool done) {
  const std::int64_t no = observation_.size(1), na = action_.size(1);
  std::copy(observation, observation + no, observation_.data_ptr<float>() + next_ * no);
  std::copy(action, action + na, action_.data_ptr<float>() + next_ * na);
  reward_.data_ptr<float>()[next_] = reward;
  std::copy(next_observation, next_observation + no, next_observation_.data_ptr<float>() + next_ * no);
  done_.data_ptr<float>()[next_] = done ? 1.0f : 0.0f;
  next_ = (next_ + 1) % capacity_;
  size_ = std::min(size_ + 1, capacity_);
}

Batch ReplayBuffer::Sample(std::int64_t count, torch::Generator& generator) const {
  const torch::Tensor index = torch::randint(0, size_, {count}, generator, torch::kLong);
  return {observation_.index_select(0, index), action_.index_select(0, index),
          reward_.index_select(0, index), next_observation_.index_select(0, index),
          done_.index_select(0, index)};
}

void ReplayBuffer::Save(torch::serialize::OutputArchive& a) const {
  // only the filled rows: a fresh 1e6 buffer would otherwise write 40 MB of zeros
  a.write("replay.observation", observation_.narrow(0, 0, size_));
  a.write("replay.action", action_.narrow(0, 0, size_));
  a.write("replay.reward", reward_.narrow(0, 0, size_));
  a.write("replay.next_observation", next_observation_.narrow(0, 0, size_));
  a.write("replay.done", done_.narrow(0, 0, size_));
  a.write("replay.counters", torch::tensor({capacity_, size_, next_}, torch::kLong));
}

void ReplayBuffer::Load(torch::serialize::InputArchive& a) {
  torch::Tensor counters;
  a.read("replay.counters", counters);
  const std::int64_t capacity = counters[0].item<std::int64_t>();
  const std::int64_t size = counters[1].item<std::int64_t>();
  const std::int64_t next = counters[2].item<std::int64_t>();
  if (capacity != capacity_ || size < 0 || size > capacity || next < 0 || next >= capacity) {
    throw std::invalid_argument("replay buffer of capacity " + std::to_string(capacity) +
                                " does not fit this one of capacity " + std::to_string(capacity_));
  }
  auto read = [&](const char* key, torch::Tensor& into) {
    torch::Tensor t;
    a.read(key, t);
    if (t.dim() != 2 || t.size(0) != size || t.size(1) != into.size(1)) {
      throw std::invalid_argument(std::string(key) + " has the wrong shape");
    }
    into.narrow(0, 0, size).copy_(t);
  };
  read("replay.observation", observation_);
  read("replay.action", action_);
  read("replay.reward", reward_);
  read("replay.next_observation", next_observation_);
  read("replay.done", done_);
  size_ = size;
  next_ = next;
}

std::vector<double> OrnsteinUhlenbeck::Sample(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (double& x : state) x += theta * (mean - x) + sigma * normal(rng);
  sigma = std::max(sigma_min, sigma * (1.0 - sigma_decay));
  return state;
}

FusedAdam::FusedAdam(std::vector<torch::Tensor> parameters, double lr, double beta1, double beta2,
                     double eps)
    : params_(std::move(parameters)), lr_(lr), beta1_(beta1), beta2_(beta2), eps_(eps) {
  for (const auto& p : params_) {
    m_.push_back(torch::zeros_like(p));
    v_.push_back(torch::zeros_like(p));
  }
}

void FusedAdam::zero_grad() {
  for (auto& p : params_) {
    if (p.grad().defined()) p.mutable_grad().zero_();
  }
}

void FusedAdam::step() {
  std::vector<torch::Tensor> grads;
  grads.reserve(params_.size());
  for (const auto& p : params_) grads.push_back(p.grad());
  step(grads);
}

void FusedAdam::step(const std::vector<torch::Tensor>& grads) {
  torch::NoGradGuard no_grad;
  ++step_;
  const double c1 = 1.0 - std::pow(beta1_, static_cast<double>(step_));
  const double c2 = 1.0 - std::pow(beta2_, static_cast<double>(step_));
  at::_foreach_mul_(m_, beta1_);
  at::_foreach_add_(m_, grads, 1.0 - beta1_);
  at::_foreach_mul_(v_, beta2_);
  at::_foreach_addcmul_(v_, grads, grads, 1.0 - beta2_);
  std::vector<torch::Tensor> denom = at::_foreach_sqrt(v_);
  at::_foreach_div_(denom, std::sqrt(c2));
  at::_foreach_add_(denom, eps_);
  at::_foreach_addcdiv_(params_, m_, denom, -lr_ / c1);
}

void FusedAdam::Save(torch::serialize::OutputArchive& a, const std::string& prefix) const {
  for (std::size_t i = 0; i < m_.size(); ++i) {
    a.write(prefix + ".m" + std::to_string(i), m_[i]);
    a.write(prefix + ".v" + std::to_string(i), v_[i]);
  }
  a.write(prefix + ".step", torch::tensor({step_}, torch::kLong));
}

void FusedAdam::Load(torch::serialize::InputArchive& a, const std::string& prefix) {
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < m_.size(); ++i) {
    torch::Tensor m, v;
    a.read(prefix + ".m" + std::to_string(i), m);
    a.read(prefix + ".v" + std::to_string(i), v);
    m_[i].copy_(m);
    v_[i].copy_(v);
  }
  torch::Tensor step;
  a.read(prefix + ".step", step);
  step_ = step[0].item<std::int64_t>();
}

DdpgAgent::DdpgAgent(int observations, int actions, const PolicyScaling& scaling, DdpgOptions options)
    : options_(options) {
  actor = Actor(observations, actions, options.hidden, scaling);
  actor_target = Actor(observations, actions, options.hidden, scaling);
  critic = Critic(observations, actions, options.hidden, scaling);
  critic_target = Critic(observations, actions, options.hidden, scaling);
  HardUpdate(*actor_target, *actor);
  HardUpdate(*critic_target, *critic);
  actor_params_ = actor->parameters();
  actor_target_params_ = actor_target->parameters();
  critic_params_ = critic->parameters();
  critic_target_params_ = critic_target->parameters();
  actor_optimizer = std::make_unique<FusedAdam>(actor_params_, options.actor_lr);
  critic_optimizer = std::make_unique<FusedAdam>(critic_params_, options.critic_lr);
}

torch::Tensor DdpgAgent::Target(const Batch& b) {
  torch::NoGradGuard no_grad;
  return b.reward + options_.discount * (1.0 - b.done) *
                        critic_target->forward(b.next_observation, actor_target->forward(b.next_observation));
}

void DdpgAgent::SoftUpdateTargets() {
  // all tensors of a network in two multi-tensor calls
  torch::NoGradGuard no_grad;
  at::_foreach_mul_(actor_target_params_, 1.0 - options_.tau);
  at::_foreach_add_(actor_target_params_, actor_params_, options_.tau);
  at::_foreach_mul_(critic_target_params_, 1.0 - options_.tau);
  at::_foreach_add_(critic_target_params_, critic_params_, options_.tau);
}

// Scales gradients to a total norm of at most max_norm (torch::nn::utils::clip_grad_norm_).
void ClipGradients(std::vector<torch::Tensor>& grads, double max_norm) {
  if (max_norm <= 0.0) return;
  double total = 0.0;
  for (const auto& g : grads) total += g.pow(2).sum().item<double>();
  const double coefficient = max_norm / (std::sqrt(total) + 1e-6);
  if (coefficient < 1.0) at::_foreach_mul_(grads, coefficient);
}

std::vector<torch::Tensor> DdpgAgent::CriticGradients(const Batch& b, const torch::Tensor& y, double* loss) {
  // z1 = Wo x + bo + Wa a + ba, h1 = relu(z1), h2 = relu(W2 h1 + b2), q = W3 h2 + b3;
  // loss = mean((q - y)^2)
  torch::NoGradGuard no_grad;
  CriticImpl& c = *critic;
  const double rows = static_cast<double>(b.observation.size(0));
  const torch::Tensor x =
      c.observation_gain * torch::asinh((b.observation - c.observation_offset) / c.observation_scale);
  torch::Tensor z1 = at::addmm(c.observation_branch->bias, x, c.observation_branch->weight.t());
  z1.addmm_(b.action, c.action_branch->weight.t()).add_(c.action_branch->bias);
  const torch::Tensor h1 = at::relu(z1);
  const torch::Tensor h2 = at::relu(at::addmm(c.l2->bias, h1, c.l2->weight.t()));
  const torch::Tensor diff = at::addmm(c.l3->bias, h2, c.l3->weight.t()) - y;
  if (loss != nullptr) *loss = diff.pow(2).mean().item<double>();
  const torch::Tensor dq = diff * (2.0 / rows);
  const torch::Tensor dz2 = at::threshold_backward(dq.mm(c.l3->weight), h2, 0);
  const torch::Tensor dz1 = at::threshold_backward(dz2.mm(c.l2->weight), h1, 0);
  const torch::Tensor db1 = dz1.sum(0);
  // the order of critic->parameters()
  return {dz1.t().mm(x), db1, dz1.t().mm(b.action), db1, dz2.t().mm(h1), dz2.sum(0), dq.t().mm(h2), dq.sum(0)};
}

std::vector<torch::Tensor> DdpgAgent::ActorGradients(const Batch& b, double* loss) {
  // a1 = relu(W1 x + b1), a2 = relu(W2 a1 + b2), pre = W3 a2 + b3, act = tanh(pre);
  // loss = -mean(Q(x, act)) + penalty mean(pre^2)
  torch::NoGradGuard no_grad;
  CriticImpl& c = *critic;
  ActorImpl& a = *actor;
  const double rows = static_cast<double>(b.observation.size(0));
  const torch::Tensor xa =
      a.observation_gain * torch::asinh((b.observation - a.observation_offset) / a.observation_scale);
  const torch::Tensor a1 = at::relu(at::addmm(a.l1->bias, xa, a.l1->weight.t()));
  const torch::Tensor a2 = at::relu(at::addmm(a.l2->bias, a1, a.l2->weight.t()));
  const torch::Tensor pre = at::addmm(a.l3->bias, a2, a.l3->weight.t());
  const torch::Tensor act = at::tanh(pre);
  const torch::Tensor x =
      c.observation_gain * torch::asinh((b.observation - c.observation_offset) / c.observation_scale);
  torch::Tensor z1 = at::addmm(c.observation_branch->bias, x, c.observation_branch->weight.t());
  z1.addmm_(act, c.action_branch->weight.t()).add_(c.action_branch->bias);
  const torch::Tensor h1 = at::relu(z1);
  const torch::Tensor h2 = at::relu(at::addmm(c.l2->bias, h1, c.l2->weight.t()));
  const double penalty = options_.preactivation_penalty;
  if (loss != nullptr) {
    const torch::Tensor q = at::addmm(c.l3->bias, h2, c.l3->weight.t());
    *loss = -q.mean().item<double>() + (penalty > 0.0 ? penalty * pre.pow(2).mean().item<double>() : 0.0);
  }
  // dLoss/dq = -1 / rows on every row
  const torch::Tensor dh2 = c.l3->weight.expand({b.observation.size(0), c.l3->weight.size(1)}) * (-1.0 / rows);
  const torch::Tensor dz2 = at::threshold_backward(dh2, h2, 0);
  const torch::Tensor dz1 = at::threshold_backward(dz2.mm(c.l2->weight), h1, 0);
  torch::Tensor dpre = dz1.mm(c.action_branch->weight) * (1.0 - act * act);
  if (penalty > 0.0) dpre.add_(pre, 2.0 * penalty / static_cast<double>(pre.numel()));
  const torch::Tensor dy2 = at::threshold_backward(dpre.mm(a.l3->weight), a2, 0);
  const torch::Tensor dy1 = at::threshold_backward(dy2.mm(a.l2->weight), a1, 0);
  return {dy1.t().mm(xa), dy1.sum(0), dy2.t().mm(a1), dy2.sum(0), dpre.t().mm(a2), dpre.sum(0)};
}

UpdateStats DdpgAgent::Update(const Batch& b) {
  UpdateStats stats;
  const torch::Tensor y = Target(b);
  std::vector<torch::Tensor> critic_grads = CriticGradients(b, y, &stats.critic_loss);
  ClipGradients(critic_grads, options_.grad_clip_norm);
  critic_optimizer->step(critic_grads);
  // the actor follows the critic just updated
  std::vector<torch::Tensor> actor_grads = ActorGradients(b, &stats.actor_loss);
  ClipGradients(actor_grads, options_.grad_clip_norm);
  actor_optimizer->step(actor_grads);
  SoftUpdateTargets();
  return stats;
}

UpdateStats DdpgAgent::UpdateWithAutograd(const Batch& b) {
  UpdateStats stats;
  const torch::Tensor target = Target(b);
  const torch::Tensor critic_loss = torch::mse_loss(critic->forward(b.observation, b.action), target);
  critic_optimizer->zero_grad();
  critic_loss.backward();
  if (options_.grad_clip_norm > 0.0) {
    torch::nn::utils::clip_grad_norm_(critic->parameters(), options_.grad_clip_norm);
  }
  critic_optimizer->step();
  torch::Tensor actor_loss;
  if (options_.preactivation_penalty > 0.0) {
    const torch::Tensor pre = actor->PreActivation(b.observation);
    actor_loss = -critic->forward(b.observation, torch::tanh(pre)).mean() +
                 options_.preactivation_penalty * pre.pow(2).mean();
  } else {
    actor_loss = -critic->forward(b.observation, actor->forward(b.observation)).mean();
  }
  actor_optimizer->zero_grad();
  actor_loss.backward();
  if (options_.grad_clip_norm > 0.0) {
    torch::nn::utils::clip_grad_norm_(actor->parameters(), options_.grad_clip_norm);
  }
  actor_optimizer->step();
  SoftUpdateTargets();
  stats.critic_loss = critic_loss.item<double>();
  stats.actor_loss = actor_loss.item<double>();
  return stats;
}

std::vector<double> DdpgAgent::Act(const std::vector<double>& observation) {
  torch::NoGradGuard no_grad;
  const torch::Tensor obs =
      torch::tensor(std::vector<float>(observation.begin(), observation.end())).reshape({1, -1});
  const torch::Tensor a = actor->forward(obs).reshape({-1});
  return std::vector<double>(a.data_ptr<float>(), a.data_ptr<float>() + a.numel());
}

}  // namespace titanrl
