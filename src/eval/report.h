#pragma once
// The evaluation report: report.html (self-contained: styles inline, plots as data: URIs),
// report.md (plots next to it), summary.json (every number the report shows), flights.csv
// (one row per flight and contender) and, on request, every flight's trajectory. Everything
// is written to a staging directory that replaces the output directory only when complete.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "eval/evaluator.h"

namespace titanrl {

struct ReportContext {
  std::string out_dir;
  std::string policy_path, baseline_path;
  std::string config_source, config_toml;
  std::vector<std::string> scenarios;
  long dispersed = 0;
  std::vector<long> only_cases;  ///< the dispersed cases flown, when not all of them
  std::uint64_t seed = 0;
  TouchdownLimits touchdown;      ///< the success limits
  LandingSite target;             ///< the site flights are judged by (when enabled)
  DispersionOptions dispersions;  ///< the ranges the dispersed cases are drawn from
  FlightCase nominal_case;        ///< what they are drawn around
  /// the stress families flown, each with its dispersions and levels
  std::vector<std::pair<std::string, StressFamily>> stress_families;
  /// the robustness curves (RobustnessCurves), null without --stress-levels
  nlohmann::json robustness;
  std::string training_metrics_csv;  ///< the policy's run metrics.csv, "" when absent
  bool write_trajectories = false;
  std::string command_line;
  std::string plot_format = "png";  ///< "png" or "none"
  long threads = 1;
  int mpi_ranks = 1;  ///< ranks that flew the cases
};

/// The summary.json content (also the source of every number in the report).
nlohmann::json EvaluationSummary(const ReportContext& context, const EvaluationResult& result);

/// "87 soft, 13 hard, 1 out of bounds": an aggregate's outcome counts in words.
std::string Outcomes(const nlohmann::json& outcomes);

/// Per stress family and contender, the soft-landing rate (with its Wilson interval) of each
/// run in `runs` (one per stress level, the families' levels multiplied by it), the oracle's
/// landable share among them: {"FAMILY": {"levels": [...], "contenders": {"policy": [{"level",
/// "flights", "successes", "success_rate", "wilson_low", "wilson_high"}, ...]}}}.
nlohmann::json RobustnessCurves(const std::vector<std::pair<double, EvaluationResult>>& runs);

/// Writes the whole report; returns the summary.
nlohmann::json WriteEvaluationReport(const ReportContext& context, const EvaluationResult& result);

}  // namespace titanrl
