// The fast force loop against the plain reference loop (tests/reference_forces.hpp) on random
// dense packings, with and without friction, and on a sheared packing with walls.
#include <gtest/gtest.h>
#include <omp.h>

#include <fmt/format.h>

#include <cstring>
#include <random>

#include "neighbor_list.hpp"
#include "periodic.hpp"
#include "protocol.hpp"
#include "reference_forces.hpp"
#include "test_support.hpp"

namespace granflow {
namespace {

// Grains at random positions at packing fraction ~0.9 (many overlaps), random velocities and
// spins, random history springs.
SimState dense_packing(int n, unsigned seed, double packing_fraction = 0.9, double skin = 0.3) {
  std::mt19937_64 rng(seed);
  const double lx = std::sqrt(n * 0.8 / packing_fraction);
  std::uniform_real_distribution<double> ux(0, lx), uv(-0.05, 0.05);
  std::vector<testing::GrainSpec> specs;
  for (int k = 0; k < n; ++k) specs.push_back({ux(rng), ux(rng), uv(rng), uv(rng), uv(rng), 0.5 * kDiameters[k % 4]});
  SimState s = testing::free_grains(specs, lx);
  rebuild_pairs(s.grains, s.bulk_count, lx, skin, s.pairs);
  std::uniform_real_distribution<double> uxi(-2e-3, 2e-3);
  for (auto& xi : s.pairs.xi) xi = uxi(rng);
  return s;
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

// Runs compute_forces with the given build of the pair kernel on a copy of s.
struct KernelRun {
  SimState state;
  ForceWorkspace ws;
  ForceTotals totals;
};
KernelRun run_kernel(const SimState& s, const ContactLaw& law, PairKernelKind kind, int threads) {
  KernelRun r{s, {}, {}};
  attach_workspace(r.state, law, r.ws);
  r.ws.kernel = kind;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  r.totals = compute_forces(r.state, law, r.ws, false, 0.5 * law.dt);
  omp_set_num_threads(saved);
  return r;
}

// Bit for bit (memcmp: +0 and -0 differ, and equal NaNs agree).
template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void expect_same_bits(const KernelRun& a, const KernelRun& b) {
  EXPECT_TRUE(same_bits(a.state.pairs.xi, b.state.pairs.xi));
  EXPECT_TRUE(same_bits(a.ws.pair_force, b.ws.pair_force));
  EXPECT_TRUE(same_bits(a.state.grains.fx, b.state.grains.fx));
  EXPECT_TRUE(same_bits(a.state.grains.fy, b.state.grains.fy));
  EXPECT_TRUE(same_bits(a.state.grains.torque, b.state.grains.torque));
  EXPECT_TRUE(same_bits(a.state.grains.vx, b.state.grains.vx));
  EXPECT_TRUE(same_bits(a.state.grains.vy, b.state.grains.vy));
  EXPECT_TRUE(same_bits(a.state.grains.w, b.state.grains.w));
  EXPECT_TRUE(same_bits(a.totals.dissipation_collisional, b.totals.dissipation_collisional));
  EXPECT_TRUE(same_bits(a.totals.dissipation_sliding, b.totals.dissipation_sliding));
  EXPECT_TRUE(same_bits(a.totals.sliding_spring_energy_change, b.totals.sliding_spring_energy_change));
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

TEST(PairKernel, EveryBuildGivesTheSameBitsAsTheScalarOne) {
  // The lane builds (AVX2, AVX-512) against the scalar kernel: forces, torques, histories and the
  // dissipation sums bitwise, on dense packings and on dilute ones with a wide skin (where whole
  // blocks of 8 pairs are open), with and without friction, with pair counts that are not
  // multiples of 8.
  std::vector<PairKernelKind> lanes;
  for (PairKernelKind kind : {PairKernelKind::kAvx2, PairKernelKind::kAvx512}) {
    if (pair_kernel_available(kind)) lanes.push_back(kind);
  }
  if (lanes.empty()) GTEST_SKIP() << "this CPU runs the scalar pair kernel only";
  int cases = 0, all_open_blocks = 0, overflowing = 0, without_pairs = 0;
  for (double fraction : {0.9, 0.4})
    for (double mu_p : {0.0, 0.3, 10.0})
      for (int n : {601, 1203}) {
        const SimState s = dense_packing(n, static_cast<unsigned>(n), fraction, fraction < 0.5 ? 2.0 : 0.3);
        const ContactLaw law = testing::law_for(mu_p, 0.1);
        const KernelRun scalar = run_kernel(s, law, PairKernelKind::kScalar, 1);
        cases += s.pairs.size() % 8 != 0;
        all_open_blocks += open_blocks(s);
        overflowing += !scalar.ws.gather.overflow.empty();  // a particle with more pairs than slots
        for (std::size_t k = 0; k < s.grains.size(); ++k)
          without_pairs += scalar.ws.gather.slots[k] == static_cast<std::int32_t>(2 * s.pairs.size() + 1);
        for (PairKernelKind kind : lanes)
          for (int threads : {1, 2}) {
            SCOPED_TRACE(fmt::format("{} kernel, {} threads, mu_p {}, fraction {}, {} grains", pair_kernel_name(kind),
                                     threads, mu_p, fraction, n));
            expect_same_bits(scalar, run_kernel(s, law, kind, threads));
          }
      }
  // The cases are really there: pair counts not multiples of 8, whole blocks of open pairs,
  // the gather's overflow and particles without pairs.
  EXPECT_GT(cases, 0);
  EXPECT_GT(all_open_blocks, 0);
  EXPECT_GT(overflowing, 0);
  EXPECT_GT(without_pairs, 0);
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
