#include "homogeneity.hpp"

#include <fmt/format.h>

#include <cmath>

namespace granflow::analyze {

FilterDecision decide(const RunRecord& r, const FilterOptions& o) {
  std::vector<std::string> why;
  if (!r.unfinished.empty()) why.push_back("unfinished: " + r.unfinished);
  if (!r.mixed_parameters.empty()) why.push_back("parameters changed during production: " + r.mixed_parameters);
  const double s = r.summary.shear_band_score, w = r.summary.wall_resonance_score;
  if (!std::isfinite(s)) why.push_back("no shear-band score");
  else if (s > o.shear_band_threshold) why.push_back(fmt::format("shear band: s = {:.3g} > {:.3g}", s, o.shear_band_threshold));
  if (!std::isfinite(w)) why.push_back("no wall-resonance score");
  else if (w > o.resonance_threshold)
    why.push_back(fmt::format("wall resonance: RMS(O) I = {:.4g} > {:.4g}", w, o.resonance_threshold));
  if (std::isfinite(o.max_drift) && std::isfinite(r.stationarity_score) && r.stationarity_score > o.max_drift)
    why.push_back(fmt::format("not stationary: drift {:.2f} > {:.2f}", r.stationarity_score, o.max_drift));
  FilterDecision d;
  d.keep = why.empty();
  if (d.keep) d.reason = "homogeneous";
  for (std::size_t k = 0; k < why.size(); ++k) d.reason += (k ? "; " : "") + why[k];
  return d;
}

std::vector<RunRecord> kept_runs(const std::vector<RunRecord>& runs, const FilterOptions& o, bool include_rejected,
                                 std::vector<double>* left_out_mu_p) {
  std::vector<RunRecord> out;
  if (left_out_mu_p) left_out_mu_p->clear();
  for (const RunRecord& r : runs) {
    if (include_rejected || decide(r, o).keep) out.push_back(r);
    else if (left_out_mu_p) left_out_mu_p->push_back(r.summary.mu_p);
  }
  return out;
}

}  // namespace granflow::analyze
