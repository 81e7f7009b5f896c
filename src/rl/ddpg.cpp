#include "rl/ddpg.h"

#include <cmath>

namespace titanrl {

ReplayBuffer::ReplayBuffer(std::int64_t capacity, int observations, int actions, bool discounts)
    : capacity_(capacity) {
  const auto f = torch::TensorOptions().dtype(torch::kFloat32);
  observation_ = torch::zeros({capacity, observations}, f);
  action_ = torch::zeros({capacity, actions}, f);
  reward_ = torch::zeros({capacity, 1}, f);
  next_observation_ = torch::zeros({capacity, observations}, f);
  done_ = torch::zeros({capacity, 1}, f);
  if (discounts) discount_ = torch::zeros({capacity, 1}, f);
}

void ReplayBuffer::Add(const float* observation, const float* action, float reward,
                       const float* next_observation, bool done, float discount) {
  const std::int64_t no = observation_.size(1), na = action_.size(1);
  std::copy(observation, observation + no, observation_.data_ptr<float>() + next_ * no);
  std::copy(action, action + na, action_.data_ptr<float>() + next_ * na);
  reward_.data_ptr<float>()[next_] = reward;
  std::copy(next_observation, next_observation + no,
            next_observation_.data_ptr<float>() + next_ * no);
  done_.data_ptr<float>()[next_] = done ? 1.0f : 0.0f;
  if (discount_.defined()) discount_.data_ptr<float>()[next_] = discount;
  next_ = (next_ + 1) % capacity_;
  size_ = std::min(size_ + 1, capacity_);
}

Batch ReplayBuffer::Sample(std::int64_t count, torch::Generator& generator) const {
  const torch::Tensor index = torch::randint(0, size_, {count}, generator, torch::kLong);
  Batch b{observation_.index_select(0, index), action_.index_select(0, index),
          reward_.index_select(0, index),      next_observation_.index_select(0, index),
          done_.index_select(0, index),        torch::Tensor()};
  if (discount_.defined()) b.discount = discount_.index_select(0, index);
  return b;
}

void NStepQueue::Push(ReplayBuffer& buffer, const float* observation, const float* action,
                      float reward, const float* next_observation, bool terminal, bool end) {
  if (n_ == 1) {  // nothing to hold: the step is its own return
    buffer.Add(observation, action, reward, next_observation, terminal,
               static_cast<float>(discount_));
    return;
  }
  held_.push_back({std::vector<float>(observation, observation + observations_),
                   std::vector<float>(action, action + actions_), reward});
  // the oldest held step: its return over the held rewards and the factor discount^m
  auto write_oldest = [&] {
    double ret = 0.0, factor = 1.0;
    for (const Step& p : held_) {
      ret += factor * p.reward;
      factor *= discount_;
    }
    buffer.Add(held_.front().observation.data(), held_.front().action.data(),
               static_cast<float>(ret), next_observation, terminal, static_cast<float>(factor));
    held_.erase(held_.begin());
  };
  if (static_cast<int>(held_.size()) == n_) write_oldest();
  if (end) {
    while (!held_.empty()) write_oldest();
  }
}

void ReplayBuffer::Save(torch::serialize::OutputArchive& a) const {
  a.write("replay.observation", observation_.narrow(0, 0, size_).clone());
  a.write("replay.action", action_.narrow(0, 0, size_).clone());
  a.write("replay.reward", reward_.narrow(0, 0, size_).clone());
  a.write("replay.next_observation", next_observation_.narrow(0, 0, size_).clone());
  a.write("replay.done", done_.narrow(0, 0, size_).clone());
  if (discount_.defined()) a.write("replay.discount", discount_.narrow(0, 0, size_).clone());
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
    if (!torch::isfinite(t).all().item<bool>())
      throw std::invalid_argument(std::string(key) + " holds non-finite values");
    into.narrow(0, 0, size).copy_(t);
  };
  read("replay.observation", observation_);
  read("replay.action", action_);
  read("replay.reward", reward_);
  read("replay.next_observation", next_observation_);
  read("replay.done", done_);
  if (discount_.defined()) read("replay.discount", discount_);
  size_ = size;
  next_ = next;
}

