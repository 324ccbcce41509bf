// Exponents on synthetic power laws with noise, and the phase boundary.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "exponents.hpp"
#include "phase_boundary.hpp"

using namespace granflow::analyze;

namespace {

std::vector<RunRecord> synthetic_runs(double mu_p, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<RunRecord> runs;
  for (int k = 0; k < 24; ++k) {
    const double i = std::pow(10.0, -4.0 + 0.125 * k);
    RunRecord r;
    r.source = "synthetic";
    r.summary.mu_p = mu_p;
    r.summary.inertial_number = i;
    r.summary.lever = 3.0 * std::pow(i, -0.22) * (1 + 0.02 * g(rng));
    r.estimates["lever"].error = 0.02 * 3.0 * std::pow(i, -0.22);
    r.summary.sliding_fraction = 0.5 * std::pow(i, 0.27) * (1 + 0.02 * g(rng));
    r.estimates["sliding_fraction"].error = 0.02 * 0.5 * std::pow(i, 0.27);
    r.summary.mu = 0.3 + 0.8 * std::pow(i, 0.6) + 0.001 * g(rng);
    r.estimates["mu"].error = 0.001;
    r.summary.dissipation_ratio = 2.0;
    DecorrelationFit f;
    f.ok = true;
    f.eps_v = {{0.9 * std::pow(i, 0.95) * (1 + 0.03 * g(rng)), 0.03 * 0.9 * std::pow(i, 0.95)}};
    r.fit = f;
    runs.push_back(r);
  }
  return runs;
}

}  // namespace

TEST(AnalyzeExponents, ExactPowerLaw) {
  std::vector<double> x, y;
  for (int k = 1; k < 10; ++k) x.push_back(k), y.push_back(2.0 * std::pow(k, -0.5));
  const PowerLawFit f = fit_power_law(x, y, {});
  ASSERT_TRUE(f.ok);
  EXPECT_NEAR(f.exponent, -0.5, 1e-12);
  EXPECT_NEAR(f.prefactor, 2.0, 1e-12);
}

// With standard errors as weights, the slope's error is the one the errors give, sqrt(1 / sum w
// (ln x - mean)^2), when the points scatter less than their errors say (chi^2/dof < 1), and that
// times sqrt(chi^2/dof) when they scatter more: max(1, chi^2/dof), not chi^2/dof (an acceptance
// test found b's error halved by a chi^2/dof of 0.21).
TEST(AnalyzeExponents, WeightedErrorsAreNeverShrunkByASmallChiSquare) {
  std::vector<double> x, y, se;
  double mean = 0, sxx = 0;
  for (int k = 1; k <= 5; ++k) mean += std::log(k) / 5;
  for (int k = 1; k <= 5; ++k) {
    x.push_back(k);
    y.push_back(2.0 * std::pow(k, -0.5) * (1 + 1e-4 * ((k % 2) ? 1 : -1)));  // scatter 1e-4, errors 1e-2
    se.push_back(1e-2 * y.back());
    sxx += (std::log(k) - mean) * (std::log(k) - mean);
  }
  const double from_errors = std::sqrt(1e-4 / sxx);  // w = 1 / (se / y)^2 = 1e4
  const PowerLawFit small = fit_power_law(x, y, se);
  ASSERT_TRUE(small.ok);
  EXPECT_LT(small.chi2_dof, 1e-3);
  EXPECT_NEAR(small.error, from_errors, 1e-9 * from_errors);
  // Errors ten times smaller than the scatter: chi^2/dof > 1 inflates the error by its root.
  for (double& e : se) e *= 1e-3;
  const PowerLawFit large = fit_power_law(x, y, se);
  ASSERT_TRUE(large.ok);
  EXPECT_GT(large.chi2_dof, 1.0);
  EXPECT_NEAR(large.error, from_errors * 1e-3 * std::sqrt(large.chi2_dof), 1e-6 * large.error);
  // Unweighted, chi^2/dof sets the error whatever its size.
  const PowerLawFit plain = fit_power_law(x, y, {});
  EXPECT_NEAR(plain.error, std::sqrt(plain.chi2_dof / sxx), 1e-9 * plain.error);
}

