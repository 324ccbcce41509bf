// The pair kernel in 4 lanes (AVX2): compiled with -mavx2 -ffp-contract=off, run only where the
// CPU has AVX2 and not AVX-512 (best_pair_kernel).
#include <immintrin.h>

#include "pair_lanes.hpp"

namespace granflow {
namespace {

struct Avx2 {
  static constexpr int W = 4;
  typedef double V __attribute__((vector_size(32)));
  // Four particles' values, one load each, not `vgatherdpd` (as in the AVX-512 build).
  static V gather(const double* base, const std::int32_t* index) {
    return V{base[index[0]], base[index[1]], base[index[2]], base[index[3]]};
  }
  static V load(const double* p) { return (V)_mm256_loadu_pd(p); }
  static void store(double* p, V v) { _mm256_storeu_pd(p, (__m256d)v); }
  static V sqrt(V v) { return (V)_mm256_sqrt_pd((__m256d)v); }
  static bool any(LaneMask<V> m) { return _mm256_movemask_pd((__m256d)m) != 0; }
  // The records {x, y, t, 0} of four pairs, each to its own place: record at[l] gets lane l.
  static void store_records(double* records, const std::int32_t* at, V x, V y, V t) {
    const V zero{};
    const V a = __builtin_shufflevector(x, y, 0, 4, 2, 6);  // x0 y0 x2 y2
    const V b = __builtin_shufflevector(x, y, 1, 5, 3, 7);  // x1 y1 x3 y3
    const V c = __builtin_shufflevector(t, zero, 0, 4, 2, 6);  // t0 0 t2 0
    const V e = __builtin_shufflevector(t, zero, 1, 5, 3, 7);
    store(force_record(records, at[0]), __builtin_shufflevector(a, c, 0, 1, 4, 5));
    store(force_record(records, at[1]), __builtin_shufflevector(b, e, 0, 1, 4, 5));
    store(force_record(records, at[2]), __builtin_shufflevector(a, c, 2, 3, 6, 7));
    store(force_record(records, at[3]), __builtin_shufflevector(b, e, 2, 3, 6, 7));
  }
};

}  // namespace

void pair_kernel_avx2(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                      bool k_t_power_of_two, const PairDetails* details) {
  pair_lanes<Avx2>(d, begin, end, sums, k_t_power_of_two, details);
}

}  // namespace granflow
