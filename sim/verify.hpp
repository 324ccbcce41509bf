#pragma once
// The check of a run's sealed trajectory data (`sim status --verify`, `sim resume --verify`, and
// a campaign's runs): every segment that the newest checkpoint counts is read back whole and
// compared with what was written when it was sealed. Reads only.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "checkpoint.hpp"

namespace granflow {

struct SealedDataVerdict {
  std::int64_t segments = 0;            // the sealed segments the checkpoint counts
  std::vector<std::string> unchecked;   // those sealed by a granflow before checksums
  std::vector<std::string> mismatched;    // "SEGMENT DATASET" whose data differ (or whose checksums are gone)
  std::vector<std::string> out_of_order;  // "SEGMENT and SEGMENT (steps)": neighbours whose frame steps do not follow
  std::vector<std::string> unreadable;    // "SEGMENT DATASET (why)" or "SEGMENT (why)"
  bool ok() const { return mismatched.empty() && out_of_order.empty() && unreadable.empty(); }
  // What is wrong and what to do about it, for an error message (empty if ok()).
  std::string problem() const;
  // "verified N sealed segments against their checksums (M sealed before checksums: not checked)".
  std::string summary() const;
  // `verified`, `verified_segments`, `segments_without_checksums`, `damaged_data` and
  // `unreadable_data`, into a status object.
  void add_to(nlohmann::json& j) const;
};

// Checks each sealed segment of `run` that `counters` count: its frames and samples, that its
// frame steps follow the segment before it, and its datasets against their checksums. Shows
// progress on stderr, after `progress_label`, when stderr is a terminal.
SealedDataVerdict verify_sealed_data(const std::filesystem::path& run, const StoreCounters& counters,
                                     const std::string& progress_label);
// The same with the counters of the run's newest valid checkpoint (none: nothing sealed).
// InputError if no checkpoint verifies.
SealedDataVerdict verify_sealed_data(const std::filesystem::path& run, const std::string& progress_label);

}  // namespace granflow
