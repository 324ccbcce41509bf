#include "trajectory_store.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <pwd.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <sstream>
#include <type_traits>

#include "error.hpp"
#include "openmp_team.hpp"
#include "parameter_options.hpp"
#include "run_directory.hpp"
#include "serial_worker.hpp"
#include "text.hpp"
#include "uncached_writes.hpp"

#include <boost/align/aligned_allocator.hpp>

namespace fs = std::filesystem;

namespace granflow {

namespace {

// One dataset of the store: its path, element type and the shape of one frame or sample.
struct Spec {
  std::string path;
  hid_t type;                 // native memory and file type
  std::vector<hsize_t> inner;  // shape after the first (time) dimension
  bool per_frame;             // frames (true) or samples (false)
  bool is_step;               // an int64 step series (fill -1)
};

const char* kPosition = "/particles/bulk/position";
const char* kStrainObs = "/observables/strain";

std::vector<Spec> store_specs(const StoreSchema& s) {
  const hsize_t n = static_cast<hsize_t>(s.grains);
  std::vector<Spec> v = {
      {"/particles/bulk/position/step", H5T_NATIVE_INT64, {}, true, true},
      {"/particles/bulk/position/time", H5T_NATIVE_DOUBLE, {}, true, false},
      {"/particles/bulk/position/strain", H5T_NATIVE_DOUBLE, {}, true, false},
      {"/particles/bulk/position/value", H5T_NATIVE_DOUBLE, {n, 2}, true, false},
      {"/particles/bulk/velocity/value", H5T_NATIVE_DOUBLE, {n, 2}, true, false},
      {"/particles/bulk/angular_velocity/value", H5T_NATIVE_DOUBLE, {n}, true, false},
      {"/particles/bulk/image/value", H5T_NATIVE_INT32, {n, 2}, true, false},
      {"/particles/walls/position/value", H5T_NATIVE_DOUBLE, {2, 2}, true, false},
      {"/particles/walls/velocity/value", H5T_NATIVE_DOUBLE, {2, 2}, true, false},
      {"/observables/strain/step", H5T_NATIVE_INT64, {}, false, true},
      {"/observables/strain/time", H5T_NATIVE_DOUBLE, {}, false, false},
      {"/observables/strain/value", H5T_NATIVE_DOUBLE, {}, false, false},
  };
  for (const auto& o : observable_catalogue())
    v.push_back({fmt::format("/observables/{}/value", o.name), H5T_NATIVE_DOUBLE, {}, false, false});
  v.push_back({"/observables/velocity_profile/value", H5T_NATIVE_DOUBLE, {static_cast<hsize_t>(s.profile_bins)}, false,
               false});
  return v;
}

// The step, time (and strain) series are shared: every other element links to them (H5MD allows it).
std::vector<std::pair<std::string, std::string>> shared_links() {
  std::vector<std::pair<std::string, std::string>> links;
  for (const char* element : {"/particles/bulk/velocity", "/particles/bulk/angular_velocity", "/particles/bulk/image",
                              "/particles/walls/position", "/particles/walls/velocity"})
    for (const char* series : {"step", "time", "strain"})
      links.emplace_back(fmt::format("{}/{}", kPosition, series), fmt::format("{}/{}", element, series));
  for (const auto& o : observable_catalogue())
    for (const char* series : {"step", "time"})
      links.emplace_back(fmt::format("{}/{}", kStrainObs, series), fmt::format("/observables/{}/{}", o.name, series));
  for (const char* series : {"step", "time"})
    links.emplace_back(fmt::format("{}/{}", kStrainObs, series), fmt::format("/observables/velocity_profile/{}", series));
  return links;
}

const char* unit_of(const std::string& path) {
  if (path.ends_with("/time")) return "sqrt(m/k_n)";
  if (path.find("/position/value") != std::string::npos) return "D";
  if (path.find("/velocity/value") != std::string::npos) return "D sqrt(k_n/m)";
  if (path.find("angular_velocity/value") != std::string::npos) return "sqrt(k_n/m)";
  if (path.ends_with("/velocity_profile/value")) return "D sqrt(k_n/m)";
  return nullptr;
}

h5::Handle link_plist() {
  h5::Handle lcpl(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  return lcpl;
}

// How one dataset of a segment is laid out and staged: its shape and chunk shape, whether it is
// staged in chunk order and written into its chunks' places ("direct"), the bytes of one row
// (frame or sample) and of a staging buffer.
struct Layout {
  std::vector<hsize_t> dims, maxdims, chunk;
  bool direct = false;
  std::size_t row_bytes = 0, staging_bytes = 0;
  std::int64_t window_frames = 0;  // a direct dataset's frames per hand-off (layouts_of)
};

// The direct datasets' frames are handed to the writer thread about this many bytes at a time
// (17 frames of 3700 grains): each hand-off ends in an fdatasync, which a slow file system may
// make long, so it is sized in bytes rather than frames.
constexpr std::size_t kHandOffBytes = 3u << 20;

Layout layout_of(const Spec& s, const StoreSchema& schema) {
  const hsize_t frame_chunk = static_cast<hsize_t>(std::max<std::int64_t>(1, schema.frame_chunk));
  Layout l;
  l.dims = {0};
  l.maxdims = {H5S_UNLIMITED};
  l.chunk = {s.per_frame ? frame_chunk : 256};
  hsize_t inner_elements = 1;
  for (hsize_t d : s.inner) {
    l.dims.push_back(d);
    l.maxdims.push_back(d);
    l.chunk.push_back(d);
    inner_elements *= d;
  }
  // About 1 MiB chunks: time x (a block of grains) x components.
  if (s.inner.size() >= 1 && s.inner[0] > 1 && s.per_frame) {
    const hsize_t per_grain = inner_elements / s.inner[0] * H5Tget_size(s.type);
    hsize_t grains = std::max<hsize_t>(1, (1u << 20) / (per_grain * frame_chunk));
    // Whole pages of a chunk per frame, where a block is that large: a hand-off's frames of each
    // chunk can then be written around the page cache (write_frames).
    const hsize_t page = UncachedWrites::kAlignment;
    const hsize_t page_grains = page % per_grain == 0 ? page / per_grain : 1;
    if (grains >= page_grains) grains -= grains % page_grains;
    l.chunk[1] = std::min(s.inner[0], grains);
  } else if (s.inner.empty()) {
    l.chunk[0] = std::max<hsize_t>(l.chunk[0], 1024);
  }
  l.direct = s.per_frame && !s.inner.empty() && !schema.compress;
  l.row_bytes = H5Tget_size(s.type) * static_cast<std::size_t>(inner_elements);
  // Whole chunk rows from the start: a buffer grown frame by frame is copied at each doubling.
  // (A direct dataset's buffer is sized by layouts_of.)
  if (!l.direct) l.staging_bytes = static_cast<std::size_t>(s.per_frame ? frame_chunk : 1024) * l.row_bytes;
  return l;
}

// A direct dataset is staged one hand-off at a time: a window of window_frames frames of each of
// its chunks (the last block of grains padded to a full chunk), in two buffers that take turns
// with the writer thread: 6.4 MB at 3700 grains, 2 x max(~3 MiB, one frame) for any N,
// where buffers of a whole chunk row took 92 MB (and 2 x 256 frames of every grain) and sent
// every copy to fresh memory (PERFORMANCE.md, storage, session 7).
std::vector<Layout> layouts_of(const std::vector<Spec>& specs, const StoreSchema& schema) {
  std::vector<Layout> v;
  std::size_t frame_bytes = 0;
  for (const Spec& s : specs) {
    v.push_back(layout_of(s, schema));
    if (v.back().direct) frame_bytes += v.back().row_bytes;
  }
  const std::int64_t window = std::min<std::int64_t>(
      std::max<std::int64_t>(1, schema.frame_chunk),
      static_cast<std::int64_t>(std::max<std::size_t>(1, kHandOffBytes / std::max<std::size_t>(1, frame_bytes))));
  for (std::size_t k = 0; k < specs.size(); ++k) {
    Layout& l = v[k];
    if (!l.direct) continue;
    const hsize_t blocks = (specs[k].inner[0] + l.chunk[1] - 1) / l.chunk[1];
    l.window_frames = window;
    l.staging_bytes = static_cast<std::size_t>(blocks * static_cast<hsize_t>(window) * l.chunk[1]) *
                      (l.row_bytes / specs[k].inner[0]);
  }
  return v;
}

}  // namespace

namespace {
std::int64_t record_bytes(const StoreSchema& schema, bool per_frame) {
  std::int64_t bytes = 0;
  for (const Spec& s : store_specs(schema)) {
    if (s.per_frame != per_frame) continue;
    std::int64_t elements = 1;
    for (const hsize_t d : s.inner) elements *= static_cast<std::int64_t>(d);
    bytes += elements * static_cast<std::int64_t>(H5Tget_size(s.type));
  }
  return bytes;
}
}  // namespace

std::int64_t frame_bytes(const StoreSchema& schema) { return record_bytes(schema, true); }
std::int64_t sample_bytes(const StoreSchema& schema) { return record_bytes(schema, false); }

std::int64_t frame_chunk_for(std::int64_t frames, std::int64_t grains) {
  const std::int64_t row_bytes = 48 * std::max<std::int64_t>(1, grains);
  return std::clamp<std::int64_t>(std::min<std::int64_t>(frames, (64 << 20) / row_bytes), 1, 256);
}

std::string segment_name(std::int64_t index) { return fmt::format("{}/segment-{:06}.h5", kSegmentDir, index); }

// Staging memory is not zeroed by the allocation (on the engine's thread): StagingMemory's own
// thread writes every page first. It starts on a page, as writes around the page cache need.
template <class T>
struct Uninitialized : boost::alignment::aligned_allocator<T, UncachedWrites::kAlignment> {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = Uninitialized<U>;
  };
  Uninitialized() = default;
  template <class U>
  Uninitialized(const Uninitialized<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
};
using StagingBuffer = std::vector<unsigned char, Uninitialized<unsigned char>>;

// ---------------------------------------------------------------------------------------------
struct StagingMemory::Buffers {
  std::vector<StagingBuffer> pending, in_flight;  // per dataset, staging_bytes each
  UncachedWrites uncached;  // the segment's writes around the page cache (its writer thread only)
  SerialWorker toucher;  // faults the pages in; last member: joined first
};

std::string StagingMemory::whole_page_writes() const { return buffers_->uncached.path_taken(); }

StagingMemory::StagingMemory(const StoreSchema& schema) : schema_(schema), buffers_(new Buffers) {
  try {
    for (const Layout& l : layouts_of(store_specs(schema), schema)) {
      buffers_->pending.emplace_back(l.staging_bytes);
      buffers_->in_flight.emplace_back(l.staging_bytes);
    }
    buffers_->toucher.submit([b = buffers_] {
      for (auto* set : {&b->pending, &b->in_flight})
        for (StagingBuffer& buffer : *set) std::memset(buffer.data(), 0, buffer.size());
    });
  } catch (...) {
    delete buffers_;
    throw;
  }
}

StagingMemory::~StagingMemory() { delete buffers_; }

// ---------------------------------------------------------------------------------------------
namespace {
// The store's checksum of a dataset (kChecksumAttribute): two sums mod 2^64 over its elements i
// (in row-major order from the segment's first row), of (2 i + 1) b_i and of (2 i + 1) r_i, b_i
// the bit pattern of element i read as an unsigned integer of its size (8 or 4 bytes, widened to
// 64 bits) and r_i that turned by 32 bits. Any one or two flipped bits change them (the weights
// are odd, and below 2^32 in datasets of under 2^31 elements a segment: a change of bit k of b_i,
// k >= 32, is one of bit k - 32 of r_i, so (w_i +- w_j) 2^(k mod 32) cannot vanish), so does
// data in the wrong place (a chunk written at another's address), and the threads' parts add up
// in any order. Elements [first, first + elements) of a dataset:
struct Checksum {
  std::uint64_t plain = 0, turned = 0;
  Checksum& operator+=(const Checksum& part) {
    plain += part.plain, turned += part.turned;
    return *this;
  }
  std::vector<std::uint64_t> values() const { return {plain, turned}; }
};
template <class Bits>
Checksum checksum_of(const unsigned char* data, std::size_t elements, std::uint64_t first) {
  Checksum sum;
  std::uint64_t weight = 2 * first + 1;
  for (std::size_t e = 0; e < elements; ++e, weight += 2) {
    Bits w;
    std::memcpy(&w, data + sizeof(Bits) * e, sizeof(Bits));
    const std::uint64_t b = w;
    sum.plain += weight * b;
    sum.turned += weight * std::rotl(b, 32);
  }
  return sum;
}
Checksum checksum_part(const unsigned char* data, std::size_t elements, std::size_t element_bytes,
                       std::uint64_t first) {
  return element_bytes == 8 ? checksum_of<std::uint64_t>(data, elements, first)
                            : checksum_of<std::uint32_t>(data, elements, first);
}
// `to += part` where the engine's threads share `to`.
void add_shared(Checksum& to, const Checksum& part) {
#pragma omp atomic
  to.plain += part.plain;
#pragma omp atomic
  to.turned += part.turned;
}
}  // namespace

struct SegmentWriter::Impl {
  std::string path;
  h5::File file;
  std::vector<Spec> specs;
  std::vector<h5::Handle> datasets;
  bool sealed = false;
  // Set by a failed write (or hand-off): the segment is then missing rows, so every later call
  // refuses instead of sealing a segment with holes (the run stops on the first failure anyway).
  bool failed = false;
  void usable() const {
    if (failed) throw IoError(fmt::format("segment '{}' had a failed write: it cannot be continued or sealed", path));
  }
  // Runs `step`, marking the segment failed if it throws.
  template <class Step>
  void guarded(Step&& step) {
    usable();
    try {
      step();
    } catch (...) {
      failed = true;
      throw;
    }
  }
  // Rows are staged in memory, two buffers per dataset (staging, in flight), and handed to
  // `worker`, which writes them while the engine goes on: a one-frame write through HDF5 into a
  // chunked dataset costs a partial-chunk operation per chunk it touches, which is slow. The
  // direct datasets (below) are handed over about every kHandOffBytes, the others a whole chunk
  // row (or 1024 samples) at a time.
  std::vector<StagingBuffer> pending, in_flight;
  std::vector<std::int64_t> written;  // rows already handed to the file, per dataset
  std::vector<Checksum> checksum;       // per dataset, of every row staged (checksum_part)
  std::vector<std::int64_t> staged;     // rows staged, per dataset (frames: SegmentWriter::frames_)
  std::int64_t pending_frames = 0, pending_samples = 0, frame_chunk = 1;
  // The per-grain datasets of an uncompressed segment ("direct") are staged in chunk order (chunk
  // after chunk of a row, each frames x its block of grains x components, as the file stores
  // it) and written about kHandOffBytes at a time into their chunks' places (write_frames): no
  // gather or chunk cache in HDF5, and at a seal only the last few frames are left to write.
  std::vector<Layout> layout;  // per dataset
  bool any_direct = false;
  std::int64_t handed_frames = 0;  // of the current chunk row, handed to the worker (direct datasets)
  std::int64_t hand_off_frames = 1;  // frames per hand-off: about kHandOffBytes, a staging window
  // File addresses of the chunks of the row last written (per direct dataset; worker thread only).
  std::vector<std::vector<haddr_t>> chunk_address;
  std::vector<std::int64_t> address_row;
  // The direct datasets' frames go around the page cache where they fill whole pages: `memory`'s
  // (worker thread only; opened on this segment at the first write).
  UncachedWrites* uncached = nullptr;
  bool uncached_open = false;
  // The staging buffers are `memory`'s while the segment is open (`own` when none was given).
  StagingMemory* memory = nullptr;
  std::unique_ptr<StagingMemory> own;
  // Last member: destroyed (joined) first, while the datasets it writes to are still open.
  SerialWorker worker;

