#pragma once
// The force loop: the contact law over the pair list, then each particle sums its own
// contacts in a fixed order. No floating-point atomics, and every reduction runs over fixed
// chunks in a fixed order, so results are bitwise independent of the number of threads.
#include <vector>

#include <boost/align/aligned_allocator.hpp>

#include "contact_law.hpp"
#include "neighbor_list.hpp"
#include "pair_kernel.hpp"
#include "state.hpp"
#include "thread_balance.hpp"

namespace granflow {

// Where each pair's contact goes for the gather: every particle owns kSlots consecutive records
// (fx, fy, torque, 0: pair_kernel.hpp), one per pair it belongs to, in the order its sums run
// (those where it is i, then those where it is j, each in pair order); pairs past kSlots get
// records in an overflow region after all the slots, in the same order. The pair kernel writes
// each pair's two records in place (no entry list to follow back), and each particle adds its own
// records, a whole record per 256-bit load, with no branch on its pair count: unused slots stay
// zero. Adding them changes no sum: in round-to-nearest (the engine never changes the rounding
// mode) a sum that starts at +0 is never -0, and x + 0 is x (nor does an open pair's -0).
struct PairGather {
  static constexpr int kSlots = 6;  // most particles have 5 or 6 listed pairs
  std::size_t pair_count = 0;  // the size of the list it was built for
  // n + 1: particle k's overflow records are kSlots n + [overflow_begin[k], overflow_begin[k + 1]).
  std::vector<std::int32_t> overflow_begin;
  // kRecordDoubles per record: kSlots n slot records (particle k's at kSlots k), then the overflow.
  // Aligned to a cache line, so that no record straddles two.
  std::vector<double, boost::alignment::aligned_allocator<double, 64>> records;
  // The force pass gathers kBlock particles at a time. Per block (particles kBlock b ...): the
  // pairs that write its records, which are also the only pairs that read its particles'
  // positions and velocities, all lie in [block_first_pair, block_end_pair) (an empty block:
  // INT64_MAX and 0; ForcePass::run_in_team). Built from first_begin's ranges, which are ranges
  // of the list because it is sorted by i.
  static constexpr std::int64_t kBlock = 64;
  std::vector<std::int64_t> block_first_pair, block_end_pair;
  // Also gives each pair's record places for i and for j (attach_workspace keeps them only in
  // the pairs' blocks, where the pair kernel reads them).
  void build(const PairList& pairs, std::size_t n, std::vector<std::int32_t>& record_i,
             std::vector<std::int32_t>& record_j);
};

// Scratch and derived data of the force loop: everything here is recomputed from SimState
// (attach_workspace after a load or a rebuild), or (the threads' shares) changes no result, so a
// checkpoint does not need it.
struct ForceWorkspace {
  PairGather gather;                 // the records, from the pair list (where each pair writes them: pair_blocks)
  // Each pair's constants (pair_kernel.hpp): its particles, where its records go, g_n (from the
  // masses), R_i and R_j; 8 pairs a block.
  std::vector<PairBlock, boost::alignment::aligned_allocator<PairBlock, 64>> pair_blocks;
  std::vector<double> inverse_mass, inverse_inertia;  // per particle
  // Per-pair details, filled only when asked for (sampling steps).
  std::vector<double> pair_fn, pair_ft, pair_ut, pair_fx, pair_fy;
  std::vector<ContactState> pair_state;
  std::vector<double> chunk_dissipation_collisional, chunk_dissipation_sliding, chunk_spring_change;
  // The build of the pair kernel (pair_kernel.hpp): all give the same bits; the widest by default.
  PairKernelKind kernel = best_pair_kernel();
  // Each thread's share of the force loop and the kick-drift (timing only, never a result).
  ThreadBalance balance;
};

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
// the parallel part inside its own parallel region (one fork/join per step instead of two):
// the constructor (one thread: sizes the workspace, updates the thread shares), run_in_team (every
// thread of a parallel region; a barrier inside), finish (one thread, after the region).
class ForcePass {
 public:
  ForcePass(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time);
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
