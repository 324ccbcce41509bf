// Google Benchmark programs for analyze's autocorrelation kernels (docs/PERFORMANCE.md,
// `analyze autocorr`): per-grain throughput in grain-frames per second of
//   FftAutocorrelator/T   accumulate(): one forward and one backward real FFT of length
//                         fast_fft_length(T + T/2), the lag sums up to T/2
//   FftPower/T            add_power() alone: what autocorrelate_run does per grain (the backward
//                         transform is done once per height bin)
//   Direct/T              direct_lag_sums(), O(T x T/2)
//   build/bench/bench_autocorr [--benchmark_filter=...]
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "autocorrelation.hpp"

namespace {

std::vector<double> series(std::size_t n) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> x(n);
  for (double& v : x) v = g(rng);
  return x;
}

void FftAutocorrelator(benchmark::State& state) {
  const std::size_t T = static_cast<std::size_t>(state.range(0));
  const auto x = series(T);
  granflow::analyze::FftAutocorrelator fft(T, T / 2);
  std::vector<double> out(T / 2 + 1, 0.0);
  for (auto _ : state) {
    fft.accumulate(x.data(), 1, out.data());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * T));
  state.counters["padded"] = static_cast<double>(fft.padded_length());
}

void FftPower(benchmark::State& state) {
  const std::size_t T = static_cast<std::size_t>(state.range(0));
  const auto x = series(T);
  granflow::analyze::FftAutocorrelator fft(T, T / 2);
  std::vector<double> power(fft.spectrum_length(), 0.0);
  for (auto _ : state) {
    fft.add_power(x.data(), 1, power.data());
    benchmark::DoNotOptimize(power.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * T));
}

void Direct(benchmark::State& state) {
  const std::size_t T = static_cast<std::size_t>(state.range(0));
  const auto x = series(T);
  std::vector<double> out(T / 2 + 1, 0.0);
  for (auto _ : state) {
    granflow::analyze::direct_lag_sums(x.data(), T, 1, T / 2, out.data());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * T));
}

}  // namespace

BENCHMARK(FftAutocorrelator)->Arg(1 << 10)->Arg(1 << 14)->Arg(1 << 15)->Arg(1 << 17)->Unit(benchmark::kMicrosecond);
BENCHMARK(FftPower)->Arg(1 << 10)->Arg(1 << 14)->Arg(1 << 15)->Arg(1 << 17)->Unit(benchmark::kMicrosecond);
BENCHMARK(Direct)->Arg(1 << 10)->Arg(1 << 14)->Arg(1 << 17)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_MAIN();
