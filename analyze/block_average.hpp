#pragma once
// Standard errors of time averages of correlated samples by block averaging (Flyvbjerg &
// Petersen 1989): the samples are averaged in pairs, level after level; at each level with at
// least kMinBlocks blocks the naive standard error of the block means is computed, and the
// largest over the levels is taken (the plateau is approached from below as blocks decorrelate).
// Whether a plateau is reached is judged twice: by the blocking curve itself, and by the
// integrated autocorrelation time of the samples (Sokal's automatic window). Non-finite samples
// are dropped first.
#include <cmath>
#include <cstddef>
#include <vector>

namespace granflow::analyze {

inline constexpr std::size_t kMinBlocks = 8;
// Sokal's window: the autocorrelation is summed up to the first lag M >= kSokalWindow tau(M).
inline constexpr double kSokalWindow = 5.0;
// The run must be this many integrated autocorrelation times long for its error to count as
// having a plateau (emcee's `tol`): from 50 tau on, the last blocking level with kMinBlocks
// blocks or more has blocks of 3 tau or longer; shorter blocks still underestimate the error.
inline constexpr double kCorrelationTimesForAPlateau = 50.0;

struct BlockError {
  double error = std::nan("");             // standard error of the mean (NaN: fewer than 2 samples)
  double correlation_time = std::nan("");  // integrated autocorrelation time tau, in samples (NaN: no variance)
  std::size_t samples = 0;                 // the finite samples it is from
  // The error of the last blocking level (the fewest blocks) lies within twice the combined
  // statistical uncertainty (1/sqrt(2 (n - 1)) relative for n blocks) above that of the level two
  // below it. False with fewer than three levels.
  bool levels_off = false;
  // Both tests passed: the blocking curve levels off and the samples span at least
  // kCorrelationTimesForAPlateau correlation times (or do not fluctuate). Where not, the error is
  // a lower bound. Found in a numpy simulation of both rules on AR(1) series (200 each): on 600
  // samples, tau = 1 and 3 never flagged, tau = 19 flagged in 62 % of the series (the curve alone
  // in 11 %), tau = 60 in 98 % (64 %); on 2048 samples tau = 60 in 52 % (3 %), tau = 240 in 98 %
  // (56 %). tau estimated on a short series is low (a median of 42 for 240 on 600 samples), so
  // the flag can still miss; and noisy, so it also flags some series just longer than 50 tau
  // (tau = 9 on 600 samples in 18 %, the curve alone 2 %; tau = 39 on 2048 in 28 %, 2 %).
  bool plateau() const {
    return levels_off &&
           (!std::isfinite(correlation_time) || samples >= kCorrelationTimesForAPlateau * correlation_time);
  }
};

// The error of the mean of x, with both tests.
BlockError block_error(const std::vector<double>& x);
// The same for the ratio of means mean(num)/mean(den), from the ratio of block means.
BlockError block_error_ratio(const std::vector<double>& num, const std::vector<double>& den);
// The error alone (no autocorrelation time computed).
double block_standard_error(const std::vector<double>& x);

// The integrated autocorrelation time tau = 1 + 2 sum_{t=1}^{M} rho(t) of x's finite samples, in
// samples, rho from the FFT of the mean-subtracted series (the 1/n estimate), M by Sokal's window
// (the largest lag, n - 1, if no M satisfies it). NaN for fewer than 2 samples or no variance.
// tau = 1 for independent samples; for an autocorrelation that decays without oscillating the
// error of the mean is sqrt(tau var / n). One that oscillates (a resonance) makes the window stop
// in its first dip, tau below its sum to infinity, even below 1.
double integrated_correlation_time(const std::vector<double>& x);

// (mean of the second half - mean of the first half) / sqrt(se_1^2 + se_2^2): about N(0, 1) in
// steady state; a large |score| means the run had not reached steady state. NaN for < 4 samples.
double stationarity_score(const std::vector<double>& x);

}  // namespace granflow::analyze