  // Sizes come from `layout`, computed once: the engine's thread makes no HDF5 call while it
  // stages. libhdf5 is built thread-safe here, with one global lock that the writer thread holds
  // while it writes; a call as small as H5Tget_size then stalled the engine for 15-150 ms once
  // per chunk row (PERFORMANCE.md).
  std::size_t row_bytes(std::size_t k) const { return layout[k].row_bytes; }
  bool direct(std::size_t k) const { return layout[k].direct; }
  // Dataset k's chunks, of a direct dataset: grains per chunk, bytes per grain and per chunk.
  std::size_t block_grains(std::size_t k) const { return static_cast<std::size_t>(layout[k].chunk[1]); }
  std::size_t grain_bytes(std::size_t k) const { return row_bytes(k) / specs[k].inner[0]; }
  std::size_t chunk_bytes(std::size_t k) const {
    return static_cast<std::size_t>(frame_chunk) * block_grains(k) * grain_bytes(k);
  }
  std::size_t blocks(std::size_t k) const {
    return (static_cast<std::size_t>(specs[k].inner[0]) + block_grains(k) - 1) / block_grains(k);
  }
  // A direct dataset's staging window of one chunk: hand_off_frames frames of its block of grains.
  std::size_t window_bytes(std::size_t k) const {
    return static_cast<std::size_t>(hand_off_frames) * block_grains(k) * grain_bytes(k);
  }
  // Stages grains [lo, hi) of the next frame of per-grain dataset k: fill(out, first, last)
  // writes grains [first, last) row by row from `out`, once per chunk they fall in (a direct
  // dataset), or all grains at once into a buffer grown by a frame (lo = 0, hi = all only).
  template <class Fill>
  void stage_grains(std::size_t k, std::size_t lo, std::size_t hi, Fill&& fill) {
    if (!direct(k)) return fill(room(k, 1), lo, hi);
    const std::size_t g = block_grains(k), gb = grain_bytes(k);
    const std::size_t row = static_cast<std::size_t>(pending_frames - handed_frames) * g * gb;  // in the window
    for (std::size_t b = lo / g; b * g < hi; ++b) {
      const std::size_t first = std::max(lo, b * g), last = std::min(hi, (b + 1) * g);
      fill(pending[k].data() + b * window_bytes(k) + row + (first - b * g) * gb, first, last);
    }
  }
  // Room for `rows` more rows of dataset k in its staging buffer.
  unsigned char* room(std::size_t k, std::int64_t rows) {
    const std::size_t at = pending[k].size();
    pending[k].resize(at + static_cast<std::size_t>(rows) * row_bytes(k));
    return pending[k].data() + at;
  }
  // (Only datasets of 8-byte elements are staged whole.)
  void stage(std::size_t k, std::int64_t rows, const void* data) {
    const auto* p = static_cast<const unsigned char*>(data);
    const std::size_t bytes = static_cast<std::size_t>(rows) * row_bytes(k), row_elements = row_bytes(k) / 8;
    std::copy(p, p + bytes, room(k, rows));
    checksum[k] += checksum_part(p, bytes / 8, 8, static_cast<std::uint64_t>(staged[k]) * row_elements);
    staged[k] += rows;
  }
  // One dataset's part of a hand-off to the worker: rows [from, to) of the chunk row that starts
  // at row `at` (direct datasets), or rows `at` to `at + to` (the others, from = 0), from `data`.
  struct Piece {
    std::size_t k;
    std::int64_t at, from, to;
    const unsigned char* data;
  };
  void hand_off(std::vector<Piece> pieces, bool frames) {
    worker.submit([this, pieces = std::move(pieces), frames] {
      h5::quiet_errors_in_this_thread();
      bool cached = false;
      for (const Piece& p : pieces) {
        if (direct(p.k)) write_frames(p.k, p.at, p.from, p.to, p.data);
        else append(p.k, p.at, p.to, p.data), cached = true;
      }
      if (uncached_open) uncached->write_queued(vfd(), fmt::format("write '{}'", path));
      if (frames) make_durable(cached);
    });
  }
  // The `rows` staged rows of a dataset that is not direct become a piece of the next hand-off:
  // its buffers change places (the emptied one keeps its capacity: no fresh pages next time).
  void hand_rows(std::size_t k, std::int64_t rows, std::vector<Piece>& pieces) {
    in_flight[k].swap(pending[k]);
    pending[k].clear();
    pieces.push_back({k, written[k], 0, rows, in_flight[k].data()});
    written[k] += rows;
  }
  // Hands the direct datasets' frames staged since the last hand-off (their window) to the
  // worker, once it is done with the previous one, and their staging buffers change places; at
  // the end of a chunk row (or of the segment) also the other per-frame datasets' rows.
  void hand_frames(bool row_done) {
    const std::int64_t from = handed_frames, to = pending_frames;
    if (!row_done && (!any_direct || to == from)) return;
    worker.wait();  // the in-flight buffers are free again (rethrows a failed write)
    std::vector<Piece> pieces;
    for (std::size_t k = 0; k < specs.size(); ++k) {
      if (!specs[k].per_frame) continue;
      if (direct(k)) {
        if (to > from) {
          pieces.push_back({k, written[k] - from, from, to, pending[k].data()});
          in_flight[k].swap(pending[k]);  // the data pointer handed over stays valid
        }
        written[k] += to - from;
      } else if (row_done && to > 0) {
        hand_rows(k, to, pieces);
      }
    }
    handed_frames = row_done ? 0 : to;
    if (row_done) pending_frames = 0;
    if (!pieces.empty()) hand_off(std::move(pieces), true);
  }
  // Hands the staged samples to the worker, once it is done with the previous hand-off.
  void hand_samples() {
    if (pending_samples == 0) return;
    worker.wait();
    std::vector<Piece> pieces;
    for (std::size_t k = 0; k < specs.size(); ++k) {
      if (!specs[k].per_frame) hand_rows(k, pending_samples, pieces);
    }
    pending_samples = 0;
    hand_off(std::move(pieces), false);
  }
  // Makes the frames written so far durable, on the writer thread, so that the fsync when the
  // segment is sealed finds little left: on the VMs measured the host buffers what the guest
  // writes, and a flush then costs in proportion to all the data since the last one (the seal's
  // fsync took 35-90 ms after 107 MB handed over with sync_file_range's writeback alone).
  // `cached`: HDF5's chunk cache holds rows too (the datasets that are not direct).
  void make_durable(bool cached) {
    if (cached) file.flush();
    if (::fdatasync(vfd()) != 0)
      throw IoError(fmt::format("cannot sync '{}': {}", path, std::strerror(errno)));
  }
  // The segment's file descriptor: files are made by h5::File::create with the default (sec2)
  // driver, no user block and native types, so an HDF5 address is the file offset of those bytes.
  int vfd() const {
    void* handle = nullptr;
    if (H5Fget_vfd_handle(file.id(), H5P_DEFAULT, &handle) < 0 || handle == nullptr)
      throw IoError(fmt::format("HDF5: no file descriptor for '{}'", path));
    return *static_cast<int*>(handle);
  }

