#include "block_average.hpp"

#include "autocorrelation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace granflow::analyze {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::vector<double> finite(const std::vector<double>& x) {
  std::vector<double> v;
  for (double a : x)
    if (std::isfinite(a)) v.push_back(a);
  return v;
}

double naive_error(const std::vector<double>& v) {
  const double n = static_cast<double>(v.size());
  double mean = 0;
  for (double a : v) mean += a;
  mean /= n;
  double ss = 0;
  for (double a : v) ss += (a - mean) * (a - mean);
  return std::sqrt(ss / (n * (n - 1)));
}

std::vector<double> halve(const std::vector<double>& v) {
  std::vector<double> h(v.size() / 2);
  for (std::size_t k = 0; k < h.size(); ++k) h[k] = 0.5 * (v[2 * k] + v[2 * k + 1]);
  return h;
}

bool constant(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [&](double a) { return a == v.front(); });
}

// The blocking levels' largest error, and whether the curve levels off; v holds finite samples.
double blocking(std::vector<double> v, bool* levels_off) {
  *levels_off = false;
  if (v.size() < 2) return kNan;
  if (constant(v)) {  // (exactly: the computed mean's rounding would give errors of 1e-18 or so)
    *levels_off = true;
    return 0.0;
  }
  std::vector<std::pair<double, double>> levels = {{static_cast<double>(v.size()), naive_error(v)}};  // (blocks, error)
  while (v.size() / 2 >= kMinBlocks) {
    v = halve(v);
    levels.emplace_back(static_cast<double>(v.size()), naive_error(v));
  }
  double best = 0;
  for (const auto& level : levels) best = std::max(best, level.second);
  if (levels.size() >= 3) {
    // The last level against the one two below it: each error is uncertain by 1/sqrt(2 (n - 1)).
    const auto [n0, e0] = levels[levels.size() - 3];
    const auto [n1, e1] = levels.back();
    *levels_off = e1 <= e0 * (1.0 + 2.0 * std::sqrt(1.0 / (2.0 * (n0 - 1.0)) + 1.0 / (2.0 * (n1 - 1.0))));
  }
  return best;
}

// integrated_correlation_time of finite samples.
double correlation_time(std::vector<double> v) {
  if (v.size() < 2) return kNan;
  // (A constant series has no correlation time; its computed mean may differ from the samples by
  // a rounding, which would leave a residue correlated at every lag: tau = n.)
  if (constant(v)) return kNan;
  double mean = 0;
  for (double a : v) mean += a;
  mean /= static_cast<double>(v.size());
  for (double& a : v) a -= mean;
  std::vector<double> r(v.size(), 0.0);  // raw lag sums, k = 0 .. n - 1
  FftAutocorrelator(v.size(), v.size() - 1).accumulate(v.data(), 1, r.data());
  if (!(r[0] > 0)) return kNan;
  double tau = 1.0;
  for (std::size_t m = 1; m < r.size(); ++m) {
    tau += 2.0 * r[m] / r[0];
    if (static_cast<double>(m) >= kSokalWindow * tau) break;
  }
  return tau;
}

BlockError with_correlation_time(const std::vector<double>& v) {
  BlockError b;
  b.samples = v.size();
  b.error = blocking(v, &b.levels_off);
  b.correlation_time = correlation_time(v);
  return b;
}

}  // namespace

double integrated_correlation_time(const std::vector<double>& x) { return correlation_time(finite(x)); }

BlockError block_error(const std::vector<double>& x) { return with_correlation_time(finite(x)); }

double block_standard_error(const std::vector<double>& x) {
  bool levels_off = false;
  return blocking(finite(x), &levels_off);
}

BlockError block_error_ratio(const std::vector<double>& num, const std::vector<double>& den) {
  std::vector<double> a, b;
  for (std::size_t k = 0; k < num.size() && k < den.size(); ++k)
    if (std::isfinite(num[k]) && std::isfinite(den[k])) a.push_back(num[k]), b.push_back(den[k]);
  if (a.size() < 2) return BlockError{};
  double ma = 0, mb = 0;
  for (std::size_t k = 0; k < a.size(); ++k) ma += a[k], mb += b[k];
  const double ratio = ma / mb;
  // Linearised ratio r_k = (a_k - ratio b_k) / mean(b): its block error is the ratio's.
  std::vector<double> lin(a.size());
  for (std::size_t k = 0; k < a.size(); ++k) lin[k] = (a[k] - ratio * b[k]) / (mb / static_cast<double>(a.size()));
  return with_correlation_time(finite(lin));
}

double stationarity_score(const std::vector<double>& x) {
  const std::vector<double> v = finite(x);
  if (v.size() < 4) return kNan;
  const std::size_t h = v.size() / 2;
  const std::vector<double> first(v.begin(), v.begin() + static_cast<long>(h)), second(v.end() - static_cast<long>(h), v.end());
  double m1 = 0, m2 = 0;
  for (double a : first) m1 += a;
  for (double a : second) m2 += a;
  m1 /= static_cast<double>(h);
  m2 /= static_cast<double>(h);
  const double s1 = block_standard_error(first), s2 = block_standard_error(second);
  const double s = std::sqrt(s1 * s1 + s2 * s2);
  if (s == 0) return m1 == m2 ? 0.0 : std::copysign(std::numeric_limits<double>::infinity(), m2 - m1);
  return (m2 - m1) / s;
}

}  // namespace granflow::analyze
