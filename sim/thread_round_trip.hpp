#pragma once
// How long a cache line takes to go from one of the engine's threads to another and back: two
// OpenMP threads hand a token to each other through one atomic.
//
// Why `sim bench` measures it: the two threads of a step share data at every barrier and at the
// edges of their ranges, and on the 2-core AMD EPYC VM of session 14 the round trip moved between
// 0.10 and 0.87 us within minutes (where the host placed the two vCPUs), and the 1 -> 2 thread
// speed-up with it, between 1.3x and 2.0x (docs/PERFORMANCE.md). Printed beside the timings, it
// tells which of those machines a figure was measured on.
#include <cstdint>

namespace granflow {

// The mean time of a round trip in ns, over `round_trips` of them or, once `most_seconds` have
// passed (looked at every 256), fewer. A thread that waits spins a while, then yields, so that it
// ends with more threads than cores too, if later. NaN if the region gets fewer than two threads
// (or the build has no OpenMP).
double thread_round_trip_ns(std::int64_t round_trips = 20000, double most_seconds = 0.05);

}  // namespace granflow
