#pragma once
// The trajectory store of a run (DESIGN.md §7, H5MD 1.1): data goes into segment files, one per
// checkpoint interval, each sealed (closed) when the checkpoint is taken; trajectory.h5 maps the
// sealed segments into whole datasets through HDF5 virtual datasets and is replaced atomically.
// Layout and units: docs/STORAGE.md.
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "h5.hpp"
#include "observables.hpp"

namespace granflow {

inline constexpr const char* kTrajectoryFile = "trajectory.h5";
inline constexpr const char* kSegmentDir = "segments";
inline constexpr std::int64_t kStepFill = -1;  // what a missing segment's steps read back as

// Segment file name relative to the run directory, e.g. "segments/segment-000003.h5".
std::string segment_name(std::int64_t index);

// Each dataset of a sealed segment carries this attribute of two uint64, so that data changed
// after the seal (a flipped bit on the disk, a damaged copy) can be found: the sums mod 2^64 of
// (2 i + 1) b_i and of (2 i + 1) rotl(b_i, 32) over its elements i = 0, 1, ... in row-major order,
// b_i the element's bit pattern as an unsigned integer of its size, widened to 64 bits
// (docs/STORAGE.md).
inline constexpr const char* kChecksumAttribute = "granflow_checksum";
// ... and the segment's root this one, naming that kind of checksum (another kind is not compared).
inline constexpr const char* kChecksumKindAttribute = "granflow_checksum_kind";
inline constexpr const char* kChecksumKind = "weighted bit sums 2";
struct SegmentCheck {
  bool checksummed = true;              // false: some dataset has no checksum (sealed before them)
  std::vector<std::string> mismatched;  // the datasets whose data no longer matches its checksum
  std::vector<std::string> unreadable;  // the datasets that cannot be read, each with the reason
};
// Reads every dataset of a sealed segment and compares it with its checksum. IoError for a file
// that does not open as HDF5.
SegmentCheck check_segment_data(const std::filesystem::path& segment);
// Checks that a sealed segment holds the frames and samples a checkpoint counts, and returns its
// frame steps: IoError saying what it holds otherwise, or why it cannot be read.
std::vector<std::int64_t> check_segment_extent(const std::filesystem::path& segment, std::int64_t frames,
                                               std::int64_t samples);

struct StoreSchema {
  std::int64_t grains = 0;        // bulk grains per frame
  int profile_bins = 0;           // velocity profile bins per sample
  std::int64_t frame_chunk = 64;  // frames per chunk along time
  bool compress = false;          // deflate (level 1) with shuffle
  bool operator==(const StoreSchema&) const = default;
};

// The bytes one frame adds to the segments, uncompressed (every per-frame dataset's element), for
// estimating an archive's size before a run: 48 per bulk grain plus 88. And one sample's.
std::int64_t frame_bytes(const StoreSchema& schema);
std::int64_t sample_bytes(const StoreSchema& schema);

// Frames per chunk along time (StoreSchema::frame_chunk) for a production of `frames` frames of
// `grains` grains: at most 256 frames or about 64 MiB of a chunk row, staged whole in memory.
// A segment's last chunk row is allocated whole, however few of its frames are written.
std::int64_t frame_chunk_for(std::int64_t frames, std::int64_t grains);

// The staging memory of a run's segments (two hand-off windows of each per-grain dataset, two
// chunk rows of the others), kept from one segment to the next and faulted in by a background
// thread as soon as it is made. The first touch of a fresh page costs 5-10 us on the VMs measured
// (docs/PERFORMANCE.md), which the engine otherwise pays while it stages its first frames.
class StagingMemory {
 public:
  explicit StagingMemory(const StoreSchema& schema);
  ~StagingMemory();
  StagingMemory(const StagingMemory&) = delete;
  StagingMemory& operator=(const StagingMemory&) = delete;
  const StoreSchema& schema() const { return schema_; }
  // How the last segment that staged here had its frames' whole-page pieces written
  // (UncachedWrites::path_taken; empty if none was written yet). Only while no open segment
  // stages here: its writer thread sets it.
  std::string whole_page_writes() const;

 private:
  friend class SegmentWriter;
  struct Buffers;
  StoreSchema schema_;
  Buffers* buffers_;
};

// One frame of the bulk grains and the walls.
struct Frame {
  std::int64_t step = 0;
  double time = 0, strain = 0;
  const double *x = nullptr, *y = nullptr, *vx = nullptr, *vy = nullptr, *w = nullptr;
  const std::int32_t* image = nullptr;
  double wall_position[2][2] = {};  // [bottom, top][x shift, y]
  double wall_velocity[2][2] = {};  // [bottom, top][vx, vy]
};

// Appends frames and samples to one segment file; seal() closes it. A segment that was never
// sealed (the process died) is discarded on resume.
class SegmentWriter {
 public:
  // Stages into `memory` (of the same schema) while open, and leaves it to the next segment;
  // without it, the writer makes its own.
  SegmentWriter(const std::filesystem::path& file, const StoreSchema& schema, StagingMemory* memory = nullptr);
  ~SegmentWriter();
  SegmentWriter(const SegmentWriter&) = delete;
  SegmentWriter& operator=(const SegmentWriter&) = delete;
  void append_frame(const Frame& f);
  // Appends samples [from, series.samples()).
  void append_samples(const ObservableSeries& series, std::size_t from);
  void seal();
  std::int64_t frames() const { return frames_; }
  std::int64_t samples() const { return samples_; }

