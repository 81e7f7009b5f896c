#pragma once
// `titanrl evaluate`: a learned policy flown closed-loop in the landing environment, optimal
// guidance re-planning closed loop from the true state, and the optimal-control baseline
// replayed open-loop (the same controls at the same times), on the nominal case and on seeded
// Monte-Carlo cases that vary the atmosphere, mass, cD0 and start; optionally an oracle solves
// each case with its own true model. All fly the same cases. No libtorch here: the policy is
// behind rl/policy_file.h.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "control/guidance.h"
#include "eval/cases.h"
#include "eval/metrics.h"
#include "rl/lander_env.h"
#include "sim/dispersions.h"
#include "sim/flight_model.h"
#include "sim/simulator.h"

namespace titanrl {

/// The [evaluation] section: success limits and the Monte-Carlo dispersions of `titanrl evaluate`.
struct EvaluationOptions {
  long episodes = 100;        ///< dispersed cases
  std::uint64_t seed = 7;     ///< fixes the dispersed cases
  TouchdownLimits touchdown;  ///< success: a soft touchdown
  /// the dispersed cases of `evaluate`, and of `train` when training.dispersed_fraction > 0
  DispersionOptions dispersions;
  long threads = 2;  ///< worker threads for the flights
  /// The landing site ([target]; not one of this section's keys): with it enabled every flight
  /// is judged by its miss too, the guidance re-plans to it and the oracle solves to it
  LandingSite target;
  /// who flies: "policy" (needs --policy), "replanning" (optimal guidance re-planning closed
  /// loop: about 7 s per case and core here, so not by default), "open_loop" (the baseline's plan
  /// replayed)
  std::vector<std::string> contenders = {"policy", "open_loop"};
  bool oracle = false;              ///< also solve each case with its own true model
  int oracle_max_iterations = 300;  ///< IPOPT iterations of an oracle solve
  /// wall seconds of an oracle solve (0: none, oracle_max_iterations alone: solves repeat)
  double oracle_max_solve_s = 20.0;
  /// kept trajectories (nominal flights, all with --trajectories) are sampled every
  /// final_approach_sample_interval_s below final_approach_below_km
  double final_approach_below_km = 1.0;
  double final_approach_sample_interval_s = 0.5;
  /// the stress families' dispersions and levels ([evaluation.wide], ...; DefaultFamily)
  StressFamily wide = DefaultFamily(Scenario::kWide);
  StressFamily profile = DefaultFamily(Scenario::kProfile);
  StressFamily winds = DefaultFamily(Scenario::kWinds);
  StressFamily sensing = DefaultFamily(Scenario::kSensing);
  StressFamily actuation = DefaultFamily(Scenario::kActuation);
  StressFamily all = DefaultFamily(Scenario::kAll);
  /// The options of a stress family.
  const StressFamily& Family(Scenario family) const;

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("episodes", &episodes);
    a("seed", &seed);
    a("max_vertical_speed_ms", &touchdown.max_vertical_speed_ms);
    a("max_horizontal_speed_ms", &touchdown.max_horizontal_speed_ms);
    dispersions.Serialize(a);
    a("threads", &threads);
    a("contenders", &contenders);
    a("oracle", &oracle);
    a("oracle_max_iterations", &oracle_max_iterations);
    a("oracle_max_solve_s", &oracle_max_solve_s);
    a("final_approach_below_km", &final_approach_below_km);
    a("final_approach_sample_interval_s", &final_approach_sample_interval_s);
    a.Table("wide", &wide);
    a.Table("profile", &profile);
    a.Table("winds", &winds);
    a.Table("sensing", &sensing);
    a.Table("actuation", &actuation);
    a.Table("all", &all);
  }
};
void Validate(const EvaluationOptions& options);

/// The model and settings the evaluator flies with (the app fills it from a config).
struct EvaluatorSetup {
  Planet planet;
  AtmosphereOptions
      atmosphere;  ///< the nominal atmosphere (dispersed cases vary its table and scale)
  VehicleParams vehicle;
  IntegratorOptions integrator;
  LanderEnvOptions environment;  ///< the policy's environment; its start is the nominal start
  GuidanceOptions guidance;      ///< the re-planning guidance
  EvaluationOptions evaluation;
  double sample_interval_s = 10.0;  ///< trajectory spacing (<= 0: 10 s)
  double t_end_s = 120000.0;        ///< flight time limit (at least 4 x the baseline's last start)
};

/// The nominal case of a setup: its model and the environment's start.
FlightCase NominalCase(const EvaluatorSetup& setup);

/// The optimal-control baseline, as read from an optimize solution.json.
struct Baseline {
  std::string path;
  ControlSchedule schedule;          ///< its controls, replayed open loop
  double initial_altitude_km = 0.0;  ///< its start (must be the environment's)
  nlohmann::json summary;            ///< its own touchdown and cost (summary.json "baseline")
  std::optional<LandingPlan> plan;  ///< its problem and point: needed by re-planning and the oracle
};

/// Who flies.
struct ContenderSelection {
  bool policy = false, replanning = false, open_loop = false, oracle = false;
};
/// The contenders of a run from their names (policy, replanning, open_loop: InputError naming
/// --contenders for another, and --policy when the policy is named without a policy file).
ContenderSelection SelectContenders(const std::vector<std::string>& names, bool have_policy,
                                    bool oracle);

/// Dispersed cases fly in lockstep groups of this many consecutive indices (one batched
/// forward of this many rows per group and tick, each case in its own row): a case's flight
/// does not depend on how many ranks or threads run, nor on which other cases are flown.
inline constexpr long kLockstepGroup = 50;

struct EvaluationRequest {
  EvaluatorSetup setup;
  ContenderSelection contenders;
  std::string policy_path;  ///< needed when contenders.policy
  Baseline baseline;        ///< its plan needed when contenders.replanning or .oracle
  bool nominal = true;
  long dispersed = 0;  ///< Monte-Carlo cases (0 = none)
  /// the stress families flown, `dispersed` cases each (or `family_cases` when > 0)
  std::vector<Scenario> families;
  long family_cases = 0;
  /// the families' levels multiplied by this (a robustness curve's point; 1: as stated)
  double family_level = 1.0;
  /// the numbers (1..dispersed) of the dispersed cases to fly, of the `dispersed` drawn; empty:
  /// all of them
  std::vector<long> only_cases;
  std::uint64_t seed = 7;
  bool keep_trajectories = false;  ///< keep every flight's trajectory (nominal always kept)
  long threads = 2;
  /// Under mpirun the groups of cases are dealt to the ranks and gathered on rank 0; false: this
  /// process flies them all (a rank of a sweep evaluating its own trial)
  bool across_ranks = true;
};

struct EvaluationResult {
  std::vector<FlightRecord> flights;
  nlohmann::json policy_metadata;
  nlohmann::json baseline_summary;       ///< the solution's own touchdown and cost
  double inference_us_per_action = 0.0;  ///< batch of one, mean of repeated calls
  double policy_wall_s = 0.0, baseline_wall_s = 0.0, replanning_wall_s = 0.0, oracle_wall_s = 0.0;
  long policy_actions = 0;
  std::vector<std::string> contenders_run;      ///< record names (ContenderNames) that flew
  std::vector<std::string> contenders_not_run;  ///< and those that did not
};

/// Loads and checks the policy and checks the baseline against the setup, then flies every
/// case (InputError on bad inputs, before any flight).
EvaluationResult RunEvaluation(const EvaluationRequest& request);

}  // namespace titanrl
