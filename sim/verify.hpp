#pragma once
// The check of a run's sealed trajectory data (common/sealed_data.hpp) for `sim status --verify`,
// `sim resume --verify` and a campaign's runs: the segments that a checkpoint counts.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "checkpoint.hpp"
#include "sealed_data.hpp"

namespace granflow {

// Checks each sealed segment of `run` that `counters` count: its frames and samples, that its
// frame steps follow the segment before it, and its datasets against their checksums. Shows
// progress on stderr, after `progress_label`, when stderr is a terminal; ends early, `interrupted`,
// when `stop` says so (asked before each segment).
SealedDataVerdict verify_sealed_data(const std::filesystem::path& run, const StoreCounters& counters,
                                     const std::string& progress_label, const std::function<bool()>& stop = {});
// The same with the counters of the run's newest valid checkpoint (none: nothing sealed).
// InputError if no checkpoint verifies.
SealedDataVerdict verify_sealed_data(const std::filesystem::path& run, const std::string& progress_label);

}  // namespace granflow
