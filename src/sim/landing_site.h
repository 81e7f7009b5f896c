#pragma once
// A landing site on the ground track: the downrange distance (km along the surface from the
// start) at which the mission wants to touch down, and the tolerance within which a touchdown
// counts as on target. Off by default: every contender then lands wherever its heat-optimal
// descent takes it and nothing is judged by its miss.

#include <cmath>
#include <string>

#include "sim/units.h"

namespace titanrl {

/// The [target] section.
struct LandingSite {
  bool enabled = false;
  double downrange_km = 0.0;   ///< the site, km along the ground track from the start
  double tolerance_m = 250.0;  ///< a touchdown within this distance of the site is on target
  /// The optimal landing's and the re-plans' terminal constraint: the planned touchdown within
  /// this distance of the site (tighter than tolerance_m: a plan flown by a closed loop or
  /// under dispersions lands off its planned point)
  double plan_tolerance_m = 10.0;

  /// The signed miss (m) of a touchdown at `downrange_km`: positive beyond the site.
  double MissM(double touchdown_downrange_km) const {
    return kMetersPerKm * (touchdown_downrange_km - downrange_km);
  }
  bool OnTarget(double touchdown_downrange_km) const {
    return std::fabs(MissM(touchdown_downrange_km)) <= tolerance_m;
  }

  /// The section's config keys, one list for reading and writing them (app/config.cpp).
  template <class Archive>
  void Serialize(Archive& a) {
    a("enabled", &enabled);
    a("downrange_km", &downrange_km);
    a("tolerance_m", &tolerance_m);
    a("plan_tolerance_m", &plan_tolerance_m);
  }
};
/// Throws InputError naming the field: a finite site >= 0 km and below 1e5 km, a finite
/// tolerance > 0 m (`prefix` names the section or flag in messages).
void Validate(const LandingSite& site, const std::string& prefix = "target");

}  // namespace titanrl
