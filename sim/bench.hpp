#pragma once
// `sim bench`: times steady shear on the benchmark case (mu_p = 0.3, I = 1e-2, Delta = 10^-3.8).
#include <cstdint>

namespace granflow {

struct BenchOptions {
  int grains = 3700;
  std::int64_t steps = 2000;
  int threads = 0;               // 0 = OpenMP default
  double prepare_strain = 0.05;  // shear strain applied after compaction, before timing
  std::uint64_t seed = 1;
};

struct BenchResult {
  double ns_per_particle_step = 0;
  int threads = 0;
  std::int64_t particles = 0;  // bulk + wall grains
  double seconds = 0;
};

BenchResult run_bench(const BenchOptions& o);

}  // namespace granflow