std::vector<double> OrnsteinUhlenbeck::Sample(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (double& x : state) x += theta * (mean - x) + sigma * normal(rng);
  sigma = std::max(sigma_min, sigma * (1.0 - sigma_decay));
  return state;
}

namespace {
// Views of `flat` with the shapes of `like`, in order.
std::vector<torch::Tensor> ViewsLike(const torch::Tensor& flat,
                                     const std::vector<torch::Tensor>& like) {
  std::vector<torch::Tensor> views;
  std::int64_t offset = 0;
  for (const auto& t : like) {
    views.push_back(flat.narrow(0, offset, t.numel()).view(t.sizes()));
    offset += t.numel();
  }
  return views;
}
}  // namespace

torch::Tensor FlattenParameters(const std::vector<torch::Tensor>& parameters) {
  torch::NoGradGuard no_grad;
  std::int64_t total = 0;
  for (const auto& p : parameters) total += p.numel();
  torch::Tensor flat = torch::empty({total}, parameters.at(0).options().requires_grad(false));
  std::int64_t offset = 0;
  for (torch::Tensor p : parameters) {  // a handle: set_ changes the module's tensor itself
    const std::int64_t n = p.numel();
    flat.narrow(0, offset, n).copy_(p.reshape({-1}));
    const std::vector<std::int64_t> sizes = p.sizes().vec();
    std::vector<std::int64_t> strides(sizes.size(), 1);
    for (int i = static_cast<int>(sizes.size()) - 2; i >= 0; --i)
      strides[i] = strides[i + 1] * sizes[i + 1];
    p.set_(flat.storage(), offset, sizes, strides);
    offset += n;
  }
  return flat;
}

FusedAdam::FusedAdam(std::vector<torch::Tensor> parameters, double lr, double beta1, double beta2,
                     double eps)
    : params_(std::move(parameters)), lr_(lr), beta1_(beta1), beta2_(beta2), eps_(eps) {
  flat_ = FlattenParameters(params_);
  flat_m_ = torch::zeros_like(flat_);
  flat_v_ = torch::zeros_like(flat_);
  flat_grad_ = torch::zeros_like(flat_);
  denom_ = torch::empty_like(flat_);
  m_ = ViewsLike(flat_m_, params_);
  v_ = ViewsLike(flat_v_, params_);
  grad_views_ = ViewsLike(flat_grad_, params_);
}

void FusedAdam::zero_grad() {
  for (auto& p : params_) {
    if (p.grad().defined()) p.mutable_grad().zero_();
  }
}

void FusedAdam::step() {
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < params_.size(); ++i) {
    const torch::Tensor& g = params_[i].grad();
    if (g.defined()) {
      grad_views_[i].copy_(g);
    } else {
      grad_views_[i].zero_();
    }
  }
  StepWithGradientBuffer();
}

void FusedAdam::step(const std::vector<torch::Tensor>& grads) {
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < params_.size(); ++i)
    grad_views_[i].copy_(grads.at(i).view(params_[i].sizes()));
  StepWithGradientBuffer();
}

