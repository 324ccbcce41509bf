#pragma once
// Velocity Verlet for grains and walls. Velocity-dependent forces (contact damping, wall
// damping, the history spring) use the half-step velocity, as in LAMMPS.
#include <array>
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
  double ly = 0;                  // the walls' distance L_y at the step's end
  std::array<double, 2> wall_force_x{}, wall_force_y{};  // each wall's force from the bulk (Wall::force_x, force_y)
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
// in one parallel region where the list is not rebuilt. after_step(result) is called after each
// step, in order, on one thread: for step k while the other threads already run step k+1's forces
// (after the region for the last step, and for a step that rebuilt the list, which ends the
// region). So it must not read or write the particles, the pairs or the walls (the result carries
// the step's values), nor step the simulation or start parallel work (a nested region would get
// one thread). It returns false to stop: the steps then end after the one under way, so one more
// step than it asked for may run (and is passed to it). An exception from it ends the steps the
// same way, after which after_step is not called again, and reaches the caller. Returns the steps
// done.
std::int64_t advance_steps(SimState& s, const ContactLaw& law, ForceWorkspace& ws, double skin, std::int64_t steps,
                           const std::function<bool(const StepResult&)>& after_step);

}  // namespace granflow
