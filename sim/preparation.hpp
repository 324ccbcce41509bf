#pragma once
// Stage 0: two rough walls and a gas of non-overlapping grains at packing fraction 0.5,
// drawn from the seed. Deterministic for a given seed on every platform.
#include "parameters.hpp"
#include "state.hpp"

namespace granflow {

inline constexpr double kGasPackingFraction = 0.5;
inline constexpr double kWallRoughness = 0.05;  // amplitude of the wall grains' random y offsets, in D

// Wall grains per wall for N bulk grains: a multiple of 4 (equal numbers of each size), so that
// the domain is roughly square at phi ~ 0.8.
int wall_grain_count(int bulk_grains);

// The walls, the gas, their masses and the walls' imposed forces; stage kGas, step 0.
SimState prepare_gas(const Parameters& p);

}  // namespace granflow
