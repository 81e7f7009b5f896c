#include "sim/dispersions.h"

#include <cmath>

#include "sim/atmosphere.h"
#include "util/error.h"

namespace titanrl {

void Validate(const DispersionOptions& v, const std::string& section) {
  const std::string p = section + ".";
  Require(!v.atmosphere_tables.empty(), p + "atmosphere_tables", "[]",
          "must name at least one table");
  Require(v.atmosphere_tables.size() <= 64, p + "atmosphere_tables", v.atmosphere_tables.size(),
          "must name at most 64 tables");
  for (std::size_t k = 0; k < v.atmosphere_tables.size(); ++k) {
    // every table loads now, not at the first case that draws it
    try {
      LoadAtmosphereTable(v.atmosphere_tables[k]);
    } catch (const InputError& e) {
      throw InputError(p + "atmosphere_tables[" + std::to_string(k) + "]: " + e.what());
    }
  }
  Require(std::isfinite(v.density_scale_min) && v.density_scale_min > 0.0, p + "density_scale_min",
          v.density_scale_min, "must be finite and > 0");
  Require(std::isfinite(v.density_scale_max) && v.density_scale_max >= v.density_scale_min,
          p + "density_scale_max", v.density_scale_max, "must be finite and >= density_scale_min");
  for (auto [x, name] : {std::pair{v.mass_spread, "mass_spread"},
                         {v.cd0_spread, "cd0_spread"},
                         {v.along_track_speed_spread, "along_track_speed_spread"}}) {
    Require(std::isfinite(x) && x >= 0.0 && x < 0.5, p + name, x, "must be in [0, 0.5)");
  }
  Require(std::isfinite(v.initial_altitude_spread_km) && v.initial_altitude_spread_km >= 0.0,
          p + "initial_altitude_spread_km", v.initial_altitude_spread_km,
          "must be finite and >= 0");
}

FlightCase NominalCase(const AtmosphereOptions& atmosphere, const VehicleParams& vehicle,
                       double initial_altitude_km) {
  FlightCase base;
  base.atmosphere_table = atmosphere.table;
  base.density_scale = atmosphere.density_scale;
  base.mass_kg = vehicle.mass_kg;
  base.cd0 = vehicle.cd0;
  base.initial_altitude_km = initial_altitude_km;
  return base;
}

FlightCase DrawCase(const DispersionOptions& e, const FlightCase& base, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0), zero_one(0.0, 1.0);
  FlightCase c = base;
  c.atmosphere_table =
      e.atmosphere_tables[static_cast<std::size_t>(zero_one(rng) * e.atmosphere_tables.size()) %
                          e.atmosphere_tables.size()];
  c.density_scale =
      e.density_scale_min + (e.density_scale_max - e.density_scale_min) * zero_one(rng);
  c.mass_kg = base.mass_kg * (1.0 + e.mass_spread * unit(rng));
  c.cd0 = base.cd0 * (1.0 + e.cd0_spread * unit(rng));
  c.initial_altitude_km = base.initial_altitude_km + e.initial_altitude_spread_km * unit(rng);
  c.along_track_scale = 1.0 + e.along_track_speed_spread * unit(rng);
  return c;
}

std::mt19937_64 CaseRng(std::uint64_t seed, CaseStream stream) {
  if (stream == CaseStream::kEvaluation) return std::mt19937_64(seed);
  // SplitMix64 (Steele, Lea, Flood 2014) of the seed offset by the stream's tag
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ull * (static_cast<std::uint64_t>(stream) + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return std::mt19937_64(z ^ (z >> 31));
}

CaseModels::CaseModels(Planet planet, DensityInterpolation interpolation, VehicleParams vehicle)
    : planet_(planet),
      interpolation_(interpolation),
      vehicle_(std::move(vehicle)),
      wind_(std::make_shared<const WindProfile>(WindProfile::HuygensZonal())) {}

std::shared_ptr<const FlightModel> CaseModels::For(const FlightCase& c) {
  auto& table = tables_[c.atmosphere_table];
  if (!table)
    table = std::make_shared<const AtmosphereTable>(LoadAtmosphereTable(c.atmosphere_table));
  const StressCase& s = c.stress;
  const DensityPerturbation perturbation =
      s.density_profile_sigma > 0.0
          ? DensityPerturbation(s.density_profile_sigma, s.density_profile_correlation_km,
                                s.density_profile_seed)
          : DensityPerturbation();
  auto atmosphere =
      std::make_shared<const Atmosphere>(table, interpolation_, c.density_scale, perturbation);
  VehicleParams vehicle = vehicle_;
  vehicle.mass_kg = c.mass_kg;
  vehicle.cd0 = c.cd0;
  Wind wind;
  if (s.wind_scale != 0.0) wind = {wind_, s.wind_scale};
  return std::make_shared<const FlightModel>(planet_, atmosphere, vehicle, wind);
}

}  // namespace titanrl
