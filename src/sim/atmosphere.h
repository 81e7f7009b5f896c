#pragma once
// Titan's atmosphere from tabulated profiles (chapter 15.3, Figure 15.3). Inside a table the
// log of density is interpolated linearly in altitude (the book's released code interpolates
// density linearly, selectable for parity); temperature and speed of sound are linear. Above
// the top node density continues exponentially with the scale height of the top interval and
// the other columns are held; below the lowest node the surface values hold. Never NaN.

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "sim/stress.h"

namespace titanrl {

/// Atmospheric state at one altitude, SI units.
struct AtmosphereSample {
  double density_kgm3 = 0.0;
  double temperature_k = 0.0;
  double speed_of_sound_ms = 0.0;
};

/// Altitude derivatives of the interpolant (per km), one-sided (upward) at table nodes.
struct AtmosphereSlopes {
  double density_kgm3_per_km = 0.0;
  double temperature_k_per_km = 0.0;
  double speed_of_sound_ms_per_km = 0.0;
};

/// How density is interpolated between table nodes.
enum class DensityInterpolation {
  kLogLinear,  ///< log(density) linear in altitude (exact on exponential profiles); default
  kLinear,     ///< density linear in altitude, as the book's released code
};

/// Parses "log" / "linear"; throws InputError naming `field` otherwise.
DensityInterpolation ParseDensityInterpolation(const std::string& text, const std::string& field);
std::string ToString(DensityInterpolation mode);

/// An immutable, validated atmosphere profile table.
class AtmosphereTable {
 public:
  /// Loads a CSV with columns altitude_km, density_kgm3, temperature_K, speed_of_sound_ms
  /// (other columns are ignored). Throws InputError on missing columns, non-numeric or
  /// non-finite values, non-positive density/temperature/speed of sound, or altitudes that
  /// are not strictly increasing.
  static AtmosphereTable FromCsv(const std::string& path, const std::string& name);

  /// Builds a table from columns; validates as FromCsv does (`name` is used in messages).
  AtmosphereTable(std::string name, std::vector<double> altitude_km,
                  std::vector<double> density_kgm3, std::vector<double> temperature_k,
                  std::vector<double> speed_of_sound_ms);

  const std::string& name() const { return name_; }
  std::size_t size() const { return altitude_km_.size(); }
  const std::vector<double>& altitude_km() const { return altitude_km_; }
  const std::vector<double>& density_kgm3() const { return density_kgm3_; }
  const std::vector<double>& temperature_k() const { return temperature_k_; }
  const std::vector<double>& speed_of_sound_ms() const { return speed_of_sound_ms_; }

  /// Index i of the interval [h_i, h_{i+1}) containing altitude_km, clamped to [0, n-2].
  /// `hint` is the previous answer (or any index); lookups near it cost O(1).
  std::size_t Locate(double altitude_km, std::size_t hint) const;

  /// Scale height of the top interval, used for extrapolation above the table.
  double top_scale_height_km() const { return top_scale_height_km_; }

 private:
  friend class Atmosphere;
  std::string name_;
  std::vector<double> altitude_km_, density_kgm3_, temperature_k_, speed_of_sound_ms_;
  std::vector<double> log_density_;        // ln(density) at the nodes
  std::vector<double> log_density_slope_;  // per interval, d ln(rho) / dh  (1/km)
  std::vector<double> density_slope_;      // per interval, d rho / dh
  std::vector<double> temperature_slope_;  // per interval
  std::vector<double> sound_slope_;        // per interval
  double top_scale_height_km_ = 0.0;
};

/// Loads a named table shipped in the project's data directory ("justus_braun_2007",
/// "yelle1997_min", "yelle1997_avg", "yelle1997_max") or, when `name_or_path` names an
/// existing file or ends in ".csv", that file.
AtmosphereTable LoadAtmosphereTable(const std::string& name_or_path);

/// Names of the tables shipped with the project.
std::vector<std::string> BuiltinAtmosphereTables();

/// Directory of the shipped data tables ($TITANRL_DATA_DIR, else the source tree's data/).
std::string DataDirectory();

/// A table plus the interpolation rule, a density scale factor (for dispersions) and an
/// optional altitude-varying perturbation: density = table x scale x exp(delta(h)).
class Atmosphere {
 public:
  Atmosphere(std::shared_ptr<const AtmosphereTable> table, DensityInterpolation mode,
             double density_scale = 1.0, DensityPerturbation perturbation = {});

  /// Density, temperature and speed of sound at altitude_km. `hint` (may be null) caches the
  /// table interval between calls so that a trajectory does no repeated searches.
  AtmosphereSample At(double altitude_km, std::size_t* hint = nullptr) const;

  /// The same, plus the altitude derivatives of the three columns (for exact Jacobians).
  AtmosphereSample At(double altitude_km, std::size_t* hint, AtmosphereSlopes* slopes) const;

  /// Density scale height H = -rho / (d rho / dh) of the interpolant at altitude_km (km).
  double ScaleHeightKm(double altitude_km) const;

  const AtmosphereTable& table() const { return *table_; }
  DensityInterpolation mode() const { return mode_; }
  double density_scale() const { return density_scale_; }
  const DensityPerturbation& perturbation() const { return perturbation_; }

 private:
  std::shared_ptr<const AtmosphereTable> table_;
  DensityInterpolation mode_;
  double density_scale_;
  DensityPerturbation perturbation_;
};

}  // namespace titanrl
