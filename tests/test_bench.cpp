// `sim bench`'s alternation report: per thread count its fastest and median round, and the
// speed-ups over the first count, of the minima and as the median of the per-round ratios.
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

}  // namespace granflow
