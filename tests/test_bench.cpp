// `sim bench`'s reports. The alternation: per thread count its fastest and median round, and the
// speed-ups over the first count, of the minima and as the median of the per-round ratios. The
// output benchmark: the fastest rounds, the paired medians and every round.
#include <gtest/gtest.h>

#include "bench.hpp"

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
}

TEST(BenchAlternation, EvenRoundCountsTakeTheMiddlePairsMean) {
  BenchResult r;
  r.alternation = {ThreadRounds{1, {30.0, 40.0}}, ThreadRounds{4, {10.0, 10.0}}};
  const std::string report = alternation_report(r);
  EXPECT_NE(report.find("threads=1 ns_per_particle_step_min=30.00 ns_per_particle_step_median=35.00"), std::string::npos)
      << report;
  EXPECT_NE(report.find("speedup threads=1->4 of_minima=3.00 median_of_rounds=3.50\n"), std::string::npos) << report;
}

TEST(BenchStorage, ReportsLeastRoundsAndPairedMedians) {
  BenchResult r;
  r.frames_per_round = 600;
  // Round 2 is slow (the host's phase) in both halves: the paired overhead does not see it, the
  // difference of the fastest rounds of each kind mixes rounds 1 and 3.
  r.storage_rounds = {StorageRound{10.0, 10.2, 0.15, 0.03}, StorageRound{20.0, 20.6, 0.4, 0.05},
                      StorageRound{10.5, 10.6, 0.1, 0.02}};
  const std::string report = storage_report(r);
  // fastest: 10.0 without, 10.2 with: 2 %; least time in the store 0.1 of 10.0: 1 %
  EXPECT_NE(report.find("storage_overhead_percent=2.00 seconds_without=10.000 seconds_with=10.200 "
                        "storage_blocking_percent=1.00 seconds_in_storage=0.100 seconds_in_checkpoint=0.020 "
                        "frames_per_round=600 rounds=3\n"),
            std::string::npos)
      << report;
  // paired: 2 %, 3 %, 0.952 %: median 2 %; blocked 1.5 %, 2 %, 0.952 %: median 1.5 %
  EXPECT_NE(report.find("paired_overhead_percent_median=2.00 paired_blocking_percent_median=1.50\n"), std::string::npos)
      << report;
  EXPECT_NE(report.find("rounds_overhead_percent=2.00,3.00,0.95 rounds_blocking_percent=1.50,2.00,0.95 "
                        "rounds_seconds_without=10.000,20.000,10.500 rounds_seconds_with=10.200,20.600,10.600\n"),
            std::string::npos)
      << report;
  EXPECT_THROW(storage_report(BenchResult{}), std::invalid_argument);
}

}  // namespace granflow
