// The fast force loop against the plain reference loop (tests/reference_forces.hpp) on random
// dense packings, with and without friction, and on a sheared packing with walls.
#include <gtest/gtest.h>
#include <omp.h>

#include <fmt/format.h>

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <stdexcept>

#include "neighbor_list.hpp"
#include "periodic.hpp"
#include "protocol.hpp"
#include "reference_forces.hpp"
#include "test_support.hpp"

namespace granflow {
namespace {

// Free grains with their pair list (skin in D) and random history springs.
SimState listed_with_histories(const std::vector<testing::GrainSpec>& specs, double lx, double skin,
                               std::mt19937_64& rng) {
  SimState s = testing::free_grains(specs, lx);
  rebuild_pairs(s.grains, s.bulk_count, lx, skin, s.pairs);
  std::uniform_real_distribution<double> uxi(-2e-3, 2e-3);
  for (auto& xi : s.pairs.xi) xi = uxi(rng);
  return s;
}

// Grains at random positions at packing fraction ~0.9 (many overlaps), random velocities and
// spins, random history springs.
SimState dense_packing(int n, unsigned seed, double packing_fraction = 0.9, double skin = 0.3) {
  std::mt19937_64 rng(seed);
  const double lx = std::sqrt(n * 0.8 / packing_fraction);
  std::uniform_real_distribution<double> ux(0, lx), uv(-0.05, 0.05);
  std::vector<testing::GrainSpec> specs;
  for (int k = 0; k < n; ++k) specs.push_back({ux(rng), ux(rng), uv(rng), uv(rng), uv(rng), 0.5 * kDiameters[k % 4]});
  return listed_with_histories(specs, lx, skin, rng);
}

// The same, numbered along rows of unit height (as preparation numbers grains): most pairs then
// reach back less than two rows' worth of particles.
SimState row_ordered_packing(int n, unsigned seed) {
  const SimState random = dense_packing(n, seed);
  std::vector<int> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  const Grains& g = random.grains;
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return std::make_pair(std::floor(g.y[a]), g.x[a]) < std::make_pair(std::floor(g.y[b]), g.x[b]);
  });
  std::vector<testing::GrainSpec> specs;
  for (int k : order) specs.push_back({g.x[k], g.y[k], g.vx[k], g.vy[k], g.w[k], g.radius[k]});
  std::mt19937_64 rng(seed);
  return listed_with_histories(specs, random.lx, 0.3, rng);
}

void expect_matches_reference(SimState s, const ContactLaw& law, int threads) {
  const testing::ReferenceForces ref = testing::reference_forces(s, law);
  ForceWorkspace ws;
  attach_workspace(s, law, ws);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  const ForceTotals totals = compute_forces(s, law, ws, true);
  omp_set_num_threads(saved);
  int contacts = 0, sliding = 0;
  for (std::size_t p = 0; p < s.pairs.size(); ++p) {
    ASSERT_EQ(ws.pair_state[p], ref.state[p]) << "pair " << p;
    EXPECT_EQ(s.pairs.xi[p], ref.xi[p]) << "pair " << p;  // the same arithmetic per pair: bitwise
    contacts += ref.state[p] != ContactState::kOpen;
    sliding += ref.state[p] == ContactState::kSliding;
  }
  double scale = 0;
  for (std::size_t k = 0; k < s.grains.size(); ++k) scale = std::max(scale, std::abs(ref.fx[k]) + std::abs(ref.fy[k]));
  ASSERT_GT(scale, 0.0);
  for (std::size_t k = 0; k < s.grains.size(); ++k) {
    // Only the order of the sums differs from the reference: agreement to round-off.
    EXPECT_NEAR(s.grains.fx[k], ref.fx[k], 1e-13 * scale) << "grain " << k;
    EXPECT_NEAR(s.grains.fy[k], ref.fy[k], 1e-13 * scale) << "grain " << k;
    EXPECT_NEAR(s.grains.torque[k], ref.torque[k], 1e-13 * scale) << "grain " << k;
  }
  EXPECT_NEAR(totals.dissipation_collisional, ref.dissipation_collisional, 1e-12 * std::abs(ref.dissipation_collisional) + 1e-300);
  EXPECT_NEAR(totals.dissipation_sliding, ref.dissipation_sliding, 1e-12 * std::abs(ref.dissipation_sliding) + 1e-300);
  EXPECT_GT(contacts, static_cast<int>(s.grains.size()));  // really dense
  if (law.mu_p > 0 && law.mu_p < 1) {
    EXPECT_GT(sliding, 0);
    EXPECT_LT(sliding, contacts);
  }
}

