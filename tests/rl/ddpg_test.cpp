#include "rl/ddpg.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "../test_util.h"
#include "rl/trainer.h"
#include "util/error.h"

namespace titanrl {
namespace {

TEST(ReplayBufferTest, WrapsAroundAndKeepsTheNewest) {
  ReplayBuffer buffer(4, 3, 1);
  for (int i = 0; i < 6; ++i) {
    const float obs[3] = {static_cast<float>(i), 0.0f, 0.0f};
    const float act[1] = {0.5f};
    buffer.Add(obs, act, static_cast<float>(i), obs, i == 5);
  }
  EXPECT_EQ(buffer.size(), 4);
  torch::Generator gen = at::detail::createCPUGenerator(7);
  const Batch b = buffer.Sample(1000, gen);
  // only rewards 2..5 survive the wrap-around
  EXPECT_GE(b.reward.min().item<float>(), 2.0f);
  EXPECT_LE(b.reward.max().item<float>(), 5.0f);
  EXPECT_TRUE(torch::equal(b.observation.select(1, 0).unsqueeze(1), b.reward));
}

TEST(ReplayBufferTest, SamplesUniformly) {
  ReplayBuffer buffer(10, 3, 1);
  for (int i = 0; i < 10; ++i) {
    const float obs[3] = {0.0f, 0.0f, 0.0f};
    const float act[1] = {0.0f};
    buffer.Add(obs, act, static_cast<float>(i), obs, false);
  }
  torch::Generator gen = at::detail::createCPUGenerator(11);
  const torch::Tensor r = buffer.Sample(100000, gen).reward.flatten();
  const torch::Tensor counts = torch::bincount(r.to(torch::kLong), {}, 10).to(torch::kDouble);
  // chi-square against uniform with 9 degrees of freedom: 99.9 % quantile 27.9
  const double expected = 10000.0;
  const double chi2 = ((counts - expected).pow(2) / expected).sum().item<double>();
  EXPECT_LT(chi2, 27.9);
}

TEST(ReplayBufferTest, SaveLoadRoundTrip) {
  ReplayBuffer a(5, 3, 2), b(5, 3, 2);
  for (int i = 0; i < 7; ++i) {
    const float obs[3] = {1.0f * i, 2.0f * i, 3.0f * i};
    const float act[2] = {0.1f * i, -0.1f * i};
    a.Add(obs, act, static_cast<float>(i), obs, i % 2 == 0);
  }
  testing::TempDir dir;
  {
    torch::serialize::OutputArchive out;
    a.Save(out);
    out.save_to(dir.path() + "/replay.pt");
  }
  torch::serialize::InputArchive in;
  in.load_from(dir.path() + "/replay.pt");
  b.Load(in);
  EXPECT_EQ(b.size(), 5);
  torch::Generator g1 = at::detail::createCPUGenerator(3), g2 = at::detail::createCPUGenerator(3);
  const Batch x = a.Sample(20, g1), y = b.Sample(20, g2);
  EXPECT_TRUE(torch::equal(x.observation, y.observation));
  EXPECT_TRUE(torch::equal(x.done, y.done));
}

TEST(DdpgTest, CriticLearnsAConstantReturnAndTargetsTrail) {
  torch::manual_seed(0);
  DdpgOptions o;
  o.discount = 0.0;  // Q = reward
  o.hidden = 32;
  o.critic_lr = 1e-2;
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  ReplayBuffer buffer(64, 3, 1);
  for (int i = 0; i < 64; ++i) {
    const float obs[3] = {2600.0f + i, -0.01f, 1.0f};
    const float act[1] = {0.0f};
    buffer.Add(obs, act, 2.0f, obs, true);
  }
  torch::Generator gen = at::detail::createCPUGenerator(5);
  double first = 0.0, last = 0.0;
  for (int k = 0; k < 300; ++k) {
    const UpdateStats s = agent.Update(buffer.Sample(32, gen));
    if (k == 0) first = s.critic_loss;
    last = s.critic_loss;
  }
  EXPECT_LT(last, 1e-2 * first);
  // soft targets have moved toward, not onto, the trained networks
  const torch::Tensor w = agent.critic->l3->weight, wt = agent.critic_target->l3->weight;
  EXPECT_FALSE(torch::equal(w, wt));
}

// The hand-written backward passes against autograd, on the same parameters and batch.
TEST(DdpgTest, HandWrittenGradientsMatchAutograd) {
  for (double penalty : {0.0, 0.05}) {
    DdpgOptions o;
    o.hidden = 32;
    o.preactivation_penalty = penalty;
    torch::manual_seed(7);
    DdpgAgent agent(3, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785, 400.0}), o);
    torch::manual_seed(8);
    const long rows = 64;
    Batch batch;
    batch.observation = torch::stack({2575.0 + 300.0 * torch::rand({rows}),
                                      -0.05 * torch::rand({rows}), 1.7 * torch::rand({rows})},
                                     1)
                            .to(torch::kFloat32);
    batch.action = 2.0 * torch::rand({rows, 2}) - 1.0;
    batch.reward = -torch::rand({rows, 1});
    batch.next_observation = batch.observation.clone();
    batch.done = (torch::rand({rows, 1}) < 0.1).to(torch::kFloat32);
    const torch::Tensor y = agent.Target(batch);
    double manual_loss = 0.0;
    const auto critic_grads = agent.CriticGradients(batch, y, &manual_loss);
    const torch::Tensor loss =
        torch::mse_loss(agent.critic->forward(batch.observation, batch.action), y);
    loss.backward();
    EXPECT_NEAR(manual_loss, loss.item<double>(), 1e-6 * loss.item<double>());
    const auto cp = agent.critic->parameters();
    ASSERT_EQ(cp.size(), critic_grads.size());
    for (std::size_t i = 0; i < cp.size(); ++i) {
      const double scale = cp[i].grad().abs().max().item<double>();
      EXPECT_LT((critic_grads[i].reshape(cp[i].sizes()) - cp[i].grad()).abs().max().item<double>(),
                1e-5 * scale + 1e-9)
          << "critic parameter " << i;
    }
    double manual_actor_loss = 0.0;
    const auto actor_grads = agent.ActorGradients(batch, &manual_actor_loss);
    const torch::Tensor pre = agent.actor->PreActivation(batch.observation);
    const torch::Tensor actor_loss =
        -agent.critic->forward(batch.observation, torch::tanh(pre)).mean() +
        penalty * pre.pow(2).mean();
    actor_loss.backward();
    EXPECT_NEAR(manual_actor_loss, actor_loss.item<double>(),
                1e-6 * std::fabs(actor_loss.item<double>()));
    const auto ap = agent.actor->parameters();
    ASSERT_EQ(ap.size(), actor_grads.size());
    for (std::size_t i = 0; i < ap.size(); ++i) {
      const double scale = ap[i].grad().abs().max().item<double>();
      EXPECT_LT((actor_grads[i].reshape(ap[i].sizes()) - ap[i].grad()).abs().max().item<double>(),
                1e-5 * scale + 1e-12)
          << "actor parameter " << i << " penalty " << penalty;
    }
  }
  // clipping: the same scaling as clip_grad_norm_
  std::vector<torch::Tensor> grads = {torch::full({3}, 2.0), torch::full({2, 2}, -1.0)};
  std::vector<torch::Tensor> params = {torch::zeros({3}, torch::requires_grad()),
                                       torch::zeros({2, 2}, torch::requires_grad())};
  params[0].mutable_grad() = grads[0].clone();
  params[1].mutable_grad() = grads[1].clone();
  ClipGradients(grads, 1.5);
  torch::nn::utils::clip_grad_norm_(params, 1.5);
  EXPECT_TRUE(torch::allclose(grads[0], params[0].grad()));
  EXPECT_TRUE(torch::allclose(grads[1], params[1].grad()));
}

