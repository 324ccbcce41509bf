#pragma once
// The inner kernel of the force loop: the contact law (contact_law.hpp) over a range of pairs,
// two force records per pair (one for each particle), and the dissipation sums of the range.
// Three builds of the same arithmetic: scalar (any CPU), 4 lanes (AVX2) and 8 lanes (AVX-512),
// chosen once from the CPU.
// All three give bitwise the same results (tests/test_forces.cpp): every lane does the same IEEE
// operations in the same order as evaluate_contact (no FMA contraction: -ffp-contract=off), and
// every build sums the dissipations into the same 8 partial sums (pair p into partial p mod 8)
// and adds those up in the same fixed order.
//
// This header is kept free of library includes: the lane builds are compiled for other
// instruction sets, and an inline library function instantiated there could be picked by the
// linker for the whole program.
#include <cstdint>

namespace granflow {

// One particle's share of one pair's contact, written by the pair kernel where the gather reads
// it (PairGather in forces.hpp): the force on that particle and its torque, padded to 32 bytes
// so that the gather adds a whole record with one 256-bit load. An open pair writes zeros (-0 in
// i's force, as -F is written for every pair; adding it changes no sum: forces.hpp).
inline constexpr int kRecordDoubles = 4;  // fx, fy, torque, 0

namespace {  // internal linkage: each build (instruction set) keeps its own copy
// Record r of `records`.
inline double* force_record(double* records, std::int32_t r) {
  return records + kRecordDoubles * static_cast<std::int64_t>(r);
}
inline const double* force_record(const double* records, std::int32_t r) {
  return records + kRecordDoubles * static_cast<std::int64_t>(r);
}
}  // namespace

inline constexpr int kSumLanes = 8;  // partial sums per range, the same for every build

// The 8 partial sums of a range of pairs: pair p is added into partial p mod 8.
struct LaneSums {
  double collisional[kSumLanes] = {};  // dissipation powers, as in ContactResult
  double sliding[kSumLanes] = {};
  double spring_change[kSumLanes] = {};
};

// The three sums of a range: the 8 partials added pairwise, in a fixed order.
struct RangeSums {
  double dissipation_collisional, dissipation_sliding, sliding_spring_energy_change;
};
RangeSums reduce(const LaneSums& s);

// Per-pair details (sampling steps), or none. Every build fills them with the same bits.
struct PairDetails {
  double *f_n, *f_t, *u_t, *fx, *fy;
  unsigned char* state;  // ContactState
};

// What the kernel reads of one pair and never writes, fixed from one list build to the next.
struct PairConstants {
  std::int32_t i, j;                // the particles
  std::int32_t record_i, record_j;  // where its records for i and j go
  double damping;                   // g_n
  double radius_i, radius_j;        // R_i, R_j (lanes load them, not gather)
};

// The constants of pairs 8b ... 8b + 7, each field 8 lanes wide: the lanes read one 320-byte
// block (five cache lines) per 8 pairs, one stream, where seven arrays were seven streams. At
// 61 120 particles, where the force loop waits on memory, this made the step ~8 % faster
// (docs/PERFORMANCE.md, session 11). A last block's lanes past the last pair are zero, never read.
inline constexpr int kBlockPairs = 8;
struct alignas(64) PairBlock {
  std::int32_t i[kBlockPairs], j[kBlockPairs];
  std::int32_t record_i[kBlockPairs], record_j[kBlockPairs];
  double damping[kBlockPairs];
  double radius_i[kBlockPairs], radius_j[kBlockPairs];
};
// Pair p's constants in `blocks` (the blocks of its list, ceil(pairs / 8) of them), and back.
void put_pair_constants(PairBlock* blocks, std::int64_t p, const PairConstants& c);
PairConstants pair_constants(const PairBlock* blocks, std::int64_t p);

// Everything the kernel reads and writes: plain arrays of the particles, blocks and arrays of the pairs.
struct PairKernelData {
  const double *x, *y, *vx, *vy, *w;           // per particle
  const PairBlock* pairs;                      // per 8 pairs: their constants
  double* xi;                                  // per pair: the history spring, updated
  double* records;                             // kRecordDoubles per record: i gets -F, j gets F
  double lx;                                   // period in x
  double k_n, k_t, mu_p, dt;                   // the contact law (ContactLaw)
};

enum class PairKernelKind { kScalar = 0, kAvx2 = 1, kAvx512 = 2 };
const char* pair_kernel_name(PairKernelKind kind);
// The widest build this CPU (and this binary) can run.
PairKernelKind best_pair_kernel();
bool pair_kernel_available(PairKernelKind kind);

// Pairs [begin, end); begin must be a multiple of 8 (the partial sums follow p mod 8, and the
// lane builds read pairs p ... p + 7 from one PairBlock) and `sums` zero on entry (the lane builds
// add their lane totals into it at the end). run_pair_kernel throws std::invalid_argument otherwise.
void pair_kernel_scalar(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                        const PairDetails* details);
// k_t_power_of_two: k_t is a power of two with a normal inverse (power_of_two_with_normal_inverse),
// so that the lanes may multiply by 1 / k_t where evaluate_contact divides by k_t (pair_lanes.hpp).
void pair_kernel_avx2(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                      bool k_t_power_of_two, const PairDetails* details);
void pair_kernel_avx512(const PairKernelData& d, std::int64_t begin, std::int64_t end, LaneSums& sums,
                        bool k_t_power_of_two, const PairDetails* details);
// True if k is a power of two whose inverse is a normal number: then x / k == x * (1 / k) for
// every x, both being x 2^-e rounded once (subnormal and infinite results included).
bool power_of_two_with_normal_inverse(double k);
// Runs the given build.
void run_pair_kernel(PairKernelKind kind, const PairKernelData& d, std::int64_t begin, std::int64_t end,
                     LaneSums& sums, const PairDetails* details);

}  // namespace granflow