void FusedAdam::StepWithGradientBuffer() {
  torch::NoGradGuard no_grad;
  ++step_;
  const double c1 = 1.0 - std::pow(beta1_, static_cast<double>(step_));
  const double c2 = 1.0 - std::pow(beta2_, static_cast<double>(step_));
  flat_m_.mul_(beta1_);
  flat_m_.add_(flat_grad_, 1.0 - beta1_);
  flat_v_.mul_(beta2_);
  flat_v_.addcmul_(flat_grad_, flat_grad_, 1.0 - beta2_);
  at::sqrt_out(denom_, flat_v_);
  denom_.div_(std::sqrt(c2));
  denom_.add_(eps_);
  flat_.addcdiv_(flat_m_, denom_, -lr_ / c1);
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
    if (m.sizes() != m_[i].sizes() || v.sizes() != v_[i].sizes() ||
        !torch::isfinite(m).all().item<bool>() || !torch::isfinite(v).all().item<bool>() ||
        (v < 0).any().item<bool>()) {
      throw std::invalid_argument(prefix + " moment " + std::to_string(i) +
                                  " has the wrong shape or values");
    }
    m_[i].copy_(m);
    v_[i].copy_(v);
  }
  torch::Tensor step;
  a.read(prefix + ".step", step);
  step_ = step[0].item<std::int64_t>();
}

DdpgAgent::DdpgAgent(int observations, int actions, const PolicyScaling& scaling,
                     DdpgOptions options)
    : options_(options) {
  actor = Actor(observations, actions, options.hidden, scaling);
  actor_target = Actor(observations, actions, options.hidden, scaling);
  critic = Critic(observations, actions, options.hidden, scaling);
  critic_target = Critic(observations, actions, options.hidden, scaling);
  HardUpdate(*actor_target, *actor);
  HardUpdate(*critic_target, *critic);
  actor_optimizer = std::make_unique<FusedAdam>(actor->parameters(), options.actor_lr);
  critic_optimizer = std::make_unique<FusedAdam>(critic->parameters(), options.critic_lr);
  actor_flat_ = actor_optimizer->flat_parameters();
  critic_flat_ = critic_optimizer->flat_parameters();
  actor_target_flat_ = FlattenParameters(actor_target->parameters());
  critic_target_flat_ = FlattenParameters(critic_target->parameters());
  if (twin()) {  // built after the others, so that DDPG's initial weights do not change
    critic2 = Critic(observations, actions, options.hidden, scaling);
    critic2_target = Critic(observations, actions, options.hidden, scaling);
    HardUpdate(*critic2_target, *critic2);
    critic2_optimizer = std::make_unique<FusedAdam>(critic2->parameters(), options.critic_lr);
    critic2_flat_ = critic2_optimizer->flat_parameters();
    critic2_target_flat_ = FlattenParameters(critic2_target->parameters());
  }
  if (options.policy_average_tau > 0.0) {  // built last: the others' initial weights do not change
    actor_average = Actor(observations, actions, options.hidden, scaling);
    actor_average_flat_ = FlattenParameters(actor_average->parameters());
    ResetPolicyAverage();
  }
}

void DdpgAgent::ResetPolicyAverage() {
  if (!actor_average) return;
  HardUpdate(*actor_average, *actor);
}

// All four networks are built from one PolicyScaling (and checkpoints restore the same
// buffers), so the scaled observation of a batch is computed once, with the actor's buffers.
torch::Tensor DdpgAgent::ScaledObservation(const torch::Tensor& observation) const {
  const ActorImpl& a = *actor;
  return a.observation_gain *
         torch::asinh((observation - a.observation_offset) / a.observation_scale);
}

torch::Tensor DdpgAgent::Target(const Batch& b, torch::Generator* generator) {
  torch::NoGradGuard no_grad;
  return TargetScaled(ScaledObservation(b.next_observation), b, generator);
}

namespace {
// A critic's forward pass on a scaled observation, as its module computes it (Linear is addmm).
torch::Tensor CriticScaled(CriticImpl& c, const torch::Tensor& x, const torch::Tensor& act) {
  const torch::Tensor h1 =
      (at::addmm(c.observation_branch->bias, x, c.observation_branch->weight.t()) +
       at::addmm(c.action_branch->bias, act, c.action_branch->weight.t()))
          .relu_();
  const torch::Tensor h2 = (at::addmm(c.l2->bias, h1, c.l2->weight.t())).relu_();
  return at::addmm(c.l3->bias, h2, c.l3->weight.t());
}
}  // namespace

