// `sim bench`'s reports. The alternation: per thread count its fastest and median round, and the
// speed-ups over the first count, of the minima and as the median of the per-round ratios. The
// output benchmark: the fastest rounds, the paired medians and every round. The alternation of
// sizes: per size its fastest and median round, and the spread of the cost in N. The phases of a
// two-thread step: per thread, microseconds per step that ran whole in a region.
#include <gtest/gtest.h>
#include <omp.h>

#include <array>
#include <chrono>
#include <cmath>
#include <limits>

#include "bench.hpp"
#include "thread_round_trip.hpp"

namespace granflow {

TEST(BenchAlternation, ReportsMinimaMediansAndPairedSpeedUps) {
  BenchResult r;
  // Round 2 is slow for both counts (the host's phase): the paired ratio does not see it.
  r.alternation = {ThreadRounds{1, {40.0, 60.0, 42.0}}, ThreadRounds{2, {20.0, 30.0, 28.0}}};
  const std::string report = alternation_report(r);
  EXPECT_NE(report.find("threads=1 ns_per_particle_step_min=40.00 ns_per_particle_step_median=42.00 "
                        "rounds=40.00,60.00,42.00\n"),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("threads=2 ns_per_particle_step_min=20.00 ns_per_particle_step_median=28.00"), std::string::npos)
      << report;
  // of the minima 40 / 20; per round 2.0, 2.0, 1.5: median 2.0
  EXPECT_NE(report.find("speedup threads=1->2 of_minima=2.00 median_of_rounds=2.00\n"), std::string::npos) << report;
  EXPECT_EQ(report.find("thread_round_trip"), std::string::npos) << report;  // (not measured)
  r.round_trip_ns = {103.0, 421.5, 110.0};
  EXPECT_NE(alternation_report(r).find("thread_round_trip_ns_median=110.0 rounds=103.0,421.5,110.0\n"), std::string::npos)
      << alternation_report(r);
  // A round whose region got one thread has no round trip (NaN): the median is of the others.
  r.round_trip_ns = {103.0, std::numeric_limits<double>::quiet_NaN(), 421.5, 110.0, 99.0};
  EXPECT_NE(alternation_report(r).find("thread_round_trip_ns_median=106.5 rounds=103.0,nan,421.5,110.0,99.0\n"),
            std::string::npos)
      << alternation_report(r);
}

TEST(BenchAlternation, TheThreadsRoundTripIsMeasured) {
  // Two threads hand a token back and forth: a time per round trip that is positive and finite,
  // and within the time allowed (here 0.5 s however slow the hand-over on a loaded machine).
  const auto started = std::chrono::steady_clock::now();
  const double ns = thread_round_trip_ns(2000, 0.5);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  EXPECT_GT(ns, 0.0);
  EXPECT_TRUE(std::isfinite(ns));
  EXPECT_LT(seconds, 5.0);
}

TEST(BenchAlternation, EvenRoundCountsTakeTheMiddlePairsMean) {
  BenchResult r;
  r.alternation = {ThreadRounds{1, {30.0, 40.0}}, ThreadRounds{4, {10.0, 10.0}}};
  const std::string report = alternation_report(r);
  EXPECT_NE(report.find("threads=1 ns_per_particle_step_min=30.00 ns_per_particle_step_median=35.00"), std::string::npos)
      << report;
  EXPECT_NE(report.find("speedup threads=1->4 of_minima=3.00 median_of_rounds=3.50\n"), std::string::npos) << report;
}

TEST(BenchSizes, ReportsEachSizeAndTheSpreadOfTheCostInN) {
  BenchResult r;
  // Round 2 is slow for every size (the host's phase): the spread within a round does not see it.
  r.sizes = {SizeRounds{1, 1064, 16000, 560.4, {50.0, 75.0, 52.0}},
             SizeRounds{4, 4256, 4000, 548.0, {55.0, 80.0, 58.5}},
             SizeRounds{16, 17024, 1000, 571.6, {60.0, 90.0, 57.2}}};
  const std::string report = size_report(r);
  EXPECT_NE(report.find("tiles=1 particles=1064 steps=16000 bytes_per_particle=560 ns_per_particle_step_min=50.00 "
                        "ns_per_particle_step_median=52.00 rounds=50.00,75.00,52.00\n"),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("tiles=16 particles=17024 steps=1000 bytes_per_particle=572 ns_per_particle_step_min=57.20 "
                        "ns_per_particle_step_median=60.00"),
            std::string::npos)
      << report;
  // minima 50, 55, 57.2: 57.2 / 50 = 1.144 (the largest is the slowest of minima: tiles=16 over
  // tiles=1); per round 60 / 50 = 1.2, 90 / 75 = 1.2, 58.5 / 52 = 1.125: median 1.2
  EXPECT_NE(report.find("cost_in_n spread_of_minima=1.14 (tiles=16 over tiles=1) spread_median_of_rounds=1.20 "
                        "rounds_spread=1.20,1.20,1.12\n"),
            std::string::npos)
      << report;
  EXPECT_THROW(size_report(BenchResult{}), std::invalid_argument);
  r.sizes[1].ns_per_particle_step.pop_back();
  EXPECT_THROW(size_report(r), std::invalid_argument);
}

TEST(BenchStorage, ReportsLeastRoundsAndPairedMedians) {
  BenchResult r;
  r.frames_per_round = 600;
  r.segment_bytes_per_round = 1.4e8;
  // Round 2 is slow (the host's phase) in both halves: the paired overhead does not see it. The
  // fastest round without output (3) and with it (1) are different rounds, and so are the least
  // times in the store (2) and in the checkpoint (4).
  r.storage_rounds = {StorageRound{10.4, 10.6, 0.3, 0.05}, StorageRound{20.0, 20.8, 0.6, 0.06},
                      StorageRound{10.0, 10.7, 0.5, 0.04}, StorageRound{10.8, 10.9, 0.35, 0.02}};
  const std::string report = storage_report(r);
  // fastest: 10.0 without, 10.6 with: 6 %; least time in the store 0.3 of 10.0: 3 %
  EXPECT_NE(report.find("storage_overhead_percent=6.00 seconds_without=10.000 seconds_with=10.600 "
                        "storage_blocking_percent=3.00 seconds_in_storage=0.300 seconds_in_checkpoint=0.020 "
                        "frames_per_round=600 segment_bytes_per_round=140000000 rounds=4\n"),
            std::string::npos)
      << report;
  // paired: 1.923, 4, 7, 0.926 %: median (1.923 + 4) / 2 = 2.96 %; blocked 2.885, 3, 5, 3.241 %:
  // median (3 + 3.241) / 2 = 3.12 %
  EXPECT_NE(report.find("paired_overhead_percent_median=2.96 paired_blocking_percent_median=3.12\n"), std::string::npos)
      << report;
  EXPECT_NE(report.find("rounds_overhead_percent=1.92,4.00,7.00,0.93 rounds_blocking_percent=2.88,3.00,5.00,3.24 "
                        "rounds_seconds_without=10.400,20.000,10.000,10.800 "
                        "rounds_seconds_with=10.600,20.800,10.700,10.900\n"),
            std::string::npos)
      << report;
  EXPECT_THROW(storage_report(BenchResult{}), std::invalid_argument);
}

TEST(BenchPhases, ReportsEachThreadsPhasesAndTheirSum) {
  BenchResult r;
  r.steps = 100;
  r.seconds = 100 * 50e-6;
  r.region_steps = 98;
  std::array<double, kStepPhases> t0{}, t1{};
  t0[static_cast<std::size_t>(StepPhase::kPairs)] = 30e-6;
  t0[static_cast<std::size_t>(StepPhase::kWaitAfterDrift)] = 2e-6;
  t1[static_cast<std::size_t>(StepPhase::kPairs)] = 28e-6;
  t1[static_cast<std::size_t>(StepPhase::kAfterPairs)] = 1.25e-6;
  r.phase_seconds_per_step = {t0, t1};
  const std::string report = phase_report(r);
  EXPECT_NE(report.find("phase_times region_steps=98 of steps=100 us_per_step=50.00 (all timed steps, the timer on)\n"),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("phase_times thread=0 drift=0.00 wait_after_drift=2.00 step_end=0.00 pairs=30.00 "
                        "wait_after_pairs=0.00 edges_and_wall=0.00 sum=32.00 (us per region step)\n"),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("phase_times thread=1 drift=0.00 wait_after_drift=0.00 step_end=0.00 pairs=28.00 "), std::string::npos)
      << report;
  EXPECT_NE(report.find("edges_and_wall=1.25 sum=29.25 (us per region step)\n"), std::string::npos) << report;
  r.region_steps = 0;  // one thread: no region
  EXPECT_NE(phase_report(r).find("phase_times none"), std::string::npos) << phase_report(r);
  EXPECT_THROW(phase_report(BenchResult{}), std::invalid_argument);
}

// The phases of a real bench on two threads: the timed plain steps run in the region, each phase
// takes some time or none, and no thread's phases add up to more than the timed steps took.
TEST(BenchPhases, TwoThreadsPhasesFitInTheTimedSteps) {
  const int saved = omp_get_max_threads();
  BenchOptions o;
  o.grains = 200;
  o.delta = 1e-2;
  o.prepare_strain = 0.01;
  o.steps = 400;
  o.threads = 2;
  o.phase_times = true;
  const BenchResult r = run_bench(o);
  ASSERT_EQ(r.threads, 2);
  ASSERT_EQ(r.phase_seconds_per_step.size(), 2u);
  EXPECT_EQ(r.steps, 400);
  EXPECT_GT(r.region_steps, 300);  // (the others sample, or rebuild the list and end outside)
  EXPECT_LT(r.region_steps, 400);
  const double regions = static_cast<double>(r.region_steps);
  for (const auto& phases : r.phase_seconds_per_step) {
    double sum = 0;
    for (double s : phases) {
      EXPECT_GE(s, 0.0);
      sum += s;
    }
    EXPECT_GT(phases[static_cast<std::size_t>(StepPhase::kPairs)], 0.0);
    EXPECT_GT(phases[static_cast<std::size_t>(StepPhase::kDrift)], 0.0);
    EXPECT_LE(sum * regions, r.seconds);  // the region steps' time, within all timed steps'
    EXPECT_GT(sum * regions, 0.2 * r.seconds);  // (most of it; generous for a loaded machine)
  }
  EXPECT_GT(r.phase_seconds_per_step[0][static_cast<std::size_t>(StepPhase::kStepEnd)], 0.0);  // thread 0's
  omp_set_num_threads(saved);
  o.alternate_threads = {1, 2};  // (the alternation times other things: refused, before any preparation)
  EXPECT_THROW(run_bench(o), std::invalid_argument);
}

}  // namespace granflow
