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
  // Component 0 (vx) or 1 (vy) of grains [first, first + count) at every frame, row-major [frame][grain].
  std::vector<double> velocity_component(int component, std::int64_t first, std::int64_t count) const;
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
};

}  // namespace granflow::analyze
