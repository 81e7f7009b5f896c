#include "rl/networks.h"

#include <gtest/gtest.h>
#include <torch/script.h>

#include <fstream>
#include <iterator>

#include "../test_util.h"
#include "rl/policy_file.h"
#include "util/error.h"

namespace titanrl {
namespace {

PolicyScaling Scaling() { return LandingScaling(2575.0, {0.0, 0.0}, {0.785398, 400.0}); }

TEST(NetworksTest, ShapesAndActionBoundsForExtremeInputs) {
  torch::manual_seed(0);
  Actor actor(3, 2, 128, Scaling());
  Critic critic(3, 2, 128, Scaling());
  const torch::Tensor obs = torch::tensor(
      {{2875.0f, 0.0f, 1.76f}, {2575.0f, -0.3f, 0.0f}, {1e6f, 1e6f, -1e6f}, {-1e6f, -1e6f, 1e6f}});
  const torch::Tensor a = actor->forward(obs);
  ASSERT_EQ(a.sizes(), (std::vector<int64_t>{4, 2}));
  EXPECT_LE(a.abs().max().item<float>(), 1.0f);
  const torch::Tensor physical = actor->ToPhysical(a);
  EXPECT_GE(physical.select(1, 0).min().item<float>(), 0.0f);
  EXPECT_LE(physical.select(1, 0).max().item<float>(), 0.785398f + 1e-6f);
  EXPECT_GE(physical.select(1, 1).min().item<float>(), 0.0f);
  EXPECT_LE(physical.select(1, 1).max().item<float>(), 400.0f + 1e-3f);
  EXPECT_EQ(critic->forward(obs, a).sizes(), (std::vector<int64_t>{4, 1}));
}

TEST(NetworksTest, GradientsFlowThroughActorAndCritic) {
  torch::manual_seed(1);
  Actor actor(3, 2, 128, Scaling());
  Critic critic(3, 2, 128, Scaling());
  const torch::Tensor obs = torch::tensor({{2800.0f, -0.01f, 1.2f}, {2600.0f, -0.05f, 0.3f}});
  const torch::Tensor q = critic->forward(obs, actor->forward(obs)).mean();
  q.backward();
  for (const auto& p : actor->parameters()) EXPECT_GT(p.grad().abs().sum().item<float>(), 0.0f);
  for (const auto& p : critic->parameters()) EXPECT_GT(p.grad().abs().sum().item<float>(), 0.0f);
  // the normalisation is a buffer (saved with the actor), not a parameter
  EXPECT_EQ(actor->named_buffers().size(), 5u);
  EXPECT_EQ(actor->named_parameters().size(), 6u);
}

TEST(NetworksTest, SoftAndHardUpdates) {
  torch::manual_seed(2);
  Actor a(3, 1, 16, LandingScaling(2575.0, {0.0}, {0.26})),
      b(3, 1, 16, LandingScaling(2575.0, {0.0}, {0.26}));
  const torch::Tensor before = b->l1->weight.clone();
  SoftUpdate(*b, *a, 0.25);
  EXPECT_TRUE(torch::allclose(b->l1->weight, 0.75 * before + 0.25 * a->l1->weight));
  HardUpdate(*b, *a);
  EXPECT_TRUE(torch::equal(b->l3->bias, a->l3->bias));
}

TEST(NetworksTest, ExportedTorchScriptMatchesTheEagerActor) {
  torch::manual_seed(3);
  Actor actor(3, 2, 128, Scaling());
  testing::TempDir dir;
  const std::string path = dir.path() + "/policy.pt";
  ExportPolicy(actor, path, R"({"observation": ["r_km", "ur_kms", "ut_kms"]})");
  torch::jit::Module loaded = torch::jit::load(path);
  const torch::Tensor obs = torch::tensor({{2800.0f, -0.01f, 1.2f}, {2576.0f, -0.002f, 0.004f}});
  const torch::Tensor eager = actor->ToPhysical(actor->forward(obs));
  const torch::Tensor scripted = loaded.forward({obs}).toTensor();
  EXPECT_TRUE(torch::allclose(eager, scripted, 1e-6, 1e-5)) << eager << scripted;
  EXPECT_EQ(loaded.get_method("metadata")({}).toStringRef(),
            R"({"observation": ["r_km", "ur_kms", "ut_kms"]})");
}

// The exported weights carry their digest: a file whose weight bytes were flipped on disk, or
// whose weights were changed after export, is refused by the loader; float64 input is accepted.
TEST(NetworksTest, CorruptedWeightsAreRefusedAndFloat64InputIsAccepted) {
  torch::manual_seed(4);
  Actor actor(3, 2, 128, Scaling());
  testing::TempDir dir;
  const std::string path = dir.path() + "/policy.pt";
  ExportPolicy(
      actor, path,
      R"({"format": "titanrl-policy", "actions": [{"name": "alpha_rad", "low": 0.0, "high": 0.785}, {"name": "thrust_n", "low": 0.0, "high": 400.0}]})");
  EXPECT_NO_THROW(Policy::Load(path, "policy"));
  torch::jit::Module loaded = torch::jit::load(path);
  const torch::Tensor obs = torch::tensor({{2800.0, -0.01, 1.2}}, torch::kFloat64);
  EXPECT_EQ(loaded.forward({obs}).toTensor().scalar_type(), torch::kFloat32);
  // flip 64 bytes in the middle of w2's data (stored uncompressed in the archive)
  const torch::Tensor w2 = loaded.attr("w2").toTensor().contiguous();
  const std::string needle(reinterpret_cast<const char*>(w2.data_ptr<float>()) + 4096, 64);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::size_t at = bytes.find(needle);
  ASSERT_NE(at, std::string::npos);
  for (std::size_t i = 0; i < 64; ++i) bytes[at + i] = static_cast<char>(~bytes[at + i]);
  const std::string flipped = dir.path() + "/flipped.pt";
  std::ofstream(flipped, std::ios::binary) << bytes;
  try {
    Policy::Load(flipped, "policy");
    ADD_FAILURE() << "a policy with flipped weight bytes loaded";
  } catch (const InputError& e) {
    // the archive's CRC-32 catches it before the weights digest is computed
    EXPECT_NE(std::string(e.what()).find("CRC-32 mismatch"), std::string::npos) << e.what();
  }
  // weights changed after export, digest kept
  loaded.attr("w1").toTensor().add_(0.5);
  const std::string edited = dir.path() + "/edited.pt";
  loaded.save(edited);
  EXPECT_THROW(Policy::Load(edited, "policy"), InputError);
}

}  // namespace
}  // namespace titanrl
