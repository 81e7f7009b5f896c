#include "app/demonstration_library.h"

#include <fstream>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "app/config.h"
#include "app/solution_file.h"
#include "app/toml_writer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/hash.h"

namespace titanrl {

namespace {

constexpr const char* kFormat = "titanrl demonstrations";
constexpr int kVersion = 1;

nlohmann::json CaseJson(const FlightCase& c) {
  return {{"atmosphere_table", c.atmosphere_table},
          {"density_scale", c.density_scale},
          {"mass_kg", c.mass_kg},
          {"cd0", c.cd0},
          {"initial_altitude_km", c.initial_altitude_km},
          {"along_track_scale", c.along_track_scale}};
}

nlohmann::json SolvedJson(const SolvedDemonstration& d) {
  return {{"case", CaseJson(d.flight_case)},
          {"status", d.status},
          {"iterations", d.iterations},
          {"cost", d.cost},
          {"touchdown",
           {{"time_s", d.touchdown_time_s},
            {"vertical_speed_ms", d.vertical_speed_ms},
            {"horizontal_speed_ms", d.horizontal_speed_ms}}},
          {"flare_altitude_m", d.flare_altitude_m},
          {"segments", SegmentsJson(d.segments)}};
}

// Reads what a library entry records; `field` names it in errors.
class EntryReader {
 public:
  EntryReader(const nlohmann::json& j, std::string field) : j_(j), field_(std::move(field)) {
    Require(j_.is_object(), field_, j_.dump().substr(0, 80), "must be an object");
  }
  const nlohmann::json& At(const std::string& key) const {
    Require(j_.contains(key), field_ + "." + key, "(missing)", "is required");
    return j_[key];
  }
  double Number(const std::string& key, double min, double max) const {
    const nlohmann::json& v = At(key);
    Require(v.is_number() && std::isfinite(v.get<double>()), field_ + "." + key,
            v.dump().substr(0, 80), "must be a finite number");
    const double x = v.get<double>();
    Require(x >= min && x <= max, field_ + "." + key, x,
            "must be in [" + FieldValue(min) + ", " + FieldValue(max) + "]");
    return x;
  }
  std::string String(const std::string& key) const {
    const nlohmann::json& v = At(key);
    Require(v.is_string(), field_ + "." + key, v.dump().substr(0, 80), "must be a string");
    return v.get<std::string>();
  }
  const std::string& field() const { return field_; }

 private:
  static std::string FieldValue(double x) {
    std::ostringstream out;
    out << x;
    return out.str();
  }
  const nlohmann::json& j_;
  std::string field_;
};

FlightCase ReadCase(const nlohmann::json& j, const std::string& field, const Config& config) {
  const EntryReader r(j, field);
  FlightCase c;
  c.atmosphere_table = r.String("atmosphere_table");
  const std::vector<std::string>& tables = config.evaluation.dispersions.atmosphere_tables;
  const bool nominal_table = c.atmosphere_table == config.atmosphere.table;
  Require(
      nominal_table || std::find(tables.begin(), tables.end(), c.atmosphere_table) != tables.end(),
      field + ".atmosphere_table", c.atmosphere_table,
      "must be the config's atmosphere.table or one of evaluation.atmosphere_tables");
  c.density_scale = r.Number("density_scale", 1e-6, 1e6);
  c.mass_kg = r.Number("mass_kg", 1e-6, 1e12);
  c.cd0 = r.Number("cd0", 1e-9, 1e3);
  c.initial_altitude_km = r.Number("initial_altitude_km", 1e-6, 1e5);
  c.along_track_scale = r.Number("along_track_scale", 1e-6, 10.0);
  return c;
}

SolvedDemonstration ReadSolved(const nlohmann::json& j, const std::string& field,
                               const Config& config) {
  const EntryReader r(j, field);
  SolvedDemonstration d;
  d.flight_case = ReadCase(r.At("case"), field + ".case", config);
  d.status = r.String("status");
  d.iterations = static_cast<long>(r.Number("iterations", 0.0, 1e9));
  d.cost = r.Number("cost", -1e300, 1e300);
  const EntryReader touchdown(r.At("touchdown"), field + ".touchdown");
  d.touchdown_time_s = touchdown.Number("time_s", 0.0, 1e9);
  d.vertical_speed_ms = touchdown.Number("vertical_speed_ms", -1e6, 1e6);
  d.horizontal_speed_ms = touchdown.Number("horizontal_speed_ms", -1e6, 1e6);
  d.flare_altitude_m = r.Number("flare_altitude_m", -1e9, 1e9);
  const nlohmann::json& segments = r.At("segments");
  Require(segments.is_array() && !segments.empty() && segments.size() <= 100000,
          field + ".segments", "(" + std::to_string(segments.size()) + " entries)",
          "must be an array of 1 to 100000 segments");
  d.segments = SolutionSegments(j, field);
  return d;
}

}  // namespace

std::string DemonstrationKey(const Config& config) {
  // what the solves read, section by section (other sections' keys may come and go freely)
  Config c = config;  // Serialize visits mutable fields
  std::string text;
  const auto section = [&](const char* name, auto* options) {
    TomlWriter writer(name);
    options->Serialize(writer);
    text += writer.Text();
  };
  section("planet", &c.planet);
  section("atmosphere", &c.atmosphere);
  section("vehicle", &c.vehicle);
  DispersionOptions& d = c.evaluation.dispersions;
  TrainingOptions& t = c.training;
  TomlWriter keys("demonstrations");
  keys("atmosphere_tables", &d.atmosphere_tables);
  keys("density_scale_min", &d.density_scale_min);
  keys("density_scale_max", &d.density_scale_max);
  keys("mass_spread", &d.mass_spread);
  keys("cd0_spread", &d.cd0_spread);
  keys("initial_altitude_spread_km", &d.initial_altitude_spread_km);
  keys("along_track_speed_spread", &d.along_track_speed_spread);
  keys("initial_altitude_km", &c.environment.initial_altitude_km);
  keys("demonstration_cases", &t.demonstration_cases);
  keys("demonstration_max_iterations", &t.demonstration_max_iterations);
  keys("demonstration_touchdown_margin_ms", &t.demonstration_touchdown_margin_ms);
  keys("demonstration_keep_feasible", &t.demonstration_keep_feasible);
  text += keys.Text();
  if (!t.demonstrations.empty()) {
    text += "\nfirst_demonstration = " +
            Hex(Fnv1a(ReadTextFile(t.demonstrations.front(), "training.demonstrations")));
  }
  return Hex(Fnv1a(text));
}

SolvedDemonstration SolvedDemonstrationOf(const FlightCase& flight_case,
                                          const OptimalControlResult& r) {
  SolvedDemonstration d;
  d.flight_case = flight_case;
  d.status = ToString(r.status);
  d.iterations = r.iterations;
  d.cost = r.cost;
  d.touchdown_time_s = r.touchdown_time_s;
  d.vertical_speed_ms = r.vertical_speed_ms;
  d.horizontal_speed_ms = r.horizontal_speed_ms;
  d.segments = r.segments;
  d.flare_altitude_m = r.flare_altitude_m;
  return d;
}

bool IsDemonstrationLibraryFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  return j.is_object() && j.contains("format") && j["format"] == kFormat;
}

