#pragma once
// Velocity Verlet for grains and walls. Velocity-dependent forces (contact damping, wall
// damping, the history spring) use the half-step velocity, as in LAMMPS.
#include <cstdint>
#include <functional>

#include "contact_law.hpp"
#include "forces.hpp"
#include "state.hpp"

namespace granflow {

struct StepResult {
  ForceTotals forces;          // dissipation powers of the contacts at this step
  double wall_damping_power = 0;  // sum over walls of eta v_y^2
  double external_power = 0;      // power of F_ext^y and of the x driving force on the walls
  bool rebuilt = false;
};

// Moves the wall grains with their walls (positions and velocities).
void place_wall_grains(SimState& s);
void place_wall_grains(SimState& s, int wall);  // one wall's grains

// Builds the pair list and evaluates forces for a freshly prepared state.
void initialize_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin);

// One time step. `details` asks for per-pair details (for sampling).
StepResult advance(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, bool details);

// Up to `steps` steps without details, as many calls of advance() would run them (the same bits),
// in one parallel region where the list is not rebuilt. after_step(result) is called after each,
// on one thread, while the others wait at a barrier (after the region, for a step that rebuilt
// the list, which ends the region); it returns false to stop. It runs inside the region: it must
// not step the simulation or start parallel work (a nested region would get one thread).
// Returns the steps done.
std::int64_t advance_steps(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, std::int64_t steps,
                           const std::function<bool(const StepResult&)>& after_step);

}  // namespace granflow
