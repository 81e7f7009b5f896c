#include "app/commands.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cerrno>
#include <charconv>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <tuple>

#include "app/config.h"
#include "app/learning_commands.h"
#include "app/sweep.h"
#include "git_version.h"
#include "app/outputs.h"
#include "control/guidance.h"
#include "control/trim.h"
#include "util/error.h"
#include "app/mpi_world.h"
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
  std::string controls_from;
  std::string out_dir;
  std::string plot_format = "png";
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
};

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
  Require(std::isfinite(c.simulation.thrust_n) && c.simulation.thrust_n >= 0.0 && c.simulation.thrust_n <= 1e6,
          "--thrust-n", c.simulation.thrust_n, "must be in [0, 1e6] N");
  Require(std::isfinite(c.simulation.t_end_s) && c.simulation.t_end_s > 0.0, "--t-end-s",
          c.simulation.t_end_s, "must be finite and > 0");
  Validate(c);
}

void AddFlightFlags(CLI::App* cmd, FlightFlags& f, const std::string& default_note) {
  cmd->add_option("--config", f.config_path,
                  "TOML config file (default: built-in MODEL.md values = configs/default.toml)");
  cmd->add_option("--set", f.overrides, "override a config key: SECTION.KEY=VALUE (VALUE in TOML, a bare word is a string; repeatable)");
  cmd->add_option("--altitude-km", f.altitude_km,
                  "initial circular-orbit altitude, km (default " + default_note + ")");
  cmd->add_option("--alpha-deg", f.alpha_deg,
                  "constant angle of attack, deg, in [-90, 90] (default config simulation.alpha_deg "
                  "= 15; land: 0)");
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
                 "integrator: adams (CVODES, default), bdf (CVODES) or erk (ARKODE explicit "
                 "Runge-Kutta, Dormand-Prince 5(4): fastest with frequent control changes)");
  cmd->add_option("--table", f.table, "atmosphere table name or CSV path");
  cmd->add_option("--out", f.out_dir, "output directory (created)")->required();
  cmd->add_option("--plot-format", f.plot_format, "plot image format: png or svg, or none")
      ->check(CLI::IsMember({"png", "svg", "none"}))
      ->capture_default_str();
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


