#pragma once
// `sim run`, `sim resume` and `sim status`: a Simulation driven into a run directory with a log,
// progress on stderr, crash-safe checkpoints, the segmented H5MD trajectory and status.json.
#include <filesystem>
#include <string>
#include <vector>
#include <optional>

#include "parameters.hpp"

namespace granflow {

// Runs the whole protocol into `out` (which must be new or empty). Returns the exit status
// (0 finished, 3 interrupted by a signal after a clean checkpoint).
// `warnings`: said on stderr already, and written to run.log.
int execute_run(const Parameters& p, const std::filesystem::path& out, const std::vector<std::string>& warnings = {});

struct ResumeOptions {
  std::optional<double> production_strain;  // extend (or set) the production strain
  bool allow_parameter_change = false;      // continue although run.ini no longer matches the checkpoint
  int threads = 0;
  bool verify = false;                      // first read the sealed data back against its checksums
};
int execute_resume(const std::filesystem::path& dir, const ResumeOptions& o);

// Prints `sim status` for a run directory: as JSON, or as readable lines.
int print_status(const std::filesystem::path& dir, bool json, bool verify = false);

// Installs the handlers for SIGTERM, SIGINT, SIGUSR1 and SIGHUP: they only set a flag, which
// the run loop reads between steps.
void install_signal_handlers();
// The signal received, or 0.
int pending_signal();

}  // namespace granflow
