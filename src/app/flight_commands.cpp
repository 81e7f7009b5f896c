#include "app/flight_commands.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <sstream>

#include "app/cli_options.h"
#include "app/config.h"
#include "app/solution_file.h"
#include "eval/figures.h"
#include "eval/flight_outputs.h"
#include "util/error.h"
#include "util/files.h"
#include "util/parse.h"

namespace titanrl {

namespace {

// The flags over the config, then the config validated: an error in a field a flag set names
// the flag.
void ApplyFlags(const FlightFlags& f, Config& c) {
  FlagFields flags;
  flags.Apply(f.altitude_km, c.simulation.initial_altitude_km, "simulation.initial_altitude_km",
              "--altitude-km");
  flags.Apply(f.alpha_deg, c.simulation.alpha_deg, "simulation.alpha_deg", "--alpha-deg");
  flags.Apply(f.thrust_n, c.simulation.thrust_n, "simulation.thrust_n", "--thrust-n");
  flags.Apply(f.t_end_s, c.simulation.t_end_s, "simulation.t_end_s", "--t-end-s");
  flags.Apply(f.sample_interval_s, c.simulation.sample_interval_s, "simulation.sample_interval_s",
              "--sample-interval-s");
  flags.Apply(f.rtol, c.integrator.rtol, "integrator.rtol", "--rtol");
  flags.Apply(f.table, c.atmosphere.table, "atmosphere.table", "--table");
  if (f.method) c.integrator.method = ParseIntegratorMethod(*f.method, "--method");
  flags.Validate(c);
}

// altitude_default and alpha_default: the defaults the command's help states (simulate's come
// from the config, land's are its own)
void AddFlightFlags(CLI::App* cmd, FlightFlags& f, const std::string& altitude_default,
                    const std::string& alpha_default) {
  cmd->add_option(
      "--config", f.config_path,
      "TOML config file (default: the built-in defaults of docs/model.md = configs/default.toml)");
  AddSetOption(cmd, &f.overrides);
  cmd->add_option("--altitude-km", f.altitude_km,
                  "initial circular-orbit altitude, km (default " + altitude_default + ")");
  cmd->add_option("--alpha-deg", f.alpha_deg,
                  "constant angle of attack, deg, in [-90, 90] (default " + alpha_default + ")");
  cmd->add_option("--thrust-n", f.thrust_n,
                  "constant thrust, N, >= 0 (default config simulation.thrust_n = 0)");
  cmd->add_option("--controls", f.controls_csv,
                  "CSV of piecewise-constant controls with header t_s,alpha_rad,thrust_n "
                  "(replaces --alpha-deg/--thrust-n)");
  cmd->add_option("--controls-from", f.controls_from,
                  "replay the controls of an optimize solution.json (its start altitude and, "
                  "unless --config is given, its configuration)");
  cmd->add_option("--t-end-s", f.t_end_s, "flight time limit, s (config simulation.t_end_s)");
  cmd->add_option("--sample-interval-s", f.sample_interval_s,
                  "trajectory.csv sample spacing, s (config simulation.sample_interval_s)");
  cmd->add_option("--rtol", f.rtol, "integrator relative tolerance (config integrator.rtol)");
  cmd->add_option("--method", f.method,
                  "integrator: erk (ARKODE explicit Runge-Kutta, Dormand-Prince 5(4), default: "
                  "fastest with frequent control changes), adams or bdf (CVODES)");
  cmd->add_option("--table", f.table, "atmosphere table name or CSV path");
  cmd->add_option("--out", f.out_dir, "output directory (created)")->required();
  AddPlotFormatOption(cmd, &f.plot_format, "the trajectory figure");
}

ControlSchedule ReadControlsCsv(const std::string& path) {
  const std::string text = ReadTextFile(path, "--controls");
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  Require(line == "t_s,alpha_rad,thrust_n", "--controls " + path + " header", line,
          "must be exactly t_s,alpha_rad,thrust_n");
  ControlSchedule schedule;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    if (line.back() == '\r') line.pop_back();
    const std::string where = path + ":" + std::to_string(number);
    std::vector<std::string> cells;
    std::istringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) {
      const std::size_t a = cell.find_first_not_of(" \t"), b = cell.find_last_not_of(" \t");
      cells.push_back(a == std::string::npos ? std::string() : cell.substr(a, b - a + 1));
    }
    if (line.back() == ',') cells.emplace_back();
    Require(cells.size() == 3, where, line, "must be three numbers t_s,alpha_rad,thrust_n");
    const double t = ParseNumberCell(cells[0], where + " t_s");
    const double a = ParseNumberCell(cells[1], where + " alpha_rad");
    const double f = ParseNumberCell(cells[2], where + " thrust_n");
    Require(std::isfinite(t), where + " t_s", t, "must be finite");
    ValidateControls({a, f}, where + " ");
    schedule.start_s.push_back(t);
    schedule.controls.push_back({a, f});
  }
  schedule.Validate("--controls " + path);
  Require(schedule.start_s.front() <= 0.0, "--controls " + path + " row 1 t_s",
          schedule.start_s.front(), "the first control must start at t_s <= 0");
  return schedule;
}

