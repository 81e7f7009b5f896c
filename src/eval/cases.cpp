#include "eval/cases.h"

#include <algorithm>
#include <random>

#include "util/enum_table.h"

namespace titanrl {

namespace {
const EnumTable<Scenario> kScenarios = {
    {"nominal", Scenario::kNominal},     {"dispersed", Scenario::kDispersed},
    {"wide", Scenario::kWide},           {"profile", Scenario::kProfile},
    {"winds", Scenario::kWinds},         {"sensing", Scenario::kSensing},
    {"actuation", Scenario::kActuation}, {"all", Scenario::kAll}};
}  // namespace

std::string ToString(Scenario scenario) { return EnumName(scenario, kScenarios); }

Scenario ParseScenario(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kScenarios);
}

const std::vector<Scenario>& AllScenarios() {
  static const std::vector<Scenario> all = {
      Scenario::kNominal, Scenario::kDispersed, Scenario::kWide,      Scenario::kProfile,
      Scenario::kWinds,   Scenario::kSensing,   Scenario::kActuation, Scenario::kAll};
  return all;
}

const std::vector<std::string>& ScenarioNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (Scenario s : AllScenarios()) n.push_back(ToString(s));
    return n;
  }();
  return names;
}

bool IsStressFamily(Scenario s) { return s != Scenario::kNominal && s != Scenario::kDispersed; }

namespace {
void WidenToTitan(StressFamily* f) {
  // Titan's density is uncertain by about +-30 % (3 sigma) where entries decelerate
  DispersionOptions& d = f->dispersions;
  d.density_scale_min = 0.7;
  d.density_scale_max = 1.3;
  d.cd0_spread = 0.3;
  d.mass_spread = 0.15;
  d.initial_altitude_spread_km = 10.0;
  d.along_track_speed_spread = 0.002;
  f->levels.entry_vertical_speed_max_ms = 5.0;
}
void AddProfile(StressFamily* f) {
  f->levels.density_profile_sigma = 0.1;
  f->levels.density_profile_correlation_km = 10.0;
}
void AddWinds(StressFamily* f) { f->levels.wind_scale_max = 1.0; }
void AddSensing(StressFamily* f) {
  SensingLevels& n = f->levels.sensing;
  n.altitude_relative = 0.01;
  n.altitude_absolute_m = 0.2;
  n.speed_relative = 0.005;
  n.speed_absolute_ms = 0.1;
  n.acceleration_relative = 0.02;
  n.acceleration_absolute_ms2 = 1e-3;
  n.bias_fraction = 0.5;
  n.latency_s = 0.2;
}
void AddActuation(StressFamily* f) {
  StressLevels& l = f->levels;
  l.alpha_time_constant_s = 1.0;
  l.alpha_rate_limit_deg_s = 10.0;
  l.thrust_time_constant_s = 0.5;
  l.thrust_error = 0.05;
}
}  // namespace

StressFamily DefaultFamily(Scenario family) {
  StressFamily f;
  switch (family) {
    case Scenario::kWide:
      WidenToTitan(&f);
      break;
    case Scenario::kProfile:
      AddProfile(&f);
      break;
    case Scenario::kWinds:
      AddWinds(&f);
      break;
    case Scenario::kSensing:
      AddSensing(&f);
      break;
    case Scenario::kActuation:
      AddActuation(&f);
      break;
    case Scenario::kAll:
      WidenToTitan(&f);
      AddProfile(&f);
      AddWinds(&f);
      AddSensing(&f);
      AddActuation(&f);
      break;
    default:
      break;
  }
  return f;
}

void Validate(const StressFamily& family, const std::string& section) {
  Validate(family.dispersions, section);
  Validate(family.levels, section);
}

std::vector<EvaluationCase> MakeFamilyCases(const FlightCase& base, Scenario family,
                                            const StressFamily& options, long count,
                                            std::uint64_t seed, double level) {
  std::vector<EvaluationCase> cases;
  // each family its own stream: a family's cases do not depend on which others are flown
  std::mt19937_64 rng =
      CaseRng(seed, static_cast<CaseStream>(static_cast<std::uint64_t>(CaseStream::kStressFamily) +
                                            static_cast<std::uint64_t>(family)));
  const StressLevels levels = options.levels.Scaled(level);
  // the dispersions widen with the level too, around the nominal case
  DispersionOptions d = options.dispersions;
  if (level != 1.0) {
    d.density_scale_min = std::max(0.05, 1.0 - level * (1.0 - d.density_scale_min));
    d.density_scale_max = std::max(d.density_scale_min, 1.0 + level * (d.density_scale_max - 1.0));
    d.mass_spread = std::min(0.49, level * d.mass_spread);
    d.cd0_spread = std::min(0.49, level * d.cd0_spread);
    d.along_track_speed_spread = std::min(0.49, level * d.along_track_speed_spread);
    d.initial_altitude_spread_km *= level;
  }
  for (long k = 1; k <= count; ++k) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = DrawCase(d, base, rng);
    c.stress = DrawStress(levels, rng);
    c.scenario = family;
    c.index = k;
    cases.push_back(c);
  }
  return cases;
}

std::vector<EvaluationCase> MakeCases(const FlightCase& base, const DispersionOptions& dispersions,
                                      bool with_nominal, long dispersed, std::uint64_t seed) {
  std::vector<EvaluationCase> cases;
  if (with_nominal) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = base;
    c.scenario = Scenario::kNominal;
    cases.push_back(c);
  }
  std::mt19937_64 rng = CaseRng(seed, CaseStream::kEvaluation);
  for (long k = 1; k <= dispersed; ++k) {
    EvaluationCase c;
    static_cast<FlightCase&>(c) = DrawCase(dispersions, base, rng);
    c.scenario = Scenario::kDispersed;
    c.index = k;
    cases.push_back(c);
  }
  return cases;
}

}  // namespace titanrl
