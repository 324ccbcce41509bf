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
// A thread that waits spins at most spins() pauses, yields its core kYields times, then sleeps on
// a futex (Linux; elsewhere std::atomic::wait), a millisecond at most before it looks again. The
// last thread makes the wake-up system call only if some thread sleeps: the barrier counts its
// sleepers itself (libstdc++ 12 reads its own count after a release store, which x86 may reorder:
// docs/RELIABILITY.md). OMP_WAIT_POLICY=passive (the test suite's) does not spin, and a team
// larger than the cores this process may use (its affinity mask, as libgomp counts them) spins
// only briefly: a spinning thread would take the core the thread it waits for needs.
#include <strings.h>

#include <atomic>
#include <climits>
#include <cstdlib>
#include <thread>

#ifdef __linux__
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <ctime>
#endif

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
      // The new generation, then the count of sleepers, both seq_cst, as the sleepers count
      // themselves, then read the generation: a thread either sees the new generation or is
      // counted and woken. (A release store could pass the count's load on x86.)
      generation_.store(generation + 1, std::memory_order_seq_cst);
      if (sleepers_.load(std::memory_order_seq_cst) > 0) wake_all();
      return;
    }
    for (int spin = 0; spin < spins_; ++spin) {
      if (generation_.load(std::memory_order_acquire) != generation) return;
      pause();
    }
    for (int k = 0; k < kYields; ++k) {  // (as std::atomic::wait does before it sleeps)
      if (generation_.load(std::memory_order_acquire) != generation) return;
      std::this_thread::yield();
    }
    sleepers_.fetch_add(1, std::memory_order_seq_cst);
    while (generation_.load(std::memory_order_seq_cst) == generation) sleep_while(generation);
    sleepers_.fetch_sub(1, std::memory_order_relaxed);
  }

 private:
  static constexpr int kSpins = 20000;  // pause instructions: ~0.4 ms on this Zen 5 VM, up to ~1 ms on Skylake
  static constexpr int kSpinsOversubscribed = 100;  // more threads than cores
  static constexpr int kYields = 12;  // then yields of the core (each a system call), then sleep
  static void pause() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  // Sleeps while the generation is `generation`, for at most a millisecond (then the caller looks
  // again): a lost wake-up, should one ever happen, costs a millisecond, never a hang.
  void sleep_while(unsigned generation) {
#ifdef __linux__
    const timespec most{0, 1000000};
    syscall(SYS_futex, reinterpret_cast<unsigned*>(&generation_), FUTEX_WAIT_PRIVATE, generation, &most, nullptr, 0);
#else
    generation_.wait(generation, std::memory_order_seq_cst);
#endif
  }
  void wake_all() {
#ifdef __linux__
    syscall(SYS_futex, reinterpret_cast<unsigned*>(&generation_), FUTEX_WAKE_PRIVATE, INT_MAX, nullptr, nullptr, 0);
#else
    generation_.notify_all();
#endif
  }
  static_assert(sizeof(std::atomic<unsigned>) == sizeof(unsigned) && std::atomic<unsigned>::is_always_lock_free);
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
  alignas(64) std::atomic<int> sleepers_{0};  // threads in (or about to enter) sleep_while
  int threads_ = 0;
  int spins_ = kSpins;
};

}  // namespace granflow
