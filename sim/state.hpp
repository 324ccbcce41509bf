#pragma once
// SimState: everything a restart needs, in one place, written and read as a whole.
// Grains are referred to by index, which is also their id: grains are never reordered, so the
// contact history keyed by (i, j) stays valid across neighbour-list rebuilds and restarts.
//
// Particle layout: bulk grains [0, N), bottom-wall grains [N, N + Nw), top-wall grains
// [N + Nw, N + 2 Nw). Wall grains move rigidly with their wall and never rotate.
#include <array>
#include <cstdint>
#include <vector>

#include <boost/align/aligned_allocator.hpp>

namespace granflow {

enum class Stage : int { kGas = 0, kCompaction = 1, kPreStrain = 2, kProduction = 3, kFinished = 4 };
const char* stage_name(Stage s);

// An array that begins on a cache line. The threads write contiguous ranges of the particle and
// pair arrays, whose bounds are multiples of 16 items or more (a line of int32): on arrays that
// begin on a cache line, no line then holds two threads' items, so none goes back and forth
// between their cores at every step (docs/PERFORMANCE.md, session 16). The walls' grains are the
// exception: the bottom wall's (thread 0's) begin at N, the top wall's (the last thread's) at
// N + Nw, and the line at each of these that is not a multiple of 8 holds two threads' grains.
template <class T>
using CacheLineVector = std::vector<T, boost::alignment::aligned_allocator<T, 64>>;

// Structure of arrays over all particles (bulk and wall grains).
struct Grains {
  CacheLineVector<double> x, y;      // positions; x wrapped into [0, Lx)
  CacheLineVector<double> vx, vy;    // velocities (full step, after the second half-kick)
  CacheLineVector<double> w;         // angular velocity (0 for wall grains)
  CacheLineVector<double> fx, fy;    // contact force from the last evaluation
  CacheLineVector<double> torque;    // contact torque from the last evaluation
  CacheLineVector<double> radius;
  CacheLineVector<double> mass;      // grain mass; for wall grains the whole wall's mass M (used in m_eff)
  CacheLineVector<std::int32_t> image;  // periodic image count in x (unwrapped x = x + image Lx)
  std::size_t size() const { return x.size(); }
  void resize(std::size_t n);
};

struct alignas(64) Wall {  // (cache lines of its own: the two walls move on two threads at once)
  double y = 0;           // position of the wall line (mean y of its grains' centres)
  double vy = 0;          // vertical velocity (full step)
  double x_shift = 0;     // rigid x displacement, wrapped into [0, Lx)
  double vx = 0;          // imposed x velocity: +V_w (top), -V_w (bottom), 0 during compaction
  double force_x = 0;     // x and y force of the bulk on the wall, from the last evaluation
  double force_y = 0;
  double force_ext_y = 0;  // imposed: -P Lx (top), +P Lx (bottom)
  double damping = 0;      // eta in M r'' + eta r' = F_bulk + F_ext
  double damping_force_y = 0;  // -eta v_y at the half step of the last evaluation
  double mass = 0;         // M
};

// The Verlet pair list with the tangential history of every pair, sorted by (i, j), i < j.
struct PairList {
  CacheLineVector<std::int32_t> i, j;
  CacheLineVector<double> xi;                   // history spring along t
  CacheLineVector<double> x_at_build, y_at_build;  // particle positions when the list was built
  std::size_t size() const { return i.size(); }
};

// Sums over the steps of the current sampling interval (powers and forces, times one step).
struct IntervalSums {
  std::int64_t steps = 0;
  double shear_force = 0;       // (F_bot^x - F_top^x)/2: the bulk's drag on the walls
  double normal_force = 0;      // (F_top^y - F_bot^y)/2
  double dissipation_collisional = 0;
  double dissipation_sliding = 0;
  double wall_damping = 0;      // sum of eta v_y^2 over both walls
  double sliding_spring_change = 0;  // history-spring energy stored in sliding steps (energy)
  double external_work_rate = 0;  // power of F_ext and of the x driving force on the walls
};

// Running totals since the start of the run (energy bookkeeping), integrated with dt.
struct EnergyTotals {
  double external_work = 0;
  double dissipated_collisional = 0;
  double dissipated_sliding = 0;
  double dissipated_wall = 0;
  double sliding_spring_change = 0;  // sum of the history springs' energy changes in sliding steps
};

struct Protocol {
  Stage stage = Stage::kGas;
  std::int64_t step = 0;              // never reset
  std::int64_t stage_start_step = 0;
  std::int64_t shear_start_step = -1;  // the step at which shear began
  std::int64_t production_start_step = -1;  // the step at which production began
  double shear_rate = 0;        // nominal gdot = 2 V_w / Ly0
  double wall_speed = 0;        // V_w
  double ly_compacted = 0;      // Ly0, from which V_w was set
  std::int64_t pre_strain_steps = 0;
  std::int64_t production_steps = 0;
  std::int64_t sample_interval = 0;  // steps between samples
  std::int64_t frame_interval = 0;   // steps between velocity frames
  int profile_bins = 0;
  // Compaction: windowed means of Ly to decide when it is steady.
  std::int64_t window_steps = 0;
  std::int64_t window_count = 0;
  double window_ly_sum = 0;
  std::vector<double> window_ly_means;
  bool compaction_capped = false;  // compaction hit its maximum length before L_y was steady
};

struct SimState {
  std::int32_t bulk_count = 0;  // N
  std::int32_t wall_count = 0;  // Nw grains per wall
  double lx = 0;                // period in x
  std::vector<double> wall_dx, wall_dy;  // each wall grain's offset from its wall (x: at x_shift = 0)
  Grains grains;
  std::array<Wall, 2> walls;    // 0 bottom, 1 top
  PairList pairs;
  Protocol protocol;
  IntervalSums interval;
  EnergyTotals energy;
  std::uint64_t seed = 0;       // the preparation is the only use of randomness

  std::size_t particle_count() const { return grains.size(); }
  bool is_wall_grain(std::size_t k) const { return k >= static_cast<std::size_t>(bulk_count); }
  int wall_of(std::size_t k) const { return k < static_cast<std::size_t>(bulk_count + wall_count) ? 0 : 1; }
  // Wall w's grains are particles [first_wall_grain(w), first_wall_grain(w) + wall_count).
  std::int64_t first_wall_grain(int w) const { return bulk_count + static_cast<std::int64_t>(w) * wall_count; }
  double ly() const { return walls[1].y - walls[0].y; }
};

}  // namespace granflow