int RunFlight(const FlightFlags& flags, const std::string& label, Config config) {
  ApplyFlags(flags, config);
  const auto model = BuildFlightModel(config);
  ControlLaw law;
  if (!flags.controls_from.empty()) {
    law = MakeScheduleLaw(ReadSolutionSchedule(flags.controls_from, "--controls-from"));
  } else if (!flags.controls_csv.empty()) {
    law = MakeScheduleLaw(ReadControlsCsv(flags.controls_csv));
  } else {
    law = MakeConstantLaw({config.simulation.alpha_deg / kDegPerRad, config.simulation.thrust_n});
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
                        label + " from " + Fixed(config.simulation.initial_altitude_km, 1) + " km: " +
                            OutcomeTitle(summary));
  }
  WriteJson(out.File("summary.json"), summary);
  out.Commit();
  const std::string& dir = flags.out_dir;
  PrintSummary(label, summary);
  std::cout << "  wrote " << dir << "/{trajectory.csv,summary.json,config.toml"
            << (flags.plot_format != "none" ? ",trajectory." + flags.plot_format : "") << "}\n";
  const bool failed = result.status != SimStatus::kTouchdown && result.status != SimStatus::kTimeLimit;
  if (failed) {
    std::cerr << "titanrl: failure: the " << label << " flight ended in " << ToString(result.status) << " at t = "
              << Fixed(result.t_s, 3) << " s (its outputs are written)\n";
  }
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
  Require(std::isfinite(f.max_altitude_km) && f.max_altitude_km > 0.0 && f.max_altitude_km <= 1e5,
          "--max-altitude-km", f.max_altitude_km, "must be in (0, 1e5] km");
  Require(f.max_altitude_km / f.step_km <= 1e6, "--step-km", f.step_km,
          "must leave at most 1e6 grid rows up to --max-altitude-km");
  for (double h : f.altitudes_km) Require(std::isfinite(h), "--altitude-km", h, "must be finite");
  if (!f.plot.empty()) ValidatePlotPath(f.plot, "--plot");
  if (!f.plot.empty()) RequireParentDirectory(f.plot, "--plot");
  if (!f.csv.empty()) RequireParentDirectory(f.csv, "--csv");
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
    // one colour per table in both panels, one line style per quantity; legends beside the data
    const char* colours[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"};
    top.key = "outside right top vertical box";
    bottom.key = "outside right top vertical box";
    int k = 0;
    for (const Atmosphere& atm : atmospheres) {
      const std::string colour = std::string(" lc rgb '") + colours[k++ % 6] + "'";
      PlotSeries rho{"density, " + atm.table().name(), grid, {}, false, "lines lw 2" + colour};
      PlotSeries temp{"temperature, " + atm.table().name(), grid, {}, true, "lines lw 1 dt 2" + colour};
      PlotSeries sound{atm.table().name(), grid, {}, false, "lines lw 2" + colour};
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
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
  std::optional<double> wetted_area_m2;
  std::string method = "max-lift-to-drag";
  double duration_s = 3600.0;
  std::string out_dir;
  std::string plot_format = "png";
};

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
    Require(std::isfinite(h) && h >= 0.0, "--altitude-km", h, "must be finite and >= 0");
  }
  Validate(config);
  const TrimMethod method = ParseTrimMethod(f.method, "--method");
  std::optional<StagedDirectory> out;
  if (!f.out_dir.empty()) out.emplace(f.out_dir, "trim", "--out");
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
      v.push_back(1000.0 * std::hypot(s.x[1], s.x[2]) - trim.speed_ms);
    }
    fig.panels.push_back({"Altitude change at " + Fixed(h, 1) + " km", "time (s)",
                          "altitude - trim altitude (m)", "", false, false, false,
                          {{"altitude change", t, dh}}});
    fig.panels.push_back({"Speed change at " + Fixed(h, 1) + " km (trim " + Fixed(trim.speed_ms, 3) + " m/s)",
                          "time (s)", "speed - trim speed (m/s)", "", false, false, false,
                          {{"speed change", t, v}}});
  }
  if (out) {
    WriteJson(out->File("trim.json"), all);
    if (f.plot_format != "none") WriteFigure(out->File("level_flight." + f.plot_format), fig);
    out->Commit();
    std::cout << "  wrote " << f.out_dir << "/trim.json"
              << (f.plot_format != "none" ? " and level_flight." + f.plot_format : "") << "\n";
  }
  return all_ok ? 0 : 1;
}

// --- optimize -----------------------------------------------------------------------------
struct OptimizeFlags {
  std::string config_path = "configs/optimal_landing.toml";
  std::string out_dir = "runs/optimize";
  std::optional<std::string> solver, gradients, transcription, warm_start, method, replan_from;
  std::vector<double> initial_state;  ///< r km, ur km/s, ut km/s
  std::optional<double> start_time_s;
  std::optional<int> segments, max_iterations, threads;
  std::string plot_format = "png";
  std::vector<std::string> overrides;  ///< --set SECTION.KEY=VALUE
};

nlohmann::json SegmentsJson(const std::vector<SolutionSegment>& segments) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& s : segments) {
    a.push_back({{"start_s", s.start_s}, {"duration_s", s.duration_s},
                 {"alpha_rad", s.controls.alpha_rad}, {"alpha_deg", s.controls.alpha_rad * kDegPerRad},
                 {"thrust_n", s.controls.thrust_n}, {"ends", s.ends}});
  }
  return a;
}

