#include "eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "util/enum_table.h"

namespace titanrl {

namespace {
const EnumTable<Contender> kContenders = {{"policy", Contender::kPolicy},
                                          {"replanning", Contender::kReplanning},
                                          {"baseline", Contender::kBaseline},
                                          {"oracle", Contender::kOracle}};
const EnumTable<FlightOutcome> kOutcomes = {
    {"touchdown", FlightOutcome::kTouchdown},       {"step_limit", FlightOutcome::kStepLimit},
    {"out_of_bounds", FlightOutcome::kOutOfBounds}, {"time_limit", FlightOutcome::kTimeLimit},
    {"failure", FlightOutcome::kFailure},           {"ran_dry", FlightOutcome::kRanDry}};
}  // namespace

std::string ToString(Contender contender) { return EnumName(contender, kContenders); }
std::string ToString(FlightOutcome outcome) { return EnumName(outcome, kOutcomes); }

const std::vector<std::string>& ContenderNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> all;
    for (const auto& [name, value] : kContenders) all.push_back(name);
    return all;
  }();
  return names;
}

std::string ContenderTitle(const std::string& contender) {
  if (contender == "policy") return "learned policy (closed loop)";
  if (contender == "replanning") return "optimal guidance (re-planning)";
  if (contender == "baseline") return "optimal-control plan (open loop)";
  if (contender == "oracle") return "oracle (the case's true model)";
  return contender;
}

const std::vector<MetricInfo>& FlightMetrics() {
  static const std::vector<MetricInfo> metrics = {
      {"touchdown_vertical_ms", "m/s",
       "sink rate at touchdown (positive down); the final state when there was no touchdown",
       &FlightRecord::touchdown_vertical_ms},
      {"touchdown_horizontal_ms", "m/s", "along-track speed at touchdown",
       &FlightRecord::touchdown_horizontal_ms},
      {"touchdown_speed_ms", "m/s", "total speed at touchdown", &FlightRecord::touchdown_speed_ms},
      {"flight_time_s", "s", "time from the start to touchdown (or the end of the flight)",
       &FlightRecord::flight_time_s},
      {"downrange_km", "km",
       "ground distance flown: the ground track from the start to touchdown (or the end of the "
       "flight)",
       &FlightRecord::downrange_km},
      {"heat_load", "sqrt(kg/m^3) (m/s)^3 s",
       "time integral of the heating-rate indicator sqrt(rho) v^3: what the optimal control "
       "minimises",
       &FlightRecord::heat_load},
      {"mean_heating_rate", "sqrt(kg/m^3) (m/s)^3",
       "heat load divided by flight time (the chapter's cost)", &FlightRecord::mean_heating_rate},
      {"peak_heating_rate", "sqrt(kg/m^3) (m/s)^3",
       "largest heating-rate indicator along the flight", &FlightRecord::peak_heating_rate},
      {"mean_dynamic_pressure_pa", "Pa", "time mean of the dynamic pressure rho v^2 / 2",
       &FlightRecord::mean_dynamic_pressure_pa},
      {"peak_dynamic_pressure_pa", "Pa", "largest dynamic pressure",
       &FlightRecord::peak_dynamic_pressure_pa},
      {"peak_stagnation_temperature_k", "K", "largest stagnation temperature",
       &FlightRecord::peak_stagnation_temperature_k},
      {"peak_deceleration_g", "g0",
       "largest aerodynamic deceleration (lift plus drag over the "
       "mass) in units of 9.80665 m/s^2",
       &FlightRecord::peak_deceleration_g},
      {"descent_peak_heating_rate", "sqrt(kg/m^3) (m/s)^3",
       "largest heating-rate indicator from 600 s after the start on (the start, in a low orbit "
       "inside the atmosphere, is where it peaks for every flight alike)",
       &FlightRecord::descent_peak_heating_rate},
      {"descent_peak_dynamic_pressure_pa", "Pa",
       "largest dynamic pressure from 600 s after the start on",
       &FlightRecord::descent_peak_dynamic_pressure_pa},
      {"thrust_impulse_ns", "N s", "control effort: thrust integrated over time",
       &FlightRecord::thrust_impulse_ns},
      {"propellant_used_kg", "kg",
       "propellant burnt: thrust impulse / (Isp g0); 0 with the chapter's constant mass",
       &FlightRecord::propellant_used_kg},
      {"alpha_variation_rad", "rad", "control activity: sum of |changes| of the angle of attack",
       &FlightRecord::alpha_variation_rad},
  };
  return metrics;
}

