// Fits of C~ (single, nu free, collapse, pure noise), block averaging and stationarity.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "analyze_fixtures.hpp"
#include "block_average.hpp"
#include "decorrelation_fit.hpp"

using namespace granflow::analyze;

namespace {

CorrelationCurve synthetic_curve(double eps_v, double eta, double nu, double noise, std::uint64_t seed,
                                 double d_eps = 1e-4, int points = 101) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, noise);
  CorrelationCurve c;
  for (int k = 0; k < points; ++k) {
    const double e = k * d_eps;
    c.eps.push_back(e);
    c.c_tilde.push_back(k == 0 ? 1.0 : decorrelation_model(e, eps_v, eta, nu) + g(rng));
  }
  return c;
}

}  // namespace

TEST(AnalyzeFit, RecoversEpsVAndEtaWithNuFixed) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const auto c = synthetic_curve(2e-3, 0.75, 1.1, 0.005, seed);
    const DecorrelationFit f = fit_decorrelation(c, {});
    ASSERT_TRUE(f.ok) << f.status;
    EXPECT_NEAR(f.eps_v[0].value, 2e-3, 3 * f.eps_v[0].error);
    EXPECT_NEAR(f.eta.value, 0.75, 3 * f.eta.error);
    EXPECT_GT(f.eps_v[0].error, 0);
    EXPECT_LT(f.eps_v[0].error, 0.2 * 2e-3);
    EXPECT_EQ(f.nu.value, 1.1);
    EXPECT_NEAR(f.chi2_dof, 0.005 * 0.005, 0.5 * 0.005 * 0.005);
    EXPECT_EQ(f.points, 100);  // eps = 0 is not fitted
  }
}

TEST(AnalyzeFit, RecoversNuWhenFree) {
  const auto c = synthetic_curve(1.5e-3, 0.5, 1.4, 0.003, 9, 1e-4, 101);
  FitOptions o;
  o.nu_free = true;
  const DecorrelationFit f = fit_decorrelation(c, o);
  ASSERT_TRUE(f.ok) << f.status;
  EXPECT_NEAR(f.nu.value, 1.4, 3 * f.nu.error);
  EXPECT_NEAR(f.eta.value, 0.5, 3 * f.eta.error);
  EXPECT_NEAR(f.eps_v[0].value, 1.5e-3, 3 * f.eps_v[0].error);
}

TEST(AnalyzeFit, CollapseRecoversEachEpsV) {
  const std::vector<double> ev = {5e-4, 1e-3, 3e-3};
  std::vector<CorrelationCurve> curves;
  for (std::size_t k = 0; k < ev.size(); ++k) curves.push_back(synthetic_curve(ev[k], 0.5, 1.1, 0.005, 20 + k));
  const DecorrelationFit f = fit_collapse(curves, {});
  ASSERT_TRUE(f.ok) << f.status;
  ASSERT_EQ(f.eps_v.size(), 3u);
  for (std::size_t k = 0; k < ev.size(); ++k) EXPECT_NEAR(f.eps_v[k].value, ev[k], 3 * f.eps_v[k].error) << k;
  EXPECT_NEAR(f.eta.value, 0.5, 3 * f.eta.error);
}

TEST(AnalyzeFit, PureNoiseFailsCleanly) {
  for (std::uint64_t seed : {4u, 5u, 6u}) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0.0, 0.05);
    CorrelationCurve c;
    for (int k = 0; k <= 100; ++k) c.eps.push_back(k * 1e-4), c.c_tilde.push_back(g(rng));
    const DecorrelationFit f = fit_decorrelation(c, {});
    EXPECT_FALSE(f.ok) << "seed " << seed << ": eps_v = " << f.eps_v[0].value << " eta = " << f.eta.value;
    EXPECT_FALSE(f.status.empty());
    // Its values are where the search stopped, and a warning that quotes one says so.
    bool quoted = false;
    for (const auto& w : f.warnings) {
      if (w.find("outside the sampled strains") != std::string::npos) {
        EXPECT_EQ(w.rfind("the search stopped at eps_v = ", 0), 0u) << w;
        quoted = true;
      }
    }
    EXPECT_TRUE(quoted) << "seed " << seed << ": no warning quotes eps_v (the check above saw nothing)";
  }
}