// The optimum over the initial guess: the whole flight, then its last two minutes (from replays
// sampled every 0.1 s: the flare lasts seconds) against the time to touchdown.
void WriteOptimumPlot(const std::string& path, const std::vector<TrajectorySample>& best,
                      const std::vector<TrajectorySample>& guess, const std::vector<TrajectorySample>& best_dense,
                      const std::vector<TrajectorySample>& guess_dense, const std::string& title) {
  auto value = [](const TrajectorySample& p, int what) {
    switch (what) {
      case 0: return p.x[0];
      case 1: return -1000.0 * p.x[1];
      case 2: return 1000.0 * p.x[2];
      case 3: return p.u.alpha_rad * kDegPerRad;
      case 4: return p.u.thrust_n;
      default: return 1000.0 * p.x[0];  // altitude in metres
    }
  };
  auto series = [&](const std::vector<TrajectorySample>& v, const std::string& name, int what,
                    const std::string& style, bool right = false) {
    PlotSeries s{name, {}, {}, right, style};
    for (const auto& p : v) {
      s.x.push_back(p.t_s);
      s.y.push_back(value(p, what));
    }
    return s;
  };
  // the last two minutes, against time to touchdown
  auto final_approach = [&](const std::vector<TrajectorySample>& v, const std::string& name, int what,
                            const std::string& style, bool right = false) {
    PlotSeries s{name, {}, {}, right, style};
    if (v.empty()) return s;
    const double t_end = v.back().t_s;
    for (const auto& p : v) {
      if (t_end - p.t_s > 120.0) continue;
      s.x.push_back(p.t_s - t_end);
      s.y.push_back(value(p, what));
    }
    return s;
  };
  // a padded axis, so that a control held at its bound does not lie on the frame
  auto pad = [&](PlotPanel* panel, int what, bool right) {
    std::vector<double> values;
    for (const auto* v : {&best, &guess}) {
      for (const auto& p : *v) values.push_back(value(p, what));
    }
    if (values.empty()) return;
    std::tie(right ? panel->y2_min : panel->y_min, right ? panel->y2_max : panel->y_max) = PaddedRange(values);
  };
  Figure fig;
  fig.title = title;
  fig.columns = 2;
  fig.height_px = 1500;
  const std::string opt = "lines lw 2", ini = "lines dt 2";
  PlotPanel alpha{"Angle of attack", "time (s)", "alpha (deg)", "", false, false, false,
                  {series(best, "optimum", 3, "steps lw 2"), series(guess, "initial guess", 3, "steps dt 2")}};
  pad(&alpha, 3, false);
  PlotPanel thrust{"Thrust", "time (s)", "thrust (N)", "", false, false, false,
                   {series(best, "optimum", 4, "steps lw 2"), series(guess, "initial guess", 4, "steps dt 2")}};
  pad(&thrust, 4, false);
  PlotPanel approach_controls{"Final two minutes: controls", "time to touchdown (s)", "alpha (deg)", "thrust (N)",
                              false, false, false,
                              {final_approach(best_dense, "alpha, optimum", 3, "steps lw 2"),
                               final_approach(guess_dense, "alpha, initial guess", 3, "steps dt 2"),
                               final_approach(best_dense, "thrust, optimum", 4, "steps lw 2", true),
                               final_approach(guess_dense, "thrust, initial guess", 4, "steps dt 2", true)}};
  pad(&approach_controls, 3, false);
  pad(&approach_controls, 4, true);
  approach_controls.key = "center left box opaque";
  PlotPanel altitude{"Altitude", "time (s)", "altitude (km)", "", false, false, false,
                     {series(best, "optimum", 0, opt), series(guess, "initial guess", 0, ini)}};
  altitude.y_min = 0.0;
  PlotPanel approach_altitude{"Final two minutes: altitude", "time to touchdown (s)", "altitude (m)", "", false,
                              false, false,
                              {final_approach(best_dense, "optimum", 5, opt),
                               final_approach(guess_dense, "initial guess", 5, ini)}};
  approach_altitude.y_min = 0.0;
  PlotPanel approach_speeds{"Final two minutes: speeds", "time to touchdown (s)", "m/s", "", false, false, false,
                            {final_approach(best_dense, "down, optimum", 1, opt),
                             final_approach(guess_dense, "down, initial guess", 1, ini),
                             final_approach(best_dense, "along, optimum", 2, "lines lw 2 lc 3"),
                             final_approach(guess_dense, "along, initial guess", 2, "lines dt 2 lc 3")}};
  approach_speeds.key = "center left box opaque";
  fig.panels = {
      altitude,
      approach_altitude,
      {"Vertical speed (down)", "time (s)", "m/s", "", false, false, false,
       {series(best, "optimum", 1, opt), series(guess, "initial guess", 1, ini)}},
      approach_speeds,
      {"Horizontal speed", "time (s)", "m/s", "", false, false, false,
       {series(best, "optimum", 2, opt), series(guess, "initial guess", 2, ini)}},
      approach_controls,
      alpha,
      thrust,
  };
  WriteFigure(path, fig);
}

