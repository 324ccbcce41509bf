#pragma once
// Block reads of a run's trajectory.h5 for the analysis: one velocity component of a block of
// grains over all frames, one frame's positions, the walls. The file is first opened through
// common/'s TrajectoryReader, which checks the layout and the step datasets for fill values (a
// missing segment is named, never returned as data); the block reads then go through a second
// read-only handle with HDF5 hyperslabs, every call checked.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "h5.hpp"
#include "trajectory_store.hpp"

namespace granflow::analyze {

class TrajectoryBlocks {
 public:
  // `path`: a run directory or its trajectory.h5.
  explicit TrajectoryBlocks(const std::filesystem::path& path);
  const TrajectoryReader& reader() const { return reader_; }
  const std::string& path() const { return reader_.path(); }
  std::int64_t frames() const { return reader_.frames(); }
  std::int64_t grains() const { return reader_.grains(); }
  // vx and vy of frames [frame, frame + frames) of grains [first, first + count), row-major
  // [frame][grain][2], into out[0, 2 frames count). The dataset stays open between calls. For
  // whole chunk columns it has no chunk cache: HDF5 then reads each chunk straight from the file
  // into `out`, in one piece (whole rows of a chunk are one piece in both). Narrower blocks (the
  // last, partial column; blocks of a few grains) go through a cache of two chunks instead: one
  // read of a chunk and a copy of its rows, not a read per row. Not for concurrent calls (HDF5
  // is not thread-safe).
  void velocities(std::int64_t frame, std::int64_t frames, std::int64_t first, std::int64_t count, double* out) const;
  // The velocity dataset's chunk in the first segment (docs/STORAGE.md's Tc x Gc); zeros when it
  // cannot be told.
  struct Chunk {
    std::int64_t frames = 0, grains = 0;
  };
  Chunk velocity_chunk() const;
  // The frames of each sealed segment, in order (/granflow/segments/frames).
  std::vector<std::int64_t> segment_frames() const;
  // One frame's positions, (x, y) interleaved, of all grains.
  std::vector<double> positions(std::int64_t frame) const;
  // One frame's walls: [bottom, top][x shift, y of the wall line].
  std::vector<double> wall_positions(std::int64_t frame) const;
  // /h5md/creator @version (code version and git commit of the run); empty when absent.
  std::string creator_version() const;

 private:
  std::vector<double> read(const std::string& dataset, const std::vector<hsize_t>& start,
                           const std::vector<hsize_t>& count) const;
  TrajectoryReader reader_;
  h5::File file_;
  mutable h5::Handle velocity_, velocity_cached_;  // opened by the first velocities()
  mutable Chunk chunk_;
};

}  // namespace granflow::analyze
