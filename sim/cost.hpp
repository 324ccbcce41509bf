#pragma once
// What one run of the protocol will cost, known before it starts: its steps (the shear stages'
// exactly, the compaction's estimated), its frames and the bytes of its trajectory. `sim run`
// says it at the start, and `sim campaign` plans with it.
#include <cstdint>
#include <string>
#include <vector>

#include "parameters.hpp"
#include "state.hpp"

namespace granflow {

struct Cost {
  std::int64_t particles = 0;          // bulk + wall grains
  std::int64_t compaction_steps = 0;   // estimate (see cost.cpp)
  std::int64_t shear_steps = 0;        // pre-strain + production, exact up to rounding
  std::int64_t frames = 0;             // production frames (at multiples of the frame interval)
  double trajectory_bytes = 0;         // frames and samples, uncompressed, in one segment (cost.cpp)
  std::int64_t steps() const { return compaction_steps + shear_steps; }
  double particle_steps() const { return static_cast<double>(particles) * static_cast<double>(steps()); }
  // On disk: deflate roughly halves the frames (PERFORMANCE.md, storage, session 13).
  double stored_bytes(bool compressed) const { return compressed ? 0.5 * trajectory_bytes : trajectory_bytes; }
};
Cost estimate_cost(const Parameters& p);
// What is left of a run in state `s` (a checkpoint's), after its production was set: exact in
// shear, the whole estimate while it still compacts.
Cost remaining_cost(const Parameters& p, const SimState& s);

// "740 kB", "1.4 GB", "3.1 PB": decimal units, as disks are sold.
std::string format_bytes(double bytes);

// The warnings a run of this cost deserves before it starts, each a sentence: a trajectory larger
// than the `available_bytes` of its file system, a run beyond a week on `threads` cores.
std::vector<std::string> cost_warnings(const Cost& c, double available_bytes, bool compressed, int threads = 1);

}  // namespace granflow
