#pragma once
// The check of a run's sealed trajectory data against what was written when each segment was
// sealed (`sim status --verify`, `sim resume --verify`, a campaign's runs, and every `analyze`
// of a run directory): each segment is read back whole, its frames and samples counted, its
// frame steps checked against the segment before it, and its datasets against their checksums.
// Reads only.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace granflow {

struct SealedDataVerdict {
  std::int64_t segments = 0;            // the sealed segments checked
  std::vector<std::string> unchecked;   // those sealed by a granflow before checksums
  std::vector<std::string> mismatched;    // "SEGMENT DATASET" whose data differ (or whose checksums are gone)
  std::vector<std::string> out_of_order;  // "SEGMENT and SEGMENT (steps)": neighbours whose frame steps do not follow
  std::vector<std::string> unreadable;    // "SEGMENT DATASET (why)" or "SEGMENT (why)"
  bool interrupted = false;  // `stop` said so before every segment was checked (`segments` were)
  // Nothing wrong in what was checked (all of it unless `interrupted`).
  bool ok() const { return mismatched.empty() && out_of_order.empty() && unreadable.empty(); }
  // What is wrong and what to do about it, for an error message (empty if ok()).
  std::string problem() const;
  // "verified N sealed segments against their checksums (M sealed before checksums: not checked)".
  std::string summary() const;
  // `verified` (ok and not interrupted), `verified_segments`, `segments_without_checksums`,
  // `damaged_data` and `unreadable_data`, into a status object.
  void add_to(nlohmann::json& j) const;
};

// Checks the sealed segments 0 ... n-1 of `run`, n = segment_frames.size(), segment k holding
// segment_frames[k] frames and segment_samples[k] samples. Shows progress on stderr, after
// `progress_label`, when stderr is a terminal (none if it is empty: the caller shows it, through
// `stop`). `stop`, if given, is asked before each segment: when
// it says true the check ends there, `interrupted` (a signal to a resume need not wait for the
// reading of a whole archive).
SealedDataVerdict verify_sealed_segments(const std::filesystem::path& run, const std::vector<std::int64_t>& segment_frames,
                                         const std::vector<std::int64_t>& segment_samples,
                                         const std::string& progress_label,
                                         const std::function<bool()>& stop = {});

}  // namespace granflow
