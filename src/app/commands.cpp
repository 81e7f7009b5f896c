#include "app/commands.h"

#include <fcntl.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "app/atmosphere_command.h"
#include "app/flight_commands.h"
#include "app/learning_commands.h"
#include "app/optimize_command.h"
#include "app/sweep.h"
#include "app/trim_command.h"
#include "git_version.h"
#include "util/error.h"
#include "util/files.h"
#include "util/mpi_world.h"

namespace titanrl {

namespace {

// Edit distance of two short words (flag names).
std::size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// " (did you mean --episodes?)" for the first unexpected --word of a parse error that is a
// near miss of a flag of the subcommand given, else "".
std::string SuggestFlag(CLI::App& app, const std::string& message) {
  if (message.find("not expected") == std::string::npos) return "";
  CLI::App* scope = &app;
  for (CLI::App* sub : app.get_subcommands({})) {
    if (sub->parsed()) scope = sub;
  }
  std::istringstream words(message.substr(message.find(':') + 1));
  for (std::string word; words >> word;) {
    if (word.rfind("--", 0) != 0) continue;
    const std::string given = word.substr(0, word.find('='));
    std::string best;
    std::size_t best_distance = 3;
    for (const CLI::Option* option : scope->get_options()) {
      for (const std::string& name : option->get_lnames()) {
        const std::size_t d = EditDistance(given, "--" + name);
        if (d < best_distance) best_distance = d, best = "--" + name;
      }
    }
    if (!best.empty()) return " (did you mean " + best + "?)";
  }
  return "";
}

// Every flag value is checked as text before CLI11 converts it: an empty value or one that
// is not UTF-8 is an error (never the default, never a failure after the work), and an
// integer beyond 64 bits or a number beyond a double's range is rejected instead of saturated.
void CheckFlagValues(CLI::App* app) {
  for (CLI::Option* option : app->get_options()) {
    if (option->get_expected_min() == 0) continue;  // a flag without a value
    const std::string type = option->get_type_name().substr(0, option->get_type_name().find(':'));
    option->check(CLI::Validator(
        [type](std::string& text) -> std::string {
          if (text.empty()) return "value '' must not be empty";
          // paths and names are written into JSON, CSV and HTML, which hold UTF-8 only
          if (!IsValidUtf8(text)) return "value " + PrintableText(text) + " must be valid UTF-8";
          if (type == "INT" || type == "UINT") {
            long long value = 0;
            const char* end = text.data() + text.size();
            const auto [ptr, ec] = std::from_chars(text.data() + (text[0] == '+'), end, value);
            if (ec == std::errc::result_out_of_range)
              return "value " + text + " must be an integer in 64 bits";
            if (ec != std::errc() || ptr != end) return "value " + text + " must be an integer";
          } else if (type == "FLOAT") {
            errno = 0;
            char* end = nullptr;
            const double value = std::strtod(text.c_str(), &end);
            if (end == text.c_str() || *end != '\0') return "value " + text + " must be a number";
            if (errno == ERANGE && std::fabs(value) > 1.0)
              return "value " + text + " must be within a double's range";
          }
          return {};
        },
        ""));
  }
  for (CLI::App* sub : app->get_subcommands({})) CheckFlagValues(sub);
}

// A standard stream that the caller closed (`>&-`) is opened on /dev/null, so that no file the
// command opens takes its descriptor (a report's CSV would receive the console's lines).
// Returns whether standard output was closed.
bool OpenClosedStandardStreams() {
  bool stdout_closed = false;
  for (int fd = 0; fd <= 2; ++fd) {
    if (::fcntl(fd, F_GETFD) != -1 || errno != EBADF) continue;
    const int opened = ::open("/dev/null", fd == 0 ? O_RDONLY : O_WRONLY);
    if (opened != fd && opened >= 0) ::close(opened);
    stdout_closed |= fd == 1;
  }
  return stdout_closed;
}

// What a command printed must have reached standard output: a full disk, a closed descriptor
// or a broken pipe is a failure (exit 1), never a success.
void RequireStandardOutputWritten(bool stdout_closed) {
  errno = 0;
  std::cout.flush();
  const bool flushed = std::fflush(stdout) == 0 && !std::ferror(stdout);
  const int error = errno;
  if (stdout_closed) throw std::runtime_error("standard output is closed: what it printed is lost");
  if (!std::cout || !flushed) {
    throw std::runtime_error(std::string("writing standard output failed") +
                             (error != 0 ? std::string(": ") + std::strerror(error) : ""));
  }
}

}  // namespace

int RunCli(int argc, char** argv) {
  const bool stdout_closed = OpenClosedStandardStreams();
  CLI::App app{"titanrl: learn to land on Titan. Simulate, optimize, train and evaluate.",
               "titanrl"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("titanrl ") + TITANRL_VERSION + " (commit " +
                                        TITANRL_GIT_COMMIT +
                                        ")\nshipped configs, data and models: " + ShippedRoot());
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "log level: trace, debug, info, warn, error, off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));

  AtmosphereFlags atm;
  CLI::App* atm_cmd = AddAtmosphereCommand(app, atm);
  FlightFlags sim;
  CLI::App* sim_cmd = AddSimulateCommand(app, sim);
  FlightFlags land;
  CLI::App* land_cmd = AddLandCommand(app, land);
  TrimFlags trim;
  CLI::App* trim_cmd = AddTrimCommand(app, trim);
  OptimizeFlags opt;
  CLI::App* opt_cmd = AddOptimizeCommand(app, opt);
  TrainFlags train;
  CLI::App* train_cmd = AddTrainCommand(app, train);
  EvaluateFlags evaluate;
  for (int i = 0; i < argc; ++i) evaluate.command_line += (i ? " " : "") + std::string(argv[i]);
  CLI::App* evaluate_cmd = AddEvaluateCommand(app, evaluate);
  ConstantGridFlags grid;
  CLI::App* grid_cmd = AddConstantGridCommand(app, grid);
  PolicyFlags policy;
  CLI::App* policy_cmd = AddPolicyCommand(app, policy);
  SweepFlags sweep;
  CLI::App* sweep_cmd = AddSweepCommand(app, sweep);

  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string names;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known |= sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "titanrl: error: "
                << FieldMessage("subcommand", argv[1], "must be one of " + names) << "\n";
      return 2;
    }
  }
  CheckFlagValues(&app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "titanrl: " << PrintableText(e.what()) << SuggestFlag(app, e.what()) << "\n";
    return 2;
  }

  auto logger = spdlog::stderr_color_mt("titanrl");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_level(spdlog::level::from_str(log_level));

  try {
    int rc = 0;
    if (atm_cmd->parsed()) rc = RunAtmosphere(atm);
    if (sim_cmd->parsed()) rc = RunSimulate(sim);
    if (opt_cmd->parsed()) rc = RunOptimize(opt);
    if (land_cmd->parsed()) rc = RunLand(land);
    if (trim_cmd->parsed()) rc = RunTrim(trim);
    if (train_cmd->parsed()) rc = RunTrain(train);
    if (policy_cmd->parsed()) rc = RunPolicy(policy);
    if (grid_cmd->parsed()) rc = RunConstantGrid(grid);
    if (evaluate_cmd->parsed()) rc = RunEvaluate(evaluate);
    if (sweep_cmd->parsed()) rc = RunSweep(sweep);
    // a command that failed has said so in its one line
    if (rc == 0) RequireStandardOutputWritten(stdout_closed);
    return rc;
  } catch (const InputError& e) {
    // under MPI every rank read the same input: rank 0 says it once
    if (CurrentMpiRank() == 0) std::cerr << "titanrl: error: " << PrintableText(e.what()) << "\n";
    return 2;
  } catch (const std::exception& e) {
    if (CurrentMpiRank() != 0 || MpiWorld::Get().size() > 1) {
      // a rank that fails while the others wait for it ends the whole job
      std::cerr << "titanrl: failure on MPI rank " << CurrentMpiRank() << ": "
                << PrintableText(e.what()) << "\n";
      MpiWorld::Get().Abort(1);
    }
    std::cerr << "titanrl: failure: " << PrintableText(e.what()) << "\n";
    return 1;
  }
  return 0;
}

}  // namespace titanrl
