#pragma once
// Helpers shared by the tests: temporary files and the project's own data/config paths.

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace titanrl::testing {

inline std::string SourcePath(const std::string& relative) {
  return std::string(TITANRL_SOURCE_DIR) + "/" + relative;
}

/// A small landing task (a 40 km orbit lands in a few hundred steps) for the CLI tests, which
/// append the sections they need.
inline const std::string kSmallLandingToml = R"TOML(
[vehicle]
constant_mass = true   # training's mechanics on free thrust (running dry: lander_env_test)
[environment]
initial_altitude_km = 40.0
actions = "alpha_thrust"
heat_weight = 1.0
touchdown_speed_penalty = 10.0
soft_landing_bonus = 10.0
failure_penalty = 100.0
interval_s = 10.0
shrink_below_km = 0.2
min_interval_s = 0.5
)TOML";

/// A scratch directory removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    char pattern[] = "/tmp/titanrl_test_XXXXXX";
    path_ = ::mkdtemp(pattern);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string Write(const std::string& name, const std::string& text) const {
    const std::string file = path_ + "/" + name;
    std::ofstream(file) << text;
    return file;
  }

 private:
  std::string path_;
};

/// Runs a shell command; returns its exit code (-1 when killed) and its stdout + stderr.
struct CommandOutput {
  int exit_code;
  std::string text;
};
inline CommandOutput RunCommand(const std::string& command) {
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  std::string text;
  std::array<char, 4096> buffer{};
  while (pipe != nullptr && std::fgets(buffer.data(), buffer.size(), pipe) != nullptr) {
    text += buffer.data();
  }
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text};
}

/// The command line of the built titanrl binary with `args`.
inline std::string Titanrl(const std::string& args) {
  return std::string(TITANRL_BINARY) + " " + args;
}

/// Runs titanrl with `args`; from `directory` when given (the shipped configs are named
/// relative to the source tree), else from the test's working directory.
inline CommandOutput RunTitanrl(const std::string& args, const std::string& directory = "") {
  return RunCommand((directory.empty() ? "" : "cd " + directory + " && ") + Titanrl(args));
}

/// While one lives, spdlog warnings and errors do not fail the running test (tests/log_guard.cpp
/// fails a test on any it did not expect).
class ExpectLogWarnings {
 public:
  ExpectLogWarnings();
  ~ExpectLogWarnings();
  ExpectLogWarnings(const ExpectLogWarnings&) = delete;
  ExpectLogWarnings& operator=(const ExpectLogWarnings&) = delete;
};

/// Reads a whole file ("" when missing).
inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace titanrl::testing