torch::Tensor DdpgAgent::TargetScaled(const torch::Tensor& xn, const Batch& b,
                                      torch::Generator* generator) {
  torch::NoGradGuard no_grad;
  ActorImpl& a = *actor_target;
  const torch::Tensor a1 = (at::addmm(a.l1->bias, xn, a.l1->weight.t())).relu_();
  const torch::Tensor a2 = (at::addmm(a.l2->bias, a1, a.l2->weight.t())).relu_();
  torch::Tensor act = (at::addmm(a.l3->bias, a2, a.l3->weight.t())).tanh_();
  torch::Tensor q;
  if (twin()) {
    if (generator == nullptr)
      throw std::logic_error("TD3's target needs a generator for its noise");
    if (options_.target_noise > 0.0) {
      const double c = options_.target_noise_clip;
      const torch::Tensor noise =
          at::normal(0.0, options_.target_noise, act.sizes(), *generator).clamp_(-c, c);
      act = (act + noise).clamp_(-1.0, 1.0);
    }
    q = at::min(CriticScaled(*critic_target, xn, act), CriticScaled(*critic2_target, xn, act));
  } else {
    q = CriticScaled(*critic_target, xn, act);
  }
  if (b.discount.defined()) return b.reward + b.discount * (1.0 - b.done) * q;
  return b.reward + options_.discount * (1.0 - b.done) * q;
}

void DdpgAgent::SoftUpdateTargets() {
  torch::NoGradGuard no_grad;
  actor_target_flat_.mul_(1.0 - options_.tau).add_(actor_flat_, options_.tau);
  critic_target_flat_.mul_(1.0 - options_.tau).add_(critic_flat_, options_.tau);
  if (twin()) critic2_target_flat_.mul_(1.0 - options_.tau).add_(critic2_flat_, options_.tau);
}

// Scales gradients to a total norm of at most max_norm (torch::nn::utils::clip_grad_norm_).
void ClipGradients(std::vector<torch::Tensor>& grads, double max_norm) {
  if (max_norm <= 0.0) return;
  double total = 0.0;
  for (const auto& g : grads) total += g.pow(2).sum().item<double>();
  const double coefficient = max_norm / (std::sqrt(total) + 1e-6);
  if (coefficient < 1.0) at::_foreach_mul_(grads, coefficient);
}

const std::vector<torch::Tensor>& DdpgAgent::CriticGradients(const Batch& b, const torch::Tensor& y,
                                                             double* loss) {
  torch::NoGradGuard no_grad;
  return CriticGradientsScaled(*critic, *critic_optimizer, ScaledObservation(b.observation), b, y,
                               loss);
}

const std::vector<torch::Tensor>& DdpgAgent::CriticGradientsScaled(
    CriticImpl& c, FusedAdam& optimizer, const torch::Tensor& x, const Batch& b,
    const torch::Tensor& y, double* loss) {
  // z1 = Wo x + bo + Wa a + ba, h1 = relu(z1), h2 = relu(W2 h1 + b2), q = W3 h2 + b3;
  // loss = mean((q - y)^2)
  torch::NoGradGuard no_grad;
  const double rows = static_cast<double>(b.observation.size(0));
  torch::Tensor z1 = at::addmm(c.observation_branch->bias, x, c.observation_branch->weight.t());
  z1.addmm_(b.action, c.action_branch->weight.t()).add_(c.action_branch->bias);
  const torch::Tensor h1 = (z1).relu_();
  const torch::Tensor h2 = (at::addmm(c.l2->bias, h1, c.l2->weight.t())).relu_();
  const torch::Tensor diff = at::addmm(c.l3->bias, h2, c.l3->weight.t()) - y;
  if (loss != nullptr) *loss = diff.pow(2).mean().item<double>();
  const torch::Tensor dq = diff * (2.0 / rows);
  const torch::Tensor dz2 = at::threshold_backward(dq.mm(c.l3->weight), h2, 0);
  const torch::Tensor dz1 = at::threshold_backward(dz2.mm(c.l2->weight), h1, 0);
  // into the optimizer's buffer, in the order of critic->parameters()
  std::vector<torch::Tensor>& g = optimizer.gradient_views();
  at::mm_out(g[0], dz1.t(), x);
  at::sum_out(g[1], dz1, {0});
  at::mm_out(g[2], dz1.t(), b.action);
  g[3].copy_(g[1]);
  at::mm_out(g[4], dz2.t(), h1);
  at::sum_out(g[5], dz2, {0});
  at::mm_out(g[6], dq.t(), h2);
  at::sum_out(g[7], dq, {0});
  return g;
}