int RunFlight(const FlightFlags& flags, const std::string& label, Config config) {
  ApplyFlags(flags, config);
  const auto model = BuildFlightModel(config.planet, config.atmosphere, config.vehicle);
  ControlLaw law;
  if (!flags.controls_from.empty()) {
    law = MakeScheduleLaw(ReadSolutionSchedule(flags.controls_from, "--controls-from"));
  } else if (!flags.controls_csv.empty()) {
    law = MakeScheduleLaw(ReadControlsCsv(flags.controls_csv));
  } else {
    law = MakeConstantLaw({config.simulation.alpha_deg / kRadToDeg, config.simulation.thrust_n});
  }
  StagedDirectory out(flags.out_dir, label == "land" ? "land" : "simulate", "--out");
  Simulator sim(model, config.integrator);
  TrajectoryRecorder recorder(config.simulation.sample_interval_s);
  const State x0 = CircularOrbit(*model, config.simulation.initial_altitude_km);
  spdlog::info("{}: {} km circular orbit, t_end {} s, rtol {}", label,
               config.simulation.initial_altitude_km, config.simulation.t_end_s,
               config.integrator.rtol);
  const RunResult result = Fly(sim, 0.0, x0, law, config.simulation.t_end_s, &recorder);
  nlohmann::json summary = FlightSummary(result, 0.0, config.simulation.initial_altitude_km);
  summary["config_source"] = config.source;
  WriteTrajectoryCsv(out.File("trajectory.csv"), recorder.samples());
  WriteTextAtomic(out.File("config.toml"), ToToml(config));
  if (flags.plot_format != "none") {
    WriteTrajectoryPlot(out.File("trajectory." + flags.plot_format), recorder.samples(),
                        label + " from " + Fixed(config.simulation.initial_altitude_km, 1) +
                            " km: " + OutcomeTitle(summary));
  }
  WriteJson(out.File("summary.json"), summary);
  out.Commit();
  const std::string& dir = flags.out_dir;
  PrintSummary(label, summary);
  std::cout << "  wrote " << dir << "/{trajectory.csv,summary.json,config.toml"
            << (flags.plot_format != "none" ? ",trajectory." + flags.plot_format : "") << "}\n";
  const bool failed =
      result.status != SimStatus::kTouchdown && result.status != SimStatus::kTimeLimit;
  if (failed) {
    std::cerr << "titanrl: failure: the " << label << " flight ended in " << ToString(result.status)
              << " at t = " << Fixed(result.t_s, 3) << " s (its outputs are written)\n";
  }
  return failed ? 1 : 0;
}

}  // namespace

CLI::App* AddSimulateCommand(CLI::App& app, FlightFlags& flags) {
  CLI::App* cmd = app.add_subcommand(
      "simulate", "Fly from a circular orbit with constant or scheduled controls to touchdown");
  AddFlightFlags(cmd, flags, "config simulation.initial_altitude_km = 300",
                 "config simulation.alpha_deg = 15");
  return cmd;
}

CLI::App* AddLandCommand(CLI::App& app, FlightFlags& flags) {
  CLI::App* cmd = app.add_subcommand(
      "land", "The chapter's ballistic landing: 100 km orbit, alpha 0, no thrust (Figure 15.6)");
  AddFlightFlags(cmd, flags, "100", "0");
  return cmd;
}

int RunSimulate(const FlightFlags& flags) {
  if (!flags.controls_from.empty()) {
    Require(flags.controls_csv.empty(), "--controls-from", flags.controls_from,
            "cannot be combined with --controls");
    const nlohmann::json j = ReadSolutionJson(flags.controls_from, "--controls-from");
    Config config = flags.config_path.empty() ? ParseConfig(j["config_toml"].get<std::string>(),
                                                            flags.controls_from, flags.overrides)
                                              : LoadConfig(flags.config_path, flags.overrides);
    config.simulation.initial_altitude_km = j["initial_altitude_km"].get<double>();
    return RunFlight(flags, "replay", config);
  }
  return RunFlight(flags, "simulate", LoadConfigOrDefaults(flags.config_path, flags.overrides));
}

int RunLand(const FlightFlags& flags) {
  Config config = LoadConfigOrDefaults(flags.config_path, flags.overrides);
  config.simulation.initial_altitude_km = 100.0;
  config.simulation.alpha_deg = 0.0;
  config.simulation.thrust_n = 0.0;
  config.simulation.sample_interval_s = std::min(config.simulation.sample_interval_s, 5.0);
  return RunFlight(flags, "land", config);
}

}  // namespace titanrl