// replays segments with the ordinary simulator, sampled every interval_s
RunResult Replay(const std::shared_ptr<const FlightModel>& model, const IntegratorOptions& integrator,
                 double t0_s, const State& x0, const std::vector<SolutionSegment>& segments,
                 TrajectoryRecorder* recorder) {
  Simulator sim(model, integrator);
  double t_end = t0_s;
  for (const auto& s : segments) t_end = std::max(t_end, s.start_s + s.duration_s);
  const double length_s = t_end - t0_s;
  return Fly(sim, t0_s, x0, MakeScheduleLaw(ScheduleOf(segments)), t0_s + std::max(2.0 * length_s, length_s + 3600.0),
             recorder);
}

int RunOptimize(const OptimizeFlags& f) {
  Config config = LoadConfig(f.config_path, f.overrides);
  OptimalControlOptions& o = config.optimal_control;
  if (f.solver) o.solver = ParseNlpSolver(*f.solver, "--solver");
  if (f.gradients) o.gradients = ParseGradientMethod(*f.gradients, "--gradients");
  if (f.transcription) o.transcription = ParseTranscription(*f.transcription, "--transcription");
  if (f.segments) o.segments = *f.segments;
  if (f.max_iterations) o.max_iterations = *f.max_iterations;
  if (f.threads) o.threads = *f.threads;
  if (f.warm_start) o.warm_start = *f.warm_start;
  if (f.method) config.integrator.method = ParseIntegratorMethod(*f.method, "--method");
  if (!f.initial_state.empty()) {
    Require(f.initial_state.size() == 3, "--initial-state", f.initial_state.size(),
            "must give 3 numbers: r km, ur km/s, ut km/s");
    o.initial_state = f.initial_state;
  }
  if (f.start_time_s) o.start_time_s = *f.start_time_s;
  Validate(config);
  if (f.plot_format != "none") ValidatePlotPath("x." + f.plot_format, "--plot-format");
  const auto model = BuildFlightModel(config);
  // --replan-from: what remains of an earlier plan from --start-time, from --initial-state or
  // else the plan's own state then (its replay), warm-started from the plan shifted
  std::optional<LandingPlan> previous;
  int dropped = 0;
  if (f.replan_from) {
    Require(o.warm_start.empty(), "--warm-start", o.warm_start, "can not be given with --replan-from");
    Require(f.start_time_s.has_value(), "--start-time", "(missing)", "is needed with --replan-from");
    const nlohmann::json j = ReadSolutionJson(*f.replan_from, "--replan-from");
    previous = LandingPlanFromSolution(j, *f.replan_from, "--replan-from");
    State x{};
    if (!o.initial_state.empty()) {
      x = {o.initial_state[0] - model->planet().radius_km, o.initial_state[1], o.initial_state[2]};
    } else {
      Simulator sim(model, config.integrator);
      sim.Reset(previous->options.start_time_s,
                previous->options.initial_state.empty()
                    ? CircularOrbit(*model, previous->options.initial_altitude_km)
                    : State{previous->options.initial_state[0] - model->planet().radius_km,
                            previous->options.initial_state[1], previous->options.initial_state[2]});
      const ControlSchedule schedule = ScheduleOf(previous->result.segments);
      for (std::size_t k = 0; k < schedule.start_s.size() && sim.time_s() < o.start_time_s; ++k) {
        const double end = k + 1 < schedule.start_s.size() ? std::min(schedule.start_s[k + 1], o.start_time_s) : o.start_time_s;
        if (end > sim.time_s() && sim.Advance(schedule.controls[k], end) != SimStatus::kRunning) break;
      }
      Require(std::fabs(sim.time_s() - o.start_time_s) < 1e-9, "--start-time", o.start_time_s,
              "must lie before the plan's touchdown (its replay ended at " + std::to_string(sim.time_s()) + " s)");
      x = sim.state();
    }
    OptimalControlOptions remaining;
    Require(RemainingProblem(*previous, o.start_time_s, x, model->planet().radius_km, &remaining, &dropped),
            "--start-time", o.start_time_s, "must lie before the plan's flare (nothing of it remains to re-plan)");
    // the plan's problem from the new start; this command's solver settings
    remaining.max_iterations = o.max_iterations;
    remaining.threads = o.threads;
    remaining.max_wall_s = o.max_wall_s;
    o = remaining;
    config.optimal_control = o;
    spdlog::info("re-plan of {} from {} s: {} segments remain ({} gridded segments passed)", *f.replan_from,
                 o.start_time_s, o.segments, dropped);
  }
  OptimalLandingProblem problem(model, config.integrator, o);
  if (previous) {
    if (WarmStartFromPlan(problem, previous->result, dropped)) {
      spdlog::info("warm start: the plan's point shifted to the new start{}",
                   previous->result.final_point.has_multipliers() ? ", with its IPOPT multipliers" : "");
    }
  }
  if (!o.warm_start.empty()) {
    const nlohmann::json j = ReadSolutionJson(o.warm_start, "optimal_control.warm_start");
    std::vector<Controls> controls;
    for (const auto& s : SolutionSegments(j, "optimal_control.warm_start")) controls.push_back(s.controls);
    problem.SetWarmStart(controls, j.value("horizon_scale", 1.0), j.value("flare_altitude_m", 0.0));
    if (j.contains("solver_point")) {
      const SolverPoint point = SolverPointFromJson(j["solver_point"], "optimal_control.warm_start " + o.warm_start);
      if (problem.SetWarmStartPoint(point)) {
        spdlog::info("warm start: the earlier run's point{}", point.has_multipliers() ? " and IPOPT multipliers" : "");
      } else {
        spdlog::info("warm start: the earlier run's point has {} variables, this problem {}: its controls only",
                     point.x.size(), problem.num_variables());
      }
    }
  }
  StagedDirectory out(f.out_dir, "optimize", "--out");
  spdlog::info("optimize: {} variables, {} constraints, {} / {} / {} gradients, cost {}",
               problem.num_variables(), problem.num_constraints(), ToString(o.transcription),
               ToString(o.solver), ToString(o.gradients), ToString(o.cost));
  // the iteration log: on the console with --log-level debug, always in solution.json
  spdlog::debug("{:>5} {:>16} {:>12} {:>12}", "iter", "objective", "violation", "step");
  const OptimalControlResult r = SolveOptimalLanding(problem, [](const IterationRecord& it) {
    spdlog::debug("{:>5} {:>16.9f} {:>12.3e} {:>12.3e}", it.iteration, it.objective, it.violation,
                 it.step);
  });
  // replay the optimum and the guess with the ordinary simulator (what evaluate will do)
  TrajectoryRecorder best(10.0), guess(10.0);
  const State x0 = problem.initial_state();
  const RunResult replay = Replay(model, config.integrator, o.start_time_s, x0, r.segments, &best);
  Replay(model, config.integrator, o.start_time_s, x0, r.initial_segments, &guess);

  nlohmann::json j;
  j["status"] = r.status;
  j["success"] = r.success;
  j["message"] = r.message;
  j["solver"] = ToString(o.solver);
  j["gradients"] = ToString(o.gradients);
  j["transcription"] = ToString(o.transcription);
  j["terminal"] = ToString(o.terminal);
  j["cost_name"] = ToString(o.cost);
  j["cost"] = r.cost;
  j["initial_cost"] = r.initial_cost;
  j["objective"] = r.objective;
  j["max_violation"] = r.max_violation;
  j["best_evaluated_point"] = r.best_evaluated_point;
  j["iterations"] = r.iterations;
  j["cost_evaluations"] = r.cost_evaluations;
  j["constraint_evaluations"] = r.constraint_evaluations;
  j["gradient_evaluations"] = r.gradient_evaluations;
  j["trajectory_simulations"] = r.simulations;
  j["sensitivity_fallbacks"] = r.sensitivity_fallbacks;
  j["wall_time_s"] = r.wall_time_s;
  j["initial_altitude_km"] = o.initial_altitude_km;
  j["initial_state"] = {{"r_km", x0[0] + model->planet().radius_km}, {"ur_kms", x0[1]}, {"ut_kms", x0[2]}};
  j["start_time_s"] = o.start_time_s;
  j["horizon_scale"] = r.horizon_scale;
  j["flare_altitude_m"] = r.flare_altitude_m;
  j["touchdown"] = {{"reached", r.touchdown}, {"time_s", r.touchdown_time_s},
                    {"vertical_speed_ms", r.vertical_speed_ms},
                    {"horizontal_speed_ms", r.horizontal_speed_ms}};
  j["replay"] = FlightSummary(replay, o.start_time_s, x0[0]);
  j["segments"] = SegmentsJson(r.segments);
  j["initial_segments"] = SegmentsJson(r.initial_segments);
  nlohmann::json constraints = nlohmann::json::array();
  for (std::size_t i = 0; i < r.constraint_names.size() && i < r.constraint_values.size(); ++i) {
    auto bound = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    constraints.push_back({{"name", r.constraint_names[i]}, {"value", r.constraint_values[i]},
                           {"lower", bound(problem.constraint_lower()[i])},
                           {"upper", bound(problem.constraint_upper()[i])}});
  }
  j["constraints"] = constraints;
  j["solver_point"] = SolverPointJson(r.final_point);
  nlohmann::json log = nlohmann::json::array();
  for (const auto& it : r.iterations_log) {
    log.push_back({{"iteration", it.iteration}, {"objective", it.objective},
                   {"violation", it.violation}, {"step", it.step}});
  }
  j["iteration_log"] = log;
  j["config_source"] = config.source;
  j["config_toml"] = ToToml(config);
  WriteTrajectoryCsv(out.File("trajectory.csv"), best.samples());
  if (f.plot_format != "none") {
    TrajectoryRecorder best_dense(0.1), guess_dense(0.1);
    Replay(model, config.integrator, o.start_time_s, x0, r.segments, &best_dense);
    Replay(model, config.integrator, o.start_time_s, x0, r.initial_segments, &guess_dense);
    WriteOptimumPlot(out.File("optimum." + f.plot_format), best.samples(), guess.samples(), best_dense.samples(),
                     guess_dense.samples(), "Optimal landing (" + ToString(o.cost) + ", " + r.status + ")");
  }
  WriteJson(out.File("solution.json"), j);
  out.Commit();
  std::cout << "optimize: " << r.status << " (" << r.message << ") after " << r.iterations
            << " iterations, " << Fixed(r.wall_time_s, 2) << " s\n";
  std::cout << "  " << ToString(o.cost) << " " << std::setprecision(7) << r.cost << " (initial guess "
            << r.initial_cost << "), max constraint violation " << std::scientific
            << std::setprecision(2) << r.max_violation << std::defaultfloat << "\n";
  if (o.terminal == TerminalCondition::kTouchdown) {
    std::cout << "  touchdown " << (r.touchdown ? "at " : "NOT reached, end at ")
              << Fixed(r.touchdown_time_s, 2) << " s: " << Fixed(r.vertical_speed_ms, 4)
              << " m/s down, " << Fixed(r.horizontal_speed_ms, 4) << " m/s along; flare at "
              << Fixed(r.flare_altitude_m, 3) << " m\n";
  } else {
    // the three terminal rows, by name (continuity rows come before them, peak rows after)
    auto row = [&r](const std::string& name) {
      for (std::size_t i = 0; i < r.constraint_names.size(); ++i) {
        if (r.constraint_names[i] == name) return r.constraint_values[i];
      }
      return std::nan("");
    };
    const std::string speeds = "radial speed " + Fixed(row("final_radial_speed_ms"), 4) +
                               " m/s, tangential speed " + Fixed(row("final_tangential_speed_ms"), 4) + " m/s";
    if (r.touchdown) {
      std::cout << "  the flight met the ground at " << Fixed(r.touchdown_time_s, 2)
                << " s, before the end of the horizon: " << speeds << "\n";
    } else {
      std::cout << "  end of horizon: altitude " << Fixed(row("final_altitude_m"), 3) << " m, " << speeds << "\n";
    }
  }
  std::cout << "  " << r.simulations << " segment simulations, " << r.gradient_evaluations
            << " gradient evaluations\n  wrote " << f.out_dir << "/{solution.json,trajectory.csv"
            << (f.plot_format != "none" ? ",optimum." + f.plot_format : "") << "}\n";
  return r.success ? 0 : 1;  // the solution files are written either way
}

}  // namespace

