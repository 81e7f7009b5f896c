#include "app/commands.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "app/config.h"
#include "app/outputs.h"
#include "control/trim.h"
#include "util/error.h"
#include "util/files.h"
#include "util/plot.h"

namespace titanrl {

namespace {

// Options shared by the flight commands; unset optionals keep the config's value.
struct FlightFlags {
  std::string config_path;
  std::optional<double> altitude_km, alpha_deg, thrust_n, t_end_s, sample_interval_s, rtol;
  std::optional<std::string> method, table;
  std::string controls_csv;
  std::string out_dir;
  std::string plot_format = "png";
};

Config LoadConfigOrDefaults(const std::string& path) {
  return path.empty() ? Config{} : LoadConfig(path);
}

void ApplyFlags(const FlightFlags& f, Config& c) {
  if (f.altitude_km) c.simulation.initial_altitude_km = *f.altitude_km;
  if (f.alpha_deg) c.simulation.alpha_deg = *f.alpha_deg;
  if (f.thrust_n) c.simulation.thrust_n = *f.thrust_n;
  if (f.t_end_s) c.simulation.t_end_s = *f.t_end_s;
  if (f.sample_interval_s) c.simulation.sample_interval_s = *f.sample_interval_s;
  if (f.rtol) c.integrator.rtol = *f.rtol;
  if (f.method) c.integrator.method = ParseIntegratorMethod(*f.method, "--method");
  if (f.table) c.atmosphere.table = *f.table;
  // flag values are checked under their flag names, then the whole config
  Require(std::isfinite(c.simulation.initial_altitude_km) && c.simulation.initial_altitude_km >= 0,
          "--altitude-km", c.simulation.initial_altitude_km, "must be finite and >= 0");
  Require(std::isfinite(c.simulation.alpha_deg) && std::fabs(c.simulation.alpha_deg) <= 90.0,
          "--alpha-deg", c.simulation.alpha_deg, "must be in [-90, 90] deg");
  Require(std::isfinite(c.simulation.thrust_n) && c.simulation.thrust_n >= 0.0, "--thrust-n",
          c.simulation.thrust_n, "must be finite and >= 0");
  Require(std::isfinite(c.simulation.t_end_s) && c.simulation.t_end_s > 0.0, "--t-end-s",
          c.simulation.t_end_s, "must be finite and > 0");
  Validate(c);
}

void AddFlightFlags(CLI::App* cmd, FlightFlags& f, const std::string& default_note) {
  cmd->add_option("--config", f.config_path,
                  "TOML config file (default: built-in MODEL.md values = configs/default.toml)");
  cmd->add_option("--altitude-km", f.altitude_km,
                  "initial circular-orbit altitude, km (default " + default_note + ")");
  cmd->add_option("--alpha-deg", f.alpha_deg, "constant angle of attack, deg, in [-90, 90]");
  cmd->add_option("--thrust-n", f.thrust_n, "constant thrust, N, >= 0");
  cmd->add_option("--controls", f.controls_csv,
                  "CSV of piecewise-constant controls with header t_s,alpha_rad,thrust_n "
                  "(replaces --alpha-deg/--thrust-n)");
  cmd->add_option("--t-end-s", f.t_end_s, "flight time limit, s (config simulation.t_end_s)");
  cmd->add_option("--sample-interval-s", f.sample_interval_s,
                  "trajectory.csv sample spacing, s (config simulation.sample_interval_s)");
  cmd->add_option("--rtol", f.rtol, "integrator relative tolerance (config integrator.rtol)");
  cmd->add_option("--method", f.method, "integrator: adams (default) or bdf");
  cmd->add_option("--table", f.table, "atmosphere table name or CSV path");
  cmd->add_option("--out", f.out_dir, "output directory (created)")->required();
  cmd->add_option("--plot-format", f.plot_format, "plot image format: png or svg, or none")
      ->check(CLI::IsMember({"png", "svg", "none"}));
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
    std::istringstream row(line);
    double t = NAN, a = NAN, f = NAN;
    char c1 = 0, c2 = 0;
    row >> t >> c1 >> a >> c2 >> f;
    std::string rest;
    row >> rest;
    Require(!row.bad() && c1 == ',' && c2 == ',' && rest.empty() && std::isfinite(t) &&
                std::isfinite(a) && std::isfinite(f),
            path + ":" + std::to_string(number), line, "must be three finite numbers t_s,alpha_rad,thrust_n");
    Require(std::fabs(a) <= M_PI / 2, path + ":" + std::to_string(number) + " alpha_rad", a,
            "must be in [-pi/2, pi/2]");
    schedule.start_s.push_back(t);
    schedule.controls.push_back({a, f});
  }
  schedule.Validate("--controls " + path);
  Require(schedule.start_s.front() <= 0.0, "--controls " + path + " row 1 t_s",
          schedule.start_s.front(), "the first control must start at t_s <= 0");
  return schedule;
}

std::string Fixed(double v, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

void PrintSummary(const std::string& label, const nlohmann::json& s) {
  std::cout << label << ": " << s["status"].get<std::string>();
  if (s["touchdown"].get<bool>()) {
    std::cout << " at t = " << Fixed(s["touchdown_time_s"].get<double>(), 3) << " s";
  } else {
    std::cout << " at t = " << Fixed(s["final_time_s"].get<double>(), 3)
              << " s, altitude " << Fixed(s["final_altitude_km"].get<double>(), 6) << " km";
  }
  std::cout << ", vertical " << Fixed(s["vertical_speed_ms"].get<double>(), 3)
            << " m/s (down), horizontal " << Fixed(s["horizontal_speed_ms"].get<double>(), 3)
            << " m/s, speed " << Fixed(s["speed_ms"].get<double>(), 3) << " m/s\n";
  std::cout << "  heat load " << std::setprecision(6) << s["heat_load"].get<double>()
            << ", mean heating rate " << s["mean_heating_rate"].get<double>()
            << ", peak heating rate " << s["peak_heating_rate"].get<double>()
            << ", mean q " << s["mean_dynamic_pressure_pa"].get<double>() << " Pa"
            << ", peak q " << s["peak_dynamic_pressure_pa"].get<double>() << " Pa\n";
  std::cout << "  " << s["integrator_steps"].get<long>() << " steps, "
            << s["rhs_evaluations"].get<long>() << " rhs evaluations, wall "
            << Fixed(1e3 * s["wall_time_s"].get<double>(), 3) << " ms\n";
  if (!s["message"].get<std::string>().empty()) {
    std::cout << "  message: " << s["message"].get<std::string>() << "\n";
  }
}

int RunFlight(const FlightFlags& flags, const std::string& label, Config config) {
  ApplyFlags(flags, config);
  const auto model = BuildFlightModel(config);
  ControlLaw law;
  if (!flags.controls_csv.empty()) {
    law = MakeScheduleLaw(ReadControlsCsv(flags.controls_csv));
  } else {
    law = MakeConstantLaw({config.simulation.alpha_deg / kDegPerRad, config.simulation.thrust_n});
  }
  EnsureDirectory(flags.out_dir, "--out");
  Simulator sim(model, config.integrator);
  TrajectoryRecorder recorder(config.simulation.sample_interval_s);
  const State x0 = CircularOrbit(*model, config.simulation.initial_altitude_km);
  spdlog::info("{}: {} km circular orbit, t_end {} s, rtol {}", label,
               config.simulation.initial_altitude_km, config.simulation.t_end_s,
               config.integrator.rtol);
  const RunResult result = Fly(sim, 0.0, x0, law, config.simulation.t_end_s, &recorder);
  nlohmann::json summary = FlightSummary(result, 0.0, config.simulation.initial_altitude_km);
  summary["config_source"] = config.source;
  const std::string dir = flags.out_dir;
  WriteTrajectoryCsv(dir + "/trajectory.csv", recorder.samples());
  WriteTextAtomic(dir + "/config.toml", ToToml(config));
  if (flags.plot_format != "none") {
    WriteTrajectoryPlot(dir + "/trajectory." + flags.plot_format, recorder.samples(),
                        label + " from " + Fixed(config.simulation.initial_altitude_km, 1) + " km");
  }
  WriteJson(dir + "/summary.json", summary);
  PrintSummary(label, summary);
  std::cout << "  wrote " << dir << "/{trajectory.csv,summary.json,config.toml"
            << (flags.plot_format != "none" ? ",trajectory." + flags.plot_format : "") << "}\n";
  const bool failed = result.status != SimStatus::kTouchdown && result.status != SimStatus::kTimeLimit;
  return failed ? 1 : 0;
}

// --- atmosphere ---------------------------------------------------------------------------
struct AtmosphereFlags {
  std::string table = "justus_braun_2007";
  std::string interpolation = "log";
  std::vector<double> altitudes_km;
  std::string csv, plot;
  double step_km = 5.0;
  double max_altitude_km = 1400.0;
};

int RunAtmosphere(const AtmosphereFlags& f) {
  const DensityInterpolation mode = ParseDensityInterpolation(f.interpolation, "--interpolation");
  Require(std::isfinite(f.step_km) && f.step_km > 0.0, "--step-km", f.step_km, "must be > 0");
  Require(std::isfinite(f.max_altitude_km) && f.max_altitude_km > 0.0, "--max-altitude-km",
          f.max_altitude_km, "must be > 0");
  for (double h : f.altitudes_km) Require(std::isfinite(h), "--altitude-km", h, "must be finite");
  if (!f.plot.empty()) ValidatePlotPath(f.plot, "--plot");
  std::vector<std::string> names =
      f.table == "all" ? BuiltinAtmosphereTables() : std::vector<std::string>{f.table};
  std::vector<Atmosphere> atmospheres;
  for (const auto& name : names) {
    atmospheres.emplace_back(std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(name)),
                             mode);
  }
  std::vector<double> grid;
  for (double h = 0.0; h <= f.max_altitude_km + 1e-9; h += f.step_km) grid.push_back(h);
  const std::vector<double>& print_at = f.altitudes_km.empty()
                                            ? std::vector<double>{0, 10, 50, 100, 200, 300, 500, 900, 1400}
                                            : f.altitudes_km;
  std::cout << std::left << std::setw(20) << "table" << std::right << std::setw(12)
            << "altitude_km" << std::setw(15) << "density_kgm3" << std::setw(15)
            << "temperature_K" << std::setw(19) << "speed_of_sound_ms" << std::setw(17)
            << "scale_height_km" << "\n";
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
    WriteFileAtomic(f.csv, [&](std::ostream& out) {
      out << "table,altitude_km,density_kgm3,temperature_k,speed_of_sound_ms,scale_height_km\n"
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
    // Figure 15.3: density (log) and temperature on a double y-axis, and speed of sound
    Figure fig;
    fig.title = "Titan atmosphere (" + f.interpolation + " density interpolation)";
    fig.columns = 1;
    fig.width_px = 1000;
    fig.height_px = 900;
    PlotPanel top{"Density and temperature", "altitude (km)", "density (kg/m^3)",
                  "temperature (K)", false, true, false, {}};
    PlotPanel bottom{"Speed of sound", "altitude (km)", "speed of sound (m/s)", "", false, false,
                     false, {}};
    for (const Atmosphere& atm : atmospheres) {
      PlotSeries rho{"density " + atm.table().name(), grid, {}};
      PlotSeries temp{"temperature " + atm.table().name(), grid, {}, true, "lines dt 2"};
      PlotSeries sound{atm.table().name(), grid, {}};
      for (double h : grid) {
        const AtmosphereSample s = atm.At(h);
        rho.y.push_back(s.density_kgm3);
        temp.y.push_back(s.temperature_k);
        sound.y.push_back(s.speed_of_sound_ms);
      }
      top.series.push_back(rho);
      top.series.push_back(temp);
      bottom.series.push_back(sound);
    }
    fig.panels = {top, bottom};
    WriteFigure(f.plot, fig);
    std::cout << "wrote " << f.plot << "\n";
  }
  return 0;
}

// --- trim ---------------------------------------------------------------------------------
struct TrimFlags {
  std::string config_path;
  std::vector<double> altitudes_km = {1.0, 100.0};
  std::optional<double> wetted_area_m2;
  std::string method = "max-lift-to-drag";
  double duration_s = 3600.0;
  std::string out_dir;
  std::string plot_format = "png";
};

int RunTrim(const TrimFlags& f) {
  Config config = LoadConfigOrDefaults(f.config_path);
  if (f.wetted_area_m2) {
    Require(std::isfinite(*f.wetted_area_m2) && *f.wetted_area_m2 > 0.0, "--wetted-area-m2",
            *f.wetted_area_m2, "must be finite and > 0");
    config.vehicle.wetted_area_m2 = *f.wetted_area_m2;
  }
  Require(std::isfinite(f.duration_s) && f.duration_s > 0.0, "--duration-s", f.duration_s,
          "must be finite and > 0");
  for (double h : f.altitudes_km) {
    Require(std::isfinite(h) && h >= 0.0, "--altitude-km", h, "must be finite and >= 0");
  }
  Validate(config);
  const TrimMethod method = ParseTrimMethod(f.method, "--method");
  const auto model = BuildFlightModel(config);
  Simulator sim(model, config.integrator);
  nlohmann::json all = nlohmann::json::array();
  Figure fig;
  fig.title = "Level flight from the trim (" + f.method + "), wetted area " +
              Fixed(config.vehicle.wetted_area_m2, 1) + " m^2";
  fig.columns = 2;
  bool all_ok = true;
  for (double h : f.altitudes_km) {
    const TrimResult trim = TrimLevelFlight(*model, h, method);
    all_ok &= trim.converged;
    TrajectoryRecorder rec(f.duration_s / 360.0);
    const State x0 = {h, 0.0, trim.speed_ms / 1000.0};
    const RunResult run =
        Fly(sim, 0.0, x0, MakeConstantLaw({trim.alpha_rad, trim.thrust_n}), f.duration_s, &rec);
    double max_drift_m = 0.0;
    for (const auto& s : rec.samples()) max_drift_m = std::max(max_drift_m, std::fabs(s.x[0] - h) * 1000.0);
    const double final_drift_m = (run.x[0] - h) * 1000.0;
    std::cout << "trim at " << h << " km (" << ToString(method) << "): alpha "
              << Fixed(trim.alpha_rad * kDegPerRad, 4) << " deg, speed " << Fixed(trim.speed_ms, 4)
              << " m/s, thrust " << Fixed(trim.thrust_n, 4) << " N, residual " << std::scientific
              << std::setprecision(3) << trim.residual_ms2 << " m/s^2" << std::defaultfloat
              << (trim.converged ? "" : " (NOT converged: " + trim.message + ")") << "\n";
    std::cout << "  " << Fixed(f.duration_s, 0) << " s from the trim: " << ToString(run.status)
              << ", altitude drift " << std::scientific << std::setprecision(3) << final_drift_m
              << " m at the end, " << max_drift_m << " m at most" << std::defaultfloat << "\n";
    all.push_back({{"altitude_km", h},
                   {"method", ToString(method)},
                   {"alpha_rad", trim.alpha_rad},
                   {"alpha_deg", trim.alpha_rad * kDegPerRad},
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
    std::vector<double> t, dh, v;
    for (const auto& s : rec.samples()) {
      t.push_back(s.t_s);
      dh.push_back((s.x[0] - h) * 1000.0);
      v.push_back(1000.0 * std::hypot(s.x[1], s.x[2]));
    }
    fig.panels.push_back({"Altitude change at " + Fixed(h, 1) + " km", "time (s)",
                          "altitude - trim altitude (m)", "", false, false, false,
                          {{"altitude change", t, dh}}});
    fig.panels.push_back({"Speed at " + Fixed(h, 1) + " km", "time (s)", "speed (m/s)", "", false,
                          false, false, {{"speed", t, v}}});
  }
  if (!f.out_dir.empty()) {
    EnsureDirectory(f.out_dir, "--out");
    WriteJson(f.out_dir + "/trim.json", all);
    if (f.plot_format != "none") {
      WriteFigure(f.out_dir + "/level_flight." + f.plot_format, fig);
    }
    std::cout << "  wrote " << f.out_dir << "/trim.json"
              << (f.plot_format != "none" ? " and level_flight." + f.plot_format : "") << "\n";
  }
  return all_ok ? 0 : 1;
}

}  // namespace

int RunCli(int argc, char** argv) {
  CLI::App app{"titanrl: learn to land on Titan. Simulate, optimize, train and evaluate.",
               "titanrl"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("titanrl ") + TITANRL_VERSION);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "log level: trace, debug, info, warn, error, off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));

  AtmosphereFlags atm;
  CLI::App* atm_cmd = app.add_subcommand("atmosphere", "Titan atmosphere tables: values and Figure 15.3");
  atm_cmd->add_option("--table", atm.table,
                      "table name (justus_braun_2007, yelle1997_min/avg/max), a CSV path, or all")
      ->capture_default_str();
  atm_cmd->add_option("--interpolation", atm.interpolation, "density interpolation: log or linear")
      ->capture_default_str();
  atm_cmd->add_option("--altitude-km", atm.altitudes_km,
                      "altitudes to print, km (default: 0 to 1400 km at a few points)");
  atm_cmd->add_option("--csv", atm.csv, "write values to this CSV (grid of --step-km, or --altitude-km)");
  atm_cmd->add_option("--plot", atm.plot, "write Figure 15.3 to this .png or .svg");
  atm_cmd->add_option("--step-km", atm.step_km, "grid spacing for --csv and --plot, km")
      ->capture_default_str();
  atm_cmd->add_option("--max-altitude-km", atm.max_altitude_km, "top of the grid, km")
      ->capture_default_str();

  FlightFlags sim;
  CLI::App* sim_cmd = app.add_subcommand(
      "simulate", "Fly from a circular orbit with constant or scheduled controls to touchdown");
  AddFlightFlags(sim_cmd, sim, "config simulation.initial_altitude_km = 300");

  FlightFlags land;
  CLI::App* land_cmd = app.add_subcommand(
      "land", "The chapter's ballistic landing: 100 km orbit, alpha 0, no thrust (Figure 15.6)");
  AddFlightFlags(land_cmd, land, "100");

  TrimFlags trim;
  CLI::App* trim_cmd =
      app.add_subcommand("trim", "Level-flight equilibrium (chapter 15.5) and an hour of flight from it");
  trim_cmd->add_option("--config", trim.config_path, "TOML config file (default: built-in)");
  trim_cmd->add_option("--altitude-km", trim.altitudes_km, "trim altitudes, km")
      ->capture_default_str();
  trim_cmd->add_option("--wetted-area-m2", trim.wetted_area_m2,
                       "override vehicle.wetted_area_m2 (the book's level-flight script uses 20)");
  trim_cmd->add_option("--method", trim.method,
                       "max-lift-to-drag (alpha at equation 15.11, exact) or nelder-mead (the book's search)")
      ->capture_default_str();
  trim_cmd->add_option("--duration-s", trim.duration_s, "simulated time from the trim, s")
      ->capture_default_str();
  trim_cmd->add_option("--out", trim.out_dir, "write trim.json and the Figure 15.5 plot here");
  trim_cmd->add_option("--plot-format", trim.plot_format, "png, svg or none")
      ->check(CLI::IsMember({"png", "svg", "none"}))
      ->capture_default_str();

  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string names;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known |= sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "titanrl: error: subcommand = " << argv[1] << ": must be one of " << names
                << "\n";
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "titanrl: " << e.what() << "\n";
    return 2;
  }

  auto logger = spdlog::stderr_color_mt("titanrl");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_level(spdlog::level::from_str(log_level));

  try {
    if (atm_cmd->parsed()) return RunAtmosphere(atm);
    if (sim_cmd->parsed()) return RunFlight(sim, "simulate", LoadConfigOrDefaults(sim.config_path));
    if (land_cmd->parsed()) {
      Config config = LoadConfigOrDefaults(land.config_path);
      config.simulation.initial_altitude_km = 100.0;
      config.simulation.alpha_deg = 0.0;
      config.simulation.thrust_n = 0.0;
      config.simulation.sample_interval_s = std::min(config.simulation.sample_interval_s, 5.0);
      return RunFlight(land, "land", config);
    }
    if (trim_cmd->parsed()) return RunTrim(trim);
  } catch (const InputError& e) {
    std::cerr << "titanrl: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "titanrl: failure: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace titanrl
