#pragma once
// Cell-list construction of the Verlet pair list (x-periodic, skin), carrying the tangential
// history of every pair that persists across a rebuild. Pure: plain data in, plain data out.
#include <cstdint>
#include <vector>

#include "state.hpp"

namespace granflow {

// Rebuilds `pairs` from the current positions: all pairs i < j closer than R_i + R_j + skin,
// except wall–wall pairs, sorted by (i, j). History (xi) is copied from the old list for pairs
// present in both; new pairs start with xi = 0. Deterministic whatever the thread count.
void rebuild_pairs(const Grains& g, std::int32_t bulk_count, double lx, double skin, PairList& pairs);

// For each particle, the pairs in which it is i (a contiguous range of the sorted list) and
// those in which it is j (an index list in ascending order). Derived from the pair list.
struct PairIndex {
  std::vector<std::int64_t> first_begin;   // size n+1
  std::vector<std::int64_t> second_begin;  // size n+1
  std::vector<std::int64_t> second_pairs;
  void build(const PairList& pairs, std::size_t n);
};

}  // namespace granflow
