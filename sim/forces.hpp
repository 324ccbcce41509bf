#pragma once
// The force loop: the contact law over the pair list, then each particle sums its own
// contacts in a fixed order. No floating-point atomics, and every reduction runs over fixed
// chunks in a fixed order, so results are bitwise independent of the number of threads.
#include <vector>

#include "contact_law.hpp"
#include "neighbor_list.hpp"
#include "pair_kernel.hpp"
#include "phase_times.hpp"
#include "state.hpp"
#include "team_barrier.hpp"
#include "thread_balance.hpp"

namespace granflow {

// Where each pair's contact goes for the gather. Every particle has kSlots consecutive records
// (fx, fy, torque, 0: pair_kernel.hpp), one per pair it belongs to, in the order its sums run
// (those where it is i, then those where it is j, each in pair order); pairs past kSlots get
// overflow records, in the same order. The pair kernel writes each pair's two records in place,
// and each particle adds its own records, a whole record per 256-bit load, with no branch on its
// pair count: the slots past its count are masked to +0. Adding +0 changes no sum: in
// round-to-nearest (the engine never changes the rounding mode) a sum that starts at +0 is never
// -0, and x + 0 is x (nor does an open pair's -0).
//
// Large systems (ringed): the records live in one area per thread, and a particle whose pairs as j
// reach back at most `near_span` particles (most: grains are numbered along rows) has its slots at
// (k mod ring): a ring that stays in cache whatever N, where the records of all N particles
// (192 bytes each) went to memory and back every step (docs/PERFORMANCE.md, session 12). The
// ring is longer than the span of particles whose slots are written and not yet read at any
// moment of a thread's pass (build()). The others ("far": the walls' grains, a periodic row's
// seam) and the overflow have places of their own in every area. A thread adds a block's records
// itself as soon as its last pair has run if all its pairs are its own; of the other blocks, it
// copies the ring slots its own pairs wrote to `handed_over` (every particle's own places) once
// its last pair of them has run; after the barrier those blocks read each slot where the thread
// that ran its pair left it. Smaller systems (records under 6 MiB: ring = n): one area, every
// particle's places its own, as the ring cost more than it saved there.
struct PairGather {
  static constexpr int kSlots = 6;  // most particles have 5 or 6 listed pairs
  static constexpr std::int64_t kBlock = 64;  // particles per gather block
  std::size_t pair_count = 0;  // the size of the list it was built for
  std::int64_t near_span = 0;  // a particle is far if a pair reaches back more than this to it as j
  std::int64_t ring = 0;       // particles in an area's ring; n: no ring, one area
  bool ringed() const { return ring < static_cast<std::int64_t>(slot_base.size()); }
  std::int64_t overflow_at = 0;   // an area's first overflow record
  std::int64_t area_records = 0;  // records in an area (a multiple of 2: areas begin on a cache line)
  std::vector<std::int32_t> slot_base;  // per particle: its first slot's record in an area
  std::vector<unsigned char> far;       // per particle: 1 if its slots are its own in every area
  std::vector<std::int32_t> pair_count_of;  // per particle: its pairs (slots used, then overflow)
  // n + 1: particle k's overflow records are overflow_at + [overflow_begin[k], overflow_begin[k + 1]).
  std::vector<std::int32_t> overflow_begin;
  PairIndex index;  // the pair of each slot (slot_pair)
  // Per block (particles kBlock b ...): the pairs that write its records, which are also the only
  // pairs that read its particles' positions and velocities, all lie in [block_first_pair,
  // block_end_pair) (an empty block: INT64_MAX and 0). Built from first_begin's ranges, which
  // are ranges of the list because it is sorted by i.
  std::vector<std::int64_t> block_first_pair, block_end_pair;
  // kRecordDoubles per record; area t at area(t).
  CacheLineVector<double> areas, handed_over;
  double* area(int t) { return areas.data() + kRecordDoubles * area_records * t; }
  void ensure_areas(int threads);  // at least `threads` areas when ringed, one otherwise
  // The pair of particle k's record r (slots, then overflow: its sums' order).
  std::int64_t slot_pair(std::int64_t k, std::int64_t r) const {
    const std::int64_t as_i = index.first_begin[k + 1] - index.first_begin[k];
    return r < as_i ? index.first_begin[k] + r : index.second_pairs[index.second_begin[k] + r - as_i];
  }
  // Also gives each pair's record places for i and for j (attach_workspace keeps them only in
  // the pairs' blocks, where the pair kernel reads them). near_span 0: the least of 64, 128, ...
  // 1024 that leaves at most n / 8 particles far (no ring if none does), if the records exceed
  // 6 MiB; > 0: that span, whatever the size; < 0: no ring.
  void build(const PairList& pairs, std::size_t n, std::vector<std::int32_t>& record_i,
             std::vector<std::int32_t>& record_j, std::int64_t near_span = 0);
};

// Scratch and derived data of the force loop: everything here is recomputed from SimState
// (attach_workspace after a load or a rebuild), or (the threads' shares) changes no result, so a
// checkpoint does not need it.
struct ForceWorkspace {
  PairGather gather;                 // the records, from the pair list (where each pair writes them: pair_blocks)
  // Each pair's constants (pair_kernel.hpp): its particles, where its records go, g_n (from the
  // masses), R_i and R_j; 8 pairs a block.
  CacheLineVector<PairBlock> pair_blocks;
  CacheLineVector<double> inverse_mass, inverse_inertia;  // per particle (read in the threads' ranges)
  // Per-pair details, filled only when asked for (sampling steps).
  std::vector<double> pair_fn, pair_ft, pair_ut, pair_fx, pair_fy;
  std::vector<ContactState> pair_state;
  std::vector<double> chunk_dissipation_collisional, chunk_dissipation_sliding, chunk_spring_change;
  // The build of the pair kernel (pair_kernel.hpp): all give the same bits; the widest by default.
  PairKernelKind kernel = best_pair_kernel();
  // The gather's near span (PairGather::build), 0: its own choice. Tests set a small one, so that
  // small systems wrap their ring, or a negative one, for the one-area layout of a large system.
  std::int64_t near_span = 0;
  // Each thread's share of the force loop and the kick-drift (timing only, never a result).
  ThreadBalance balance;
  PhaseTimes phases;  // off unless `sim bench --phase-times` enables it
  TeamBarrier barrier;  // the step's barriers (step_barrier), reset for the team before its region
};

// A barrier of the step's parallel region: ws.barrier if it was reset for a team of this
// size, else OpenMP's (every thread of the team takes the same branch).
inline void step_barrier(ForceWorkspace& ws, int threads) {
  if (ws.barrier.threads() == threads) {
    ws.barrier.wait();
    return;
  }
#ifdef _OPENMP
#pragma omp barrier
#endif
}

// The thread of a team that drifts wall w, gathers its grains' forces and kicks it: the one that
// runs most or all of their pairs (the bottom wall's grains touch the first grains, the top's the
// last). Where other threads run some of them, the gather after the barrier reads those records
// where those threads left them: only the speed depends on it.
inline int wall_thread(int w, int threads) { return w == 0 ? 0 : threads - 1; }

// Re-derives the workspace from the state (after a load, a rebuild, or a change of masses).
void attach_workspace(const SimState& s, const ContactLaw& law, ForceWorkspace& ws);

// The pair kernel's view of the state and workspace (attach_workspace first).
PairKernelData pair_kernel_data(SimState& s, const ContactLaw& law, ForceWorkspace& ws);

struct ForceTotals {
  double dissipation_collisional = 0;  // power, all contacts
  double dissipation_sliding = 0;      // power, all contacts
  double sliding_spring_energy_change = 0;  // energy, all sliding contacts, this step
};

// One evaluation of the forces (compute_forces), in three parts, so that the integrator can run
// the parallel part inside its own parallel region: the constructor (one thread, none in the
// pass: sizes the workspace, updates the shares for a team of `threads`), run_in_team (every
// thread of the team; a step_barrier inside, so ws.barrier must be reset for the team before its
// region; each wall's grains and force totals on its wall_thread, which may use them at once),
// finish (one thread, after the team's pass: the dissipation sums, which the next evaluation's
// pairs overwrite). A pass serves the next evaluations too, with the same shares, as long as the
// pair list and the workspace stay as they were (the plain steps of advance_steps). So the pass's
// own cache lines stay unwritten from step to step, and the other threads read them from their
// own caches.
class alignas(64) ForcePass {  // (on lines of its own: read by every thread at every step)
 public:
  ForcePass(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time, int threads);
  void run_in_team(int t, int threads);
  ForceTotals finish();

 private:
  SimState& s_;
  ForceWorkspace& ws_;
  bool details_;
  double kick_time_;
  std::int64_t nchunks_ = 0;
  PairKernelData data_{};
  PairDetails pair_details_{};
};

// Evaluates every contact with the current positions and (half-step) velocities, updates the
// history springs, and sets grains.fx/fy/torque and each wall's force_x/force_y.
// kick_time > 0: also gives each bulk grain the velocity-Verlet half-kick of kick_time with its
// new force, in the same pass (the integrator's second half-kick; one parallel region less).
ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details,
                           double kick_time = 0.0);

}  // namespace granflow
