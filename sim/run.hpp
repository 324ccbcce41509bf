#pragma once
// `sim run`: a Simulation driven into a run directory, with a log, progress on stderr, the
// observables file and status.json.
#include <filesystem>

#include "parameters.hpp"

namespace granflow {

// Runs the whole protocol into `out` (which must be new or empty; validated by the caller).
// Returns the exit status.
int execute_run(const Parameters& p, const std::filesystem::path& out);

// Prints `sim status` for a run directory: as JSON, or as readable lines.
int print_status(const std::filesystem::path& dir, bool json);

}  // namespace granflow
