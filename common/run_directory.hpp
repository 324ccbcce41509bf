#pragma once
// The files of one run directory (DESIGN.md §7) and safe ways to write them.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "observables.hpp"
#include "parameters.hpp"

namespace granflow::run_dir {

// The marker file of a campaign folder (sim/campaign.hpp), which analyze takes as all its runs.
inline constexpr const char* kCampaignMarker = "campaign.json";
inline constexpr const char* kCampaignFormat = "granflow-campaign";
// A campaign folder's marker, checked for everything its readers take from it (a file that is
// valid JSON can still be damaged): its runs' names (each a directory name under runs/), and
// name, jobs and ns_per_particle_step where present. InputError naming the file and what is wrong.
nlohmann::json read_campaign_marker(const std::filesystem::path& dir);

inline constexpr const char* kParameters = "run.ini";
inline constexpr const char* kLog = "run.log";
inline constexpr const char* kStatus = "status.json";

// Throws InputError if `dir` is empty, or exists and is not an empty directory. Creates nothing.
void check_usable_for_new_run(const std::filesystem::path& dir);

// The run directory that `dir` is or lies inside (links and '..' resolved; `dir` need not
// exist): the nearest of it and its parents that holds run.ini and a run's data (checkpoints/,
// segments/, status.json or trajectory.h5: a folder with a hand-written run.ini is none).
std::optional<std::filesystem::path> enclosing_run_directory(const std::filesystem::path& dir);
// InputError if `dir` lies inside a run's directory (enclosing_run_directory of its parent):
// `what` names it in the message ("--out 'x'").
void check_not_inside_a_run(const std::filesystem::path& dir, const std::string& what);

// Standard input, output or error that the program was started without (closed: `>&-`) are
// opened on /dev/null first thing, so that no file opened later takes their numbers (a run's
// files would receive what is printed). standard_stream_was_closed(fd) says which were.
void reopen_closed_standard_streams();
bool standard_stream_was_closed(int fd);

// Lets `write` fill a temporary file beside `file`, fsyncs it, renames it over `file` and fsyncs
// the directory, so that readers see either the old or the new file, never a mix; the
// temporary file is removed if anything fails.
void write_durably(const std::filesystem::path& file, const std::function<void(const std::filesystem::path& tmp)>& write);
// write_durably for a text.
void write_atomically(const std::filesystem::path& file, const std::string& content);
// Whether `file` exists and holds exactly `content` (a rewrite would change nothing).
bool holds(const std::filesystem::path& file, const std::string& content);
// fsync of a file or a directory.
void fsync_path(const std::filesystem::path& p);
// Writes all n bytes at offset `at` of the open file fd (retrying after a signal or a short
// write); a failure throws IoError "cannot <what>: <the system's reason>".
void pwrite_all(int fd, const void* data, std::size_t n, std::int64_t at, const std::string& what);

// Reads run.ini of a run directory (InputError naming the file when absent or malformed).
Parameters read_parameters(const std::filesystem::path& dir);

// Reads status.json (InputError when absent, malformed or not a JSON object).
nlohmann::json read_status(const std::filesystem::path& dir);

// Whether a process holds the run's lock (DIR/.lock, flock) as this process sees it: true if one
// does, false if none does (or there is no lock file), unknown where the file system refuses
// locks. Opens nothing for writing and creates no file.
std::optional<bool> lock_held(const std::filesystem::path& dir);

// This machine's name (status.json's `host`: a process whose pid is not alive on its own host is
// known not to run, without waiting for its status.json to age).
std::string host_name();
// Whether a status.json (its fields) was written on this machine: its `host` is this one's.
bool written_here(const nlohmann::json& status);

}  // namespace granflow::run_dir