TEST(FastForces, MatchReferenceOnRandomDensePackings) {
  for (double mu_p : {0.0, 0.3, 10.0})
    for (unsigned seed : {1u, 2u}) {
      SCOPED_TRACE("mu_p " + std::to_string(mu_p) + " seed " + std::to_string(seed));
      expect_matches_reference(dense_packing(600, seed), testing::law_for(mu_p, 0.1), 2);
    }
}

TEST(FastForces, MatchReferenceWithWallsInShear) {
  const Simulation& sim = testing::sheared_with_walls();
  for (int threads : {1, 2}) expect_matches_reference(sim.state(), sim.law(), threads);
}

TEST(FastForces, BitwiseIndependentOfThreads) {
  SimState a = dense_packing(800, 3), b = a;
  const ContactLaw law = testing::law_for(0.3, 0.1);
  ForceWorkspace wa, wb;
  attach_workspace(a, law, wa);
  attach_workspace(b, law, wb);
  omp_set_num_threads(1);
  const ForceTotals ta = compute_forces(a, law, wa, false);
  omp_set_num_threads(2);
  const ForceTotals tb = compute_forces(b, law, wb, false);
  EXPECT_EQ(a.grains.fx, b.grains.fx);
  EXPECT_EQ(a.grains.torque, b.grains.torque);
  EXPECT_EQ(a.pairs.xi, b.pairs.xi);
  EXPECT_EQ(ta.dissipation_collisional, tb.dissipation_collisional);
}

using testing::same_bits;

TEST(FastForces, EachParticleAddsItsPairsInTheDocumentedOrder) {
  // Bit for bit: a particle's force is +0, plus -F of its pairs where it is i (in pair order),
  // plus F of those where it is j (in pair order), one addition each (PairGather), also past the
  // slots; its torque likewise. Every pair's two records hold -F and F.
  SimState s = dense_packing(600, 5);
  const ContactLaw law = testing::law_for(0.3, 0.1);
  // The records as the pair kernel writes them, on a copy (so that the check does not rest on
  // the force pass leaving them in place).
  SimState copy = s;
  ForceWorkspace kernel_ws;
  attach_workspace(copy, law, kernel_ws);
  LaneSums lane_sums;
  run_pair_kernel(PairKernelKind::kScalar, pair_kernel_data(copy, law, kernel_ws), 0,
                  static_cast<std::int64_t>(copy.pairs.size()), lane_sums, nullptr);
  ForceWorkspace ws;
  attach_workspace(s, law, ws);
  compute_forces(s, law, ws, true);  // details: each pair's fx, fy
  const PairGather& g = kernel_ws.gather;
  ASSERT_GT(g.overflow_begin.back(), 0);  // some particle has more pairs than slots
  const auto record = [&](std::int32_t r) { return force_record(g.areas.data(), r); };
  const auto constants = [&](std::size_t p) { return pair_constants(ws.pair_blocks.data(), static_cast<std::int64_t>(p)); };
  int wrong_records = 0;
  for (std::size_t p = 0; p < s.pairs.size(); ++p) {
    const double *r_i = record(constants(p).record_i), *r_j = record(constants(p).record_j);
    wrong_records += !(same_bits(r_i[0], -ws.pair_fx[p]) && same_bits(r_i[1], -ws.pair_fy[p]) &&
                       same_bits(r_j[0], ws.pair_fx[p]) && same_bits(r_j[1], ws.pair_fy[p]) && r_i[3] == 0 && r_j[3] == 0);
  }
  EXPECT_EQ(wrong_records, 0);
  const std::size_t n = s.grains.size();
  PairIndex index;
  index.build(s.pairs, n);
  int wrong_sums = 0;
  for (std::size_t k = 0; k < n; ++k) {
    double fx = 0, fy = 0, torque = 0;
    for (std::int64_t p = index.first_begin[k]; p < index.first_begin[k + 1]; ++p)
      fx += -ws.pair_fx[p], fy += -ws.pair_fy[p], torque += record(constants(p).record_i)[2];
    for (std::int64_t q = index.second_begin[k]; q < index.second_begin[k + 1]; ++q) {
      const std::int64_t p = index.second_pairs[q];
      fx += ws.pair_fx[p], fy += ws.pair_fy[p], torque += record(constants(p).record_j)[2];
    }
    wrong_sums += !(same_bits(s.grains.fx[k], fx) && same_bits(s.grains.fy[k], fy) && same_bits(s.grains.torque[k], torque));
  }
  EXPECT_EQ(wrong_sums, 0);
}

