// "Just reading the data from the file": the reference that `analyze autocorr`'s time is compared
// with (docs/PERFORMANCE.md). Opens a run through common/'s TrajectoryReader (which checks the
// step datasets, as analyze does) and reads the velocities of all grains (every chunk autocorr
// reads) into a buffer and discards them (the printed checksum adds the first and last value of
// each read, nothing more is done).
//
//   build/bench/read_archive RUN [--mode frames|columns|blocks|grains] [--block-grains 256] [--cache-bytes B]
//
//   frames  the whole /particles/bulk/velocity/value, vx and vy, one slab of whole
//           chunks (256 frames x all grains) at a time, in file order: every byte autocorr
//           needs, in the order it lies in the file, with a chunk cache holding one slab.
//   blocks  vy of `--block-grains` grains at every frame per read, grain blocks in order: the
//           hyperslabs `analyze autocorr` read before its read was reworked (with
//           --block-grains 512; HDF5's default chunk cache).
//   columns vx and vy of `--block-grains` grains (whole 256-grain chunk columns) at every frame
//           per read, with `--cache-bytes` of chunk cache (default 0: whole chunks go straight
//           from the file into the buffer; the last, narrower column through a 4 MiB cache):
//           the fastest plain read of the data we know, and the way `analyze autocorr` reads.
//           The default.
//   grains  TrajectoryReader::grain_velocity_series of every grain, one after the other.
#include <fmt/format.h>
#include <sys/mman.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "h5.hpp"
#include "trajectory_store.hpp"

namespace fs = std::filesystem;
using namespace granflow;

namespace {

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "read_archive: " << why << "\nusage: read_archive RUN [--mode frames|columns|blocks|grains] [--block-grains 256] [--cache-bytes B]\n";
  std::exit(2);
}

void check(herr_t st, const char* what) {
  if (st < 0) throw std::runtime_error(std::string("HDF5: cannot ") + what);
}

// One reused read buffer, as analyze's blocks are: 2 MiB aligned, advised onto transparent huge
// pages, not cleared.
struct Buffer {
  std::unique_ptr<double, decltype(&std::free)> data{nullptr, &std::free};
  std::size_t capacity = 0, size = 0;
  void resize(std::size_t n) {
    size = n;
    if (n <= capacity) return;
    constexpr std::size_t kHuge = 2u << 20;
    const std::size_t bytes = (n * sizeof(double) + kHuge - 1) / kHuge * kHuge;
    data.reset(static_cast<double*>(std::aligned_alloc(kHuge, bytes)));
    if (!data) throw std::bad_alloc();
    madvise(data.get(), bytes, MADV_HUGEPAGE);
    capacity = bytes / sizeof(double);
  }
  const double* begin() const { return data.get(); }
  const double* end() const { return data.get() + size; }
};

// Reads [start, start + count) of `ds` into `out` (resized), in native doubles.
void read_slab(hid_t ds, const std::vector<hsize_t>& start, const std::vector<hsize_t>& count, Buffer& out) {
  h5::Handle space(H5Dget_space(ds));
  check(H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr), "select");
  hsize_t n = 1;
  for (hsize_t c : count) n *= c;
  out.resize(n);
  h5::Handle mem(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
  check(H5Dread(ds, H5T_NATIVE_DOUBLE, mem.id(), space.id(), H5P_DEFAULT, out.data.get()), "read");
}

}  // namespace

