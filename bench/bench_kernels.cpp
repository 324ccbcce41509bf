// Google Benchmark programs for the engine's kernels: the contact law alone, the force loop,
// the neighbour-list rebuild, a sample of the observables and a whole time step, on a sheared
// dense packing with walls.
//   build/bench/bench_kernels [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <omp.h>

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <memory>
#include <random>

#include "bench.hpp"
#include "forces.hpp"
#include "integrator.hpp"
#include "neighbor_list.hpp"
#include "protocol.hpp"
#include "sampling.hpp"

namespace granflow {
namespace {

// A sheared packing of the benchmark case at N grains (prepared once per N; 0.02 pre-strain).
const Simulation& sheared(int grains) {
  static std::map<int, std::unique_ptr<Simulation>> cache;
  auto& slot = cache[grains];
  if (!slot) {
    Parameters p;
    p.mu_p = 0.3;
    p.inertial_number = 1e-2;
    p.delta = 1.5848931924611134e-4;
    p.grains = grains;
    p.pre_strain = 0.02;
    p.production_strain = 1e6;
    slot = std::make_unique<Simulation>(p);
    while (slot->state().protocol.stage != Stage::kProduction) slot->step();
  }
  return *slot;
}

void ContactLawKernel(benchmark::State& st) {
  // Random touching pairs: the cost of evaluate_contact itself.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  const ContactLaw law = ContactLaw::from(Parameters{});
  const int n = 4096;
  std::vector<double> dx(n), dy(n), dv(n), xi(n, 0.0);
  for (int k = 0; k < n; ++k) {
    const double a = 3.14159 * u(rng), d = 0.999 + 1e-3 * u(rng);
    dx[k] = d * std::cos(a), dy[k] = d * std::sin(a), dv[k] = 1e-3 * u(rng);
  }
  const double g_n = law.damping_coefficient(0.5);
  for (auto _ : st) {
    double sum = 0;
    for (int k = 0; k < n; ++k) {
      const ContactResult r = evaluate_contact(law, dx[k], dy[k], 0.5, 0.5, dv[k], -dv[k], 0.0, 0.0, g_n, xi[k]);
      sum += r.fx;
    }
    benchmark::DoNotOptimize(sum);
  }
  st.SetItemsProcessed(st.iterations() * n);
}
BENCHMARK(ContactLawKernel);

void ForceLoop(benchmark::State& st) {
  SimState s = sheared(static_cast<int>(st.range(0))).state();
  const ContactLaw law = sheared(static_cast<int>(st.range(0))).law();
  ForceWorkspace ws;
  attach_workspace(s, law, ws);
  for (auto _ : st) compute_forces(s, law, ws, false);
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(s.particle_count()));
  st.counters["pairs_per_particle"] = static_cast<double>(s.pairs.size()) / s.particle_count();
}
BENCHMARK(ForceLoop)->Arg(1000)->Arg(3700);

// The pair kernel alone over the whole pair list, one thread, in the given build (0 scalar,
// 1 AVX2, 2 AVX-512); k_t one ulp above k_n / 2 if asked (no longer a power of two, so that the
// lanes divide by k_t instead of multiplying by its inverse: pair_lanes.hpp); with the per-pair
// details of a sampling step if asked.
void time_pair_kernel(benchmark::State& st, PairKernelKind kind, bool k_t_not_power_of_two, bool details) {
  if (!pair_kernel_available(kind)) {
    st.SkipWithError("this CPU cannot run this build");
    return;
  }
  SimState s = sheared(3700).state();
  const ContactLaw law = sheared(3700).law();
  ForceWorkspace ws;
  attach_workspace(s, law, ws);
  PairKernelData d = pair_kernel_data(s, law, ws);
  if (k_t_not_power_of_two) d.k_t = std::nextafter(d.k_t, 1.0);
  const std::size_t m = s.pairs.size();
  std::vector<double> f_n(m), f_t(m), u_t(m), fx(m), fy(m);
  std::vector<unsigned char> state(m);
  const PairDetails out{f_n.data(), f_t.data(), u_t.data(), fx.data(), fy.data(), state.data()};
  st.SetLabel(fmt::format("{}{}{}", pair_kernel_name(kind), k_t_not_power_of_two ? ", k_t not a power of two" : "",
                          details ? ", with details" : ""));
  for (auto _ : st) {
    LaneSums sums;
    run_pair_kernel(kind, d, 0, static_cast<std::int64_t>(m), sums, details ? &out : nullptr);
    benchmark::DoNotOptimize(sums);
  }
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(m));
}

