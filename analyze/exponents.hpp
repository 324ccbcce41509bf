#pragma once
// The scaling exponents of DESIGN.md §6, per mu_p: L ~ I^-b, eps_v ~ I^c, chi ~ I^d from
// weighted log–log fits (weights 1/se(log y)^2 from the block-averaged standard errors, or
// unweighted when a point has none), and mu - mu_c ~ I^alpha_mu from a three-parameter fit
// (mu_c, A, alpha_mu) over I >= 10^-2.5 by default. Standard errors from the covariance scaled
// by chi^2/dof. The regime of each run comes from its dissipation ratio.
#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "run_record.hpp"

namespace granflow::analyze {

struct PowerLawFit {
  bool ok = false;
  std::string status;
  double exponent = std::nan(""), error = std::nan("");  // slope of log y against log x
  double prefactor = std::nan("");                        // y = prefactor x^exponent
  double chi2_dof = std::nan("");
  int points = 0;
};

// Weighted least squares of log y = log A + k log x; y_error may be empty or hold NaNs
// (then every point gets the same weight). Points with x, y <= 0 are dropped.
PowerLawFit fit_power_law(const std::vector<double>& x, const std::vector<double>& y,
                          const std::vector<double>& y_error);

struct OffsetPowerLawFit {
  bool ok = false;
  std::string status;
  double offset = std::nan(""), offset_error = std::nan("");      // mu_c
  double exponent = std::nan(""), error = std::nan("");           // alpha_mu
  double prefactor = std::nan(""), prefactor_error = std::nan("");
  double chi2_dof = std::nan("");
  int points = 0;
};

// y = offset + A x^alpha (GSL multifit_nlinear over offset, log A, alpha; several starts).
OffsetPowerLawFit fit_offset_power_law(const std::vector<double>& x, const std::vector<double>& y,
                                       const std::vector<double>& y_error);

// Regimes: "frictionless" (mu_p = 0, or D_slid/D_coll < 1 below rolling_mu_p), "sliding"
// (D_slid/D_coll >= 1), "rolling" (D_slid/D_coll < 1 at mu_p >= rolling_mu_p).
struct RegimeOptions {
  double rolling_mu_p = 1.0;
};
std::string regime_of(const RunRecord& r, const RegimeOptions& o = {});

struct ExponentOptions {
  double i_min = 0, i_max = std::numeric_limits<double>::infinity();  // for b, c, d
  double alpha_i_min = std::pow(10.0, -2.5), alpha_i_max = std::numeric_limits<double>::infinity();
  std::string regime;  // restrict to runs of this regime (empty: all)
  RegimeOptions regimes;
};

struct ExponentSet {
  double mu_p = 0;
  int runs = 0;
  PowerLawFit b, c, d;        // b is reported as -slope of L(I)
  OffsetPowerLawFit alpha_mu;
  std::map<std::string, int> regimes;  // how many runs in each regime
};

// Groups runs by mu_p (relative tolerance 1e-9), in increasing mu_p.
std::vector<std::vector<RunRecord>> group_by_mu_p(const std::vector<RunRecord>& runs);

// Per mu_p, the parameters besides I in which its runs differ (grains, delta, restitution), as
// warnings: "the 4 runs at mu_p = 0.3 differ in grains (100, 200): ..."; fits and tables across
// them mix different systems. Empty if none differ.
std::vector<std::string> mixed_systems(const std::vector<RunRecord>& runs);

ExponentSet exponents_for(const std::vector<RunRecord>& runs_of_one_mu_p, const ExponentOptions& o);

}  // namespace granflow::analyze
