#pragma once
// The titanrl command line: one executable, one subcommand per task (CLI11).

namespace titanrl {

/// Parses argv, runs the subcommand, and maps failures to exit codes: 0 ok, 2 bad input
/// (one line on stderr naming the field, value and rule), 1 runtime failure.
int RunCli(int argc, char** argv);

}  // namespace titanrl
