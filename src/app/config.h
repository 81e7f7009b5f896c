#pragma once
// The configuration file (TOML): one section per component, mapped onto the components'
// option structs. Every key has a default equal to MODEL.md; unknown keys and invalid values
// are InputErrors naming the key, the value and the rule. configs/default.toml spells out the
// defaults; configs/book.toml reproduces the book's released code.

#include <memory>
#include <cstdint>
#include <string>
#include <vector>

#include "control/guidance.h"
#include "control/optimal_control.h"
#include "rl/lander_env.h"
#include "rl/training_options.h"
#include "sim/atmosphere.h"
#include "sim/dispersions.h"
#include "sim/flight_model.h"
#include "sim/simulator.h"

namespace titanrl {

/// The atmosphere section.
struct AtmosphereOptions {
  std::string table = "justus_braun_2007";  ///< built-in table name or CSV path
  DensityInterpolation density_interpolation = DensityInterpolation::kLogLinear;
  double density_scale = 1.0;  ///< multiplies the table's density (dispersions)
};

/// The [simulation] section: the default flight of `titanrl simulate`.
struct SimulationOptions {
  double initial_altitude_km = 300.0;  ///< circular orbit altitude at t = 0
  double alpha_deg = 15.0;             ///< constant angle of attack
  double thrust_n = 0.0;               ///< constant thrust
  double t_end_s = 120000.0;           ///< flight time limit
  double sample_interval_s = 10.0;     ///< trajectory.csv spacing (the touchdown point is added)
};
void Validate(const SimulationOptions& options);

/// The [evaluation] section: success limits and the Monte-Carlo dispersions of `titanrl evaluate`.
struct EvaluationOptions {
  long episodes = 100;                 ///< dispersed cases
  std::uint64_t seed = 7;              ///< fixes the dispersed cases
  double max_vertical_speed_ms = 1.5;  ///< success: touchdown vertical speed at most this
  double max_horizontal_speed_ms = 3.0;
  /// the dispersed cases of `evaluate`, and of `train` when training.dispersed_fraction > 0
  DispersionOptions dispersions;
  long threads = 2;                      ///< worker threads for the flights
  /// who flies: "policy" (needs --policy), "replanning" (optimal guidance re-planning closed
  /// loop: about 20 s per case here, so not by default), "open_loop" (the baseline's plan replayed)
  std::vector<std::string> contenders = {"policy", "open_loop"};
  bool oracle = false;               ///< also solve each case with its own true model
  int oracle_max_iterations = 300;   ///< IPOPT iterations of an oracle solve
  double oracle_max_solve_s = 20.0;  ///< wall seconds of an oracle solve
};
void Validate(const EvaluationOptions& options);

/// Everything a flight needs.
struct Config {
  std::string source = "(built-in defaults)";  ///< file the config came from
  Planet planet;
  AtmosphereOptions atmosphere;
  VehicleParams vehicle;
  IntegratorOptions integrator;
  SimulationOptions simulation;
  OptimalControlOptions optimal_control;
  LanderEnvOptions environment;
  DdpgOptions ddpg;
  NoiseOptions noise;
  TrainingOptions training;
  EvaluationOptions evaluation;
  GuidanceOptions guidance;
};

/// Parses a TOML config file, then applies `overrides` ("SECTION.KEY=VALUE", VALUE in TOML;
/// a bare word is a string) with the file's rules; throws InputError on any problem.
Config LoadConfig(const std::string& path, const std::vector<std::string>& overrides = {});
/// Parses TOML text (`source` names it in messages), then applies `overrides`.
Config ParseConfig(const std::string& text, const std::string& source,
                   const std::vector<std::string>& overrides = {});
/// LoadConfig, or the built-in defaults (with `overrides`) when `path` is empty.
Config LoadConfigOrDefaults(const std::string& path, const std::vector<std::string>& overrides = {});
/// True when `key` ("SECTION.KEY", sub-tables dotted) is a key a config file may set.
bool IsConfigKey(const std::string& key);
/// Validates every section.
void Validate(const Config& config);
/// Renders the config back as TOML (written next to outputs so runs are self-describing).
std::string ToToml(const Config& config);

/// Builds the shared, immutable flight model of a config.
std::shared_ptr<const FlightModel> BuildFlightModel(const Config& config);

inline constexpr double kDegPerRad = 57.29577951308232;

}  // namespace titanrl