 private:
  struct Impl;
  Impl* impl_;
  std::int64_t frames_ = 0, samples_ = 0;
};

// What trajectory.h5 says about the run besides the data.
struct TrajectoryHeader {
  std::string run_ini, parameter_hash, creator_version;
  // The parameter changes a resume accepted (JSON array text, empty: none): /granflow/parameter_history.
  std::string parameter_history;
  double lx = 0, ly_compacted = 0, time_step = 0;
  // The strains the protocol resolved and rounded to whole steps (run.ini may say "auto"), from the
  // start of shear on; NaN before it (not written).
  double pre_strain = NAN, sample_strain = NAN, frame_strain = NAN, production_strain = NAN;
  std::vector<double> diameters;        // bulk grains, by id
  std::vector<double> masses;           // bulk grains, by id
  std::vector<double> wall_diameters;   // bottom wall grains then top
  std::vector<double> wall_offsets;     // [2 Nw][2]: each wall grain's (dx, dy) from its wall
  StoreSchema schema;
};

struct SegmentExtent {
  std::int64_t frames = 0, samples = 0;
};

// (Re)writes run_dir/trajectory.h5 mapping `sealed` segments 0..n-1 in order, atomically.
void write_trajectory_index(const std::filesystem::path& run_dir, const TrajectoryHeader& header,
                            const std::vector<SegmentExtent>& sealed);

// Reading back, with every reader checking the step datasets for fill values: a missing or
// unreadable segment is named instead of returned as data.
// HDF5 looks for a virtual dataset's source under the prefix HDF5_VDS_PREFIX names before it looks
// beside the file, so with it set a run's frames would come from another directory's segments
// (and analyze mix two runs). Every program that links common/ drops it before HDF5 starts
// (h5::dropped_vds_prefix); sim and analyze give this warning (empty if it was not set).
std::string vds_prefix_warning();

// The trajectory.h5 that `path` (a run directory or the file) names, with a symbolic link
// followed: HDF5 looks for the segments beside the name it opens, which for a link to another
// run's trajectory.h5 is not where they are.
std::filesystem::path trajectory_file(const std::filesystem::path& path);

class TrajectoryReader {
 public:
  // `path` is a run directory or its trajectory.h5.
  explicit TrajectoryReader(const std::filesystem::path& path);
  std::int64_t frames() const { return static_cast<std::int64_t>(frame_steps_.size()); }
  std::int64_t grains() const { return grains_; }
  // The frames and samples of each sealed segment that trajectory.h5 maps, in order (segment k is
  // segment_name(k)).
  const std::vector<std::int64_t>& segment_frames() const { return segment_frames_; }
  const std::vector<std::int64_t>& segment_samples() const { return segment_samples_; }
  const std::vector<std::int64_t>& frame_steps() const { return frame_steps_; }
  std::vector<double> frame_strains() const;
  // The observables of all sealed samples.
  ObservableSeries observables() const;
  // One grain's velocity (vx, vy interleaved) over all frames.
  std::vector<double> grain_velocity_series(std::int64_t grain) const;
  // One frame's velocities (vx, vy interleaved) of all grains.
  std::vector<double> frame_velocities(std::int64_t frame) const;
  std::string parameters_ini() const;
  // TrajectoryHeader::parameter_history (empty: no change, or an archive older than it).
  std::string parameter_history() const;
  const std::string& path() const { return file_.path(); }

 private:
  void check_steps(const std::vector<std::int64_t>& steps, const std::string& what, bool samples) const;
  void check_virtual_sources() const;
  void check_segment_table(const std::vector<std::int64_t>& extents, std::size_t rows, const char* what,
                           const char* dataset) const;
  // Calls read(segment file, k) for each sealed segment k that holds any of `what` (frames or
  // samples), in order; a segment that cannot be read is named, with the rows it holds.
  template <class Read>
  void for_each_segment(bool samples, Read read) const;
  // The rows of a one-dimensional dataset of trajectory.h5 (IoError for another shape).
  std::size_t series_rows(const char* dataset) const;
  h5::File file_;
  std::int64_t grains_ = 0;
  std::vector<std::int64_t> frame_steps_;
  std::vector<std::int64_t> segment_frames_, segment_samples_;
};

}  // namespace granflow
