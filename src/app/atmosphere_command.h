#pragma once
// `titanrl atmosphere`: the Titan atmosphere tables' values and Figure 15.3.

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

namespace titanrl {

struct AtmosphereFlags {
  std::string table = "justus_braun_2007";
  std::string interpolation = "log";
  std::vector<double> altitudes_km;
  std::string csv, plot;
  double step_km = 5.0;
  double max_altitude_km = 1400.0;
};
CLI::App* AddAtmosphereCommand(CLI::App& app, AtmosphereFlags& flags);
int RunAtmosphere(const AtmosphereFlags& flags);

}  // namespace titanrl
