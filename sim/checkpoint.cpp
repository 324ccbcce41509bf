#include "checkpoint.hpp"

#include <fmt/format.h>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "h5.hpp"
#include "run_directory.hpp"

namespace fs = std::filesystem;

namespace granflow {

namespace {

constexpr const char* kRoot = "/checkpoint";

// FNV-1a, 64 bit, over names and raw bytes in the order the fields are visited.
struct Checksum {
  std::uint64_t h = 1469598103934665603ULL;
  void add(const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t k = 0; k < n; ++k) {
      h ^= p[k];
      h *= 1099511628211ULL;
    }
  }
  void add(const std::string& s) { add(s.data(), s.size()); }
};

// The file checksum trailer: the last 32 bytes of a checkpoint are a magic string, the length
// of the HDF5 file before them and the FNV-1a 64 of those bytes, both little-endian uint64.
// HDF5 ignores bytes past the end of its file, so the checkpoint stays an ordinary HDF5 file.
constexpr char kTrailerMagic[16] = {'g', 'r', 'a', 'n', 'f', 'l', 'o', 'w', '-', 'c', 'k', 'p', 't', '-', 'v', '2'};
constexpr std::size_t kTrailerSize = 32;

void put_u64(unsigned char* p, std::uint64_t x) {
  for (int k = 0; k < 8; ++k) p[k] = static_cast<unsigned char>(x >> (8 * k));
}
std::uint64_t get_u64(const unsigned char* p) {
  std::uint64_t x = 0;
  for (int k = 0; k < 8; ++k) x |= static_cast<std::uint64_t>(p[k]) << (8 * k);
  return x;
}

// A file descriptor that closes itself.
struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// FNV-1a 64 of the first `length` bytes of the file open as `fd`.
std::uint64_t hash_prefix(int fd, std::uint64_t length, const fs::path& file) {
  Checksum sum;
  std::vector<unsigned char> buf(1 << 20);
  std::uint64_t done = 0;
  while (done < length) {
    const std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(buf.size(), length - done));
    const ssize_t got = ::pread(fd, buf.data(), want, static_cast<off_t>(done));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0)
      throw CheckpointError(fmt::format("'{}': cannot read it: {}", file.string(), got < 0 ? std::strerror(errno) : "it shrank"));
    sum.add(buf.data(), static_cast<std::size_t>(got));
    done += static_cast<std::uint64_t>(got);
  }
  return sum.h;
}

// Verifies the trailer before anything else reads the file; throws CheckpointError naming the problem.
void verify_file_checksum(const fs::path& file) {
  // (Opened without waiting: a FIFO in a checkpoint's place would block a plain open forever.)
  if (std::error_code ec; fs::exists(file, ec) && !fs::is_regular_file(file, ec))
    throw CheckpointError(fmt::format("'{}' is not a regular file", file.string()));
  const Fd in{::open(file.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK)};
  if (in.fd < 0) throw CheckpointError(fmt::format("'{}' cannot be opened: {}", file.string(), std::strerror(errno)));
  const off_t end = ::lseek(in.fd, 0, SEEK_END);
  if (end < 0) throw CheckpointError(fmt::format("'{}' cannot be read: {}", file.string(), std::strerror(errno)));
  const auto size = static_cast<std::uint64_t>(end);
  unsigned char t[kTrailerSize];
  if (size < kTrailerSize || ::pread(in.fd, t, kTrailerSize, static_cast<off_t>(size - kTrailerSize)) !=
                                 static_cast<ssize_t>(kTrailerSize) ||
      std::memcmp(t, kTrailerMagic, sizeof kTrailerMagic) != 0)
    throw CheckpointError(fmt::format(
        "'{}' has no file checksum: it is truncated or damaged, or was written by a granflow older than checkpoint "
        "format version {} (resume it with the granflow that wrote it)",
        file.string(), kFirstFormatWithTrailer));
  const std::uint64_t length = get_u64(t + 16), stored = get_u64(t + 24);
  if (length != size - kTrailerSize)
    throw CheckpointError(fmt::format("'{}': its file checksum covers {} bytes, but {} precede it: the file is damaged",
                                      file.string(), length, size - kTrailerSize));
  const std::uint64_t computed = hash_prefix(in.fd, length, file);
  if (computed != stored)
    throw CheckpointError(fmt::format("'{}': file checksum mismatch (stored {:016x}, computed {:016x}): the file is corrupt",
                                      file.string(), stored, computed));
}

