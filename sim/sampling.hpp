#pragma once
// The observables of DESIGN.md §4 from one state (full-step velocities) and the per-pair
// details of the step that produced it, plus the interval sums since the previous sample.
#include <vector>

#include "forces.hpp"
#include "parameters.hpp"
#include "state.hpp"

namespace granflow {

inline constexpr double kBulkDistance = 3.0;  // bulk = grains farther than 3 D from either wall line

// Area of a disk (centre height y0, radius r) that lies below the line y = c.
double disk_area_below(double y0, double r, double c);

// Returns the scalars in observable_catalogue() order and fills `profile` (protocol.profile_bins
// bins of mean v_x between the wall lines; NaN in an empty bin).
std::vector<double> sample_observables(const SimState& s, const ForceWorkspace& ws, const Parameters& p,
                                       std::vector<double>& profile);

}  // namespace granflow
