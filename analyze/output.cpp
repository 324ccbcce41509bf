#include "output.hpp"

#include <fmt/format.h>
#include <unistd.h>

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

void check_output_file(const fs::path& file, const std::vector<std::string>& inputs) {
  const fs::path parent = file.has_parent_path() ? file.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) throw InputError(fmt::format("'{}': folder '{}' does not exist", file.string(), parent.string()));
  if (fs::is_directory(file, ec)) throw InputError(fmt::format("'{}' is a folder: --out names the file to write", file.string()));
  // (Never over run data, or over an input: the output would replace what it was made from.)
  const fs::path where = fs::weakly_canonical(fs::absolute(parent), ec);
  if (const std::string data = run_data_at(ec ? parent : where, file.filename()); !data.empty())
    throw InputError(fmt::format("--out '{}' is inside {}: write it elsewhere (run data is never overwritten)",
                                 file.string(), data));
  if (fs::exists(file, ec))
    for (const std::string& in : inputs)
      if (fs::equivalent(file, in, ec))
        throw InputError(fmt::format("--out '{}' is an input: write it elsewhere", file.string()));
}

void write_output_file(const fs::path& file, const std::string& content, const std::vector<std::string>& inputs) {
  check_output_file(file, inputs);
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
