#pragma once
// x-periodic geometry helpers.
#include <cmath>
#include <cstdint>

namespace granflow {

// Minimum-image x separation; the period is always much longer than the interaction range.
inline double minimum_image(double dx, double lx) { return dx - lx * std::nearbyint(dx / lx); }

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
