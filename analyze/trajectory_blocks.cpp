#include "trajectory_blocks.hpp"

#include <fmt/format.h>

#include "error.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

TrajectoryBlocks::TrajectoryBlocks(const fs::path& path)
    : reader_(path), file_(h5::File::open_read(fs::is_directory(path) ? path / kTrajectoryFile : path)) {}

std::vector<double> TrajectoryBlocks::read(const std::string& dataset, const std::vector<hsize_t>& start,
                                           const std::vector<hsize_t>& count) const {
  auto fail = [&](const char* what) {
    return IoError(fmt::format("HDF5: cannot {} {} in '{}'", what, dataset, file_.path()));
  };
  h5::Handle ds(H5Dopen2(file_.id(), dataset.c_str(), H5P_DEFAULT));
  if (ds.id() < 0) throw fail("open");
  h5::Handle space(H5Dget_space(ds.id()));
  if (space.id() < 0) throw fail("get the space of");
  const int rank = H5Sget_simple_extent_ndims(space.id());
  if (rank != static_cast<int>(start.size()))
    throw InputError(fmt::format("'{}': {} has rank {}, expected {}", file_.path(), dataset, rank, start.size()));
  std::vector<hsize_t> dims(start.size());
  H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
  for (std::size_t k = 0; k < dims.size(); ++k)
    if (start[k] + count[k] > dims[k])
      throw InputError(fmt::format("'{}': {} is too small (dimension {} is {}, {} needed)", file_.path(), dataset, k,
                                   dims[k], start[k] + count[k]));
  if (H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr) < 0)
    throw fail("select in");
  hsize_t n = 1;
  for (hsize_t c : count) n *= c;
  std::vector<double> out(n);
  if (n == 0) return out;
  h5::Handle mem(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
  if (H5Dread(ds.id(), H5T_NATIVE_DOUBLE, mem.id(), space.id(), H5P_DEFAULT, out.data()) < 0) throw fail("read");
  return out;
}

std::vector<double> TrajectoryBlocks::velocity_component(int component, std::int64_t first, std::int64_t count) const {
  if (component < 0 || component > 1) throw InputError(fmt::format("velocity component {} (0 or 1)", component));
  if (first < 0 || count < 0 || first + count > grains())
    throw InputError(fmt::format("grains {} to {} do not exist (0 to {})", first, first + count - 1, grains() - 1));
  return read("/particles/bulk/velocity/value", {0, static_cast<hsize_t>(first), static_cast<hsize_t>(component)},
              {static_cast<hsize_t>(frames()), static_cast<hsize_t>(count), 1});
}

std::vector<double> TrajectoryBlocks::positions(std::int64_t frame) const {
  if (frame < 0 || frame >= frames()) throw InputError(fmt::format("frame {} does not exist (0 to {})", frame, frames() - 1));
  return read("/particles/bulk/position/value", {static_cast<hsize_t>(frame), 0, 0},
              {1, static_cast<hsize_t>(grains()), 2});
}

std::vector<double> TrajectoryBlocks::wall_positions(std::int64_t frame) const {
  if (frame < 0 || frame >= frames()) throw InputError(fmt::format("frame {} does not exist (0 to {})", frame, frames() - 1));
  return read("/particles/walls/position/value", {static_cast<hsize_t>(frame), 0, 0}, {1, 2, 2});
}

std::string TrajectoryBlocks::creator_version() const {
  try {
    return h5::read_string_attribute(file_, "/h5md/creator", "version");
  } catch (const std::exception&) {
    return "";
  }
}

}  // namespace granflow::analyze