TEST(FastForces, EachPairsBlockHoldsThatPairsConstants) {
  // The kernels read a pair's particles, records, g_n and radii from its PairBlock only: each
  // must be those of the list and the grains (four sizes of grain: four masses), and each record
  // place one of its own (where the records go is tested by EachParticleAddsItsPairsInTheDocumentedOrder).
  SimState s = dense_packing(500, 3);
  const ContactLaw law = testing::law_for(0.3, 0.1);
  ForceWorkspace ws;
  attach_workspace(s, law, ws);
  const std::size_t m = s.pairs.size();
  ASSERT_GT(m, 100u);
  ASSERT_EQ(ws.pair_blocks.size(), (m + kBlockPairs - 1) / kBlockPairs);
  const Grains& g = s.grains;
  const std::int64_t records = ws.gather.area_records;
  ASSERT_EQ(ws.gather.ring, static_cast<std::int64_t>(s.grains.size()));  // (random numbering: no ring, every place its own)
  std::set<std::int32_t> places;
  std::set<double> damping;  // the masses differ, so the damping does too
  int wrong = 0;
  for (std::size_t p = 0; p < m; ++p) {
    const PairConstants c = pair_constants(ws.pair_blocks.data(), static_cast<std::int64_t>(p));
    const std::int32_t i = s.pairs.i[p], j = s.pairs.j[p];
    const double g_n = law.damping_coefficient(g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]));
    wrong += !(c.i == i && c.j == j && c.record_i >= 0 && c.record_i < records && c.record_j >= 0 &&
               c.record_j < records && same_bits(c.damping, g_n) && same_bits(c.radius_i, g.radius[i]) &&
               same_bits(c.radius_j, g.radius[j]));
    places.insert(c.record_i);
    places.insert(c.record_j);
    damping.insert(c.damping);
    // The layout the lane builds read directly: pair p in lane p mod 8 of block p / 8.
    const PairBlock& b = ws.pair_blocks[p / kBlockPairs];
    const std::size_t l = p % kBlockPairs;
    wrong += !(b.i[l] == i && b.j[l] == j && b.record_i[l] == c.record_i && b.record_j[l] == c.record_j &&
               same_bits(b.damping[l], g_n) && same_bits(b.radius_i[l], g.radius[i]) &&
               same_bits(b.radius_j[l], g.radius[j]));
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(places.size(), 2 * m);  // no record written by two pairs, or twice by one
  EXPECT_GE(damping.size(), 4u);
}

TEST(FastForces, EachGatherBlockKnowsThePairsThatWriteItsRecords) {
  // The force pass gathers a block before the barrier only once every pair that writes one of
  // its records has run: its [first, end) must hold them all, and be tight.
  SimState s = dense_packing(700, 9);
  s.grains.x[300] = s.grains.y[300] = -100.0;  // far from everyone: a block with a particle without pairs
  rebuild_pairs(s.grains, s.bulk_count, s.lx, 0.3, s.pairs);
  ForceWorkspace ws;
  attach_workspace(s, testing::law_for(0.3, 0.1), ws);
  const PairGather& g = ws.gather;
  const std::size_t blocks = (s.grains.size() + PairGather::kBlock - 1) / PairGather::kBlock;
  ASSERT_EQ(g.block_first_pair.size(), blocks);
  std::vector<std::int64_t> first(blocks, std::numeric_limits<std::int64_t>::max()), end(blocks, 0);
  for (std::size_t p = 0; p < s.pairs.size(); ++p)
    for (const std::int32_t k : {s.pairs.i[p], s.pairs.j[p]}) {
      first[k / PairGather::kBlock] = std::min<std::int64_t>(first[k / PairGather::kBlock], p);
      end[k / PairGather::kBlock] = std::max<std::int64_t>(end[k / PairGather::kBlock], p + 1);
    }
  EXPECT_EQ(g.block_first_pair, first);
  EXPECT_EQ(g.block_end_pair, end);
  const std::int64_t b = 300 / PairGather::kBlock;  // a block in the middle: not the whole list
  EXPECT_GT(first[b], 0);
  EXPECT_LT(end[b], static_cast<std::int64_t>(s.pairs.size()));
  EXPECT_EQ(std::count(s.pairs.i.begin(), s.pairs.i.end(), 300) + std::count(s.pairs.j.begin(), s.pairs.j.end(), 300), 0);

  // A pair whose j is not past its i (the ring's windows rest on j > i) is refused, and the
  // refusal leaves the gather as it was.
  PairList self_pair = s.pairs;
  self_pair.j[5] = self_pair.i[5];
  PairGather refusing = g;
  std::vector<std::int32_t> record_i, record_j;
  EXPECT_THROW(refusing.build(self_pair, s.grains.size(), record_i, record_j), std::invalid_argument);
  EXPECT_EQ(refusing.slot_base, g.slot_base);
  EXPECT_EQ(refusing.index.second_pairs, g.index.second_pairs);
  EXPECT_EQ(refusing.block_end_pair, g.block_end_pair);
  EXPECT_EQ(refusing.pair_count, g.pair_count);

  PairList unsorted = s.pairs;  // the gather's ranges are ranges of a list sorted by i
  std::swap(unsorted.i.front(), unsorted.i.back());
  std::swap(unsorted.j.front(), unsorted.j.back());
  PairIndex index;
  EXPECT_THROW(index.build(unsorted, s.grains.size()), std::invalid_argument);
}

