#include "bench.hpp"

#include <omp.h>

#include <chrono>

#include "protocol.hpp"

namespace granflow {

BenchResult run_bench(const BenchOptions& o) {
  if (o.threads > 0) omp_set_num_threads(o.threads);
  Parameters p;
  p.mu_p = 0.3;
  p.inertial_number = 1e-2;
  p.delta = 1.5848931924611134e-4;  // 10^-3.8
  p.grains = o.grains;
  p.seed = o.seed;
  p.pre_strain = o.prepare_strain;
  p.production_strain = 1e6;  // never finishes while timing
  validate(p);
  Simulation sim(p);
  while (sim.state().protocol.stage != Stage::kProduction) sim.step();
  const auto t0 = std::chrono::steady_clock::now();
  for (std::int64_t k = 0; k < o.steps; ++k) sim.step();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  BenchResult r;
  r.threads = omp_get_max_threads();
  r.particles = static_cast<std::int64_t>(sim.state().particle_count());
  r.seconds = seconds;
  r.ns_per_particle_step = seconds * 1e9 / (static_cast<double>(o.steps) * static_cast<double>(r.particles));
  return r;
}

}  // namespace granflow
