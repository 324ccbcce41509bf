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

}  // namespace granflow