void append_file_checksum(const fs::path& file) {
  const Fd out{::open(file.c_str(), O_RDWR | O_CLOEXEC)};
  if (out.fd < 0) throw IoError(fmt::format("cannot open '{}' to checksum it: {}", file.string(), std::strerror(errno)));
  const off_t end = ::lseek(out.fd, 0, SEEK_END);
  if (end < 0) throw IoError(fmt::format("cannot read '{}': {}", file.string(), std::strerror(errno)));
  unsigned char t[kTrailerSize];
  std::memcpy(t, kTrailerMagic, sizeof kTrailerMagic);
  put_u64(t + 16, static_cast<std::uint64_t>(end));
  put_u64(t + 24, hash_prefix(out.fd, static_cast<std::uint64_t>(end), file));
  run_dir::pwrite_all(out.fd, t, kTrailerSize, end, fmt::format("write the file checksum of '{}'", file.string()));
}

class WriteArchive {
 public:
  explicit WriteArchive(const h5::File& f) : f_(f) {}
  template <class T, class Allocator>
  void array(const std::string& name, const std::vector<T, Allocator>& v) {
    h5::write(f_, path(name), v);
    sum_.add(name);
    sum_.add(v.data(), v.size() * sizeof(T));
  }
  void scalar(const std::string& name, const double& x) { array(name, std::vector<double>{x}); }
  void scalar(const std::string& name, const std::int64_t& x) { array(name, std::vector<std::int64_t>{x}); }
  void scalar(const std::string& name, const std::int32_t& x) { array(name, std::vector<std::int32_t>{x}); }
  void text(const std::string& name, const std::string& s) {
    h5::write_string(f_, path(name), s);
    sum_.add(name);
    sum_.add(s);
  }
  std::uint64_t checksum() const { return sum_.h; }

 private:
  std::string path(const std::string& name) const { return std::string(kRoot) + "/" + name; }
  const h5::File& f_;
  Checksum sum_;
};

class ReadArchive {
 public:
  explicit ReadArchive(const h5::File& f) : f_(f) {}
  template <class T, class Allocator>
  void array(const std::string& name, std::vector<T, Allocator>& v) {
    const std::vector<T> values = [&] {
      if constexpr (std::is_same_v<T, double>) return h5::read_doubles(f_, path(name));
      else if constexpr (std::is_same_v<T, std::int64_t>) return h5::read_int64s(f_, path(name));
      else {
        static_assert(std::is_same_v<T, std::int32_t>, "checkpoints store double, int64 and int32 arrays");
        return h5::read_int32s(f_, path(name));
      }
    }();
    v.assign(values.begin(), values.end());  // (into the state's own allocator: CacheLineVector)
    sum_.add(name);
    sum_.add(v.data(), v.size() * sizeof(T));
  }
  template <class T>
  void scalar(const std::string& name, T& x) {
    std::vector<T> v;
    array(name, v);
    if (v.size() != 1) throw CheckpointError(fmt::format("'{}': {} is not a scalar", f_.path(), name));
    x = v[0];
  }
  void text(const std::string& name, std::string& s) {
    s = h5::read_string(f_, path(name));
    sum_.add(name);
    sum_.add(s);
  }
  std::uint64_t checksum() const { return sum_.h; }

 private:
  std::string path(const std::string& name) const { return std::string(kRoot) + "/" + name; }
  const h5::File& f_;
  Checksum sum_;
};

