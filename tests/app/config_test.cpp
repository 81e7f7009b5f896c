#include "app/config.h"

#include <gtest/gtest.h>

#include <functional>

#include "../test_util.h"
#include "app/demonstration_library.h"
#include "util/error.h"

namespace titanrl {
namespace {

std::string ErrorOf(const std::string& toml) {
  try {
    ParseConfig(toml, "test.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ConfigTest, DefaultsValidateAndEqualDefaultToml) {
  Config defaults;
  EXPECT_NO_THROW(Validate(defaults));
  Config file = LoadConfig(testing::SourcePath("configs/default.toml"));
  file.source = defaults.source;
  EXPECT_EQ(ToToml(file), ToToml(defaults));
}

TEST(ConfigTest, BookConfigReproducesTheReleasedCode) {
  const Config book = LoadConfig(testing::SourcePath("configs/book.toml"));
  EXPECT_DOUBLE_EQ(book.planet.mu_km3_s2, 9142.117);
  EXPECT_EQ(book.atmosphere.density_interpolation, DensityInterpolation::kLinear);
  EXPECT_EQ(book.vehicle.thrust_direction, ThrustDirection::kBookCode);
  EXPECT_NO_THROW(BuildFlightModel(book.planet, book.atmosphere, book.vehicle));
}

TEST(ConfigTest, BookLandingMatchesTheReleasedCodesRun) {
  // docs/book_parity.md: the released Landing script touches down after about 906 s at about
  // 99 m/s down and 11 m/s along
  const Config book = LoadConfig(testing::SourcePath("configs/book.toml"));
  const auto model = BuildFlightModel(book.planet, book.atmosphere, book.vehicle);
  Simulator sim(model, book.integrator);
  const RunResult r = Fly(sim, 0.0, CircularOrbit(*model, 100.0), MakeConstantLaw({}), 1e5);
  ASSERT_EQ(r.status, SimStatus::kTouchdown);
  EXPECT_NEAR(r.t_s, 906.0, 1.0);
  EXPECT_NEAR(r.vertical_speed_ms(), 99.0, 1.0);
  EXPECT_NEAR(r.horizontal_speed_ms(), 11.0, 0.5);
}

TEST(ConfigTest, RoundTripThroughToml) {
  Config c;
  c.vehicle.mass_kg = 1234.5;
  c.integrator.method = IntegratorMethod::kBdf;
  const Config back = ParseConfig(ToToml(c), "roundtrip");
  EXPECT_EQ(back.vehicle.mass_kg, 1234.5);
  EXPECT_EQ(back.integrator.method, IntegratorMethod::kBdf);
}

TEST(ConfigTest, ErrorsNameKeyValueAndRule) {
  EXPECT_EQ(ErrorOf("[vehicle]\nmass_kg = -5.0\n"), "vehicle.mass_kg = -5: must be in (0, 1e7] kg");
  // the propellant: none below zero, never all of the vehicle, a positive specific impulse
  EXPECT_EQ(ErrorOf("[vehicle]\npropellant_kg = -1.0\n"),
            "vehicle.propellant_kg = -1: must be finite, >= 0 and below vehicle.mass_kg (the mass "
            "at the start, propellant included)");
  EXPECT_EQ(
      ErrorOf("[vehicle]\nmass_kg = 500.0\npropellant_kg = 500.0\n")
          .rfind("vehicle.propellant_kg = 500: must be finite, >= 0 and below vehicle.mass_kg", 0),
      0u);
  EXPECT_EQ(ErrorOf("[vehicle]\nisp_s = 0.0\n"), "vehicle.isp_s = 0: must be in (0, 1e4] s");
  EXPECT_EQ(ErrorOf("[vehicle]\nisp_s = -230.0\n"), "vehicle.isp_s = -230: must be in (0, 1e4] s");
  EXPECT_EQ(ErrorOf("[vehicle]\nconstant_mass = 1\n"),
            "vehicle.constant_mass = 1: must be true or false");
  EXPECT_EQ(ErrorOf("[vehicle]\nmas_kg = 5.0\n"), "vehicle.mas_kg = 5.0: unknown key");
  EXPECT_EQ(ErrorOf("[vehicel]\nmass_kg = 5.0\n").rfind("vehicel = ", 0), 0u);
  EXPECT_NE(ErrorOf("[simulation]\nalpha_deg = 95.0\n")
                .find("simulation.alpha_deg = 95: must be in [-90, 90] deg"),
            std::string::npos);
  EXPECT_EQ(ErrorOf("[simulation]\nt_end_s = 0\n"),
            "simulation.t_end_s = 0: must be finite and > 0");
  EXPECT_EQ(ErrorOf("[vehicle]\nmass_kg = \"heavy\"\n"),
            "vehicle.mass_kg = \"heavy\": must be a number");
  EXPECT_EQ(ErrorOf("[atmosphere]\ndensity_interpolation = \"cubic\"\n"),
            "atmosphere.density_interpolation = \"cubic\": must be \"log\" or \"linear\"");
  EXPECT_EQ(ErrorOf("[integrator]\nrtol = 2.0\n"), "integrator.rtol = 2: must be in (0, 1)");
  EXPECT_EQ(ErrorOf("[integrator]\nmax_steps = 1.5\n"),
            "integrator.max_steps = 1.5: must be an integer");
  EXPECT_NE(ErrorOf("[vehicle\nmass = 1").find("TOML syntax error"), std::string::npos);
  EXPECT_NE(ErrorOf("[vehicle.hypersonic]\nenabled = 1\n").find("must be true or false"),
            std::string::npos);
}

// Strings that TOML must escape survive the effective config written back (the same text goes
// into solution.json, policy metadata and checkpoints).
TEST(ConfigTest, StringsWithQuotesBackslashesAndControlCharactersRoundTrip) {
  Config c;
  c.atmosphere.table = "dir \"quoted\"\\back\\slash\ttab";
  c.training.demonstrations = {"a\"b.json", "c\\d\ne.json"};
  c.source = "odd\nsource";
  const Config back = ParseConfig(ToToml(c), "roundtrip");
  EXPECT_EQ(back.atmosphere.table, c.atmosphere.table);
  EXPECT_EQ(back.training.demonstrations, c.training.demonstrations);
}

// Hostile structure is refused before parsing or reported briefly: a header nested thousands
// of levels deep (the parser recurses per level), a huge file, an unknown key holding a table.
TEST(ConfigTest, DeepNestingHugeFilesAndTableValuedUnknownKeysGiveOneLine) {
  std::string header = "[a";
  for (int i = 0; i < 30000; ++i) header += ".a";
  EXPECT_NE(ErrorOf(header + "]\n").find("nesting depth = 30001"), std::string::npos);
  EXPECT_NE(ErrorOf("x = " + std::string(5000, '[') + std::string(5000, ']') + "\n")
                .find("nesting depth"),
            std::string::npos);
  EXPECT_NE(ErrorOf("# " + std::string(2 << 20, 'x') + "\n").find("size"), std::string::npos);
  // brackets inside strings and comments do not count
  EXPECT_EQ(ErrorOf("[atmosphere]\ntable = \"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[\" # "
                    "{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{{\n")
                .find("nesting"),
            std::string::npos);
  std::string wide = "[vehicle.extra]\n";
  for (int i = 0; i < 20000; ++i)
    wide += "k" + std::to_string(i) + " = " + std::to_string(i) + "\n";
  const std::string error = ErrorOf(wide);
  EXPECT_EQ(error, "vehicle.extra = (a table): unknown key");
}

// A demonstration library's key follows what its solves read (the flight model, the
// dispersions, the start, the demonstration solve keys) and nothing else, so that keys added
// to other sections leave shipped libraries valid.
TEST(ConfigTest, DemonstrationKeyFollowsOnlyWhatTheSolvesRead) {
  const Config base;
  const std::string key = DemonstrationKey(base);
  Config other = base;
  other.ddpg.actor_lr *= 2.0;
  other.guidance.max_replan_s = 0.1;
  other.training.seed = 9;
  other.training.behaviour_cloning_weight = 1.0;
  other.optimal_control.segments += 1;  // the solves read the first demonstration's own
  EXPECT_EQ(DemonstrationKey(other), key);
  const std::vector<std::function<void(Config&)>> changes = {
      [](Config& c) { c.vehicle.mass_kg += 1.0; },
      [](Config& c) { c.planet.radius_km += 1.0; },
      [](Config& c) { c.evaluation.dispersions.cd0_spread = 0.2; },
      [](Config& c) { c.evaluation.dispersions.atmosphere_tables.pop_back(); },
      [](Config& c) { c.environment.initial_altitude_km = 250.0; },
      [](Config& c) { c.training.demonstration_cases += 1; },
      [](Config& c) { c.training.demonstration_touchdown_margin_ms = 0.1; },
      [](Config& c) {
        c.training.demonstration_keep_feasible = !c.training.demonstration_keep_feasible;
      },
  };
  for (std::size_t i = 0; i < changes.size(); ++i) {
    Config changed = base;
    changes[i](changed);
    EXPECT_NE(DemonstrationKey(changed), key) << "change " << i;
  }
}

TEST(ConfigTest, MissingFile) {
  try {
    LoadConfig("/nonexistent/config.toml");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()),
              "--config = /nonexistent/config.toml: file does not exist or is not a regular file");
  }
}

}  // namespace
}  // namespace titanrl
