#include "sim/atmosphere.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../test_util.h"
#include "util/error.h"

namespace titanrl {
namespace {

std::shared_ptr<const AtmosphereTable> BookTable() {
  return std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("justus_braun_2007"));
}

// An exponential profile rho = 5 exp(-h / 20 km) tabulated at uneven nodes.
AtmosphereTable ExponentialTable() {
  std::vector<double> h = {0, 7, 20, 50, 90, 150, 300}, rho, t, a;
  for (double x : h) {
    rho.push_back(5.0 * std::exp(-x / 20.0));
    t.push_back(90.0 + x);
    a.push_back(190.0 + 0.1 * x);
  }
  return AtmosphereTable("exponential", h, rho, t, a);
}

TEST(AtmosphereTest, TableNodesAreExactInBothModes) {
  auto table = BookTable();
  ASSERT_EQ(table->size(), 27u);
  for (auto mode : {DensityInterpolation::kLogLinear, DensityInterpolation::kLinear}) {
    Atmosphere atm(table, mode);
    std::size_t hint = 0;
    for (std::size_t i = 0; i < table->size(); ++i) {
      const AtmosphereSample s = atm.At(table->altitude_km()[i], &hint);
      EXPECT_NEAR(s.density_kgm3, table->density_kgm3()[i], 1e-14 * table->density_kgm3()[i]);
      EXPECT_NEAR(s.temperature_k, table->temperature_k()[i], 1e-12);
      EXPECT_NEAR(s.speed_of_sound_ms, table->speed_of_sound_ms()[i], 1e-12);
    }
  }
}

TEST(AtmosphereTest, LogLinearIsExactOnAnExponentialProfile) {
  Atmosphere atm(std::make_shared<const AtmosphereTable>(ExponentialTable()),
                 DensityInterpolation::kLogLinear);
  std::size_t hint = 3;
  for (double h = 0.0; h <= 300.0; h += 0.37) {
    const double expected = 5.0 * std::exp(-h / 20.0);
    EXPECT_NEAR(atm.At(h, &hint).density_kgm3 / expected, 1.0, 1e-12) << h;
    EXPECT_NEAR(atm.ScaleHeightKm(h), 20.0, 1e-9) << h;
  }
  // above the table the exponential continues with the top interval's scale height
  EXPECT_NEAR(atm.At(400.0).density_kgm3 / (5.0 * std::exp(-20.0)), 1.0, 1e-12);
}

TEST(AtmosphereTest, LinearModeInterpolatesDensityLinearly) {
  auto table = BookTable();
  Atmosphere atm(table, DensityInterpolation::kLinear);
  const double mid = 0.5 * (table->density_kgm3()[0] + table->density_kgm3()[1]);
  EXPECT_NEAR(atm.At(5.0).density_kgm3, mid, 1e-14);
  // linear interpolation overstates density between nodes of an exponential decay
  Atmosphere log_atm(table, DensityInterpolation::kLogLinear);
  EXPECT_GT(atm.At(175.0).density_kgm3, log_atm.At(175.0).density_kgm3);
}

TEST(AtmosphereTest, ExtrapolationAboveIsContinuousAndMonotone) {
  auto table = BookTable();
  Atmosphere atm(table, DensityInterpolation::kLogLinear);
  const double top = table->altitude_km().back();
  const double at_top = atm.At(top).density_kgm3;
  EXPECT_NEAR(atm.At(top - 1e-9).density_kgm3 / at_top, 1.0, 1e-9);
  EXPECT_NEAR(atm.At(top + 1e-9).density_kgm3 / at_top, 1.0, 1e-9);
  double previous = at_top;
  for (double h = top + 10.0; h < 5000.0; h += 10.0) {
    const AtmosphereSample s = atm.At(h);
    EXPECT_LT(s.density_kgm3, previous) << h;
    EXPECT_GT(s.density_kgm3, 0.0) << h;
    EXPECT_EQ(s.temperature_k, table->temperature_k().back());
    EXPECT_EQ(s.speed_of_sound_ms, table->speed_of_sound_ms().back());
    previous = s.density_kgm3;
  }
  EXPECT_NEAR(atm.ScaleHeightKm(2000.0), table->top_scale_height_km(), 1e-12);
}

TEST(AtmosphereTest, NeverNaNAndSurfaceValuesBelowZero) {
  auto table = BookTable();
  Atmosphere atm(table, DensityInterpolation::kLogLinear);
  for (double h : {-1e6, -5.0, 0.0, 1e-300, 899.999, 900.0, 1e9, std::nan("")}) {
    const AtmosphereSample s = atm.At(h);
    EXPECT_TRUE(std::isfinite(s.density_kgm3)) << h;
    EXPECT_TRUE(std::isfinite(s.temperature_k)) << h;
    EXPECT_TRUE(std::isfinite(s.speed_of_sound_ms)) << h;
  }
  EXPECT_EQ(atm.At(-5.0).density_kgm3, table->density_kgm3()[0]);
}

TEST(AtmosphereTest, HintGivesTheSameAnswerAsAFreshSearch) {
  auto table = std::make_shared<const AtmosphereTable>(LoadAtmosphereTable("yelle1997_avg"));
  EXPECT_EQ(table->size(), 416u);
  Atmosphere atm(table, DensityInterpolation::kLogLinear);
  std::size_t hint = 0;
  for (double h = 2100.0; h > 0.0; h -= 3.3) {
    EXPECT_EQ(atm.At(h, &hint).density_kgm3, atm.At(h).density_kgm3) << h;
  }
}

TEST(AtmosphereTest, DensityScaleMultiplies) {
  auto table = BookTable();
  Atmosphere a(table, DensityInterpolation::kLogLinear),
      b(table, DensityInterpolation::kLogLinear, 1.5);
  EXPECT_NEAR(b.At(123.0).density_kgm3, 1.5 * a.At(123.0).density_kgm3, 1e-15);
}

class BadTableTest : public ::testing::Test {
 protected:
  std::string Expect(const std::string& csv, const std::string& fragment) {
    const std::string path = dir_.Write("bad.csv", csv);
    try {
      AtmosphereTable::FromCsv(path, "bad");
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      return e.what();
    }
    ADD_FAILURE() << "no error for " << csv;
    return "";
  }
  testing::TempDir dir_;
};

const char* kHeader = "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n";

TEST_F(BadTableTest, RejectsNaN) {
  Expect(std::string(kHeader) + "0,5,90,190\n10,nan,80,180\n", "density_kgm3");
}
TEST_F(BadTableTest, RejectsUnsorted) {
  Expect(std::string(kHeader) + "0,5,90,190\n20,3,80,180\n10,4,80,180\n", "strictly increasing");
}
TEST_F(BadTableTest, RejectsNonPositiveDensity) {
  Expect(std::string(kHeader) + "0,5,90,190\n10,-1,80,180\n", "must be finite and > 0");
}
TEST_F(BadTableTest, RejectsMissingColumn) {
  Expect("altitude_km,density_kgm3,temperature_K\n0,5,90\n10,4,80\n", "speed_of_sound_ms");
}
TEST_F(BadTableTest, RejectsEmptyField) {
  Expect(std::string(kHeader) + "0,5,90,190\n10,,80,180\n", "value is missing");
}
TEST_F(BadTableTest, RejectsText) {
  Expect(std::string(kHeader) + "0,5,90,190\n10,abc,80,180\n", "must be a number");
}
TEST_F(BadTableTest, RejectsTooFewRows) {
  Expect(std::string(kHeader) + "0,5,90,190\n", "two rows");
}
TEST_F(BadTableTest, RejectsRaggedRow) {
  Expect(std::string(kHeader) + "0,5,90,190\n10,4,80\n", "fields");
}

TEST(AtmosphereTest, MissingFileAndUnknownName) {
  EXPECT_THROW(LoadAtmosphereTable("/nonexistent/table.csv"), InputError);
  try {
    LoadAtmosphereTable("jupiter");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("atmosphere.table"), std::string::npos);
  }
}

}  // namespace
}  // namespace titanrl
