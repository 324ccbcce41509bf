// FFT autocorrelation against the direct sum, normalisation by origins, AR(1), and the run-level
// C(eps) of synthetic archives (DESIGN.md §6).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "analyze_fixtures.hpp"
#include "autocorrelation.hpp"
#include "error.hpp"

using namespace granflow;
using namespace granflow::analyze;

namespace {

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

std::vector<double> random_series(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.3, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = g(rng);
  return v;
}

}  // namespace

TEST(AnalyzeAutocorr, FastLengthsAreSmooth) {
  EXPECT_EQ(fast_fft_length(1), 1u);
  EXPECT_EQ(fast_fft_length(2), 2u);
  EXPECT_EQ(fast_fft_length(11), 12u);
  EXPECT_EQ(fast_fft_length(22), 24u);
  EXPECT_EQ(fast_fft_length(1 << 17), 1u << 17);
  EXPECT_EQ(fast_fft_length(2 * 1031), 2100u);  // 2^2 3 5^2 7
}

TEST(AnalyzeAutocorr, FftMatchesDirectForAllLengths) {
  for (std::size_t n : {1u, 2u, 3u, 7u, 13u, 64u, 97u, 1000u, 1031u, 4096u}) {
    const auto x = random_series(n, 11 + n);
    const auto f = autocorrelation(x, n - 1, false);
    const auto d = autocorrelation(x, n - 1, true);
    ASSERT_EQ(f.size(), n);
    ASSERT_EQ(d.size(), n);
    double err = 0;
    for (std::size_t k = 0; k < n; ++k) err = std::max(err, std::abs(f[k] - d[k]));
    EXPECT_LE(err, 1e-10 * max_abs(d)) << "length " << n;
  }
}

TEST(AnalyzeAutocorr, DividesByTheNumberOfOrigins) {
  for (std::size_t n : {1u, 2u, 5u, 101u}) {
    const std::vector<double> x(n, 1.7);
    for (bool direct : {false, true}) {
      const auto c = autocorrelation(x, n - 1, direct);
      for (std::size_t k = 0; k < n; ++k) EXPECT_NEAR(c[k], 1.7 * 1.7, 1e-12) << "n " << n << " lag " << k;
    }
  }
}

TEST(AnalyzeAutocorr, EmptySeriesIsAnError) {
  EXPECT_THROW(autocorrelation({}, 0), InputError);
}

TEST(AnalyzeAutocorr, Ar1HasGeometricCorrelation) {
  const double a = 0.8;
  const std::size_t n = 1 << 16;
  const auto v = granflow::testing::ar1(1, static_cast<int>(n), a, 5)[0];
  const auto f = autocorrelation(v, 50, false);
  const auto d = autocorrelation(v, 50, true);
  for (std::size_t k = 0; k <= 50; ++k) EXPECT_LE(std::abs(f[k] - d[k]), 1e-10 * std::abs(d[0]));
  // Statistical error of C~(k) for T = 2^16 is about 0.008; 0.03 is four of them.
  for (std::size_t k = 1; k <= 6; ++k) EXPECT_NEAR(f[k] / f[0], std::pow(a, k), 0.03) << "lag " << k;
}

class AnalyzeAutocorrRun : public ::testing::Test {
 protected:
  std::filesystem::path dir_ = std::filesystem::temp_directory_path() / ("granflow-ac-" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::remove_all(dir_); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
};

TEST_F(AnalyzeAutocorrRun, FftAndDirectAgreeOnAnArchive) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 60;
  s.frames = 97;
  granflow::testing::write_synthetic_run(dir_, s);
  AutocorrOptions o;
  const AutocorrResult f = autocorrelate_run(dir_, o);
  o.direct = true;
  const AutocorrResult d = autocorrelate_run(dir_, o);
  o.direct = false;
  o.block_bytes = 8 * 97 * 7;  // seven grains per block
  const AutocorrResult b = autocorrelate_run(dir_, o);
  ASSERT_EQ(f.c.size(), 49u);  // half the series
  EXPECT_EQ(f.origins[0], 97);
  EXPECT_EQ(f.origins[48], 49);
  EXPECT_GT(f.grains, 30);
  EXPECT_LT(f.grains, 60);  // grains within 3 D of a wall are left out
  for (std::size_t k = 0; k < f.c.size(); ++k) {
    EXPECT_LE(std::abs(f.c[k] - d.c[k]), 1e-10 * d.c[0]);
    EXPECT_LE(std::abs(f.c[k] - b.c[k]), 1e-12 * d.c[0]);
  }
  EXPECT_NEAR(f.eps[1], 1e-3, 1e-15);
  EXPECT_NEAR(f.c_tilde[1], 0.9, 0.05);
}

