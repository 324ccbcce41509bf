#pragma once
// The force loop: the contact law over the pair list, then each particle sums its own
// contacts in a fixed order. No floating-point atomics, and every reduction runs over fixed
// chunks in a fixed order, so results are bitwise independent of the number of threads.
#include <vector>

#include "contact_law.hpp"
#include "neighbor_list.hpp"
#include "state.hpp"

namespace granflow {

struct ForceWorkspace {
  PairIndex index;  // must be rebuilt (index.build) whenever the pair list changes
  std::vector<double> pair_fx, pair_fy, pair_torque_i, pair_torque_j;
  // Per-pair details, filled only when asked for (sampling steps).
  std::vector<double> pair_fn, pair_ft, pair_ut;
  std::vector<ContactState> pair_state;
  std::vector<double> chunk_dissipation_collisional, chunk_dissipation_sliding, chunk_spring_change;
};

struct ForceTotals {
  double dissipation_collisional = 0;  // power, all contacts
  double dissipation_sliding = 0;      // power, all contacts
  double sliding_spring_energy_change = 0;  // energy, all sliding contacts, this step
};

// Evaluates every contact with the current positions and (half-step) velocities, updates the
// history springs, and sets grains.fx/fy/torque and each wall's force_x/force_y.
ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details);

}  // namespace granflow
