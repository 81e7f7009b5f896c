// DDPG update throughput of the C++ agent on synthetic replay data: the book's networks, Adam,
// tau 1e-3, gamma 0.99, 100,000 transitions, the setting of the Python PyTorch peer that
// tools/bench_ddpg runs beside it (PEER=script).
#include <benchmark/benchmark.h>

#include "rl/ddpg.h"
#include "rl/lander_env.h"
#include "sim/atmosphere.h"

namespace titanrl {
namespace {

void BM_DdpgUpdate(benchmark::State& state) {
  torch::set_num_threads(static_cast<int>(state.range(1)));
  torch::manual_seed(0);
  DdpgOptions o;
  DdpgAgent agent(3, 1, LandingScaling(2575.0, {0.0}, {0.26}), o);
  const std::int64_t n = 100000;
  ReplayBuffer buffer(n, 3, 1);
  const torch::Tensor obs = torch::randn({n, 3}), act = torch::rand({n, 1}) * 2 - 1,
                      rew = torch::randn({n}), nobs = torch::randn({n, 3});
  for (std::int64_t i = 0; i < n; ++i) {
    buffer.Add(obs[i].data_ptr<float>(), act[i].data_ptr<float>(), rew[i].item<float>(),
               nobs[i].data_ptr<float>(), false);
  }
  torch::Generator gen = at::detail::createCPUGenerator(1);
  for (int i = 0; i < 200; ++i) agent.Update(buffer.Sample(state.range(0), gen));
  for (auto _ : state) agent.Update(buffer.Sample(state.range(0), gen));
  state.counters["updates_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DdpgUpdate)
    ->Args({64, 1})
    ->Args({256, 1})
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(3.0);

// Environment steps per second of N landing environments stepped together the way the
// trainer does it: one batched actor forward for all of them, then one Step each, episodes
// restarting as they end (default landing task: 10 s intervals shrinking below 1 km).
// Arguments: N, and the integrator (0 = adams; 1 = erk, the default).
void BM_EnvironmentSteps(benchmark::State& state) {
  torch::set_num_threads(1);
  torch::manual_seed(0);
  const long n = state.range(0);
  auto table = std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007"));
  auto model = std::make_shared<const FlightModel>(
      Planet{}, std::make_shared<const Atmosphere>(table, DensityInterpolation::kLogLinear, 1.0),
      VehicleParams{});
  LanderEnvOptions options;
  IntegratorOptions integrator;
  integrator.method = state.range(1) == 1 ? IntegratorMethod::kErk : IntegratorMethod::kAdams;
  std::vector<std::unique_ptr<LanderEnv>> envs;
  std::vector<Observation> obs;
  for (long i = 0; i < n; ++i) {
    envs.push_back(std::make_unique<LanderEnv>(model, integrator, options));
    obs.push_back(envs.back()->Reset(i));
  }
  DdpgOptions o;
  DdpgAgent agent(3, 2, LandingScaling(2575.0, {0.0, 0.0}, {0.785398, 400.0}), o);
  std::vector<float> flat(3 * n);
  long steps = 0;
  for (auto _ : state) {
    for (long i = 0; i < n; ++i) {
      for (int j = 0; j < 3; ++j) flat[3 * i + j] = static_cast<float>(obs[i][j]);
    }
    torch::Tensor a;
    {
      torch::NoGradGuard no_grad;
      a = agent.actor->ToPhysical(agent.actor->forward(torch::from_blob(flat.data(), {n, 3})))
              .contiguous();
    }
    const float* p = a.data_ptr<float>();
    for (long i = 0; i < n; ++i) {
      const StepResult r = envs[i]->Step({p[2 * i], p[2 * i + 1]});
      obs[i] = r.done() ? envs[i]->Reset(steps + i) : r.observation;
    }
    steps += n;
  }
  state.counters["env_steps_per_s"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EnvironmentSteps)
    ->Args({1, 0})
    ->Args({8, 0})
    ->Args({64, 0})
    ->Args({1, 1})
    ->Args({8, 1})
    ->Args({64, 1})
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(3.0);

}  // namespace
}  // namespace titanrl

BENCHMARK_MAIN();
