#include "run_directory.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "error.hpp"
#include "parameter_options.hpp"

namespace fs = std::filesystem;

namespace granflow::run_dir {

void check_usable_for_new_run(const fs::path& dir) {
  if (dir.empty()) throw InputError("--out must name a directory (it is empty)");
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("--out '{}' exists and is not a directory", dir.string()));
  if (!fs::is_empty(dir, ec))
    throw InputError(fmt::format("--out '{}' is not empty: choose a new directory (existing run data is never overwritten)",
                                 dir.string()));
}

namespace {

void fsync_path(const fs::path& p, int flags) {
  const int fd = ::open(p.c_str(), flags);
  if (fd < 0) throw IoError(fmt::format("cannot open '{}' to sync it: {}", p.string(), std::strerror(errno)));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw IoError(fmt::format("cannot sync '{}': {}", p.string(), std::strerror(errno)));
}

fs::path temporary_beside(const fs::path& file) {
  return file.parent_path() / fmt::format(".{}.tmp.{}", file.filename().string(), ::getpid());
}

void commit(const fs::path& tmp, const fs::path& file) {
  fsync_path(tmp, O_RDONLY);
  std::error_code ec;
  fs::rename(tmp, file, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw IoError(fmt::format("cannot rename '{}' to '{}'", tmp.string(), file.string()));
  }
  fsync_path(file.parent_path().empty() ? fs::path(".") : file.parent_path(), O_RDONLY | O_DIRECTORY);
}

}  // namespace

void write_atomically(const fs::path& file, const std::string& content) {
  const fs::path tmp = temporary_beside(file);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << content;
    out.flush();
    if (!out) throw IoError(fmt::format("cannot write '{}'", tmp.string()));
  }
  commit(tmp, file);
}

Parameters read_parameters(const fs::path& dir) {
  const fs::path file = dir / kParameters;
  if (!fs::exists(file)) throw InputError(fmt::format("'{}' is not a run directory: {} is missing", dir.string(), kParameters));
  return read_parameter_file(file);
}

nlohmann::json read_status(const fs::path& dir) {
  const fs::path file = dir / kStatus;
  std::ifstream in(file);
  if (!in) throw InputError(fmt::format("'{}' is not a run directory: {} is missing", dir.string(), kStatus));
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("'{}' is malformed: {}", file.string(), e.what()));
  }
}

}  // namespace granflow::run_dir
