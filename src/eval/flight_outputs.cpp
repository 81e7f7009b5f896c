#include "eval/flight_outputs.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <tuple>

#include "util/error.h"
#include "util/files.h"

namespace titanrl {

void WriteTrajectoryCsv(const std::string& path, const std::vector<TrajectorySample>& samples) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << kTrajectoryCsvHeader << "\n" << std::setprecision(12);
    for (const TrajectorySample& s : samples) {
      const FlightPoint& p = s.point;
      out << s.t_s << "," << s.x[0] << "," << s.x[1] << "," << s.x[2] << "," << p.speed_ms << ","
          << p.mach << "," << p.dynamic_pressure_pa << "," << p.heating_rate << ","
          << p.stagnation_temperature_k << "," << s.u.alpha_rad << "," << s.u.thrust_n << ","
          << s.mass_kg << "," << s.downrange_km << "\n";
    }
  });
}

nlohmann::json FlightSummary(const RunResult& r, double t0_s, double initial_altitude_km) {
  const double flight_s = r.t_s - t0_s;
  auto mean = [&](double integral) { return flight_s > 0.0 ? integral / flight_s : 0.0; };
  nlohmann::json j;
  j["status"] = ToString(r.status);
  j["message"] = r.message;
  j["initial_altitude_km"] = initial_altitude_km;
  j["touchdown"] = r.status == SimStatus::kTouchdown;
  j["grazing_contact"] = r.grazing_contact;
  j["touchdown_time_s"] = r.status == SimStatus::kTouchdown ? nlohmann::json(r.t_s) : nullptr;
  j["final_time_s"] = r.t_s;
  j["flight_time_s"] = flight_s;
  j["final_altitude_km"] = r.x[0];
  j["downrange_km"] = r.integrals.downrange_km;
  j["vertical_speed_ms"] = r.vertical_speed_ms();
  j["horizontal_speed_ms"] = r.horizontal_speed_ms();
  j["speed_ms"] = r.speed_ms();
  j["heat_load"] = r.integrals.heat_load;
  j["mean_heating_rate"] = mean(r.integrals.heat_load);
  j["mean_dynamic_pressure_pa"] = mean(r.integrals.dynamic_pressure_pa_s);
  j["mean_stagnation_temperature_k"] = mean(r.integrals.stagnation_temperature_k_s);
  j["final_mass_kg"] = r.mass_kg;
  j["propellant_used_kg"] = r.propellant_used_kg;
  j["ran_dry"] = r.ran_dry();
  j["burnout_time_s"] = r.ran_dry() ? nlohmann::json(r.burnout_time_s) : nullptr;
  j["peak_heating_rate"] = r.peaks.heating_rate;
  j["peak_dynamic_pressure_pa"] = r.peaks.dynamic_pressure_pa;
  j["peak_deceleration_g"] = r.peaks.aero_deceleration_g;
  j["descent_peak_heating_rate"] = r.peaks.descent_heating_rate;
  j["descent_peak_dynamic_pressure_pa"] = r.peaks.descent_dynamic_pressure_pa;
  j["peak_stagnation_temperature_k"] = r.peaks.stagnation_temperature_k;
  j["rhs_evaluations"] = r.rhs_evaluations;
  j["integrator_steps"] = r.steps;
  j["control_intervals"] = r.control_changes;
  j["wall_time_s"] = r.wall_time_s;
  j["units"] = {{"heating_rate", "sqrt(kg/m^3) (m/s)^3, the indicator sqrt(rho) v^3"},
                {"heat_load", "heating_rate integrated over time (x s)"},
                {"speeds", "m/s; vertical positive down"}};
  return j;
}

std::string Fixed(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

std::string FixedBeside(double v, double limit, int digits) {
  if (!std::isfinite(v) || !std::isfinite(limit) || v == limit) return Fixed(v, digits);
  for (; digits < 9; ++digits) {
    const double shown = std::stod(Fixed(v, digits));
    // the printed value must stand on v's side of the limit, not on it
    if (shown != limit && (shown < limit) == (v < limit)) break;
  }
  return Fixed(v, digits);
}

void PrintSummary(const std::string& label, const nlohmann::json& s) {
  std::cout << label << ": " << s["status"].get<std::string>();
  if (s["touchdown"].get<bool>()) {
    std::cout << " at t = " << Fixed(s["touchdown_time_s"].get<double>(), 3) << " s";
  } else {
    std::cout << " at t = " << Fixed(s["final_time_s"].get<double>(), 3) << " s, altitude "
              << Fixed(s["final_altitude_km"].get<double>(), 6) << " km";
  }
  std::cout << ", vertical " << Fixed(s["vertical_speed_ms"].get<double>(), 3)
            << " m/s (down), horizontal " << Fixed(s["horizontal_speed_ms"].get<double>(), 3)
            << " m/s, speed " << Fixed(s["speed_ms"].get<double>(), 3) << " m/s\n";
  std::cout << "  heat load " << std::setprecision(6) << s["heat_load"].get<double>()
            << ", mean heating rate " << s["mean_heating_rate"].get<double>()
            << ", peak heating rate " << s["peak_heating_rate"].get<double>() << ", mean q "
            << s["mean_dynamic_pressure_pa"].get<double>() << " Pa"
            << ", peak q " << s["peak_dynamic_pressure_pa"].get<double>() << " Pa\n";
  std::cout << "  " << s["integrator_steps"].get<long>() << " steps, "
            << s["rhs_evaluations"].get<long>() << " rhs evaluations, wall "
            << Fixed(1e3 * s["wall_time_s"].get<double>(), 3) << " ms\n";
  if (!s["message"].get<std::string>().empty()) {
    std::cout << "  message: " << s["message"].get<std::string>() << "\n";
  }
}

void WriteJson(const std::string& path, const nlohmann::json& json) {
  WriteTextAtomic(path, json.dump(2) + "\n");
}

std::string OutcomeTitle(const nlohmann::json& summary) {
  auto number = [&](const char* key) {
    return summary.contains(key) && summary[key].is_number() ? summary[key].get<double>()
                                                             : std::nan("");
  };
  const std::string status = summary.contains("status") && summary["status"].is_string()
                                 ? summary["status"].get<std::string>()
                                 : "unknown";
  if (status == "touchdown") {
    return "touchdown after " + Fixed(number("touchdown_time_s"), 0) + " s at " +
           Fixed(number("vertical_speed_ms"), 2) + " m/s down, " +
           Fixed(number("horizontal_speed_ms"), 2) + " m/s along";
  }
  std::string text = status;
  std::replace(text.begin(), text.end(), '_', ' ');
  return text + " at t = " + Fixed(number("final_time_s"), 0) + " s, " +
         Fixed(number("final_altitude_km"), 3) + " km up";
}

}  // namespace titanrl
