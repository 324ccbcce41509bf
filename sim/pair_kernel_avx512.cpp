// The pair kernel in 8 lanes (AVX-512F): compiled with -mavx512f -ffp-contract=off, run only where
// the CPU has AVX-512 (best_pair_kernel).
#include <immintrin.h>

#include "pair_lanes.hpp"

namespace granflow {
namespace {

struct Avx512 {
  static constexpr int W = 8;
  typedef double V __attribute__((vector_size(64)));
  // Eight particles' values, one load each, not `vgatherdpd`: on the Skylake-SP VM of session 8
  // the gather instruction cost more than eight loads and inserts (docs/PERFORMANCE.md); GCC 12's
  // default tuning does not emit gathers either.
  static V gather(const double* base, const std::int32_t* index) {
    return V{base[index[0]], base[index[1]], base[index[2]], base[index[3]],
             base[index[4]], base[index[5]], base[index[6]], base[index[7]]};
  }
  static V load(const double* p) { return (V)_mm512_loadu_pd(p); }
  static void store(double* p, V v) { _mm512_storeu_pd(p, (__m512d)v); }
  static V sqrt(V v) { return (V)_mm512_maskz_sqrt_pd(0xFF, (__m512d)v); }
  static bool any(LaneMask<V> m) { return _mm512_test_epi64_mask((__m512i)m, (__m512i)m) != 0; }
  // The records {x, y, t, 0} of eight pairs, each to its own place: record at[l] gets lane l.
  static void store_records(double* records, const std::int32_t* at, V x, V y, V t) {
    const V zero{};
    const V a = __builtin_shufflevector(x, y, 0, 8, 1, 9, 2, 10, 3, 11);  // x0 y0 x1 y1 x2 y2 x3 y3
    const V b = __builtin_shufflevector(x, y, 4, 12, 5, 13, 6, 14, 7, 15);
    const V c = __builtin_shufflevector(t, zero, 0, 8, 1, 9, 2, 10, 3, 11);  // t0 0 t1 0 t2 0 t3 0
    const V e = __builtin_shufflevector(t, zero, 4, 12, 5, 13, 6, 14, 7, 15);
    const V pairs[4] = {__builtin_shufflevector(a, c, 0, 1, 8, 9, 2, 3, 10, 11),  // x0 y0 t0 0 x1 y1 t1 0
                        __builtin_shufflevector(a, c, 4, 5, 12, 13, 6, 7, 14, 15),
                        __builtin_shufflevector(b, e, 0, 1, 8, 9, 2, 3, 10, 11),
                        __builtin_shufflevector(b, e, 4, 5, 12, 13, 6, 7, 14, 15)};
    // (Masked extracts: GCC 12 warns that the unmasked one's source is undefined.)
    for (int k = 0; k < 4; ++k) {
      _mm256_storeu_pd(force_record(records, at[2 * k]), _mm512_maskz_extractf64x4_pd(0xF, (__m512d)pairs[k], 0));
      _mm256_storeu_pd(force_record(records, at[2 * k + 1]), _mm512_maskz_extractf64x4_pd(0xF, (__m512d)pairs[k], 1));
    }
  }
};

}  // namespace

void pair_kernel_avx512(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                        bool k_t_power_of_two, const PairDetails* details) {
  pair_lanes<Avx512>(d, begin, end, sums, k_t_power_of_two, details);
}

}  // namespace granflow
