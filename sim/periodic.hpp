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

// Wraps x into [0, lx) and counts the images crossed.
inline void wrap_x(double& x, std::int32_t& image, double lx) {
  if (x >= lx) {
    x -= lx;
    ++image;
  } else if (x < 0) {
    x += lx;
    --image;
  }
  if (x >= lx || x < 0) {  // more than one period in one step: never in a sane run
    const double k = std::floor(x / lx);
    x -= k * lx;
    image += static_cast<std::int32_t>(k);
    if (x >= lx) x = 0;  // x was a tiny negative number: x + lx rounded to lx
  }
}

}  // namespace granflow