  std::size_t find(const std::string& p) const {
    for (std::size_t k = 0; k < specs.size(); ++k)
      if (specs[k].path == p) return k;
    throw std::logic_error("unknown store dataset " + p);
  }

  std::vector<hsize_t> extend(std::size_t k, std::int64_t rows) {
    const Spec& s = specs[k];
    std::vector<hsize_t> dims{static_cast<hsize_t>(rows)};
    dims.insert(dims.end(), s.inner.begin(), s.inner.end());
    h5::check_status(H5Dset_extent(datasets[k].id(), dims.data()), "extend " + s.path, path);
    return dims;
  }
  // Queues frames [from, to) of the chunk row at frame `row` of direct dataset k, from its
  // staging window (`data`, chunk after chunk), for the chunks' places in the file (`uncached`
  // writes the hand-off's pieces together): the chunks are allocated (never filled) when the
  // extent first reaches their row, so a frame's slice of each chunk has a fixed place, no chunk
  // is written twice, and staged frames reach the file a few frames later instead of a whole
  // chunk row later (what the seal then waits for).
  void write_frames(std::size_t k, std::int64_t row, std::int64_t from, std::int64_t to, const unsigned char* data) {
    const Spec& s = specs[k];
    extend(k, row + to);
    std::vector<haddr_t>& address = chunk_address[k];
    if (!uncached_open) uncached->open(path), uncached_open = true;
    if (address_row[k] != row) {
      address.assign(blocks(k), HADDR_UNDEF);
      std::vector<hsize_t> offset(s.inner.size() + 1, 0);
      offset[0] = static_cast<hsize_t>(row);
      for (std::size_t b = 0; b < blocks(k); ++b) {
        offset[1] = static_cast<hsize_t>(b * block_grains(k));
        unsigned filters = 0;
        hsize_t size = 0;
        h5::check_status(H5Dget_chunk_info_by_coord(datasets[k].id(), offset.data(), &filters, &address[b], &size),
                "locate a chunk of " + s.path, path);
        if (address[b] == HADDR_UNDEF || size != chunk_bytes(k))
          throw IoError(fmt::format("HDF5: a chunk of {} in '{}' was not allocated as expected", s.path, path));
      }
      address_row[k] = row;
      // HDF5 places the row's chunks past the file's end without growing it. On ext4 a write
      // around the cache that grows the file is done before io_submit returns (46 pieces:
      // 40-140 ms), one inside the file is not: the file grows to the row's end at once.
      if (uncached->available()) grow_file_to(*std::max_element(address.begin(), address.end()) + chunk_bytes(k));
    }
    const std::size_t frame_bytes = block_grains(k) * grain_bytes(k);
    const auto first = static_cast<std::size_t>(from), count = static_cast<std::size_t>(to - from);
    for (std::size_t b = 0; b < blocks(k); ++b)
      uncached->queue(data + b * window_bytes(k), count * frame_bytes,
                      static_cast<std::int64_t>(address[b] + first * frame_bytes));
  }
  // Grows the segment file to `bytes` (a hole: no block is allocated), if it is shorter. HDF5's
  // own end of file (its EOA, which is past every chunk) is the larger: it sets the size at the
  // seal.
  void grow_file_to(haddr_t bytes) {
    struct stat st {};
    if (::fstat(vfd(), &st) != 0)
      throw IoError(fmt::format("cannot read the size of '{}': {}", path, std::strerror(errno)));
    if (static_cast<haddr_t>(st.st_size) < bytes && ::ftruncate(vfd(), static_cast<off_t>(bytes)) != 0)
      throw IoError(fmt::format("cannot grow '{}': {}", path, std::strerror(errno)));
  }
  void append(std::size_t k, std::int64_t at, std::int64_t rows, const void* data) {
    const Spec& s = specs[k];
    const hid_t ds = datasets[k].id();
    const std::vector<hsize_t> dims = extend(k, at + rows);
    h5::Handle space(h5::check(H5Dget_space(ds), "get space of " + s.path, path));
    std::vector<hsize_t> start(dims.size(), 0), count = dims;
    start[0] = static_cast<hsize_t>(at);
    count[0] = static_cast<hsize_t>(rows);
    h5::check_status(H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
            "select in " + s.path, path);
    h5::Handle mem(h5::check(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), "memory space", path));
    h5::check_status(H5Dwrite(ds, s.type, mem.id(), space.id(), H5P_DEFAULT, data), "write " + s.path, path);
  }
};

SegmentWriter::SegmentWriter(const fs::path& file, const StoreSchema& schema, StagingMemory* memory)
    : impl_(new Impl) {
  try {
    if (memory != nullptr && !(memory->schema() == schema))
      throw std::logic_error("SegmentWriter: staging memory of another schema");
    impl_->path = file.string();
    // Chunks on pages: a frame's slice of a chunk then fills whole pages (UncachedWrites). (Not
    // the compressed chunks, which are written through HDF5.)
    impl_->file = h5::File::create(file, schema.compress ? 0 : UncachedWrites::kAlignment);
    impl_->specs = store_specs(schema);
    impl_->layout = layouts_of(impl_->specs, schema);
    for (const Layout& l : impl_->layout) {
      impl_->any_direct = impl_->any_direct || l.direct;
      if (l.direct) impl_->hand_off_frames = l.window_frames;
    }
    impl_->chunk_address.resize(impl_->specs.size());
    impl_->address_row.assign(impl_->specs.size(), -1);
    impl_->written.assign(impl_->specs.size(), 0);
    impl_->checksum.assign(impl_->specs.size(), Checksum{});
    impl_->staged.assign(impl_->specs.size(), 0);
    impl_->frame_chunk = std::max<std::int64_t>(1, schema.frame_chunk);
    for (std::size_t k = 0; k < impl_->specs.size(); ++k) {
      const Spec& s = impl_->specs[k];
      const Layout& l = impl_->layout[k];
      h5::Handle space(h5::check(H5Screate_simple(static_cast<int>(l.dims.size()), l.dims.data(), l.maxdims.data()),
                               "dataspace", impl_->path));
      h5::Handle dcpl(H5Pcreate(H5P_DATASET_CREATE));
      H5Pset_chunk(dcpl.id(), static_cast<int>(l.chunk.size()), l.chunk.data());
      if (schema.compress) {
        H5Pset_shuffle(dcpl.id());
        H5Pset_deflate(dcpl.id(), 1);
      }
      if (l.direct) {  // the chunks get their place in the file when the extent reaches them (write_frames)
        H5Pset_alloc_time(dcpl.id(), H5D_ALLOC_TIME_EARLY);
        H5Pset_fill_time(dcpl.id(), H5D_FILL_TIME_NEVER);
      }
      // Chunk cache: every chunk one frame touches, so that appending never re-reads a chunk;
      // none for the direct datasets, whose writes bypass it.
      hsize_t chunk_bytes = 8;
      for (hsize_t c : l.chunk) chunk_bytes *= c;
      hsize_t chunks_per_row = 1;
      for (std::size_t d = 1; d < l.chunk.size(); ++d) chunks_per_row *= (l.dims[d] + l.chunk[d] - 1) / l.chunk[d];
      h5::Handle dapl(H5Pcreate(H5P_DATASET_ACCESS));
      H5Pset_chunk_cache(dapl.id(), 12421, l.direct ? 0 : static_cast<std::size_t>((chunks_per_row + 1) * chunk_bytes),
                         1.0);
      h5::Handle lcpl = link_plist();
      impl_->datasets.emplace_back(h5::check(
          H5Dcreate2(impl_->file.id(), s.path.c_str(), s.type, space.id(), lcpl.id(), dcpl.id(), dapl.id()),
          "create " + s.path, impl_->path));
    }
    for (const auto& [target, link] : shared_links())
      h5::hard_link(impl_->file, target, link);
    if (memory == nullptr) memory = (impl_->own = std::make_unique<StagingMemory>(schema)).get();
    if (memory->buffers_->pending.empty()) throw std::logic_error("SegmentWriter: staging memory in use");
    memory->buffers_->toucher.wait();  // its pages are in (at once, when it was made in time)
    impl_->pending.swap(memory->buffers_->pending);
    impl_->in_flight.swap(memory->buffers_->in_flight);
    impl_->memory = memory;
    impl_->uncached = &memory->buffers_->uncached;
    for (std::size_t k = 0; k < impl_->specs.size(); ++k)
      if (!impl_->direct(k)) impl_->pending[k].clear(), impl_->in_flight[k].clear();  // capacity kept
  } catch (...) {
    delete impl_;
    throw;
  }
}

SegmentWriter::~SegmentWriter() {
  if (impl_->memory != nullptr) {  // the buffers back to the memory, once no write uses them
    try {
      impl_->worker.wait();
    } catch (...) {  // a failed write: the owner has been told or is failing already
    }
    impl_->pending.swap(impl_->memory->buffers_->pending);
    impl_->in_flight.swap(impl_->memory->buffers_->in_flight);
    impl_->uncached->close();
  }
  delete impl_;
}

void SegmentWriter::append_frame(const Frame& f) {
  Impl& m = *impl_;
  m.usable();
  m.stage(m.find("/particles/bulk/position/step"), 1, &f.step);
  m.stage(m.find("/particles/bulk/position/time"), 1, &f.time);
  m.stage(m.find("/particles/bulk/position/strain"), 1, &f.strain);
  const std::size_t position = m.find("/particles/bulk/position/value"), velocity = m.find("/particles/bulk/velocity/value"),
                    omega = m.find("/particles/bulk/angular_velocity/value"), image = m.find("/particles/bulk/image/value");
  // Each dataset's part of the frame is added to its checksum once per thread; `per_grain`
  // elements a grain, from element (frame * grains + first grain) * per_grain of the dataset.
  const auto frame = static_cast<std::uint64_t>(frames_);
  const auto part = [&](std::size_t k, const unsigned char* staged, std::size_t first, std::size_t last,
                        std::size_t element_bytes) {
    const std::size_t per_grain = m.grain_bytes(k) / element_bytes;
    const auto grains = static_cast<std::uint64_t>(m.specs[k].inner[0]);
    return checksum_part(staged, (last - first) * per_grain, element_bytes, (frame * grains + first) * per_grain);
  };
  // (x, y) pairs interleaved straight into the staging buffers.
  auto interleave = [&](std::size_t k, const auto* a, const auto* b, std::size_t lo, std::size_t hi) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(a)>>;
    Checksum sum;
    m.stage_grains(k, lo, hi, [&](unsigned char* to, std::size_t first, std::size_t last) {
      T* out = reinterpret_cast<T*>(to);
      for (std::size_t q = first; q < last; ++q, out += 2) out[0] = a[q], out[1] = b ? b[q] : T{};
      sum += part(k, to, first, last, sizeof(T));
    });
    add_shared(m.checksum[k], sum);
  };
  auto copy = [&](std::size_t k, const void* from, std::size_t lo, std::size_t hi) {
    const std::size_t bytes = m.grain_bytes(k);
    Checksum sum;
    m.stage_grains(k, lo, hi, [&](unsigned char* to, std::size_t first, std::size_t last) {
      std::memcpy(to, static_cast<const unsigned char*>(from) + first * bytes, (last - first) * bytes);
      sum += part(k, to, first, last, 8);  // (doubles)
    });
    add_shared(m.checksum[k], sum);
  };
  auto bulk = [&](std::size_t lo, std::size_t hi) {
    interleave(position, f.x, f.y, lo, hi);
    interleave(velocity, f.vx, f.vy, lo, hi);
    copy(omega, f.w, lo, hi);
    interleave(image, f.image, static_cast<const std::int32_t*>(nullptr), lo, hi);
  };
  const std::size_t n = m.specs[position].inner[0];
  if (m.any_direct) {
    // The engine's threads share the copy (they would wait for the first one meanwhile): each
    // stages its own range of grains, into places fixed in advance in the chunk-ordered buffers.
#pragma omp parallel
    {
      const auto [t, threads] = team_position();
      const std::size_t share = (n + static_cast<std::size_t>(threads) - 1) / static_cast<std::size_t>(threads);
      const std::size_t lo = std::min(n, static_cast<std::size_t>(t) * share);
      bulk(lo, std::min(n, lo + share));
    }
  } else {
    bulk(0, n);  // one buffer grown per frame (room()): one thread
  }
  const std::size_t walls = 2;
  copy(m.find("/particles/walls/position/value"), &f.wall_position[0][0], 0, walls);
  copy(m.find("/particles/walls/velocity/value"), &f.wall_velocity[0][0], 0, walls);
  ++frames_;
  if (++m.pending_frames == m.frame_chunk) m.guarded([&] { m.hand_frames(true); });
  else if (m.pending_frames - m.handed_frames >= m.hand_off_frames) m.guarded([&] { m.hand_frames(false); });
}