double MetricValue(const FlightRecord& f, const std::string& name) {
  for (const MetricInfo& m : FlightMetrics()) {
    if (name == m.name) return f.*m.field;
  }
  throw std::logic_error("unknown metric " + name);
}

namespace {
double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  if (v.size() == 1) return v[0];
  const double x = p / 100.0 * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(std::floor(x));
  const double w = x - i;
  return i + 1 < v.size() ? v[i] * (1.0 - w) + v[i + 1] * w : v[i];
}
}  // namespace

std::pair<double, double> WilsonInterval(long successes, long trials) {
  if (trials <= 0) return {0.0, 1.0};
  constexpr double z = 1.959963984540054;  // the 97.5 % quantile of the standard normal
  const double n = static_cast<double>(trials), p = successes / n;
  const double denominator = 1.0 + z * z / n;
  const double center = (p + z * z / (2.0 * n)) / denominator;
  const double half = z * std::sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denominator;
  return {std::max(0.0, center - half), std::min(1.0, center + half)};
}

nlohmann::json DispersionBreakdown(const std::vector<FlightRecord>& flights) {
  std::vector<const FlightRecord*> dispersed;
  std::vector<std::string> contenders;
  for (const FlightRecord& f : flights) {
    if (f.flight_case.scenario != Scenario::kDispersed) continue;
    dispersed.push_back(&f);
    if (std::find(contenders.begin(), contenders.end(), ToString(f.contender)) ==
        contenders.end()) {
      contenders.push_back(ToString(f.contender));
    }
  }
  nlohmann::json out = nlohmann::json::object();
  if (dispersed.empty()) return out;
  auto group = [](const std::vector<const FlightRecord*>& members) {
    long soft = 0;
    for (const FlightRecord* f : members) soft += f->success ? 1 : 0;
    const long n = static_cast<long>(members.size());
    return nlohmann::json{{"flights", n},
                          {"successes", soft},
                          {"success_rate", n > 0 ? static_cast<double>(soft) / n : 0.0}};
  };
  // the atmosphere tables, in the order they first appear
  std::vector<std::string> tables;
  for (const FlightRecord* f : dispersed) {
    if (std::find(tables.begin(), tables.end(), f->flight_case.atmosphere_table) == tables.end()) {
      tables.push_back(f->flight_case.atmosphere_table);
    }
  }
  // tercile bounds of a case parameter over the cases (each case counted once)
  struct Parameter {
    const char* name;
    double FlightCase::*field;
  };
  const std::vector<Parameter> parameters{{"density_scale", &FlightCase::density_scale},
                                          {"mass_kg", &FlightCase::mass_kg},
                                          {"cd0", &FlightCase::cd0}};
  std::map<std::string, std::pair<double, double>> bounds;
  for (const Parameter& p : parameters) {
    std::map<long, double> per_case;
    for (const FlightRecord* f : dispersed)
      per_case[f->flight_case.index] = f->flight_case.*(p.field);
    std::vector<double> v;
    for (const auto& [index, value] : per_case) v.push_back(value);
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    bounds[p.name] = {v[(n - 1) / 3], v[(2 * (n - 1)) / 3]};
  }
  for (const std::string& contender : contenders) {
    std::vector<const FlightRecord*> mine;
    for (const FlightRecord* f : dispersed) {
      if (ToString(f->contender) == contender) mine.push_back(f);
    }
    nlohmann::json c;
    c["atmosphere_table"] = nlohmann::json::array();
    for (const std::string& table : tables) {
      std::vector<const FlightRecord*> members;
      for (const FlightRecord* f : mine) {
        if (f->flight_case.atmosphere_table == table) members.push_back(f);
      }
      nlohmann::json g = group(members);
      g["group"] = table;
      c["atmosphere_table"].push_back(g);
    }
    for (const Parameter& p : parameters) {
      const auto [t1, t2] = bounds[p.name];
      c[p.name] = nlohmann::json::array();
      const char* names[] = {"lowest third", "middle third", "highest third"};
      for (int k = 0; k < 3; ++k) {
        std::vector<const FlightRecord*> members;
        double low = std::numeric_limits<double>::infinity(), high = -low;
        for (const FlightRecord* f : mine) {
          const double v = f->flight_case.*(p.field);
          const int tercile = v <= t1 ? 0 : v <= t2 ? 1 : 2;
          if (tercile != k) continue;
          members.push_back(f);
          low = std::min(low, v);
          high = std::max(high, v);
        }
        nlohmann::json g = group(members);
        g["group"] = names[k];
        g["low"] = members.empty() ? nlohmann::json() : nlohmann::json(low);
        g["high"] = members.empty() ? nlohmann::json() : nlohmann::json(high);
        c[p.name].push_back(g);
      }
    }
    out[contender] = c;
  }
  return out;
}

