#pragma once
// `sim bench`: times steady shear on the benchmark case (mu_p = 0.3, I = 1e-2, Delta = 10^-3.8).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "parameters.hpp"
#include "phase_times.hpp"
#include "state.hpp"

namespace granflow {

struct BenchOptions {
  int grains = 3700;
  std::int64_t steps = 2000;
  int threads = 0;               // 0 = OpenMP default
  double prepare_strain = 0.05;  // shear strain applied after compaction, before timing
  // P / k_n: the benchmark case's 10^-3.8, the default of Parameters. A larger one compacts in
  // far fewer steps (the tests).
  double delta = Parameters{}.delta;
  std::uint64_t seed = 1;
  int tile = 1;  // copies of the prepared system side by side in x (for large N without a long preparation)
  // Non-empty: time `steps` without output and `steps` writing frames and samples into a run
  // store in this (new) directory, then sealing and checkpointing it, alternately `rounds` times.
  std::string storage_dir;
  bool compress_trajectory = false;  // with storage_dir: deflate the segments (as `sim run --compress-trajectory 1`)
  int rounds = 2;  // with storage_dir or alternate_threads
  // Non-empty: `rounds` rounds, each timing `steps` with each of these thread counts in turn, on
  // the same prepared system: a host whose speed drifts then slows every count alike.
  std::vector<int> alternate_threads;
  // Non-empty: these numbers of copies of the prepared system (tile_state), all built once, then
  // `rounds` rounds, each timing every size in turn over the same number of particle-steps (the
  // largest `steps` steps, a size of K copies steps * Kmax / K): the cost in N from timings a few
  // seconds apart, so that a drift of the host's speed slows every size alike.
  std::vector<int> alternate_tiles;
  // Also time each thread's phases of the steps that run in one parallel region (phase_times.hpp).
  bool phase_times = false;
};

// One round of the output benchmark (BenchOptions::storage_dir): `steps` without output and
// `steps` with it, timed one right after the other (odd rounds with output first, so that neither
// kind always runs first).
struct StorageRound {
  double seconds_without = 0, seconds_with = 0;
  // The time the engine waited inside the store's calls in the round with output (staging frames
  // and samples, sealing, the checkpoint, trajectory.h5); of which the final seal, checkpoint and
  // trajectory.h5. Steadier than the wall clock, but only the direct cost: the wall clock also
  // counts what writing to the device takes from the engine (on the VM measured, not CPU time in
  // the guest: the same bytes to a tmpfs cost far less; docs/PERFORMANCE.md, storage, session 11).
  double seconds_in_storage = 0, seconds_in_checkpoint = 0;
  double overhead_percent() const { return 100.0 * (seconds_with - seconds_without) / seconds_without; }
  double blocking_percent() const { return 100.0 * seconds_in_storage / seconds_without; }
};

// One thread count's rounds in an alternation (BenchOptions::alternate_threads).
struct ThreadRounds {
  int threads = 0;
  std::vector<double> ns_per_particle_step;  // one per round, in order
};

// One size's rounds in an alternation of sizes (BenchOptions::alternate_tiles).
struct SizeRounds {
  int tiles = 1;
  std::int64_t particles = 0;  // bulk + wall grains
  std::int64_t steps = 0;      // timed steps per round
  double bytes_per_particle = 0;
  std::vector<double> ns_per_particle_step;  // one per round, in order
};

struct BenchResult {
  double ns_per_particle_step = 0;
  int threads = 0;
  std::int64_t particles = 0;  // bulk + wall grains
  double seconds = 0;
  double bytes_per_particle = 0;
  std::string pair_kernel;  // the build of the pair kernel that ran (pair_kernel.hpp)
  // With storage_dir: every round in order, and the frames one output round writes.
  std::vector<StorageRound> storage_rounds;
  std::int64_t frames_per_round = 0;
  double segment_bytes_per_round = 0;  // the sealed segments' files, over the rounds
  std::vector<ThreadRounds> alternation;  // with alternate_threads, in its order
  // With alternate_threads: the threads' round trip (thread_round_trip.hpp) before each round, ns.
  std::vector<double> round_trip_ns;
  std::vector<SizeRounds> sizes;          // with alternate_tiles, in its order
  // With phase_times: each thread's seconds per step in each phase ([thread][phase]), over the
  // timed steps that ran whole in one region (region_steps of `steps`; the others sample, or
  // rebuild the list and end outside it).
  std::vector<std::array<double, kStepPhases>> phase_seconds_per_step;
  std::int64_t region_steps = 0, steps = 0;
};

// K copies of a state side by side in x: K N bulk grains, K Nw grains per wall, period K L_x;
// wall masses, damping and imposed forces scale with K. The pair list is rebuilt (no history).
SimState tile_state(const SimState& s, int copies);

BenchResult run_bench(const BenchOptions& o);

// The alternation's report, one line per thread count (fastest and median round, every round)
// and, for each count after the first, its speed-up over the first: of the fastest rounds, and
// the median over rounds of the ratio within each round (the two timed a few seconds apart);
// then, if measured, the threads' round trip before each round and its median.
std::string alternation_report(const BenchResult& r);

// The alternation of sizes' report: one line per size (its particles, memory, fastest and median
// round, every round), then the spread of the cost in N, the slowest size's time over the fastest
// size's: of the sizes' fastest rounds, and the median over rounds of the spread within each round.
std::string size_report(const BenchResult& r);

// With phase_times: how many of the timed steps ran whole in one region, and the mean time of all
// timed steps; then per thread its microseconds per region step in each phase, and their sum.
std::string phase_report(const BenchResult& r);

// The output benchmark's report: the fastest round of each kind and the least time in the store
// (as a share of the fastest round without output); the medians over rounds of the paired shares
// (each round's two halves timed seconds apart, so a drift of the host's speed cancels); and
// every round.
std::string storage_report(const BenchResult& r);

}  // namespace granflow
