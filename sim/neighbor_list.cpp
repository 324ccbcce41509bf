#include "neighbor_list.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "error.hpp"
#include "openmp_team.hpp"
#include "periodic.hpp"

namespace granflow {

namespace {

struct CellGrid {
  int nx = 1, ny = 1;
  double cell_x = 1, cell_y = 1, y0 = 0;
  std::vector<std::int32_t> start;  // size nx*ny+1
  std::vector<std::int32_t> items;
  int cell_of(double x, double y) const {
    int cx = std::min(nx - 1, std::max(0, static_cast<int>(x / cell_x)));
    int cy = std::min(ny - 1, std::max(0, static_cast<int>((y - y0) / cell_y)));
    return cy * nx + cx;
  }
};

CellGrid make_grid(const Grains& g, double lx, double cutoff) {
  CellGrid grid;
  const std::size_t n = g.size();
  double ymin = g.y[0], ymax = g.y[0];
  for (std::size_t k = 1; k < n; ++k) {
    ymin = std::min(ymin, g.y[k]);
    ymax = std::max(ymax, g.y[k]);
  }
  grid.nx = std::max(1, static_cast<int>(std::floor(lx / cutoff)));
  grid.cell_x = lx / grid.nx;
  grid.y0 = ymin;
  grid.ny = std::max(1, static_cast<int>(std::floor((ymax - ymin) / cutoff)) + 1);
  grid.cell_y = cutoff;
  const std::size_t ncell = static_cast<std::size_t>(grid.nx) * grid.ny;
  grid.start.assign(ncell + 1, 0);
  std::vector<int> cell(n);
  for (std::size_t k = 0; k < n; ++k) {
    cell[k] = grid.cell_of(g.x[k], g.y[k]);
    ++grid.start[cell[k] + 1];
  }
  for (std::size_t c = 0; c < ncell; ++c) grid.start[c + 1] += grid.start[c];
  grid.items.resize(n);
  std::vector<std::int32_t> fill(grid.start.begin(), grid.start.end() - 1);
  for (std::size_t k = 0; k < n; ++k) grid.items[fill[cell[k]]++] = static_cast<std::int32_t>(k);
  return grid;
}

// Calls visit(j) for every candidate j > i within the cutoff of i (no wall–wall pairs).
template <class Visit>
void for_each_neighbour(const CellGrid& grid, const Grains& g, std::int32_t bulk_count, double lx, double skin,
                        std::int32_t i, Visit&& visit) {
  const int c = grid.cell_of(g.x[i], g.y[i]);
  const int cx = c % grid.nx, cy = c / grid.nx;
  const bool i_wall = i >= bulk_count;
  // With fewer than three cells across, neighbouring columns coincide: visit each column once.
  int cols[3];
  int ncols = 0;
  for (int dxc = -1; dxc <= 1; ++dxc) {
    int col = ((cx + dxc) % grid.nx + grid.nx) % grid.nx;
    if (std::find(cols, cols + ncols, col) == cols + ncols) cols[ncols++] = col;
  }
  for (int dyc = -1; dyc <= 1; ++dyc) {
    const int row = cy + dyc;
    if (row < 0 || row >= grid.ny) continue;
    for (int q = 0; q < ncols; ++q) {
      const int cell = row * grid.nx + cols[q];
      for (std::int32_t s = grid.start[cell]; s < grid.start[cell + 1]; ++s) {
        const std::int32_t j = grid.items[s];
        if (j <= i || (i_wall && j >= bulk_count)) continue;
        const double dx = minimum_image(g.x[j] - g.x[i], lx);
        const double dy = g.y[j] - g.y[i];
        const double reach = g.radius[i] + g.radius[j] + skin;
        if (dx * dx + dy * dy < reach * reach) visit(j);
      }
    }
  }
}

}  // namespace

void rebuild_pairs(const Grains& g, std::int32_t bulk_count, double lx, double skin, PairList& pairs) {
  const std::size_t n = g.size();
  if (n == 0) {
    pairs = PairList{};
    return;
  }
  for (std::size_t k = 0; k < n; ++k)
    if (!std::isfinite(g.x[k]) || !std::isfinite(g.y[k]) || !(std::abs(g.x[k]) < kMaxImagePeriods * lx))
      throw InstabilityError(fmt::format("{} {} has a position that is not finite or far outside the box (x = {}, y = {}): "
                                         "the integration became unstable",
                                         k < static_cast<std::size_t>(bulk_count) ? "grain" : "wall grain", k, g.x[k], g.y[k]));
  double rmax = 0;
  for (double r : g.radius) rmax = std::max(rmax, r);
  const CellGrid grid = make_grid(g, lx, 2 * rmax + skin);

  // Old list index, to carry history over.
  PairIndex old_index;
  old_index.build(pairs, n);

  // One cell search: each thread lists the neighbours of its own range of i (in order), then,
  // once the counts are summed, copies them to their places (the search ran twice, to count and
  // to fill, before session 14: docs/PERFORMANCE.md).
  struct Found {
    std::int64_t begin = 0, end = 0;  // the grains i whose neighbours j these are, in order
    std::vector<std::int32_t> j;
  };
  const int team = team_size();
  std::vector<Found> found(static_cast<std::size_t>(team));  // (a team OpenMP made smaller leaves some empty)
  std::vector<std::int64_t> count(n + 1, 0);
  const auto nn = static_cast<std::int64_t>(n);
  run_in_parallel([&](int t, int threads) {
    Found mine{nn * t / threads, nn * (t + 1) / threads, {}};  // (filled here: the vectors in `found` share cache lines)
    for (std::int64_t i = mine.begin; i < mine.end; ++i) {
      const std::size_t before = mine.j.size();
      for_each_neighbour(grid, g, bulk_count, lx, skin, static_cast<std::int32_t>(i),
                         [&](std::int32_t j) { mine.j.push_back(j); });
      count[i + 1] = static_cast<std::int64_t>(mine.j.size() - before);
    }
    found[static_cast<std::size_t>(t)] = std::move(mine);
  });
  for (std::size_t i = 0; i < n; ++i) count[i + 1] += count[i];
  const std::int64_t total = count[n];

  PairList next;
  next.i.resize(total);
  next.j.resize(total);
  next.xi.assign(total, 0.0);
  run_in_parallel([&](int t, int threads) {
    for (int u = t; u < team; u += threads) {  // each thread's list, wherever it ran
      const Found& list = found[static_cast<std::size_t>(u)];
      std::copy(list.j.begin(), list.j.end(), next.j.begin() + count[list.begin]);
      for (std::int64_t i = list.begin; i < list.end; ++i) {
        std::fill(next.i.begin() + count[i], next.i.begin() + count[i + 1], static_cast<std::int32_t>(i));
        std::sort(next.j.begin() + count[i], next.j.begin() + count[i + 1]);
        // Carry history: the old pairs of i are sorted by j, so merge.
        std::int64_t o = old_index.first_begin[i];
        const std::int64_t o_end = old_index.first_begin[i + 1];
        for (std::int64_t p = count[i]; p < count[i + 1] && o < o_end; ++p) {
          while (o < o_end && pairs.j[o] < next.j[p]) ++o;
          if (o < o_end && pairs.j[o] == next.j[p]) next.xi[p] = pairs.xi[o];
        }
      }
    }
  });
  // A pair that had history but is no longer within reach was open (xi = 0): nothing is lost.
  next.x_at_build.assign(g.x.begin(), g.x.end());
  next.y_at_build.assign(g.y.begin(), g.y.end());
  pairs = std::move(next);
}

void PairIndex::build(const PairList& pairs, std::size_t n) {
  const std::size_t m = pairs.size();
  first_begin.assign(n + 1, 0);
  second_begin.assign(n + 1, 0);
  for (std::size_t p = 0; p < m; ++p) {
    if (static_cast<std::size_t>(pairs.i[p]) >= n || static_cast<std::size_t>(pairs.j[p]) >= n)
      throw std::out_of_range("pair list refers to a particle that does not exist");
    if (p > 0 && pairs.i[p] < pairs.i[p - 1])  // first_begin's ranges are ranges of the list
      throw std::invalid_argument("pair list is not sorted by i");
    ++first_begin[pairs.i[p] + 1];
    ++second_begin[pairs.j[p] + 1];
  }
  for (std::size_t k = 0; k < n; ++k) {
    first_begin[k + 1] += first_begin[k];
    second_begin[k + 1] += second_begin[k];
  }
  second_pairs.resize(m);
  std::vector<std::int64_t> fill(second_begin.begin(), second_begin.end() - 1);
  for (std::size_t p = 0; p < m; ++p) second_pairs[fill[pairs.j[p]]++] = static_cast<std::int64_t>(p);
}

}  // namespace granflow