TEST(DdpgTest, FusedAdamMatchesTorchAdam) {
  torch::manual_seed(4);
  torch::nn::Linear a(5, 3), b(5, 3);
  {
    torch::NoGradGuard no_grad;
    b->weight.copy_(a->weight);
    b->bias.copy_(a->bias);
  }
  torch::optim::Adam reference(a->parameters(), torch::optim::AdamOptions(1e-2));
  FusedAdam fused(b->parameters(), 1e-2);
  const torch::Tensor x = torch::randn({16, 5}), y = torch::randn({16, 3});
  for (int k = 0; k < 50; ++k) {
    reference.zero_grad();
    torch::mse_loss(a->forward(x), y).backward();
    reference.step();
    fused.zero_grad();
    torch::mse_loss(b->forward(x), y).backward();
    fused.step();
  }
  EXPECT_TRUE(torch::allclose(a->weight, b->weight, 1e-6, 1e-6));
  EXPECT_TRUE(torch::allclose(a->bias, b->bias, 1e-6, 1e-6));
  EXPECT_EQ(fused.steps(), 50);
}

// n random 4-input landing observations [r km, ur km/s, ut km/s, aero m/s^2] around the orbit.
torch::Tensor LandingObservations(long n) {
  return torch::stack({2575.0 + 300.0 * torch::rand({n}), -0.05 * torch::rand({n}),
                       1.7 * torch::rand({n}), 2.0 * torch::rand({n})},
                      1)
      .to(torch::kFloat32);
}

