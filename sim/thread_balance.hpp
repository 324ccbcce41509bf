#pragma once
// Each thread's share of the step's parallel loops, set from the speed each thread measured.
//
// Why: the cores a run gets do not all run at the same speed (a VM's vCPUs beside other guests, a
// busy hyperthread sibling, other jobs on a node). With equal shares the fast thread waits for
// the slow one at every barrier: on the development VM one of the two vCPUs was often 1.5 times
// slower than the other, and each step's fast thread then waited ~30 % of its time
// (docs/PERFORMANCE.md). Shares stay contiguous ranges, so that a thread's gather reads mostly
// the force records it wrote itself (handing work out dynamically lost that locality and doubled
// the step).
//
// The shares decide only which thread computes what, never a result: every sum of the loops runs
// per reduction chunk or per particle in a fixed order. So they are scratch, not restart state.
#include <cstdint>
#include <utility>
#include <vector>

#include "openmp_team.hpp"

namespace granflow {

class ThreadBalance {
 public:
  // Called by one thread before a parallel region of `threads` threads, while no other uses the
  // shares: equal shares if the count changed; every kPeriod calls, shares re-derived from the
  // times recorded since. Never inside a region of plain steps (advance_steps): there each thread
  // drifts the grains it kicked at the step before, with no barrier between, so its ranges must not
  // move until the region ends.
  void prepare(int threads);

  // Thread t's part of `count` items, [begin, end): begins are multiples of `align` (vector
  // width, reduction chunk, gather block), the last thread ends at count. Equal shares for a
  // thread count that prepare() was not given.
  std::pair<std::int64_t, std::int64_t> range(int t, int threads, std::int64_t count, std::int64_t align) const;

  // Thread t worked `seconds` on its ranges since the last prepare (called by each thread for
  // itself; no two threads write the same slot). Ignored for a team prepare() was not told of.
  void record(int t, double seconds) {
    if (static_cast<std::size_t>(t) < slots_.size()) slots_[static_cast<std::size_t>(t)].seconds += seconds;
  }

  // Sets the shares (positive, normalised to 1) as if measured: tests use it to check that no
  // result depends on them.
  void assign(const std::vector<double>& shares);

  double share(int t) const { return slots_[static_cast<std::size_t>(t)].share; }
  int threads() const { return static_cast<int>(slots_.size()); }

  // prepare() calls per update: one per force pass, i.e. per step run on its own (two on one that
  // rebuilds the list) and per region of plain steps (tens to hundreds of steps).
  static constexpr int kPeriod = 8;

 private:
  struct alignas(64) Slot {  // one cache line per thread: the threads record at the same time
    double share = 0;
    double seconds = 0;
  };
  void rebalance();
  void set_bounds();  // bounds_ from the shares
  std::vector<Slot> slots_;
  std::vector<double> bounds_;  // threads + 1 cumulative shares, 0 ... 1
  // Counted by one thread at every step, on a line of its own: bounds_ is read by every thread at
  // every step, and a write to its line would send it back and forth between the cores.
  alignas(64) int calls_ = 0;
};

}  // namespace granflow