// Several segments whose boundaries cut the chunk rows, two chunk columns (256 + 44 grains), reads
// of one or of several chunk rows, blocks of parts of chunk columns: C(eps) equals the sums
// written out here from the values put into the archive (bulk and bins as autocorrelate_run
// decides them, ANALYSIS.md).
TEST_F(AnalyzeAutocorrRun, SegmentsAndChunkColumnsReadBackExactly) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 300;
  s.frames = 1300;
  s.segment_frames = 600;  // 600 + 600 + 100 frames; chunks of 256 frames x 256 grains
  s.frame_chunk = 256;
  const auto noise = granflow::testing::ar1(s.p.grains, s.frames, 0.8, 9);
  // Every grain its own amplitude and offset, so that a grain or frame read out of place shows.
  auto value = [&](int i, int t) { return (1.0 + 0.1 * (i % 7)) * noise[i][t] + 0.05 * (i % 3); };
  s.vy = value;
  granflow::testing::write_synthetic_run(dir_, s);
  AutocorrOptions o;
  const AutocorrResult f = autocorrelate_run(dir_, o);
  o.slab_bytes = 1;  // one chunk row per read
  const AutocorrResult one = autocorrelate_run(dir_, o);
  o.block_bytes = 8 * 1300 * 100;  // 100 grains per block: parts of chunk columns
  const AutocorrResult part = autocorrelate_run(dir_, o);

  const int n = s.p.grains, T = s.frames, K = T / 2 + 1, bins = 20;
  std::vector<int> bin(n, -1);
  std::vector<double> mean(bins, 0.0);
  std::vector<long> count(bins, 0);
  long bulk = 0;
  for (int i = 0; i < n; ++i) {
    const double y = 0.5 + (s.ly - 1.0) * (i + 0.5) / n;  // the fixture's heights, walls at 0 and 20
    if (y <= 3.0 || y >= s.ly - 3.0) continue;
    bin[i] = std::clamp(static_cast<int>(y / s.ly * bins), 0, bins - 1);
    ++bulk;
    for (int t = 0; t < T; ++t) mean[bin[i]] += value(i, t);
    count[bin[i]] += T;
  }
  for (int b = 0; b < bins; ++b)
    if (count[b]) mean[b] /= static_cast<double>(count[b]);
  std::vector<double> c(K, 0.0);
  for (int i = 0; i < n; ++i) {
    if (bin[i] < 0) continue;
    for (int k = 0; k < K; ++k)
      for (int t = 0; t + k < T; ++t) c[k] += (value(i, t) - mean[bin[i]]) * (value(i, t + k) - mean[bin[i]]);
  }
  ASSERT_EQ(f.grains, bulk);
  ASSERT_EQ(f.c.size(), static_cast<std::size_t>(K));
  for (int k = 0; k < K; ++k) {
    const double expected = c[k] / (static_cast<double>(bulk) * (T - k));
    EXPECT_LE(std::abs(f.c[k] - expected), 1e-10 * c[0] / (bulk * T)) << "lag " << k;
    EXPECT_EQ(one.c[k], f.c[k]) << "lag " << k;  // the same blocks, the same sums
    EXPECT_LE(std::abs(part.c[k] - f.c[k]), 1e-12 * f.c[0]) << "lag " << k;  // other blocks: other sums
  }
}

