#pragma once
// Where each thread's time goes in the steps that run whole in one parallel region
// (advance_steps), for `sim bench --phase-times`: its work between the step's barriers, and its
// waits at them. A barrier's wait is the time one thread spends for the other to arrive
// (imbalance, preemption) plus the hand-over itself (the cross-core round trip,
// thread_round_trip.hpp). A step counts once it ends in the region: one that leaves it to rebuild
// the list, after its drift, counts nothing.
//
// Off unless enabled: each mark is then one branch. Timing only, never a result: scratch, not
// restart state.
#include <array>
#include <chrono>
#include <cstdint>
#include <vector>

namespace granflow {

// In the order of a step (integrator.cpp, docs/ARCHITECTURE.md "One time step").
enum class StepPhase : int {
  kDrift = 0,           // half-kick and drift of the thread's grains, and of its wall
  kWaitAfterDrift,      // the barrier before the forces
  kStepEnd,             // thread 0: the step before's result, account(), stop()
  kPairs,               // its pairs, with the gathers of the blocks it owns
  kWaitAfterPairs,      // the barrier after every thread's pairs
  kAfterPairs,          // the gathers of its range's edges and its wall's grains, its wall's kick
  kCount
};
constexpr int kStepPhases = static_cast<int>(StepPhase::kCount);

class PhaseTimes {
 public:
  // Called outside any parallel region: times from now on, for threads [0, threads).
  void enable(int threads) {
    rows_.assign(static_cast<std::size_t>(threads), Row{});
    enabled_ = true;
  }
  void disable() { enabled_ = false; }

  // Thread t begins a step of a region: the time until its next mark is that mark's phase.
  void start(int t) {
    if (!enabled_ || !has(t)) return;
    Row& r = rows_[static_cast<std::size_t>(t)];
    r.step = {};
    r.last = Clock::now();
    r.running = true;
  }
  // Thread t leaves the region: marks outside one (advance() steps) count nothing, nor does the
  // step it left in.
  void stop(int t) {
    if (enabled_ && has(t)) rows_[static_cast<std::size_t>(t)].running = false;
  }
  // The time since thread t's last mark (or start) goes to phase p; the last phase ends the step,
  // which then counts.
  void mark(int t, StepPhase p) {
    if (!enabled_ || !has(t)) return;
    Row& r = rows_[static_cast<std::size_t>(t)];
    if (!r.running) return;
    const Clock::time_point now = Clock::now();
    r.step[static_cast<std::size_t>(p)] += std::chrono::duration<double>(now - r.last).count();
    r.last = now;
    if (p != StepPhase::kAfterPairs) return;  // (the step's last phase)
    for (std::size_t q = 0; q < r.step.size(); ++q) r.seconds[q] += r.step[q];
    r.step = {};
    ++r.steps;
  }

  int threads() const { return static_cast<int>(rows_.size()); }
  double seconds(int t, StepPhase p) const { return rows_[static_cast<std::size_t>(t)].seconds[static_cast<std::size_t>(p)]; }
  std::int64_t steps(int t) const { return rows_[static_cast<std::size_t>(t)].steps; }  // counted

 private:
  using Clock = std::chrono::steady_clock;
  bool has(int t) const { return t >= 0 && static_cast<std::size_t>(t) < rows_.size(); }
  struct alignas(64) Row {  // one thread's, on lines of its own (the threads mark at once)
    std::array<double, kStepPhases> seconds{};  // over the steps counted
    std::array<double, kStepPhases> step{};     // the step under way
    Clock::time_point last{};
    std::int64_t steps = 0;
    bool running = false;
  };
  std::vector<Row> rows_;
  bool enabled_ = false;
};

inline const char* step_phase_name(StepPhase p) {
  switch (p) {
    case StepPhase::kDrift: return "drift";
    case StepPhase::kWaitAfterDrift: return "wait_after_drift";
    case StepPhase::kStepEnd: return "step_end";
    case StepPhase::kPairs: return "pairs";
    case StepPhase::kWaitAfterPairs: return "wait_after_pairs";
    case StepPhase::kAfterPairs: return "edges_and_wall";
    default: return "?";
  }
}

}  // namespace granflow
