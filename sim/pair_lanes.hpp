#pragma once
// The contact law of evaluate_contact (contact_law.hpp) over W pairs at a time, for the lane
// builds of the pair kernel (pair_kernel_avx2.cpp, pair_kernel_avx512.cpp) only. Each lane does
// evaluate_contact's IEEE operations in its order, so that the results are bitwise those of the
// scalar kernel: where the scalar law branches (open, sliding), both sides are computed and a
// select keeps one. (One operation differs and gives the same number: kScaleByInverse below.)
// `Ops` supplies the vector type and the few instructions that GCC's vector extensions do not:
// the loads of W particles' values, sqrt, "any lane", and the transposed store of W pairs'
// records.
// Everything here has internal linkage: it is compiled for another instruction set.
#include "pair_kernel.hpp"

namespace granflow {
namespace {

template <class V>
using LaneMask = decltype(V{} < V{});  // a lane of all ones where true

template <class V>
inline V lane_abs(V a) {
  const LaneMask<V> sign = (LaneMask<V>)(-V{});  // -0.0: the sign bit alone
  return (V)((LaneMask<V>)a & ~sign);
}

template <class V>
inline V lane_copysign(V magnitude, V sign_of) {
  const LaneMask<V> sign = (LaneMask<V>)(-V{});
  return (V)(((LaneMask<V>)magnitude & ~sign) | ((LaneMask<V>)sign_of & sign));
}

// W pairs write their records (pair_kernel.hpp): -F and torque_i for i, F and torque_j for j, as
// put_records does for one pair. record_i, record_j: the W pairs' first lane in their PairBlock.
template <class Ops, class V>
inline void store_pair_records(const PairKernelData& d, const std::int32_t* record_i, const std::int32_t* record_j,
                               V fx, V fy, V torque_i, V torque_j) {
  Ops::store_records(d.records, record_i, -fx, -fy, torque_i);
  Ops::store_records(d.records, record_j, fx, fy, torque_j);
}

// Asks for the cache lines of the pairs' data `ahead` pairs on (a multiple of 8): their block
// of constants and their history springs. In large systems (61 120 particles, ~45 MB) these
// streams came from memory late; asking ahead made the step ~10 % faster there and changed
// nothing at 3820 (docs/PERFORMANCE.md, session 9). A prefetch never faults and changes no value.
inline void prefetch_pairs(const PairKernelData& d, std::int64_t ahead) {
  const char* block = reinterpret_cast<const char*>(d.pairs + ahead / kBlockPairs);
  for (int line = 0; line < static_cast<int>(sizeof(PairBlock)); line += 64) __builtin_prefetch(block + line);
  __builtin_prefetch(d.xi + ahead, 1);  // (read, then written)
}

// Pairs q ... q + W - 1's details (sampling steps): the scalar kernel's values, lane by lane
// (zeros and kOpen where open; kRolling or kSliding where touching).
template <class Ops, class V>
inline void store_details(const PairDetails& out, std::int64_t q, LaneMask<V> touching, LaneMask<V> sliding, V f_n,
                          V f_t, V u_t, V fx, V fy) {
  const V zero{};
  Ops::store(out.f_n + q, touching ? f_n : zero);
  Ops::store(out.f_t + q, touching ? f_t : zero);
  Ops::store(out.u_t + q, touching ? u_t : zero);
  Ops::store(out.fx + q, fx);
  Ops::store(out.fy + q, fy);
  // ContactState kOpen 0, kRolling 1, kSliding 2 (a mask's lane is all ones where true).
  const LaneMask<V> state = touching & (1 + (sliding & 1));
  typedef unsigned char Bytes __attribute__((vector_size(Ops::W)));
  const Bytes bytes = __builtin_convertvector(state, Bytes);
  __builtin_memcpy(out.state + q, &bytes, sizeof bytes);
}

// kScaleByInverse: k_t is a power of two (DESIGN.md's k_t = k_n / 2 = 0.5), so that x / k_t and
// x * (1 / k_t) are the same number, x scaled by a power of two and rounded once: the lanes
// multiply (a vector division costs ~16 cycles of the divider on Skylake-SP, a multiplication
// one). Otherwise they divide, as evaluate_contact does.
template <class Ops, bool kScaleByInverse>
inline void pair_lanes_for(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                           const PairDetails* details) {
  using V = typename Ops::V;
  using M = LaneMask<V>;
  constexpr int W = Ops::W;
  constexpr int kBlocks = kSumLanes / W;
  static_assert(kSumLanes == kBlockPairs, "one PairBlock per step of the loop");
  const V zero{};
  const V lx = zero + d.lx;
  const double half = 0.5 * d.lx;
  const double half_k_t = 0.5 * d.k_t;
  const double inverse_k_t = 1.0 / d.k_t;  // exact where kScaleByInverse
  const bool friction = d.mu_p > 0.0;
  V acc_collisional[kBlocks] = {}, acc_sliding[kBlocks] = {}, acc_spring[kBlocks] = {};

  std::int64_t p = begin;
  constexpr std::int64_t kPrefetchPairs = 64;
  for (; p + kSumLanes <= end; p += kSumLanes) {
    if (p + kPrefetchPairs < end) prefetch_pairs(d, p + kPrefetchPairs);
    const PairBlock& pairs = d.pairs[p / kBlockPairs];  // p is its first pair (kSumLanes == kBlockPairs)
    for (int b = 0; b < kBlocks; ++b) {
      const std::int64_t q = p + b * W;
      const int lane = b * W;  // q's lane in the block
      const std::int32_t *ii = pairs.i + lane, *jj = pairs.j + lane;
      V dx = Ops::gather(d.x, jj) - Ops::gather(d.x, ii);
      dx = (dx - ((dx > half) ? lx : zero)) + ((dx < -half) ? lx : zero);  // minimum_image
      const V dy = Ops::gather(d.y, jj) - Ops::gather(d.y, ii);
      const V r_i = Ops::load(pairs.radius_i + lane), r_j = Ops::load(pairs.radius_j + lane);
      const V dist2 = dx * dx + dy * dy;
      const V reach = r_i + r_j;
      const M touching = ~(dist2 >= reach * reach);
      if (!Ops::any(touching)) {  // all open
        Ops::store(d.xi + q, zero);
        store_pair_records<Ops>(d, pairs.record_i + lane, pairs.record_j + lane, zero, zero, zero, zero);
        if (details) store_details<Ops>(*details, q, touching, touching, zero, zero, zero, zero, zero);
        continue;
      }
      const V dvx = Ops::gather(d.vx, jj) - Ops::gather(d.vx, ii);
      const V dvy = Ops::gather(d.vy, jj) - Ops::gather(d.vy, ii);
      const V w_i = Ops::gather(d.w, ii), w_j = Ops::gather(d.w, jj);
      const V g_n = Ops::load(pairs.damping + lane);
      const V xi_before = Ops::load(d.xi + q);

      const V dist = Ops::sqrt(dist2);
      const V inv_dist = 1.0 / dist;
      const V nx = dx * inv_dist, ny = dy * inv_dist;
      const V tx = -ny, ty = nx;
      const V overlap = reach - dist;
      const V l_i = r_i - 0.5 * overlap, l_j = r_j - 0.5 * overlap;
      const V u_n = dvx * nx + dvy * ny;
      const V u_t = dvx * tx + dvy * ty - (l_i * w_i + l_j * w_j);
      const V f_n = d.k_n * overlap - g_n * u_n;
      V collisional = g_n * u_n * u_n;
      V f_t = zero, xi = zero, sliding_power = zero, spring_change = zero;
      M sliding = touching & ~touching;  // (no lane)
      if (friction) {
        const V g_t = 0.5 * g_n;
        const V xi_trial = xi_before + u_t * d.dt;
        const V f_t_trial = -d.k_t * xi_trial - g_t * u_t;
        const V cap = d.mu_p * ((f_n < zero) ? zero : f_n);  // std::max(f_n, 0.0)
        sliding = lane_abs(f_t_trial) > cap;
        const V f_t_slide = lane_copysign(cap, f_t_trial);
        const V xi_slide = kScaleByInverse ? -f_t_slide * inverse_k_t : -f_t_slide / d.k_t;
        f_t = sliding ? f_t_slide : f_t_trial;
        xi = sliding ? xi_slide : xi_trial;
        sliding_power = sliding ? -f_t_slide * u_t : zero;
        spring_change = sliding ? half_k_t * (xi_slide * xi_slide - xi_before * xi_before) : zero;
        collisional = sliding ? collisional : collisional + g_t * u_t * u_t;
      }
      Ops::store(d.xi + q, touching ? xi : zero);
      const V fx = touching ? f_n * nx + f_t * tx : zero, fy = touching ? f_n * ny + f_t * ty : zero;
      store_pair_records<Ops>(d, pairs.record_i + lane, pairs.record_j + lane, fx, fy, touching ? -l_i * f_t : zero,
                              touching ? -l_j * f_t : zero);
      if (details) store_details<Ops>(*details, q, touching, sliding, f_n, f_t, u_t, fx, fy);
      acc_collisional[b] += touching ? collisional : zero;
      acc_sliding[b] += touching ? sliding_power : zero;
      acc_spring[b] += touching ? spring_change : zero;
    }
  }
  // Partial l holds the pairs p = l mod 8 (begin is a multiple of 8): +0 + a is a, exactly.
  for (int l = 0; l < kSumLanes; ++l) {
    sums.collisional[l] += acc_collisional[l / W][l % W];
    sums.sliding[l] += acc_sliding[l / W][l % W];
    sums.spring_change[l] += acc_spring[l / W][l % W];
  }
  pair_kernel_scalar(d, p, end, sums, details);  // the last pairs, fewer than 8
}

template <class Ops>
inline void pair_lanes(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                       bool k_t_power_of_two, const PairDetails* details) {
  if (k_t_power_of_two)
    pair_lanes_for<Ops, true>(d, begin, end, sums, details);
  else
    pair_lanes_for<Ops, false>(d, begin, end, sums, details);
}

}  // namespace
}  // namespace granflow
