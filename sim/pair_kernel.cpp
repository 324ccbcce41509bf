#include "pair_kernel.hpp"

#include <cmath>
#include <stdexcept>

#include "contact_law.hpp"
#include "periodic.hpp"

namespace granflow {

RangeSums reduce(const LaneSums& s) {
  const auto tree = [](const double* v) { return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7])); };
  return {tree(s.collisional), tree(s.sliding), tree(s.spring_change)};
}

bool power_of_two_with_normal_inverse(double k) {
  int exponent = 0;
  return std::isnormal(k) && std::frexp(k, &exponent) == 0.5 && std::isnormal(1.0 / k);
}

const char* pair_kernel_name(PairKernelKind kind) {
  switch (kind) {
    case PairKernelKind::kAvx2: return "avx2";
    case PairKernelKind::kAvx512: return "avx512";
    case PairKernelKind::kScalar: break;
  }
  return "scalar";
}

bool pair_kernel_available(PairKernelKind kind) {
  switch (kind) {
    case PairKernelKind::kScalar: return true;
#if GRANFLOW_PAIR_LANES
    // (cpu_init first: this may run from a static constructor, before libgcc's own.)
    case PairKernelKind::kAvx2: return __builtin_cpu_init(), __builtin_cpu_supports("avx2");
    case PairKernelKind::kAvx512: return __builtin_cpu_init(), __builtin_cpu_supports("avx512f");
#else
    default: return false;
#endif
  }
  return false;
}

PairKernelKind best_pair_kernel() {
  static const PairKernelKind best = [] {  // the CPU does not change while we run
    if (pair_kernel_available(PairKernelKind::kAvx512)) return PairKernelKind::kAvx512;
    if (pair_kernel_available(PairKernelKind::kAvx2)) return PairKernelKind::kAvx2;
    return PairKernelKind::kScalar;
  }();
  return best;
}

void put_pair_constants(PairBlock* blocks, std::int64_t p, const PairConstants& c) {
  PairBlock& b = blocks[p / kBlockPairs];
  const std::int64_t l = p % kBlockPairs;
  b.i[l] = c.i;
  b.j[l] = c.j;
  b.record_i[l] = c.record_i;
  b.record_j[l] = c.record_j;
  b.damping[l] = c.damping;
  b.radius_i[l] = c.radius_i;
  b.radius_j[l] = c.radius_j;
}

PairConstants pair_constants(const PairBlock* blocks, std::int64_t p) {
  const PairBlock& b = blocks[p / kBlockPairs];
  const std::int64_t l = p % kBlockPairs;
  return {b.i[l], b.j[l], b.record_i[l], b.record_j[l], b.damping[l], b.radius_i[l], b.radius_j[l]};
}

namespace {
// Pair c's two records (pair_kernel.hpp): -F and torque_i for i, F and torque_j for j.
inline void put_records(const PairKernelData& d, const PairConstants& c, double fx, double fy, double torque_i,
                        double torque_j) {
  double *r_i = force_record(d.records, c.record_i), *r_j = force_record(d.records, c.record_j);
  r_i[0] = -fx;
  r_i[1] = -fy;
  r_i[2] = torque_i;
  r_i[3] = 0.0;
  r_j[0] = fx;
  r_j[1] = fy;
  r_j[2] = torque_j;
  r_j[3] = 0.0;
}
}  // namespace

void pair_kernel_scalar(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                        const PairDetails* details) {
  ContactLaw law;
  law.k_n = d.k_n;
  law.k_t = d.k_t;
  law.mu_p = d.mu_p;
  law.dt = d.dt;
  for (std::int64_t p = begin; p < end; ++p) {
    const PairConstants c = pair_constants(d.pairs, p);
    const std::int32_t i = c.i, j = c.j;
    const double dx = minimum_image(d.x[j] - d.x[i], d.lx);
    const double dy = d.y[j] - d.y[i];
    const double reach = c.radius_i + c.radius_j;
    if (dx * dx + dy * dy >= reach * reach) {  // open: the common case, kept cheap
      d.xi[p] = 0.0;
      put_records(d, c, 0.0, 0.0, 0.0, 0.0);
      if (details) {
        details->state[p] = static_cast<unsigned char>(ContactState::kOpen);
        details->f_n[p] = details->f_t[p] = details->u_t[p] = details->fx[p] = details->fy[p] = 0.0;
      }
      continue;
    }
    const ContactResult r = evaluate_contact(law, dx, dy, c.radius_i, c.radius_j, d.vx[j] - d.vx[i],
                                             d.vy[j] - d.vy[i], d.w[i], d.w[j], c.damping, d.xi[p]);
    put_records(d, c, r.fx, r.fy, r.torque_i, r.torque_j);
    const int lane = static_cast<int>(p % kSumLanes);
    sums.collisional[lane] += r.dissipation_collisional;
    sums.sliding[lane] += r.dissipation_sliding;
    sums.spring_change[lane] += r.sliding_spring_energy_change;
    if (details) {
      details->f_n[p] = r.f_n;
      details->f_t[p] = r.f_t;
      details->u_t[p] = r.u_t;
      details->fx[p] = r.fx;
      details->fy[p] = r.fy;
      details->state[p] = static_cast<unsigned char>(r.state);
    }
  }
}

#if !GRANFLOW_PAIR_LANES
// Not built for this processor: never chosen (pair_kernel_available), kept for the linker.
void pair_kernel_avx2(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums, bool,
                      const PairDetails* details) {
  pair_kernel_scalar(d, begin, end, sums, details);
}
void pair_kernel_avx512(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums, bool,
                        const PairDetails* details) {
  pair_kernel_scalar(d, begin, end, sums, details);
}
#endif

void run_pair_kernel(PairKernelKind kind, const PairKernelData& d, std::int64_t begin, std::int64_t end,
                     LaneSums& sums, const PairDetails* details) {
  if (begin % kSumLanes != 0)  // (a lane build would read other pairs' constants)
    throw std::invalid_argument("run_pair_kernel: the first pair must be a multiple of 8");
  if (kind == PairKernelKind::kScalar) return pair_kernel_scalar(d, begin, end, sums, details);
  const bool k_t_power_of_two = power_of_two_with_normal_inverse(d.k_t);
  if (kind == PairKernelKind::kAvx512) return pair_kernel_avx512(d, begin, end, sums, k_t_power_of_two, details);
  pair_kernel_avx2(d, begin, end, sums, k_t_power_of_two, details);
}

}  // namespace granflow
