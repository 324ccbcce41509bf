#include "run_directory.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "error.hpp"
#include "parameter_options.hpp"

namespace fs = std::filesystem;

namespace granflow::run_dir {

std::optional<fs::path> enclosing_run_directory(const fs::path& dir) {
  std::error_code ec;
  for (fs::path up = fs::weakly_canonical(fs::absolute(dir), ec); !ec && !up.empty(); up = up.parent_path()) {
    if (fs::exists(up / kParameters, ec) &&
        (fs::is_directory(up / "checkpoints", ec) || fs::is_directory(up / "segments", ec) ||
         fs::exists(up / kStatus, ec) || fs::exists(up / "trajectory.h5", ec)))
      return up;
    if (up == up.root_path()) break;
  }
  return std::nullopt;
}

void check_not_inside_a_run(const fs::path& dir, const std::string& what) {
  // Never inside another run's directory (its segments or checkpoints, say): copies and archives
  // of that run would carry this one, and a reader working there could take its files for the
  // other's. (A campaign's runs are inside the campaign's folder, which is no run.)
  std::error_code ec;
  if (const auto run = enclosing_run_directory(fs::absolute(dir, ec).parent_path()))
    throw InputError(fmt::format("{} is inside the run directory '{}': choose a directory outside it (a run's "
                                 "directory holds that run only)",
                                 what, run->string()));
}

namespace {
bool g_closed_at_start[3] = {false, false, false};
}  // namespace

void reopen_closed_standard_streams() {
  for (int fd = 0; fd < 3; ++fd) {
    if (::fcntl(fd, F_GETFD) != -1 || errno != EBADF) continue;
    // (open takes the lowest free number: this one, the lower ones being open by now)
    const int got = ::open("/dev/null", fd == 0 ? O_RDONLY : O_WRONLY);
    if (got >= 0 && got != fd) {  // (cannot be, but never leave a stray descriptor)
      ::dup2(got, fd);
      ::close(got);
    }
    g_closed_at_start[fd] = true;
  }
}

bool standard_stream_was_closed(int fd) { return fd >= 0 && fd < 3 && g_closed_at_start[fd]; }

void check_usable_for_new_run(const fs::path& dir) {
  if (dir.empty()) throw InputError("--out must name a directory (it is empty)");
  check_not_inside_a_run(dir, fmt::format("--out '{}'", dir.string()));
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("--out '{}' exists and is not a directory", dir.string()));
  if (!fs::is_empty(dir, ec))
    throw InputError(fmt::format("--out '{}' is not empty: choose a new directory (existing run data is never overwritten)",
                                 dir.string()));
}

void fsync_path(const fs::path& p) {
  const fs::path target = p.empty() ? fs::path(".") : p;
  std::error_code ec;
  const int flags = fs::is_directory(target, ec) ? (O_RDONLY | O_DIRECTORY) : O_RDONLY;
  const int fd = ::open(target.c_str(), flags);
  if (fd < 0) throw IoError(fmt::format("cannot open '{}' to sync it: {}", target.string(), std::strerror(errno)));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw IoError(fmt::format("cannot sync '{}': {}", target.string(), std::strerror(errno)));
}

void pwrite_all(int fd, const void* data, std::size_t n, std::int64_t at, const std::string& what) {
  const auto* p = static_cast<const unsigned char*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, static_cast<off_t>(at));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0)  // (0 for a positive count: nothing can be written, not a reason to retry forever)
      throw IoError(fmt::format("cannot {}: {}", what, w < 0 ? std::strerror(errno) : "nothing was written"));
    p += w, n -= static_cast<std::size_t>(w), at += w;
  }
}

