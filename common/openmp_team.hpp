#pragma once
// Where the calling thread is in its OpenMP team, with the answers of a one-thread team when the
// build has no OpenMP (GRANFLOW_OPENMP off).
#include <utility>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace granflow {

// Inside a parallel region: this thread's number and the team's size (0 and 1 without OpenMP).
inline std::pair<int, int> team_position() {
#ifdef _OPENMP
  return {omp_get_thread_num(), omp_get_num_threads()};
#else
  return {0, 1};
#endif
}

// The size of the next parallel region's team.
inline int team_size() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

// Asks for teams of `threads` threads from now on (--threads). False where they will have fewer:
// a build without OpenMP runs everything on one thread.
inline bool set_team_size([[maybe_unused]] int threads) {
#ifdef _OPENMP
  omp_set_num_threads(threads);
#endif
  return team_size() == threads;
}

// Runs body(t, threads) on every thread of a new parallel region (team_size() threads asked for;
// `threads` is the team OpenMP gave), or on this thread alone, without a region, where the team
// asked for is one thread: libgomp's region costs ~1.2 us even then (its end makes a futex_wake
// system call), and one-thread steps at 3820 particles ran ~5 % faster without it
// (docs/PERFORMANCE.md, session 14). Without a region, an OpenMP barrier in body would bind to
// the caller's region: body's barriers are step_barrier's TeamBarrier of one thread there.
template <class Body>
void run_in_parallel(Body&& body) {
#ifdef _OPENMP
  if (omp_get_max_threads() > 1) {
#pragma omp parallel
    body(omp_get_thread_num(), omp_get_num_threads());
    return;
  }
#endif
  body(0, 1);
}

}  // namespace granflow