void SegmentWriter::append_samples(const ObservableSeries& series, std::size_t from) {
  Impl& m = *impl_;
  m.usable();
  if (from >= series.samples()) return;
  const std::int64_t rows = static_cast<std::int64_t>(series.samples() - from);
  m.stage(m.find("/observables/strain/step"), rows, series.step.data() + from);
  m.stage(m.find("/observables/strain/time"), rows, series.time.data() + from);
  m.stage(m.find("/observables/strain/value"), rows, series.strain.data() + from);
  const auto& c = observable_catalogue();
  for (std::size_t k = 0; k < c.size(); ++k)
    m.stage(m.find(fmt::format("/observables/{}/value", c[k].name)), rows, series.values[k].data() + from);
  m.stage(m.find("/observables/velocity_profile/value"), rows,
          series.velocity_profile.data() + from * static_cast<std::size_t>(series.profile_bins));
  samples_ += rows;
  m.pending_samples += rows;
  if (m.pending_samples >= 1024) m.guarded([&] { m.hand_samples(); });
}

void SegmentWriter::seal() {
  Impl& m = *impl_;
  if (m.sealed) return;
  m.guarded([&] {
    m.hand_frames(true);
    m.hand_samples();
    m.worker.wait();  // every row is in the file (rethrows a failed write)
    h5::set_attribute(m.file, "/", kChecksumKindAttribute, std::string(kChecksumKind));
    for (std::size_t k = 0; k < m.specs.size(); ++k)
      h5::set_attribute(m.file, m.specs[k].path, kChecksumAttribute, m.checksum[k].values());
    // Flush (checked) while the datasets are open: closing a dataset writes its cached chunks
    // without reporting a failure, so nothing may be left for the closes to write.
    m.file.flush();
    m.datasets.clear();
    m.file.close();
    run_dir::fsync_path(m.path);
    run_dir::fsync_path(fs::path(m.path).parent_path());  // the segment's name, too, before a checkpoint counts it
  });
  m.sealed = true;
}

