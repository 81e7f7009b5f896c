#include "rl/policy_file.h"

#include <ATen/Parallel.h>
#include <torch/script.h>
#include <torch/version.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "rl/networks.h"
#include "util/error.h"
#include "util/files.h"
#include "util/zip_archive.h"

namespace titanrl {

struct Policy::Module {
  torch::jit::Module module;
};

namespace {

// The first line of a library's message, at most 300 characters
std::string FirstLine(const std::string& text) {
  const std::string line = text.substr(0, text.find('\n'));
  return line.size() > 300 ? line.substr(0, 300) + "..." : line;
}

void CheckBounds(const Policy& p, const float* action, std::int64_t rows,
                 const std::string& where) {
  const std::size_t n = p.action_names.size();
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::size_t j = 0; j < n; ++j) {
      const double a = action[r * n + j];
      const double slack = 1e-6 * std::max(1.0, std::fabs(p.action_high[j] - p.action_low[j]));
      if (!std::isfinite(a) || a < p.action_low[j] - slack || a > p.action_high[j] + slack) {
        std::ostringstream msg;
        msg << p.path << ": action outside bounds" << where << ": " << p.action_names[j] << " = "
            << a << ", the metadata bounds it to [" << p.action_low[j] << ", " << p.action_high[j]
            << "]";
        throw InputError(msg.str());
      }
    }
  }
}

}  // namespace

Policy Policy::Load(const std::string& requested, const std::string& field) {
  RequirePathText(requested, field);
  Policy p;
  const std::string path = ShippedPath(requested);
  p.path = path;
  if (!std::filesystem::is_regular_file(path)) {
    throw InputError(FieldMessage(field, path, "must be an existing policy file (.pt)"));
  }
  try {
    VerifyZipArchive(path, std::size_t{1} << 30);
  } catch (const std::exception& e) {
    throw InputError(path + ": not a TorchScript module (its zip archive: " + FirstLine(e.what()) +
                     ")");
  }
  try {
    p.module_ = std::make_shared<Module>(Module{torch::jit::load(path)});
  } catch (const std::exception& e) {
    throw InputError(path + ": not a TorchScript module (" + FirstLine(e.what()) + ")");
  }
  p.module_->module.eval();
  if (p.module_->module.hasattr("weights_digest")) {
    const c10::IValue stored = p.module_->module.attr("weights_digest");
    if (!stored.isString() || stored.toStringRef() != WeightsDigest(p.module_->module)) {
      throw InputError(path +
                       ": weights do not match the digest stored with them (a corrupted file?)");
    }
  }
  const auto method = p.module_->module.find_method("metadata");
  if (!method) {
    throw InputError(path +
                     ": missing metadata: the module has no metadata() method returning the "
                     "JSON contract (see docs/training.md, \"Policy files\")");
  }
  try {
    const c10::IValue v = (*method)(std::vector<c10::IValue>{});
    if (!v.isString()) throw InputError(path + ": metadata() must return a string");
    p.metadata = nlohmann::json::parse(v.toStringRef());
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": metadata() is not valid JSON (" + FirstLine(e.what()) + ")");
  }
  const nlohmann::json& m = p.metadata;
  if (!m.is_object() || m.value("format", "") != "titanrl-policy") {
    throw InputError(path + ": metadata.format must be \"titanrl-policy\"");
  }
  if (!m.contains("actions") || !m["actions"].is_array() || m["actions"].empty() ||
      m["actions"].size() > 2) {
    throw InputError(path + ": metadata.actions must list 1 or 2 actions with name, low and high");
  }
  const char* expected[] = {"alpha_rad", "thrust_n"};
  for (std::size_t j = 0; j < m["actions"].size(); ++j) {
    const nlohmann::json& a = m["actions"][j];
    if (!a.is_object() || !a.contains("name") || !a["name"].is_string() || !a.contains("low") ||
        !a["low"].is_number() || !a.contains("high") || !a["high"].is_number()) {
      throw InputError(path + ": metadata.actions[" + std::to_string(j) +
                       "] needs name, low and high");
    }
    const std::string name = a["name"].get<std::string>();
    if (name != expected[j]) {
      throw InputError(path + ": metadata.actions[" + std::to_string(j) + "].name = \"" + name +
                       "\": must be \"" + expected[j] + "\"");
    }
    const double low = a["low"].get<double>(), high = a["high"].get<double>();
    if (!(std::isfinite(low) && std::isfinite(high) && low < high)) {
      throw InputError(path + ": metadata.actions[" + std::to_string(j) +
                       "] bounds must be finite with low < high");
    }
    p.action_names.push_back(name);
    p.action_low.push_back(low);
    p.action_high.push_back(high);
  }
  p.action_set = p.action_names.size() == 2 ? ControlSet::kAlphaThrust : ControlSet::kAlpha;
  if (m.contains("fixed_thrust_n")) {
    if (!m["fixed_thrust_n"].is_number() || m["fixed_thrust_n"].get<double>() < 0.0) {
      throw InputError(path + ": metadata.fixed_thrust_n must be a number >= 0");
    }
    p.fixed_thrust_n = m["fixed_thrust_n"].get<double>();
  }
  if (m.contains("observation") && m["observation"].is_object() &&
      m["observation"].contains("names")) {
    const nlohmann::json& names = m["observation"]["names"];
    std::vector<std::string> list;
    if (names.is_array()) {
      for (const auto& name : names)
        list.push_back(name.is_string() ? name.get<std::string>() : name.dump());
    }
    p.observation_set = ObservationSetFromNames(list, path + ": metadata.observation.names");
  }
  // probe: a batch of states from orbit to the ground must give [B, n] actions inside the bounds
  torch::Tensor probe = torch::tensor({{2875.0f, 0.0f, 1.7675f},
                                       {2675.0f, -0.05f, 1.2f},
                                       {2576.0f, -0.01f, 0.1f},
                                       {2575.001f, -0.0015f, 0.003f}});
  if (ObservesAero(p.observation_set)) {
    probe = torch::cat({probe, torch::tensor({{0.0f}, {0.5f}, {1.3f}, {0.2f}})}, 1);
  }
  if (ObservesPropellant(p.observation_set)) {
    probe = torch::cat({probe, torch::tensor({{1.0f}, {0.7f}, {0.2f}, {0.0f}})}, 1);
  }
  const std::string width = std::to_string(probe.size(1));
  torch::Tensor out;
  try {
    torch::NoGradGuard no_grad;
    out = p.module_->module.forward({probe}).toTensor();
  } catch (const std::exception& e) {
    throw InputError(path + ": forward() fails on a float32 batch of observations [4, " + width +
                     "] (metadata.observation.names): wrong input width? (" + FirstLine(e.what()) +
                     ")");
  }
  const std::int64_t n = static_cast<std::int64_t>(p.action_names.size());
  if (out.dim() != 2 || out.size(0) != 4 || out.size(1) != n) {
    std::ostringstream shape;
    shape << out.sizes();
    throw InputError(path + ": forward() on a [4, " + width + "] batch returned shape " +
                     shape.str() + ", the metadata promises [4, " + std::to_string(n) + "]");
  }
  out = out.to(torch::kFloat32).contiguous();
  CheckBounds(p, out.data_ptr<float>(), 4, " on the probe states");
  return p;
}

