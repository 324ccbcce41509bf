#include "decorrelation_fit.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "least_squares.hpp"

namespace granflow::analyze {

double decorrelation_model(double eps, double eps_v, double eta, double nu) {
  return std::pow(1.0 + std::pow(eps / eps_v, nu), -eta);
}

namespace {

struct Point {
  std::size_t curve;
  double eps, y;
};

// Parameter vector: [log eta, (log nu), log eps_v of each curve].
DecorrelationFit fit(const std::vector<CorrelationCurve>& curves, const FitOptions& o) {
  DecorrelationFit out;
  std::vector<Point> pts;
  std::vector<double> lo(curves.size(), std::numeric_limits<double>::infinity()), hi(curves.size(), 0.0);
  for (std::size_t c = 0; c < curves.size(); ++c)
    for (std::size_t k = 0; k < curves[c].eps.size() && k < curves[c].c_tilde.size(); ++k) {
      const double e = curves[c].eps[k], y = curves[c].c_tilde[k];
      if (!(e > 0) || e > o.max_strain * (1 + 1e-12) || !std::isfinite(y)) continue;
      pts.push_back({c, e, y});
      lo[c] = std::min(lo[c], e);
      hi[c] = std::max(hi[c], e);
    }
  const std::size_t shared = o.nu_free ? 2 : 1;
  const std::size_t m = shared + curves.size();
  out.points = static_cast<int>(pts.size());
  out.dof = out.points - static_cast<int>(m);
  out.eps_v.assign(curves.size(), {std::nan(""), std::nan("")});
  for (std::size_t c = 0; c < curves.size(); ++c)
    if (hi[c] == 0) {
      // (One curve: the run's own; in a collapse, its place among the runs of the mu_p, from 0.)
      out.status = curves.size() == 1 ? fmt::format("the curve has no points with 0 < eps <= {}", o.max_strain)
                                      : fmt::format("curve {} has no points with 0 < eps <= {}", c, o.max_strain);
      return out;
    }
  if (out.dof < 1) {
    out.status = fmt::format("{} points for {} parameters", out.points, m);
    return out;
  }

  LeastSquaresProblem prob;
  prob.points = pts.size();
  prob.parameters = m;
  auto unpack = [&](const std::vector<double>& p, std::size_t c, double& eta, double& nu, double& ev) {
    eta = std::exp(p[0]);
    nu = o.nu_free ? std::exp(p[1]) : o.nu;
    ev = std::exp(p[shared + c]);
  };
  prob.residuals = [&](const std::vector<double>& p, std::vector<double>& r) {
    for (std::size_t i = 0; i < pts.size(); ++i) {
      double eta, nu, ev;
      unpack(p, pts[i].curve, eta, nu, ev);
      r[i] = decorrelation_model(pts[i].eps, ev, eta, nu) - pts[i].y;
    }
  };
  prob.jacobian = [&](const std::vector<double>& p, std::vector<double>& J) {
    for (std::size_t i = 0; i < pts.size(); ++i) {
      double eta, nu, ev;
      unpack(p, pts[i].curve, eta, nu, ev);
      const double lr = std::log(pts[i].eps / ev);
      const double u = std::exp(nu * lr);
      const double f = std::pow(1.0 + u, -eta);
      double* row = &J[i * m];
      row[0] = -f * eta * std::log1p(u);                        // d f / d log eta
      if (o.nu_free) row[1] = -f * eta * nu * u * lr / (1 + u);  // d f / d log nu
      row[shared + pts[i].curve] = f * eta * nu * u / (1 + u);   // d f / d log eps_v
    }
  };

  // Starting points: eps_v where each curve first falls below 1/2 (or the geometric middle of its
  // range), times 1, 1/10, 10; eta 0.5 and 1.2; nu 1.1.
  std::vector<double> guess(curves.size());
  for (std::size_t c = 0; c < curves.size(); ++c) {
    guess[c] = std::sqrt(lo[c] * hi[c]);
    for (const Point& q : pts)
      if (q.curve == c && q.y < 0.5) {
        guess[c] = q.eps;
        break;
      }
  }
  LeastSquaresResult best;
  bool have = false;
  for (double scale : {1.0, 0.1, 10.0})
    for (double eta0 : {0.5, 1.2}) {
      std::vector<double> start(m);
      start[0] = std::log(eta0);
      if (o.nu_free) start[1] = std::log(1.1);
      for (std::size_t c = 0; c < curves.size(); ++c) start[shared + c] = std::log(guess[c] * scale);
      ++out.starts_tried;
      LeastSquaresResult r = least_squares(prob, start);
      if (!r.converged) {
        if (!have) out.status = r.status;
        continue;
      }
      if (!have || r.chi2 < best.chi2) best = r, have = true;
    }
  if (!have) {
    out.status = fmt::format("no convergence from {} starting points (last: {})", out.starts_tried, out.status);
    return out;
  }
  out.status = best.status;
  out.chi2_dof = best.chi2_dof;
  auto param = [&](std::size_t k) {
    const double v = std::exp(best.p[k]);
    return FitParameter{v, v * standard_error(best, k)};
  };
  out.eta = param(0);
  out.nu = o.nu_free ? param(1) : FitParameter{o.nu, 0.0};
  for (std::size_t c = 0; c < curves.size(); ++c) out.eps_v[c] = param(shared + c);

  const char* names_shared[] = {"eta", "nu"};
  auto name = [&](std::size_t k) {
    return k < shared ? std::string(names_shared[k]) : curves.size() == 1 ? std::string("eps_v")
                                                                         : fmt::format("eps_v[{}]", k - shared);
  };
  out.ok = true;
  for (std::size_t k = 0; k < m; ++k) {
    const double se = standard_error(best, k);
    if (!std::isfinite(se) || se > o.max_log_error) {
      out.ok = false;
      out.status = fmt::format("{} undetermined: standard error of log {} is {:.3g} (limit {})", name(k), name(k), se,
                               o.max_log_error);
      break;
    }
  }
  for (std::size_t k = 0; k < m; ++k)
    for (std::size_t l = k + 1; l < m; ++l) {
      const double r = correlation(best, k, l);
      if (std::abs(r) > o.correlation_warning)
        out.warnings.push_back(fmt::format("{} and {} strongly correlated (r = {:.3f})", name(k), name(l), r));
    }
  // (A failed fit's values are where the search stopped, not estimates: said so.)
  for (std::size_t c = 0; c < curves.size(); ++c)
    if (out.eps_v[c].value < lo[c] || out.eps_v[c].value > hi[c])
      out.warnings.push_back(fmt::format("{}{} = {:.3g} outside the sampled strains [{:.3g}, {:.3g}]",
                                         out.ok ? "" : "the search stopped at ", name(shared + c), out.eps_v[c].value,
                                         lo[c], hi[c]));
  return out;
}

}  // namespace

DecorrelationFit fit_decorrelation(const CorrelationCurve& curve, const FitOptions& o) { return fit({curve}, o); }

DecorrelationFit fit_collapse(const std::vector<CorrelationCurve>& curves, const FitOptions& o) {
  if (curves.empty()) {
    DecorrelationFit f;
    f.status = "no curves to collapse";
    return f;
  }
  return fit(curves, o);
}

}  // namespace granflow::analyze
