#include "sim/atmosphere.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "util/enum_table.h"
#include "util/error.h"
#include "util/files.h"
#include "util/parse.h"

namespace titanrl {

namespace {
const EnumTable<DensityInterpolation> kDensityInterpolations = {
    {"log", DensityInterpolation::kLogLinear}, {"linear", DensityInterpolation::kLinear}};
}  // namespace

DensityInterpolation ParseDensityInterpolation(const std::string& text, const std::string& field) {
  return ParseEnum(text, field, kDensityInterpolations);
}

std::string ToString(DensityInterpolation mode) { return EnumName(mode, kDensityInterpolations); }

namespace {

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) {
    // trim whitespace and a trailing carriage return
    const auto begin = field.find_first_not_of(" \t\r");
    const auto end = field.find_last_not_of(" \t\r");
    fields.push_back(begin == std::string::npos ? "" : field.substr(begin, end - begin + 1));
  }
  if (!line.empty() && line.back() == ',') fields.push_back("");
  return fields;
}

}  // namespace

AtmosphereTable AtmosphereTable::FromCsv(const std::string& path, const std::string& name) {
  const std::string text = ReadTextFile(path, "atmosphere table " + name);
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line)) {
    throw InputError(FieldMessage("atmosphere table " + path, "(empty file)",
                                  "needs a header row and at least two data rows"));
  }
  const std::vector<std::string> header = SplitCsvLine(line);
  auto column = [&](const std::string& wanted) {
    const auto it = std::find(header.begin(), header.end(), wanted);
    if (it == header.end()) {
      throw InputError(FieldMessage("atmosphere table " + path + " header", line,
                                    "needs a column named " + wanted));
    }
    return static_cast<std::size_t>(it - header.begin());
  };
  const std::size_t c_alt = column("altitude_km"), c_rho = column("density_kgm3"),
                    c_t = column("temperature_K"), c_a = column("speed_of_sound_ms");
  std::vector<double> alt, rho, temp, sound;
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank line
    const std::vector<std::string> fields = SplitCsvLine(line);
    if (fields.size() != header.size()) {
      throw InputError(FieldMessage(path + ":" + std::to_string(line_number), line,
                                    "has " + std::to_string(fields.size()) +
                                        " fields, header has " + std::to_string(header.size())));
    }
    const std::string where = path + ":" + std::to_string(line_number) + " ";
    alt.push_back(ParseNumberCell(fields[c_alt], where + "altitude_km"));
    rho.push_back(ParseNumberCell(fields[c_rho], where + "density_kgm3"));
    temp.push_back(ParseNumberCell(fields[c_t], where + "temperature_K"));
    sound.push_back(ParseNumberCell(fields[c_a], where + "speed_of_sound_ms"));
  }
  return AtmosphereTable(name.empty() ? path : name, std::move(alt), std::move(rho),
                         std::move(temp), std::move(sound));
}