const std::vector<torch::Tensor>& DdpgAgent::ActorGradients(const Batch& b, double* loss) {
  torch::NoGradGuard no_grad;
  return ActorGradientsScaled(ScaledObservation(b.observation), loss, torch::Tensor(),
                              torch::Tensor());
}

const std::vector<torch::Tensor>& DdpgAgent::ActorGradients(const Batch& b,
                                                            const torch::Tensor& demo_observation,
                                                            const torch::Tensor& demo_action,
                                                            double* loss) {
  torch::NoGradGuard no_grad;
  return ActorGradientsScaled(ScaledObservation(b.observation), loss,
                              ScaledObservation(demo_observation), demo_action);
}

const std::vector<torch::Tensor>& DdpgAgent::ActorGradients(const Batch& b,
                                                            const torch::Tensor& noisy_observation,
                                                            double* loss) {
  torch::NoGradGuard no_grad;
  const bool temporal = options_.smoothness_temporal_weight > 0.0,
             spatial = options_.smoothness_spatial_weight > 0.0;
  return ActorGradientsScaled(ScaledObservation(b.observation), loss, torch::Tensor(),
                              torch::Tensor(),
                              temporal ? ScaledObservation(b.next_observation) : torch::Tensor(),
                              spatial ? ScaledObservation(noisy_observation) : torch::Tensor());
}

