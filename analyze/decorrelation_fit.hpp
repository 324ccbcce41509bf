#pragma once
// The fit of DESIGN.md §6: C~(eps) = [1 + (eps/eps_v)^nu]^-eta on 0 < eps <= max_strain, in
// log eps_v, log eta (and log nu when free) so that they stay positive; the collapse fit shares
// eta (and nu) over the runs of one mu_p with one eps_v per run.
#include <string>
#include <vector>

namespace granflow::analyze {

struct FitOptions {
  double max_strain = 0.01;  // fit eps <= max_strain
  bool nu_free = false;
  double nu = 1.1;           // when fixed
  // A fit fails when a parameter's standard error in log space exceeds this (its value is then
  // undetermined to more than a factor e).
  double max_log_error = 1.0;
  double correlation_warning = 0.95;
};

// One correlation curve: strains (eps[0] may be 0, it is skipped) and C~.
struct CorrelationCurve {
  std::vector<double> eps, c_tilde;
};

struct FitParameter {
  double value = 0, error = 0;  // error: standard error (covariance x chi^2/dof)
};

struct DecorrelationFit {
  bool ok = false;
  std::string status;                    // GSL's status of the chosen start, or why it failed
  std::vector<FitParameter> eps_v;       // one per curve
  FitParameter eta, nu;                  // nu.error = 0 when fixed
  double chi2_dof = 0;
  int points = 0, dof = 0, starts_tried = 0;
  std::vector<std::string> warnings;     // |r| > 0.95, eps_v outside the sampled range
};

DecorrelationFit fit_decorrelation(const CorrelationCurve& curve, const FitOptions& o);
// Shared eta (and nu), one eps_v per curve.
DecorrelationFit fit_collapse(const std::vector<CorrelationCurve>& curves, const FitOptions& o);

// The model itself.
double decorrelation_model(double eps, double eps_v, double eta, double nu);

}  // namespace granflow::analyze