AtmosphereTable::AtmosphereTable(std::string name, std::vector<double> altitude_km,
                                 std::vector<double> density_kgm3,
                                 std::vector<double> temperature_k,
                                 std::vector<double> speed_of_sound_ms)
    : name_(std::move(name)),
      altitude_km_(std::move(altitude_km)),
      density_kgm3_(std::move(density_kgm3)),
      temperature_k_(std::move(temperature_k)),
      speed_of_sound_ms_(std::move(speed_of_sound_ms)) {
  const std::size_t n = altitude_km_.size();
  const std::string prefix = "atmosphere table " + name_;
  Require(n >= 2, prefix + " rows", n, "needs at least two rows");
  Require(density_kgm3_.size() == n && temperature_k_.size() == n && speed_of_sound_ms_.size() == n,
          prefix + " columns", n, "all columns need the same number of rows");
  for (std::size_t i = 0; i < n; ++i) {
    const std::string row = prefix + " row " + std::to_string(i + 1) + " ";
    Require(std::isfinite(altitude_km_[i]), row + "altitude_km", altitude_km_[i], "must be finite");
    Require(std::isfinite(density_kgm3_[i]) && density_kgm3_[i] > 0.0, row + "density_kgm3",
            density_kgm3_[i], "must be finite and > 0");
    Require(std::isfinite(temperature_k_[i]) && temperature_k_[i] > 0.0, row + "temperature_K",
            temperature_k_[i], "must be finite and > 0");
    Require(std::isfinite(speed_of_sound_ms_[i]) && speed_of_sound_ms_[i] > 0.0,
            row + "speed_of_sound_ms", speed_of_sound_ms_[i], "must be finite and > 0");
    if (i > 0) {
      Require(altitude_km_[i] > altitude_km_[i - 1], row + "altitude_km", altitude_km_[i],
              "altitudes must be strictly increasing (previous row " +
                  std::to_string(altitude_km_[i - 1]) + ")");
    }
  }
  // precompute per-interval slopes so that a lookup is one multiply-add per column
  log_density_.resize(n);
  for (std::size_t i = 0; i < n; ++i) log_density_[i] = std::log(density_kgm3_[i]);
  log_density_slope_.resize(n - 1);
  density_slope_.resize(n - 1);
  temperature_slope_.resize(n - 1);
  sound_slope_.resize(n - 1);
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double dh = altitude_km_[i + 1] - altitude_km_[i];
    log_density_slope_[i] = (log_density_[i + 1] - log_density_[i]) / dh;
    density_slope_[i] = (density_kgm3_[i + 1] - density_kgm3_[i]) / dh;
    temperature_slope_[i] = (temperature_k_[i + 1] - temperature_k_[i]) / dh;
    sound_slope_[i] = (speed_of_sound_ms_[i + 1] - speed_of_sound_ms_[i]) / dh;
  }
  const double top_ratio = density_kgm3_[n - 2] / density_kgm3_[n - 1];
  Require(top_ratio > 1.0, prefix + " top density", density_kgm3_[n - 1],
          "density must decrease over the top interval (needed for extrapolation)");
  top_scale_height_km_ = (altitude_km_[n - 1] - altitude_km_[n - 2]) / std::log(top_ratio);
}

std::size_t AtmosphereTable::Locate(double altitude_km, std::size_t hint) const {
  const std::size_t last = altitude_km_.size() - 2;
  if (hint > last) hint = last;
  const double* h = altitude_km_.data();
  // the common case: same interval or a neighbour of the previous call
  if (altitude_km >= h[hint] && altitude_km < h[hint + 1]) return hint;
  if (hint > 0 && altitude_km >= h[hint - 1] && altitude_km < h[hint]) return hint - 1;
  if (hint < last && altitude_km >= h[hint + 1] && altitude_km < h[hint + 2]) return hint + 1;
  if (altitude_km < h[0]) return 0;
  if (altitude_km >= h[last + 1]) return last;
  const auto it = std::upper_bound(altitude_km_.begin(), altitude_km_.end(), altitude_km);
  return static_cast<std::size_t>(it - altitude_km_.begin()) - 1;
}

std::string DataDirectory() {
  if (const char* env = std::getenv("TITANRL_DATA_DIR"); env != nullptr && *env != '\0') return env;
  return ShippedRoot() + "/data";
}

std::vector<std::string> BuiltinAtmosphereTables() {
  return {"justus_braun_2007", "yelle1997_min", "yelle1997_avg", "yelle1997_max"};
}

AtmosphereTable LoadAtmosphereTable(const std::string& name_or_path) {
  const auto builtin = BuiltinAtmosphereTables();
  if (std::find(builtin.begin(), builtin.end(), name_or_path) != builtin.end()) {
    return AtmosphereTable::FromCsv(DataDirectory() + "/titan_atmosphere_" + name_or_path + ".csv",
                                    name_or_path);
  }
  RequirePathText(name_or_path, "atmosphere.table");
  std::error_code ec;
  const bool looks_like_file =
      name_or_path.find('/') != std::string::npos ||
      (name_or_path.size() > 4 && name_or_path.compare(name_or_path.size() - 4, 4, ".csv") == 0) ||
      std::filesystem::exists(name_or_path, ec);
  if (!looks_like_file) {
    std::string names;
    for (const auto& n : builtin) names += (names.empty() ? "" : ", ") + n;
    throw InputError(FieldMessage("atmosphere.table", "\"" + name_or_path + "\"",
                                  "must be one of " + names + " or a path to a CSV file"));
  }
  return AtmosphereTable::FromCsv(name_or_path, name_or_path);
}

