// The threads' shares of the step (sim/thread_balance.hpp): ranges that cover the work, shares
// that follow the measured speed within their bounds, and results that do not depend on them.
#include <gtest/gtest.h>
#include <omp.h>

#include <fmt/format.h>

#include <limits>
#include <stdexcept>

#include "forces.hpp"
#include "integrator.hpp"
#include "test_support.hpp"
#include "thread_balance.hpp"

namespace granflow {
namespace {

// The ranges of a team of `threads` over `count` items: contiguous, in thread order, covering
// [0, count), every begin a multiple of align.
void expect_tiling(const ThreadBalance& b, int threads, std::int64_t count, std::int64_t align) {
  std::int64_t next = 0;
  for (int t = 0; t < threads; ++t) {
    const auto [begin, end] = b.range(t, threads, count, align);
    SCOPED_TRACE(fmt::format("thread {} of {}, {} items, align {}", t, threads, count, align));
    EXPECT_EQ(begin, next);
    EXPECT_LE(begin, end);
    if (begin < count) {
      EXPECT_EQ(begin % align, 0);
    }
    next = end;
  }
  EXPECT_EQ(next, count);
}

// One measurement period in which thread t works at speed[t] (share per second).
void measure(ThreadBalance& b, const std::vector<double>& speed) {
  for (int k = 0; k < ThreadBalance::kPeriod; ++k) {
    b.prepare(static_cast<int>(speed.size()));
    for (int t = 0; t < static_cast<int>(speed.size()); ++t) b.record(t, b.share(t) / speed[t]);
  }
}

}  // namespace

TEST(ThreadBalance, RangesTileTheWorkWithAlignedBegins) {
  ThreadBalance b;
  for (const std::vector<double>& shares :
       {std::vector<double>{1}, {1, 1}, {3, 1}, {1, 3}, {1, 1, 1}, {0.2, 0.5, 0.3}, {1, 1, 1, 1, 1, 1, 1}})
    for (std::int64_t count : {0, 1, 7, 8, 9, 40, 3700, 3820})
      for (std::int64_t align : {1, 8}) {
        b.assign(shares);
        expect_tiling(b, static_cast<int>(shares.size()), count, align);
        expect_tiling(b, static_cast<int>(shares.size()) + 1, count, align);  // a team it was not told of
      }
}

TEST(ThreadBalance, EqualSharesAtFirstAndForAnotherTeamSize) {
  ThreadBalance b;
  b.prepare(2);
  EXPECT_EQ(b.range(0, 2, 3820, 8), std::make_pair(std::int64_t{0}, std::int64_t{1904}));
  EXPECT_EQ(b.range(1, 2, 3820, 8), std::make_pair(std::int64_t{1904}, std::int64_t{3820}));
  b.assign({3, 1});
  EXPECT_EQ(b.range(0, 2, 3820, 8).second, 2864);
  EXPECT_EQ(b.range(0, 3, 3820, 8).second, 1272);  // 3 threads asked, 2 known: thirds
  EXPECT_THROW(b.assign({1, 0}), std::invalid_argument);
  EXPECT_THROW(b.assign({1, -1}), std::invalid_argument);
  EXPECT_THROW(b.assign({1, std::numeric_limits<double>::quiet_NaN()}), std::invalid_argument);
  EXPECT_THROW(b.assign({}), std::invalid_argument);
}

TEST(ThreadBalance, SharesFollowTheMeasuredSpeed) {
  ThreadBalance b;
  b.prepare(2);
  for (int period = 0; period < 12; ++period) measure(b, {1.5, 1.0});  // thread 1 is 1.5 times slower
  EXPECT_NEAR(b.share(0), 0.6, 1e-3);
  EXPECT_NEAR(b.share(1), 0.4, 1e-3);
  for (int period = 0; period < 12; ++period) measure(b, {1.0, 1.0});  // and back to equal
  EXPECT_NEAR(b.share(0), 0.5, 1e-3);
}

TEST(ThreadBalance, OneSlowPeriodMovesTheSharesOnlyWithinTheirBounds) {
  ThreadBalance b;
  b.prepare(2);
  measure(b, {1.0, 0.01});  // thread 1 preempted for a whole period
  b.prepare(2);             // the shares the next period runs with
  EXPECT_GT(b.share(1), 0.37);  // moved half way to the bound 0.25, not to 0.01
  EXPECT_LT(b.share(1), 0.5);
  for (int period = 0; period < 20; ++period) measure(b, {1.0, 0.01});
  EXPECT_NEAR(b.share(1), 0.25, 1e-3);  // never below 0.5 / threads
}

// A copy of the small sheared packing (walls, shear, sliding contacts) with its workspace, the
// balance given `shares`, handed to body(state, workspace, law) in a team of `threads`; returns
// the state afterwards and what body returned.
template <class Body>
auto in_team(int threads, const std::vector<double>& shares, Body body) {
  const Simulation& sim = testing::sheared_with_walls();
  SimState s = sim.state();
  ForceWorkspace ws;
  attach_workspace(s, sim.law(), ws);
  ws.balance.assign(shares);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  int team = 0;
#pragma omp parallel
  {
#pragma omp single
    team = omp_get_num_threads();
  }
  EXPECT_EQ(team, threads) << "OpenMP gave a smaller team (OMP_THREAD_LIMIT, OMP_DYNAMIC?): the shares go untested";
  auto result = body(s, ws, sim.law());
  omp_set_num_threads(saved);
  return std::make_pair(std::move(s), result);
}

TEST(ThreadBalance, ForcesDoNotDependOnTheShares) {
  const auto forces = [](SimState& s, ForceWorkspace& ws, const ContactLaw& law) {
    return compute_forces(s, law, ws, true, 0.5 * law.dt);
  };
  const auto [one, one_totals] = in_team(1, {1}, forces);
  // (0.99, 0.01): the second thread's particles begin past the bulk grains.
  for (const std::vector<double>& shares :
       {std::vector<double>{0.9, 0.1}, {0.1, 0.9}, {0.99, 0.01}, {0.2, 0.5, 0.3}}) {
    SCOPED_TRACE(fmt::format("shares {}", fmt::join(shares, ", ")));
    const auto [s, totals] = in_team(static_cast<int>(shares.size()), shares, forces);
    EXPECT_EQ(s.grains.fx, one.grains.fx);
    EXPECT_EQ(s.grains.fy, one.grains.fy);
    EXPECT_EQ(s.grains.torque, one.grains.torque);
    EXPECT_EQ(s.grains.vx, one.grains.vx);  // the fused half-kick
    EXPECT_EQ(s.grains.vy, one.grains.vy);
    EXPECT_EQ(s.grains.w, one.grains.w);
    EXPECT_EQ(s.pairs.xi, one.pairs.xi);
    EXPECT_EQ(s.walls[0].force_y, one.walls[0].force_y);
    EXPECT_EQ(s.walls[1].force_x, one.walls[1].force_x);
    EXPECT_EQ(totals.dissipation_collisional, one_totals.dissipation_collisional);
    EXPECT_EQ(totals.dissipation_sliding, one_totals.dissipation_sliding);
    EXPECT_EQ(totals.sliding_spring_energy_change, one_totals.sliding_spring_energy_change);
  }
}

TEST(ThreadBalance, StepsDoNotDependOnTheTeamOrItsShares) {
  // Whole steps (kick-drift, walls, rebuilds, forces) with 1 and 3 threads, the shares of the
  // 3 skewed and then left to the measured times.
  struct Sums {
    int rebuilds = 0;
    double collisional = 0, sliding = 0, spring = 0, wall_damping = 0, external = 0;
    bool operator==(const Sums&) const = default;
  };
  const auto steps = [](SimState& s, ForceWorkspace& ws, const ContactLaw& law) {
    Sums sums;
    for (int k = 0; k < 400; ++k) {
      const StepResult r = advance(s, law, ws, Parameters{}.skin, k % 50 == 0);
      sums.rebuilds += r.rebuilt;
      sums.collisional += r.forces.dissipation_collisional;
      sums.sliding += r.forces.dissipation_sliding;
      sums.spring += r.forces.sliding_spring_energy_change;
      sums.wall_damping += r.wall_damping_power;
      sums.external += r.external_power;
    }
    return sums;
  };
  const auto [one, one_sums] = in_team(1, {1}, steps);
  const auto [three, three_sums] = in_team(3, {0.6, 0.1, 0.3}, steps);
  EXPECT_GT(one_sums.rebuilds, 0);
  EXPECT_GT(one_sums.sliding, 0);
  EXPECT_TRUE(three_sums == one_sums);  // every step's powers, bitwise (summed in the same order)
  EXPECT_EQ(three.grains.fx, one.grains.fx);
  EXPECT_EQ(three.grains.torque, one.grains.torque);
  EXPECT_EQ(three.grains.x, one.grains.x);
  EXPECT_EQ(three.grains.vy, one.grains.vy);
  EXPECT_EQ(three.grains.w, one.grains.w);
  EXPECT_EQ(three.pairs.xi, one.pairs.xi);
  EXPECT_EQ(three.walls[1].y, one.walls[1].y);
}

}  // namespace granflow