// Over many noise realisations the pulls (estimate - truth) / standard error must behave like
// standard errors should: RMS near 1 and few beyond 3 (a single realisation misses 3 standard
// errors about 1% of the time with 22 degrees of freedom, so one seed alone proves little).
TEST(AnalyzeExponents, RecoveredWithinErrors) {
  const int seeds = 100;
  double sum2[4] = {}, beyond[4] = {};
  const double truth[4] = {0.22, 0.95, 0.27, 0.6};
  for (int seed = 1; seed <= seeds; ++seed) {
    const ExponentSet e = exponents_for(synthetic_runs(0.3, static_cast<std::uint64_t>(seed)), {});
    ASSERT_TRUE(e.b.ok && e.c.ok && e.d.ok) << e.b.status << e.c.status << e.d.status;
    ASSERT_TRUE(e.alpha_mu.ok) << e.alpha_mu.status;
    ASSERT_EQ(e.b.points, 24);
    ASSERT_EQ(e.alpha_mu.points, 12);  // I >= 10^-2.5
    ASSERT_EQ(e.regimes.at("sliding"), 24);
    const double est[4] = {e.b.exponent, e.c.exponent, e.d.exponent, e.alpha_mu.exponent};
    const double err[4] = {e.b.error, e.c.error, e.d.error, e.alpha_mu.error};
    for (int q = 0; q < 4; ++q) {
      const double pull = (est[q] - truth[q]) / err[q];
      sum2[q] += pull * pull;
      beyond[q] += std::abs(pull) > 3;
    }
    if (seed == 1) {
      EXPECT_NEAR(e.alpha_mu.offset, 0.3, 3 * e.alpha_mu.offset_error);
    }
  }
  for (int q = 0; q < 4; ++q) {
    const double rms = std::sqrt(sum2[q] / seeds);
    EXPECT_GT(rms, 0.8) << "exponent " << q;
    EXPECT_LT(rms, 1.3) << "exponent " << q;
    EXPECT_LE(beyond[q], 3) << "exponent " << q;
  }
}

TEST(AnalyzeExponents, RangeAndRegimeRestrict) {
  ExponentOptions o;
  o.i_min = 1e-3;
  EXPECT_EQ(exponents_for(synthetic_runs(0.3, 1), o).b.points, 16);
  o.regime = "rolling";
  const ExponentSet e = exponents_for(synthetic_runs(0.3, 1), o);
  EXPECT_EQ(e.runs, 0);
  EXPECT_FALSE(e.b.ok);
}

TEST(AnalyzeExponents, Regimes) {
  RunRecord r;
  r.summary.mu_p = 0;
  EXPECT_EQ(regime_of(r), "frictionless");
  r.summary.mu_p = 0.3;
  r.summary.dissipation_ratio = 1.5;
  EXPECT_EQ(regime_of(r), "sliding");
  r.summary.dissipation_ratio = 0.5;
  EXPECT_EQ(regime_of(r), "frictionless");
  r.summary.mu_p = 10;
  EXPECT_EQ(regime_of(r), "rolling");
}

TEST(AnalyzePhase, LogInterpolationIsExactForAPowerLaw) {
  // ratio = (I / I_c)^-0.5 with I_c = 0.01.
  auto ratio = [](double i) { return std::pow(i / 0.01, -0.5); };
  const BoundaryPoint b = interpolate_crossing(1e-3, ratio(1e-3), 0.0, 1e-1, ratio(1e-1), 0.0);
  EXPECT_NEAR(b.i_c, 0.01, 1e-14);
  const BoundaryPoint e = interpolate_crossing(1e-3, ratio(1e-3), 0.1, 1e-1, ratio(1e-1), 0.01);
  EXPECT_GT(e.i_c_error, 0);
}

TEST(AnalyzePhase, FindsTheCrossingOfARunSeries) {
  std::vector<RunRecord> runs;
  for (int k = 0; k < 6; ++k) {
    RunRecord r;
    r.summary.mu_p = 0.1;
    r.summary.inertial_number = std::pow(10.0, -4 + 0.5 * k);
    r.summary.dissipation_ratio = std::pow(r.summary.inertial_number / 3e-3, -0.5);
    r.estimates["dissipation_ratio"].error = 0.05 * r.summary.dissipation_ratio;
    runs.push_back(r);
  }
  const auto b = phase_boundary(runs);
  ASSERT_EQ(b.size(), 1u);
  ASSERT_TRUE(b[0].found);
  EXPECT_NEAR(b[0].i_c, 3e-3, 1e-12);
  EXPECT_GT(b[0].i_c_error, 0);
  for (auto& r : runs) r.summary.dissipation_ratio = 0.5;
  const auto none = phase_boundary(runs);
  ASSERT_EQ(none.size(), 1u);
  EXPECT_FALSE(none[0].found);
  EXPECT_EQ(none[0].note, "D_slid/D_coll < 1 at every sampled I");
  EXPECT_TRUE(std::isnan(none[0].i_low) && std::isnan(none[0].i_high));  // (JSON null, not 0)
  // Frictionless runs (mu_p = 0) dissipate nothing by sliding: said so, not "no run with a ratio".
  for (auto& r : runs) r.summary.dissipation_ratio = 0;
  const auto frictionless = phase_boundary(runs);
  ASSERT_EQ(frictionless.size(), 1u);
  EXPECT_FALSE(frictionless[0].found);
  EXPECT_EQ(frictionless[0].note, "D_slid/D_coll = 0 at every sampled I: no sliding dissipation");
}
