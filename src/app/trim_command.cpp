#include "app/trim_command.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "app/cli_options.h"
#include "app/config.h"
#include "control/trim.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"

namespace titanrl {

CLI::App* AddTrimCommand(CLI::App& app, TrimFlags& flags) {
  CLI::App* cmd = app.add_subcommand(
      "trim", "Level-flight equilibrium (chapter 15.5) and an hour of flight from it");
  cmd->add_option("--config", flags.config_path, "TOML config file (default: built-in)");
  AddSetOption(cmd, &flags.overrides);
  cmd->add_option("--altitude-km", flags.altitudes_km, "trim altitudes, km")->capture_default_str();
  cmd->add_option("--wetted-area-m2", flags.wetted_area_m2,
                  "override vehicle.wetted_area_m2 (the book's level-flight script uses 20)");
  cmd->add_option(
         "--method", flags.method,
         "max-lift-to-drag (alpha at equation 15.11, exact) or nelder-mead (the book's search)")
      ->capture_default_str();
  cmd->add_option("--duration-s", flags.duration_s, "simulated time from the trim, s")
      ->capture_default_str();
  cmd->add_option("--out", flags.out_dir, "write trim.json and the Figure 15.5 plot here");
  AddPlotFormatOption(cmd, &flags.plot_format, "the Figure 15.5 plot");
  return cmd;
}

int RunTrim(const TrimFlags& f) {
  Config config = LoadConfigOrDefaults(f.config_path, f.overrides);
  if (f.wetted_area_m2) {
    Require(std::isfinite(*f.wetted_area_m2) && *f.wetted_area_m2 > 0.0 && *f.wetted_area_m2 <= 1e4,
            "--wetted-area-m2", *f.wetted_area_m2, "must be finite and > 0 (at most 1e4 m^2)");
    config.vehicle.wetted_area_m2 = *f.wetted_area_m2;
  }
  Require(std::isfinite(f.duration_s) && f.duration_s > 0.0 && f.duration_s <= 1e6, "--duration-s",
          f.duration_s, "must be in (0, 1e6] s");
  for (double h : f.altitudes_km) {
    Require(std::isfinite(h) && h >= 0.0 && h <= 1e5, "--altitude-km", h,
            "must be finite and in [0, 1e5] km");
  }
  Validate(config);
  const TrimMethod method = ParseTrimMethod(f.method, "--method");
  std::optional<StagedDirectory> out;
  if (!f.out_dir.empty()) out.emplace(f.out_dir, "trim", "--out");
  const auto model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  Simulator sim(model, config.integrator);
  nlohmann::json all = nlohmann::json::array();
  std::vector<LevelFlight> flights;
  bool all_ok = true;
  std::string unconverged;
  for (double h : f.altitudes_km) {
    const TrimResult trim = TrimLevelFlight(*model, h, method);
    all_ok &= trim.converged;
    if (!trim.converged) unconverged += (unconverged.empty() ? "" : ", ") + Fixed(h, 3) + " km";
    TrajectoryRecorder rec(f.duration_s / 360.0);
    const State x0 = {h, 0.0, trim.speed_ms / kMetersPerKm};
    const RunResult run =
        Fly(sim, 0.0, x0, MakeConstantLaw({trim.alpha_rad, trim.thrust_n}), f.duration_s, &rec);
    double max_drift_m = 0.0;
    for (const auto& s : rec.samples())
      max_drift_m = std::max(max_drift_m, std::fabs(s.x[0] - h) * kMetersPerKm);
    const double final_drift_m = (run.x[0] - h) * kMetersPerKm;
    std::cout << "trim at " << h << " km (" << ToString(method) << "): alpha "
              << Fixed(trim.alpha_rad * kRadToDeg, 4) << " deg, speed " << Fixed(trim.speed_ms, 4)
              << " m/s, thrust " << Fixed(trim.thrust_n, 4) << " N, residual " << std::scientific
              << std::setprecision(3) << trim.residual_ms2 << " m/s^2" << std::defaultfloat
              << (trim.converged ? "" : " (NOT converged: " + trim.message + ")") << "\n";
    std::cout << "  " << Fixed(f.duration_s, 0) << " s from the trim: " << ToString(run.status)
              << ", altitude drift " << std::scientific << std::setprecision(3) << final_drift_m
              << " m at the end, " << max_drift_m << " m at most" << std::defaultfloat << "\n";
    all.push_back({{"altitude_km", h},
                   {"method", ToString(method)},
                   {"alpha_rad", trim.alpha_rad},
                   {"alpha_deg", trim.alpha_rad * kRadToDeg},
                   {"speed_ms", trim.speed_ms},
                   {"thrust_n", trim.thrust_n},
                   {"residual_ms2", trim.residual_ms2},
                   {"converged", trim.converged},
                   {"message", trim.message},
                   {"evaluations", trim.evaluations},
                   {"duration_s", f.duration_s},
                   {"status", ToString(run.status)},
                   {"final_altitude_drift_m", final_drift_m},
                   {"max_altitude_drift_m", max_drift_m}});
    flights.push_back({h, trim.speed_ms, rec.samples()});
  }
  if (out) {
    WriteJson(out->File("trim.json"), all);
    if (f.plot_format != "none") {
      WriteLevelFlightPlot(out->File("level_flight." + f.plot_format), flights,
                           "Level flight from the trim (" + f.method + "), wetted area " +
                               Fixed(config.vehicle.wetted_area_m2, 1) + " m^2");
    }
    out->Commit();
    std::cout << "  wrote " << f.out_dir << "/trim.json"
              << (f.plot_format != "none" ? " and level_flight." + f.plot_format : "") << "\n";
  }
  if (!all_ok) {
    std::cerr << "titanrl: failure: the trim did not converge at " << unconverged
              << (out ? " (its outputs are written)" : "") << "\n";
  }
  return all_ok ? 0 : 1;
}

}  // namespace titanrl
