#pragma once
// The model dispersions of the landing task, defined once for training and evaluation: a
// flight case (atmosphere table, density scale, mass, cD0, start altitude, along-track speed
// scale), how dispersed cases are drawn around the nominal one, the independent random
// streams of the evaluator, the trainer and the trainer's checkpoint selection, and the
// flight model of a case.

#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "sim/atmosphere.h"
#include "sim/flight_model.h"
#include "sim/stress.h"

namespace titanrl {

/// The ranges of the dispersed cases (the [evaluation] section's keys).
struct DispersionOptions {
  /// atmosphere tables drawn uniformly
  std::vector<std::string> atmosphere_tables = {"yelle1997_min", "yelle1997_avg", "yelle1997_max"};
  double density_scale_min = 0.9, density_scale_max = 1.1;  ///< uniform factor on density
  double mass_spread = 0.05;                                ///< mass scaled by 1 + U(-x, x)
  double cd0_spread = 0.1;                                  ///< cD0 scaled by 1 + U(-x, x)
  double initial_altitude_spread_km = 5.0;                  ///< start altitude + U(-x, x)
  double along_track_speed_spread = 0.001;                  ///< start ut scaled by 1 + U(-x, x)

  /// The keys, one list for reading and writing them ([evaluation] and each stress family).
  template <class Archive>
  void Serialize(Archive& a) {
    a("atmosphere_tables", &atmosphere_tables);
    a("density_scale_min", &density_scale_min);
    a("density_scale_max", &density_scale_max);
    a("mass_spread", &mass_spread);
    a("cd0_spread", &cd0_spread);
    a("initial_altitude_spread_km", &initial_altitude_spread_km);
    a("along_track_speed_spread", &along_track_speed_spread);
  }
};
/// Throws InputError naming `section`.KEY.
void Validate(const DispersionOptions& options, const std::string& section);

/// One flight condition: the model's dispersed parameters and the start.
struct FlightCase {
  std::string atmosphere_table;
  double density_scale = 1.0;
  double mass_kg = 0.0;
  double cd0 = 0.0;
  double initial_altitude_km = 0.0;
  double along_track_scale = 1.0;  ///< ut0 = this x the circular speed
  /// the stress models' draws (winds, density profile, entry error, actuators, sensing): none
  /// in the nominal and dispersed scenarios
  StressCase stress;
};

/// The nominal case of a model: its atmosphere, mass and cD0, and the environment's start.
FlightCase NominalCase(const AtmosphereOptions& atmosphere, const VehicleParams& vehicle,
                       double initial_altitude_km);

/// A case drawn around `nominal`: six draws from `rng` in a fixed order.
FlightCase DrawCase(const DispersionOptions& options, const FlightCase& nominal,
                    std::mt19937_64& rng);

/// Independent streams of cases from one seed. The evaluator's stream is mt19937_64(seed);
/// the others are seeded through SplitMix64 of the seed and the stream's tag, so that
/// training, its demonstrations and checkpoint selection never fly the report's cases.
enum class CaseStream : std::uint64_t {
  kEvaluation = 0,
  kTraining = 1,
  kSelection = 2,
  kDemonstration = 3,  ///< the trainer's solved demonstration cases
  kLabel = 4,          ///< the trainer's expert-label flights
  /// the evaluator's stress families: this plus the family's number (eval/cases.h)
  kStressFamily = 16,
};
std::mt19937_64 CaseRng(std::uint64_t seed, CaseStream stream);

/// Flight models of cases: the base model's planet, interpolation and vehicle with the case's
/// table, density scale, mass and cD0, and its density profile and wind (the Huygens profile
/// scaled by the case's factor); one loaded table per name.
class CaseModels {
 public:
  CaseModels(Planet planet, DensityInterpolation interpolation, VehicleParams vehicle);
  std::shared_ptr<const FlightModel> For(const FlightCase& flight_case);

 private:
  Planet planet_;
  DensityInterpolation interpolation_;
  VehicleParams vehicle_;
  std::shared_ptr<const WindProfile> wind_;
  std::map<std::string, std::shared_ptr<const AtmosphereTable>> tables_;
};

}  // namespace titanrl
