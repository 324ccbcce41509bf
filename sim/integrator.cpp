#include "integrator.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <exception>

#include "periodic.hpp"

namespace granflow {

namespace {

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
  // The bulk grains of the thread's gather blocks (ForcePass::run_in_team): a grain is drifted by
  // the thread that kicked it at the step before, so that no barrier need part the two.
  const auto [k_begin, k_end] = ws.balance.range(t, threads, static_cast<std::int64_t>(g.size()), PairGather::kBlock);
  const std::int64_t begin = std::min<std::int64_t>(k_begin, s.bulk_count);
  const std::int64_t end = std::min<std::int64_t>(k_end, s.bulk_count);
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

// A wall's values at the end of a step (StepResult sums the powers over the walls in order), one
// cache line each: the walls are kicked on two threads at once. Its place is kept too: in a run of
// plain steps the step's result is made while the next step's drift moves the walls.
struct alignas(64) WallAtStepEnd {
  double damping = 0;   // eta v_y^2
  double external = 0;  // of F_ext^y and of the x driving force
  double y = 0;
  double force_x = 0, force_y = 0;  // from the bulk
};
using StepWalls = std::array<WallAtStepEnd, 2>;

// After the forces: wall w's damping and powers with its half-step velocity, its second half-kick,
// and its grains' velocities (their places are the drift's: x_shift and y have not changed).
void kick_wall(SimState& s, int w, double half, WallAtStepEnd& end) {
  Wall& wall = s.walls[w];
  wall.damping_force_y = -wall.damping * wall.vy;
  end.damping = wall.damping * wall.vy * wall.vy;
  // The x driving force keeps the wall at vx against the bulk's force: F_drive = -force_x.
  end.external = wall.force_ext_y * wall.vy - wall.force_x * wall.vx;
  end.y = wall.y;
  end.force_x = wall.force_x;
  end.force_y = wall.force_y;
  wall.vy += (wall.force_y + wall.force_ext_y + wall.damping_force_y) / wall.mass * half;
  Grains& g = s.grains;
  const std::int64_t first = s.first_wall_grain(w);
  std::fill(g.vx.begin() + first, g.vx.begin() + first + s.wall_count, wall.vx);
  std::fill(g.vy.begin() + first, g.vy.begin() + first + s.wall_count, wall.vy);
}

// Thread t of a team, after its part of the pass: the walls it drifts (wall_thread), kicked.
void kick_walls_in_team(SimState& s, const ContactLaw& law, int t, int threads, StepWalls& walls) {
  for (int w = 0; w < 2; ++w)
    if (t == wall_thread(w, threads)) kick_wall(s, w, 0.5 * law.dt, walls[w]);
}

constexpr double kStepEndCounted = 2e-6;  // s: at most this much of a step end counts as thread 0's work

// One thread: the step's result from its contacts' totals and its walls' values, and its count.
// Reads nothing of the state but its step count: in a region of plain steps the next step runs.
StepResult end_step(SimState& s, const ForceTotals& forces, const StepWalls& walls, bool rebuilt) {
  StepResult result;
  result.forces = forces;
  result.rebuilt = rebuilt;
  for (const WallAtStepEnd& w : walls) {
    result.wall_damping_power += w.damping;
    result.external_power += w.external;
  }
  result.ly = walls[1].y - walls[0].y;
  for (int w = 0; w < 2; ++w) {
    result.wall_force_x[w] = walls[w].force_x;
    result.wall_force_y[w] = walls[w].force_y;
  }
  ++s.protocol.step;
  return result;
}

// One thread, after every thread's drift found a grain that moved too far: the pair list rebuilt,
// the forces and the kicks, and the step's end.
StepResult rebuild_and_end_step(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details) {
  rebuild_pairs(s.grains, s.bulk_count, s.lx, skin, s.pairs);
  attach_workspace(s, law, ws);
  const ForceTotals forces = compute_forces(s, law, ws, details, 0.5 * law.dt);
  StepWalls walls;
  kick_walls_in_team(s, law, 0, 1, walls);
  return end_step(s, forces, walls, true);
}

}  // namespace

StepResult advance(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details) {
  // One parallel region (a fork/join costs ~2 barriers): the drift, a barrier, then, if nothing
  // moved too far, the forces.
  const int threads_asked = team_size();
  ForcePass pass(s, law, ws, details, 0.5 * law.dt, threads_asked);  // with the bulk grains' second half-kick
  ws.barrier.reset(threads_asked);
  int moved_too_far = 0;
  StepWalls walls;
  run_in_parallel([&](int t, int threads) {
    if (drift_then_meet(s, law, ws, skin, t, threads, moved_too_far)) return;
    pass.run_in_team(t, threads);
    kick_walls_in_team(s, law, t, threads, walls);
  });
  if (moved_too_far) return rebuild_and_end_step(s, law, ws, skin, details);
  return end_step(s, pass.finish(), walls, false);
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
  // One region for all the steps, two barriers a step: after the drift and after the pairs. No
  // barrier parts a step's kicks from the next step's drift: each thread drifts the grains it kicked
  // (drift_in_team), with shares fixed for the region (one pass). Thread 0 ends step k (its result,
  // after_step) after step k+1's drift barrier, while the others run their pairs: the contacts'
  // totals it takes after step k's pairs, before any thread writes them again, and the walls' values
  // are kept (WallAtStepEnd). So a stop asked for after step k comes after step k+1. The same
  // operations in the same order as advance() (docs/PERFORMANCE.md, session 18).
  ForcePass pass(s, law, ws, false, 0.5 * law.dt, threads_asked);
  ws.barrier.reset(threads_asked);
  std::int64_t done = 0;  // steps ended (thread 0)
  int moved_too_far = 0;
  bool stop = false;  // written by thread 0 between a step's two barriers, read by all after the second
  std::exception_ptr failure;
  StepWalls walls;
  ForceTotals totals;  // of the step whose pairs ran last (thread 0)
  bool pending = false;  // thread 0: a step whose forces are done and that is not yet ended
  const auto end_pending_step = [&](StepResult result) {  // thread 0
    pending = false;
    ++done;
    if (failure) return;  // (after a failure, no more after_step: the steps under way finish)
    try {  // (an exception must not leave the region)
      if (!after_step(result)) stop = true;
    } catch (...) {
      failure = std::current_exception();
      stop = true;
    }
  };
  run_in_parallel([&](int t, int threads) {
    std::int64_t ran = 0;  // steps whose pairs this thread ran
    for (;;) {
      ws.phases.start(t);
      const bool rebuild = drift_then_meet(s, law, ws, skin, t, threads, moved_too_far);
      if (t == 0 && pending) {
        const auto began = std::chrono::steady_clock::now();
        end_pending_step(end_step(s, totals, walls, false));
        // Counted as thread 0's work, so that its share shrinks by it; at most kStepEndCounted, so
        // that a step end that writes a file (the run's status: milliseconds) moves no share.
        const std::chrono::duration<double> took = std::chrono::steady_clock::now() - began;
        ws.balance.record(0, std::min(took.count(), kStepEndCounted));
      }
      ws.phases.mark(t, StepPhase::kStepEnd);
      if (rebuild) break;  // (this step ends after the region)
      pass.run_in_team(t, threads);
      kick_walls_in_team(s, law, t, threads, walls);
      if (t == 0) {
        totals = pass.finish();
        pending = true;
      }
      ws.phases.mark(t, StepPhase::kAfterPairs);
      if (stop || ++ran == steps) break;
    }
    ws.phases.stop(t);
  });
  if (pending) end_pending_step(end_step(s, totals, walls, false));
  if (moved_too_far) end_pending_step(rebuild_and_end_step(s, law, ws, skin, false));
  if (failure) std::rethrow_exception(failure);
  return done;
}

}  // namespace granflow
