#pragma once
// Output without partial results: a file is written whole beside its target and renamed into
// place; a folder is built under a temporary name and renamed when complete. Nothing is left
// behind on failure.
#include <filesystem>
#include <string>
#include <vector>

namespace granflow::analyze {

// InputError unless `file` can be written: its folder exists, it is not a folder itself, not one
// of `inputs`, and not inside a run directory or among a campaign folder's own files.
void check_output_file(const std::filesystem::path& file, const std::vector<std::string>& inputs);

// Atomic replace of `file` by `content` (common/run_directory's write_atomically), checked first.
void write_output_file(const std::filesystem::path& file, const std::string& content,
                       const std::vector<std::string>& inputs);

// A folder under construction: files go into path(); commit() renames it to the target, which
// must not exist or be an empty folder (InputError otherwise, raised by the constructor).
class StagingDir {
 public:
  explicit StagingDir(const std::filesystem::path& target);
  ~StagingDir();
  StagingDir(const StagingDir&) = delete;
  StagingDir& operator=(const StagingDir&) = delete;
  const std::filesystem::path& path() const { return staging_; }
  void commit();

 private:
  std::filesystem::path target_, staging_;
  bool committed_ = false;
};

}  // namespace granflow::analyze
