#pragma once
// What `titanrl train` hands its trainer: the config's models and options, and its
// demonstrations read, solved (or read from the demonstration library) and checked.

#include <string>

#include "app/config.h"
#include "app/demonstration_library.h"
#include "rl/trainer.h"

namespace titanrl {

/// The trainer setup of `config` for `run_dir`. The demonstrations' solves are read from
/// training.demonstration_library when it is set, unless `written` asks for them to be solved
/// (and recorded there); their wall time is the setup's preparation_wall_s.
TrainerSetup TrainerSetupOf(const Config& config, const std::string& run_dir, bool plots,
                            DemonstrationLibrary* written = nullptr);

}  // namespace titanrl
