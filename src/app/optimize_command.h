#pragma once
// `titanrl optimize`: the optimal landing (chapter 15.6) from the orbit or from any state,
// re-planned from an earlier plan or warm-started from one; writes solution.json.

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

namespace titanrl {

struct OptimizeFlags {
  std::string config_path = "configs/optimal_landing.toml";
  std::string out_dir = "runs/optimize";
  std::optional<std::string> solver, gradients, transcription, warm_start, method, replan_from;
  std::vector<double> initial_state;  ///< r km, ur km/s, ut km/s
  std::optional<double> start_time_s;
  std::optional<double> target_km;  ///< --target-km: [target] enabled at this downrange
  std::optional<int> segments, max_iterations, threads;
  std::string plot_format = "png";
  std::vector<std::string> overrides;          ///< --set SECTION.KEY=VALUE
  std::vector<double> budget_sweep_kg;         ///< --budget-sweep: propellant budgets (kg)
  std::optional<double> budget_resolution_kg;  ///< default 5 kg
  std::optional<int> footprint_sites;          ///< --footprint: the footprint with N sites
  std::optional<long> footprint_cases;         ///< --footprint-cases: dispersed intervals
};
CLI::App* AddOptimizeCommand(CLI::App& app, OptimizeFlags& flags);
int RunOptimize(const OptimizeFlags& flags);

}  // namespace titanrl