const std::vector<torch::Tensor>& DdpgAgent::ActorGradientsScaled(
    const torch::Tensor& x, double* loss, const torch::Tensor& demo_x,
    const torch::Tensor& demo_action, const torch::Tensor& next_x, const torch::Tensor& noisy_x) {
  // a1 = relu(W1 x + b1), a2 = relu(W2 a1 + b2), pre = W3 a2 + b3, act = tanh(pre);
  // loss = -mean(Q(x, act)) + penalty mean(pre^2) [+ w mean((act_d - a_d)^2) on demonstration
  // rows x_d, stacked below x so that one pass through the actor serves both]
  // [+ wt mean((act - act(x'))^2) + ws mean((act - act(x~))^2), the CAPS terms on the next and
  // the perturbed observations, stacked below those]
  torch::NoGradGuard no_grad;
  CriticImpl& c = *critic;
  ActorImpl& a = *actor;
  const std::int64_t rows = x.size(0);
  const bool demo = demo_x.defined(), temporal = next_x.defined(), spatial = noisy_x.defined();
  std::vector<torch::Tensor> stacked{x};
  if (demo) stacked.push_back(demo_x);
  const std::int64_t next_row = rows + (demo ? demo_x.size(0) : 0);
  if (temporal) stacked.push_back(next_x);
  const std::int64_t noisy_row = next_row + (temporal ? rows : 0);
  if (spatial) stacked.push_back(noisy_x);
  const torch::Tensor xa = stacked.size() > 1 ? torch::cat(stacked) : x;
  const torch::Tensor a1 = (at::addmm(a.l1->bias, xa, a.l1->weight.t())).relu_();
  const torch::Tensor a2 = (at::addmm(a.l2->bias, a1, a.l2->weight.t())).relu_();
  const torch::Tensor pre_all = at::addmm(a.l3->bias, a2, a.l3->weight.t());
  const torch::Tensor act_all = at::tanh(pre_all);
  const bool extra = stacked.size() > 1;
  const torch::Tensor pre = extra ? pre_all.narrow(0, 0, rows) : pre_all;
  const torch::Tensor act = extra ? act_all.narrow(0, 0, rows) : act_all;
  torch::Tensor z1 = at::addmm(c.observation_branch->bias, x, c.observation_branch->weight.t());
  z1.addmm_(act, c.action_branch->weight.t()).add_(c.action_branch->bias);
  const torch::Tensor h1 = (z1).relu_();
  const torch::Tensor h2 = (at::addmm(c.l2->bias, h1, c.l2->weight.t())).relu_();
  const double penalty = options_.preactivation_penalty;
  if (loss != nullptr) {
    const torch::Tensor q = at::addmm(c.l3->bias, h2, c.l3->weight.t());
    *loss = -q.mean().item<double>() +
            (penalty > 0.0 ? penalty * pre.pow(2).mean().item<double>() : 0.0);
  }
  // dLoss/dq = -1 / rows on every row
  const torch::Tensor dh2 =
      c.l3->weight.expand({rows, c.l3->weight.size(1)}) * (-1.0 / static_cast<double>(rows));
  const torch::Tensor dz2 = at::threshold_backward(dh2, h2, 0);
  const torch::Tensor dz1 = at::threshold_backward(dz2.mm(c.l2->weight), h1, 0);
  torch::Tensor dpre = dz1.mm(c.action_branch->weight) * (1.0 - act * act);
  if (penalty > 0.0) dpre.add_(pre, 2.0 * penalty / static_cast<double>(pre.numel()));
  std::vector<torch::Tensor> dpre_rows;
  if (demo) {
    const torch::Tensor act_d = act_all.narrow(0, rows, demo_x.size(0));
    const torch::Tensor diff = act_d - demo_action;
    if (loss != nullptr) *loss += demo_weight_ * diff.pow(2).mean().item<double>();
    dpre_rows.push_back(diff * (2.0 * demo_weight_ / static_cast<double>(diff.numel())) *
                        (1.0 - act_d * act_d));
  }
  // a smoothness term w mean((act - act_o)^2) pulls both rows together
  auto smoothness = [&](std::int64_t first_row, double weight) {
    const torch::Tensor act_o = act_all.narrow(0, first_row, rows);
    const torch::Tensor diff = act - act_o;
    if (loss != nullptr) *loss += weight * diff.pow(2).mean().item<double>();
    const torch::Tensor dact = diff * (2.0 * weight / static_cast<double>(diff.numel()));
    dpre.add_(dact * (1.0 - act * act));
    dpre_rows.push_back(-dact * (1.0 - act_o * act_o));
  };
  if (temporal) smoothness(next_row, options_.smoothness_temporal_weight);
  if (spatial) smoothness(noisy_row, options_.smoothness_spatial_weight);
  if (!dpre_rows.empty()) {
    dpre_rows.insert(dpre_rows.begin(), dpre);
    dpre = torch::cat(dpre_rows);
  }
  const torch::Tensor dy2 = at::threshold_backward(dpre.mm(a.l3->weight), a2, 0);
  const torch::Tensor dy1 = at::threshold_backward(dy2.mm(a.l2->weight), a1, 0);
  std::vector<torch::Tensor>& g = actor_optimizer->gradient_views();
  at::mm_out(g[0], dy1.t(), xa);
  at::sum_out(g[1], dy1, {0});
  at::mm_out(g[2], dy2.t(), a1);
  at::sum_out(g[3], dy2, {0});
  at::mm_out(g[4], dpre.t(), a2);
  at::sum_out(g[5], dpre, {0});
  return g;
}