// Hand-written actor gradients against the .grad() autograd left on the actor's parameters.
void ExpectActorGradientsMatchAutograd(DdpgAgent& agent, const std::vector<torch::Tensor>& grads) {
  const auto ap = agent.actor->parameters();
  ASSERT_EQ(ap.size(), grads.size());
  for (std::size_t i = 0; i < ap.size(); ++i) {
    const double scale = ap[i].grad().abs().max().item<double>();
    EXPECT_LT((grads[i].reshape(ap[i].sizes()) - ap[i].grad()).abs().max().item<double>(),
              1e-5 * scale + 1e-12)
        << "actor parameter " << i;
  }
}

// The behaviour-cloning term's hand-written gradient (demonstration rows stacked below the
// minibatch in one actor pass) against autograd of -mean Q + penalty mean pre^2 + w mean (act_d -
// a_d)^2.
TEST(DdpgTest, BehaviourCloningGradientMatchesAutograd) {
  DdpgOptions o;
  o.hidden = 32;
  o.preactivation_penalty = 0.01;
  torch::manual_seed(17);
  DdpgAgent agent(4, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785, 400.0}, 4), o);
  torch::manual_seed(18);
  const long rows = 64, demo_rows = 64;
  Batch batch;
  batch.observation = LandingObservations(rows);
  const torch::Tensor demo_obs = LandingObservations(demo_rows);
  const torch::Tensor demo_act = 2.0 * torch::rand({demo_rows, 2}) - 1.0;
  const double weight = 3.0;
  agent.SetDemonstrations(demo_obs, demo_act, weight);
  double manual_loss = 0.0;
  const auto grads = agent.ActorGradients(batch, demo_obs, demo_act, &manual_loss);
  const torch::Tensor pre = agent.actor->PreActivation(batch.observation);
  const torch::Tensor loss = -agent.critic->forward(batch.observation, torch::tanh(pre)).mean() +
                             0.01 * pre.pow(2).mean() +
                             weight * torch::mse_loss(agent.actor->forward(demo_obs), demo_act);
  loss.backward();
  EXPECT_NEAR(manual_loss, loss.item<double>(), 1e-6 * std::fabs(loss.item<double>()));
  ExpectActorGradientsMatchAutograd(agent, grads);
}

