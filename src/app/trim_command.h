#pragma once
// `titanrl trim`: the level-flight equilibrium of chapter 15.5 and an hour of flight from it.

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

namespace titanrl {

struct TrimFlags {
  std::string config_path;
  std::vector<double> altitudes_km = {1.0, 100.0};
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
  std::optional<double> wetted_area_m2;
  std::string method = "max-lift-to-drag";
  double duration_s = 3600.0;
  std::string out_dir;
  std::string plot_format = "png";
};
CLI::App* AddTrimCommand(CLI::App& app, TrimFlags& flags);
int RunTrim(const TrimFlags& flags);

}  // namespace titanrl