SegmentCheck check_segment_data(const fs::path& segment) {
  const h5::File f = h5::File::open_read(segment);
  SegmentCheck check;
  const htri_t has_kind = H5Aexists(f.id(), kChecksumKindAttribute);
  h5::check_status(has_kind < 0 ? -1 : 0, "look for the checksums' kind", f.path());
  if (has_kind == 0) {
    // Sealed before checksums, unless its datasets carry them: then the kind was removed since.
    for (const Spec& spec : store_specs(StoreSchema{}))
      if (H5Lexists(f.id(), spec.path.c_str(), H5P_DEFAULT) > 0 &&
          H5Aexists_by_name(f.id(), spec.path.c_str(), kChecksumAttribute, H5P_DEFAULT) > 0) {
        check.mismatched.push_back(fmt::format("/ ({} is missing, though its datasets carry checksums: removed since "
                                               "the seal)",
                                               kChecksumKindAttribute));
        return check;
      }
    check.checksummed = false;
    return check;
  }
  if (h5::read_string_attribute(f, "/", kChecksumKindAttribute) != kChecksumKind) {
    check.checksummed = false;  // (of another kind, a later granflow's: nothing this one can compare)
    return check;
  }
  for (const Spec& spec : store_specs(StoreSchema{})) {
    // (A segment with the kind has every dataset, each with its checksum: one without is damage.)
    if (H5Lexists(f.id(), spec.path.c_str(), H5P_DEFAULT) <= 0) {
      check.unreadable.push_back(spec.path + " (missing)");
      continue;
    }
    try {
      h5::Handle ds(h5::check(H5Dopen2(f.id(), spec.path.c_str(), H5P_DEFAULT), "open " + spec.path, f.path()));
      const htri_t has = H5Aexists(ds.id(), kChecksumAttribute);
      h5::check_status(has < 0 ? -1 : 0, "look for the checksum of " + spec.path, f.path());
      if (has == 0) {
        check.mismatched.push_back(spec.path + " (its checksum is missing: removed since the seal)");
        continue;
      }
      std::array<std::uint64_t, 2> expected{};
      {
        h5::Handle a(h5::check(H5Aopen(ds.id(), kChecksumAttribute, H5P_DEFAULT),
                               "open the checksum of " + spec.path, f.path()));
        h5::Handle a_space(h5::check(H5Aget_space(a.id()), "read the checksum's shape of " + spec.path, f.path()));
        if (H5Sget_simple_extent_npoints(a_space.id()) != 2)
          throw IoError(fmt::format("'{}': the checksum of {} is not two numbers", f.path(), spec.path));
        h5::check_status(H5Aread(a.id(), H5T_NATIVE_UINT64, expected.data()), "read the checksum of " + spec.path,
                         f.path());
      }
      h5::Handle space(h5::check(H5Dget_space(ds.id()), "get space of " + spec.path, f.path()));
      // (rank 1 to 3: a series, and its rows of grains and components)
      const int rank = static_cast<int>(spec.inner.size()) + 1;
      if (H5Sget_simple_extent_ndims(space.id()) != rank)
        throw IoError(fmt::format("'{}': {} does not have rank {}", f.path(), spec.path, rank));
      std::array<hsize_t, 3> dims{}, chunk{1, 1, 1};
      H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
      {
        h5::Handle dcpl(h5::check(H5Dget_create_plist(ds.id()), "read the layout of " + spec.path, f.path()));
        if (H5Pget_layout(dcpl.id()) == H5D_CHUNKED) H5Pget_chunk(dcpl.id(), rank, chunk.data());
      }
      const std::size_t element_bytes = H5Tget_size(spec.type);
      std::size_t row_elements = 1;
      for (int d = 1; d < rank; ++d) row_elements *= static_cast<std::size_t>(dims[static_cast<std::size_t>(d)]);
      // Whole chunk rows, about 8 MiB at a time: each chunk is read (and inflated) once.
      const hsize_t chunk_rows = std::max<hsize_t>(1, chunk[0]);
      const hsize_t rows_for_8mib = (8u << 20) / std::max<std::size_t>(1, row_elements * element_bytes);
      const hsize_t block = std::max<hsize_t>(1, rows_for_8mib / chunk_rows) * chunk_rows;
      std::vector<unsigned char> buffer;
      Checksum sum;
      for (hsize_t at = 0; at < dims[0]; at += block) {
        std::array<hsize_t, 3> start{}, count = dims;
        start[0] = at;
        count[0] = std::min(block, dims[0] - at);
        h5::check_status(
            H5Sselect_hyperslab(space.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
            "select in " + spec.path, f.path());
        h5::Handle mem(h5::check(H5Screate_simple(rank, count.data(), nullptr), "memory space", f.path()));
        const std::size_t elements = static_cast<std::size_t>(count[0]) * row_elements;
        buffer.resize(elements * element_bytes);
        h5::check_status(H5Dread(ds.id(), spec.type, mem.id(), space.id(), H5P_DEFAULT, buffer.data()),
                         "read " + spec.path, f.path());
        sum += checksum_part(buffer.data(), elements, element_bytes, static_cast<std::uint64_t>(at) * row_elements);
      }
      if (sum.plain != expected[0] || sum.turned != expected[1]) check.mismatched.push_back(spec.path);
    } catch (const IoError& e) {  // (e.g. a flipped bit in a compressed chunk, which does not inflate)
      check.unreadable.push_back(fmt::format("{} ({})", spec.path, e.what()));
    }
  }
  return check;
}

std::vector<std::int64_t> check_segment_extent(const fs::path& segment, std::int64_t frames, std::int64_t samples) {
  const h5::File f = h5::File::open_read(segment);
  std::vector<std::int64_t> frame_steps = h5::read_int64s(f, "/particles/bulk/position/step");
  const auto held_frames = static_cast<std::int64_t>(frame_steps.size());
  const auto held_samples = static_cast<std::int64_t>(h5::read_int64s(f, "/observables/strain/step").size());
  if (held_frames != frames || held_samples != samples)
    throw IoError(fmt::format("holds {} frames and {} samples, the checkpoint counts {} and {}", held_frames,
                              held_samples, frames, samples));
  return frame_steps;
}

namespace {
// One run.ini entry under /parameters: the seed as a uint64, another integer key as an int64, a
// number as a float64, and anything else ("auto") as text.
void set_parameter_attribute(const h5::File& f, const std::string& key, const std::string& value) {
  const auto parses = [&](auto& x) {
    const auto r = std::from_chars(value.data(), value.data() + value.size(), x);
    return !value.empty() && r.ec == std::errc() && r.ptr == value.data() + value.size();
  };
  const bool integer_key = std::ranges::find(kIntegerKeys, key, [](const char* k) { return std::string_view(k); }) !=
                           std::end(kIntegerKeys);
  std::int64_t i = 0;
  std::uint64_t u = 0;
  double x = 0;
  if (key == "seed" && parses(u)) return h5::set_attribute(f, "/parameters", key, u);  // (Parameters::seed's type)
  if (integer_key && parses(i)) return h5::set_attribute(f, "/parameters", key, i);
  if (!integer_key && parses(x)) return h5::set_attribute(f, "/parameters", key, x);
  h5::set_attribute(f, "/parameters", key, value);
}

// H5MD's author: the user who writes the archive, by the full name the account gives (its GECOS
// field's first part) or else the login name. (A name that is not valid UTF-8 is not taken: h5py
// reads the attribute as UTF-8 text.)
std::string author_name() {
  const passwd* pw = ::getpwuid(::geteuid());
  const std::string gecos = pw && pw->pw_gecos ? std::string(pw->pw_gecos).substr(0, std::string(pw->pw_gecos).find(',')) : "";
  const std::string login = pw && pw->pw_name ? pw->pw_name : "";
  if (!gecos.empty() && is_valid_utf8(gecos)) return gecos;
  if (!login.empty() && is_valid_utf8(login)) return login;
  return fmt::format("uid {}", ::geteuid());
}
}  // namespace

// ---------------------------------------------------------------------------------------------
void write_trajectory_index(const fs::path& run_dir, const TrajectoryHeader& header,
                            const std::vector<SegmentExtent>& sealed) {
  run_dir::write_durably(run_dir / kTrajectoryFile, [&](const fs::path& tmp) {
    h5::File f = h5::File::create(tmp);
    // H5MD metadata.
    h5::create_group(f, "/h5md");
    h5::set_attribute(f, "/h5md", "version", std::vector<int>{1, 1});
    h5::create_group(f, "/h5md/author");
    h5::set_attribute(f, "/h5md/author", "name", author_name());
    h5::create_group(f, "/h5md/creator");
    h5::set_attribute(f, "/h5md/creator", "name", std::string("granflow"));
    h5::set_attribute(f, "/h5md/creator", "version", header.creator_version);
    // Parameters: the text of run.ini and its hash, and each of its entries as an attribute of the
    // value's type (an integer, a real number, or the text "auto"), as h5py users read them.
    h5::create_group(f, "/parameters");
    h5::set_attribute(f, "/parameters", "run.ini", header.run_ini);
    h5::set_attribute(f, "/parameters", "hash", header.parameter_hash);
    for (const auto& [key, value] : ini_entries(header.run_ini)) set_parameter_attribute(f, key, value);
    h5::write_scalar(f, "/parameters/time_step", header.time_step);
    h5::set_attribute(f, "/parameters/time_step", "unit", std::string("sqrt(m/k_n)"));
    for (const auto& [name, value] : {std::pair{"pre_strain", header.pre_strain}, {"sample_strain", header.sample_strain},
                                      {"frame_strain", header.frame_strain}, {"production_strain", header.production_strain}}) {
      if (!std::isfinite(value)) continue;
      const std::string path = std::string("/parameters/") + name;
      h5::write_scalar(f, path, value);
      h5::set_attribute(f, path, "unit", std::string("1"));
      h5::set_attribute(f, path, "description",
                        std::string("as the protocol shears it: whole time steps of the imposed shear rate"));
    }
    // Static per-grain data, stored once; boxes.
    const std::int64_t n = header.schema.grains;
    std::vector<std::int32_t> ids(static_cast<std::size_t>(n));
    for (std::int64_t k = 0; k < n; ++k) ids[k] = static_cast<std::int32_t>(k);
    h5::write(f, "/particles/bulk/id", ids);
    h5::write(f, "/particles/bulk/diameter", header.diameters);
    h5::write(f, "/particles/bulk/mass", header.masses);
    h5::set_attribute(f, "/particles/bulk/diameter", "unit", std::string("D"));
    h5::set_attribute(f, "/particles/bulk/mass", "unit", std::string("m"));
    // The wall grains outside /particles: there each group's elements are of its particles, the
    // two walls for /particles/walls, and an H5MD reader would take 2 Nw diameters for 2 walls.
    h5::write(f, "/granflow/wall_grains/diameter", header.wall_diameters);
    h5::write_matrix(f, "/granflow/wall_grains/offset", header.wall_offsets, header.wall_offsets.size() / 2, 2);
    h5::set_attribute(f, "/granflow/wall_grains/offset", "description",
                      std::string("(dx, dy) of each wall grain from its wall's (x shift, y); bottom wall first"));
    for (const char* d : {"/granflow/wall_grains/diameter", "/granflow/wall_grains/offset"})
      h5::set_attribute(f, d, "unit", std::string("D"));
    for (const char* group : {"/particles/bulk/box", "/particles/walls/box"}) {
      h5::create_group(f, group);
      h5::set_attribute(f, group, "dimension", std::int64_t{2});  // (H5MD: Integer[], a scalar)
      h5::set_attribute(f, group, "boundary", std::vector<std::string>{"periodic", "none"});
      h5::write(f, std::string(group) + "/edges", std::vector<double>{header.lx, header.ly_compacted});
      h5::set_attribute(f, std::string(group) + "/edges", "description",
                        std::string("L_x (period) and the compacted L_y between the wall lines"));
      h5::set_attribute(f, std::string(group) + "/edges", "unit", std::string("D"));
    }
    // Segment bookkeeping, for readers to name a missing segment.
    std::vector<std::int64_t> frames, samples;
    for (const auto& s : sealed) frames.push_back(s.frames), samples.push_back(s.samples);
    h5::write(f, "/granflow/segments/frames", frames);
    h5::write(f, "/granflow/segments/samples", samples);
    // (only where a resume changed parameters: the archives of other runs stay as they were)
    if (!header.parameter_history.empty()) h5::write_string(f, "/granflow/parameter_history", header.parameter_history);
    // Virtual datasets over the sealed segments.
    std::int64_t total_frames = 0, total_samples = 0;
    for (const auto& s : sealed) total_frames += s.frames, total_samples += s.samples;
    for (const Spec& s : store_specs(header.schema)) {
      std::vector<hsize_t> dims{static_cast<hsize_t>(s.per_frame ? total_frames : total_samples)};
      dims.insert(dims.end(), s.inner.begin(), s.inner.end());
      h5::Handle vspace(h5::check(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), "space", tmp.string()));
      h5::Handle dcpl(H5Pcreate(H5P_DATASET_CREATE));
      if (s.is_step) {
        const std::int64_t fill = kStepFill;
        H5Pset_fill_value(dcpl.id(), H5T_NATIVE_INT64, &fill);
      } else if (s.type == H5T_NATIVE_DOUBLE) {
        const double fill = std::numeric_limits<double>::quiet_NaN();
        H5Pset_fill_value(dcpl.id(), H5T_NATIVE_DOUBLE, &fill);
      }
      hsize_t offset = 0;
      for (std::size_t k = 0; k < sealed.size(); ++k) {
        const hsize_t rows = static_cast<hsize_t>(s.per_frame ? sealed[k].frames : sealed[k].samples);
        if (rows == 0) continue;
        std::vector<hsize_t> start(dims.size(), 0), count = dims;
        start[0] = offset;
        count[0] = rows;
        h5::Handle vsel(H5Scopy(vspace.id()));
        H5Sselect_hyperslab(vsel.id(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
        h5::Handle src(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
        // Relative source names: resolved against the directory of trajectory.h5, so a moved run opens.
        h5::check_status(H5Pset_virtual(dcpl.id(), vsel.id(), segment_name(static_cast<std::int64_t>(k)).c_str(), s.path.c_str(),
                               src.id()),
                "map " + s.path, tmp.string());
        offset += rows;
      }
      h5::Handle lcpl = link_plist();
      h5::Handle ds(h5::check(H5Dcreate2(f.id(), s.path.c_str(), s.type, vspace.id(), lcpl.id(), dcpl.id(), H5P_DEFAULT),
                            "create virtual " + s.path, tmp.string()));
      ds.close();
      if (const char* unit = unit_of(s.path)) h5::set_attribute(f, s.path, "unit", std::string(unit));
    }
    for (const auto& [target, link] : shared_links()) h5::hard_link(f, target, link);
    h5::set_attribute(f, "/particles/walls/position/value", "description",
                      std::string("per frame: [bottom, top][x shift, y of the wall line]"));
    h5::set_attribute(f, "/particles/walls/velocity/value", "description",
                      std::string("per frame: [bottom, top][vx (imposed), vy]"));
    for (const auto& o : observable_catalogue()) {
      const std::string v = fmt::format("/observables/{}/value", o.name);
      h5::set_attribute(f, v, "unit", std::string(o.unit));
      h5::set_attribute(f, v, "description", std::string(o.meaning));
    }
    h5::set_attribute(f, "/observables/velocity_profile/value", "description",
                      std::string("mean v_x in equal bins of y between the wall lines, bottom to top"));
    f.flush();
    f.close();
  });
}

// ---------------------------------------------------------------------------------------------
namespace {
// A sealed segment holds the rows that trajectory.h5's segment table counts for it.
void check_rows(const h5::File& segment, std::size_t rows, std::int64_t counted, const char* what) {
  if (rows != static_cast<std::size_t>(counted))
    throw IoError(fmt::format("'{}' holds {} {}, but the segment table counts {} (replaced or damaged)", segment.path(),
                              rows, what, counted));
}
}  // namespace

fs::path trajectory_file(const fs::path& path) {
  std::error_code ec;
  const fs::path file = fs::is_directory(path, ec) ? path / kTrajectoryFile : path;
  if (!fs::is_symlink(file, ec)) return file;
  const fs::path target = fs::canonical(file, ec);
  return ec ? file : target;  // (a dangling link: the open names it)
}

TrajectoryReader::TrajectoryReader(const fs::path& path) : file_(h5::File::open_read(trajectory_file(path))) {
  if (!h5::exists(file_, "/granflow/segments/frames") || !h5::exists(file_, "/particles/bulk/position/value"))
    throw IoError(fmt::format("'{}' is not a granflow trajectory (missing /granflow/segments or /particles/bulk)",
                              file_.path()));
  segment_frames_ = h5::read_int64s(file_, "/granflow/segments/frames");
  segment_samples_ = h5::read_int64s(file_, "/granflow/segments/samples");
  if (segment_frames_.size() != segment_samples_.size())
    throw IoError(fmt::format("'{}': malformed segment table", file_.path()));
  grains_ = static_cast<std::int64_t>(h5::read_int32s(file_, "/particles/bulk/id").size());
  check_virtual_sources();
  // (trajectory.h5's own step dataset, as other readers see it, has the rows the table counts.)
  const std::size_t frame_rows = series_rows("/particles/bulk/position/step");
  check_segment_table(segment_frames_, frame_rows, "frames", "/particles/bulk/position/step");
  // The one-dimensional series come from the segments themselves, each opened once: through the
  // virtual datasets HDF5 opens every segment again for each dataset (sim status of a run of 109
  // segments took 1.0 s, 0.4 s so). The same values: each virtual dataset maps its segments whole,
  // in order.
  frame_steps_.reserve(frame_rows);
  for_each_segment(false, [&](const h5::File& segment, std::size_t k) {
    const std::vector<std::int64_t> steps = h5::read_int64s(segment, "/particles/bulk/position/step");
    check_rows(segment, steps.size(), segment_frames_[k], "frames");
    frame_steps_.insert(frame_steps_.end(), steps.begin(), steps.end());
  });
  check_steps(frame_steps_, "frames", false);
}

std::size_t TrajectoryReader::series_rows(const char* dataset) const {
  const std::vector<hsize_t> shape = h5::extent(file_, dataset);
  if (shape.size() != 1) throw IoError(fmt::format("'{}': {} is not one-dimensional", file_.path(), dataset));
  return static_cast<std::size_t>(shape[0]);
}

template <class Read>
void TrajectoryReader::for_each_segment(bool samples, Read read) const {
  const auto& extents = samples ? segment_samples_ : segment_frames_;
  const fs::path dir = fs::path(file_.path()).parent_path();
  std::int64_t begin = 0;
  for (std::size_t k = 0; k < extents.size(); ++k) {
    if (extents[k] == 0) continue;  // (nothing of it is mapped)
    const fs::path path = dir / segment_name(static_cast<std::int64_t>(k));
    std::optional<h5::File> segment;
    try {
      segment.emplace(h5::File::open_read(path));
    } catch (const IoError& e) {
      throw IoError(fmt::format("'{}': segment {} is missing or unreadable ({} {} to {}): {}", file_.path(),
                                path.string(), samples ? "samples" : "frames", begin, begin + extents[k] - 1, e.what()));
    }
    read(*segment, k);  // (its errors name the segment and what does not match)
    begin += extents[k];
  }
}

std::string vds_prefix_warning() {
  const std::optional<std::string> value = h5::dropped_vds_prefix();
  if (!value) return {};
  return fmt::format("HDF5_VDS_PREFIX={} is ignored: a run's segments are read beside its trajectory.h5",
                     value->empty() ? "(empty)" : *value);
}

void TrajectoryReader::check_virtual_sources() const {
  // HDF5 1.10.8 crashes (SIGSEGV in H5S__hyper_project_intersection) reading part of a virtual
  // dataset whose source dataset is smaller than its mapping: a segment replaced by another
  // run's, or damaged, is refused here, naming it. A missing or unopenable segment is left to
  // check_steps, since HDF5 reads it back as fill values.
  struct Source {
    std::string dataset, mapped_by;
    std::vector<hsize_t> last;  // the last element of the mapping, per dimension
    bool whole;                 // the whole source is mapped: its shape is last + 1 exactly
    H5T_class_t klass;
  };
  std::vector<std::pair<std::string, Source>> sources;  // by file name as the mapping gives it
  auto text = [&](auto get, hid_t dcpl, std::size_t k) {
    const ssize_t n = get(dcpl, k, nullptr, 0);
    if (n < 0 || n > 4096) throw IoError(fmt::format("'{}': malformed virtual dataset mapping", file_.path()));
    std::string t(static_cast<std::size_t>(n) + 1, '\0');
    get(dcpl, k, t.data(), t.size());
    t.resize(static_cast<std::size_t>(n));
    return t;
  };
  for (const Spec& spec : store_specs(StoreSchema{})) {
    if (!h5::exists(file_, spec.path)) continue;  // the readers name a missing dataset themselves
    h5::Handle ds(h5::check(H5Dopen2(file_.id(), spec.path.c_str(), H5P_DEFAULT), "open " + spec.path, file_.path()));
    h5::Handle dcpl(h5::check(H5Dget_create_plist(ds.id()), "get the layout of " + spec.path, file_.path()));
    if (H5Pget_layout(dcpl.id()) != H5D_VIRTUAL) continue;
    h5::Handle type(h5::check(H5Dget_type(ds.id()), "get the type of " + spec.path, file_.path()));
    std::size_t count = 0;
    h5::check_status(H5Pget_virtual_count(dcpl.id(), &count), "read the mappings of " + spec.path, file_.path());
    if (count > 1'000'000) throw IoError(fmt::format("'{}': {} has {} mappings: it is damaged", file_.path(), spec.path, count));
    for (std::size_t k = 0; k < count; ++k) {
      Source src{text(H5Pget_virtual_dsetname, dcpl.id(), k), spec.path, {}, false, H5Tget_class(type.id())};
      h5::Handle space(h5::check(H5Pget_virtual_srcspace(dcpl.id(), k), "read a mapping of " + spec.path, file_.path()));
      // A mapping of the whole source (as granflow writes them) does not record the source's
      // shape: it is the shape of the block it fills in the virtual dataset.
      src.whole = H5Sget_select_type(space.id()) == H5S_SEL_ALL;
      if (src.whole)
        space = h5::Handle(h5::check(H5Pget_virtual_vspace(dcpl.id(), k), "read a mapping of " + spec.path, file_.path()));
      const int rank = H5Sget_simple_extent_ndims(space.id());
      if (rank < 0 || rank > 32) throw IoError(fmt::format("'{}': malformed mapping of {}", file_.path(), spec.path));
      if (H5Sget_select_npoints(space.id()) <= 0) continue;
      std::vector<hsize_t> first(static_cast<std::size_t>(rank));
      src.last.resize(static_cast<std::size_t>(rank));
      h5::check_status(H5Sget_select_bounds(space.id(), first.data(), src.last.data()), "read a mapping of " + spec.path,
              file_.path());
      if (src.whole)
        for (std::size_t d = 0; d < first.size(); ++d) src.last[d] -= first[d];
      sources.emplace_back(text(H5Pget_virtual_filename, dcpl.id(), k), std::move(src));
    }
  }
  const fs::path dir = fs::path(file_.path()).parent_path();
  std::sort(sources.begin(), sources.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t begin = 0; begin < sources.size();) {
    const std::string& name = sources[begin].first;
    std::size_t end = begin;
    while (end < sources.size() && sources[end].first == name) ++end;
    // Where HDF5 finds it: beside trajectory.h5, and only where it opens nothing there, a relative
    // name from the working directory (HDF5 1.10's H5F_prefix_open_file, after the prefixes of
    // HDF5_VDS_PREFIX, which sim and analyze unset, and of the access list, which they never set).
    const fs::path beside = name == "." ? fs::path(file_.path()) : dir / name;
    std::vector<fs::path> candidates{beside};
    if (name != "." && fs::path(name).is_relative()) candidates.emplace_back(name);
    for (const fs::path& candidate : candidates) {
      std::error_code ec;
      // (HDF5 would open a FIFO or a device where a segment should be, and wait on it forever.)
      if (fs::exists(candidate, ec) && !fs::is_regular_file(candidate, ec) && !fs::is_directory(candidate, ec))
        throw IoError(fmt::format("'{}' is not a regular file (a FIFO or a device where a segment should be)",
                                  candidate.string()));
      if (!fs::is_regular_file(candidate, ec) || H5Fis_hdf5(candidate.c_str()) <= 0) continue;
      h5::Handle f(H5Fopen(candidate.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
      if (f.id() < 0) continue;  // unopenable: read back as fill values
      if (candidate != beside)  // (the segment beside trajectory.h5 is missing or unopenable)
        throw IoError(fmt::format("'{}': segment {} is missing or unreadable, and HDF5 would read {} in the working "
                                  "directory {} in its place, another run's data: run from another directory to see "
                                  "which frames are missing",
                                  file_.path(), beside.string(), name, fs::current_path(ec).string()));
      for (std::size_t k = begin; k < end; ++k) {
        const Source& src = sources[k].second;
        if (H5Lexists(f.id(), src.dataset.c_str(), H5P_DEFAULT) <= 0) continue;
        h5::Handle sds(H5Dopen2(f.id(), src.dataset.c_str(), H5P_DEFAULT));
        h5::Handle sspace(sds.id() < 0 ? H5I_INVALID_HID : H5Dget_space(sds.id()));
        h5::Handle stype(sds.id() < 0 ? H5I_INVALID_HID : H5Dget_type(sds.id()));
        std::vector<hsize_t> dims(src.last.size());
        const bool fits = sspace.id() >= 0 && stype.id() >= 0 && H5Tget_class(stype.id()) == src.klass &&
                          H5Sget_simple_extent_ndims(sspace.id()) == static_cast<int>(dims.size()) &&
                          H5Sget_simple_extent_dims(sspace.id(), dims.data(), nullptr) >= 0 &&
                          std::equal(src.last.begin(), src.last.end(), dims.begin(), [&](hsize_t last, hsize_t dim) {
                            return src.whole ? last + 1 == dim : last < dim;
                          });
        if (!fits)
          throw IoError(fmt::format("'{}': segment {} does not match it: its {} is not of the type and shape that {} maps "
                                    "(replaced or damaged)",
                                    file_.path(), candidate.string(), src.dataset, src.mapped_by));
      }
      break;  // (HDF5 reads this one)
    }
    begin = end;
  }
}

void TrajectoryReader::check_segment_table(const std::vector<std::int64_t>& extents, std::size_t rows,
                                           const char* what, const char* dataset) const {
  // The sealed segments, in order, make up the whole datasets: counts >= 0 that add up.
  std::uint64_t total = 0;
  for (const std::int64_t n : extents)
    if (n < 0 || __builtin_add_overflow(total, static_cast<std::uint64_t>(n), &total))
      throw IoError(fmt::format("'{}': malformed segment table (a segment of {} {})", file_.path(), n, what));
  if (total != rows)
    throw IoError(fmt::format("'{}': the segment table counts {} {}, but {} holds {}", file_.path(), total, what, dataset,
                              rows));
}

void TrajectoryReader::check_steps(const std::vector<std::int64_t>& steps, const std::string& what, bool samples) const {
  const auto bad = std::find(steps.begin(), steps.end(), kStepFill);
  if (bad == steps.end()) return;
  const std::int64_t at = bad - steps.begin();
  const auto& extents = samples ? segment_samples_ : segment_frames_;
  std::int64_t begin = 0;
  for (std::size_t k = 0; k < extents.size(); ++k) {
    if (at < begin + extents[k]) {
      const fs::path dir = fs::path(file_.path()).parent_path();
      throw IoError(fmt::format("'{}': segment {} is missing or unreadable ({} {} to {} read back as fill values)",
                                file_.path(), (dir / segment_name(static_cast<std::int64_t>(k))).string(), what, begin,
                                begin + extents[k] - 1));
    }
    begin += extents[k];
  }
  throw IoError(fmt::format("'{}': {} {} read back as fill values", file_.path(), what, at));
}

std::vector<double> TrajectoryReader::frame_strains() const {
  return h5::read_doubles(file_, "/particles/bulk/position/strain");
}

ObservableSeries TrajectoryReader::observables() const {
  const std::size_t rows = series_rows("/observables/strain/step");
  check_segment_table(segment_samples_, rows, "samples", "/observables/strain/step");  // (counts >= 0 that add up)
  ObservableSeries s;
  s.profile_bins = -1;
  for_each_segment(true, [&](const h5::File& segment, std::size_t k) {
    const ObservableSeries part = read_observables(segment);
    check_rows(segment, part.samples(), segment_samples_[k], "samples");
    if (s.profile_bins < 0) {
      s = part;
      s.reserve(rows);
      return;
    }
    if (part.profile_bins != s.profile_bins)
      throw IoError(fmt::format("'{}': {} velocity profile bins where the segments before have {}", segment.path(),
                                part.profile_bins, s.profile_bins));
    s.append(part);
  });
  if (s.profile_bins < 0) s = read_observables(file_);  // (no sample yet: the empty series, as the file names it)
  check_steps(s.step, "samples", true);
  return s;
}

std::vector<double> TrajectoryReader::grain_velocity_series(std::int64_t grain) const {
  if (grain < 0 || grain >= grains_) throw InputError(fmt::format("grain {} does not exist (0 to {})", grain, grains_ - 1));
  return h5::read_block(file_, "/particles/bulk/velocity/value", {0, static_cast<hsize_t>(grain), 0},
                        {static_cast<hsize_t>(frames()), 1, 2});
}

std::vector<double> TrajectoryReader::frame_velocities(std::int64_t frame) const {
  if (frame < 0 || frame >= frames()) throw InputError(fmt::format("frame {} does not exist (0 to {})", frame, frames() - 1));
  return h5::read_block(file_, "/particles/bulk/velocity/value", {static_cast<hsize_t>(frame), 0, 0},
                        {1, static_cast<hsize_t>(grains_), 2});
}

std::string TrajectoryReader::parameters_ini() const { return h5::read_string_attribute(file_, "/parameters", "run.ini"); }

std::string TrajectoryReader::parameter_history() const {
  return h5::exists(file_, "/granflow/parameter_history") ? h5::read_string(file_, "/granflow/parameter_history")
                                                           : std::string();
}

}  // namespace granflow
