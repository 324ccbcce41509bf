#include "integrator.hpp"

#include <algorithm>
#include <chrono>

#include "periodic.hpp"

namespace granflow {

namespace {

constexpr std::int64_t kDriftAlign = 8;  // a thread's grains begin at a multiple (vector width)

// The bulk grains' first half-kick and drift over [begin, end), and the skin check. Branch-free,
// so that each clone (one per instruction set, chosen when the program loads) is vectorised; the
// same IEEE operations per grain in every clone (no FMA contraction: -ffp-contract=off).
// Returns bit 0: a grain moved more than sqrt(limit2) since the list build; bit 1: a grain is
// outside [0, lx) after one wrap (more than a period in one step, or not a number), for which
// the caller finishes the wrap and the skin check (finish_far_grains).
[[gnu::target_clones("avx512f", "avx2", "default")]] int kick_drift(
    double* __restrict x, double* __restrict y, double* __restrict vx, double* __restrict vy, double* __restrict w,
    std::int32_t* __restrict image, const double* __restrict fx, const double* __restrict fy,
    const double* __restrict torque, const double* __restrict inv_m, const double* __restrict inv_inertia,
    const double* __restrict x_at_build, const double* __restrict y_at_build, std::int64_t begin, std::int64_t end,
    double dt, double half, double lx, double limit2) {
  int flags = 0;
  for (std::int64_t k = begin; k < end; ++k) {
    vx[k] += fx[k] * inv_m[k] * half;
    vy[k] += fy[k] * inv_m[k] * half;
    w[k] += torque[k] * inv_inertia[k] * half;
    double xk = x[k] + vx[k] * dt;
    wrap_x_once(xk, image[k], lx);
    x[k] = xk;
    y[k] += vy[k] * dt;
    const int inside = static_cast<int>(xk >= 0) & static_cast<int>(xk < lx);  // (no && : no branch)
    const double dx = minimum_image(xk - x_at_build[k], lx), dy = y[k] - y_at_build[k];
    const int moved = static_cast<int>(!(dx * dx + dy * dy <= limit2));
    flags |= (moved & inside) | ((1 - inside) << 1);
  }
  return flags;
}

// The grains that kick_drift left outside [0, lx): the rest of wrap_x, then their skin check.
bool finish_far_grains(Grains& g, const PairList& pairs, std::int64_t begin, std::int64_t end, double lx,
                       double limit2) {
  bool moved = false;
  for (std::int64_t k = begin; k < end; ++k) {
    if (g.x[k] >= 0 && g.x[k] < lx) continue;
    wrap_x_far(g.x[k], g.image[k], lx);
    const double dx = minimum_image(g.x[k] - pairs.x_at_build[k], lx), dy = g.y[k] - pairs.y_at_build[k];
    if (!(dx * dx + dy * dy <= limit2)) moved = true;  // NaN too: the rebuild reports it
  }
  return moved;
}

// Wall w's first half-kick and drift (y under the bulk's force, the imposed force and damping;
// x at the imposed velocity), its grains placed, and their skin check: true if one moved too far.
// One wall per thread where there are two (each wall's grains are read by the pairs of the
// thread whose bulk grains are beside it: the bottom wall's by the first, the top's by the last).
bool drift_wall(SimState& s, int w, const double* x_at_build, const double* y_at_build, double dt, double half,
                double limit2) {
  Wall& wall = s.walls[w];
  wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
  wall.y += wall.vy * dt;
  wall.x_shift += wall.vx * dt;
  std::int32_t image = 0;
  wrap_x(wall.x_shift, image, s.lx);
  place_wall_grains(s, w);
  const Grains& g = s.grains;
  const std::int64_t first = s.first_wall_grain(w);
  for (std::int64_t k = first; k < first + s.wall_count; ++k) {
    const double dx = minimum_image(g.x[k] - x_at_build[k], s.lx), dy = g.y[k] - y_at_build[k];
    if (!(dx * dx + dy * dy <= limit2)) return true;
  }
  return false;
}

}  // namespace

void place_wall_grains(SimState& s, int w) {
  Grains& g = s.grains;
  const Wall& wall = s.walls[w];
  const std::int64_t first = s.first_wall_grain(w);
  for (std::int64_t q = 0; q < s.wall_count; ++q) {
    const std::size_t k = static_cast<std::size_t>(first + q);
    const std::size_t o = static_cast<std::size_t>(w * s.wall_count + q);
    double x = s.wall_dx[o] + wall.x_shift;
    std::int32_t image = 0;
    wrap_x(x, image, s.lx);
    g.x[k] = x;
    g.y[k] = wall.y + s.wall_dy[o];
    g.vx[k] = wall.vx;
    g.vy[k] = wall.vy;
    g.w[k] = 0.0;
  }
}

void place_wall_grains(SimState& s) {
  for (int w = 0; w < 2; ++w) place_wall_grains(s, w);
}

void initialize_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin) {
  place_wall_grains(s);
  rebuild_pairs(s.grains, s.bulk_count, s.lx, skin, s.pairs);
  attach_workspace(s, law, ws);
  compute_forces(s, law, ws, false);
  for (Wall& wall : s.walls) wall.damping_force_y = -wall.damping * wall.vy;
}