void write_durably(const fs::path& file, const std::function<void(const fs::path& tmp)>& write) {
  const fs::path tmp = file.parent_path() / fmt::format(".{}.tmp.{}", file.filename().string(), ::getpid());
  std::error_code ec;
  try {
    write(tmp);
    fsync_path(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, file, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw IoError(fmt::format("cannot rename '{}' to '{}'", tmp.string(), file.string()));
  }
  fsync_path(file.parent_path());
}

bool holds(const fs::path& file, const std::string& content) {
  std::ifstream in(file, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return in && text.str() == content;
}

void write_atomically(const fs::path& file, const std::string& content) {
  write_durably(file, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << content;
    out.flush();
    if (!out) throw IoError(fmt::format("cannot write '{}': {}", tmp.string(), std::strerror(errno)));
  });
}

Parameters read_parameters(const fs::path& dir) {
  const fs::path file = dir / kParameters;
  if (std::error_code ec; !fs::exists(dir, ec))
    throw InputError(fmt::format("'{}' is not a run directory: {}", dir.string(),
                                 ec && ec != std::errc::no_such_file_or_directory ? ec.message() : "it does not exist"));
  if (std::error_code ec; !fs::is_directory(dir, ec))
    throw InputError(fmt::format("'{}' is not a run directory: it is not a directory", dir.string()));
  if (!fs::exists(file)) throw InputError(fmt::format("'{}' is not a run directory: {} is missing", dir.string(), kParameters));
  return read_parameter_file(file);
}

nlohmann::json read_campaign_marker(const fs::path& dir) {
  const fs::path file = dir / kCampaignMarker;
  std::optional<nlohmann::json> m;
  if (std::ifstream in(file); in) {
    try {
      m = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception&) {
    }
  }
  if (!m || !m->is_object() || !m->contains("format") || (*m)["format"] != kCampaignFormat)
    throw InputError(fmt::format("'{}' is not a granflow campaign folder ({} is missing or damaged{})", dir.string(),
                                 kCampaignMarker, m ? fmt::format(": no \"format\": \"{}\"", kCampaignFormat) : ""));
  const auto damaged = [&](const std::string& why) {
    return InputError(fmt::format("'{}' is damaged: {} (restore it from a copy; nothing was changed)", file.string(), why));
  };
  if (!m->contains("runs") || !(*m)["runs"].is_array()) throw damaged("\"runs\" is not a list");
  for (const nlohmann::json& r : (*m)["runs"]) {
    if (!r.is_object() || !r.contains("name") || !r["name"].is_string()) throw damaged("a run of \"runs\" has no name");
    const auto name = r["name"].get<std::string>();
    if (name.empty() || name.find('/') != std::string::npos || name == "." || name == "..")
      throw damaged(fmt::format("a run is named '{}', which is not a directory name", name));
  }
  if (m->contains("name") && !(*m)["name"].is_string()) throw damaged("\"name\" is not a string");
  if (m->contains("jobs") && !(*m)["jobs"].is_number_integer()) throw damaged("\"jobs\" is not an integer");
  if (m->contains("ns_per_particle_step") && !(*m)["ns_per_particle_step"].is_number())
    throw damaged("\"ns_per_particle_step\" is not a number");
  return *m;
}

std::optional<bool> lock_held(const fs::path& dir) {
  const int fd = ::open((dir / ".lock").c_str(), O_RDONLY);
  if (fd < 0) {
    if (errno == ENOENT) return false;  // (no lock file: none taken here)
    return std::nullopt;                // (another user's 0600 lock, an I/O error: unknown)
  }
  const int locked = ::flock(fd, LOCK_SH | LOCK_NB);
  const int error = errno;
  ::close(fd);  // (releases the shared lock, if taken)
  if (locked == 0) return false;
  if (error == EWOULDBLOCK) return true;
  return std::nullopt;
}

std::string host_name() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0) return "";
  return name;
}

bool written_here(const nlohmann::json& status) {
  if (!status.is_object() || !status.contains("host") || !status["host"].is_string()) return false;
  const std::string host = status["host"].get<std::string>();
  return !host.empty() && host == host_name();
}

nlohmann::json read_status(const fs::path& dir) {
  const fs::path file = dir / kStatus;
  std::ifstream in(file);
  if (!in) throw InputError(fmt::format("'{}' is not a run directory: {} is missing", dir.string(), kStatus));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("'{}' is malformed: {} (the run's next checkpoint, or sim resume, writes it again)",
                                 file.string(), e.what()));
  }
  // Readers look fields up by name: anything but an object is as malformed as broken JSON.
  if (!j.is_object())
    throw InputError(fmt::format("'{}' is malformed: it holds a JSON {}, not an object (the run's next checkpoint, or "
                                 "sim resume, writes it again)",
                                 file.string(), j.type_name()));
  // The fields every status.json has (DESIGN.md §9), each of its type: a file that is valid JSON
  // can still be damaged, and would be passed on as the run's state.
  const auto check = [&](const char* key, bool (nlohmann::json::*is)() const noexcept, const char* type) {
    if (!j.contains(key) || !(j[key].*is)())
      throw InputError(fmt::format("'{}' is malformed: its \"{}\" is {}, not {} (the run's next checkpoint, or sim "
                                   "resume, writes it again)",
                                   file.string(), key, j.contains(key) ? j[key].dump() : "missing", type));
  };
  check("stage", &nlohmann::json::is_string, "a string");
  check("finished", &nlohmann::json::is_boolean, "true or false");
  check("step", &nlohmann::json::is_number_integer, "an integer");
  check("strain", &nlohmann::json::is_number, "a number");
  return j;
}

}  // namespace granflow::run_dir
