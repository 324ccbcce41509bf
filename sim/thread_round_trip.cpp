#include "thread_round_trip.hpp"

#include <atomic>
#include <chrono>
#include <limits>
#include <thread>

#include "openmp_team.hpp"

namespace granflow {

double thread_round_trip_ns(std::int64_t round_trips, double most_seconds) {
  struct alignas(64) Token {  // its own cache line
    std::atomic<std::int64_t> value{0};
  };
  Token token;
  std::atomic<bool> stop{false};
  std::int64_t done = 0;
  double seconds = 0;
#pragma omp parallel num_threads(2)
  {
    const auto [t, threads] = team_position();
    if (threads == 2) {
      // Thread 0 waits for 2k and writes 2k + 1; thread 1 waits for 2k + 1 and writes 2k + 2.
      const auto await = [&](std::int64_t value) {
        for (int spin = 0; token.value.load(std::memory_order_acquire) != value; ++spin) {
          if (stop.load(std::memory_order_relaxed)) return false;
          if (spin > 1000) std::this_thread::yield();
        }
        return true;
      };
      const auto started = std::chrono::steady_clock::now();
      for (std::int64_t k = 0;; ++k) {
        if (!await(2 * k + t)) break;
        if (t == 0 && (k == round_trips || k % 256 == 0)) {  // (the clock's own cost kept out of most)
          const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
          if (k == round_trips || elapsed > most_seconds) {
            done = k;
            seconds = elapsed;
            stop.store(true, std::memory_order_relaxed);
            break;
          }
        }
        token.value.store(2 * k + t + 1, std::memory_order_release);
      }
    }
  }
  return done > 0 ? seconds / static_cast<double>(done) * 1e9 : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace granflow
