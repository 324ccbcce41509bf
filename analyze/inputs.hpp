#pragma once
// Turning the command line's inputs into RunRecords: a run directory (or its trajectory.h5) is
// read through common/'s TrajectoryReader and summarised; a .json or .csv file is a summary file
// written by `analyze summary`. Any problem becomes an InputError naming the file, before any
// output is written.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "autocorrelation.hpp"
#include "decorrelation_fit.hpp"
#include "progress.hpp"
#include "run_record.hpp"
#include "trajectory_store.hpp"

namespace granflow::analyze {

struct LoadOptions {
  bool correlate = true;  // compute C(eps) and the per-run fit (needs the velocity frames)
  bool verify = true;     // check each run's sealed segments against their checksums first
  bool max_lag_given = false;  // --max-lag was given (a summary file's curves cannot follow it)
  AutocorrOptions autocorr;
  FitOptions fit;
  // If given, shown each run as it is read, its check and its C(eps) (analyze/progress.hpp);
  // `at` says which run of how many (load_inputs counts them).
  ProgressLine* progress = nullptr;
  LoadProgress at;
};

// For a row of a summary file whose stored C~ curve ends short of o.max_strain, a warning that
// says so (fits from it cover the curve only); empty otherwise.
std::string short_curve_warning(const RunRecord& r, const FitOptions& o);

// The check of `sim status --verify` (common/sealed_data.hpp) on the segments trajectory.h5
// maps: damage (a flipped bit on the disk, a bad copy, checksums removed, segments swapped) is an
// InputError naming each segment and dataset, before it can enter C(eps) or an average.
// Segments sealed before checksums pass unchecked.
// `progress`, if given, is told the fraction of the segments checked (ProgressLine::reporter).
void verify_run_data(const std::filesystem::path& dir, const TrajectoryReader& reader,
                     const std::function<void(const std::string&, double)>& progress = {});

// A run's name, for the progress line: its directory's (that of a trajectory.h5 given), or the
// path as given where it has none ("." or "..").
std::string run_name(const std::filesystem::path& path);

// The run directory of `path` (a directory or its trajectory.h5); InputError when neither.
std::filesystem::path run_directory_of(const std::filesystem::path& path);

// One run: the summary with block-averaged errors and stationarity scores, and (if
// o.correlate and the run has at least 3 frames) its autocorrelation and fit.
RunRecord load_run(const std::filesystem::path& path, const LoadOptions& o);

// Summary files (JSON: an array of rows or {"runs": [...]}; CSV with csv_columns()).
std::vector<RunRecord> load_summary_file(const std::filesystem::path& path);

// All inputs in order; a summary file contributes all of its rows. The same run given more than
// once is kept once (drop_repeated_runs), with a note for each other in `notes` if given, and one
// for each run that is not finished (RunRecord::unfinished).
std::vector<RunRecord> load_inputs(const std::vector<std::string>& inputs, const LoadOptions& o,
                                   std::vector<std::string>* notes = nullptr);

// One run given again: its directory and its trajectory.h5, a copy of it, or a summary file beside
// its runs. Such records come from one run directory (a summary row names the one it was made
// from), or have the same seed, mu_p, I target, Delta, e and grains, and either the same parameter
// hash, samples and mu, bit for bit, or the same means of mu, phi, L, chi and D_slid/D_coll (copies
// written with other frame strains or checkpoint intervals, which the hash counts). (Counted twice, a run would be two independent points of a fit and
// shrink its error bars. Equal values, not only equal parameters: a run resumed with a new mu-p
// has the hash of a fresh run at that mu-p.) Keeps one of each, in the place of the first: the one
// with the most samples (a row written before the run was extended has fewer), then one with a
// correlation curve, else a fit, else the first. `origins` (one per record, quoted, or empty:
// their sources) name them in the notes returned, one for each record dropped, and one for each
// two different runs kept whose samples give bit-identical means (one holds the other's data).
std::vector<std::string> drop_repeated_runs(std::vector<RunRecord>& runs, const std::vector<std::string>& origins = {});

// Fills the block-averaged errors, drifts and stationarity score of a record from its series.
void add_estimates(RunRecord& r, const ObservableSeries& series);

}  // namespace granflow::analyze
