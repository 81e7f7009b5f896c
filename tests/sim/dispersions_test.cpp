#include "sim/dispersions.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "util/error.h"

namespace titanrl {
namespace {

FlightCase Nominal() {
  FlightCase c;
  c.atmosphere_table = "justus_braun_2007";
  c.mass_kg = 2000.0;
  c.cd0 = 0.006;
  c.initial_altitude_km = 300.0;
  return c;
}

std::vector<FlightCase> Draw(std::uint64_t seed, CaseStream stream, int n) {
  const DispersionOptions options;
  std::mt19937_64 rng = CaseRng(seed, stream);
  std::vector<FlightCase> out;
  for (int k = 0; k < n; ++k) out.push_back(DrawCase(options, Nominal(), rng));
  return out;
}

TEST(DispersionsTest, CasesLieInTheirRangesAndRepeatWithTheSeed) {
  const std::vector<FlightCase> a = Draw(7, CaseStream::kEvaluation, 300),
                                b = Draw(7, CaseStream::kEvaluation, 300);
  std::set<std::string> tables;
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].atmosphere_table, b[k].atmosphere_table);
    EXPECT_EQ(a[k].density_scale, b[k].density_scale);
    EXPECT_EQ(a[k].mass_kg, b[k].mass_kg);
    EXPECT_EQ(a[k].cd0, b[k].cd0);
    EXPECT_EQ(a[k].initial_altitude_km, b[k].initial_altitude_km);
    EXPECT_EQ(a[k].along_track_scale, b[k].along_track_scale);
    tables.insert(a[k].atmosphere_table);
    EXPECT_GE(a[k].density_scale, 0.9);
    EXPECT_LE(a[k].density_scale, 1.1);
    EXPECT_LE(std::fabs(a[k].mass_kg / 2000.0 - 1.0), 0.05);
    EXPECT_LE(std::fabs(a[k].cd0 / 0.006 - 1.0), 0.1);
    EXPECT_LE(std::fabs(a[k].initial_altitude_km - 300.0), 5.0);
    EXPECT_LE(std::fabs(a[k].along_track_scale - 1.0), 0.001);
  }
  EXPECT_EQ(tables, (std::set<std::string>{"yelle1997_min", "yelle1997_avg", "yelle1997_max"}));
}

// The evaluation stream is mt19937_64(seed), drawn in this order: table, density scale, mass,
// cD0, start altitude, along-track scale (a seed names the same cases in every release).
TEST(DispersionsTest, EvaluationStreamIsTheSeedsMersenneTwisterInAFixedOrder) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), zero_one(0.0, 1.0);
  const double table = zero_one(rng), scale = zero_one(rng), mass = unit(rng), cd0 = unit(rng),
               h0 = unit(rng), ut = unit(rng);
  const FlightCase c = Draw(11, CaseStream::kEvaluation, 1)[0];
  const char* names[] = {"yelle1997_min", "yelle1997_avg", "yelle1997_max"};
  EXPECT_EQ(c.atmosphere_table, names[static_cast<int>(table * 3) % 3]);
  EXPECT_DOUBLE_EQ(c.density_scale, 0.9 + 0.2 * scale);
  EXPECT_DOUBLE_EQ(c.mass_kg, 2000.0 * (1.0 + 0.05 * mass));
  EXPECT_DOUBLE_EQ(c.cd0, 0.006 * (1.0 + 0.1 * cd0));
  EXPECT_DOUBLE_EQ(c.initial_altitude_km, 300.0 + 5.0 * h0);
  EXPECT_DOUBLE_EQ(c.along_track_scale, 1.0 + 0.001 * ut);
}

// Every continuous draw of a case (density scale, mass, cD0, start altitude, along-track
// scale), each as the unit number it was drawn from.
std::vector<double> Draws(const FlightCase& c) {
  return {c.density_scale, c.mass_kg / 2000.0, c.cd0 / 0.006, c.initial_altitude_km - 300.0,
          c.along_track_scale - 1.0};
}

// Training, its demonstrations, expert labels and checkpoint selection never fly the report's
// cases: no draw of any of a case's five continuous parameters in one stream appears in another
// stream of the same seed.
TEST(DispersionsTest, TrainingDemonstrationSelectionLabelAndEvaluationStreamsAreDisjoint) {
  const std::vector<std::pair<CaseStream, int>> streams = {{CaseStream::kEvaluation, 1000},
                                                           {CaseStream::kTraining, 1000},
                                                           {CaseStream::kSelection, 200},
                                                           {CaseStream::kDemonstration, 100},
                                                           {CaseStream::kLabel, 100}};
  for (std::uint64_t seed : {1ull, 7ull, 12345ull}) {
    std::vector<std::set<double>> seen(streams.size());
    for (std::size_t i = 0; i < streams.size(); ++i) {
      for (const FlightCase& c : Draw(seed, streams[i].first, streams[i].second)) {
        for (double v : Draws(c)) {
          for (std::size_t j = 0; j < i; ++j)
            EXPECT_EQ(seen[j].count(v), 0u) << "seed " << seed << ": streams " << j << ", " << i;
          seen[i].insert(v);
        }
      }
    }
  }
  // and each stream depends on the seed
  for (const auto& [stream, n] : streams) {
    EXPECT_NE(Draws(Draw(1, stream, 1)[0]), Draws(Draw(2, stream, 1)[0]));
  }
}

TEST(DispersionsTest, CaseModelCarriesTheCasesTableScaleMassAndDrag) {
  VehicleParams vehicle;
  CaseModels models(Planet{}, DensityInterpolation::kLogLinear, vehicle);
  FlightCase c = Nominal();
  c.atmosphere_table = "yelle1997_min";
  c.density_scale = 1.05;
  c.mass_kg = 1950.0;
  c.cd0 = 0.0065;
  const auto model = models.For(c);
  const Atmosphere plain(
      std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("yelle1997_min")),
      DensityInterpolation::kLogLinear, 1.0);
  for (double h : {0.0, 42.0, 150.0, 290.0}) {
    EXPECT_NEAR(model->atmosphere().At(h).density_kgm3 / plain.At(h).density_kgm3, 1.05, 1e-12)
        << h;
  }
  EXPECT_EQ(model->vehicle().mass_kg, 1950.0);
  EXPECT_EQ(model->vehicle().cd0, 0.0065);
  EXPECT_EQ(model->vehicle().wetted_area_m2, vehicle.wetted_area_m2);
  // one table object per name
  EXPECT_EQ(&models.For(c)->atmosphere().table(), &model->atmosphere().table());
}

TEST(DispersionsTest, BadRangesNameTheField) {
  DispersionOptions o;
  o.atmosphere_tables.clear();
  EXPECT_THROW(Validate(o, "evaluation"), InputError);
  o = DispersionOptions{};
  o.mass_spread = 0.7;
  try {
    Validate(o, "evaluation");
    FAIL() << "accepted mass_spread = 0.7";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("evaluation.mass_spread"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace titanrl