// The action-smoothness terms' hand-written gradient (next and perturbed observations stacked
// below the minibatch) against autograd of -mean Q + penalty mean pre^2
// + wt mean (pi(s) - pi(s'))^2 + ws mean (pi(s) - pi(s~))^2: both rows of each pair move.
TEST(DdpgTest, SmoothnessGradientMatchesAutograd) {
  DdpgOptions o;
  o.hidden = 32;
  o.preactivation_penalty = 0.01;
  o.smoothness_temporal_weight = 2.0;
  o.smoothness_spatial_weight = 0.5;
  torch::manual_seed(21);
  DdpgAgent agent(4, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785, 400.0}, 4), o);
  torch::manual_seed(22);
  const long rows = 64;
  Batch batch;
  batch.observation = LandingObservations(rows);
  batch.next_observation = LandingObservations(rows);
  const torch::Tensor noisy = batch.observation + 0.01 * torch::randn({rows, 4});
  double manual_loss = 0.0;
  const auto grads = agent.ActorGradients(batch, noisy, &manual_loss);
  const torch::Tensor pre = agent.actor->PreActivation(batch.observation);
  const torch::Tensor act = torch::tanh(pre);
  const torch::Tensor loss =
      -agent.critic->forward(batch.observation, act).mean() + 0.01 * pre.pow(2).mean() +
      2.0 * (act - agent.actor->forward(batch.next_observation)).pow(2).mean() +
      0.5 * (act - agent.actor->forward(noisy)).pow(2).mean();
  loss.backward();
  EXPECT_NEAR(manual_loss, loss.item<double>(), 1e-6 * std::fabs(loss.item<double>()));
  ExpectActorGradientsMatchAutograd(agent, grads);
  // the terms change the gradient: without them it is the plain actor gradient
  DdpgOptions plain = o;
  plain.smoothness_temporal_weight = plain.smoothness_spatial_weight = 0.0;
  torch::manual_seed(21);
  DdpgAgent reference(4, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785, 400.0}, 4), plain);
  const auto plain_grads = reference.ActorGradients(batch, &manual_loss);
  EXPECT_GT((plain_grads[0] - grads[0]).abs().max().item<double>(), 1e-6);
}

// A tiny TD3 agent whose target is computed here by hand: the target actor's action plus
// clipped noise (drawn from a copy of the generator), clipped to [-1, 1], into both target
// critics; the smaller value, discounted, plus the reward.
TEST(Td3Test, TargetIsTheClippedMinimumOfTheTwinCriticsWithSmoothedActions) {
  DdpgOptions o;
  o.hidden = 8;
  o.algorithm = Algorithm::kTd3;
  o.discount = 0.9;
  o.target_noise = 0.3;
  o.target_noise_clip = 0.4;
  torch::manual_seed(3);
  DdpgAgent agent(3, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785, 400.0}), o);
  Batch b;
  b.observation =
      torch::tensor({{2600.0f, -0.01f, 1.0f}, {2580.0f, -0.002f, 0.1f}, {2576.0f, 0.0f, 0.01f}});
  b.next_observation = b.observation + 0.5;
  b.action = torch::zeros({3, 2});
  b.reward = torch::tensor({{1.0f}, {-2.0f}, {0.5f}});
  b.done = torch::tensor({{0.0f}, {1.0f}, {0.0f}});
  torch::Generator g1 = at::detail::createCPUGenerator(9);
  torch::Generator g2 = g1.clone();
  const torch::Tensor y = agent.Target(b, &g1);
  torch::NoGradGuard no_grad;
  const torch::Tensor noise = at::normal(0.0, 0.3, {3, 2}, g2).clamp(-0.4, 0.4);
  const torch::Tensor a =
      (agent.actor_target->forward(b.next_observation) + noise).clamp(-1.0, 1.0);
  const torch::Tensor q1 = agent.critic_target->forward(b.next_observation, a);
  const torch::Tensor q2 = agent.critic2_target->forward(b.next_observation, a);
  for (int k = 0; k < 3; ++k) {
    const double q = std::min(q1[k][0].item<double>(), q2[k][0].item<double>());
    const double expected =
        b.reward[k][0].item<double>() + 0.9 * (1.0 - b.done[k][0].item<double>()) * q;
    EXPECT_NEAR(y[k][0].item<double>(), expected, 1e-5) << "row " << k;
  }
  // the twins were initialised independently: the minimum is a real choice
  EXPECT_FALSE(torch::equal(q1, q2));
}

// 64 transitions of a 3-value observation and one action, every fourth terminal.
ReplayBuffer SmallBuffer() {
  ReplayBuffer buffer(64, 3, 1);
  for (int i = 0; i < 64; ++i) {
    const float obs[3] = {2600.0f + i, -0.01f, 1.0f};
    const float act[1] = {0.1f};
    buffer.Add(obs, act, 1.0f, obs, i % 4 == 0);
  }
  return buffer;
}

