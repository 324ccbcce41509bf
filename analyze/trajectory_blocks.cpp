#include "trajectory_blocks.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "error.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

TrajectoryBlocks::TrajectoryBlocks(const fs::path& path)
    : reader_(path), file_(h5::File::open_read(trajectory_file(path))) {}

std::vector<double> TrajectoryBlocks::read(const std::string& dataset, const std::vector<hsize_t>& start,
                                           const std::vector<hsize_t>& count) const {
  // No chunk cache: these reads take a row or two of each chunk they touch, which HDF5 then
  // reads alone instead of the whole chunk (one frame's positions: 15 x 4 KiB instead of 15 MiB).
  h5::Handle access(H5Pcreate(H5P_DATASET_ACCESS));
  if (access.id() < 0 || H5Pset_chunk_cache(access.id(), 0, 0, 1.0) < 0)
    throw IoError(fmt::format("HDF5: cannot make an access list for {} in '{}'", dataset, file_.path()));
  return h5::read_block(file_, dataset, start, count, access.id());
}

void TrajectoryBlocks::velocities(std::int64_t frame, std::int64_t frames, std::int64_t first, std::int64_t count,
                                  double* out) const {
  const std::string dataset = "/particles/bulk/velocity/value";
  if (first < 0 || count < 0 || first + count > grains())
    throw InputError(fmt::format("grains {} to {} do not exist (0 to {})", first, first + count - 1, grains() - 1));
  if (frame < 0 || frames < 0 || frame + frames > this->frames())
    throw InputError(fmt::format("frames {} to {} do not exist (0 to {})", frame, frame + frames - 1, this->frames() - 1));
  auto fail = [&](const char* what) {
    return IoError(fmt::format("HDF5: cannot {} {} in '{}'", what, dataset, file_.path()));
  };
  if (velocity_.id() < 0) {
    chunk_ = velocity_chunk();
    // No chunk cache for whole chunk columns (a virtual dataset hands its access list on to its
    // source datasets): through the cache a chunk is read into the cache and then copied out.
    auto open = [&](std::size_t cache_bytes) {
      h5::Handle access(H5Pcreate(H5P_DATASET_ACCESS));
      if (access.id() < 0 || H5Pset_chunk_cache(access.id(), 521, cache_bytes, 1.0) < 0)
        throw fail("make an access list for");
      h5::Handle ds(H5Dopen2(file_.id(), dataset.c_str(), access.id()));
      if (ds.id() < 0) throw fail("open");
      return ds;
    };
    h5::Handle ds = open(0);
    h5::Handle space(H5Dget_space(ds.id()));
    hsize_t dims[3] = {0, 0, 0};
    if (space.id() < 0 || H5Sget_simple_extent_ndims(space.id()) != 3 || H5Sget_simple_extent_dims(space.id(), dims, nullptr) != 3)
      throw InputError(fmt::format("'{}': {} is not [frames, grains, 2]", file_.path(), dataset));
    if (dims[0] < static_cast<hsize_t>(this->frames()) || dims[1] < static_cast<hsize_t>(grains()) || dims[2] != 2)
      throw InputError(fmt::format("'{}': {} is {} x {} x {}, expected {} x {} x 2", file_.path(), dataset, dims[0], dims[1],
                                   dims[2], this->frames(), grains()));
    const std::size_t chunk_bytes = static_cast<std::size_t>(std::max<std::int64_t>(1, chunk_.frames) *
                                                             std::max<std::int64_t>(1, chunk_.grains) * 2 * sizeof(double));
    velocity_cached_ = open(std::max<std::size_t>(2 * chunk_bytes, 1u << 20));
    velocity_ = std::move(ds);
  }
  const bool whole_columns = chunk_.grains > 0 && first % chunk_.grains == 0 && count % chunk_.grains == 0;
  const hid_t ds = whole_columns ? velocity_.id() : velocity_cached_.id();
  if (frames == 0 || count == 0) return;
  h5::Handle space(H5Dget_space(ds));
  const hsize_t start[3] = {static_cast<hsize_t>(frame), static_cast<hsize_t>(first), 0};
  const hsize_t size[3] = {static_cast<hsize_t>(frames), static_cast<hsize_t>(count), 2};
  if (space.id() < 0 || H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start, nullptr, size, nullptr) < 0)
    throw fail("select in");
  h5::Handle mem(H5Screate_simple(3, size, nullptr));
  if (H5Dread(ds, H5T_NATIVE_DOUBLE, mem.id(), space.id(), H5P_DEFAULT, out) < 0) throw fail("read");
}

TrajectoryBlocks::Chunk TrajectoryBlocks::velocity_chunk() const {
  const fs::path segment = fs::path(file_.path()).parent_path() / segment_name(0);
  std::error_code ec;
  if (!fs::exists(segment, ec)) return {};
  try {
    const h5::File f = h5::File::open_read(segment);
    h5::Handle ds(H5Dopen2(f.id(), "/particles/bulk/velocity/value", H5P_DEFAULT));
    if (ds.id() < 0) return {};
    h5::Handle dcpl(H5Dget_create_plist(ds.id()));
    hsize_t chunk[3] = {0, 0, 0};
    if (dcpl.id() < 0 || H5Pget_layout(dcpl.id()) != H5D_CHUNKED || H5Pget_chunk(dcpl.id(), 3, chunk) != 3) return {};
    return {static_cast<std::int64_t>(chunk[0]), static_cast<std::int64_t>(chunk[1])};
  } catch (const std::exception&) {
    return {};
  }
}

std::vector<std::int64_t> TrajectoryBlocks::segment_frames() const {
  return h5::read_int64s(file_, "/granflow/segments/frames");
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