TEST(AnalyzeFit, TooFewPointsFails) {
  CorrelationCurve c{{0.0, 1e-3}, {1.0, 0.5}};
  const DecorrelationFit f = fit_decorrelation(c, {});
  EXPECT_FALSE(f.ok);
}

TEST(AnalyzeFit, WarnsWhenEpsVIsOutsideTheSampledRange) {
  const auto c = synthetic_curve(0.05, 0.75, 1.1, 1e-4, 3);  // eps_v far beyond eps <= 0.01
  const DecorrelationFit f = fit_decorrelation(c, {});
  bool warned = false;
  for (const auto& w : f.warnings) warned = warned || w.find("outside the sampled strains") != std::string::npos;
  EXPECT_TRUE(warned || !f.ok);
}

TEST(AnalyzeBlockAverage, IndependentSamples) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g(0.0, 2.0);
  std::vector<double> x(4096);
  for (double& v : x) v = g(rng);
  const double se = block_standard_error(x);
  EXPECT_NEAR(se, 2.0 / 64.0, 0.3 * 2.0 / 64.0);
  EXPECT_LT(std::abs(stationarity_score(x)), 4.0);
}

TEST(AnalyzeBlockAverage, CorrelatedSamples) {
  const double a = 0.9;
  const auto v = granflow::testing::ar1(1, 1 << 15, a, 2)[0];
  // Exact for AR(1) of unit variance: se^2 = (1 + a) / ((1 - a) n).
  const double expected = std::sqrt((1 + a) / ((1 - a) * (1 << 15)));
  const double se = block_standard_error(v);
  EXPECT_NEAR(se, expected, 0.3 * expected);
  // The naive error is far smaller: block averaging matters.
  EXPECT_GT(se, 2.5 * std::sqrt(1.0 / (1 << 15)));
}

// The plateau flag: independent samples, and AR(1) samples correlated over far fewer samples than
// the run holds, level off (nearly always: the test allows the 2-sigma rule's false alarms); a
// correlation time of a fifth of the run does not, by the blocking curve alone in most series and
// with the correlation-time test in every one. A series of 600 samples with tau = 19 (a = 0.9) is
// shorter than 50 tau, but its curve levels off in most series: the correlation time, estimated
// low on so few samples, flags ~60 % of them (a numpy simulation of the two rules, 200 series:
// 62 %, the curve alone 11 %).
TEST(AnalyzeBlockAverage, APlateauIsFoundOnlyWhereTheCurveLevelsOff) {
  int white = 0, short_memory = 0, long_memory_curve = 0, long_memory = 0, short_run_curve = 0, short_run = 0;
  const int seeds = 40;
  for (int seed = 1; seed <= seeds; ++seed) {
    std::mt19937_64 rng(static_cast<std::uint64_t>(seed));
    std::normal_distribution<double> g(0.0, 1.0);
    std::vector<double> x(600);
    for (double& v : x) v = g(rng);
    white += block_error(x).plateau();
    short_memory += block_error(granflow::testing::ar1(1, 600, 0.5, static_cast<std::uint64_t>(seed))[0]).plateau();
    const BlockError slow = block_error(granflow::testing::ar1(1, 600, std::exp(-1.0 / 120.0), static_cast<std::uint64_t>(seed))[0]);
    long_memory_curve += slow.levels_off;
    long_memory += slow.plateau();
    const BlockError short_run_error = block_error(granflow::testing::ar1(1, 600, 0.9, static_cast<std::uint64_t>(seed))[0]);
    short_run_curve += short_run_error.levels_off;
    short_run += short_run_error.plateau();
  }
  EXPECT_GE(white, seeds * 90 / 100);
  EXPECT_GE(short_memory, seeds * 90 / 100);
  EXPECT_LE(long_memory_curve, seeds * 15 / 100);
  EXPECT_EQ(long_memory, 0);
  EXPECT_GE(short_run_curve, seeds * 75 / 100);
  EXPECT_LE(short_run, seeds * 70 / 100);
  const BlockError one = block_error({1.0});
  EXPECT_TRUE(std::isnan(one.error));
  EXPECT_FALSE(one.plateau());  // (too few samples to tell)
  // Nothing fluctuates: the error is 0, with its plateau, and there is no correlation time (0.1 x
  // 600: a computed mean that is not exactly 0.1 would leave a residue correlated at every lag).
  for (const auto& [value, n] : {std::pair{2.5, 64}, std::pair{0.1, 600}, std::pair{1e-3, 587}}) {
    const BlockError constant = block_error(std::vector<double>(static_cast<std::size_t>(n), value));
    EXPECT_EQ(constant.error, 0.0) << value;
    EXPECT_TRUE(std::isnan(constant.correlation_time)) << value << " x " << n;
    EXPECT_TRUE(constant.plateau()) << value << " x " << n;
  }
}

