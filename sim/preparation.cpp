#include "preparation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>

#include "periodic.hpp"

namespace granflow {

namespace {

// Uniform double in [0, 1) from the raw 64-bit output: the same on every standard library
// (std::uniform_real_distribution is not).
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// Fisher–Yates with our own uniform integers, for the same reason.
template <class T>
void shuffle(std::vector<T>& v, std::mt19937_64& rng) {
  for (std::size_t k = v.size(); k > 1; --k) {
    const std::size_t r = static_cast<std::size_t>(uniform01(rng) * static_cast<double>(k));
    std::swap(v[k - 1], v[std::min(r, k - 1)]);
  }
}

std::vector<double> mixture(int count, std::mt19937_64& rng) {
  std::vector<double> d(static_cast<std::size_t>(count));
  for (int k = 0; k < count; ++k) d[k] = kDiameters[k % 4];
  shuffle(d, rng);
  return d;
}

}  // namespace

int wall_grain_count(int bulk_grains) {
  const int nw = 4 * static_cast<int>(std::lround(std::sqrt(static_cast<double>(bulk_grains)) / 4.0));
  return std::max(8, nw);
}

SimState prepare_gas(const Parameters& p) {
  std::mt19937_64 rng(p.seed);
  SimState s;
  s.seed = p.seed;
  s.bulk_count = p.grains;
  s.wall_count = wall_grain_count(p.grains);
  const double rho = mass_density();

  // Walls: a row of touching disks each; both walls hold the same multiset, so the same length.
  std::vector<double> bottom = mixture(s.wall_count, rng), top = mixture(s.wall_count, rng);
  double lx = 0;
  for (double d : bottom) lx += d;
  s.lx = lx;
  s.wall_dx.resize(2 * s.wall_count);
  s.wall_dy.resize(2 * s.wall_count);
  std::vector<double> wall_d(2 * s.wall_count);
  for (int w = 0; w < 2; ++w) {
    const auto& d = w == 0 ? bottom : top;
    double x = 0, mean_dy = 0;
    for (int q = 0; q < s.wall_count; ++q) {
      const std::size_t o = static_cast<std::size_t>(w * s.wall_count + q);
      s.wall_dx[o] = x + 0.5 * d[q];
      x += d[q];
      s.wall_dy[o] = kWallRoughness * (2.0 * uniform01(rng) - 1.0);
      mean_dy += s.wall_dy[o];
      wall_d[o] = d[q];
    }
    mean_dy /= s.wall_count;
    for (int q = 0; q < s.wall_count; ++q) s.wall_dy[w * s.wall_count + q] -= mean_dy;  // wall line = mean
  }

  // Gas: free height such that the bulk's area fraction there is 0.5.
  std::vector<double> bulk_d = mixture(p.grains, rng);
  double area = 0;
  for (double d : bulk_d) area += std::numbers::pi / 4.0 * d * d;
  const double free_height = area / (kGasPackingFraction * lx);
  const double dmax = *std::max_element(std::begin(kDiameters), std::end(kDiameters));
  const double clearance = 0.5 * dmax + kWallRoughness + 1e-3;  // above the wall grains' tops
  const double y_low = clearance, y_high = clearance + free_height;

  s.walls[0].y = 0.0;
  s.walls[1].y = y_high + clearance;
  const double wall_mass = p.wall_mass_ratio;  // M, with the mean grain mass m = 1
  for (int w = 0; w < 2; ++w) {
    s.walls[w].mass = wall_mass;
    s.walls[w].damping = p.wall_damping;
    s.walls[w].force_ext_y = (w == 0 ? 1.0 : -1.0) * p.pressure() * lx;
  }

  const std::size_t n = static_cast<std::size_t>(p.grains) + 2 * s.wall_count;
  s.grains.resize(n);
  for (std::size_t k = 0; k < static_cast<std::size_t>(2 * s.wall_count); ++k) {
    const std::size_t g = p.grains + k;
    s.grains.radius[g] = 0.5 * wall_d[k];
    s.grains.mass[g] = wall_mass;
  }

  // Random sequential placement, largest grains first, with a hash grid for overlap tests.
  std::vector<std::size_t> order(p.grains);
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return bulk_d[a] > bulk_d[b]; });
  const double cell = dmax;
  const int ncx = std::max(1, static_cast<int>(lx / cell));
  const int ncy = std::max(1, static_cast<int>(free_height / cell) + 1);
  const double cx_size = lx / ncx;
  std::vector<std::vector<std::size_t>> grid(static_cast<std::size_t>(ncx) * ncy);
  auto cell_of = [&](double x, double y) {
    int cx = std::min(ncx - 1, static_cast<int>(x / cx_size));
    int cy = std::min(ncy - 1, std::max(0, static_cast<int>((y - y_low) / cell)));
    return std::pair{cx, cy};
  };
  const long max_attempts = 2'000'000;
  for (std::size_t k : order) {
    const double r = 0.5 * bulk_d[k];
    bool placed = false;
    for (long attempt = 0; attempt < max_attempts && !placed; ++attempt) {
      const double x = uniform01(rng) * lx;
      const double y = y_low + r + uniform01(rng) * (free_height - 2 * r);
      auto [cx, cy] = cell_of(x, y);
      bool overlaps = false;
      for (int dy = -1; dy <= 1 && !overlaps; ++dy) {
        const int row = cy + dy;
        if (row < 0 || row >= ncy) continue;
        for (int dx = -1; dx <= 1 && !overlaps; ++dx) {
          const int col = ((cx + dx) % ncx + ncx) % ncx;
          for (std::size_t o : grid[static_cast<std::size_t>(row) * ncx + col]) {
            const double ddx = minimum_image(s.grains.x[o] - x, lx), ddy = s.grains.y[o] - y;
            const double reach = r + s.grains.radius[o];
            if (ddx * ddx + ddy * ddy < reach * reach) {
              overlaps = true;
              break;
            }
          }
        }
      }
      if (overlaps) continue;
      s.grains.x[k] = x;
      s.grains.y[k] = y;
      s.grains.radius[k] = r;
      grid[static_cast<std::size_t>(cy) * ncx + cx].push_back(k);
      placed = true;
    }
    if (!placed)
      throw std::runtime_error(fmt::format("could not place grain {} of {} in the gas at packing fraction {}", k,
                                           p.grains, kGasPackingFraction));
  }
  // Number the grains along rows of one diameter, so that neighbours in space are neighbours in
  // memory: the force loop's gathers then stay in cache.
  {
    std::vector<std::size_t> by_row(p.grains);
    for (std::size_t k = 0; k < by_row.size(); ++k) by_row[k] = k;
    auto row = [&](std::size_t k) { return std::floor((s.grains.y[k] - y_low) / dmax); };
    std::stable_sort(by_row.begin(), by_row.end(), [&](std::size_t a, std::size_t b) {
      return row(a) != row(b) ? row(a) < row(b) : s.grains.x[a] < s.grains.x[b];
    });
    std::vector<double> x(p.grains), y(p.grains), r(p.grains);
    for (std::size_t k = 0; k < by_row.size(); ++k) {
      x[k] = s.grains.x[by_row[k]];
      y[k] = s.grains.y[by_row[k]];
      r[k] = s.grains.radius[by_row[k]];
    }
    std::copy(x.begin(), x.end(), s.grains.x.begin());
    std::copy(y.begin(), y.end(), s.grains.y.begin());
    std::copy(r.begin(), r.end(), s.grains.radius.begin());
  }
  for (std::size_t k = 0; k < static_cast<std::size_t>(p.grains); ++k)
    s.grains.mass[k] = rho * std::numbers::pi * s.grains.radius[k] * s.grains.radius[k];
  s.protocol.stage = Stage::kGas;
  return s;
}

}  // namespace granflow
