#pragma once
// Checkpoints: the whole SimState plus the trajectory store's counters, in one HDF5 file, in
// double precision, with a format version and a checksum over every stored value, followed by a
// checksum of the whole file (docs/STORAGE.md) that is verified before HDF5 reads any of it: a
// damaged file is refused by us, never parsed by libhdf5 (which can crash or leak on one).
// Written under a temporary name, synced and renamed; the previous generation is kept beside it.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "error.hpp"
#include "state.hpp"

namespace granflow {

// 2: the file checksum trailer. Version 1 files (without it) are refused, naming the version.
// 3: the parameter history. Version 2 files are read with an empty one.
inline constexpr std::int64_t kCheckpointFormat = 3;
inline constexpr std::int64_t kFirstFormatWithTrailer = 2;  // (the file checksum trailer)
inline constexpr std::int64_t kOldestCheckpointFormatRead = 2;

// What the trajectory store has sealed at the time of the checkpoint.
struct StoreCounters {
  std::vector<std::int64_t> segment_frames;   // frames in each sealed segment, in order
  std::vector<std::int64_t> segment_samples;  // samples in each sealed segment
  std::int64_t next_segment() const { return static_cast<std::int64_t>(segment_frames.size()); }
};

struct Checkpoint {
  SimState state;
  StoreCounters store;
  std::string run_ini;         // the parameters the run was started (or last resumed) with
  std::string parameter_hash;  // hash of the physics parameters
  // The changes `sim resume --allow-parameter-change` accepted, oldest first, as a JSON array of
  // {"step", "stage", "key", "before", "after"} (empty: none); trajectory.h5 carries it too, so
  // that analyze can tell a run whose production mixes two parameter sets.
  std::string parameter_history;
};

// A checkpoint that cannot be used: unreadable, truncated, checksum mismatch, or a format from
// another version of granflow.
class CheckpointError : public IoError {
 public:
  using IoError::IoError;
};

// Writes `c` to `file` (atomically: temporary file, fsync, rename, directory fsync).
void write_checkpoint(const std::filesystem::path& file, const Checkpoint& c);
// Recomputes both checksums of a checkpoint file modified in place (the fields' checksum
// attribute, then the file checksum), so that it verifies again: tests and the fuzz target use
// it to forge checkpoints that reach the checks behind the checksums. When the fields cannot be
// read, the old checksum attribute stays. Throws IoError when the file cannot be rewritten.
void reseal_checkpoint(const std::filesystem::path& file);
// Reads and verifies one checkpoint file; throws CheckpointError naming the file and the problem.
Checkpoint read_checkpoint(const std::filesystem::path& file);

// Two generations in a directory: checkpoint.h5 (newest) and checkpoint.prev.h5.
std::filesystem::path newest_checkpoint_path(const std::filesystem::path& dir);
std::filesystem::path previous_checkpoint_path(const std::filesystem::path& dir);
// Whether `dir` holds any checkpoint file (newest or previous, valid or not), or a
// checkpoint.new.h5 whose file checksum verifies (one a kill left between the two renames of
// save_checkpoint, which load_checkpoint also considers). A checkpoint.new.h5 alone that does not
// verify is a first checkpoint a kill stopped while it was written: no checkpoint yet.
bool any_checkpoint(const std::filesystem::path& dir);
// Writes a new generation: the newest becomes the previous one, atomically at each step.
void save_checkpoint(const std::filesystem::path& dir, const Checkpoint& c);

struct LoadedCheckpoint {
  Checkpoint checkpoint;
  std::filesystem::path file;
  std::vector<std::string> warnings;  // e.g. "newest checkpoint is corrupt (...), using the previous one"
};
// Loads the newest checkpoint that verifies, falling back to the previous generation.
// Throws CheckpointError naming both files when neither verifies (nothing is deleted).
LoadedCheckpoint load_checkpoint(const std::filesystem::path& dir);
// For a run that goes on from `loaded`: a checkpoint.new.h5 it was loaded from (a kill between
// save_checkpoint's two renames) is renamed into place as checkpoint.h5, as the interrupted save
// would have, so that the next save does not write over the only copy of that state.
void complete_interrupted_save(const std::filesystem::path& dir, LoadedCheckpoint& loaded);

}  // namespace granflow
