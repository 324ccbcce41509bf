#pragma once
// Nonlinear least squares through GSL's multifit_nlinear (trust region, Levenberg–Marquardt),
// the one place that talks to GSL's solver: every status is checked and returned, never thrown.
#include <functional>
#include <string>
#include <vector>

namespace granflow::analyze {

struct LeastSquaresProblem {
  std::size_t points = 0, parameters = 0;
  // residuals[i] = (model_i(p) - y_i) / sigma_i; jacobian row-major [point][parameter].
  std::function<void(const std::vector<double>& p, std::vector<double>& residuals)> residuals;
  std::function<void(const std::vector<double>& p, std::vector<double>& jacobian)> jacobian;
  // The sigma_i are standard errors of the data: the covariance is then scaled by chi^2/dof only
  // where that is above 1 (covariance_scale). Otherwise (sigma_i = 1) chi^2/dof sets it.
  bool sigmas_are_errors = false;
};

// The factor a fit's covariance is scaled by: chi^2/dof, or for weights that are standard errors
// max(1, chi^2/dof) (as the Particle Data Group's scale factor): chi^2/dof above 1 says the
// errors are too small (block-averaged errors are lower bounds), but below 1, common by chance
// with 1-3 degrees of freedom, it would shrink errors below what the data's own give.
double covariance_scale(double chi2_dof, bool sigmas_are_errors);

struct LeastSquaresResult {
  bool converged = false;         // GSL reported success within the iteration limit
  std::string status;             // GSL's status text
  std::vector<double> p;          // parameters at the end
  std::vector<double> covariance; // (J^T J)^-1 times covariance_scale, row-major
  double chi2 = 0, chi2_dof = 0;
  int dof = 0, iterations = 0;
};

// Solves from one starting point.
LeastSquaresResult least_squares(const LeastSquaresProblem& problem, const std::vector<double>& start,
                                 int max_iterations = 500);

// Standard error of parameter k and the correlation of k and l from a result.
double standard_error(const LeastSquaresResult& r, std::size_t k);
double correlation(const LeastSquaresResult& r, std::size_t k, std::size_t l);

}  // namespace granflow::analyze