namespace {

// The policy's forward() on `in` as a float32 tensor; an error inside it (a TorchScript
// exception, a value that is not a tensor) becomes one line naming the file and the input.
torch::Tensor Forward(torch::jit::Module& module, const torch::Tensor& in, const std::string& path,
                      const std::function<std::string()>& where) {
  try {
    return module.forward({in}).toTensor().to(torch::kFloat32).contiguous();
  } catch (const std::exception& e) {
    throw InputError(path + ": forward() failed" + where() + " (" + FirstLine(e.what()) + ")");
  }
}

}  // namespace

std::vector<double> Policy::Act(const Observation& o) {
  torch::NoGradGuard no_grad;
  RequireWidth(o);
  float obs[kMaxObservations];
  for (int j = 0; j < o.size; ++j) obs[j] = static_cast<float>(o[j]);
  const auto where = [&o] {
    std::ostringstream text;
    text << " at observation [";
    for (int j = 0; j < o.size; ++j) text << (j ? ", " : "") << o[j];
    text << "]";
    return text.str();
  };
  const torch::Tensor in = torch::from_blob(obs, {1, o.size}, torch::kFloat32);
  const torch::Tensor out = Forward(module_->module, in, path, where);
  const std::size_t n = action_names.size();
  if (out.numel() != static_cast<std::int64_t>(n)) {
    throw InputError(path + ": forward() returned " + std::to_string(out.numel()) +
                     " values, expected " + std::to_string(n));
  }
  CheckBounds(*this, out.data_ptr<float>(), 1, where());
  return std::vector<double>(out.data_ptr<float>(), out.data_ptr<float>() + n);
}

void Policy::ActBatch(const std::vector<Observation>& observations, std::vector<double>& out) {
  torch::NoGradGuard no_grad;
  const std::int64_t rows = static_cast<std::int64_t>(observations.size());
  const int width = static_cast<int>(ObservationNames(observation_set).size());
  std::vector<float> flat(width * observations.size());
  for (std::size_t k = 0; k < observations.size(); ++k) {
    RequireWidth(observations[k]);
    for (int j = 0; j < width; ++j) flat[width * k + j] = static_cast<float>(observations[k][j]);
  }
  const torch::Tensor in = torch::from_blob(flat.data(), {rows, width}, torch::kFloat32);
  const torch::Tensor a = Forward(module_->module, in, path, [rows] {
    return " on a batch of " + std::to_string(rows) + " observations";
  });
  const std::int64_t n = static_cast<std::int64_t>(action_names.size());
  if (a.dim() != 2 || a.size(0) != rows || a.size(1) != n) {
    throw InputError(path + ": forward() on a batch of " + std::to_string(rows) +
                     " states did not return [" + std::to_string(rows) + ", " + std::to_string(n) +
                     "]");
  }
  CheckBounds(*this, a.data_ptr<float>(), rows, "");
  out.assign(a.data_ptr<float>(), a.data_ptr<float>() + rows * n);
}

void Policy::RequireWidth(const Observation& o) const {
  const std::size_t width = ObservationNames(observation_set).size();
  if (static_cast<std::size_t>(o.size) != width) {
    throw InputError(path + ": the policy observes " + std::to_string(width) + " values (" +
                     ToString(observation_set) + "), the environment gave " +
                     std::to_string(o.size));
  }
}

void Policy::SetThreads(int threads) { at::set_num_threads(threads); }

std::string Policy::LibtorchVersion() { return TORCH_VERSION; }

}  // namespace titanrl
