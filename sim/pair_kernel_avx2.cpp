// The pair kernel in 4 lanes (AVX2): compiled with -mavx2 -ffp-contract=off, run only where the
// CPU has AVX2 and not AVX-512 (best_pair_kernel).
#include <immintrin.h>

#include "pair_lanes.hpp"

namespace granflow {
namespace {

struct Avx2 {
  static constexpr int W = 4;
  typedef double V __attribute__((vector_size(32)));
  static __m128i load_index(const std::int32_t* p) { return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p)); }
  // (The masked form: GCC 12 warns that the unmasked one's undefined source is uninitialised.)
  static V gather(const double* base, __m128i index) {
    const __m256d all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    return (V)_mm256_mask_i32gather_pd(_mm256_setzero_pd(), base, index, all, 8);
  }
  static V load(const double* p) { return (V)_mm256_loadu_pd(p); }
  static void store(double* p, V v) { _mm256_storeu_pd(p, (__m256d)v); }
  static V sqrt(V v) { return (V)_mm256_sqrt_pd((__m256d)v); }
  static bool any(LaneMask<V> m) { return _mm256_movemask_pd((__m256d)m) != 0; }
  // Four PairForce records {fx, fy, torque_i, torque_j}, from the four vectors.
  static void store_forces(PairForce* out, V fx, V fy, V ti, V tj) {
    const V a = __builtin_shufflevector(fx, fy, 0, 4, 2, 6);
    const V b = __builtin_shufflevector(fx, fy, 1, 5, 3, 7);
    const V c = __builtin_shufflevector(ti, tj, 0, 4, 2, 6);
    const V e = __builtin_shufflevector(ti, tj, 1, 5, 3, 7);
    double* o = reinterpret_cast<double*>(out);
    store(o, __builtin_shufflevector(a, c, 0, 1, 4, 5));
    store(o + 4, __builtin_shufflevector(b, e, 0, 1, 4, 5));
    store(o + 8, __builtin_shufflevector(a, c, 2, 3, 6, 7));
    store(o + 12, __builtin_shufflevector(b, e, 2, 3, 6, 7));
  }
};

}  // namespace

void pair_kernel_avx2(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums) {
  pair_lanes<Avx2>(d, begin, end, sums);
}

}  // namespace granflow
