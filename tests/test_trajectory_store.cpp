// The trajectory store's write path (common/trajectory_store.cpp) against values known in advance:
// every per-frame dataset, through trajectory.h5, with segments whose ends cut a chunk row,
// several chunk columns with a partial last one, the direct writes into the chunks' places
// (uncompressed, handed over about every 3 MiB) and HDF5's own filtered writes (compressed) alike,
// with staging memory of the writer's own or passed from one segment to the next.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <fcntl.h>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "error.hpp"
#include "h5.hpp"
#include "file_support.hpp"
#include "parameter_options.hpp"
#include "parameters.hpp"
#include "trajectory_store.hpp"
#include "uncached_writes.hpp"

namespace granflow {
namespace {

namespace fs = std::filesystem;

// A value for (dataset, frame, grain, component) that no other element has.
double value(int dataset, std::int64_t frame, std::int64_t grain, int component) {
  return dataset * 1e7 + static_cast<double>(frame) * 1e3 + static_cast<double>(grain) + 0.25 * component;
}

struct Store {
  std::int64_t grains = 300;  // 256 + 44: two chunk columns at 256 frames per chunk
  std::int64_t frame_chunk = 256;
  std::vector<std::int64_t> segment_frames{600, 10};  // 2 rows + 88 frames; then 10 frames
  std::vector<std::int64_t> segment_samples{5, 2};   // observable samples per segment
  bool compress = false;
  bool shared_memory = false;  // one StagingMemory for all segments, as RunStore does
  std::function<void()> after_sealing;  // once every segment is sealed, before anything is read
};

std::vector<std::int32_t> read_int32_dataset(const h5::File& f, const std::string& path) {
  h5::Handle ds(H5Dopen2(f.id(), path.c_str(), H5P_DEFAULT));
  h5::Handle space(H5Dget_space(ds.id()));
  std::vector<std::int32_t> v(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space.id())));
  EXPECT_GE(H5Dread(ds.id(), H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0) << path;
  return v;
}

void write_and_check(const fs::path& dir, const Store& s) {
  fs::create_directories(dir / kSegmentDir);
  StoreSchema schema;
  schema.grains = s.grains;
  schema.profile_bins = 4;
  schema.frame_chunk = s.frame_chunk;
  schema.compress = s.compress;
  const std::size_t n = static_cast<std::size_t>(s.grains);
  std::vector<double> x(n), y(n), vx(n), vy(n), w(n);
  std::vector<std::int32_t> image(n);
  std::vector<SegmentExtent> extents;
  std::int64_t frame = 0, sample = 0;
  StagingMemory memory(schema);
  for (std::size_t seg = 0; seg < s.segment_frames.size(); ++seg) {
    SegmentWriter writer(dir / segment_name(static_cast<std::int64_t>(seg)), schema,
                         s.shared_memory ? &memory : nullptr);
    for (std::int64_t t = 0; t < s.segment_frames[seg]; ++t, ++frame) {
      for (std::size_t i = 0; i < n; ++i) {
        const auto g = static_cast<std::int64_t>(i);
        x[i] = value(0, frame, g, 0), y[i] = value(0, frame, g, 1);
        vx[i] = value(1, frame, g, 0), vy[i] = value(1, frame, g, 1);
        w[i] = value(2, frame, g, 0);
        image[i] = static_cast<std::int32_t>(frame * 1000 + g);
      }
      Frame f;
      f.step = 7 * frame;
      f.time = 0.5 * static_cast<double>(frame);
      f.strain = 1e-3 * static_cast<double>(frame);
      f.x = x.data(), f.y = y.data(), f.vx = vx.data(), f.vy = vy.data(), f.w = w.data(), f.image = image.data();
      for (int wall = 0; wall < 2; ++wall)
        for (int c = 0; c < 2; ++c) {
          f.wall_position[wall][c] = value(3, frame, wall, c);
          f.wall_velocity[wall][c] = value(4, frame, wall, c);
        }
      writer.append_frame(f);
    }
    if (seg < s.segment_samples.size()) {
      ObservableSeries samples;
      samples.profile_bins = schema.profile_bins;
      for (std::int64_t k = 0; k < s.segment_samples[seg]; ++k, ++sample) {
        std::vector<double> scalars(samples.values.size()), profile(4);
        for (std::size_t o = 0; o < scalars.size(); ++o) scalars[o] = value(5, sample, static_cast<std::int64_t>(o), 0);
        for (std::size_t b = 0; b < profile.size(); ++b) profile[b] = value(6, sample, static_cast<std::int64_t>(b), 0);
        samples.append(11 * sample, 0.25 * static_cast<double>(sample), 2e-3 * static_cast<double>(sample), scalars, profile);
      }
      writer.append_samples(samples, 0);
    }
    writer.seal();
    extents.push_back({writer.frames(), writer.samples()});
  }
  if (s.after_sealing) s.after_sealing();
  TrajectoryHeader h;
  Parameters run;  // (every key of a run.ini, with a seed past int64)
  run.seed = 18446744073709551615u;
  h.run_ini = to_ini(run);
  h.parameter_hash = "0";
  h.creator_version = "test";
  h.lx = 10, h.ly_compacted = 10, h.time_step = 0.5;
  h.diameters.assign(n, 1.0);
  h.masses.assign(n, 1.0);
  h.wall_diameters.assign(4, 1.0);
  h.wall_offsets.assign(8, 0.0);
  h.schema = schema;
  write_trajectory_index(dir, h, extents);
  // Every dataset of every sealed segment sums to its checksum (staged by one or more threads).
  for (std::size_t seg = 0; seg < s.segment_frames.size(); ++seg) {
    const SegmentCheck check = check_segment_data(dir / segment_name(static_cast<std::int64_t>(seg)));
    EXPECT_TRUE(check.checksummed) << seg;
    EXPECT_TRUE(check.mismatched.empty()) << seg << ": " << (check.mismatched.empty() ? "" : check.mismatched[0]);
  }

  const std::int64_t frames = frame;
  const TrajectoryReader reader(dir);
  ASSERT_EQ(reader.frames(), frames);
  for (std::int64_t t = 0; t < frames; ++t) ASSERT_EQ(reader.frame_steps()[static_cast<std::size_t>(t)], 7 * t);
  const h5::File f = h5::File::open_read(dir / kTrajectoryFile);
  // The reader takes the frames' steps and the observables from the segments themselves: the
  // same as the virtual datasets give (other readers, h5py), value for value.
  EXPECT_EQ(reader.frame_steps(), h5::read_int64s(f, "/particles/bulk/position/step"));
  const ObservableSeries observed = reader.observables(), mapped = read_observables(f);
  ASSERT_EQ(observed.samples(), static_cast<std::size_t>(sample));
  EXPECT_EQ(observed.step, mapped.step);
  EXPECT_EQ(observed.time, mapped.time);
  EXPECT_EQ(observed.strain, mapped.strain);
  EXPECT_EQ(observed.values, mapped.values);
  EXPECT_EQ(observed.profile_bins, mapped.profile_bins);
  EXPECT_EQ(observed.velocity_profile, mapped.velocity_profile);
  for (std::int64_t k = 0; k < sample; ++k) {
    EXPECT_EQ(observed.step[static_cast<std::size_t>(k)], 11 * k);
    EXPECT_EQ(observed.values.back()[static_cast<std::size_t>(k)],
              value(5, k, static_cast<std::int64_t>(observed.values.size() - 1), 0));
    EXPECT_EQ(observed.velocity_profile[static_cast<std::size_t>(4 * k + 3)], value(6, k, 3, 0));
  }
  // Each run.ini entry under /parameters as its value's type.
  const auto attribute_type = [&](const char* name) {
    const hid_t a = H5Aopen_by_name(f.id(), "/parameters", name, H5P_DEFAULT, H5P_DEFAULT);
    EXPECT_GE(a, 0) << name;
    const hid_t t = H5Aget_type(a);
    const std::pair<H5T_class_t, H5T_sign_t> type{H5Tget_class(t), H5Tget_sign(t)};
    H5Tclose(t), H5Aclose(a);
    return type;
  };
  for (const auto& [key, value] : ini_entries(h.run_ini)) {
    const bool integer = std::ranges::find(kIntegerKeys, key, [](const char* k) { return std::string(k); }) !=
                         std::end(kIntegerKeys);
    const auto type = attribute_type(key.c_str());
    if (key == "seed") EXPECT_EQ(type, std::make_pair(H5T_INTEGER, H5T_SGN_NONE));
    else if (integer) EXPECT_EQ(type, std::make_pair(H5T_INTEGER, H5T_SGN_2)) << key;
    else if (value == "auto") EXPECT_EQ(type.first, H5T_STRING) << key;
    else EXPECT_EQ(type.first, H5T_FLOAT) << key << " = " << value;
  }
  EXPECT_EQ(attribute_type("grains"), std::make_pair(H5T_INTEGER, H5T_SGN_2));
  EXPECT_EQ(attribute_type("mu-p").first, H5T_FLOAT);
  EXPECT_EQ(attribute_type("pre-strain").first, H5T_STRING);
  EXPECT_EQ(attribute_type("hash").first, H5T_STRING);
  const auto whole = [&](const std::string& path, hsize_t rows, hsize_t components) {
    return h5::read_block(f, path, {0, 0, 0}, {static_cast<hsize_t>(frames), rows, components});
  };
  struct Per {
    const char* path;
    int dataset;
    hsize_t rows, components;
  };
  for (const Per& d : {Per{"/particles/bulk/position/value", 0, n, 2}, Per{"/particles/bulk/velocity/value", 1, n, 2},
                       Per{"/particles/walls/position/value", 3, 2, 2}, Per{"/particles/walls/velocity/value", 4, 2, 2}}) {
    const std::vector<double> v = whole(d.path, d.rows, d.components);
    std::size_t wrong = 0, k = 0;
    for (std::int64_t t = 0; t < frames; ++t)
      for (hsize_t g = 0; g < d.rows; ++g)
        for (hsize_t c = 0; c < d.components; ++c, ++k)
          wrong += v[k] != value(d.dataset, t, static_cast<std::int64_t>(g), static_cast<int>(c));
    EXPECT_EQ(wrong, 0u) << d.path;
  }
  const std::vector<double> omega =
      h5::read_block(f, "/particles/bulk/angular_velocity/value", {0, 0}, {static_cast<hsize_t>(frames), n});
  const std::vector<std::int32_t> images = read_int32_dataset(f, "/particles/bulk/image/value");
  ASSERT_EQ(images.size(), static_cast<std::size_t>(frames) * n * 2);
  std::size_t wrong_omega = 0, wrong_image = 0;
  for (std::int64_t t = 0; t < frames; ++t)
    for (std::size_t g = 0; g < n; ++g) {
      const std::size_t k = static_cast<std::size_t>(t) * n + g;
      wrong_omega += omega[k] != value(2, t, static_cast<std::int64_t>(g), 0);
      wrong_image += images[2 * k] != t * 1000 + static_cast<std::int64_t>(g) || images[2 * k + 1] != 0;
    }
  EXPECT_EQ(wrong_omega, 0u);
  EXPECT_EQ(wrong_image, 0u);
  // The reader's one-grain series crosses both segments and all chunk rows of the last column.
  const std::vector<double> series = reader.grain_velocity_series(s.grains - 1);
  ASSERT_EQ(series.size(), static_cast<std::size_t>(2 * frames));
  for (std::int64_t t = 0; t < frames; ++t) {
    EXPECT_EQ(series[2 * t], value(1, t, s.grains - 1, 0)) << t;
    EXPECT_EQ(series[2 * t + 1], value(1, t, s.grains - 1, 1)) << t;
  }
}

class TrajectoryStore : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("granflow-store-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  // Writes, checks and seals one segment of 40 frames; the file offset of its first velocity chunk.
  haddr_t one_sealed_segment_and_its_first_velocity_chunk() {
    Store s;
    s.segment_frames = {40};
    write_and_check(dir_, s);
    return testing::first_chunk_address(dir_ / segment_name(0), "/particles/bulk/velocity/value");
  }
  fs::path dir_;
};

// The position chunk of segment `segment` at chunk row `row` and grains 256..299 (the second
// chunk column of 300 grains, 256 x 256 x 2 doubles): its first `frames` frames are the data of
// frames `first_frame`..., the rest is file space never written (zeros), not what the staging
// buffers held before.
void expect_last_column_chunk(const fs::path& dir, std::int64_t segment, hsize_t row, std::size_t frames,
                              std::int64_t first_frame) {
  const h5::File seg = h5::File::open_read(dir / segment_name(segment));
  h5::Handle ds(H5Dopen2(seg.id(), "/particles/bulk/position/value", H5P_DEFAULT));
  std::vector<double> chunk(256 * 256 * 2, -1.0);
  const hsize_t offset[3] = {row, 256, 0};
  std::uint32_t filters = 0;
  ASSERT_GE(H5Dread_chunk(ds.id(), H5P_DEFAULT, offset, &filters, chunk.data()), 0);
  std::size_t data = 0, zeros = 0;
  for (std::size_t f = 0; f < 256; ++f)
    for (std::size_t g = 0; g < 256; ++g)
      for (int c = 0; c < 2; ++c) {
        const double v = chunk[(f * 256 + g) * 2 + c];
        if (f < frames && g < 44)
          data += v == value(0, first_frame + static_cast<std::int64_t>(f), 256 + static_cast<std::int64_t>(g), c);
        else zeros += v == 0.0 && !std::signbit(v);
      }
  EXPECT_EQ(data, frames * 44 * 2) << "segment " << segment << " row " << row;
  EXPECT_EQ(zeros, 256u * 256 * 2 - frames * 44 * 2) << "segment " << segment << " row " << row;
}

// Where each stored chunk of dataset `ds` lies in its file (a failure for a chunk HDF5 does not
// describe, which ends the list).
struct ChunkPlace {
  haddr_t address;
  hsize_t size;
};
std::vector<ChunkPlace> chunk_places(const h5::Handle& ds, const char* path) {
  h5::Handle space(H5Dget_space(ds.id()));
  hsize_t n = 0;
  EXPECT_GE(H5Dget_num_chunks(ds.id(), space.id(), &n), 0) << path;
  std::vector<ChunkPlace> chunks;
  for (hsize_t c = 0; c < n; ++c) {
    haddr_t address = HADDR_UNDEF;
    hsize_t size = 0, offset[3] = {};
    unsigned filters = 0;
    if (H5Dget_chunk_info(ds.id(), space.id(), c, offset, &filters, &address, &size) < 0) {
      ADD_FAILURE() << path << ": no chunk " << c;
      break;
    }
    chunks.push_back({address, size});
  }
  return chunks;
}

// Every chunk of the per-grain datasets of a segment starts on a 4 KiB page (so that a frame's
// slice of a chunk, in whole pages, can be written around the page cache); returns their chunk
// shapes' grains.
std::vector<hsize_t> expect_chunks_on_pages(const fs::path& dir, std::int64_t segment) {
  const h5::File seg = h5::File::open_read(dir / segment_name(segment));
  std::vector<hsize_t> grains;
  for (const char* path : {"/particles/bulk/position/value", "/particles/bulk/velocity/value",
                           "/particles/bulk/angular_velocity/value", "/particles/bulk/image/value"}) {
    h5::Handle ds(H5Dopen2(seg.id(), path, H5P_DEFAULT));
    const std::vector<ChunkPlace> chunks = chunk_places(ds, path);
    EXPECT_GT(chunks.size(), 0u) << path;
    for (std::size_t c = 0; c < chunks.size(); ++c)
      EXPECT_EQ(chunks[c].address % 4096, 0u) << path << " chunk " << c << " at " << chunks[c].address;
    h5::Handle dcpl(H5Dget_create_plist(ds.id()));
    hsize_t shape[3] = {};
    EXPECT_GE(H5Pget_chunk(dcpl.id(), 3, shape), 2);
    grains.push_back(shape[1]);
  }
  return grains;
}

TEST_F(TrajectoryStore, DirectChunkWritesReadBackExactly) {
  write_and_check(dir_, Store{});
  // 256 grains of 16 bytes and 300 (all) of 8 per chunk at 256 frames: the position and
  // velocity slices fill a page per frame, the others (300 x 8 bytes) are written through the cache.
  EXPECT_EQ(expect_chunks_on_pages(dir_, 0), (std::vector<hsize_t>{256, 256, 300, 300}));
  // The segment holds whole chunks: 3 chunk rows x 2 columns of 256 x 256 x 2 doubles.
  const h5::File seg = h5::File::open_read(dir_ / segment_name(0));
  h5::Handle ds(H5Dopen2(seg.id(), "/particles/bulk/position/value", H5P_DEFAULT));
  EXPECT_EQ(H5Dget_storage_size(ds.id()), 6u * 256 * 256 * 2 * 8);
  expect_last_column_chunk(dir_, 0, 512, 88, 512);  // frames 512..599 of a row of 256
}

// How many of the pages of dataset `path`'s chunks in a segment file are in the page cache, of
// how many.
std::pair<std::size_t, std::size_t> cached_chunk_pages(const fs::path& segment, const char* path) {
  std::vector<ChunkPlace> chunks;
  {
    const h5::File seg = h5::File::open_read(segment);  // (metadata only: no chunk is read)
    h5::Handle ds(H5Dopen2(seg.id(), path, H5P_DEFAULT));
    chunks = chunk_places(ds, path);
  }
  const int fd = ::open(segment.c_str(), O_RDONLY);
  EXPECT_GE(fd, 0);
  const std::vector<bool> in = testing::pages_in_cache(fd, static_cast<std::size_t>(fs::file_size(segment)));
  ::close(fd);
  std::size_t cached = 0, pages = 0;
  for (const ChunkPlace& chunk : chunks)
    for (haddr_t p = chunk.address / 4096; p < (chunk.address + chunk.size + 4095) / 4096 && p < in.size(); ++p, ++pages)
      cached += in[p] ? 1 : 0;
  return {cached, pages};
}

TEST_F(TrajectoryStore, WholePageFramesGoAroundThePageCache) {
  fs::create_directories(dir_);
  {
    UncachedWrites probe;  // can this file system write around the cache at all?
    const fs::path file = dir_ / "probe";
    ::close(::open(file.c_str(), O_WRONLY | O_CREAT, 0644));
    probe.open(file);
    if (!probe.available()) GTEST_SKIP() << "no O_DIRECT (or AIO) for " << dir_;
  }
  Store s;  // 300 grains: positions and velocities 256 per chunk (a page a frame), the others 300
  s.segment_frames = {600};
  s.after_sealing = [&] {
    const fs::path seg = dir_ / "run" / segment_name(0);
    for (const char* path : {"/particles/bulk/position/value", "/particles/bulk/velocity/value"}) {
      const auto [cached, pages] = cached_chunk_pages(seg, path);
      EXPECT_EQ(pages, 6u * 256 * 256 * 16 / 4096) << path;  // 3 rows x 2 columns of chunks
      EXPECT_EQ(cached, 0u) << path << ": " << cached << " of " << pages << " pages in the page cache";
    }
    // 300 x 8 bytes a frame: not whole pages, written through the cache.
    const auto [cached, pages] = cached_chunk_pages(seg, "/particles/bulk/angular_velocity/value");
    EXPECT_GT(cached, pages / 2) << cached << " of " << pages;
  };
  write_and_check(dir_ / "run", s);
}

TEST_F(TrajectoryStore, StagingMemoryPassedToTheNextSegmentLeavesNothingBehind) {
  Store s;
  s.shared_memory = true;
  s.segment_frames = {600, 10, 300};  // the later segments stage over the earlier's frames
  write_and_check(dir_, s);
  // Segment 2's second row holds 44 frames; its buffers held frames of segment 0 before.
  expect_last_column_chunk(dir_, 2, 256, 44, 610 + 256);
}

TEST_F(TrajectoryStore, SealsRightAfterAMidRowHandOff) {
  Store s;  // 300 grains: a hand-off window of 217 frames (3 MiB / (300 x 48 + the walls' 64 bytes))
  s.shared_memory = true;
  s.segment_frames = {230, 17, 218, 1};  // 217 + 13 sealed; 17 (none); one hand-off + 1; 1
  write_and_check(dir_, s);
  expect_last_column_chunk(dir_, 0, 0, 230, 0);
  expect_last_column_chunk(dir_, 2, 0, 218, 247);
}

TEST_F(TrajectoryStore, SealsExactlyAtTheEdgesOfHandOffWindows) {
  Store s;  // 300 grains, windows of 217 frames in rows of 256
  s.shared_memory = true;
  s.segment_frames = {217, 256 + 217, 1, 256};  // sealed with nothing staged since the last hand-off
  write_and_check(dir_, s);
  Store t;  // 3700 grains, windows of 17 frames in rows of 64 (the last window of a row 13)
  t.grains = 3700;
  t.frame_chunk = 64;
  t.shared_memory = true;
  t.segment_frames = {17, 34, 51, 64 + 51, 63, 65, 1};
  write_and_check(dir_ / "3700", t);
}

TEST_F(TrajectoryStore, ManyHandOffsPerRowAndFourChunkColumns) {
  Store s;
  s.grains = 3700;  // 4 columns of 1024 grains at 64 frames per chunk; a hand-off every 17 frames
  s.frame_chunk = 64;
  s.shared_memory = true;
  s.segment_frames = {150, 35};
  write_and_check(dir_, s);
  // 2^20 / (64 x 16 bytes) and 2^20 / (64 x 8 bytes) grains: whole pages per frame.
  EXPECT_EQ(expect_chunks_on_pages(dir_, 1), (std::vector<hsize_t>{1024, 1024, 2048, 2048}));
}

TEST_F(TrajectoryStore, ChunkBlocksAreWholePagesPerFrameWhereTheyCanBe) {
  Store s;  // 2^20 / (100 x 16 bytes) = 655 grains, rounded down to 512 (2 pages per frame)
  s.grains = 3700;
  s.frame_chunk = 100;
  s.shared_memory = true;
  s.segment_frames = {130, 7};
  write_and_check(dir_, s);
  EXPECT_EQ(expect_chunks_on_pages(dir_, 0), (std::vector<hsize_t>{512, 512, 1024, 1024}));
}

#ifdef _OPENMP
TEST_F(TrajectoryStore, StagingSharedByThreadsWhoseRangesCutTheChunks) {
  const int before = omp_get_max_threads();
  omp_set_num_threads(3);  // grains 0-99, 100-199, 200-299: the third range cuts the chunk at 256
  write_and_check(dir_, Store{});
  Store s;  // and with many hand-off windows per row (17 frames in rows of 64), ranges of 1234 grains
  s.grains = 3700;
  s.frame_chunk = 64;
  s.shared_memory = true;
  s.segment_frames = {150, 35, 17};
  write_and_check(dir_ / "3700", s);
  omp_set_num_threads(before);
}
#endif

TEST_F(TrajectoryStore, AFailedWriteLeavesTheSegmentRefusingEveryLaterCall) {
  const testing::SmallFileLimit limit(1u << 20);  // writes past 1 MiB fail (EFBIG) while it holds
  fs::create_directories(dir_ / kSegmentDir);
  StoreSchema schema;
  schema.grains = 300;
  schema.profile_bins = 4;
  schema.frame_chunk = 256;
  std::vector<double> zeros(300, 0.0);
  std::vector<std::int32_t> images(300, 0);
  Frame f;
  f.x = f.y = f.vx = f.vy = f.w = zeros.data();
  f.image = images.data();
  std::string first_error;
  {
    SegmentWriter writer(dir_ / segment_name(0), schema);
    for (int t = 0; t < 600 && first_error.empty(); ++t) {
      f.step = t;
      try {
        writer.append_frame(f);
      } catch (const IoError& e) {
        first_error = e.what();
      }
    }
    if (first_error.empty()) {
      try {
        writer.seal();
      } catch (const IoError& e) {
        first_error = e.what();
      }
    }
    EXPECT_NE(first_error.find("File too large"), std::string::npos) << first_error;
    // Rows are missing now: neither more frames nor a seal may pass as a complete segment.
    EXPECT_THROW(writer.append_frame(f), IoError);
    EXPECT_THROW(writer.seal(), IoError);
  }
}

TEST_F(TrajectoryStore, CompressedWritesReadBackExactly) {
  Store s;
  s.compress = true;
  s.shared_memory = true;
  write_and_check(dir_, s);
}

// A bit flipped in a sealed segment's raw data (which HDF5 does not check) is found by the
// checksum of the dataset it belongs to, and only there.
TEST_F(TrajectoryStore, AFlippedBitIsFoundByItsDatasetsChecksum) {
  Store s;
  s.segment_frames = {300, 20};
  write_and_check(dir_, s);
  const fs::path seg = dir_ / segment_name(0);
  const haddr_t chunk = testing::first_chunk_address(seg, "/particles/bulk/velocity/value");
  ASSERT_NE(chunk, HADDR_UNDEF);
  testing::corrupt_byte(seg, chunk + 100);
  const SegmentCheck check = check_segment_data(seg);
  EXPECT_TRUE(check.checksummed);
  EXPECT_EQ(check.mismatched, std::vector<std::string>{"/particles/bulk/velocity/value"});
  EXPECT_TRUE(check_segment_data(dir_ / segment_name(1)).mismatched.empty());
  // A dataset's checksum removed from a segment that has the checksums' kind: damage, named.
  {
    const hid_t f = H5Fopen(seg.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    for (const char* path : {"/particles/bulk/position/step", "/particles/bulk/velocity/value"})
      EXPECT_GE(H5Adelete_by_name(f, path, kChecksumAttribute, H5P_DEFAULT), 0);
    H5Fclose(f);
  }
  const SegmentCheck removed = check_segment_data(seg);
  EXPECT_TRUE(removed.checksummed);
  ASSERT_EQ(removed.mismatched.size(), 2u);
  EXPECT_NE(removed.mismatched[0].find("(its checksum is missing"), std::string::npos) << removed.mismatched[0];
  // The kind removed from a segment whose datasets carry checksums: damage, named.
  const fs::path other = dir_ / segment_name(1);
  testing::remove_checksum_kind(other);
  const SegmentCheck no_kind = check_segment_data(other);
  EXPECT_TRUE(no_kind.checksummed);
  ASSERT_EQ(no_kind.mismatched.size(), 1u);
  EXPECT_NE(no_kind.mismatched[0].find("granflow_checksum_kind is missing"), std::string::npos) << no_kind.mismatched[0];
  // A segment without any (sealed before checksums) is not compared.
  testing::strip_checksums(other);
  EXPECT_FALSE(check_segment_data(other).checksummed);
}

// Two sign bits flipped in two elements (each flip adds 2^63 to a plain weighted sum: together
// nothing) change the checksum too.
TEST_F(TrajectoryStore, TwoFlippedSignBitsAreFound) {
  const fs::path seg = dir_ / segment_name(0);
  const haddr_t chunk = one_sealed_segment_and_its_first_velocity_chunk();
  ASSERT_NE(chunk, HADDR_UNDEF);
  for (const haddr_t element : {haddr_t{3}, haddr_t{57}})  // byte 7 of a little-endian double: its sign bit
    testing::corrupt_byte(seg, chunk + 8 * element + 7, 0x80);
  EXPECT_EQ(check_segment_data(seg).mismatched, std::vector<std::string>{"/particles/bulk/velocity/value"});
}

// Data in the wrong place (two grains' velocities swapped, as a chunk written at another's
// address would leave them) changes the checksum too: it weighs each element by its place.
TEST_F(TrajectoryStore, SwappedDataIsFoundByItsDatasetsChecksum) {
  const fs::path seg = dir_ / segment_name(0);
  const haddr_t chunk = one_sealed_segment_and_its_first_velocity_chunk();
  ASSERT_NE(chunk, HADDR_UNDEF);
  {
    std::fstream io(seg, std::ios::in | std::ios::out | std::ios::binary);
    char a[16], b[16];
    io.seekg(static_cast<std::streamoff>(chunk));
    io.read(a, 16);
    io.read(b, 16);
    ASSERT_NE(std::string(a, 16), std::string(b, 16));
    io.seekp(static_cast<std::streamoff>(chunk));
    io.write(b, 16);
    io.write(a, 16);
  }
  EXPECT_EQ(check_segment_data(seg).mismatched, std::vector<std::string>{"/particles/bulk/velocity/value"});
}

TEST_F(TrajectoryStore, FewGrainsAndOneFrameSegments) {
  Store s;
  s.grains = 3;
  s.frame_chunk = 4;
  s.segment_frames = {1, 4, 9, 1};
  s.segment_samples = {3, 0, 2, 1};  // (a segment without samples between two with them)
  write_and_check(dir_, s);
}

TEST_F(TrajectoryStore, SegmentsWithSamplesButNoFramesAndTheReverse) {
  Store s;
  s.grains = 3;
  s.frame_chunk = 4;
  s.segment_frames = {4, 0, 3, 2};
  s.segment_samples = {0, 2, 1, 0};  // (the first without samples; one with samples and no frames)
  write_and_check(dir_, s);
}

}  // namespace
}  // namespace granflow