UpdateStats DdpgAgent::Update(const Batch& b, torch::Generator* generator, long update_index) {
  torch::NoGradGuard no_grad;
  UpdateStats stats;
  const torch::Tensor x = ScaledObservation(b.observation);
  const torch::Tensor y = TargetScaled(ScaledObservation(b.next_observation), b, generator);
  std::vector<torch::Tensor> critic_grads =
      CriticGradientsScaled(*critic, *critic_optimizer, x, b, y, &stats.critic_loss);
  ClipGradients(critic_grads, options_.grad_clip_norm);
  critic_optimizer->StepWithGradientBuffer();
  if (twin()) {
    double loss2 = 0.0;
    std::vector<torch::Tensor> grads2 =
        CriticGradientsScaled(*critic2, *critic2_optimizer, x, b, y, &loss2);
    ClipGradients(grads2, options_.grad_clip_norm);
    critic2_optimizer->StepWithGradientBuffer();
    stats.critic_loss = 0.5 * (stats.critic_loss + loss2);
  }
  if (update_index < options_.actor_start_updates) {  // the critics' warm-up: their targets follow
    torch::NoGradGuard guard;
    critic_target_flat_.mul_(1.0 - options_.tau).add_(critic_flat_, options_.tau);
    if (twin()) critic2_target_flat_.mul_(1.0 - options_.tau).add_(critic2_flat_, options_.tau);
    return stats;
  }
  if (twin() && update_index % options_.policy_delay != options_.policy_delay - 1) return stats;
  // the actor follows the critic just updated
  torch::Tensor demo_x, demo_action;
  if (demo_half_life_ > 0.0) {
    demo_weight_ =
        demo_initial_weight_ * std::exp2(-static_cast<double>(update_index) / demo_half_life_);
  }
  if (demo_weight_ > 0.0 && generator != nullptr) {
    const torch::Tensor index = torch::randint(0, demo_observations_.size(0),
                                               {b.observation.size(0)}, *generator, torch::kLong);
    demo_x = ScaledObservation(demo_observations_.index_select(0, index));
    demo_action = demo_actions_.index_select(0, index);
  }
  // CAPS: the next observations and Gaussian perturbations of the observations (scaled)
  torch::Tensor next_x, noisy_x;
  if (options_.smoothness_temporal_weight > 0.0) next_x = ScaledObservation(b.next_observation);
  if (options_.smoothness_spatial_weight > 0.0 && generator != nullptr) {
    noisy_x =
        x + options_.smoothness_spatial_sigma * torch::randn(x.sizes(), *generator, x.options());
  }
  std::vector<torch::Tensor> actor_grads =
      ActorGradientsScaled(x, &stats.actor_loss, demo_x, demo_action, next_x, noisy_x);
  ClipGradients(actor_grads, options_.grad_clip_norm);
  actor_optimizer->StepWithGradientBuffer();
  SoftUpdateTargets();
  if (actor_average) {
    const double t = options_.policy_average_tau;
    actor_average_flat_.mul_(1.0 - t).add_(actor_flat_, t);
  }
  stats.actor_updated = true;
  return stats;
}

UpdateStats DdpgAgent::UpdateWithAutograd(const Batch& b) {
  UpdateStats stats;
  const torch::Tensor target = Target(b);
  const torch::Tensor critic_loss =
      torch::mse_loss(critic->forward(b.observation, b.action), target);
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

void DdpgAgent::SetDemonstrations(torch::Tensor observations, torch::Tensor actions, double weight,
                                  double half_life_updates) {
  demo_observations_ = std::move(observations);
  demo_actions_ = std::move(actions);
  demo_initial_weight_ = demo_weight_ =
      demo_observations_.defined() && demo_observations_.size(0) > 0 ? weight : 0.0;
  demo_half_life_ = half_life_updates;
}

std::vector<double> DdpgAgent::Act(const std::vector<double>& observation) {
  torch::NoGradGuard no_grad;
  const torch::Tensor obs =
      torch::tensor(std::vector<float>(observation.begin(), observation.end())).reshape({1, -1});
  const torch::Tensor a = actor->forward(obs).reshape({-1});
  return std::vector<double>(a.data_ptr<float>(), a.data_ptr<float>() + a.numel());
}

}  // namespace titanrl