Atmosphere::Atmosphere(std::shared_ptr<const AtmosphereTable> table, DensityInterpolation mode,
                       double density_scale, DensityPerturbation perturbation)
    : table_(std::move(table)),
      mode_(mode),
      density_scale_(density_scale),
      perturbation_(perturbation) {
  Require(std::isfinite(density_scale) && density_scale > 0.0, "atmosphere.density_scale",
          density_scale, "must be finite and > 0");
}

AtmosphereSample Atmosphere::At(double altitude_km, std::size_t* hint) const {
  return At(altitude_km, hint, nullptr);
}

AtmosphereSample Atmosphere::At(double altitude_km, std::size_t* hint,
                                AtmosphereSlopes* slopes) const {
  const AtmosphereTable& t = *table_;
  const std::size_t n = t.altitude_km_.size();
  AtmosphereSample s;
  AtmosphereSlopes d;                        // zero below the table
  if (!(altitude_km > t.altitude_km_[0])) {  // below the table (or NaN input): surface values
    s.density_kgm3 = t.density_kgm3_[0];
    s.temperature_k = t.temperature_k_[0];
    s.speed_of_sound_ms = t.speed_of_sound_ms_[0];
  } else if (altitude_km >= t.altitude_km_[n - 1]) {  // above: exponential density, held T, a
    s.density_kgm3 = t.density_kgm3_[n - 1] *
                     std::exp(-(altitude_km - t.altitude_km_[n - 1]) / t.top_scale_height_km_);
    s.temperature_k = t.temperature_k_[n - 1];
    s.speed_of_sound_ms = t.speed_of_sound_ms_[n - 1];
    d.density_kgm3_per_km = -s.density_kgm3 / t.top_scale_height_km_;
  } else {
    const std::size_t i = t.Locate(altitude_km, hint != nullptr ? *hint : 0);
    if (hint != nullptr) *hint = i;
    const double dh = altitude_km - t.altitude_km_[i];
    if (mode_ == DensityInterpolation::kLogLinear) {
      s.density_kgm3 = std::exp(t.log_density_[i] + t.log_density_slope_[i] * dh);
      d.density_kgm3_per_km = s.density_kgm3 * t.log_density_slope_[i];
    } else {
      s.density_kgm3 = t.density_kgm3_[i] + t.density_slope_[i] * dh;
      d.density_kgm3_per_km = t.density_slope_[i];
    }
    s.temperature_k = t.temperature_k_[i] + t.temperature_slope_[i] * dh;
    s.speed_of_sound_ms = t.speed_of_sound_ms_[i] + t.sound_slope_[i] * dh;
    d.temperature_k_per_km = t.temperature_slope_[i];
    d.speed_of_sound_ms_per_km = t.sound_slope_[i];
  }
  s.density_kgm3 *= density_scale_;
  if (slopes != nullptr) d.density_kgm3_per_km *= density_scale_;
  if (perturbation_.active()) {
    // d/dh [rho e^delta] = e^delta (rho' + rho delta')
    double delta_slope = 0.0;
    const double factor = std::exp(perturbation_.Delta(altitude_km, &delta_slope));
    d.density_kgm3_per_km = factor * (d.density_kgm3_per_km + s.density_kgm3 * delta_slope);
    s.density_kgm3 *= factor;
  }
  if (slopes != nullptr) *slopes = d;
  return s;
}

double Atmosphere::ScaleHeightKm(double altitude_km) const {
  const AtmosphereTable& t = *table_;
  const std::size_t n = t.altitude_km_.size();
  if (altitude_km >= t.altitude_km_[n - 1]) return t.top_scale_height_km_;
  const double h = std::max(altitude_km, t.altitude_km_[0]);
  const std::size_t i = t.Locate(h, 0);
  if (mode_ == DensityInterpolation::kLogLinear) return -1.0 / t.log_density_slope_[i];
  const double rho = t.density_kgm3_[i] + t.density_slope_[i] * (h - t.altitude_km_[i]);
  return -rho / t.density_slope_[i];
}

}  // namespace titanrl
