#pragma once
// `titanrl simulate` (constant or scheduled controls from a circular orbit to touchdown) and
// `titanrl land` (the chapter's ballistic landing).

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

namespace titanrl {

// Options shared by the flight commands; unset optionals keep the config's value.
struct FlightFlags {
  std::string config_path;
  std::optional<double> altitude_km, alpha_deg, thrust_n, t_end_s, sample_interval_s, rtol;
  std::optional<std::string> method, table;
  std::string controls_csv;
  std::string controls_from;
  std::string out_dir;
  std::string plot_format = "png";
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
};
CLI::App* AddSimulateCommand(CLI::App& app, FlightFlags& flags);
CLI::App* AddLandCommand(CLI::App& app, FlightFlags& flags);
int RunSimulate(const FlightFlags& flags);
int RunLand(const FlightFlags& flags);

}  // namespace titanrl
