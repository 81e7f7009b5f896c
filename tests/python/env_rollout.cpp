// Flies the landing environment of a config with a fixed action sequence and prints every
// step at full precision: the reference the Python module's rollout must equal bit for bit.
//   env_rollout CONFIG SEED [SECTION.KEY=VALUE ...]
// Action k: alpha = low + (high - low) * ((37 k) mod 101) / 100, thrust likewise with 53.

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "app/config.h"
#include "rl/lander_env.h"
#include "util/error.h"

int main(int argc, char** argv) {
  using namespace titanrl;
  if (argc < 3) {
    std::fprintf(stderr, "usage: env_rollout CONFIG SEED [SECTION.KEY=VALUE ...]\n");
    return 2;
  }
  try {
    const Config config = LoadConfig(argv[1], std::vector<std::string>(argv + 3, argv + argc));
    LanderEnv env(BuildFlightModel(config.planet, config.atmosphere, config.vehicle),
                  config.integrator, config.environment);
    Observation o = env.Reset(std::strtoull(argv[2], nullptr, 10));
    auto print = [](const Observation& x) {
      for (int j = 0; j < x.size; ++j) std::printf("%s%.17g", j ? " " : "", x[j]);
    };
    std::printf("reset ");
    print(o);
    std::printf("\n");
    const BoxSpec& a = env.action_spec();
    for (long k = 0;; ++k) {
      std::vector<double> action;
      const long mult[] = {37, 53};
      for (std::size_t j = 0; j < a.size(); ++j) {
        action.push_back(a.low[j] +
                         (a.high[j] - a.low[j]) * static_cast<double>((mult[j] * k) % 101) / 100.0);
      }
      const StepResult r = env.Step(action);
      std::printf("step ");
      print(r.observation);
      std::printf(" %.17g %d %d %s\n", r.reward, r.terminated ? 1 : 0, r.truncated ? 1 : 0,
                  r.done() ? ToString(r.end).c_str() : "-");
      if (r.done()) break;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "env_rollout: %s\n", e.what());
    return 2;
  }
  return 0;
}
