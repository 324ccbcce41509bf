#include "output.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include "error.hpp"
#include "run_directory.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

void check_output_file(const fs::path& file) {
  const fs::path parent = file.has_parent_path() ? file.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) throw InputError(fmt::format("'{}': folder '{}' does not exist", file.string(), parent.string()));
  if (fs::is_directory(file, ec)) throw InputError(fmt::format("'{}' is a folder: --out names the file to write", file.string()));
}

void write_output_file(const fs::path& file, const std::string& content) {
  check_output_file(file);
  run_dir::write_atomically(file, content);
}

StagingDir::StagingDir(const fs::path& target) : target_(target) {
  std::error_code ec;
  if (target.empty()) throw InputError("--out DIR is required");
  if (fs::exists(target, ec) && !(fs::is_directory(target, ec) && fs::is_empty(target, ec)))
    throw InputError(fmt::format("'{}' exists and is not an empty folder", target.string()));
  const fs::path abs = fs::absolute(target).lexically_normal();
  const fs::path parent = abs.has_filename() ? abs.parent_path() : abs.parent_path().parent_path();
  if (!fs::is_directory(parent, ec)) throw InputError(fmt::format("'{}': folder '{}' does not exist", target.string(), parent.string()));
  staging_ = parent / fmt::format(".{}.tmp.{}", abs.filename().string(), ::getpid());
  fs::remove_all(staging_, ec);
  fs::create_directory(staging_);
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