// The one list of everything a checkpoint holds. Reading and writing both go through it, so
// they cannot drift apart. `a` is a WriteArchive or ReadArchive; `c` is const for writing.
template <class A, class C>
void visit(A& a, C& c, std::int64_t version = kCheckpointFormat) {
  auto& s = c.state;
  auto& g = s.grains;
  auto i64 = [&](const std::string& name, auto& field) {
    std::int64_t v = static_cast<std::int64_t>(field);
    a.scalar(name, v);
    if constexpr (!std::is_const_v<std::remove_reference_t<decltype(field)>>)
      field = static_cast<std::remove_reference_t<decltype(field)>>(v);
  };
  auto f64 = [&](const std::string& name, auto& field) {
    double v = field;
    a.scalar(name, v);
    if constexpr (!std::is_const_v<std::remove_reference_t<decltype(field)>>) field = v;
  };
  i64("bulk_count", s.bulk_count);
  i64("wall_count", s.wall_count);
  f64("lx", s.lx);
  {
    std::int64_t seed;
    std::memcpy(&seed, &s.seed, sizeof seed);
    a.scalar("seed", seed);
    if constexpr (!std::is_const_v<C>) std::memcpy(&s.seed, &seed, sizeof seed);
  }
  a.array("wall_dx", s.wall_dx);
  a.array("wall_dy", s.wall_dy);
  a.array("grains/x", g.x);
  a.array("grains/y", g.y);
  a.array("grains/vx", g.vx);
  a.array("grains/vy", g.vy);
  a.array("grains/w", g.w);
  a.array("grains/fx", g.fx);
  a.array("grains/fy", g.fy);
  a.array("grains/torque", g.torque);
  a.array("grains/radius", g.radius);
  a.array("grains/mass", g.mass);
  a.array("grains/image", g.image);
  for (int w = 0; w < 2; ++w) {
    auto& wall = s.walls[w];
    const std::string p = fmt::format("walls/{}/", w == 0 ? "bottom" : "top");
    f64(p + "y", wall.y);
    f64(p + "vy", wall.vy);
    f64(p + "x_shift", wall.x_shift);
    f64(p + "vx", wall.vx);
    f64(p + "force_x", wall.force_x);
    f64(p + "force_y", wall.force_y);
    f64(p + "force_ext_y", wall.force_ext_y);
    f64(p + "damping", wall.damping);
    f64(p + "damping_force_y", wall.damping_force_y);
    f64(p + "mass", wall.mass);
  }
  a.array("pairs/i", s.pairs.i);
  a.array("pairs/j", s.pairs.j);
  a.array("pairs/xi", s.pairs.xi);
  a.array("pairs/x_at_build", s.pairs.x_at_build);
  a.array("pairs/y_at_build", s.pairs.y_at_build);
  auto& pr = s.protocol;
  i64("protocol/stage", pr.stage);
  i64("protocol/step", pr.step);
  i64("protocol/stage_start_step", pr.stage_start_step);
  i64("protocol/shear_start_step", pr.shear_start_step);
  i64("protocol/production_start_step", pr.production_start_step);
  f64("protocol/shear_rate", pr.shear_rate);
  f64("protocol/wall_speed", pr.wall_speed);
  f64("protocol/ly_compacted", pr.ly_compacted);
  i64("protocol/pre_strain_steps", pr.pre_strain_steps);
  i64("protocol/production_steps", pr.production_steps);
  i64("protocol/sample_interval", pr.sample_interval);
  i64("protocol/frame_interval", pr.frame_interval);
  i64("protocol/profile_bins", pr.profile_bins);
  i64("protocol/window_steps", pr.window_steps);
  i64("protocol/window_count", pr.window_count);
  f64("protocol/window_ly_sum", pr.window_ly_sum);
  a.array("protocol/window_ly_means", pr.window_ly_means);
  i64("protocol/compaction_capped", pr.compaction_capped);
  auto& iv = s.interval;
  i64("interval/steps", iv.steps);
  f64("interval/shear_force", iv.shear_force);
  f64("interval/normal_force", iv.normal_force);
  f64("interval/dissipation_collisional", iv.dissipation_collisional);
  f64("interval/dissipation_sliding", iv.dissipation_sliding);
  f64("interval/wall_damping", iv.wall_damping);
  f64("interval/sliding_spring_change", iv.sliding_spring_change);
  f64("interval/external_work_rate", iv.external_work_rate);
  auto& e = s.energy;
  f64("energy/external_work", e.external_work);
  f64("energy/dissipated_collisional", e.dissipated_collisional);
  f64("energy/dissipated_sliding", e.dissipated_sliding);
  f64("energy/dissipated_wall", e.dissipated_wall);
  f64("energy/sliding_spring_change", e.sliding_spring_change);
  a.array("store/segment_frames", c.store.segment_frames);
  a.array("store/segment_samples", c.store.segment_samples);
  a.text("run_ini", c.run_ini);
  a.text("parameter_hash", c.parameter_hash);
  if (version >= 3) a.text("parameter_history", c.parameter_history);
}

