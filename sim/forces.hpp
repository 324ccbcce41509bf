#pragma once
// The force loop: the contact law over the pair list, then each particle sums its own
// contacts in a fixed order. No floating-point atomics, and every reduction runs over fixed
// chunks in a fixed order, so results are bitwise independent of the number of threads.
#include <vector>

#include "contact_law.hpp"
#include "neighbor_list.hpp"
#include "pair_kernel.hpp"
#include "state.hpp"
#include "thread_balance.hpp"

namespace granflow {

// Per particle, its pairs in the order its sums run (those where it is i, then those where it
// is j, each in pair order), as entries 2 p + role (role 1: it is j), in kSlots fixed slots
// padded with the zero record (entry 2 m + 1, pair_force[m] = 0), so that the gather has no
// branch on a particle's pair count; pairs past kSlots go to an overflow list. Adding the zero
// record changes no sum: in round-to-nearest (the engine never changes the rounding mode) a sum
// that starts at +0 is never -0, and x + 0 is x.
struct PairGather {
  static constexpr int kSlots = 6;  // most particles have 5 or 6 listed pairs
  std::vector<std::int32_t> slots;           // kSlots * n, slot-major: slot s of particle k at s n + k
  std::vector<std::int32_t> overflow_begin;  // n + 1
  std::vector<std::int32_t> overflow;
  void build(const PairList& pairs, std::size_t n);
};

// Scratch and derived data of the force loop: everything here is recomputed from SimState
// (attach_workspace after a load or a rebuild), or (the threads' shares) changes no result, so a
// checkpoint does not need it.
struct ForceWorkspace {
  PairGather gather;                 // per-particle pair lists, from the pair list
  std::vector<double> pair_damping;  // g_n of each pair, from the masses
  std::vector<double> pair_radius_i, pair_radius_j;  // R_i and R_j of each pair
  std::vector<double> inverse_mass, inverse_inertia;  // per particle
  std::vector<PairForce> pair_force;  // m + 1: the last is the zero record of PairGather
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

// The pair kernel's view of the state and workspace (ws.pair_force sized for the pairs first).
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
