#include "output.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <iostream>
#include <optional>
#include <set>

#include "error.hpp"
#include "run_directory.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {
// Whether `dir` holds run data that an output must never replace or enter: a run directory or any
// folder in it, or a campaign folder's own files and folders.
std::string run_data_at(const fs::path& dir, const fs::path& name) {
  std::error_code ec;
  const auto has = [&](const fs::path& d, const char* file) { return fs::exists(d / file, ec); };
  if (const auto run = run_dir::enclosing_run_directory(dir)) return fmt::format("run directory '{}'", run->string());
  const std::string sub = dir.filename().string();
  static const std::set<std::string> campaign_own = {run_dir::kCampaignMarker, "campaign.ini", "slurm.sh", "runs",
                                                     "configs", "state", "logs"};
  if (has(dir, run_dir::kCampaignMarker) && campaign_own.count(name.string()))
    return fmt::format("campaign folder '{}'", dir.string());
  if ((sub == "runs" || sub == "configs" || sub == "state" || sub == "logs") &&
      has(dir.parent_path(), run_dir::kCampaignMarker))
    return fmt::format("campaign folder '{}'", dir.parent_path().string());
  return "";
}

// The descriptor a path of this process's own streams names (/dev/stdout, /dev/fd/N,
// /proc/self/fd/N): written through, never replaced (that would replace the file the shell
// redirected to, and `>>` would lose what it held).
std::optional<int> own_descriptor(const fs::path& file) {
  const std::string f = file.lexically_normal().string();
  if (f == "/dev/stdout") return 1;
  if (f == "/dev/stderr") return 2;
  for (const std::string& prefix : std::vector<std::string>{"/dev/fd/", "/proc/self/fd/", fmt::format("/proc/{}/fd/", ::getpid())})
    if (f.rfind(prefix, 0) == 0) {
      int fd = -1;
      const auto [end, ec] = std::from_chars(f.data() + prefix.size(), f.data() + f.size(), fd);
      if (ec == std::errc() && end == f.data() + f.size()) return fd;
    }
  return std::nullopt;
}

// `--out` as the file to replace: a symbolic link's target, followed to its end (the link stays
// a link), or to this process's own stream on the way (a link to /dev/stdout). InputError for a
// loop.
fs::path link_target(const fs::path& file, const std::string& what) {
  std::error_code ec;
  fs::path target = file;
  for (int hops = 0; fs::is_symlink(target, ec) && !own_descriptor(target); ++hops) {
    if (hops == 40) throw InputError(fmt::format("{}: a loop of symbolic links", what));
    const fs::path to = fs::read_symlink(target, ec);
    if (ec) break;
    target = to.is_absolute() ? to : target.parent_path() / to;
  }
  return target;
}

// A device, a FIFO or a socket (after links): written to as it is, never replaced.
bool is_special(const fs::path& file) {
  std::error_code ec;
  const fs::file_status st = fs::status(file, ec);
  return !ec && fs::exists(st) && !fs::is_regular_file(st) && !fs::is_directory(st);
}

// InputError unless `parent` is a folder this user may create files in, and not run data that
// `name` would replace or enter.
void check_output_place(const fs::path& parent, const fs::path& name, const std::string& what) {
  std::error_code ec;
  if (!fs::is_directory(parent, ec))
    throw InputError(fmt::format("{}: '{}' {}", what, parent.string(),
                                 fs::exists(parent, ec) ? "is not a folder" : "does not exist (no such folder)"));
  // (Its real place: a link or '..' in the path must not lead into a run directory unseen.)
  const fs::path where = fs::weakly_canonical(fs::absolute(parent), ec);
  if (const std::string data = run_data_at(ec ? parent : where, name); !data.empty())
    throw InputError(fmt::format("{} is inside {}: write it elsewhere (run data is never overwritten)", what, data));
  if (::access(parent.c_str(), W_OK | X_OK) != 0) {
    const int error = errno;
    throw InputError(fmt::format("{}: folder '{}' cannot be written ({})", what, parent.string(), std::strerror(error)));
  }
}

void write_all(int fd, const std::string& content, const std::string& what) {
  for (std::size_t done = 0; done < content.size();) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw IoError(fmt::format("cannot write {}: {}", what, std::strerror(errno)));
    done += static_cast<std::size_t>(n);
  }
}
}  // namespace