TEST_F(AnalyzeAutocorrRun, MeanProfileIsSubtracted) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 80;
  s.frames = 200;
  const auto noise = granflow::testing::ar1(80, 200, 0.5, 3);
  // A static vy profile (by height) of amplitude 5 on top of unit noise.
  s.vy = [&](int i, int t) {
    const double y = 0.5 + 19.0 * (i + 0.5) / 80;  // the fixture's heights (L_y = 20, 20 bins)
    return 5.0 * std::sin(0.7 * std::floor(y)) + noise[i][t];
  };
  granflow::testing::write_synthetic_run(dir_, s);
  const AutocorrResult f = autocorrelate_run(dir_, {});
  AutocorrOptions o;
  o.direct = true;
  const AutocorrResult d = autocorrelate_run(dir_, o);
  EXPECT_LT(f.c[0], 1.5);  // the profile (variance 12.5) is gone; the noise variance 1 remains
  for (std::size_t k = 0; k < f.c.size(); ++k) EXPECT_LE(std::abs(f.c[k] - d.c[k]), 1e-10 * d.c[0]);
}

TEST_F(AnalyzeAutocorrRun, UnevenFrameSpacingIsAnError) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 20;
  s.frames = 16;
  s.uneven_at = 5;
  granflow::testing::write_synthetic_run(dir_, s);
  EXPECT_THROW(autocorrelate_run(dir_, {}), InputError);
}

// The progress of a run's C(eps): told as slabs are read and grains summed, in order, ending at 1
// (the direct sums: two passes, the first ending at one half); the result is the same with it.
TEST_F(AnalyzeAutocorrRun, ProgressIsToldInOrderUpToTheEnd) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 60;
  s.frames = 97;
  granflow::testing::write_synthetic_run(dir_, s);
  for (const bool direct : {false, true}) {
    AutocorrOptions o;
    o.direct = direct;
    o.block_bytes = 8 * 97 * 7;  // seven grains per block: 9 blocks
    const AutocorrResult quiet = autocorrelate_run(dir_, o);
    std::vector<double> told;
    std::vector<std::string> passes;
    o.on_progress = [&](const std::string& pass, double f) {  // (the lanes tell it under a lock)
      if (passes.empty() || passes.back() != pass) passes.push_back(pass);
      told.push_back(passes.size() - 1 + f);  // (each pass from 0 to 1: in order, 0 to the passes)
    };
    const AutocorrResult shown = autocorrelate_run(dir_, o);
    EXPECT_EQ(shown.c, quiet.c);
    const std::vector<std::string> expected_passes =
        direct ? std::vector<std::string>{"pass 1/2, means", "pass 2/2, sums"} : std::vector<std::string>{""};
    EXPECT_EQ(passes, expected_passes);
    // Per pass: each of the 9 blocks read (one slab), its grains near a wall, then each bulk grain
    // (a block of wall grains only: once).
    const std::size_t per_pass = told.size() / passes.size();
    EXPECT_GE(per_pass, 9 + static_cast<std::size_t>(quiet.grains)) << "direct " << direct;
    EXPECT_LE(per_pass, 2 * 9 + static_cast<std::size_t>(quiet.grains)) << "direct " << direct;
    EXPECT_TRUE(std::is_sorted(told.begin(), told.end()));
    EXPECT_GT(told.front(), 0.0);
    // No step larger than a block's seven grains, read and summed (of 2 x 60 in a pass).
    double largest = told.front();
    for (std::size_t k = 1; k < told.size(); ++k) largest = std::max(largest, told[k] - told[k - 1]);
    EXPECT_LE(largest, 14.0 / 120.0 + 1e-12);
    EXPECT_DOUBLE_EQ(told.back(), static_cast<double>(passes.size()));
    if (direct) {
      ASSERT_EQ(told.size() % 2, 0u);
      EXPECT_DOUBLE_EQ(told[per_pass - 1], 1.0);  // (the first pass ends at its end)
    }
  }
}
