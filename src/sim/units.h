#pragma once
// Unit conversions used across the layers. The state is in km and km/s (docs/model.md); options,
// outputs and limits are in m, m/s and degrees.

namespace titanrl {

/// Radians per degree and degrees per radian: angle_rad = angle_deg * kDegToRad,
/// angle_deg = angle_rad * kRadToDeg (or angle_rad = angle_deg / kRadToDeg).
inline constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
inline constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

/// Metres per kilometre: x_m = x_km * kMetersPerKm.
inline constexpr double kMetersPerKm = 1000.0;

}  // namespace titanrl
