#include "least_squares.hpp"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_multifit_nlinear.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace granflow::analyze {

namespace {

struct Context {
  const LeastSquaresProblem* problem;
  std::vector<double> p, out;
};

int eval_f(const gsl_vector* x, void* data, gsl_vector* f) {
  auto* c = static_cast<Context*>(data);
  for (std::size_t k = 0; k < c->p.size(); ++k) c->p[k] = gsl_vector_get(x, k);
  c->out.assign(c->problem->points, 0.0);
  c->problem->residuals(c->p, c->out);
  for (std::size_t i = 0; i < c->out.size(); ++i) {
    if (!std::isfinite(c->out[i])) return GSL_EDOM;
    gsl_vector_set(f, i, c->out[i]);
  }
  return GSL_SUCCESS;
}

int eval_df(const gsl_vector* x, void* data, gsl_matrix* J) {
  auto* c = static_cast<Context*>(data);
  for (std::size_t k = 0; k < c->p.size(); ++k) c->p[k] = gsl_vector_get(x, k);
  const std::size_t n = c->problem->points, m = c->problem->parameters;
  c->out.assign(n * m, 0.0);
  c->problem->jacobian(c->p, c->out);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < m; ++k) {
      const double v = c->out[i * m + k];
      if (!std::isfinite(v)) return GSL_EDOM;
      gsl_matrix_set(J, i, k, v);
    }
  return GSL_SUCCESS;
}

}  // namespace

LeastSquaresResult least_squares(const LeastSquaresProblem& problem, const std::vector<double>& start,
                                 int max_iterations) {
  LeastSquaresResult r;
  r.p = start;
  const std::size_t n = problem.points, m = problem.parameters;
  r.dof = static_cast<int>(n) - static_cast<int>(m);
  if (r.dof < 1 || start.size() != m) {
    r.status = "fewer points than parameters + 1";
    return r;
  }
  gsl_set_error_handler_off();
  Context ctx{&problem, std::vector<double>(m), {}};
  gsl_multifit_nlinear_fdf fdf;
  fdf.f = eval_f;
  fdf.df = problem.jacobian ? eval_df : nullptr;
  fdf.fvv = nullptr;
  fdf.n = n;
  fdf.p = m;
  fdf.params = &ctx;
  gsl_multifit_nlinear_parameters params = gsl_multifit_nlinear_default_parameters();
  gsl_multifit_nlinear_workspace* w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &params, n, m);
  gsl_vector* x0 = gsl_vector_alloc(m);
  for (std::size_t k = 0; k < m; ++k) gsl_vector_set(x0, k, start[k]);
  int status = gsl_multifit_nlinear_init(x0, &fdf, w);
  int info = 0;
  if (status == GSL_SUCCESS)
    status = gsl_multifit_nlinear_driver(static_cast<std::size_t>(max_iterations), 1e-10, 1e-10, 0.0, nullptr,
                                         nullptr, &info, w);
  r.status = gsl_strerror(status);
  r.iterations = static_cast<int>(gsl_multifit_nlinear_niter(w));
  const gsl_vector* x = gsl_multifit_nlinear_position(w);
  for (std::size_t k = 0; k < m; ++k) r.p[k] = gsl_vector_get(x, k);
  const gsl_vector* f = gsl_multifit_nlinear_residual(w);
  double chi2 = 0;
  gsl_blas_ddot(f, f, &chi2);
  r.chi2 = chi2;
  r.chi2_dof = chi2 / r.dof;
  r.converged = status == GSL_SUCCESS && std::isfinite(chi2);
  gsl_matrix* cov = gsl_matrix_alloc(m, m);
  const gsl_matrix* J = gsl_multifit_nlinear_jac(w);
  r.covariance.assign(m * m, std::numeric_limits<double>::quiet_NaN());
  if (gsl_multifit_nlinear_covar(J, 0.0, cov) == GSL_SUCCESS)
    for (std::size_t k = 0; k < m; ++k)
      for (std::size_t l = 0; l < m; ++l)
        r.covariance[k * m + l] = gsl_matrix_get(cov, k, l) * covariance_scale(r.chi2_dof, problem.sigmas_are_errors);
  gsl_matrix_free(cov);
  gsl_vector_free(x0);
  gsl_multifit_nlinear_free(w);
  return r;
}

double covariance_scale(double chi2_dof, bool sigmas_are_errors) {
  return sigmas_are_errors ? std::max(1.0, chi2_dof) : chi2_dof;
}

double standard_error(const LeastSquaresResult& r, std::size_t k) {
  const std::size_t m = r.p.size();
  const double v = r.covariance.at(k * m + k);
  return v >= 0 ? std::sqrt(v) : std::numeric_limits<double>::quiet_NaN();
}

double correlation(const LeastSquaresResult& r, std::size_t k, std::size_t l) {
  const std::size_t m = r.p.size();
  return r.covariance.at(k * m + l) / std::sqrt(r.covariance.at(k * m + k) * r.covariance.at(l * m + l));
}

}  // namespace granflow::analyze
