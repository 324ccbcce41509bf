#include "exponents.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <gsl/gsl_fit.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>

#include "least_squares.hpp"

namespace granflow::analyze {

PowerLawFit fit_power_law(const std::vector<double>& x, const std::vector<double>& y,
                          const std::vector<double>& y_error) {
  PowerLawFit f;
  std::vector<double> lx, ly, w;
  bool weighted = !y_error.empty();
  for (std::size_t k = 0; k < x.size() && k < y.size(); ++k) {
    if (!(x[k] > 0) || !(y[k] > 0) || !std::isfinite(x[k]) || !std::isfinite(y[k])) continue;
    lx.push_back(std::log(x[k]));
    ly.push_back(std::log(y[k]));
    const double e = k < y_error.size() ? y_error[k] / y[k] : std::nan("");
    if (!(e > 0) || !std::isfinite(e)) weighted = false;
    w.push_back(1.0 / (e * e));
  }
  f.points = static_cast<int>(lx.size());
  if (f.points < 3) {
    f.status = fmt::format("{} points (at least 3 needed)", f.points);
    return f;
  }
  if (!weighted) std::fill(w.begin(), w.end(), 1.0);
  double c0, c1, c00, c01, c11, chi2;
  gsl_fit_wlinear(lx.data(), 1, w.data(), 1, ly.data(), 1, lx.size(), &c0, &c1, &c00, &c01, &c11, &chi2);
  const double dof = static_cast<double>(f.points - 2);
  f.chi2_dof = chi2 / dof;
  // gsl_fit_wlinear's covariance takes the weights as exact: scaled as covariance_scale says.
  f.exponent = c1;
  f.error = std::sqrt(c11 * covariance_scale(f.chi2_dof, weighted));
  f.prefactor = std::exp(c0);
  f.ok = std::isfinite(f.exponent) && std::isfinite(f.error);
  f.status = f.ok ? (weighted ? "weighted" : "unweighted (some points without standard errors)") : "singular";
  return f;
}

OffsetPowerLawFit fit_offset_power_law(const std::vector<double>& x, const std::vector<double>& y,
                                       const std::vector<double>& y_error) {
  OffsetPowerLawFit f;
  std::vector<double> xs, ys, sig;
  bool weighted = !y_error.empty();
  for (std::size_t k = 0; k < x.size() && k < y.size(); ++k) {
    if (!(x[k] > 0) || !std::isfinite(y[k])) continue;
    xs.push_back(x[k]);
    ys.push_back(y[k]);
    const double e = k < y_error.size() ? y_error[k] : std::nan("");
    if (!(e > 0) || !std::isfinite(e)) weighted = false;
    sig.push_back(e);
  }
  if (!weighted) std::fill(sig.begin(), sig.end(), 1.0);
  f.points = static_cast<int>(xs.size());
  if (f.points < 4) {
    f.status = fmt::format("{} points (at least 4 needed for 3 parameters)", f.points);
    return f;
  }
  LeastSquaresProblem prob;
  prob.points = xs.size();
  prob.parameters = 3;  // mu_c, log A, alpha
  prob.sigmas_are_errors = weighted;
  prob.residuals = [&](const std::vector<double>& p, std::vector<double>& r) {
    for (std::size_t i = 0; i < xs.size(); ++i) r[i] = (p[0] + std::exp(p[1]) * std::pow(xs[i], p[2]) - ys[i]) / sig[i];
  };
  prob.jacobian = [&](const std::vector<double>& p, std::vector<double>& J) {
    for (std::size_t i = 0; i < xs.size(); ++i) {
      const double t = std::exp(p[1]) * std::pow(xs[i], p[2]);
      J[3 * i] = 1.0 / sig[i];
      J[3 * i + 1] = t / sig[i];
      J[3 * i + 2] = t * std::log(xs[i]) / sig[i];
    }
  };
  const double ymin = *std::min_element(ys.begin(), ys.end()), ymax = *std::max_element(ys.begin(), ys.end());
  const double xmax = *std::max_element(xs.begin(), xs.end());
  LeastSquaresResult best;
  bool have = false;
  int tried = 0;
  for (double alpha0 : {0.5, 1.0, 0.25})
    for (double off : {0.0, 0.5}) {
      const double mu_c0 = ymin - off * (ymax - ymin) - 1e-12;
      const double a0 = std::max(ymax - mu_c0, 1e-12) / std::pow(xmax, alpha0);
      ++tried;
      LeastSquaresResult r = least_squares(prob, {mu_c0, std::log(a0), alpha0});
      if (r.converged && (!have || r.chi2 < best.chi2)) best = r, have = true;
      if (!have) f.status = r.status;
    }
  if (!have) {
    f.status = fmt::format("no convergence from {} starting points (last: {})", tried, f.status);
    return f;
  }
  // (The covariance is scaled as covariance_scale says: by max(1, chi^2/dof) with weights.)
  f.offset = best.p[0];
  f.offset_error = standard_error(best, 0);
  f.prefactor = std::exp(best.p[1]);
  f.prefactor_error = f.prefactor * standard_error(best, 1);
  f.exponent = best.p[2];
  f.error = standard_error(best, 2);
  f.chi2_dof = best.chi2_dof;
  f.ok = std::isfinite(f.error) && std::isfinite(f.offset_error) && f.error < std::abs(f.exponent);
  f.status = f.ok ? best.status : fmt::format("alpha_mu undetermined (standard error {:.3g})", f.error);
  return f;
}

std::string regime_of(const RunRecord& r, const RegimeOptions& o) {
  const double mu_p = r.summary.mu_p, ratio = r.summary.dissipation_ratio;
  if (mu_p == 0) return "frictionless";
  if (!std::isfinite(ratio)) return "unknown";
  if (ratio >= 1) return "sliding";
  return mu_p >= o.rolling_mu_p ? "rolling" : "frictionless";
}

std::vector<std::vector<RunRecord>> group_by_mu_p(const std::vector<RunRecord>& runs) {
  std::vector<RunRecord> sorted = runs;
  std::stable_sort(sorted.begin(), sorted.end(), [](const RunRecord& a, const RunRecord& b) {
    return a.summary.mu_p < b.summary.mu_p ||
           (a.summary.mu_p == b.summary.mu_p && a.summary.inertial_number < b.summary.inertial_number);
  });
  std::vector<std::vector<RunRecord>> groups;
  for (const RunRecord& r : sorted) {
    const double m = r.summary.mu_p;
    if (groups.empty() || std::abs(groups.back().front().summary.mu_p - m) > 1e-9 * std::max(1.0, std::abs(m)))
      groups.emplace_back();
    groups.back().push_back(r);
  }
  // (runs at the same I, e.g. of other seeds, by their source: a group does not depend on the
  // order of the inputs)
  for (auto& g : groups)
    std::stable_sort(g.begin(), g.end(), [](const RunRecord& a, const RunRecord& b) {
      return std::tie(a.summary.inertial_number, a.source) < std::tie(b.summary.inertial_number, b.source);
    });
  return groups;
}

std::vector<std::string> mixed_systems(const std::vector<RunRecord>& runs) {
  std::vector<std::string> out;
  for (const auto& group : group_by_mu_p(runs)) {
    std::vector<std::string> differ;
    const auto check = [&](const char* name, auto value_of) {
      std::set<double> values;  // (a value not known, NaN from a summary file's empty cell, is left out)
      for (const RunRecord& r : group)
        if (const double v = static_cast<double>(value_of(r.summary)); std::isfinite(v)) values.insert(v);
      if (values.size() > 1) differ.push_back(fmt::format("{} ({})", name, fmt::join(values, ", ")));
    };
    check("grains", [](const Summary& s) { return s.grains; });
    check("delta", [](const Summary& s) { return s.delta; });
    check("restitution", [](const Summary& s) { return s.restitution; });
    if (!differ.empty())
      out.push_back(fmt::format("the {} runs at mu_p = {:g} differ in {}: their fits and tables mix different systems",
                                group.size(), group.front().summary.mu_p, fmt::join(differ, " and ")));
  }
  return out;
}

ExponentSet exponents_for(const std::vector<RunRecord>& runs, const ExponentOptions& o) {
  ExponentSet e;
  if (!runs.empty()) e.mu_p = runs.front().summary.mu_p;
  std::vector<double> i, lever, lever_err, ev, ev_err, chi, chi_err, ia, mu, mu_err;
  for (const RunRecord& r : runs) {
    const std::string regime = regime_of(r, o.regimes);
    if (!o.regime.empty() && regime != o.regime) continue;
    ++e.regimes[regime];
    ++e.runs;
    const double in = r.summary.inertial_number;
    if (in >= o.i_min && in <= o.i_max) {
      i.push_back(in);
      lever.push_back(r.summary.lever);
      lever_err.push_back(r.error("lever"));
      ev.push_back(r.eps_v());
      ev_err.push_back(r.eps_v_error());
      chi.push_back(r.summary.sliding_fraction);
      chi_err.push_back(r.error("sliding_fraction"));
    }
    if (in >= o.alpha_i_min && in <= o.alpha_i_max) {
      ia.push_back(in);
      mu.push_back(r.summary.mu);
      mu_err.push_back(r.error("mu"));
    }
  }
  e.b = fit_power_law(i, lever, lever_err);
  e.b.exponent = -e.b.exponent;
  e.c = fit_power_law(i, ev, ev_err);
  e.d = fit_power_law(i, chi, chi_err);
  e.alpha_mu = fit_offset_power_law(ia, mu, mu_err);
  return e;
}

}  // namespace granflow::analyze
