#pragma once
// The phase boundary of DESIGN.md §6: for each mu_p, the inertial number I_c where
// D_slid/D_coll = 1, by linear interpolation of log(ratio) against log I between the two runs
// that bracket 1; its standard error propagates the block-averaged errors of both ratios.
#include <cmath>
#include <string>
#include <vector>

#include "run_record.hpp"

namespace granflow::analyze {

struct BoundaryPoint {
  double mu_p = 0;
  bool found = false;
  double i_c = std::nan(""), i_c_error = std::nan("");  // error of I_c (from that of log I_c)
  double i_low = std::nan(""), i_high = std::nan("");    // the bracketing runs (NaN when not found)
  int runs = 0;
  std::string note;  // e.g. "ratio < 1 at every I" when not found
};

// All crossings of one mu_p's runs (sorted by I); one BoundaryPoint with found = false if none.
std::vector<BoundaryPoint> phase_boundary(const std::vector<RunRecord>& runs_of_one_mu_p);

// Log interpolation between (i1, r1) and (i2, r2) with standard errors e1, e2 of the ratios.
BoundaryPoint interpolate_crossing(double i1, double r1, double e1, double i2, double r2, double e2);

}  // namespace granflow::analyze
