#pragma once
// `sim campaign`: a grid of runs (lists or log-spaced ranges of mu_p, I, N, Delta, e and seeds)
// expanded into one run directory per point under a campaign folder, run K at a time as child
// processes of this `sim` binary (or as a SLURM job array), resumed after any interruption.
//
// Why child processes and not threads in one process: each run is then exactly `sim run` /
// `sim resume` (same files, same signals, same bitwise results), a crash of one run cannot take
// the others down, and the SLURM path runs the very same commands.
//
// The campaign folder:
//   campaign.json        marker (`"format": "granflow-campaign"`), the expanded runs and their
//                        estimated cost, the speed measured at launch
//   campaign.ini         a copy of the campaign file it was made from
//   configs/NAME.ini     each point's resolved parameters (usable as `sim run --config`)
//   runs/NAME/           the run directory, created by `sim run --config configs/NAME.ini`
//   logs/NAME.log        the run's stdout and stderr (local runs); logs/slurm-*.out (SLURM)
//   state/NAME.failed    exit status of a run that failed (removed when it is retried)
//   slurm.sh             the job-array script (`--slurm`)
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "cost.hpp"
#include "parameters.hpp"
#include "run_directory.hpp"

namespace granflow::campaign {

inline constexpr const char* kMarker = run_dir::kCampaignMarker;
inline constexpr const char* kFormat = run_dir::kCampaignFormat;

// One grid point: its directory name (from the values of the axes that vary) and parameters.
struct Point {
  std::string name;
  Parameters params;
};

struct Campaign {
  std::string name;                  // [campaign] name, default the file's stem
  std::filesystem::path out;         // the campaign folder
  std::string source_text;           // the campaign file as read
  std::vector<std::string> axes;     // grid keys with more than one value, in grid order
  std::vector<Point> points;         // grid order: the first key varies slowest
};

// Expands one [grid] value: a comma-separated list of numbers (`10^x` allowed), `logrange(a, b,
// step)` = 10^a, 10^(a+step), ... up to 10^b inclusive, or `range(a, b, step)` (linear,
// inclusive); items may be mixed. Throws InputError naming `where` (file and key).
std::vector<double> parse_values(const std::string& text, const std::string& where);

// Reads and expands a campaign file (InputError naming the file, line and key for any mistake).
// `out` overrides [campaign] out. Reads only.
Campaign load_campaign(const std::filesystem::path& file, const std::optional<std::filesystem::path>& out = {});

// The wall time of running runs of the given costs (seconds each) K at a time, longest first.
double schedule_seconds(std::vector<double> seconds, int jobs);

struct SlurmOptions {
  std::string partition, time = "24:00:00", account;
  int cpus_per_task = 1;
  int max_running = 0;             // at most this many tasks at once (the array's %N); 0: no limit
  std::vector<std::string> extra;  // more `#SBATCH` lines, e.g. "--qos=normal"
};

struct Options {
  std::filesystem::path file;                  // the campaign file
  std::optional<std::filesystem::path> out;    // overrides [campaign] out
  int jobs = 1;
  int threads_per_run = 0;                     // 0 = max(1, cores / jobs)
  std::optional<double> ns_per_particle_step;  // skip the bench and use this speed
  bool dry_run = false;
  bool status = false;
  bool json = false;    // with status
  bool verify = false;  // with status
  bool slurm = false;
  SlurmOptions slurm_options;
  std::filesystem::path sim_binary;            // default /proc/self/exe, resolved
};

// `sim campaign`: dry run, status, SLURM script, or the local run. Returns the exit status
// (0 all runs finished, 1 a run failed, 3 interrupted by a signal).
int execute_campaign(const Options& o);

// The exit status the local coordinator records for a run whose process ended with `wait_status`
// (waitpid's): its exit status, 128 + the signal that killed it, or kExitInterrupted (3) for a run
// that a stop signal killed once the campaign itself was stopping (`stopping`): a run ended in its
// first milliseconds, before it set its handlers, has computed nothing and is not failed.
int run_exit_status(int wait_status, bool stopping);

// Whether `dir` is a campaign folder (holds the marker file).
bool is_campaign_dir(const std::filesystem::path& dir);

// `sim status CAMPAIGN_DIR [--json] [--verify]`: done/running/failed/interrupted/pending counts, each run, an
// ETA; with `verify`, each run's sealed data against its checksums (InputError after the status
// if any differ).
int print_campaign_status(const std::filesystem::path& dir, bool json, bool verify = false);

}  // namespace granflow::campaign
