#include "sim/landing_site.h"

#include "util/error.h"

namespace titanrl {

void Validate(const LandingSite& site, const std::string& prefix) {
  Require(std::isfinite(site.downrange_km) && site.downrange_km >= 0.0 && site.downrange_km <= 1e5,
          prefix + ".downrange_km", site.downrange_km, "must be in [0, 1e5] km");
  Require(std::isfinite(site.tolerance_m) && site.tolerance_m > 0.0 && site.tolerance_m <= 1e7,
          prefix + ".tolerance_m", site.tolerance_m, "must be in (0, 1e7] m");
  Require(std::isfinite(site.plan_tolerance_m) && site.plan_tolerance_m > 0.0 &&
              site.plan_tolerance_m <= site.tolerance_m,
          prefix + ".plan_tolerance_m", site.plan_tolerance_m,
          "must be > 0 m and at most " + prefix + ".tolerance_m (" +
              std::to_string(site.tolerance_m) + ")");
}

}  // namespace titanrl