// Runs compute_forces with the given build of the pair kernel on a copy of s.
struct KernelRun {
  SimState state;
  ForceWorkspace ws;
  ForceTotals totals;
};
// With details (a sampling step), the gather's near span (0: its own choice), and the threads'
// shares (empty: the balance's own; else one per thread).
KernelRun run_kernel(const SimState& s, const ContactLaw& law, PairKernelKind kind, int threads,
                     bool details = false, std::int64_t near_span = 0, const std::vector<double>& shares = {}) {
  KernelRun r{s, {}, {}};
  r.ws.near_span = near_span;
  attach_workspace(r.state, law, r.ws);
  r.ws.kernel = kind;
  if (!shares.empty()) r.ws.balance.assign(shares);
  if (details) {  // a pair whose details the kernel forgets keeps a NaN and a state no pair has
    const std::size_t m = s.pairs.size();
    for (auto* v : {&r.ws.pair_fn, &r.ws.pair_ft, &r.ws.pair_ut, &r.ws.pair_fx, &r.ws.pair_fy})
      v->assign(m, std::numeric_limits<double>::quiet_NaN());
    r.ws.pair_state.assign(m, static_cast<ContactState>(0xFF));
  }
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  r.totals = compute_forces(r.state, law, r.ws, details, 0.5 * law.dt);
  omp_set_num_threads(saved);
  return r;
}


void expect_same_bits(const KernelRun& a, const KernelRun& b) {
  EXPECT_TRUE(same_bits(a.state.pairs.xi, b.state.pairs.xi));
  EXPECT_TRUE(same_bits(a.state.grains.fx, b.state.grains.fx));
  EXPECT_TRUE(same_bits(a.state.grains.fy, b.state.grains.fy));
  EXPECT_TRUE(same_bits(a.state.grains.torque, b.state.grains.torque));
  EXPECT_TRUE(same_bits(a.state.grains.vx, b.state.grains.vx));
  EXPECT_TRUE(same_bits(a.state.grains.vy, b.state.grains.vy));
  EXPECT_TRUE(same_bits(a.state.grains.w, b.state.grains.w));
  EXPECT_TRUE(same_bits(a.totals.dissipation_collisional, b.totals.dissipation_collisional));
  EXPECT_TRUE(same_bits(a.totals.dissipation_sliding, b.totals.dissipation_sliding));
  EXPECT_TRUE(same_bits(a.totals.sliding_spring_energy_change, b.totals.sliding_spring_energy_change));
  // The per-pair details of a sampling step (none, in both, on other steps).
  EXPECT_TRUE(same_bits(a.ws.pair_fn, b.ws.pair_fn));
  EXPECT_TRUE(same_bits(a.ws.pair_ft, b.ws.pair_ft));
  EXPECT_TRUE(same_bits(a.ws.pair_ut, b.ws.pair_ut));
  EXPECT_TRUE(same_bits(a.ws.pair_fx, b.ws.pair_fx));
  EXPECT_TRUE(same_bits(a.ws.pair_fy, b.ws.pair_fy));
  EXPECT_TRUE(same_bits(a.ws.pair_state, b.ws.pair_state));
}

// Aligned blocks of 8 pairs none of which touch (the lanes' all-open path).
int open_blocks(const SimState& s) {
  int blocks = 0;
  for (std::size_t b = 0; b + 8 <= s.pairs.size(); b += 8) {
    bool open = true;
    for (std::size_t p = b; p < b + 8; ++p) {
      const int i = s.pairs.i[p], j = s.pairs.j[p];
      const double dx = minimum_image(s.grains.x[j] - s.grains.x[i], s.lx), dy = s.grains.y[j] - s.grains.y[i];
      const double reach = s.grains.radius[i] + s.grains.radius[j];
      open = open && dx * dx + dy * dy >= reach * reach;
    }
    blocks += open;
  }
  return blocks;
}