int main(int argc, char** argv) {
  fs::path run;
  std::string mode = "columns";
  hsize_t block_grains = 256;
  long cache_bytes = -1;  // -1: the mode's default
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--mode" && k + 1 < argc) mode = argv[++k];
    else if (a == "--block-grains" && k + 1 < argc) block_grains = std::stoull(argv[++k]);
    else if (a == "--cache-bytes" && k + 1 < argc) cache_bytes = std::stol(argv[++k]);
    else if (a.starts_with("--")) usage("unknown option " + a);
    else if (run.empty()) run = a;
    else usage("one RUN only");
  }
  if (run.empty()) usage("RUN missing");
  if (mode != "frames" && mode != "blocks" && mode != "columns" && mode != "grains") usage("unknown mode " + mode);
  try {
    const auto started = std::chrono::steady_clock::now();
    const TrajectoryReader reader(run);
    const hsize_t frames = static_cast<hsize_t>(reader.frames()), grains = static_cast<hsize_t>(reader.grains());
    double sum = 0;
    std::size_t values = 0;
    Buffer buffer;
    if (mode == "grains") {
      for (hsize_t g = 0; g < grains; ++g) {
        const std::vector<double> v = reader.grain_velocity_series(static_cast<std::int64_t>(g));
        sum += v.front() + v.back();
        values += v.size();
      }
    } else {
      const h5::File file = h5::File::open_read(fs::is_directory(run) ? run / kTrajectoryFile : run);
      h5::Handle dapl(H5Pcreate(H5P_DATASET_ACCESS));
      const hsize_t slab_frames = 256;
      // The chunk cache (the virtual dataset passes its access list on to its sources): by default
      // one slab of chunks for `frames`, none for `columns`, HDF5's default (1 MiB) for `blocks`.
      if (mode == "frames" && cache_bytes < 0)
        cache_bytes = static_cast<long>((slab_frames * grains * 2 + (1u << 20)) * sizeof(double));
      if (mode == "columns" && cache_bytes < 0) cache_bytes = 0;
      if (cache_bytes >= 0)
        check(H5Pset_chunk_cache(dapl.id(), 12421, static_cast<std::size_t>(cache_bytes), 1.0), "set the chunk cache");
      h5::Handle ds(H5Dopen2(file.id(), "/particles/bulk/velocity/value", dapl.id()));
      if (ds.id() < 0) throw std::runtime_error("cannot open /particles/bulk/velocity/value");
      if (mode == "frames") {
        for (hsize_t t0 = 0; t0 < frames; t0 += slab_frames) {
          const hsize_t t = std::min(slab_frames, frames - t0);
          read_slab(ds.id(), {t0, 0, 0}, {t, grains, 2}, buffer);
          sum += buffer.begin()[0] + buffer.end()[-1];
          values += buffer.size;
        }
      } else if (mode == "columns") {
        // A last, narrower column goes through a cache of a few chunks (as analyze reads it): a
        // read of each chunk and a copy, instead of a read per chunk row.
        h5::Handle cached_dapl(H5Pcreate(H5P_DATASET_ACCESS));
        check(H5Pset_chunk_cache(cached_dapl.id(), 521, 4u << 20, 1.0), "set the chunk cache");
        h5::Handle cached(H5Dopen2(file.id(), "/particles/bulk/velocity/value", cached_dapl.id()));
        if (cached.id() < 0) throw std::runtime_error("cannot open /particles/bulk/velocity/value");
        for (hsize_t g0 = 0; g0 < grains; g0 += block_grains) {
          const hsize_t g = std::min(block_grains, grains - g0);
          read_slab(g == block_grains ? ds.id() : cached.id(), {0, g0, 0}, {frames, g, 2}, buffer);
          sum += buffer.begin()[0] + buffer.end()[-1];
          values += buffer.size;
        }
      } else {
        for (hsize_t g0 = 0; g0 < grains; g0 += block_grains) {
          const hsize_t g = std::min(block_grains, grains - g0);
          read_slab(ds.id(), {0, g0, 1}, {frames, g, 1}, buffer);
          sum += buffer.begin()[0] + buffer.end()[-1];
          values += buffer.size;
        }
      }
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    std::cout << fmt::format("mode={} values={} bytes={} seconds={:.3f} MB_per_s={:.0f} checksum={:.6e}\n", mode, values,
                             values * sizeof(double), seconds, values * sizeof(double) / seconds / 1e6, sum);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "read_archive: " << e.what() << "\n";
    return 1;
  }
}
