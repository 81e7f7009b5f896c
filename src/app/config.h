#pragma once
// The configuration file (TOML): one section per component, mapped onto the components'
// option structs. Every key has a default equal to docs/model.md; unknown keys and invalid values
// are InputErrors naming the key, the value and the rule. configs/default.toml spells out the
// defaults; configs/book.toml reproduces the book's released code.

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "control/guidance.h"
#include "control/optimal_control.h"
#include "eval/evaluator.h"
#include "rl/lander_env.h"
#include "rl/training_options.h"
#include "sim/atmosphere.h"
#include "sim/dispersions.h"
#include "sim/flight_model.h"
#include "sim/simulator.h"

namespace titanrl {

/// The [simulation] section: the default flight of `titanrl simulate`.
struct SimulationOptions {
  double initial_altitude_km = 300.0;  ///< circular orbit altitude at t = 0
  double alpha_deg = 15.0;             ///< constant angle of attack
  double thrust_n = 0.0;               ///< constant thrust
  double t_end_s = 120000.0;           ///< flight time limit
  double sample_interval_s = 10.0;     ///< trajectory.csv spacing (the touchdown point is added)

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("initial_altitude_km", &initial_altitude_km);
    a("alpha_deg", &alpha_deg);
    a("thrust_n", &thrust_n);
    a("t_end_s", &t_end_s);
    a("sample_interval_s", &sample_interval_s);
  }
};
void Validate(const SimulationOptions& options);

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
  LandingSite target;
};

/// Parses a TOML config file, then applies `overrides` ("SECTION.KEY=VALUE", VALUE in TOML;
/// a bare word is a string) with the file's rules; throws InputError on any problem.
Config LoadConfig(const std::string& path, const std::vector<std::string>& overrides = {});
/// Parses TOML text (`source` names it in messages), then applies `overrides`.
Config ParseConfig(const std::string& text, const std::string& source,
                   const std::vector<std::string>& overrides = {});
/// LoadConfig, or the built-in defaults (with `overrides`) when `path` is empty.
Config LoadConfigOrDefaults(const std::string& path,
                            const std::vector<std::string>& overrides = {});
/// True when `key` ("SECTION.KEY", sub-tables dotted) is a key a config file may set.
bool IsConfigKey(const std::string& key);
/// Validates every section.
void Validate(const Config& config);
/// Validates a config some of whose fields flags set (`flag_fields`: field, flag): an error in
/// such a field names the flag that set it ("--threads = 0: must be in [1, 256]"), so each rule
/// is written once, in its section's Validate.
void ValidateWithFlags(const Config& config,
                       const std::vector<std::pair<std::string, std::string>>& flag_fields);

/// The flags a command applied to its config, for ValidateWithFlags.
class FlagFields {
 public:
  /// Sets `field` (config name `field_name`) from `flag` when the flag was given.
  template <typename Flag, typename Field>
  void Apply(const Flag& flag, Field& field, const char* field_name, const char* flag_name) {
    if (!flag) return;
    field = *flag;
    Set(field_name, flag_name);
  }
  /// Records that the flag set the field (a command that converts the value itself).
  void Set(const char* field_name, const char* flag_name) {
    set_.push_back({field_name, flag_name});
  }
  /// Validates the config, naming the flag in an error of a field it set.
  void Validate(const Config& config) const { ValidateWithFlags(config, set_); }

 private:
  std::vector<std::pair<std::string, std::string>> set_;
};
/// Renders the config back as TOML (written next to outputs so runs are self-describing).
std::string ToToml(const Config& config);

/// What the evaluator flies with, from a config's sections.
EvaluatorSetup EvaluatorSetupOf(const Config& config);

}  // namespace titanrl