// Edit distance of two short words (flag names).
std::size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// " (did you mean --episodes?)" for the first unexpected --word of a parse error that is a
// near miss of a flag of the subcommand given, else "".
std::string SuggestFlag(CLI::App& app, const std::string& message) {
  if (message.find("not expected") == std::string::npos) return "";
  CLI::App* scope = &app;
  for (CLI::App* sub : app.get_subcommands({})) {
    if (sub->parsed()) scope = sub;
  }
  std::istringstream words(message.substr(message.find(':') + 1));
  for (std::string word; words >> word;) {
    if (word.rfind("--", 0) != 0) continue;
    const std::string given = word.substr(0, word.find('='));
    std::string best;
    std::size_t best_distance = 3;
    for (const CLI::Option* option : scope->get_options()) {
      for (const std::string& name : option->get_lnames()) {
        const std::size_t d = EditDistance(given, "--" + name);
        if (d < best_distance) best_distance = d, best = "--" + name;
      }
    }
    if (!best.empty()) return " (did you mean " + best + "?)";
  }
  return "";
}

// Every flag value is checked as text before CLI11 converts it: an empty value is an error
// (never the default), and an integer beyond 64 bits or a number beyond a double's range is
// rejected instead of saturated.
void CheckFlagValues(CLI::App* app) {
  for (CLI::Option* option : app->get_options()) {
    if (option->get_expected_min() == 0) continue;  // a flag without a value
    const std::string type = option->get_type_name().substr(0, option->get_type_name().find(':'));
    option->check(CLI::Validator(
        [type](std::string& text) -> std::string {
          if (text.empty()) return "value '' must not be empty";
          if (type == "INT" || type == "UINT") {
            long long value = 0;
            const char* end = text.data() + text.size();
            const auto [ptr, ec] = std::from_chars(text.data() + (text[0] == '+'), end, value);
            if (ec == std::errc::result_out_of_range) return "value " + text + " must be an integer in 64 bits";
            if (ec != std::errc() || ptr != end) return "value " + text + " must be an integer";
          } else if (type == "FLOAT") {
            errno = 0;
            char* end = nullptr;
            const double value = std::strtod(text.c_str(), &end);
            if (end == text.c_str() || *end != '\0') return "value " + text + " must be a number";
            if (errno == ERANGE && std::fabs(value) > 1.0) return "value " + text + " must be within a double's range";
          }
          return {};
        },
        ""));
  }
  for (CLI::App* sub : app->get_subcommands({})) CheckFlagValues(sub);
}

