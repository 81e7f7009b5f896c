// Every test fails on an spdlog warning or error that it did not declare with
// testing::ExpectLogWarnings (as MuJoCo's test fixture fails on warnings). Compiled into each
// test executable, which registers the listener before main runs the tests.

#include <gtest/gtest.h>
#include <spdlog/sinks/sink.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <memory>
#include <string>

#include "test_util.h"

namespace titanrl::testing {
namespace {

std::atomic<int> g_expected_scopes{0};

// Fails the running test on every message at warn level or above, unless a scope expects them.
class FailingSink : public spdlog::sinks::sink {
 public:
  void log(const spdlog::details::log_msg& msg) override {
    if (msg.level < spdlog::level::warn || g_expected_scopes.load() > 0) return;
    ADD_FAILURE() << "unexpected log message at level " << static_cast<int>(msg.level) << ": "
                  << std::string(msg.payload.data(), msg.payload.size());
  }
  void flush() override {}
  void set_pattern(const std::string&) override {}
  void set_formatter(std::unique_ptr<spdlog::formatter>) override {}
};

class LogGuard : public ::testing::EmptyTestEventListener {
  void OnTestProgramStart(const ::testing::UnitTest&) override {
    spdlog::default_logger()->sinks().push_back(std::make_shared<FailingSink>());
  }
};

const bool kRegistered = [] {
  ::testing::UnitTest::GetInstance()->listeners().Append(new LogGuard);
  return true;
}();

}  // namespace

ExpectLogWarnings::ExpectLogWarnings() { ++g_expected_scopes; }
ExpectLogWarnings::~ExpectLogWarnings() { --g_expected_scopes; }

}  // namespace titanrl::testing
