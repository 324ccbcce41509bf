#pragma once
// x-periodic geometry helpers.
#include <cmath>
#include <cstdint>

namespace granflow {

// Minimum-image x separation for |dx| < 3 lx / 2 (positions are wrapped into [0, lx), and the
// period is much longer than the interaction range). Branch-free, no libm call.
inline double minimum_image(double dx, double lx) {
  const double half = 0.5 * lx;
  return dx - (dx > half ? lx : 0.0) + (dx < -half ? lx : 0.0);
}

// wrap_x's common case, branch-free (so that loops over it vectorise): one period at most.
// Leaves x outside [0, lx) only if it was more than one period out (or not a number).
inline void wrap_x_once(double& x, std::int32_t& image, double lx) {
  const bool high = x >= lx, low = x < 0;
  x = high ? x - lx : (low ? x + lx : x);
  image += static_cast<std::int32_t>(high) - static_cast<std::int32_t>(low);
}

// The most periods an image counter (int32) holds: wrap_x_far leaves a position further out
// unwrapped, for the list rebuild to report the instability.
inline constexpr double kMaxImagePeriods = 2147483647.0;

// wrap_x's rare case: x more than one period out after wrap_x_once. Never in a sane run.
inline void wrap_x_far(double& x, std::int32_t& image, double lx) {
  if (x >= lx || x < 0) {
    const double k = std::floor(x / lx);
    if (!(std::abs(k) < kMaxImagePeriods)) return;  // not a number, or too far out: left as it is
    x -= k * lx;
    image += static_cast<std::int32_t>(k);
    if (x >= lx) x = 0;  // x was a tiny negative number: x + lx rounded to lx
  }
}

// Wraps x into [0, lx) and counts the images crossed.
inline void wrap_x(double& x, std::int32_t& image, double lx) {
  wrap_x_once(x, image, lx);
  wrap_x_far(x, image, lx);
}

}  // namespace granflow