TEST(FastForces, TheRingOfRecordsGivesTheSameBitsForAnyTeamAndShares) {
  // With a small near span, the records' ring of 3000 row-numbered grains wraps many times and
  // some grains are far: the pass must give the bits of the layout without a ring (every
  // particle's places its own), for any team and shares (edges where threads hand records over
  // in the middle of rows).
  const SimState s = row_ordered_packing(3000, 11);
  const std::int64_t n = static_cast<std::int64_t>(s.grains.size());
  const ContactLaw law = testing::law_for(0.3, 0.1);
  const auto run = [&](std::int64_t near_span, const std::vector<double>& shares, bool details,
                       PairKernelKind kind = best_pair_kernel()) {
    return run_kernel(s, law, kind, static_cast<int>(shares.size()), details, near_span, shares);
  };
  const KernelRun plain = run(0, {1}, false), plain_details = run(0, {1}, true);
  ASSERT_EQ(plain.ws.gather.ring, n);  // (3000 particles' records: under the size that rings)
  for (const bool details : {false, true})  // (details: sampling steps)
  for (const std::int64_t near_span : {64, 128})
    for (const std::vector<double>& shares :
         {std::vector<double>{1}, {0.5, 0.5}, {0.9, 0.1}, {0.05, 0.95}, {0.3, 0.3, 0.4}}) {
      SCOPED_TRACE(fmt::format("near span {}, shares {}, details {}", near_span, fmt::join(shares, ", "), details));
      const KernelRun r = run(near_span, shares, details);
      ASSERT_TRUE(r.ws.gather.ringed());
      ASSERT_LT(3 * r.ws.gather.ring, n);  // the ring wraps at least three times
      const auto far = std::count(r.ws.gather.far.begin(), r.ws.gather.far.end(), 1);
      EXPECT_GT(far, 0);
      EXPECT_LT(far, n - n / 4);  // and most or many in the ring
      expect_same_bits(details ? plain_details : plain, r);
      EXPECT_EQ(r.state.grains.fx, plain.state.grains.fx);
    }
  // Every build of the pair kernel writes the ring's records (the AVX2 one runs where AVX-512 is
  // the default only if asked for).
  for (const PairKernelKind kind : {PairKernelKind::kScalar, PairKernelKind::kAvx2, PairKernelKind::kAvx512})
    if (pair_kernel_available(kind)) {
      SCOPED_TRACE(pair_kernel_name(kind));
      const KernelRun r = run(64, {0.4, 0.6}, false, kind);
      ASSERT_TRUE(r.ws.gather.ringed());
      expect_same_bits(plain, r);
    }
}

