#pragma once
// Scales of the landing problem's decision variables, shared by its layout and its evaluation.

namespace titanrl {

/// Scales of the node states of multiple shooting: h / 100 km, ur / 0.1 km/s, ut / 1 km/s.
inline constexpr double kNodeScale[3] = {100.0, 0.1, 1.0};
/// The horizon scale is in the decision vector as its percent change (x = 100 (scale - 1)).
inline constexpr double kPercent = 100.0;

}  // namespace titanrl