std::map<std::string, std::vector<const FlightRecord*>> WorstFailedFlights(
    const std::vector<FlightRecord>& flights, std::size_t count) {
  std::map<std::string, std::vector<const FlightRecord*>> failed;
  for (const FlightRecord& f : flights) {
    if (f.flight_case.scenario == Scenario::kDispersed && !f.success)
      failed[ToString(f.contender)].push_back(&f);
  }
  for (auto& [contender, list] : failed) {
    std::stable_sort(list.begin(), list.end(), [](const FlightRecord* a, const FlightRecord* b) {
      const bool air_a = a->outcome != FlightOutcome::kTouchdown,
                 air_b = b->outcome != FlightOutcome::kTouchdown;
      if (air_a != air_b) return air_a;
      if (air_a) return a->flight_case.index < b->flight_case.index;
      return a->touchdown_speed_ms > b->touchdown_speed_ms;
    });
    if (list.size() > count) list.resize(count);
  }
  return failed;
}

nlohmann::json WorstFlights(const std::vector<FlightRecord>& flights, std::size_t count) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [contender, list] : WorstFailedFlights(flights, count)) {
    nlohmann::json worst = nlohmann::json::array();
    for (const FlightRecord* worst_flight : list) {
      const FlightRecord& f = *worst_flight;
      nlohmann::json w{{"case", f.flight_case.index},
                       {"outcome", ToString(f.outcome)},
                       {"atmosphere_table", f.flight_case.atmosphere_table},
                       {"density_scale", f.flight_case.density_scale},
                       {"mass_kg", f.flight_case.mass_kg},
                       {"cd0", f.flight_case.cd0},
                       {"initial_altitude_km", f.flight_case.initial_altitude_km},
                       {"along_track_scale", f.flight_case.along_track_scale},
                       {"flight_time_s", f.flight_time_s},
                       {"heat_load", f.heat_load}};
      if (f.outcome == FlightOutcome::kTouchdown) {
        w["touchdown_vertical_ms"] = f.touchdown_vertical_ms;
        w["touchdown_horizontal_ms"] = f.touchdown_horizontal_ms;
      }
      worst.push_back(w);
    }
    out[contender] = worst;
  }
  return out;
}