// The integrated autocorrelation time against AR(1)'s exact tau = (1 + a) / (1 - a): 1 for
// independent samples, 3 for a = 0.5, 19 for a = 0.9. Sokal's window M >= 5 tau leaves out
// 2 a^(M+1) / (1 - a), 1e-3 of tau at most here; the estimate's statistical error is
// sqrt(2 (2M + 1) / n) relative, 1.9 % at n = 2^20 and a = 0.9 (M = 95): the tolerance is 4 of
// those. The error of the mean it gives, sqrt(tau var / n), agrees with the blocking's.
TEST(AnalyzeBlockAverage, IntegratedCorrelationTimeOfAr1) {
  const std::size_t n = 1 << 20;
  for (const double a : {0.0, 0.5, 0.9}) {
    const auto v = granflow::testing::ar1(1, static_cast<int>(n), a, 7)[0];
    const double exact = (1 + a) / (1 - a);
    const double tau = integrated_correlation_time(v);
    EXPECT_NEAR(tau, exact, 0.08 * exact) << "a = " << a;
    const BlockError b = block_error(v);
    EXPECT_EQ(b.correlation_time, tau);
    EXPECT_EQ(b.samples, n);
    EXPECT_TRUE(b.plateau()) << "a = " << a;
    EXPECT_NEAR(b.error, std::sqrt(tau / static_cast<double>(n)), 0.15 * b.error) << "a = " << a;
  }
  EXPECT_TRUE(std::isnan(integrated_correlation_time({1.0})));
  // Non-finite samples are dropped, as by the error.
  std::vector<double> with_nan = granflow::testing::ar1(1, 4096, 0.5, 3)[0];
  const double clean = integrated_correlation_time(with_nan);
  with_nan.insert(with_nan.begin() + 100, std::nan(""));
  EXPECT_EQ(integrated_correlation_time(with_nan), clean);
}

TEST(AnalyzeBlockAverage, DriftIsFlagged) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> x(1000);
  for (std::size_t k = 0; k < x.size(); ++k) x[k] = g(rng) + 2.0 * k / 1000.0;
  EXPECT_GT(stationarity_score(x), 5.0);  // steady state: |score| ~ N(0, 1)
}

TEST(AnalyzeBlockAverage, RatioError) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> g(0.0, 0.1);
  std::vector<double> a(4096), b(4096);
  for (std::size_t k = 0; k < a.size(); ++k) a[k] = 2.0 + g(rng), b[k] = 1.0 + g(rng);
  // Delta method: se(A/B)^2 = (var a + 4 var b) / n with A/B = 2.
  const double expected = std::sqrt((0.01 + 4 * 0.01) / 4096);
  EXPECT_NEAR(block_error_ratio(a, b).error, expected, 0.3 * expected);
}