TEST(PairKernel, EveryBuildGivesTheSameBitsAsTheScalarOne) {
  // The lane builds (AVX2, AVX-512) against the scalar kernel: forces, torques, histories, the
  // dissipation sums and (sampling steps) the per-pair details bitwise, on dense packings and on
  // dilute ones with a wide skin (where whole blocks of 8 pairs are open), with and without
  // friction, with pair counts that are not multiples of 8.
  std::vector<PairKernelKind> lanes;
  for (PairKernelKind kind : {PairKernelKind::kAvx2, PairKernelKind::kAvx512}) {
    if (pair_kernel_available(kind)) lanes.push_back(kind);
  }
  if (lanes.empty()) GTEST_SKIP() << "this CPU runs the scalar pair kernel only";
  // k_t: k_n / 2 as DESIGN.md has it, a power of two, where the lanes multiply by 1 / k_t, and
  // one that is not, where they divide as evaluate_contact does.
  int cases = 0, all_open_blocks = 0, overflowing = 0, without_pairs = 0;
  std::map<double, int> sliding_cases;  // per k_t: cases with sliding contacts (where xi = -f_t / k_t)
  for (double fraction : {0.9, 0.4})
    for (double mu_p : {0.0, 0.3, 10.0})
      for (double k_t : {0.5, 0.3})
        for (int n : {601, 1203}) {
          const SimState s = dense_packing(n, static_cast<unsigned>(n), fraction, fraction < 0.5 ? 2.0 : 0.3);
          ContactLaw law = testing::law_for(mu_p, 0.1);
          law.k_t = k_t;
          const KernelRun scalar = run_kernel(s, law, PairKernelKind::kScalar, 1);
          const KernelRun scalar_details = run_kernel(s, law, PairKernelKind::kScalar, 1, true);
          sliding_cases[k_t] += scalar.totals.dissipation_sliding != 0.0;
          cases += s.pairs.size() % 8 != 0;
          all_open_blocks += open_blocks(s);
          overflowing += scalar.ws.gather.overflow_begin.back() > 0;  // a particle with more pairs than slots
          std::vector<int> pairs_of(s.grains.size(), 0);
          for (std::size_t p = 0; p < s.pairs.size(); ++p) ++pairs_of[s.pairs.i[p]], ++pairs_of[s.pairs.j[p]];
          without_pairs += static_cast<int>(std::count(pairs_of.begin(), pairs_of.end(), 0));
          for (PairKernelKind kind : lanes)
            for (int threads : {1, 2}) {
              SCOPED_TRACE(fmt::format("{} kernel, {} threads, mu_p {}, k_t {}, fraction {}, {} grains",
                                       pair_kernel_name(kind), threads, mu_p, k_t, fraction, n));
              expect_same_bits(scalar, run_kernel(s, law, kind, threads));
              expect_same_bits(scalar_details, run_kernel(s, law, kind, threads, true));
            }
        }
  // The cases are really there: pair counts not multiples of 8, whole blocks of open pairs,
  // the gather's overflow and particles without pairs.
  EXPECT_GT(cases, 0);
  EXPECT_GT(all_open_blocks, 0);
  EXPECT_GT(overflowing, 0);
  EXPECT_GT(without_pairs, 0);
  EXPECT_GT(sliding_cases[0.5], 0);
  EXPECT_GT(sliding_cases[0.3], 0);
}