void check_sizes(const Checkpoint& c, const fs::path& file) {
  const SimState& s = c.state;
  const std::size_t n = static_cast<std::size_t>(s.bulk_count) + 2 * static_cast<std::size_t>(s.wall_count);
  const Grains& g = s.grains;
  for (const auto* v : {&g.x, &g.y, &g.vx, &g.vy, &g.w, &g.fx, &g.fy, &g.torque, &g.radius, &g.mass, &s.pairs.x_at_build,
                        &s.pairs.y_at_build})
    if (v->size() != n) throw CheckpointError(fmt::format("'{}': particle arrays do not match the grain counts", file.string()));
  if (g.image.size() != n || s.wall_dx.size() != 2 * static_cast<std::size_t>(s.wall_count) ||
      s.wall_dy.size() != s.wall_dx.size())
    throw CheckpointError(fmt::format("'{}': wall or image arrays do not match the grain counts", file.string()));
  const std::size_t m = s.pairs.i.size();
  if (s.pairs.j.size() != m || s.pairs.xi.size() != m)
    throw CheckpointError(fmt::format("'{}': pair arrays differ in length", file.string()));
  for (std::size_t q = 0; q < m; ++q) {
    const std::int32_t i = s.pairs.i[q], j = s.pairs.j[q];
    if (i < 0 || j < 0 || static_cast<std::size_t>(i) >= n || static_cast<std::size_t>(j) >= n || i >= j)
      throw CheckpointError(fmt::format("'{}': pair {} refers to invalid grains", file.string(), q));
    // As rebuild_pairs makes the list: each pair once, sorted by (i, j).
    if (q > 0 && (i < s.pairs.i[q - 1] || (i == s.pairs.i[q - 1] && j <= s.pairs.j[q - 1])))
      throw CheckpointError(fmt::format("'{}': pair {} is out of order or repeated (the list is sorted by (i, j))",
                                        file.string(), q));
  }
  if (c.store.segment_frames.size() != c.store.segment_samples.size())
    throw CheckpointError(fmt::format("'{}': store counters differ in length", file.string()));
  const int stage = static_cast<int>(s.protocol.stage);
  if (stage < 0 || stage > static_cast<int>(Stage::kFinished))
    throw CheckpointError(fmt::format("'{}': unknown protocol stage {}", file.string(), stage));
}

std::int64_t format_version(const h5::File& f, const fs::path& file) {
  std::int64_t version = 0;
  h5::Handle root(H5Oopen(f.id(), kRoot, H5P_DEFAULT));
  if (H5Aexists(root.id(), "format_version") <= 0)
    throw CheckpointError(fmt::format("'{}' has no format version", file.string()));
  h5::Handle attr(H5Aopen(root.id(), "format_version", H5P_DEFAULT));
  const h5::Handle type(attr.id() < 0 ? H5I_INVALID_HID : H5Aget_type(attr.id()));
  const h5::Handle space(attr.id() < 0 ? H5I_INVALID_HID : H5Aget_space(attr.id()));
  // One integer: H5Aread writes every element of the attribute into `version`.
  if (type.id() < 0 || space.id() < 0 || H5Tget_class(type.id()) != H5T_INTEGER ||
      H5Sget_simple_extent_npoints(space.id()) != 1 || H5Aread(attr.id(), H5T_NATIVE_INT64, &version) < 0)
    throw CheckpointError(fmt::format("'{}': cannot read the format version", file.string()));
  return version;
}

}  // namespace

void write_checkpoint(const fs::path& file, const Checkpoint& c) {
  run_dir::write_durably(file, [&](const fs::path& tmp) {
    h5::File f = h5::File::create(tmp);
    h5::create_group(f, kRoot);
    WriteArchive a(f);
    visit(a, c);
    h5::set_attribute(f, kRoot, "format_version", kCheckpointFormat);
    h5::set_attribute(f, kRoot, "checksum", fmt::format("{:016x}", a.checksum()));
    f.flush();
    f.close();
    append_file_checksum(tmp);
  });
}

