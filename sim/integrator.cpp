#include "integrator.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <exception>

#include "periodic.hpp"

namespace granflow {

namespace {

constexpr std::int64_t kDriftAlign = 16;  // a thread's grains begin at a multiple (vector width; a cache line of image)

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

namespace {

// Thread t's part of the step before the forces: the first half-kick and drift of its share of the
// bulk grains with their skin check, and of the walls on the first and the last thread (they need
// nothing of the bulk's; each wall's grains are read by that thread's pairs). True if a particle
// of its part moved more than skin/2 (or is no longer a number).
bool drift_in_team(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, int t, int threads) {
  Grains& g = s.grains;
  const double dt = law.dt, half = 0.5 * dt;
  const double limit2 = 0.25 * skin * skin;  // rebuild once anything moved skin/2
  const double* x_at_build = s.pairs.x_at_build.data();
  const double* y_at_build = s.pairs.y_at_build.data();
  const auto started = std::chrono::steady_clock::now();
  const auto [begin, end] = ws.balance.range(t, threads, s.bulk_count, kDriftAlign);
  const int flags = kick_drift(g.x.data(), g.y.data(), g.vx.data(), g.vy.data(), g.w.data(), g.image.data(),
                               g.fx.data(), g.fy.data(), g.torque.data(), ws.inverse_mass.data(),
                               ws.inverse_inertia.data(), x_at_build, y_at_build, begin, end, dt, half, s.lx, limit2);
  bool moved = (flags & 1) != 0;
  if ((flags & 2) && finish_far_grains(g, s.pairs, begin, end, s.lx, limit2)) moved = true;
  for (int w = 0; w < 2; ++w)
    if (t == wall_thread(w, threads) && drift_wall(s, w, x_at_build, y_at_build, dt, half, limit2)) moved = true;
  const std::chrono::duration<double> busy = std::chrono::steady_clock::now() - started;
  ws.balance.record(t, busy.count());
  return moved;
}

// Every thread: its drift, then a barrier; true on every thread if any moved too far (the list is
// then rebuilt before the forces).
bool drift_then_meet(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, int t, int threads,
                     int& moved_too_far) {
  if (drift_in_team(s, law, ws, skin, t, threads)) {
#pragma omp atomic write
    moved_too_far = 1;
  }
  ws.phases.mark(t, StepPhase::kDrift);
  step_barrier(ws, threads);
  ws.phases.mark(t, StepPhase::kWaitAfterDrift);
  int rebuild = 0;
#pragma omp atomic read
  rebuild = moved_too_far;
  return rebuild != 0;  // (read after the barrier: the same on every thread)
}

// A wall's powers at this step (StepResult sums them over the walls in order), one cache line
// each: the walls are kicked on two threads at once.
struct alignas(64) WallPowers {
  double damping = 0;   // eta v_y^2
  double external = 0;  // of F_ext^y and of the x driving force
};
using StepWallPowers = std::array<WallPowers, 2>;

// After the forces: wall w's damping and powers with its half-step velocity, its second half-kick,
// and its grains' velocities (their places are the drift's: x_shift and y have not changed).
void kick_wall(SimState& s, int w, double half, WallPowers& powers) {
  Wall& wall = s.walls[w];
  wall.damping_force_y = -wall.damping * wall.vy;
  powers.damping = wall.damping * wall.vy * wall.vy;
  // The x driving force keeps the wall at vx against the bulk's force: F_drive = -force_x.
  powers.external = wall.force_ext_y * wall.vy - wall.force_x * wall.vx;
  wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
  Grains& g = s.grains;
  const std::int64_t first = s.first_wall_grain(w);
  std::fill(g.vx.begin() + first, g.vx.begin() + first + s.wall_count, wall.vx);
  std::fill(g.vy.begin() + first, g.vy.begin() + first + s.wall_count, wall.vy);
}

// Thread t of a team, after its part of the pass: the walls it drifts (wall_thread), kicked.
void kick_walls_in_team(SimState& s, const ContactLaw& law, int t, int threads, StepWallPowers& powers) {
  for (int w = 0; w < 2; ++w)
    if (t == wall_thread(w, threads)) kick_wall(s, w, 0.5 * law.dt, powers[w]);
}

// One thread, after every thread's drift and, if nothing moved too far, `pass` and the walls'
// kicks: else the pair list rebuilt, the forces and the kicks; then the step's totals and count.
StepResult finish_step(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details,
                       ForcePass& pass, bool moved_too_far, StepWallPowers& powers) {
  StepResult result;
  if (moved_too_far) {
    rebuild_pairs(s.grains, s.bulk_count, s.lx, skin, s.pairs);
    attach_workspace(s, law, ws);
    result.rebuilt = true;
    result.forces = compute_forces(s, law, ws, details, 0.5 * law.dt);
    kick_walls_in_team(s, law, 0, 1, powers);
  } else {
    result.forces = pass.finish();
  }
  for (const WallPowers& p : powers) {
    result.wall_damping_power += p.damping;
    result.external_power += p.external;
  }
  ++s.protocol.step;
  return result;
}

}  // namespace

StepResult advance(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details) {
  // One parallel region (a fork/join costs ~2 barriers): the drift, a barrier, then, if nothing
  // moved too far, the forces.
  const int threads_asked = team_size();
  ForcePass pass(s, law, ws, details, 0.5 * law.dt, threads_asked);  // with the bulk grains' second half-kick
  ws.barrier.reset(threads_asked);
  int moved_too_far = 0;
  StepWallPowers powers;
  run_in_parallel([&](int t, int threads) {
    if (drift_then_meet(s, law, ws, skin, t, threads, moved_too_far)) return;
    pass.run_in_team(t, threads);
    kick_walls_in_team(s, law, t, threads, powers);
  });
  return finish_step(s, law, ws, skin, details, pass, moved_too_far != 0, powers);
}

std::int64_t advance_steps(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, std::int64_t steps,
                           const std::function<bool(const StepResult&)>& after_step) {
  const int threads_asked = team_size();
  if (threads_asked == 1 || steps < 2) {
    std::int64_t done = 0;
    while (done < steps) {
      ++done;
      if (!after_step(advance(s, law, ws, skin, false))) break;
    }
    return done;
  }
  // One region for all the steps: thread 0 finishes each step and updates the shares for the next
  // one while the others wait at a barrier, which costs less than a region's end and a new one's
  // start (docs/PERFORMANCE.md, session 15). The same operations in the same order as advance().
  ForcePass pass(s, law, ws, false, 0.5 * law.dt, threads_asked);  // (one for all the steps: next_evaluation)
  ws.barrier.reset(threads_asked);
  std::int64_t done = 0;
  int moved_too_far = 0;
  bool stop = false;  // written by thread 0 before a barrier, read by all after it
  std::exception_ptr failure;
  StepWallPowers powers;
  run_in_parallel([&](int t, int threads) {
    for (;;) {
      ws.phases.start(t);
      if (drift_then_meet(s, law, ws, skin, t, threads, moved_too_far)) break;  // (the step ends after the region)
      pass.run_in_team(t, threads);
      kick_walls_in_team(s, law, t, threads, powers);
      ws.phases.mark(t, StepPhase::kAfterPairs);
      step_barrier(ws, threads);
      ws.phases.mark(t, StepPhase::kWaitAfterStep);
      if (t == 0) {
        try {  // (an exception must not leave the region)
          ++done;
          stop = !after_step(finish_step(s, law, ws, skin, false, pass, false, powers)) || done == steps;
          if (!stop) pass.next_evaluation(threads_asked);
        } catch (...) {
          failure = std::current_exception();
          stop = true;
        }
      }
      ws.phases.mark(t, StepPhase::kStepEnd);
      step_barrier(ws, threads);
      ws.phases.mark(t, StepPhase::kWaitForNextStep);
      if (stop) break;
    }
    ws.phases.stop(t);
  });
  if (failure) std::rethrow_exception(failure);
  if (moved_too_far) {
    ++done;
    after_step(finish_step(s, law, ws, skin, false, pass, true, powers));
  }
  return done;
}

}  // namespace granflow
