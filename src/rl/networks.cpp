#include "rl/networks.h"

#include <torch/script.h>

#include <cstdio>

#include "util/files.h"

namespace titanrl {

namespace {
torch::Tensor Row(const std::vector<double>& v) {
  return torch::tensor(std::vector<float>(v.begin(), v.end()))
      .reshape({1, static_cast<long>(v.size())});
}
}  // namespace

PolicyScaling LandingScaling(double radius_km, std::vector<double> action_low,
                             std::vector<double> action_high, int observations, bool propellant) {
  PolicyScaling s;
  s.observation_offset = {radius_km, 0.0, 0.0};
  s.observation_scale = {1e-4, 1e-3, 1e-3};                // 0.1 m, 1 m/s, 1 m/s
  s.observation_gain = {1.0 / 8.0, 1.0 / 4.0, 1.0 / 4.0};  // asinh(3e6) = 15.6, asinh(1700) = 8.1
  if (observations - (propellant ? 1 : 0) == 4) {
    s.observation_offset.push_back(0.0);
    s.observation_scale.push_back(1e-3);      // m/s^2
    s.observation_gain.push_back(1.0 / 4.0);  // asinh(1350) = 7.9
  }
  if (propellant) {  // the fraction left: asinh(10) = 3.0 when full
    s.observation_offset.push_back(0.0);
    s.observation_scale.push_back(0.1);
    s.observation_gain.push_back(1.0 / 3.0);
  }
  s.action_low = std::move(action_low);
  s.action_high = std::move(action_high);
  return s;
}

ActorImpl::ActorImpl(int observations, int actions, int hidden, const PolicyScaling& scaling)
    : l1(register_module("l1", torch::nn::Linear(observations, hidden))),
      l2(register_module("l2", torch::nn::Linear(hidden, hidden))),
      l3(register_module("l3", torch::nn::Linear(hidden, actions))) {
  observation_offset = register_buffer("observation_offset", Row(scaling.observation_offset));
  observation_scale = register_buffer("observation_scale", Row(scaling.observation_scale));
  observation_gain = register_buffer("observation_gain", Row(scaling.observation_gain));
  action_low = register_buffer("action_low", Row(scaling.action_low));
  action_high = register_buffer("action_high", Row(scaling.action_high));
}

torch::Tensor ActorImpl::PreActivation(const torch::Tensor& observation) {
  const torch::Tensor x =
      observation_gain * torch::asinh((observation - observation_offset) / observation_scale);
  return l3(torch::relu(l2(torch::relu(l1(x)))));
}

torch::Tensor ActorImpl::forward(const torch::Tensor& observation) {
  return torch::tanh(PreActivation(observation));
}

torch::Tensor ActorImpl::ToPhysical(const torch::Tensor& normalised) const {
  return action_low + 0.5 * (normalised + 1.0) * (action_high - action_low);
}

CriticImpl::CriticImpl(int observations, int actions, int hidden, const PolicyScaling& scaling)
    : observation_branch(
          register_module("observation_branch", torch::nn::Linear(observations, hidden))),
      action_branch(register_module("action_branch", torch::nn::Linear(actions, hidden))),
      l2(register_module("l2", torch::nn::Linear(hidden, hidden))),
      l3(register_module("l3", torch::nn::Linear(hidden, 1))) {
  observation_offset = register_buffer("observation_offset", Row(scaling.observation_offset));
  observation_scale = register_buffer("observation_scale", Row(scaling.observation_scale));
  observation_gain = register_buffer("observation_gain", Row(scaling.observation_gain));
}

torch::Tensor CriticImpl::forward(const torch::Tensor& observation, const torch::Tensor& action) {
  const torch::Tensor x =
      observation_gain * torch::asinh((observation - observation_offset) / observation_scale);
  return l3(torch::relu(l2(torch::relu(observation_branch(x) + action_branch(action)))));
}

void HardUpdate(torch::nn::Module& to, const torch::nn::Module& from) {
  torch::NoGradGuard no_grad;
  auto dst = to.named_parameters(true);
  for (const auto& p : from.named_parameters(true)) dst[p.key()].copy_(p.value());
  auto dst_buffers = to.named_buffers(true);
  for (const auto& b : from.named_buffers(true)) dst_buffers[b.key()].copy_(b.value());
}

void SoftUpdate(torch::nn::Module& to, const torch::nn::Module& from, double tau) {
  torch::NoGradGuard no_grad;
  auto dst = to.parameters(true);
  const auto src = from.parameters(true);
  for (std::size_t i = 0; i < dst.size(); ++i) dst[i].mul_(1.0 - tau).add_(src[i], tau);
}

std::string WeightsDigest(const torch::jit::Module& module) {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&](const unsigned char* bytes, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) h = (h ^ bytes[i]) * 1099511628211ull;
  };
  auto add = [&](const std::string& name, const torch::Tensor& value) {
    mix(reinterpret_cast<const unsigned char*>(name.data()), name.size());
    const torch::Tensor t = value.detach().to(torch::kFloat32).contiguous();
    mix(reinterpret_cast<const unsigned char*>(t.data_ptr<float>()),
        static_cast<std::size_t>(t.numel()) * sizeof(float));
  };
  for (const auto& p : module.named_parameters(false)) add(p.name, p.value);
  for (const auto& b : module.named_buffers(false)) add(b.name, b.value);
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

void ExportPolicy(Actor& actor, const std::string& path, const std::string& metadata_json) {
  torch::NoGradGuard no_grad;
  torch::jit::Module m("TitanLanderPolicy");
  auto add = [&](const std::string& name, const torch::Tensor& t) {
    m.register_parameter(name, t.detach().clone(), /*is_buffer=*/false);
  };
  add("w1", actor->l1->weight);
  add("b1", actor->l1->bias);
  add("w2", actor->l2->weight);
  add("b2", actor->l2->bias);
  add("w3", actor->l3->weight);
  add("b3", actor->l3->bias);
  m.register_buffer("observation_offset", actor->observation_offset.clone());
  m.register_buffer("observation_scale", actor->observation_scale.clone());
  m.register_buffer("observation_gain", actor->observation_gain.clone());
  m.register_buffer("action_low", actor->action_low.clone());
  m.register_buffer("action_high", actor->action_high.clone());
  m.register_attribute("metadata_json", c10::StringType::get(), metadata_json);
  m.register_attribute("weights_digest", c10::StringType::get(), WeightsDigest(m));
  m.define(R"JIT(
def forward(self, observation: Tensor) -> Tensor:
    observation = observation.float()
    x = self.observation_gain * torch.asinh((observation - self.observation_offset) / self.observation_scale)
    h = torch.relu(torch.addmm(self.b1, x, self.w1.t()))
    h = torch.relu(torch.addmm(self.b2, h, self.w2.t()))
    a = torch.tanh(torch.addmm(self.b3, h, self.w3.t()))
    return self.action_low + 0.5 * (a + 1.0) * (self.action_high - self.action_low)

def metadata(self) -> str:
    return self.metadata_json
)JIT");
  // libtorch's archive writer throws from its destructor when its stream fails: it writes to a
  // stream that never fails, whose error is reported afterwards
  ReplaceAtomically(path, [&](const std::string& tmp) {
    WriteGuarded(tmp, [&](std::ostream& out) { m.save(out); });
  });
}

}  // namespace titanrl