nlohmann::json Aggregate(const std::vector<FlightRecord>& flights) {
  nlohmann::json out = nlohmann::json::object();
  std::map<std::pair<std::string, std::string>, std::vector<const FlightRecord*>> groups;
  for (const auto& f : flights)
    groups[{ToString(f.flight_case.scenario), ToString(f.contender)}].push_back(&f);
  for (const auto& [key, group] : groups) {
    nlohmann::json g;
    long touchdowns = 0, successes = 0;
    for (const FlightRecord* f : group) {
      touchdowns += f->outcome == FlightOutcome::kTouchdown;
      successes += f->success;
    }
    g["flights"] = group.size();
    g["touchdowns"] = touchdowns;
    g["successes"] = successes;
    g["success_rate"] = static_cast<double>(successes) / group.size();
    const auto [low, high] = WilsonInterval(successes, static_cast<long>(group.size()));
    g["success_rate_ci95"] = {low, high};
    // how the flights ended: a touchdown is soft (a success) or hard
    nlohmann::json outcomes = nlohmann::json::object();
    for (const FlightRecord* f : group) {
      const std::string key = f->outcome == FlightOutcome::kTouchdown
                                  ? (f->success ? "touchdown_soft" : "touchdown_hard")
                                  : ToString(f->outcome);
      outcomes[key] = outcomes.value(key, 0L) + 1;
    }
    g["outcomes"] = outcomes;
    for (const MetricInfo& m : FlightMetrics()) {
      // touchdown speeds are over the flights that touched down (null when none did)
      const bool touchdown_metric = std::string(m.name).rfind("touchdown_", 0) == 0;
      std::vector<double> v;
      for (const FlightRecord* f : group) {
        if (!touchdown_metric || f->outcome == FlightOutcome::kTouchdown)
          v.push_back(MetricValue(*f, m.name));
      }
      if (v.empty()) {
        g["metrics"][m.name] = {{"mean", nullptr},  {"std", nullptr}, {"min", nullptr},
                                {"p5", nullptr},    {"p50", nullptr}, {"p95", nullptr},
                                {"p99_7", nullptr}, {"max", nullptr}, {"flights", 0}};
        continue;
      }
      double mean = 0.0;
      for (double x : v) mean += x;
      mean /= v.size();
      double var = 0.0;
      for (double x : v) var += (x - mean) * (x - mean);
      const double std_dev = v.size() > 1 ? std::sqrt(var / (v.size() - 1)) : 0.0;
      g["metrics"][m.name] = {{"mean", mean},
                              {"std", std_dev},
                              {"min", *std::min_element(v.begin(), v.end())},
                              {"p5", Percentile(v, 5)},
                              {"p50", Percentile(v, 50)},
                              {"p95", Percentile(v, 95)},
                              {"p99_7", Percentile(v, 99.7)},  // the 3-sigma of a normal law
                              {"max", *std::max_element(v.begin(), v.end())},
                              {"flights", v.size()}};
    }
    // with a site: the miss distances of the flights that touched down, and the share on target
    std::vector<double> miss;
    long on_target = 0;
    for (const FlightRecord* f : group) {
      on_target += f->on_target;
      if (std::isfinite(f->miss_m)) miss.push_back(std::fabs(f->miss_m));
    }
    if (!miss.empty()) {
      double mean = 0.0;
      for (double x : miss) mean += x / static_cast<double>(miss.size());
      nlohmann::json within = nlohmann::json::object();
      for (const auto& [name, radius_m] :
           {std::pair{"100m", 100.0}, std::pair{"1km", 1000.0}, std::pair{"10km", 10000.0}}) {
        const long n = static_cast<long>(
            std::count_if(miss.begin(), miss.end(), [r = radius_m](double x) { return x <= r; }));
        within[name] = static_cast<double>(n) / group.size();
      }
      g["miss_m"] = {{"mean", mean},
                     {"p50", Percentile(miss, 50)},
                     {"p95", Percentile(miss, 95)},
                     {"p99", Percentile(miss, 99)},
                     {"max", *std::max_element(miss.begin(), miss.end())},
                     {"touchdowns", miss.size()},
                     {"share_within", within}};
    }
    if (std::any_of(group.begin(), group.end(),
                    [](const FlightRecord* f) { return std::isfinite(f->miss_m); })) {
      g["on_target"] = on_target;
      g["on_target_rate"] = static_cast<double>(on_target) / group.size();
      const auto [lo, hi] = WilsonInterval(on_target, static_cast<long>(group.size()));
      g["on_target_rate_ci95"] = {lo, hi};
    }
    if (key.second == "policy") {
      double mean_return = 0.0;
      for (const FlightRecord* f : group) mean_return += f->episode_return;
      g["mean_episode_return"] = mean_return / group.size();
    }
    out[key.first][key.second] = g;
  }
  return out;
}

}  // namespace titanrl
