#pragma once
// Files every flight writes (simulate, land, optimize, evaluate): trajectory.csv, its
// summary.json (the time-history figure is in eval/figures.h).

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim/simulator.h"

namespace titanrl {

/// Columns of trajectory.csv (shared by simulate, land, optimize, evaluate); thrust_n is the
/// thrust produced (zero once the propellant is gone), mass_kg the mass then.
inline constexpr const char* kTrajectoryCsvHeader =
    "t_s,altitude_km,ur_kms,ut_kms,speed_ms,mach,dynamic_pressure_pa,heating_rate,"
    "stagnation_temperature_k,alpha_rad,thrust_n,mass_kg,downrange_km";

/// Writes samples to `path` atomically.
void WriteTrajectoryCsv(const std::string& path, const std::vector<TrajectorySample>& samples);

/// The summary of one flight (fields documented in docs/commands.md, "Outputs").
nlohmann::json FlightSummary(const RunResult& result, double t0_s, double initial_altitude_km);

/// Prints the summary's headline numbers to stdout.
void PrintSummary(const std::string& label, const nlohmann::json& summary);
/// Fixed-point formatting.
std::string Fixed(double v, int digits);
/// Fixed(v, digits), with more digits (up to 9) where fewer would not show which side of
/// `limit` v lies on (2.9995 against 3 is "2.9995", not "3.000").
std::string FixedBeside(double v, double limit, int digits);

/// Writes JSON atomically, pretty-printed.
void WriteJson(const std::string& path, const nlohmann::json& json);

/// "touchdown after 16550 s at 2.80 m/s down, 7.10 m/s along" (or how the flight ended) of a
/// flight summary (FlightSummary): what a trajectory figure's title says.
std::string OutcomeTitle(const nlohmann::json& summary);

}  // namespace titanrl