TEST(Td3Test, BothCriticsLearnAndTheActorUpdatesEveryPolicyDelay) {
  DdpgOptions o;
  o.hidden = 16;
  o.algorithm = Algorithm::kTd3;
  o.policy_delay = 3;
  torch::manual_seed(4);
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  const ReplayBuffer buffer = SmallBuffer();
  torch::Generator gen = at::detail::createCPUGenerator(5);
  std::vector<bool> updated;
  for (long k = 0; k < 9; ++k) {
    const torch::Tensor c1 = agent.critic->l3->weight.clone(),
                        c2 = agent.critic2->l3->weight.clone();
    const torch::Tensor actor = agent.actor->l3->weight.clone(),
                        target = agent.actor_target->l3->weight.clone();
    const torch::Tensor critic_target = agent.critic2_target->l3->weight.clone();
    const UpdateStats s = agent.Update(buffer.Sample(16, gen), &gen, k);
    EXPECT_FALSE(torch::equal(c1, agent.critic->l3->weight)) << "update " << k;
    EXPECT_FALSE(torch::equal(c2, agent.critic2->l3->weight)) << "update " << k;
    EXPECT_EQ(!torch::equal(actor, agent.actor->l3->weight), s.actor_updated) << "update " << k;
    EXPECT_EQ(!torch::equal(target, agent.actor_target->l3->weight), s.actor_updated)
        << "update " << k;
    EXPECT_EQ(!torch::equal(critic_target, agent.critic2_target->l3->weight), s.actor_updated)
        << "update " << k;
    updated.push_back(s.actor_updated);
  }
  EXPECT_EQ(updated,
            (std::vector<bool>{false, false, true, false, false, true, false, false, true}));
  EXPECT_EQ(agent.actor_optimizer->steps(), 3);
  EXPECT_EQ(agent.critic2_optimizer->steps(), 9);
}

