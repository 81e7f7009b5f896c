#include "rl/networks.h"

#include <gtest/gtest.h>
#include <torch/script.h>

#include "../test_util.h"

namespace titanrl {
namespace {

PolicyScaling Scaling() {
  return LandingScaling(2575.0, {0.0, 0.0}, {0.785398, 400.0});
}

TEST(NetworksTest, ShapesAndActionBoundsForExtremeInputs) {
  torch::manual_seed(0);
  Actor actor(3, 2, 128, Scaling());
  Critic critic(3, 2, 128, Scaling());
  const torch::Tensor obs = torch::tensor({{2875.0f, 0.0f, 1.76f}, {2575.0f, -0.3f, 0.0f},
                                           {1e6f, 1e6f, -1e6f}, {-1e6f, -1e6f, 1e6f}});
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
  Actor a(3, 1, 16, LandingScaling(2575.0, {0.0}, {0.26})), b(3, 1, 16, LandingScaling(2575.0, {0.0}, {0.26}));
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

}  // namespace
}  // namespace titanrl
