#include "sealed_data.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <iostream>

#include "trajectory_store.hpp"

namespace granflow {
namespace fs = std::filesystem;

std::string SealedDataVerdict::problem() const {
  std::string what;
  if (!out_of_order.empty())
    what += fmt::format("segments out of step order: {}. One of each pair is in the other's place (a copy or a "
                        "rename): restore the segment files from a copy",
                        fmt::join(out_of_order, "; "));
  if (!mismatched.empty() && !what.empty()) what += ". And ";
  if (!mismatched.empty())
    what += fmt::format("data that no longer match the checksums written when they were sealed: {}. It changed since "
                        "(a disk fault, a damaged copy): restore those segment files from a copy (sim resume cannot "
                        "write a sealed segment again)",
                        fmt::join(mismatched, "; "));
  if (!unreadable.empty())
    what += fmt::format("{}sealed data that cannot be read as the run counts it: {} (a missing, unreadable or "
                        "damaged file: restore it from a copy)",
                        what.empty() ? "" : ". And ", fmt::join(unreadable, "; "));
  return what;
}

std::string SealedDataVerdict::summary() const {
  return fmt::format("verified {} sealed segments against their checksums{}",
                     segments - static_cast<std::int64_t>(unchecked.size()),
                     unchecked.empty() ? "" : fmt::format(" ({} sealed before checksums: not checked)", unchecked.size()));
}

void SealedDataVerdict::add_to(nlohmann::json& j) const {
  j["verified"] = ok() && !interrupted;
  j["verified_segments"] = segments - static_cast<std::int64_t>(unchecked.size());
  j["segments_without_checksums"] = unchecked;
  std::vector<std::string> damaged = mismatched;
  for (const std::string& pair : out_of_order) damaged.push_back("out of step order: " + pair);
  j["damaged_data"] = damaged;
  j["unreadable_data"] = unreadable;
}

SealedDataVerdict verify_sealed_segments(const fs::path& run, const std::vector<std::int64_t>& segment_frames,
                                         const std::vector<std::int64_t>& segment_samples,
                                         const std::string& progress_label,
                                         const std::function<bool()>& stop) {
  SealedDataVerdict v;
  v.segments = static_cast<std::int64_t>(std::min(segment_frames.size(), segment_samples.size()));
  std::int64_t last_step = -1;   // of the frames before this segment
  std::string last_named;        // the segment those frames are in
  std::string checksummed_before;  // the last segment with checksums so far
  // (A large archive takes a while to read; an empty label: the caller shows the progress.)
  const bool tty = ::isatty(STDERR_FILENO) != 0 && !progress_label.empty();
  for (std::int64_t k = 0; k < v.segments; ++k) {
    if (stop && stop()) {
      v.interrupted = true;
      v.segments = k;
      break;
    }
    const std::string name = segment_name(k);
    if (tty) std::cerr << fmt::format("\r\033[K{} segment {} of {}", progress_label, k + 1, v.segments) << std::flush;
    try {
      const auto at = static_cast<std::size_t>(k);
      // (a segment's checksums are of its own data: the steps tell segments swapped within a run)
      const auto steps = check_segment_extent(run / name, segment_frames[at], segment_samples[at]);
      if (!steps.empty() && steps.front() <= last_step)  // (either of the two may be in the other's place)
        v.out_of_order.push_back(fmt::format("{} and {} ({}'s first frame is at step {}, {} ends at step {})",
                                             last_named, name, name, steps.front(), last_named, last_step));
      if (!steps.empty()) last_step = steps.back(), last_named = name;
      const SegmentCheck check = check_segment_data(run / name);
      if (check.checksummed) {
        checksummed_before = name;
      } else if (!checksummed_before.empty()) {  // (sealed after one with checksums: they were removed)
        v.mismatched.push_back(fmt::format("{} (no checksums, though {}, sealed before it, has them: removed since "
                                           "the seal)",
                                           name, checksummed_before));
      } else {
        v.unchecked.push_back(name);
      }
      for (const std::string& dataset : check.mismatched) v.mismatched.push_back(name + " " + dataset);
      for (const std::string& dataset : check.unreadable) v.unreadable.push_back(name + " " + dataset);
    } catch (const std::exception& e) {
      v.unreadable.push_back(fmt::format("{} ({})", name, e.what()));
    }
  }
  if (tty && v.segments > 0) std::cerr << "\r\033[K" << std::flush;
  return v;
}

}  // namespace granflow
