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

// Each step's powers and rebuilds, summed in step order.
struct StepSums {
  int steps = 0, rebuilds = 0;
  double collisional = 0, sliding = 0, spring = 0, wall_damping = 0, external = 0, ly = 0;
  void add(const StepResult& r) {
    ++steps;
    rebuilds += r.rebuilt;
    collisional += r.forces.dissipation_collisional;
    sliding += r.forces.dissipation_sliding;
    spring += r.forces.sliding_spring_energy_change;
    wall_damping += r.wall_damping_power;
    external += r.external_power;
    ly += r.ly;
  }
  bool operator==(const StepSums&) const = default;
};

void expect_same_state(const SimState& a, const SimState& b) {
  EXPECT_EQ(a.protocol.step, b.protocol.step);
  EXPECT_EQ(a.grains.fx, b.grains.fx);
  EXPECT_EQ(a.grains.torque, b.grains.torque);
  EXPECT_EQ(a.grains.x, b.grains.x);
  EXPECT_EQ(a.grains.vx, b.grains.vx);
  EXPECT_EQ(a.grains.vy, b.grains.vy);
  EXPECT_EQ(a.grains.w, b.grains.w);
  EXPECT_EQ(a.pairs.xi, b.pairs.xi);
  EXPECT_EQ(a.walls[1].y, b.walls[1].y);
  EXPECT_EQ(a.walls[0].vy, b.walls[0].vy);
}

TEST(ThreadBalance, StepsDoNotDependOnTheTeamOrItsShares) {
  // Whole steps (kick-drift, walls, rebuilds, forces) with 1 and 3 threads, the shares of the
  // 3 skewed and then left to the measured times.
  const auto steps = [](SimState& s, ForceWorkspace& ws, const ContactLaw& law) {
    StepSums sums;
    for (int k = 0; k < 400; ++k) sums.add(advance(s, law, ws, Parameters{}.skin, k % 50 == 0));
    return sums;
  };
  const auto [one, one_sums] = in_team(1, {1}, steps);
  const auto [three, three_sums] = in_team(3, {0.6, 0.1, 0.3}, steps);
  EXPECT_GT(one_sums.rebuilds, 0);
  EXPECT_GT(one_sums.sliding, 0);
  EXPECT_TRUE(three_sums == one_sums);  // every step's powers, bitwise (summed in the same order)
  expect_same_state(three, one);
}

TEST(ThreadBalance, StepsOfOneRegionDoNotDependOnTheTeamOrItsShares) {
  // advance_steps: two barriers a step, none between a step's kicks and the next step's drift (each
  // thread drifts the grains it kicked), each step ended by thread 0 while the others run the next
  // one's pairs. 1, 2 and 3 threads, skewed shares: the same bits, every step's result in order.
  const auto steps = [](SimState& s, ForceWorkspace& ws, const ContactLaw& law) {
    StepSums sums;
    int regions = 0;
    while (sums.steps < 400) {
      const std::int64_t before = sums.steps;
      const std::int64_t done = advance_steps(s, law, ws, Parameters{}.skin, 400 - sums.steps, [&](const StepResult& r) {
        sums.add(r);
        return true;
      });
      EXPECT_EQ(done, sums.steps - before);  // after_step once for every step done
      ++regions;
    }
    EXPECT_EQ(sums.steps, 400);
    return std::make_pair(sums, regions);
  };
  const auto [one, one_run] = in_team(1, {1}, steps);
  EXPECT_GT(one_run.first.rebuilds, 0);  // (a rebuild ends a region)
  EXPECT_GT(one_run.first.sliding, 0);
  for (const std::vector<double>& shares : {std::vector<double>{0.9, 0.1}, {0.1, 0.9}, {0.6, 0.1, 0.3}}) {
    SCOPED_TRACE(fmt::format("shares {}", fmt::join(shares, ", ")));
    const auto [many, many_run] = in_team(static_cast<int>(shares.size()), shares, steps);
    EXPECT_TRUE(many_run.first == one_run.first);
    EXPECT_GT(many_run.second, 1);
    expect_same_state(many, one);
  }
}

TEST(ThreadBalance, AStopInARegionEndsItAfterTheStepUnderWay) {
  const auto steps = [](SimState& s, ForceWorkspace& ws, const ContactLaw& law) {
    std::vector<std::int64_t> seen;
    const std::int64_t done = advance_steps(s, law, ws, Parameters{}.skin, 100, [&](const StepResult&) {
      seen.push_back(s.protocol.step);
      return seen.size() < 10;  // stop asked for after the 10th
    });
    return std::make_pair(done, seen);
  };
  const std::int64_t start = testing::sheared_with_walls().state().protocol.step;
  const auto [two, two_run] = in_team(2, {0.5, 0.5}, steps);
  EXPECT_EQ(two_run.first, 11);  // (a rebuild in the 11 would end the region there too)
  ASSERT_EQ(two_run.second.size(), 11u);
  for (std::size_t k = 0; k < two_run.second.size(); ++k) EXPECT_EQ(two_run.second[k], start + 1 + static_cast<std::int64_t>(k));
  EXPECT_EQ(two.protocol.step, start + 11);
  const auto [one, one_run] = in_team(1, {1}, steps);
  EXPECT_EQ(one_run.first, 10);  // one thread: no region, the stop at once
  EXPECT_EQ(one.protocol.step, start + 10);
}

}  // namespace granflow