// The averaged policy: after each actor update it moves by policy_average_tau towards the
// actor (checked against the arithmetic on one weight), it stays put while TD3 delays the
// actor, and building it changes none of the other networks' initial weights.
TEST(DdpgTest, PolicyAverageFollowsTheActorByPolyakSteps) {
  DdpgOptions o;
  o.hidden = 16;
  o.algorithm = Algorithm::kTd3;
  o.policy_delay = 2;
  torch::manual_seed(4);
  DdpgAgent plain(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  EXPECT_FALSE(plain.actor_average);
  EXPECT_EQ(plain.policy().get(), plain.actor.get());
  o.policy_average_tau = 0.25;
  torch::manual_seed(4);
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  ASSERT_TRUE(agent.actor_average);
  EXPECT_EQ(agent.policy().get(), agent.actor_average.get());
  EXPECT_TRUE(torch::equal(agent.actor->l3->weight, plain.actor->l3->weight));
  EXPECT_TRUE(torch::equal(agent.critic2->l3->weight, plain.critic2->l3->weight));
  EXPECT_TRUE(torch::equal(agent.actor_average->l1->weight, agent.actor->l1->weight));
  const ReplayBuffer buffer = SmallBuffer();
  torch::Generator gen = at::detail::createCPUGenerator(5);
  for (long k = 0; k < 6; ++k) {
    const torch::Tensor before = agent.actor_average->l1->weight.clone();
    const UpdateStats s = agent.Update(buffer.Sample(16, gen), &gen, k);
    const torch::Tensor expected =
        s.actor_updated ? 0.75 * before + 0.25 * agent.actor->l1->weight : before;
    EXPECT_TRUE(torch::allclose(agent.actor_average->l1->weight, expected, 1e-6, 1e-7))
        << "update " << k;
    EXPECT_EQ(s.actor_updated, k % 2 == 1) << "update " << k;
  }
  EXPECT_FALSE(torch::equal(agent.actor_average->l1->weight, agent.actor->l1->weight));
  agent.ResetPolicyAverage();
  EXPECT_TRUE(torch::equal(agent.actor_average->l1->weight, agent.actor->l1->weight));
}

// Every parameter of `module` as one vector (the order of parameters()).
torch::Tensor Flat(const torch::nn::Module& module) {
  std::vector<torch::Tensor> parts;
  for (const torch::Tensor& p : module.parameters()) parts.push_back(p.detach().flatten());
  return torch::cat(parts).clone();
}

// Moves every parameter of `module` by a seeded perturbation, so that a target differs from
// its online network before an update.
void Perturb(torch::nn::Module& module, double scale) {
  torch::NoGradGuard no_grad;
  for (torch::Tensor& p : module.parameters()) p.add_(scale * torch::randn_like(p));
}

// target' = (1 - tau) target + tau online', on every parameter of the actor and the critic,
// after one update past the warm-up; a swapped tau and 1 - tau gives other numbers.
TEST(DdpgTest, SoftTargetUpdateIsThePolyakAverageWithTau) {
  DdpgOptions o;
  o.hidden = 16;
  o.tau = 0.2;
  o.actor_start_updates = 3;
  torch::manual_seed(8);
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  Perturb(*agent.actor_target, 0.1);
  Perturb(*agent.critic_target, 0.1);
  const ReplayBuffer buffer = SmallBuffer();
  torch::Generator gen = at::detail::createCPUGenerator(5);
  const torch::Tensor actor_target = Flat(*agent.actor_target);
  const torch::Tensor critic_target = Flat(*agent.critic_target);
  const UpdateStats s = agent.Update(buffer.Sample(16, gen), &gen, 3);
  ASSERT_TRUE(s.actor_updated);
  const torch::Tensor actor = Flat(*agent.actor), critic = Flat(*agent.critic);
  EXPECT_TRUE(torch::allclose(Flat(*agent.actor_target), 0.8 * actor_target + 0.2 * actor, 1e-6,
                              1e-7));
  EXPECT_TRUE(torch::allclose(Flat(*agent.critic_target), 0.8 * critic_target + 0.2 * critic,
                              1e-6, 1e-7));
  EXPECT_FALSE(torch::allclose(Flat(*agent.actor_target), 0.2 * actor_target + 0.8 * actor, 1e-6,
                               1e-7));
}

// The critics' warm-up (update_index < actor_start_updates): the critic learns and its target
// follows it by Polyak steps; the actor and its target stay as they were.
TEST(DdpgTest, CriticWarmUpLeavesTheActorAndItsTargetAlone) {
  DdpgOptions o;
  o.hidden = 16;
  o.tau = 0.3;
  o.actor_start_updates = 2;
  torch::manual_seed(9);
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  Perturb(*agent.critic_target, 0.1);
  const ReplayBuffer buffer = SmallBuffer();
  torch::Generator gen = at::detail::createCPUGenerator(6);
  const torch::Tensor actor = Flat(*agent.actor), actor_target = Flat(*agent.actor_target);
  for (long k = 0; k < 2; ++k) {
    const torch::Tensor critic = Flat(*agent.critic), critic_target = Flat(*agent.critic_target);
    const UpdateStats s = agent.Update(buffer.Sample(16, gen), &gen, k);
    EXPECT_FALSE(s.actor_updated) << "update " << k;
    EXPECT_TRUE(torch::equal(Flat(*agent.actor), actor)) << "update " << k;
    EXPECT_TRUE(torch::equal(Flat(*agent.actor_target), actor_target)) << "update " << k;
    EXPECT_FALSE(torch::equal(Flat(*agent.critic), critic)) << "update " << k;
    EXPECT_TRUE(torch::allclose(Flat(*agent.critic_target),
                                0.7 * critic_target + 0.3 * Flat(*agent.critic), 1e-6, 1e-7))
        << "update " << k;
  }
  // the first update past the warm-up moves the actor
  EXPECT_TRUE(agent.Update(buffer.Sample(16, gen), &gen, 2).actor_updated);
  EXPECT_FALSE(torch::equal(Flat(*agent.actor), actor));
}

TEST(ReplayBufferTest, NStepDiscountsBootstrapPerTransition) {
  DdpgOptions o;
  o.hidden = 8;
  o.discount = 0.5;
  torch::manual_seed(6);
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  Batch b;
  b.observation = torch::tensor({{2600.0f, -0.01f, 1.0f}, {2590.0f, -0.01f, 1.0f}});
  b.next_observation = b.observation;
  b.action = torch::zeros({2, 1});
  b.reward = torch::tensor({{1.0f}, {2.0f}});
  b.done = torch::zeros({2, 1});
  const torch::Tensor one_step = agent.Target(b);
  b.discount = torch::tensor({{0.125f}, {0.0625f}});  // 0.5^3, 0.5^4
  const torch::Tensor n_step = agent.Target(b);
  torch::NoGradGuard no_grad;
  const torch::Tensor q = agent.critic_target->forward(
      b.next_observation, agent.actor_target->forward(b.next_observation));
  EXPECT_NEAR(one_step[0][0].item<double>(), 1.0 + 0.5 * q[0][0].item<double>(), 1e-6);
  EXPECT_NEAR(n_step[0][0].item<double>(), 1.0 + 0.125 * q[0][0].item<double>(), 1e-6);
  EXPECT_NEAR(n_step[1][0].item<double>(), 2.0 + 0.0625 * q[1][0].item<double>(), 1e-6);
}

// Rewards 1, 2, 3, 4 over a 4-step episode, n = 3, discount 0.5, observation k = {k}: by hand,
// the first two rows sum three rewards (1 + 1 + 0.75 = 2.75, 2 + 1.5 + 1 = 4.5, factor 0.125)
// and bootstrap from the observations 3 and 4 steps on; at the end the rest sum what remains
// (3 + 2 = 5 at 0.25, then 4 at 0.5), from the last observation.
TEST(ReplayBufferTest, NStepQueueSumsTheHeldRewardsAndFlushesAtTheEnd) {
  ReplayBuffer buffer(10, 1, 1, true);
  NStepQueue queue(3, 0.5, 1, 1);
  for (int k = 0; k < 4; ++k) {
    const float observation = static_cast<float>(k), next = static_cast<float>(k + 1);
    const float action = 0.1f * static_cast<float>(k), reward = static_cast<float>(k + 1);
    queue.Push(buffer, &observation, &action, reward, &next, k == 3, k == 3);
    EXPECT_EQ(buffer.size(), k < 2 ? 0 : (k == 2 ? 1 : 4)) << "after step " << k;
  }
  torch::serialize::OutputArchive out;
  buffer.Save(out);
  std::ostringstream bytes;
  out.save_to(bytes);
  std::istringstream in_bytes(bytes.str());
  torch::serialize::InputArchive in;
  in.load_from(in_bytes);
  auto column = [&](const char* key) {
    torch::Tensor t;
    in.read(key, t);
    std::vector<float> v(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    return v;
  };
  EXPECT_EQ(column("replay.observation"), (std::vector<float>{0.0f, 1.0f, 2.0f, 3.0f}));
  EXPECT_EQ(column("replay.action"), (std::vector<float>{0.0f, 0.1f, 0.2f, 0.3f}));
  EXPECT_EQ(column("replay.reward"), (std::vector<float>{2.75f, 4.5f, 5.0f, 4.0f}));
  EXPECT_EQ(column("replay.discount"), (std::vector<float>{0.125f, 0.125f, 0.25f, 0.5f}));
  EXPECT_EQ(column("replay.next_observation"), (std::vector<float>{3.0f, 4.0f, 4.0f, 4.0f}));
  EXPECT_EQ(column("replay.done"), (std::vector<float>{0.0f, 1.0f, 1.0f, 1.0f}));
  // a new episode starts empty: a cleared queue writes nothing of the old one
  const float o = 9.0f, a = 0.0f;
  queue.Push(buffer, &o, &a, 1.0f, &o, false, false);
  queue.Clear();
  queue.Push(buffer, &o, &a, 1.0f, &o, true, true);
  EXPECT_EQ(buffer.size(), 5);
  // n = 1 holds nothing: each step is written as it comes, with the factor 0.5
  ReplayBuffer one_step(10, 1, 1, true);
  NStepQueue plain(1, 0.5, 1, 1);
  plain.Push(one_step, &o, &a, 7.0f, &o, false, false);
  EXPECT_EQ(one_step.size(), 1);
  torch::Generator generator = at::detail::createCPUGenerator(1);
  const Batch row = one_step.Sample(1, generator);
  EXPECT_EQ(row.reward.item<float>(), 7.0f);
  EXPECT_EQ(row.discount.item<float>(), 0.5f);
}

TEST(ReplayBufferTest, CheckpointHoldsOnlyTheFilledRows) {
  testing::TempDir dir;
  auto saved_bytes = [&](long rows) {
    ReplayBuffer buffer(100000, 3, 2, true);
    for (long i = 0; i < rows; ++i) {
      const float obs[3] = {1.0f, 2.0f, 3.0f};
      const float act[2] = {0.1f, 0.2f};
      buffer.Add(obs, act, 1.0f, obs, false, 0.9f);
    }
    torch::serialize::OutputArchive out;
    buffer.Save(out);
    const std::string path = dir.path() + "/replay" + std::to_string(rows) + ".pt";
    out.save_to(path);
    return static_cast<double>(std::filesystem::file_size(path));
  };
  const double small = saved_bytes(10), large = saved_bytes(10000);
  // 100000 rows x 10 floats would be 4 MB; 10000 rows are 0.4 MB
  EXPECT_LT(small, 20000.0);
  EXPECT_GT(large, 350000.0);
  EXPECT_LT(large, 600000.0);
}

// A step-limit transition is stored as terminal (done = 1, no bootstrap) exactly when the task
// penalises the step limit, else as a truncation (done = 0: its value bootstraps).
TEST(TrainerTest, StepLimitTransitionsAreTerminalOnlyWhenPenalised) {
  for (double penalty : {0.0, 25.0}) {
    testing::TempDir dir;
    TrainerSetup setup;
    auto atm = std::make_shared<const Atmosphere>(
        std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007")),
        DensityInterpolation::kLogLinear);
    setup.model = std::make_shared<const FlightModel>(Planet{}, atm, VehicleParams{});
    setup.environment.max_steps = 3;
    setup.environment.step_limit_penalty = penalty;
    setup.ddpg.hidden = 8;
    setup.training.max_episodes = 2;
    setup.training.warmup_steps = 1000;  // no update: the replay holds the flights as flown
    setup.training.checkpoint_every = 100;
    setup.run_dir = dir.path();
    setup.plots = false;
    Trainer trainer(std::move(setup));
    trainer.Train(nullptr, {});
    const ReplayBuffer& replay = trainer.replay();
    ASSERT_EQ(replay.size(), 6) << "penalty " << penalty;
    torch::Generator gen = at::detail::createCPUGenerator(1);
    const Batch b = replay.Sample(200, gen);
    // the penalised transitions are the episodes' last: they alone are terminal
    const torch::Tensor last = b.reward.flatten() < -0.5 * penalty - 1e-9;
    const torch::Tensor done = b.done.flatten() > 0.5;
    if (penalty > 0.0) {
      EXPECT_GT(last.sum().item<long>(), 0);
      EXPECT_TRUE(torch::equal(done, last));
    } else {
      EXPECT_EQ(done.sum().item<long>(), 0);
    }
  }
}

TEST(DdpgTest, OrnsteinUhlenbeckDecaysToItsFloor) {
  OrnsteinUhlenbeck noise;
  noise.sigma_decay = 0.1;
  noise.Reset(2);
  std::mt19937_64 rng(1);
  for (int i = 0; i < 200; ++i) noise.Sample(rng);
  EXPECT_DOUBLE_EQ(noise.sigma, noise.sigma_min);
  EXPECT_EQ(noise.state.size(), 2u);
}

// A checkpoint's config resumes when its numbers read as the same doubles, however many digits
// they were written with; a changed value or key is named.
TEST(TrainerCheckpointTest, ResumeComparesConfigNumbersByValue) {
  const std::string saved =
      "# effective configuration\n[noise]\nsigma = 0.29999999999999999\n[guidance]\n"
      "replan_altitudes_m = [20000, 5000.5]\n[training]\nmax_episodes = 10\n";
  const std::string now =
      "# effective configuration\n[noise]\nsigma = 0.3\n[guidance]\n"
      "replan_altitudes_m = [20000.0, 5000.5]\n[training]\nmax_episodes = 99\n";
  EXPECT_NO_THROW(RequireSameConfig(saved, now, "c.pt"));
  std::string changed = now;
  changed.replace(changed.find("0.3"), 3, "0.2");
  try {
    RequireSameConfig(saved, changed, "c.pt");
    ADD_FAILURE() << "a changed sigma resumed";
  } catch (const InputError& e) {
    EXPECT_NE(
        std::string(e.what()).find("noise.sigma = 0.29999999999999999, the config now has 0.2"),
        std::string::npos)
        << e.what();
  }
  EXPECT_THROW(RequireSameConfig(saved, now + "[ddpg]\nhidden = 64\n", "c.pt"), InputError);
}

}  // namespace
}  // namespace titanrl