int RunCli(int argc, char** argv) {
  CLI::App app{"titanrl: learn to land on Titan. Simulate, optimize, train and evaluate.",
               "titanrl"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("titanrl ") + TITANRL_VERSION + " (commit " + TITANRL_GIT_COMMIT +
                                        ")\nshipped configs, data and models: " + ShippedRoot());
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
  trim_cmd->add_option("--set", trim.overrides, "override a config key: SECTION.KEY=VALUE (VALUE in TOML, a bare word is a string; repeatable)");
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

  OptimizeFlags opt;
  CLI::App* opt_cmd = app.add_subcommand(
      "optimize", "Optimal landing trajectory (chapter 15.6): direct shooting with IPOPT");
  opt_cmd->add_option("--config", opt.config_path, "problem config ([optimal_control] section)")
      ->capture_default_str();
  opt_cmd->add_option("--set", opt.overrides, "override a config key: SECTION.KEY=VALUE (VALUE in TOML, a bare word is a string; repeatable)");
  opt_cmd->add_option("--out", opt.out_dir, "output directory")->capture_default_str();
  opt_cmd->add_option("--solver", opt.solver, "ipopt or slsqp (NLopt cross-check)");
  opt_cmd->add_option("--gradients", opt.gradients,
                      "exact (CVODES sensitivities) or finite-difference (forward differences)");
  opt_cmd->add_option("--transcription", opt.transcription, "single_shooting or multiple_shooting");
  opt_cmd->add_option("--segments", opt.segments, "override optimal_control.segments");
  opt_cmd->add_option("--max-iterations", opt.max_iterations, "override optimal_control.max_iterations");
  opt_cmd->add_option("--threads", opt.threads,
                      "threads for a gradient's segment sensitivity runs (override "
                      "optimal_control.threads, default 2; results do not depend on it)");
  opt_cmd->add_option("--method", opt.method,
                      "integrator of the segments and their sensitivities: adams, bdf or erk "
                      "(override integrator.method)");
  opt_cmd->add_option("--warm-start", opt.warm_start, "start from this solution.json");
  opt_cmd->add_option("--initial-state", opt.initial_state,
                      "start from this state instead of the circular orbit: r km, ur km/s, ut km/s "
                      "(optimal_control.initial_state)")
      ->delimiter(',')
      ->expected(3);
  opt_cmd->add_option("--start-time", opt.start_time_s, "time of the start, s (optimal_control.start_time_s)");
  opt_cmd->add_option("--replan-from", opt.replan_from,
                      "solve what remains of this solution.json from --start-time (its remaining grid, the approach "
                      "and the flare), from --initial-state or else the plan's own state then, warm-started from it");
  opt_cmd->add_option("--plot-format", opt.plot_format, "png, svg or none")
      ->check(CLI::IsMember({"png", "svg", "none"}))
      ->capture_default_str();

  TrainFlags train;
  CLI::App* train_cmd = AddTrainCommand(app, train);
  EvaluateFlags evaluate;
  for (int i = 0; i < argc; ++i) evaluate.command_line += (i ? " " : "") + std::string(argv[i]);
  CLI::App* evaluate_cmd = AddEvaluateCommand(app, evaluate);
  ConstantGridFlags grid;
  CLI::App* grid_cmd = AddConstantGridCommand(app, grid);
  PolicyFlags policy;
  CLI::App* policy_cmd = AddPolicyCommand(app, policy);
  SweepFlags sweep;
  CLI::App* sweep_cmd = AddSweepCommand(app, sweep);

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
  CheckFlagValues(&app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "titanrl: " << e.what() << SuggestFlag(app, e.what()) << "\n";
    return 2;
  }

  auto logger = spdlog::stderr_color_mt("titanrl");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_level(spdlog::level::from_str(log_level));

  try {
    if (atm_cmd->parsed()) return RunAtmosphere(atm);
    if (sim_cmd->parsed()) {
      if (!sim.controls_from.empty()) {
        Require(sim.controls_csv.empty(), "--controls-from", sim.controls_from,
                "cannot be combined with --controls");
        const nlohmann::json j = ReadSolutionJson(sim.controls_from, "--controls-from");
        Config config = sim.config_path.empty()
                            ? ParseConfig(j["config_toml"].get<std::string>(), sim.controls_from, sim.overrides)
                            : LoadConfig(sim.config_path, sim.overrides);
        config.simulation.initial_altitude_km = j["initial_altitude_km"].get<double>();
        return RunFlight(sim, "replay", config);
      }
      return RunFlight(sim, "simulate", LoadConfigOrDefaults(sim.config_path, sim.overrides));
    }
    if (opt_cmd->parsed()) return RunOptimize(opt);
    if (land_cmd->parsed()) {
      Config config = LoadConfigOrDefaults(land.config_path, land.overrides);
      config.simulation.initial_altitude_km = 100.0;
      config.simulation.alpha_deg = 0.0;
      config.simulation.thrust_n = 0.0;
      config.simulation.sample_interval_s = std::min(config.simulation.sample_interval_s, 5.0);
      return RunFlight(land, "land", config);
    }
    if (trim_cmd->parsed()) return RunTrim(trim);
    if (train_cmd->parsed()) return RunTrain(train);
    if (policy_cmd->parsed()) return RunPolicy(policy);
    if (grid_cmd->parsed()) return RunConstantGrid(grid);
    if (evaluate_cmd->parsed()) return RunEvaluate(evaluate);
    if (sweep_cmd->parsed()) return RunSweep(sweep);
  } catch (const InputError& e) {
    // under MPI every rank read the same input: rank 0 says it once
    if (CurrentMpiRank() == 0) std::cerr << "titanrl: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    if (CurrentMpiRank() != 0 || MpiWorld::Get().size() > 1) {
      // a rank that fails while the others wait for it ends the whole job
      std::cerr << "titanrl: failure on MPI rank " << CurrentMpiRank() << ": " << e.what() << "\n";
      MpiWorld::Get().Abort(1);
    }
    std::cerr << "titanrl: failure: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace titanrl
