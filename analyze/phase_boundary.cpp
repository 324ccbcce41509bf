#include "phase_boundary.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace granflow::analyze {

BoundaryPoint interpolate_crossing(double i1, double r1, double e1, double i2, double r2, double e2) {
  BoundaryPoint b;
  const double x1 = std::log(i1), x2 = std::log(i2), y1 = std::log(r1), y2 = std::log(r2);
  const double x = x1 - y1 * (x2 - x1) / (y2 - y1);
  // d x / d y1 and d x / d y2; se(log r) = se(r) / r.
  const double dx1 = -(x2 - x1) * y2 / ((y2 - y1) * (y2 - y1));
  const double dx2 = (x2 - x1) * y1 / ((y2 - y1) * (y2 - y1));
  const double s1 = e1 / r1, s2 = e2 / r2;
  const double sx = std::sqrt(dx1 * dx1 * s1 * s1 + dx2 * dx2 * s2 * s2);
  b.found = true;
  b.i_c = std::exp(x);
  b.i_c_error = b.i_c * sx;
  b.i_low = i1;
  b.i_high = i2;
  return b;
}

std::vector<BoundaryPoint> phase_boundary(const std::vector<RunRecord>& runs) {
  std::vector<BoundaryPoint> out;
  if (runs.empty()) return out;
  const double mu_p = runs.front().summary.mu_p;
  std::vector<const RunRecord*> ok;
  for (const RunRecord& r : runs)
    if (r.summary.dissipation_ratio > 0 && std::isfinite(r.summary.dissipation_ratio) && r.summary.inertial_number > 0)
      ok.push_back(&r);
  for (std::size_t k = 0; k + 1 < ok.size(); ++k) {
    const double r1 = ok[k]->summary.dissipation_ratio, r2 = ok[k + 1]->summary.dissipation_ratio;
    if ((r1 - 1) * (r2 - 1) > 0 || r1 == r2) continue;
    BoundaryPoint b = interpolate_crossing(ok[k]->summary.inertial_number, r1, ok[k]->error("dissipation_ratio"),
                                           ok[k + 1]->summary.inertial_number, r2,
                                           ok[k + 1]->error("dissipation_ratio"));
    b.mu_p = mu_p;
    b.runs = 2;
    b.note = r1 > r2 ? "sliding below, collisional above" : "collisional below, sliding above";
    out.push_back(b);
  }
  if (out.empty()) {
    BoundaryPoint b;
    b.mu_p = mu_p;
    b.runs = static_cast<int>(ok.size());
    bool all_below = true;
    for (const RunRecord* r : ok) all_below = all_below && r->summary.dissipation_ratio < 1;
    // (Frictionless runs dissipate nothing by sliding: a ratio of 0 at every I is no crossing.)
    const bool all_zero = std::all_of(runs.begin(), runs.end(), [](const RunRecord& r) {
      return r.summary.dissipation_ratio == 0;
    });
    b.note = !ok.empty() ? fmt::format("D_slid/D_coll {} 1 at every sampled I", all_below ? "<" : ">")
             : all_zero  ? "D_slid/D_coll = 0 at every sampled I: no sliding dissipation"
                         : "no run with a dissipation ratio";
    out.push_back(b);
  }
  return out;
}

}  // namespace granflow::analyze
