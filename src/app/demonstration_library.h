#pragma once
// training.demonstration_library: a config's solved demonstrations (the first demonstration
// re-solved inside the touchdown margin and the optima of its dispersed demonstration cases),
// written by `titanrl train --write-demonstrations FILE` and read by training instead of
// solving them again. A library records a key of everything its solves depend on
// (DemonstrationKey); a config whose solves would differ refuses it (InputError).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "control/optimal_control.h"
#include "sim/dispersions.h"

namespace titanrl {

struct Config;

/// One solve a demonstration flies: its case (the nominal one for the first demonstration),
/// what the solver reported and the plan it flies (segments and flare altitude).
struct SolvedDemonstration {
  FlightCase flight_case;
  std::string status;
  long iterations = 0;
  double cost = 0.0;
  double touchdown_time_s = 0.0;
  double vertical_speed_ms = 0.0, horizontal_speed_ms = 0.0;
  std::vector<SolutionSegment> segments;
  double flare_altitude_m = -1.0;  ///< < 0: no flare
};

/// The solved demonstrations of one config and seed.
struct DemonstrationLibrary {
  std::string key;         ///< DemonstrationKey of the config that solved them
  std::uint64_t seed = 0;  ///< whose demonstration stream drew the cases
  /// the first demonstration re-solved inside the margin (none: it flies its file's plan)
  std::optional<SolvedDemonstration> first;
  std::vector<SolvedDemonstration> cases;  ///< the cases kept, in the stream's order
  long left_out = 0;                       ///< cases whose solve was not usable
};

/// What the demonstration solves of `config` depend on, as 16 hex digits: the planet,
/// atmosphere and vehicle sections, the [evaluation] dispersions, the environment's start
/// altitude, the training.demonstration_* keys that shape the solves and the contents of the
/// first demonstration's file.
std::string DemonstrationKey(const Config& config);

/// A solve as the library records it.
SolvedDemonstration SolvedDemonstrationOf(const FlightCase& flight_case,
                                          const OptimalControlResult& result);

/// True when `path` holds a demonstration library (its JSON names the library's format).
bool IsDemonstrationLibraryFile(const std::string& path);

/// Throws InputError naming `flag` unless `path` may receive a library: a missing or empty
/// file, or a library (RequireReplaceableFile).
void RequireDemonstrationLibraryOutput(const std::string& path, const std::string& flag);

/// Writes `library` to `path` (JSON) under that rule, atomically.
void WriteDemonstrationLibrary(const std::string& path, const std::string& flag,
                               const DemonstrationLibrary& library, const Config& config);

/// Reads the library at `path` (config.training.demonstration_library); InputError naming the
/// field, the value and the rule for a file that is not a library, a malformed entry, a case
/// outside the config's atmosphere tables or a key other than DemonstrationKey(config).
DemonstrationLibrary ReadDemonstrationLibrary(const std::string& path, const Config& config);

}  // namespace titanrl
