// The pair kernel in 8 lanes (AVX-512F): compiled with -mavx512f -ffp-contract=off, run only where
// the CPU has AVX-512 (best_pair_kernel).
#include <immintrin.h>

#include "pair_lanes.hpp"

namespace granflow {
namespace {

struct Avx512 {
  static constexpr int W = 8;
  typedef double V __attribute__((vector_size(64)));
  static __m256i load_index(const std::int32_t* p) { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
  // (Masked forms: GCC 12 warns that the unmasked ones' undefined sources are uninitialised.)
  static V gather(const double* base, __m256i index) {
    return (V)_mm512_mask_i32gather_pd(_mm512_setzero_pd(), 0xFF, index, base, 8);
  }
  static V load(const double* p) { return (V)_mm512_loadu_pd(p); }
  static void store(double* p, V v) { _mm512_storeu_pd(p, (__m512d)v); }
  static V sqrt(V v) { return (V)_mm512_maskz_sqrt_pd(0xFF, (__m512d)v); }
  static bool any(LaneMask<V> m) { return _mm512_test_epi64_mask((__m512i)m, (__m512i)m) != 0; }
  // Eight PairForce records {fx, fy, torque_i, torque_j}, from the four vectors.
  static void store_forces(PairForce* out, V fx, V fy, V ti, V tj) {
    const V a = __builtin_shufflevector(fx, fy, 0, 8, 1, 9, 2, 10, 3, 11);
    const V b = __builtin_shufflevector(fx, fy, 4, 12, 5, 13, 6, 14, 7, 15);
    const V c = __builtin_shufflevector(ti, tj, 0, 8, 1, 9, 2, 10, 3, 11);
    const V e = __builtin_shufflevector(ti, tj, 4, 12, 5, 13, 6, 14, 7, 15);
    double* o = reinterpret_cast<double*>(out);
    store(o, __builtin_shufflevector(a, c, 0, 1, 8, 9, 2, 3, 10, 11));
    store(o + 8, __builtin_shufflevector(a, c, 4, 5, 12, 13, 6, 7, 14, 15));
    store(o + 16, __builtin_shufflevector(b, e, 0, 1, 8, 9, 2, 3, 10, 11));
    store(o + 24, __builtin_shufflevector(b, e, 4, 5, 12, 13, 6, 7, 14, 15));
  }
};

}  // namespace

void pair_kernel_avx512(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums) {
  pair_lanes<Avx512>(d, begin, end, sums);
}

}  // namespace granflow
