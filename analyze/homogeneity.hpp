#pragma once
// The homogeneity filter of DESIGN.md §5 (paper, Appendix 1): keep a run when its shear-band
// score s <= 0.2 and its wall-resonance score RMS(O) I <= 2000. The scores themselves are
// common/summary.hpp's shear_band_score and wall_resonance_score, computed in summarize(), so
// that sim and analyze agree; here only the thresholds and the decision live.
#include <limits>
#include <string>
#include <vector>

#include "run_record.hpp"
#include "summary.hpp"

namespace granflow::analyze {

struct FilterOptions {
  double shear_band_threshold = kShearBandThreshold;
  double resonance_threshold = kWallResonanceThreshold;
  // Optional: reject runs whose stationarity score exceeds this (off by default).
  double max_drift = std::numeric_limits<double>::infinity();
};

struct FilterDecision {
  bool keep = false;
  std::string reason;  // "homogeneous", or every failed criterion
};

FilterDecision decide(const RunRecord& r, const FilterOptions& o);

// The records that pass (all of them with include_rejected); with `left_out_mu_p`, also the mu_p
// of those that do not, for the tables' rows without runs.
std::vector<RunRecord> kept_runs(const std::vector<RunRecord>& runs, const FilterOptions& o, bool include_rejected,
                                 std::vector<double>* left_out_mu_p = nullptr);

}  // namespace granflow::analyze
