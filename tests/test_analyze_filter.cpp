// The homogeneity scores of common/summary (shear band, wall resonance), its levers, and analyze's filter.
#include <gtest/gtest.h>

#include <cmath>

#include "homogeneity.hpp"
#include "inputs.hpp"
#include "block_average.hpp"
#include "summary.hpp"

using namespace granflow;
using namespace granflow::analyze;

TEST(AnalyzeFilter, LinearProfileScoresZero) {
  const double ly = 37.3, gdot = 2.5e-3;
  std::vector<double> profile(37);
  for (std::size_t b = 0; b < profile.size(); ++b) profile[b] = gdot * ((b + 0.5) / 37.0 * ly - 0.5 * ly) + 0.01;
  EXPECT_NEAR(shear_band_score(profile, ly, gdot), 0.0, 1e-14);
}

TEST(AnalyzeFilter, PerfectBandScoresOneOverSqrt12) {
  const double ly = 40, gdot = 1e-3;
  const double vw = gdot * ly / 2;
  for (int nb : {40, 400, 4000}) {
    std::vector<double> profile(nb);
    for (int b = 0; b < nb; ++b) profile[b] = b < nb / 2 ? -vw : vw;
    // Discrete bins: var = 1/12 - 1/(12 nb^2) exactly (a sawtooth sampled at bin centres).
    const double expected = std::sqrt(1.0 / 12.0 - 1.0 / (12.0 * nb * nb));
    EXPECT_NEAR(shear_band_score(profile, ly, gdot), expected, 1e-12) << nb;
  }
  std::vector<double> fine(100000);
  for (std::size_t b = 0; b < fine.size(); ++b) fine[b] = b < fine.size() / 2 ? -vw : vw;
  EXPECT_NEAR(shear_band_score(fine, ly, gdot), 1.0 / std::sqrt(12.0), 1e-9);
}

TEST(AnalyzeFilter, ResonanceScore) {
  const double d_eps = 5e-4, dv = 1e-4, inertial = 1e-2;
  std::vector<double> alternating(600), smooth(600);
  for (std::size_t k = 0; k < 600; ++k) {
    alternating[k] = (k % 2 ? 1.0 : -1.0) * 1e-2;
    smooth[k] = 1e-4 * std::sin(2 * M_PI * k / 200.0);
  }
  // Alternating +-A: O = 2A / (d_eps dV) at every step.
  EXPECT_NEAR(wall_resonance_score(alternating, d_eps, dv, inertial), 2e-2 / (d_eps * dv) * inertial, 1e-6);
  EXPECT_GT(wall_resonance_score(alternating, d_eps, dv, inertial), kWallResonanceThreshold);
  EXPECT_LT(wall_resonance_score(smooth, d_eps, dv, inertial), kWallResonanceThreshold);
}

TEST(AnalyzeFilter, DecisionAndReason) {
  RunRecord r;
  r.summary.shear_band_score = 0.05;
  r.summary.wall_resonance_score = 10;
  EXPECT_TRUE(decide(r, {}).keep);
  EXPECT_EQ(decide(r, {}).reason, "homogeneous");
  r.summary.shear_band_score = 0.25;
  EXPECT_FALSE(decide(r, {}).keep);
  EXPECT_NE(decide(r, {}).reason.find("shear band"), std::string::npos);
  r.summary.wall_resonance_score = 3000;
  const auto d = decide(r, {});
  EXPECT_NE(d.reason.find("wall resonance"), std::string::npos);
  FilterOptions loose;
  loose.shear_band_threshold = 0.3;
  loose.resonance_threshold = 5000;
  EXPECT_TRUE(decide(r, loose).keep);
  EXPECT_EQ(kept_runs({r}, {}, false).size(), 0u);
  EXPECT_EQ(kept_runs({r}, {}, true).size(), 1u);
}

// L and L_T are sampled against the imposed shear rate 2 V_w / L_y0; the summary (and the errors
// analyze gives them) take them to the measured 2 V_w / <L_y>, the rate I is measured with.
TEST(AnalyzeSummary, LeversUseTheMeasuredShearRate) {
  Parameters p;
  p.inertial_number = 0.05;
  const double sqrt_p_rho = std::sqrt(p.pressure() / mass_density());
  const double imposed = p.shear_rate(), ly0 = 40.0, wall_speed = 0.5 * imposed * ly0;
  ObservableSeries series;
  series.profile_bins = 2;
  double sum_fluctuation = 0, sum_ly = 0, sum_slip = 0;
  for (int k = 0; k < 64; ++k) {
    const double ly = ly0 * (1.04 + 0.002 * std::sin(0.7 * k));  // a bed dilated by about 4 %
    const double fluctuation = 0.01 * (1.0 + 0.3 * std::cos(1.3 * k)), slip = 0.2 + 0.01 * (k % 5);
    std::vector<double> v(series.values.size(), 0.0);
    v[observable_index("ly")] = ly;
    v[observable_index("inertial_number")] = 2.0 * wall_speed / ly / sqrt_p_rho;
    v[observable_index("velocity_fluctuation")] = fluctuation;
    v[observable_index("lever")] = fluctuation / imposed;
    v[observable_index("lever_sliding")] = slip / imposed;
    v[observable_index("dissipation_collisional")] = 1.0;
    series.append(100 * k, k, 5e-4 * k, v, {0.0, 0.0});
    sum_fluctuation += fluctuation, sum_ly += ly, sum_slip += slip;
  }
  const double measured = 2.0 * wall_speed / (sum_ly / 64);
  RunRecord r;
  r.summary = summarize(p, series);
  EXPECT_NEAR(r.summary.inertial_number, measured / sqrt_p_rho, 1e-12 * p.inertial_number);
  EXPECT_LT(r.summary.inertial_number, 0.97 * p.inertial_number);
  // L = <dV> / (gdot D), gdot the measured rate (D = 1), and L_T = <|U_T|>_S / (D gdot) likewise.
  EXPECT_NEAR(r.summary.lever, sum_fluctuation / 64 / measured, 1e-12 * r.summary.lever);
  EXPECT_NEAR(r.summary.lever_sliding, sum_slip / 64 / measured, 1e-12 * r.summary.lever_sliding);
  add_estimates(r, series);
  const double factor = imposed / measured;
  EXPECT_NEAR(r.estimates.at("lever").error, block_standard_error(series["lever"]) * factor,
              1e-12 * r.estimates.at("lever").error);
  EXPECT_NEAR(r.estimates.at("lever_sliding").error, block_standard_error(series["lever_sliding"]) * factor,
              1e-12 * r.estimates.at("lever_sliding").error);
}
