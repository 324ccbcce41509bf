#include "output.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>

#include "error.hpp"
#include "run_directory.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {
// Whether `dir` holds run data that an output file must never replace: a run directory, its
// segments or checkpoints, or a campaign folder's own files and folders.
std::string run_data_at(const fs::path& dir, const fs::path& name) {
  std::error_code ec;
  const auto has = [&](const fs::path& d, const char* file) { return fs::exists(d / file, ec); };
  if (has(dir, run_dir::kParameters)) return fmt::format("run directory '{}'", dir.string());
  const std::string sub = dir.filename().string();
  if ((sub == "segments" || sub == "checkpoints") && has(dir.parent_path(), run_dir::kParameters))
    return fmt::format("run directory '{}'", dir.parent_path().string());
  if (has(dir, run_dir::kCampaignMarker) && (name == run_dir::kCampaignMarker || name == "campaign.ini" || name == "slurm.sh"))
    return fmt::format("campaign folder '{}'", dir.string());
  if ((sub == "runs" || sub == "configs" || sub == "state" || sub == "logs") &&
      has(dir.parent_path(), run_dir::kCampaignMarker))
    return fmt::format("campaign folder '{}'", dir.parent_path().string());
  return "";
}
}  // namespace

namespace {
// `--out` as the file to replace: a symbolic link's target (the link stays a link).
fs::path link_target(const fs::path& file) {
  std::error_code ec;
  fs::path target = file;
  for (int hops = 0; hops < 40 && fs::is_symlink(target, ec); ++hops) {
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

// InputError unless this user may create files in `dir`.
void check_writable_folder(const fs::path& dir, const std::string& what) {
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    const int error = errno;
    throw InputError(fmt::format("{}: folder '{}' cannot be written ({})", what, dir.string(), std::strerror(error)));
  }
}

// InputError unless `parent` is a folder: it does not exist, or it is a file.
void check_folder(const fs::path& parent, const std::string& what) {
  std::error_code ec;
  if (fs::is_directory(parent, ec)) return;
  throw InputError(fmt::format("{}: '{}' {}", what, parent.string(),
                               fs::exists(parent, ec) ? "is not a folder" : "does not exist (no such folder)"));
}
}  // namespace

void check_output_file(const fs::path& given, const std::vector<std::string>& inputs) {
  if (given.empty()) throw InputError("--out '': name a file (or '-' for standard output)");
  if (given == "-") return;
  const std::string what = fmt::format("--out '{}'", given.string());
  std::error_code ec;
  if (fs::is_directory(given, ec)) throw InputError(fmt::format("'{}' is a folder: --out names the file to write", given.string()));
  if (is_special(given)) return;  // (a device or FIFO such as /dev/null: written to, nothing replaced)
  const fs::path file = link_target(given);
  const fs::path parent = file.has_parent_path() ? file.parent_path() : fs::path(".");
  check_folder(parent, what);
  // (Never over run data, or over an input: the output would replace what it was made from.)
  const fs::path where = fs::weakly_canonical(fs::absolute(parent), ec);
  if (const std::string data = run_data_at(ec ? parent : where, file.filename()); !data.empty())
    throw InputError(fmt::format("{} is inside {}: write it elsewhere (run data is never overwritten)", what, data));
  if (fs::exists(file, ec))
    for (const std::string& in : inputs)
      if (fs::equivalent(file, in, ec))
        throw InputError(fmt::format("{} is an input: write it elsewhere", what));
  check_writable_folder(parent, what);
}

void write_output_file(const fs::path& given, const std::string& content, const std::vector<std::string>& inputs) {
  check_output_file(given, inputs);
  if (given == "-") {
    std::cout << content << std::flush;
    return;
  }
  if (is_special(given)) {
    std::ofstream out(given, std::ios::binary);
    out << content;
    out.flush();
    if (!out) throw IoError(fmt::format("cannot write --out '{}': {}", given.string(), std::strerror(errno)));
    return;
  }
  try {
    run_dir::write_atomically(link_target(given), content);
  } catch (const IoError& e) {  // (named by the path given: the temporary file's name means nothing to a user)
    throw IoError(fmt::format("cannot write --out '{}': {}", given.string(), e.what()));
  }
}

StagingDir::StagingDir(const fs::path& target) : target_(target) {
  std::error_code ec;
  if (target.empty()) throw InputError("--out DIR is required");
  if (fs::exists(target, ec) && !(fs::is_directory(target, ec) && fs::is_empty(target, ec)))
    throw InputError(fmt::format("'{}' exists and is not an empty folder", target.string()));
  const fs::path abs = fs::absolute(target).lexically_normal();
  const fs::path parent = abs.has_filename() ? abs.parent_path() : abs.parent_path().parent_path();
  const std::string what = fmt::format("--out '{}'", target.string());
  check_folder(parent, what);
  // (As for a file: never inside a run directory, nor among a campaign folder's own folders.)
  const fs::path where = fs::weakly_canonical(parent, ec);
  const fs::path name = abs.has_filename() ? abs.filename() : abs.parent_path().filename();
  if (const std::string data = run_data_at(ec ? parent : where, name); !data.empty())
    throw InputError(fmt::format("{} is inside {}: write it elsewhere (run data is never overwritten)", what, data));
  check_writable_folder(parent, what);
  staging_ = parent / fmt::format(".{}.tmp.{}", name.string(), ::getpid());
  fs::remove_all(staging_, ec);
  if (!fs::create_directory(staging_, ec) || ec)  // (a folder this user cannot write in is bad input)
    throw InputError(fmt::format("--out '{}': cannot create a folder in '{}' ({})", target.string(), parent.string(),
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
