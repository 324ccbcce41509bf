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
};

struct LeastSquaresResult {
  bool converged = false;         // GSL reported success within the iteration limit
  std::string status;             // GSL's status text
  std::vector<double> p;          // parameters at the end
  std::vector<double> covariance; // (J^T J)^-1 scaled by chi^2/dof, row-major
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
