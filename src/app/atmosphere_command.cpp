#include "app/atmosphere_command.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/solution_file.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

namespace {

constexpr const char* kCsvHeader =
    "table,altitude_km,density_kgm3,temperature_k,speed_of_sound_ms,scale_height_km";
constexpr const char* kCsvWhat = "an atmosphere CSV that titanrl atmosphere --csv wrote";
constexpr const char* kFigureWhat = "a PNG or SVG image";

bool IsAtmosphereCsv(const std::string& path) { return FileStartsWith(path, kCsvHeader); }

}  // namespace

CLI::App* AddAtmosphereCommand(CLI::App& app, AtmosphereFlags& flags) {
  CLI::App* cmd =
      app.add_subcommand("atmosphere", "Titan atmosphere tables: values and Figure 15.3");
  cmd->add_option("--table", flags.table,
                  "table name (justus_braun_2007, yelle1997_min/avg/max), a CSV path, or all")
      ->capture_default_str();
  cmd->add_option("--interpolation", flags.interpolation, "density interpolation: log or linear")
      ->capture_default_str();
  cmd->add_option("--altitude-km", flags.altitudes_km,
                  "altitudes to print, km (default: 0 to 1400 km at a few points)");
  cmd->add_option("--csv", flags.csv,
                  "write values to this CSV (grid of --step-km, or --altitude-km)");
  cmd->add_option("--plot", flags.plot, "write Figure 15.3 to this .png or .svg");
  cmd->add_option("--step-km", flags.step_km, "grid spacing for --csv and --plot, km")
      ->capture_default_str();
  cmd->add_option("--max-altitude-km", flags.max_altitude_km, "top of the grid, km")
      ->capture_default_str();
  return cmd;
}

int RunAtmosphere(const AtmosphereFlags& f) {
  const DensityInterpolation mode = ParseDensityInterpolation(f.interpolation, "--interpolation");
  Require(std::isfinite(f.step_km) && f.step_km > 0.0, "--step-km", f.step_km, "must be > 0");
  Require(std::isfinite(f.max_altitude_km) && f.max_altitude_km > 0.0 && f.max_altitude_km <= 1e5,
          "--max-altitude-km", f.max_altitude_km, "must be in (0, 1e5] km");
  Require(f.max_altitude_km / f.step_km <= 1e6, "--step-km", f.step_km,
          "must leave at most 1e6 grid rows up to --max-altitude-km");
  for (double h : f.altitudes_km) Require(std::isfinite(h), "--altitude-km", h, "must be finite");
  if (!f.plot.empty()) ValidatePlotPath(f.plot, "--plot");
  if (!f.plot.empty()) RequireReplaceableFile(f.plot, "--plot", kFigureWhat, IsFigureFile);
  if (!f.csv.empty()) RequireReplaceableFile(f.csv, "--csv", kCsvWhat, IsAtmosphereCsv);
  std::vector<std::string> names =
      f.table == "all" ? BuiltinAtmosphereTables() : std::vector<std::string>{f.table};
  std::vector<Atmosphere> atmospheres;
  for (const auto& name : names) {
    atmospheres.emplace_back(std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(name)),
                             mode);
  }
  std::vector<double> grid;
  for (double h = 0.0; h <= f.max_altitude_km + 1e-9; h += f.step_km) grid.push_back(h);
  const std::vector<double>& print_at =
      f.altitudes_km.empty() ? std::vector<double>{0, 10, 50, 100, 200, 300, 500, 900, 1400}
                             : f.altitudes_km;
  std::cout << std::left << std::setw(20) << "table" << std::right << std::setw(12) << "altitude_km"
            << std::setw(15) << "density_kgm3" << std::setw(15) << "temperature_K" << std::setw(19)
            << "speed_of_sound_ms" << std::setw(17) << "scale_height_km"
            << "\n";
  for (const Atmosphere& atm : atmospheres) {
    for (double h : print_at) {
      const AtmosphereSample s = atm.At(h);
      std::cout << std::left << std::setw(20) << atm.table().name() << std::right << std::setw(12)
                << h << std::setw(15) << std::setprecision(6) << s.density_kgm3 << std::setw(15)
                << s.temperature_k << std::setw(19) << s.speed_of_sound_ms << std::setw(17)
                << atm.ScaleHeightKm(h) << "\n";
    }
  }
  const std::vector<double>& csv_at = f.altitudes_km.empty() ? grid : f.altitudes_km;
  if (!f.csv.empty()) {
    WriteOutputFile(f.csv, "--csv", kCsvWhat, IsAtmosphereCsv, [&](std::ostream& out) {
      out << kCsvHeader << "\n"
          << std::setprecision(10);
      for (const Atmosphere& atm : atmospheres) {
        for (double h : csv_at) {
          const AtmosphereSample s = atm.At(h);
          out << atm.table().name() << "," << h << "," << s.density_kgm3 << "," << s.temperature_k
              << "," << s.speed_of_sound_ms << "," << atm.ScaleHeightKm(h) << "\n";
        }
      }
    });
    std::cout << "wrote " << f.csv << "\n";
  }
  if (!f.plot.empty()) {
    RequireReplaceableFile(f.plot, "--plot", kFigureWhat, IsFigureFile);
    WriteAtmospherePlot(f.plot, atmospheres, grid,
                        "Titan atmosphere (" + f.interpolation + " density interpolation)");
    std::cout << "wrote " << f.plot << "\n";
  }
  return 0;
}

}  // namespace titanrl
