// DDPG update throughput of the C++ agent on synthetic replay data, the setting of
// ../shared/peers/ddpg_update_peer.py (same networks, Adam, tau 1e-3, gamma 0.99, 100,000
// transitions). Run with tools/bench_ddpg, which runs the peer beside it.
#include <benchmark/benchmark.h>

#include "rl/ddpg.h"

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
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                       benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DdpgUpdate)->Args({64, 1})->Args({256, 1})->Unit(benchmark::kMicrosecond)->MinTime(3.0);

}  // namespace
}  // namespace titanrl

BENCHMARK_MAIN();
