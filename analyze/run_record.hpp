#pragma once
// Everything analyze knows about one run: common/summary's production averages, their standard
// errors and stationarity scores, the velocity autocorrelation up to the fit range, the per-run
// decorrelation fit, and where it came from. A record is built from a run directory (inputs.hpp)
// or read back from a summary file (JSON or CSV), so that every table can be rebuilt from
// summaries alone.
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "decorrelation_fit.hpp"
#include "summary.hpp"

namespace granflow::analyze {

// The summary fields that get a standard error and a stationarity score (JSON keys
// <field>_error, <field>_drift).
const std::vector<std::string>& estimated_fields();

struct Estimate {
  double error = std::nan("");  // standard error from block averaging
  double drift = std::nan("");  // stationarity score: (second half - first half) / its standard error
  // A plateau was established (BlockError::plateau: the blocking curve levels off and the run is
  // long against correlation_time); false: the error is a lower bound.
  bool plateau = true;
  double correlation_time = std::nan("");  // integrated autocorrelation time, in samples (Sokal's window)
};

struct RunRecord {
  std::string source;                      // the run directory or summary file it came from
  std::string summary_file;                // the summary file given as input it is a row of; empty for a run read itself
  Summary summary;
  std::map<std::string, Estimate> estimates;  // by field name
  double stationarity_score = std::nan("");   // the largest |drift| over estimated_fields()
  std::optional<CorrelationCurve> correlation;  // C~ up to the fit range
  std::optional<DecorrelationFit> fit;          // the per-run fit (one eps_v)
  std::uint64_t seed = 0;
  std::string parameter_hash, code_version;
  // Why the run is not finished (its status.json: stage, samples so far); empty if it is, or if
  // that is not known (a summary row without it). The filter rejects an unfinished run.
  std::string unfinished;
  // The parameter changes a resume made during production (Checkpoint::parameter_history, from
  // trajectory.h5), as text: its averages mix two parameter sets, so the filter rejects it. Empty
  // when there were none, or when that is not known (a summary row without it).
  std::string mixed_parameters;
  // A summary row written before the levers were at the measured shear rate (no
  // `lever_shear_rate`): its L and L_T, and their errors, were taken there when read.
  bool levers_converted = false;

  double value(const std::string& field) const;  // a summary field by name (NaN when unknown)
  double error(const std::string& field) const;  // its standard error (NaN when unknown)
  double eps_v() const;                          // the fitted eps_v, NaN when there is no good fit
  double eps_v_error() const;
};

// A number for JSON output: null where it is not finite.
nlohmann::json json_number(double x);
// A fit's parameter for JSON output: null for a failed fit, whose values are where the search
// stopped, not estimates (eps_v of 10^5 and more), so that a plot of the file cannot take them
// for data; its status says why.
nlohmann::json fit_estimate(const DecorrelationFit& f, double x);

nlohmann::json to_json(const RunRecord& r);
// Throws InputError naming `source` on a missing or malformed field.
RunRecord record_from_json(const nlohmann::json& j, const std::string& source);

// CSV: one header line, one row per run; the correlation curve is not stored in CSV. Columns
// are found by their header, so a CSV written before a column was added still reads.
std::vector<std::string> csv_columns();
std::string to_csv_row(const RunRecord& r);
RunRecord record_from_csv(const std::vector<std::string>& header, const std::vector<std::string>& row,
                          const std::string& source);

}  // namespace granflow::analyze
