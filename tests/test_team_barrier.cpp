// The step's barrier (sim/team_barrier.hpp): no thread passes before all have arrived, and what
// each wrote before it is what the others read after it, for teams that fit the cores and teams
// that do not, spinning or sleeping; the step falls back to OpenMP's barrier for another team.
#include <gtest/gtest.h>
#include <omp.h>
#include <stdlib.h>

#include <fmt/format.h>

#include <atomic>
#include <string>
#include <vector>

#include "forces.hpp"
#include "team_barrier.hpp"

namespace granflow {
namespace {

// A team of `threads` in `rounds` rounds: each thread writes its slot (a plain int), all meet at
// the barrier, each reads every slot, all meet again. Returns the slots read wrong.
int wrong_reads(TeamBarrier& barrier, int threads, int rounds) {
  std::vector<int> slots(static_cast<std::size_t>(threads), -1);
  std::atomic<int> wrong{0};
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  barrier.reset(threads);
#pragma omp parallel
  {
    const int t = omp_get_thread_num();
    if (omp_get_num_threads() != threads) {
      wrong.fetch_add(1000000);  // (a smaller team: the barrier would wait for threads that never come)
    } else {
      for (int r = 0; r < rounds; ++r) {
        slots[static_cast<std::size_t>(t)] = r * threads + t;
        barrier.wait();
        for (int u = 0; u < threads; ++u)
          if (slots[static_cast<std::size_t>(u)] != r * threads + u) wrong.fetch_add(1, std::memory_order_relaxed);
        barrier.wait();
      }
    }
  }
  omp_set_num_threads(saved);
  return wrong.load();
}

// Sets an environment variable for one scope.
class ScopedEnvironment {
 public:
  ScopedEnvironment(const char* name, const char* value) : name_(name) {
    if (const char* old = getenv(name)) old_ = old, had_ = true;
    setenv(name, value, 1);
  }
  ~ScopedEnvironment() {
    if (had_)
      setenv(name_.c_str(), old_.c_str(), 1);
    else
      unsetenv(name_.c_str());
  }

 private:
  std::string name_, old_;
  bool had_ = false;
};

}  // namespace

TEST(TeamBarrier, NoThreadReadsBeforeAllHaveWritten) {
  // 2 threads on (at least) 2 cores, then teams of 3 and 5, more than this machine's cores.
  for (const char* policy : {"active", "passive"}) {
    const ScopedEnvironment environment("OMP_WAIT_POLICY", policy);
    for (int threads : {1, 2, 3, 5}) {
      SCOPED_TRACE(fmt::format("{} threads, OMP_WAIT_POLICY={}", threads, policy));
      TeamBarrier barrier;
      EXPECT_EQ(wrong_reads(barrier, threads, 2000), 0);
      EXPECT_EQ(barrier.threads(), threads);
      // The barrier is used again by a team of another size, and of the same (reset keeps the spins).
      EXPECT_EQ(wrong_reads(barrier, threads + 1, 200), 0);
      EXPECT_EQ(wrong_reads(barrier, threads + 1, 200), 0);
    }
  }
}

TEST(TeamBarrier, SpinsFollowTheWaitPolicyAndTheCores) {
  const int cores = omp_get_num_procs();  // (the affinity mask's, as the barrier counts them)
  {
    const ScopedEnvironment environment("OMP_WAIT_POLICY", "PASSIVE");
    TeamBarrier b;
    b.reset(2);
    EXPECT_EQ(b.spins(), 0);  // sleeps at once, as OpenMP's threads do
  }
  {
    const ScopedEnvironment environment("OMP_WAIT_POLICY", "active");
    TeamBarrier fits, larger;
    fits.reset(1);
    larger.reset(cores + 1);
    EXPECT_GT(fits.spins(), 1000);
    EXPECT_LT(larger.spins(), fits.spins());  // more threads than cores: a brief spin, then sleep
    const TeamBarrier copy = larger;  // a copy: the same team, a new barrier
    EXPECT_EQ(copy.threads(), larger.threads());
    EXPECT_EQ(copy.spins(), larger.spins());
  }
}

TEST(TeamBarrier, TheStepUsesOpenMPsBarrierForAnotherTeam) {
  // ws.barrier set for 3 threads, a region of 2: step_barrier must not wait for a third thread.
  ForceWorkspace ws;
  ws.barrier.reset(3);
  std::vector<int> slots(2, 0);
  int wrong = 0;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
#pragma omp parallel
  {
    const int t = omp_get_thread_num(), threads = omp_get_num_threads();
    for (int r = 1; r <= 100; ++r) {
      slots[static_cast<std::size_t>(t)] = r;
      step_barrier(ws, threads);
      for (int u = 0; u < threads; ++u)
        if (slots[static_cast<std::size_t>(u)] != r) {
#pragma omp atomic
          ++wrong;
        }
      step_barrier(ws, threads);
    }
  }
  omp_set_num_threads(saved);
  EXPECT_EQ(wrong, 0);
}

}  // namespace granflow
