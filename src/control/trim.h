#pragma once
// Level-flight equilibrium (chapter 15.5): constant altitude, zero radial speed, zero
// acceleration. Two equations in three unknowns (alpha, speed, thrust), so by default alpha
// is fixed at the maximum lift-to-drag point cL = sqrt(cD0 / k) (equation 15.11) and speed
// and thrust are solved exactly; the book's Nelder-Mead search over [thrust, speed, alpha]
// from [400 N, 0.06 km/s, 0] is available through NLopt for parity.

#include <string>

#include "sim/flight_model.h"

namespace titanrl {

enum class TrimMethod { kMaxLiftToDrag, kNelderMead };
TrimMethod ParseTrimMethod(const std::string& text, const std::string& field);
std::string ToString(TrimMethod method);

struct TrimResult {
  double altitude_km = 0.0;
  double alpha_rad = 0.0;
  double speed_ms = 0.0;
  double thrust_n = 0.0;
  double residual_ms2 = 0.0;  ///< |(ur_dot, ut_dot)| at the trim, m/s^2
  long evaluations = 0;       ///< model evaluations of the search
  bool converged = false;
  std::string message;
};

/// Solves level flight at altitude_km.
TrimResult TrimLevelFlight(const FlightModel& model, double altitude_km, TrimMethod method);

/// Acceleration residual |(ur_dot, ut_dot)| in m/s^2 of level flight at the given values.
double LevelFlightResidualMs2(const FlightModel& model, double altitude_km, double speed_ms,
                              double alpha_rad, double thrust_n);

}  // namespace titanrl
