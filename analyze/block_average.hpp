#pragma once
// Standard errors of time averages of correlated samples by block averaging (Flyvbjerg &
// Petersen 1989): the samples are averaged in pairs, level after level; at each level with at
// least kMinBlocks blocks the naive standard error of the block means is computed, and the
// largest over the levels is taken (the plateau is approached from below as blocks decorrelate).
// Non-finite samples are dropped first.
#include <cstddef>
#include <vector>

namespace granflow::analyze {

inline constexpr std::size_t kMinBlocks = 8;

// Standard error of the mean of x (NaN when fewer than 2 finite samples).
double block_standard_error(const std::vector<double>& x);

// The same for the ratio of means mean(num)/mean(den), from the ratio of block means.
double block_standard_error_ratio(const std::vector<double>& num, const std::vector<double>& den);

// (mean of the second half - mean of the first half) / sqrt(se_1^2 + se_2^2): about N(0, 1) in
// steady state; a large |score| means the run had not reached steady state. NaN for < 4 samples.
double stationarity_score(const std::vector<double>& x);

}  // namespace granflow::analyze