namespace {
// Where an --out FILE goes, checked: a stream of this process (`-`, /dev/stdout, /dev/fd/N, or a
// link to one), a device or FIFO written as it is, or a file replaced whole.
struct OutputPlace {
  std::optional<int> descriptor;  // a stream
  bool special = false;           // a device or FIFO
  fs::path file;                  // what is written: the link's target
};

OutputPlace resolve_output(const fs::path& given, const std::vector<std::string>& inputs) {
  if (given.empty()) throw InputError("--out '': name a file (or '-' for standard output)");
  if (given == "-") return {1, false, given};
  const std::string what = fmt::format("--out '{}'", given.string());
  const auto stream = [&](int fd) {
    if (::fcntl(fd, F_GETFL) == -1 || run_dir::standard_stream_was_closed(fd))
      throw InputError(fmt::format("{}: descriptor {} is not open", what, fd));
    return OutputPlace{fd, false, given};
  };
  if (const auto fd = own_descriptor(given)) return stream(*fd);
  std::error_code ec;
  if (fs::is_directory(given, ec)) throw InputError(fmt::format("'{}' is a folder: --out names the file to write", given.string()));
  const fs::path file = link_target(given, what);
  if (const auto fd = own_descriptor(file)) return stream(*fd);
  if (is_special(file)) return {std::nullopt, true, file};  // (a device or FIFO such as /dev/null: nothing replaced)
  check_output_place(file.has_parent_path() ? file.parent_path() : fs::path("."), file.filename(), what);
  // (Never over an input: the output would replace what it was made from; nor over a file this
  // user could not write, as `>` would refuse it.)
  if (fs::exists(file, ec)) {
    for (const std::string& in : inputs)
      if (fs::equivalent(file, in, ec)) throw InputError(fmt::format("{} is an input: write it elsewhere", what));
    if (::access(file.c_str(), W_OK) != 0) {
      const int error = errno;
      throw InputError(fmt::format("{}: '{}' cannot be written ({})", what, file.string(), std::strerror(error)));
    }
  }
  return {std::nullopt, false, file};
}
}  // namespace

void check_output_file(const fs::path& given, const std::vector<std::string>& inputs) { resolve_output(given, inputs); }

void write_output_file(const fs::path& given, const std::string& content, const std::vector<std::string>& inputs) {
  const OutputPlace place = resolve_output(given, inputs);
  const std::string what = given == "-" ? std::string("standard output") : fmt::format("--out '{}'", given.string());
  if (place.descriptor) {
    std::cout << std::flush;
    if (run_dir::standard_stream_was_closed(*place.descriptor))  // (on /dev/null since the start: lost)
      throw IoError(fmt::format("cannot write {}: it was closed when analyze started", what));
    write_all(*place.descriptor, content, what);
    return;
  }
  if (place.special) {
    std::ofstream out(place.file, std::ios::binary);
    out << content;
    out.flush();
    if (!out) throw IoError(fmt::format("cannot write {}: {}", what, std::strerror(errno)));
    return;
  }
  struct stat before {};
  const bool existed = ::stat(place.file.c_str(), &before) == 0;
  try {
    run_dir::write_atomically(place.file, content);
    if (existed) ::chmod(place.file.c_str(), before.st_mode & 07777);  // (the file it replaced kept private stays so)
  } catch (const IoError& e) {  // (named by the path given first: the message goes on with the temporary file's)
    throw IoError(fmt::format("cannot write {}: {}", what, e.what()));
  }
}

StagingDir::StagingDir(const fs::path& target) : target_(target) {
  std::error_code ec;
  if (target.empty()) throw InputError("--out DIR is required");
  const std::string what = fmt::format("--out '{}'", target.string());
  if (target == "-") throw InputError(fmt::format("{}: this command writes a folder, not to standard output", what));
  // (Its real place, links and '..' resolved: the folder is built beside the one it becomes, so
  // that the rename stays on one file system, and a link to an empty folder stays a link.)
  const fs::path abs = fs::weakly_canonical(link_target(fs::absolute(target), what), ec);  // (a dangling link: its target)
  if (ec) throw InputError(fmt::format("{}: {}", what, ec.message()));
  const fs::path real = abs.has_filename() ? abs : abs.parent_path();
  target_ = real;
  if (fs::exists(real, ec) && !(fs::is_directory(real, ec) && fs::is_empty(real, ec)))
    throw InputError(fmt::format("'{}' exists and is not an empty folder", target.string()));
  const fs::path parent = real.parent_path();
  check_output_place(parent, real.filename(), what);
  staging_ = parent / fmt::format(".{}.tmp.{}", real.filename().string(), ::getpid());
  fs::remove_all(staging_, ec);
  if (!fs::create_directory(staging_, ec) || ec)  // (a folder this user cannot write in is bad input)
    throw InputError(fmt::format("{}: cannot create a folder in '{}' ({})", what, parent.string(),
                                 ec ? ec.message() : "it exists"));
}

StagingDir::~StagingDir() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void StagingDir::commit() {
  std::error_code ec;
  if (fs::exists(target_, ec)) fs::remove(target_);  // empty, checked in the constructor
  fs::rename(staging_, target_);
  committed_ = true;
}

}  // namespace granflow::analyze