// n doubles that end where an unreadable page begins: a read past the last one faults.
class GuardedArray {
 public:
  explicit GuardedArray(std::size_t n) {
    const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
    const std::size_t bytes = (n * sizeof(double) + page - 1) / page * page;
    size_ = bytes + page;
    base_ = mmap(nullptr, size_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (base_ == MAP_FAILED || mprotect(static_cast<char*>(base_) + bytes, page, PROT_NONE) != 0)
      throw std::runtime_error("GuardedArray: mmap/mprotect failed");
    data_ = reinterpret_cast<double*>(static_cast<char*>(base_) + bytes) - n;
  }
  GuardedArray(const GuardedArray&) = delete;
  GuardedArray& operator=(const GuardedArray&) = delete;
  ~GuardedArray() { munmap(base_, size_); }
  double* data() { return data_; }

 private:
  void* base_ = nullptr;
  std::size_t size_ = 0;
  double* data_ = nullptr;
};

TEST(PairKernel, HandMadeIndexBlocksGiveTheSameBits) {
  // Hand-made blocks of 8 pairs among 64 overlapping grains whose values end at an unreadable
  // page (a read past the arrays faults): indices consecutive, in runs, spread out, unsorted,
  // one particle eight times, ending at the last particle, and a tail of 3 pairs; some pairs
  // open; records written backwards with gaps that must stay untouched. Every build gives the
  // scalar kernel's bits.
  constexpr int n = 64;
  const std::vector<std::array<std::int32_t, 8>> block_i = {
      {0, 0, 0, 1, 1, 2, 2, 3},         {5, 5, 6, 6, 7, 7, 7, 7},       {9, 3, 12, 4, 9, 10, 5, 11},
      {20, 20, 20, 20, 20, 20, 20, 20}, {60, 61, 62, 63, 60, 61, 62, 63}, {0, 10, 20, 30, 40, 50, 60, 63},
      {1, 2, 3, 60, 61, 62, 63, 63}};
  const std::vector<std::array<std::int32_t, 8>> block_j = {
      {1, 2, 40, 2, 41, 3, 42, 43},    {6, 50, 7, 51, 8, 9, 52, 63},  {14, 13, 15, 40, 16, 17, 45, 18},
      {63, 62, 61, 60, 59, 58, 57, 56}, {0, 1, 2, 3, 30, 31, 32, 33}, {1, 11, 21, 31, 41, 51, 61, 62},
      {63, 5, 6, 7, 8, 9, 10, 11}};
  std::vector<std::int32_t> pair_i, pair_j;
  for (std::size_t b = 0; b < block_i.size(); ++b) {
    pair_i.insert(pair_i.end(), block_i[b].begin(), block_i[b].end());
    pair_j.insert(pair_j.end(), block_j[b].begin(), block_j[b].end());
  }
  for (const auto& [i, j] : {std::pair{4, 5}, std::pair{63, 0}, std::pair{30, 31}}) pair_i.push_back(i), pair_j.push_back(j);
  const std::size_t m = pair_i.size();

  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> near(0.0, 0.6), uv(-0.05, 0.05), uxi(-2e-3, 2e-3);
  GuardedArray x(n), y(n), vx(n), vy(n), w(n);
  for (int k = 0; k < n; ++k) x.data()[k] = near(rng), y.data()[k] = near(rng), vx.data()[k] = uv(rng), vy.data()[k] = uv(rng), w.data()[k] = uv(rng);
  for (int k = 40; k < 48; ++k) x.data()[k] += 50.0;  // far from the others: their pairs are open
  std::vector<double> damping(m), radius_i(m, 0.5), radius_j(m, 0.7), xi_start(m);
  for (std::size_t p = 0; p < m; ++p) damping[p] = 0.1 + near(rng), xi_start[p] = uxi(rng);
  std::vector<std::int32_t> record_i(m), record_j(m);
  for (std::size_t p = 0; p < m; ++p) {  // backwards, with a record left out between i's and j's
    record_i[p] = static_cast<std::int32_t>(3 * (m - 1 - p));
    record_j[p] = static_cast<std::int32_t>(3 * (m - 1 - p) + 2);
  }
  const ContactLaw law = testing::law_for(0.3, 0.1);
  std::vector<PairBlock> blocks((m + kBlockPairs - 1) / kBlockPairs);
  for (std::size_t p = 0; p < m; ++p)
    put_pair_constants(blocks.data(), static_cast<std::int64_t>(p),
                       {pair_i[p], pair_j[p], record_i[p], record_j[p], damping[p], radius_i[p], radius_j[p]});

  struct Result {
    std::vector<double> xi, records;
    LaneSums sums;
  };
  const auto run = [&](PairKernelKind kind) {
    Result r{xi_start, std::vector<double>(kRecordDoubles * 3 * m, 1.0), {}};  // 1.0: never written
    const PairKernelData d{x.data(),  y.data(),         vx.data(),   vy.data(), w.data(), blocks.data(),
                           r.xi.data(), r.records.data(), 1000.0, law.k_n,   law.k_t,  law.mu_p, law.dt};
    run_pair_kernel(kind, d, 0, static_cast<std::int64_t>(m), r.sums, nullptr);
    return r;
  };
  const Result scalar = run(PairKernelKind::kScalar);
  std::size_t closed = 0, untouched = 0;  // pairs whose record for j holds a force; records left out
  for (std::size_t p = 0; p < m; ++p) {
    closed += *force_record(scalar.records.data(), record_j[p]) != 0.0;
    for (int c = 0; c < kRecordDoubles; ++c) untouched += scalar.records[kRecordDoubles * (3 * p + 1) + c] == 1.0;
  }
  EXPECT_GT(closed, m / 2);
  EXPECT_LT(closed, m);
  EXPECT_EQ(untouched, kRecordDoubles * m);
  int builds = 0;
  for (PairKernelKind kind : {PairKernelKind::kAvx2, PairKernelKind::kAvx512}) {
    if (!pair_kernel_available(kind)) continue;
    SCOPED_TRACE(pair_kernel_name(kind));
    ++builds;
    const Result lanes = run(kind);
    EXPECT_TRUE(same_bits(scalar.xi, lanes.xi));
    EXPECT_TRUE(same_bits(scalar.records, lanes.records));
    for (int l = 0; l < kSumLanes; ++l) {
      EXPECT_TRUE(same_bits(scalar.sums.collisional[l], lanes.sums.collisional[l]));
      EXPECT_TRUE(same_bits(scalar.sums.sliding[l], lanes.sums.sliding[l]));
      EXPECT_TRUE(same_bits(scalar.sums.spring_change[l], lanes.sums.spring_change[l]));
    }
  }
  if (builds == 0) GTEST_SKIP() << "this CPU runs the scalar pair kernel only";
}

TEST(PairKernel, ARangeMustBeginAtAMultipleOfEight) {
  // A lane build reads pairs p ... p + 7 from one PairBlock: from pair 3 it would read pairs 0-7.
  const PairKernelData d{};  // never read: refused first
  for (PairKernelKind kind : {PairKernelKind::kScalar, PairKernelKind::kAvx2, PairKernelKind::kAvx512}) {
    LaneSums sums;
    EXPECT_THROW(run_pair_kernel(kind, d, 3, 3, sums, nullptr), std::invalid_argument) << pair_kernel_name(kind);
  }
}

TEST(PairKernel, DivisionByAPowerOfTwoIsMultiplicationByItsInverse) {
  // What lets the lanes multiply by 1 / k_t: for k = 2^e with 2^-e normal, x / k and x * (1 / k)
  // are the same double for every x, subnormal and overflowing results included.
  for (const double k : {0.5, 1.0, 2.0, 0.25, 1024.0, std::ldexp(1.0, -1022), std::ldexp(1.0, 1021)})
    EXPECT_TRUE(power_of_two_with_normal_inverse(k)) << k;
  for (const double k : {0.3, 3.0, 0.0, -0.5, std::ldexp(1.0, 1023), std::ldexp(1.0, -1023),
                         std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(),
                         std::numeric_limits<double>::denorm_min()})
    EXPECT_FALSE(power_of_two_with_normal_inverse(k)) << k;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> mantissa(-2.0, 2.0);
  std::uniform_int_distribution<int> exponent(-1074, 1023);
  std::int64_t differing = 0, subnormal = 0, overflowing = 0;
  for (const double power_of_two : {0.5, std::ldexp(1.0, -1022), std::ldexp(1.0, 1021)}) {
    // (volatile: the compiler, knowing k, would turn x / k into x * (1 / k) itself)
    const volatile double opaque = power_of_two;
    const double k = opaque;
    const double inverse = 1.0 / k;
    for (int t = 0; t < 200000; ++t) {
      const double x = std::ldexp(mantissa(rng), exponent(rng));
      const double by_division = x / k, by_multiplication = x * inverse;
      differing += std::memcmp(&by_division, &by_multiplication, sizeof(double)) != 0;
      subnormal += std::fpclassify(by_division) == FP_SUBNORMAL;
      overflowing += std::isinf(by_division);
    }
  }
  EXPECT_EQ(differing, 0);
  EXPECT_GT(subnormal, 0);  // the cases are there
  EXPECT_GT(overflowing, 0);
}

TEST(PairKernel, ShearedPackingWithWallsGivesTheSameBits) {
  const Simulation& sim = testing::sheared_with_walls();
  const KernelRun scalar = run_kernel(sim.state(), sim.law(), PairKernelKind::kScalar, 1);
  for (PairKernelKind kind : {PairKernelKind::kAvx2, PairKernelKind::kAvx512}) {
    if (!pair_kernel_available(kind)) continue;
    SCOPED_TRACE(pair_kernel_name(kind));
    expect_same_bits(scalar, run_kernel(sim.state(), sim.law(), kind, 2));
  }
}

TEST(PairKernel, TheWidestAvailableBuildIsTheDefault) {
  const PairKernelKind best = best_pair_kernel();
  EXPECT_TRUE(pair_kernel_available(best));
  EXPECT_EQ(ForceWorkspace{}.kernel, best);
  if (pair_kernel_available(PairKernelKind::kAvx512)) {
    EXPECT_EQ(best, PairKernelKind::kAvx512);
  }
  EXPECT_TRUE(pair_kernel_available(PairKernelKind::kScalar));
}

TEST(FastForces, FusedHalfKickEqualsTheSeparateKick) {
  // compute_forces(kick_time) gives each bulk grain v += F/m kick_time in the gather pass: the
  // same operations, bitwise, as a kick after the forces; wall grains get none.
  SimState a = dense_packing(800, 3), b = a;
  const ContactLaw law = testing::law_for(0.3, 0.1);
  ForceWorkspace wa, wb;
  attach_workspace(a, law, wa);
  attach_workspace(b, law, wb);
  const double h = 0.5 * law.dt;
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    SimState fused = a, separate = b;
    compute_forces(fused, law, wa, false, h);
    compute_forces(separate, law, wb, false);
    Grains& g = separate.grains;
    for (std::int64_t k = 0; k < separate.bulk_count; ++k) {
      g.vx[k] += g.fx[k] * wb.inverse_mass[k] * h;
      g.vy[k] += g.fy[k] * wb.inverse_mass[k] * h;
      g.w[k] += g.torque[k] * wb.inverse_inertia[k] * h;
    }
    EXPECT_EQ(fused.grains.vx, g.vx);
    EXPECT_EQ(fused.grains.vy, g.vy);
    EXPECT_EQ(fused.grains.w, g.w);
    EXPECT_EQ(fused.grains.fx, g.fx);
    EXPECT_NE(fused.grains.vx, a.grains.vx);  // the kick did something
  }
}

}  // namespace
}  // namespace granflow
