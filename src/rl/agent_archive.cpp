#include "rl/agent_archive.h"

#include <sstream>

#include "util/error.h"

namespace titanrl {

void WriteModule(torch::serialize::OutputArchive& a, const std::string& prefix,
                 const torch::nn::Module& m) {
  for (const auto& p : m.named_parameters(true)) a.write(prefix + "." + p.key(), p.value());
  for (const auto& b : m.named_buffers(true)) a.write(prefix + "." + b.key(), b.value(), true);
}

void ReadModule(torch::serialize::InputArchive& a, const std::string& prefix,
                torch::nn::Module& m) {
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

void WriteAgent(torch::serialize::OutputArchive& a, const DdpgAgent& agent) {
  WriteModule(a, "actor", *agent.actor);
  WriteModule(a, "actor_target", *agent.actor_target);
  if (agent.actor_average) WriteModule(a, "actor_average", *agent.actor_average);
  WriteModule(a, "critic", *agent.critic);
  WriteModule(a, "critic_target", *agent.critic_target);
  agent.actor_optimizer->Save(a, "actor_optimizer");
  agent.critic_optimizer->Save(a, "critic_optimizer");
  if (agent.twin()) {
    WriteModule(a, "critic2", *agent.critic2);
    WriteModule(a, "critic2_target", *agent.critic2_target);
    agent.critic2_optimizer->Save(a, "critic2_optimizer");
  }
}

void ReadAgent(torch::serialize::InputArchive& a, DdpgAgent& agent) {
  ReadModule(a, "actor", *agent.actor);
  ReadModule(a, "actor_target", *agent.actor_target);
  if (agent.actor_average) ReadModule(a, "actor_average", *agent.actor_average);
  ReadModule(a, "critic", *agent.critic);
  ReadModule(a, "critic_target", *agent.critic_target);
  agent.actor_optimizer->Load(a, "actor_optimizer");
  agent.critic_optimizer->Load(a, "critic_optimizer");
  if (agent.twin()) {
    ReadModule(a, "critic2", *agent.critic2);
    ReadModule(a, "critic2_target", *agent.critic2_target);
    agent.critic2_optimizer->Load(a, "critic2_optimizer");
  }
}

std::string ArchiveBytes(torch::serialize::OutputArchive& a) {
  std::ostringstream bytes;
  a.save_to(bytes);
  return bytes.str();
}

torch::serialize::InputArchive ArchiveOf(const std::string& bytes) {
  std::istringstream in(bytes);
  torch::serialize::InputArchive a;
  a.load_from(in);
  return a;
}

torch::Tensor BytesTensor(const std::string& bytes) {
  std::string copy = bytes;
  return torch::from_blob(copy.data(), {static_cast<std::int64_t>(copy.size())}, torch::kUInt8)
      .clone();
}

std::string TensorBytes(const torch::Tensor& t, const std::string& key) {
  if (t.scalar_type() != torch::kUInt8 || t.dim() != 1) {
    throw InputError("checkpoint: " + key + " must be a vector of bytes");
  }
  const torch::Tensor c = t.contiguous();
  return std::string(static_cast<const char*>(c.data_ptr()), static_cast<std::size_t>(c.numel()));
}

}  // namespace titanrl