// What the lanes gain, apart from the gather of the forces; second argument 1: what dividing by
// k_t costs. Compare side by side: --benchmark_enable_random_interleaving=true
// --benchmark_repetitions=N.
void PairKernelBuild(benchmark::State& st) {
  time_pair_kernel(st, static_cast<PairKernelKind>(st.range(0)), st.range(1) != 0, false);
}
BENCHMARK(PairKernelBuild)->ArgsProduct({{0, 1, 2}, {0, 1}});

// The same on a sampling step (every 5e-4 of strain, 74 steps at I = 1e-2), which also writes
// each pair's f_n, f_t, u_t, fx, fy and state.
void PairKernelDetails(benchmark::State& st) { time_pair_kernel(st, static_cast<PairKernelKind>(st.range(0)), false, true); }
BENCHMARK(PairKernelDetails)->Arg(0)->Arg(1)->Arg(2);

void NeighbourRebuild(benchmark::State& st) {
  SimState s = sheared(static_cast<int>(st.range(0))).state();
  for (auto _ : st) rebuild_pairs(s.grains, s.bulk_count, s.lx, 0.3, s.pairs);
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(s.particle_count()));
}
BENCHMARK(NeighbourRebuild)->Arg(1000)->Arg(3700);

// What a list rebuild costs besides the list: the gather's places and the pairs' constants
// (attach_workspace, one thread, between the rebuild and the forces).
void AttachWorkspace(benchmark::State& st) {
  const Simulation& base = sheared(static_cast<int>(st.range(0)));
  SimState s = base.state();
  ForceWorkspace ws;
  for (auto _ : st) attach_workspace(s, base.law(), ws);
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(s.particle_count()));
}
BENCHMARK(AttachWorkspace)->Arg(3700);

// One sample of the observables (every 5e-4 of strain: 74 steps at I = 1e-2), from a force pass
// with the per-pair details; one thread, between two steps' parallel regions.
void SampleObservables(benchmark::State& st) {
  const Simulation& base = sheared(static_cast<int>(st.range(0)));
  SimState s = base.state();
  ForceWorkspace ws;
  attach_workspace(s, base.law(), ws);
  compute_forces(s, base.law(), ws, true);
  std::vector<double> profile;
  for (auto _ : st) benchmark::DoNotOptimize(sample_observables(s, ws, base.parameters(), profile));
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(s.particle_count()));
}
BENCHMARK(SampleObservables)->Arg(3700);

void TimeStep(benchmark::State& st) {
  const Simulation& base = sheared(static_cast<int>(st.range(0)));
  Simulation sim(base.parameters(), base.state());
  for (auto _ : st) sim.step();
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(sim.state().particle_count()));
}
BENCHMARK(TimeStep)->Arg(1000)->Arg(3700);

// Whole steps at N = 3700 with the Verlet skin st.range(0) / 100 D: fewer listed pairs against
// more frequent rebuilds (the default is 0.3).
void TimeStepSkin(benchmark::State& st) {
  const Simulation& base = sheared(3700);
  Parameters p = base.parameters();
  p.skin = static_cast<double>(st.range(0)) / 100.0;
  Simulation sim(p, base.state());
  for (int k = 0; k < 2000; ++k) sim.step();  // past the first rebuilds at the new skin
  for (auto _ : st) sim.step();
  st.SetItemsProcessed(st.iterations() * static_cast<std::int64_t>(sim.state().particle_count()));
  st.counters["pairs_per_particle"] = static_cast<double>(sim.state().pairs.size()) / sim.state().particle_count();
}
BENCHMARK(TimeStepSkin)->Arg(10)->Arg(15)->Arg(20)->Arg(30)->Arg(40);

}  // namespace
}  // namespace granflow

BENCHMARK_MAIN();