Checkpoint read_checkpoint(const fs::path& file) {
  Checkpoint c;
  verify_file_checksum(file);
  try {
    const h5::File f = h5::File::open_read(file);
    if (!h5::exists(f, kRoot)) throw CheckpointError(fmt::format("'{}' is not a granflow checkpoint", file.string()));
    const std::int64_t version = format_version(f, file);
    if (version < kOldestCheckpointFormatRead || version > kCheckpointFormat)
      throw CheckpointError(fmt::format(
          "'{}' has checkpoint format version {}, but this granflow reads version {}{}", file.string(), version,
          kCheckpointFormat,
          kOldestCheckpointFormatRead < kCheckpointFormat ? fmt::format(" (and {})", kOldestCheckpointFormatRead) : ""));
    const std::string stored = h5::read_string_attribute(f, kRoot, "checksum");
    ReadArchive a(f);
    visit(a, c, version);
    if (stored != fmt::format("{:016x}", a.checksum()))
      throw CheckpointError(fmt::format("'{}': checksum mismatch (stored {}, computed {:016x}): the file is corrupt",
                                        file.string(), stored, a.checksum()));
  } catch (const CheckpointError&) {
    throw;
  } catch (const std::exception& e) {
    throw CheckpointError(fmt::format("'{}' is unreadable: {}", file.string(), e.what()));
  }
  check_sizes(c, file);
  return c;
}

void reseal_checkpoint(const fs::path& file) {
  std::string checksum;
  try {
    const h5::File f = h5::File::open_read(file);
    Checkpoint c;
    ReadArchive a(f);
    visit(a, c, format_version(f, file));
    checksum = fmt::format("{:016x}", a.checksum());
  } catch (const std::exception&) {
    // Fields missing or malformed: the reader refuses them before it compares checksums.
  }
  {
    // HDF5 truncates the file to its own end when it closes it for writing: the old trailer goes.
    const h5::Handle f(H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT));
    if (f.id() < 0) throw IoError(fmt::format("HDF5: cannot open '{}' to reseal it", file.string()));
    if (!checksum.empty()) {
      const h5::Handle root(H5Oopen(f.id(), kRoot, H5P_DEFAULT));
      const h5::Handle type(H5Tcopy(H5T_C_S1));
      H5Tset_size(type.id(), checksum.size());  // the string type of h5::set_attribute
      H5Tset_strpad(type.id(), H5T_STR_NULLPAD);
      H5Tset_cset(type.id(), H5T_CSET_UTF8);
      const h5::Handle space(H5Screate(H5S_SCALAR));
      if (root.id() < 0 || (H5Aexists(root.id(), "checksum") > 0 && H5Adelete(root.id(), "checksum") < 0))
        throw IoError(fmt::format("HDF5: cannot replace the checksum of '{}'", file.string()));
      const h5::Handle attr(H5Acreate2(root.id(), "checksum", type.id(), space.id(), H5P_DEFAULT, H5P_DEFAULT));
      if (attr.id() < 0 || H5Awrite(attr.id(), type.id(), checksum.data()) < 0)
        throw IoError(fmt::format("HDF5: cannot write the checksum of '{}'", file.string()));
    }
  }
  append_file_checksum(file);
}

fs::path newest_checkpoint_path(const fs::path& dir) { return dir / "checkpoint.h5"; }
fs::path previous_checkpoint_path(const fs::path& dir) { return dir / "checkpoint.prev.h5"; }
namespace {
fs::path incoming_checkpoint_path(const fs::path& dir) { return dir / "checkpoint.new.h5"; }
}  // namespace

bool any_checkpoint(const fs::path& dir) {
  std::error_code ec;
  for (const fs::path& p : {newest_checkpoint_path(dir), previous_checkpoint_path(dir)})
    if (fs::exists(p, ec)) return true;
  if (!fs::exists(incoming_checkpoint_path(dir), ec)) return false;
  try {
    verify_file_checksum(incoming_checkpoint_path(dir));
    return true;
  } catch (const CheckpointError&) {
    return false;
  }
}