void RequireDemonstrationLibraryOutput(const std::string& path, const std::string& flag) {
  RequireReplaceableFile(path, flag, "a demonstration library", IsDemonstrationLibraryFile);
}

void WriteDemonstrationLibrary(const std::string& path, const std::string& flag,
                               const DemonstrationLibrary& library, const Config& config) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["key"] = library.key;
  j["seed"] = library.seed;
  j["config_source"] = config.source;
  j["first_demonstration"] = library.first ? SolvedJson(*library.first) : nlohmann::json(nullptr);
  j["cases"] = nlohmann::json::array();
  for (const SolvedDemonstration& d : library.cases) j["cases"].push_back(SolvedJson(d));
  j["left_out"] = library.left_out;
  WriteOutputFile(path, flag, "a demonstration library", IsDemonstrationLibraryFile,
                  [&](std::ostream& out) { out << j.dump(1) << "\n"; });
}

DemonstrationLibrary ReadDemonstrationLibrary(const std::string& path, const Config& config) {
  const std::string flag = "training.demonstration_library";
  nlohmann::json j = ReadJsonFile(path, flag);
  Require(j.is_object() && j.contains("format") && j["format"].is_string() &&
              j["format"].get<std::string>() == kFormat,
          flag, path,
          std::string("is not a demonstration library (format \"") + kFormat +
              "\", written by titanrl train --write-demonstrations)");
  const EntryReader r(j, flag + " " + path);
  Require(r.At("version") == kVersion, r.field() + ".version", r.At("version").dump(),
          "must be " + std::to_string(kVersion));
  DemonstrationLibrary library;
  library.key = r.String("key");
  const std::string expected = DemonstrationKey(config);
  Require(library.key == expected, r.field() + ".key", library.key,
          "must be this config's demonstration key " + expected +
              " (it was solved for other models, dispersions, first demonstration or "
              "training.demonstration_* solve keys): write it again with titanrl train --config " +
              config.source + " --write-demonstrations " + path);
  library.seed = static_cast<std::uint64_t>(r.Number("seed", 0.0, 9.007199254740992e15));
  if (!r.At("first_demonstration").is_null()) {
    library.first =
        ReadSolved(j["first_demonstration"], r.field() + ".first_demonstration", config);
  }
  const nlohmann::json& cases = r.At("cases");
  Require(cases.is_array() && cases.size() <= 1000, r.field() + ".cases",
          cases.dump().substr(0, 80), "must be an array of at most 1000 cases");
  for (std::size_t k = 0; k < cases.size(); ++k) {
    library.cases.push_back(
        ReadSolved(cases[k], r.field() + ".cases[" + std::to_string(k) + "]", config));
  }
  library.left_out = static_cast<long>(r.Number("left_out", 0.0, 1000.0));
  Require(static_cast<long>(library.cases.size()) + library.left_out ==
              config.training.demonstration_cases,
          r.field() + ".cases", library.cases.size(),
          "with left_out (" + std::to_string(library.left_out) +
              ") must make training.demonstration_cases (" +
              std::to_string(config.training.demonstration_cases) + ")");
  return library;
}

}  // namespace titanrl
