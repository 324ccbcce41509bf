#pragma once
// Turning the command line's inputs into RunRecords: a run directory (or its trajectory.h5) is
// read through common/'s TrajectoryReader and summarised; a .json or .csv file is a summary file
// written by `analyze summary`. Any problem becomes an InputError naming the file, before any
// output is written.
#include <filesystem>
#include <string>
#include <vector>

#include "autocorrelation.hpp"
#include "decorrelation_fit.hpp"
#include "run_record.hpp"

namespace granflow::analyze {

struct LoadOptions {
  bool correlate = true;  // compute C(eps) and the per-run fit (needs the velocity frames)
  AutocorrOptions autocorr;
  FitOptions fit;
};

// The run directory of `path` (a directory or its trajectory.h5); InputError when neither.
std::filesystem::path run_directory_of(const std::filesystem::path& path);

// One run: the summary with block-averaged errors and stationarity scores, and (if
// o.correlate and the run has at least 3 frames) its autocorrelation and fit.
RunRecord load_run(const std::filesystem::path& path, const LoadOptions& o);

// Summary files (JSON: an array of rows or {"runs": [...]}; CSV with csv_columns()).
std::vector<RunRecord> load_summary_file(const std::filesystem::path& path);

// All inputs in order; a summary file contributes all of its rows.
std::vector<RunRecord> load_inputs(const std::vector<std::string>& inputs, const LoadOptions& o);

// Fills the block-averaged errors, drifts and stationarity score of a record from its series.
void add_estimates(RunRecord& r, const ObservableSeries& series);

}  // namespace granflow::analyze
