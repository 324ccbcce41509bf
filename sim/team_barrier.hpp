#pragma once
// A barrier for the step's parallel region that spins a while, then sleeps, and makes no system
// call while the threads keep up with each other.
//
// Why not `#pragma omp barrier`: libgomp's last thread to arrive always calls futex_wake, even
// when every other thread is spinning, and on a VM that system call is the barrier's cost:
// 1.66 us a barrier against 0.26 us for this one on the 2-core AMD EPYC VM of session 14
// (docs/PERFORMANCE.md), with two to four barriers in every step of ~40-60 us.
//
// The last thread to arrive releases the others with a new generation (release), which they read
// (acquire): everything written before the barrier by any thread is visible after it to all.
// A thread that waits spins at most spins() pauses, then sleeps in std::atomic::wait (a futex);
// notify_all makes a system call only if some thread sleeps (libstdc++ counts the waiters of a
// bucket of addresses). OMP_WAIT_POLICY=passive (the test suite's) sleeps at once, and a team
// larger than the cores this process may use (its affinity mask, as libgomp counts them) spins
// only briefly: a spinning thread would take the core the thread it waits for needs.
#include <strings.h>

#include <atomic>
#include <cstdlib>
#include <thread>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace granflow {

class TeamBarrier {
 public:
  TeamBarrier() = default;
  // Scratch: a copy is a new barrier for a team of the same size (never copied while in use).
  TeamBarrier(const TeamBarrier& other) : threads_(other.threads_), spins_(other.spins_) {}
  TeamBarrier& operator=(const TeamBarrier& other) {
    arrived_.store(0, std::memory_order_relaxed);
    threads_ = other.threads_;
    spins_ = other.spins_;
    return *this;
  }

  // Before the region (one thread, none waiting): a team of `threads`.
  void reset(int threads) {
    arrived_.store(0, std::memory_order_relaxed);
    if (threads == threads_) return;  // (the core count costs system calls: not every step)
    threads_ = threads;
    const char* policy = std::getenv("OMP_WAIT_POLICY");
#ifdef _OPENMP
    const auto cores = static_cast<unsigned>(omp_get_num_procs());  // (the affinity mask's)
#else
    const unsigned cores = std::thread::hardware_concurrency();
#endif
    if (policy != nullptr && strcasecmp(policy, "passive") == 0)
      spins_ = 0;
    else if (cores != 0 && static_cast<unsigned>(threads) > cores)
      spins_ = kSpinsOversubscribed;
    else
      spins_ = kSpins;
  }
  int threads() const { return threads_; }
  int spins() const { return spins_; }

  // Every thread of the team, each the same number of times.
  void wait() {
    const unsigned generation = generation_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) == threads_ - 1) {
      arrived_.store(0, std::memory_order_relaxed);  // (no thread arrives again before the release)
      generation_.store(generation + 1, std::memory_order_release);
      generation_.notify_all();
      return;
    }
    for (int spin = 0; spin < spins_; ++spin) {
      if (generation_.load(std::memory_order_acquire) != generation) return;
      pause();
    }
    while (generation_.load(std::memory_order_acquire) == generation)
      generation_.wait(generation, std::memory_order_acquire);
  }

 private:
  static constexpr int kSpins = 20000;  // pause instructions: ~0.4 ms on this Zen 5 VM, up to ~1 ms on Skylake
  static constexpr int kSpinsOversubscribed = 100;  // more threads than cores
  static void pause() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
  int threads_ = 0;
  int spins_ = kSpins;
};

}  // namespace granflow
