#pragma once
// `titanrl optimize --footprint N`: the landing footprint of the start. The nearest and the
// farthest soft touchdown within the propellant budget (the downrange as the cost), the
// heat-optimal landing to N sites spread across that interval (the footprint curve: heat load
// against the site's downrange), and with --footprint-cases K the reachable interval of K
// dispersed cases (the evaluation's dispersions and seed): how far it moves. Writes
// footprint.json, footprint.csv (one row per site) and the figure.

#include <string>

#include "app/config.h"

namespace titanrl {

struct FootprintRequest {
  int sites = 9;             ///< heat-optimal solves across the interval (ends included)
  long dispersed_cases = 0;  ///< reachable intervals of this many dispersed cases
  std::string out_dir;
  std::string plot_format = "png";
};

/// Runs it; returns the exit status (0 when the nominal interval was solved).
int RunFootprint(const Config& config, const FootprintRequest& request);

}  // namespace titanrl
