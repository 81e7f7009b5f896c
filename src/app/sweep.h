#pragma once
// `titanrl sweep`: training sweeps. A sweep file names a base config, configurations (a grid
// or a list of SECTION.KEY overrides), seeds, a training budget and an evaluation; every
// configuration x seed is a trial that trains and then evaluates. Under mpirun the trials are
// dealt to the ranks; rank 0 writes trials.csv, summary.csv and report.html. A sweep run again
// into the same directory keeps its finished trials and resumes the others from their
// checkpoints. See docs/sweeps.md.

#include <CLI/CLI.hpp>
#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "sim/flight_model.h"

namespace titanrl {

/// One configuration: overrides of the base config, in the order given.
struct SweepConfiguration {
  std::string name;  ///< directory-safe: letters, digits, '_' and '-'
  std::vector<std::pair<std::string, std::string>> overrides;  ///< SECTION.KEY, VALUE as TOML text
  std::string OverridesText() const;  ///< "key=value; key=value" ("" for none)
};

struct SweepSpec {
  std::string source;       ///< the sweep file
  std::string base_config;  ///< path of the base config (relative to the working directory)
  std::vector<std::uint64_t> seeds;
  std::vector<SweepConfiguration> configurations;
  long budget_episodes = 0;    ///< training.max_episodes of every trial (0 = no episode limit)
  double budget_wall_s = 0.0;  ///< training.wall_budget_s of every trial (0 = none)
  long evaluation_cases = 100;
  std::uint64_t evaluation_seed = 7;
  std::vector<std::string> contenders{"policy", "baseline"};
  std::string baseline = "models/optimal_landing/solution.json";
  std::string policy = "best";        ///< "best" (best_policy.pt) or "final" (policy.pt)
  long evaluation_threads = 0;        ///< 0: the config's evaluation.threads alone, 1 under mpirun
  long training_threads = 0;          ///< 0: the config's training.threads
  double threshold_heat_ratio = 1.3;  ///< time to threshold: nominal heat / the baseline's ...
  double threshold_success = 0.95;    ///< ... and the selection cases' soft share
};

/// Parses and checks a sweep file (InputError naming the file's key on any problem, before any
/// work): unknown keys, empty grids, missing seeds, overrides of keys no config has.
SweepSpec ParseSweepSpec(const std::string& text, const std::string& source);

/// The time to threshold of a trained run by its selection flights: the first checkpoint whose
/// nominal flight is soft by `limits` and within spec.threshold_heat_ratio of
/// `baseline_nominal_heat`, with at least spec.threshold_success of its selection cases soft.
/// With training.members > 1 (`training`, the run summary's section, lists them) the earliest
/// over the members' evaluations.csv, all judged on one clock and the run seed's selection
/// cases. Returns {wall_s, episode, member (0: a single learner)}, NaNs when none passes.
std::array<double, 3> RunTimeToThreshold(const std::string& run_dir, const nlohmann::json& training,
                                         const SweepSpec& spec, double baseline_nominal_heat,
                                         const TouchdownLimits& limits);

struct SweepFlags {
  std::string spec_path;
  std::string out_dir;
};
CLI::App* AddSweepCommand(CLI::App& app, SweepFlags& flags);
int RunSweep(const SweepFlags& flags);

}  // namespace titanrl
