// The test fixture's log guard: an unexpected warning or error fails the test; an expected one
// (testing::ExpectLogWarnings) and messages below warn do not.

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "../test_util.h"

namespace titanrl {
namespace {

TEST(LogGuardTest, AnUnexpectedWarningOrErrorFailsTheTest) {
  EXPECT_NONFATAL_FAILURE(spdlog::warn("a warning nobody expected"), "a warning nobody expected");
  EXPECT_NONFATAL_FAILURE(spdlog::error("an error nobody expected"), "an error nobody expected");
}

TEST(LogGuardTest, ExpectedWarningsAndInformationPass) {
  spdlog::info("information is not a failure");
  testing::ExpectLogWarnings expected;
  spdlog::warn("this test expects a warning");
}

}  // namespace
}  // namespace titanrl