StepResult advance(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details) {
  Grains& g = s.grains;
  const double dt = law.dt, half = 0.5 * dt;
  const std::int64_t nb = s.bulk_count;
  const double lx = s.lx;
  const double limit2 = 0.25 * skin * skin;  // rebuild once anything moved skin/2
  const double* inv_m = ws.inverse_mass.data();
  const double* inv_inertia = ws.inverse_inertia.data();
  const double* x_at_build = s.pairs.x_at_build.data();
  const double* y_at_build = s.pairs.y_at_build.data();
  StepResult result;

  // One parallel region per step in the common case (a fork/join costs ~2 barriers): the bulk
  // grains' first half-kick and drift with the skin check, and the walls' on the first and the
  // last thread (they need nothing of the bulk's); after a barrier, if nothing moved too far,
  // the forces.
  ForcePass pass(s, law, ws, details, half);  // the forces' set-up, with the bulk grains' second half-kick
  int moved_too_far = 0;
  run_in_parallel([&](int t, int threads) {
    const auto started = std::chrono::steady_clock::now();
    const auto [begin, end] = ws.balance.range(t, threads, nb, kDriftAlign);
    const int flags = kick_drift(g.x.data(), g.y.data(), g.vx.data(), g.vy.data(), g.w.data(), g.image.data(),
                                 g.fx.data(), g.fy.data(), g.torque.data(), inv_m, inv_inertia, x_at_build, y_at_build,
                                 begin, end, dt, half, lx, limit2);
    bool moved = (flags & 1) != 0;
    if ((flags & 2) && finish_far_grains(g, s.pairs, begin, end, lx, limit2)) moved = true;
    if (t == 0 && drift_wall(s, 0, x_at_build, y_at_build, dt, half, limit2)) moved = true;
    if (t == threads - 1 && drift_wall(s, 1, x_at_build, y_at_build, dt, half, limit2)) moved = true;
    const std::chrono::duration<double> busy = std::chrono::steady_clock::now() - started;
    ws.balance.record(t, busy.count());
    if (moved) {
#pragma omp atomic write
      moved_too_far = 1;
    }
    step_barrier(ws, threads);
    int rebuild = 0;
#pragma omp atomic read
    rebuild = moved_too_far;
    if (!rebuild) pass.run_in_team(t, threads);  // the same branch in every thread: read after the barrier
  });

  if (moved_too_far) {
    rebuild_pairs(g, s.bulk_count, lx, skin, s.pairs);
    attach_workspace(s, law, ws);
    result.rebuilt = true;
    result.forces = compute_forces(s, law, ws, details, half);
  } else {
    result.forces = pass.finish();
  }

  for (Wall& wall : s.walls) {
    wall.damping_force_y = -wall.damping * wall.vy;
    result.wall_damping_power += wall.damping * wall.vy * wall.vy;
    // The x driving force keeps the wall at vx against the bulk's force: F_drive = -force_x.
    result.external_power += wall.force_ext_y * wall.vy - wall.force_x * wall.vx;
  }

  // Second half-kick of the walls (the bulk grains had theirs in compute_forces), and their grains'
  // velocities (their places are the drift's: x_shift and y have not changed since).
  for (Wall& wall : s.walls) wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
  for (int w = 0; w < 2; ++w) {
    const std::int64_t first = s.first_wall_grain(w);
    std::fill(g.vx.begin() + first, g.vx.begin() + first + s.wall_count, s.walls[w].vx);
    std::fill(g.vy.begin() + first, g.vy.begin() + first + s.wall_count, s.walls[w].vy);
  }
  ++s.protocol.step;
  return result;
}

}  // namespace granflow