void complete_interrupted_save(const fs::path& dir, LoadedCheckpoint& loaded) {
  if (loaded.file != incoming_checkpoint_path(dir)) return;
  std::error_code ec;
  fs::rename(loaded.file, newest_checkpoint_path(dir), ec);
  if (ec)
    throw IoError(fmt::format("cannot rename '{}' to '{}': {}", loaded.file.string(),
                              newest_checkpoint_path(dir).string(), ec.message()));
  run_dir::fsync_path(dir);
  loaded.file = newest_checkpoint_path(dir);
}

void save_checkpoint(const fs::path& dir, const Checkpoint& c) {
  const fs::path newest = newest_checkpoint_path(dir), previous = previous_checkpoint_path(dir);
  const fs::path incoming = incoming_checkpoint_path(dir);
  write_checkpoint(incoming, c);  // complete and synced before anything else moves
  std::error_code ec;
  if (fs::exists(newest)) {
    fs::rename(newest, previous, ec);
    if (ec) throw IoError(fmt::format("cannot rename '{}' to '{}'", newest.string(), previous.string()));
  }
  fs::rename(incoming, newest, ec);
  if (ec) throw IoError(fmt::format("cannot rename '{}' to '{}'", incoming.string(), newest.string()));
  run_dir::fsync_path(dir);
}

LoadedCheckpoint load_checkpoint(const fs::path& dir) {
  // A kill between the two renames of save_checkpoint leaves a complete checkpoint.new.h5 (it is
  // renamed into place only once synced) beside the previous generation.
  std::vector<std::pair<fs::path, std::string>> problems;  // (file, what is wrong with it)
  bool found = false;
  LoadedCheckpoint out;
  // (A reader beside a running process, as sim status is, can find a file renamed away between
  // the listing and the read: gone, it is no damage, and the files are listed again.)
  for (int listing = 0; listing < 3; ++listing) {
    std::vector<fs::path> candidates;
    for (const fs::path& p : {incoming_checkpoint_path(dir), newest_checkpoint_path(dir), previous_checkpoint_path(dir)})
      if (fs::exists(p)) candidates.push_back(p);
    if (candidates.empty()) throw CheckpointError(fmt::format("no checkpoint in '{}'", dir.string()));
    problems.clear();
    found = false;
    bool moved = false;
    for (const fs::path& p : candidates) {
      try {
        Checkpoint c = read_checkpoint(p);
        if (!found || c.state.protocol.step > out.checkpoint.state.protocol.step) {
          out.checkpoint = std::move(c);
          out.file = p;
          found = true;
        }
      } catch (const CheckpointError& e) {
        if (std::error_code ec; !fs::exists(p, ec)) {
          moved = true;
          continue;
        }
        problems.emplace_back(p, e.what());
      }
    }
    if (!moved) break;
  }
  if (!found) {
    std::string all;
    for (const auto& [file, problem] : problems) all += "\n  " + problem;
    throw CheckpointError(fmt::format("no valid checkpoint in '{}' (nothing was deleted):{}", dir.string(), all));
  }
  // Beside checkpoint.h5, a checkpoint.new.h5 that does not verify is one a kill stopped while it
  // was written: no warning. (A resume renames a complete one it goes on from into place first,
  // complete_interrupted_save, so the next save never writes over the only copy of a state.)
  std::error_code ec;
  const bool newest_there = fs::exists(newest_checkpoint_path(dir), ec);
  for (const auto& [file, problem] : problems)
    if (file != incoming_checkpoint_path(dir) || !newest_there)
      out.warnings.push_back(problem + "; resuming from " + out.file.string());
  // Without checkpoint.h5, only a kill between save_checkpoint's two renames leaves the newest
  // state, in checkpoint.new.h5: anything else (an incomplete copy, a deleted file) goes back to an
  // older state without a word otherwise.
  if (out.file == previous_checkpoint_path(dir) && !newest_there)
    out.warnings.push_back(fmt::format("'{}' is missing (deleted, or not copied with the run?); resuming from the older "
                                       "{} at step {}",
                                       newest_checkpoint_path(dir).string(), out.file.string(),
                                       out.checkpoint.state.protocol.step));
  return out;
}

}  // namespace granflow
