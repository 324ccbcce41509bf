#include "verify.hpp"

#include "error.hpp"

namespace granflow {
namespace fs = std::filesystem;

SealedDataVerdict verify_sealed_data(const fs::path& run, const StoreCounters& counters,
                                     const std::string& progress_label, const std::function<bool()>& stop) {
  return verify_sealed_segments(run, counters.segment_frames, counters.segment_samples, progress_label, stop);
}

SealedDataVerdict verify_sealed_data(const fs::path& run, const std::string& progress_label) {
  StoreCounters counters;
  if (any_checkpoint(run / "checkpoints")) {
    try {
      counters = load_checkpoint(run / "checkpoints").checkpoint.store;
    } catch (const CheckpointError& e) {
      throw InputError(e.what());
    }
  }
  return verify_sealed_data(run, counters, progress_label);
}

}  // namespace granflow
