#include "forces.hpp"

#include <chrono>
#include <stdexcept>

#include "periodic.hpp"

namespace granflow {

namespace {
constexpr std::int64_t kChunk = 256;  // pairs per reduction chunk, independent of threads (a multiple of 8)
constexpr std::int64_t kGatherBlock = 512;   // particles per gather_block call (its passes stay in L1)
constexpr std::int64_t kGatherAlign = 8;     // a thread's particles begin at a multiple (vector width)

// Adds one gather entry (2 p + role, PairGather) to a particle's sums, without a branch on the
// role: the force of pair p with sign -1 where the particle is i, +1 where it is j ((-1) a is -a
// and (+1) a is a, exactly), and torque_i or torque_j. records: PairForce as 4 doubles each.
inline void add_entry(const double* records, std::int32_t entry, double& sum_x, double& sum_y, double& sum_t) {
  const std::int64_t r = 4 * static_cast<std::int64_t>(entry >> 1);
  const int as_j = entry & 1;
  const double sign = static_cast<double>(2 * as_j - 1);
  sum_x += sign * records[r];
  sum_y += sign * records[r + 1];
  sum_t += records[r + 2 + as_j];
}

// Particles [begin, end) sum their contacts: first those where they are i (subtracting the
// force: a - b is a + (-b) exactly), then those where they are j, then the zero record (slots,
// PairGather), then any overflow (add_entry); then the bulk grains (k < kick_end) take the half-kick of
// kick_time (if > 0) with their new force. records: PairForce as 4 doubles each. No branch on a
// particle's pair count or a pair's role, so that each clone (one per instruction set, chosen
// when the program loads) vectorises over particles: the same IEEE operations per particle.
[[gnu::target_clones("avx512f", "avx2", "default")]] void gather_block(
    const double* __restrict records, const std::int32_t* __restrict slots, std::int64_t n,
    const std::int32_t* __restrict overflow_begin, const std::int32_t* __restrict overflow, std::int64_t begin,
    std::int64_t end, std::int64_t kick_end, double kick_time, const double* __restrict inverse_mass,
    const double* __restrict inverse_inertia, double* __restrict fx, double* __restrict fy,
    double* __restrict torque, double* __restrict vx, double* __restrict vy, double* __restrict w) {
  for (std::int64_t k = begin; k < end; ++k) {
    double sum_x = 0, sum_y = 0, sum_t = 0;
    for (int slot = 0; slot < PairGather::kSlots; ++slot) add_entry(records, slots[slot * n + k], sum_x, sum_y, sum_t);
    fx[k] = sum_x;
    fy[k] = sum_y;
    torque[k] = sum_t;
  }
  for (std::int64_t k = begin; k < end; ++k)
    for (std::int32_t e = overflow_begin[k]; e < overflow_begin[k + 1]; ++e) add_entry(records, overflow[e], fx[k], fy[k], torque[k]);
  if (kick_time > 0.0)
    for (std::int64_t k = begin; k < std::min(end, kick_end); ++k) {
      vx[k] += fx[k] * inverse_mass[k] * kick_time;
      vy[k] += fy[k] * inverse_mass[k] * kick_time;
      w[k] += torque[k] * inverse_inertia[k] * kick_time;
    }
}
}

void PairGather::build(const PairList& pairs, std::size_t n) {
  const std::size_t m = pairs.size();
  if (m >= (std::size_t{1} << 30)) throw std::length_error("more than 2^30 pairs: the gather's 32-bit entries overflow");
  PairIndex index;
  index.build(pairs, n);
  const auto zero_record = static_cast<std::int32_t>(2 * m + 1);
  slots.assign(kSlots * n, zero_record);
  overflow_begin.assign(n + 1, 0);
  overflow.clear();
  for (std::size_t k = 0; k < n; ++k) {
    int used = 0;
    const auto put = [&](std::int64_t entry) {
      if (used < kSlots)
        slots[used++ * n + k] = static_cast<std::int32_t>(entry);
      else
        overflow.push_back(static_cast<std::int32_t>(entry));
    };
    for (std::int64_t p = index.first_begin[k]; p < index.first_begin[k + 1]; ++p) put(2 * p);
    for (std::int64_t q = index.second_begin[k]; q < index.second_begin[k + 1]; ++q) put(2 * index.second_pairs[q] + 1);
    overflow_begin[k + 1] = static_cast<std::int32_t>(overflow.size());
  }
}

void attach_workspace(const SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  const Grains& g = s.grains;
  const std::size_t n = g.size(), m = s.pairs.size();
  ws.gather.build(s.pairs, n);
  ws.inverse_mass.resize(n);
  ws.inverse_inertia.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    ws.inverse_mass[k] = 1.0 / g.mass[k];
    ws.inverse_inertia[k] = 2.0 / (g.mass[k] * g.radius[k] * g.radius[k]);
  }
  ws.pair_damping.resize(m);
  ws.pair_radius_i.resize(m);
  ws.pair_radius_j.resize(m);
  for (std::size_t p = 0; p < m; ++p) {
    const std::int32_t i = s.pairs.i[p], j = s.pairs.j[p];
    ws.pair_radius_i[p] = g.radius[i];
    ws.pair_radius_j[p] = g.radius[j];
    ws.pair_damping[p] = law.damping_coefficient(g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]));
  }
}

PairKernelData pair_kernel_data(SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  Grains& g = s.grains;
  PairList& pl = s.pairs;
  return PairKernelData{g.x.data(),  g.y.data(),  g.vx.data(), g.vy.data(), g.w.data(),
                        pl.i.data(), pl.j.data(), ws.pair_damping.data(), ws.pair_radius_i.data(),
                        ws.pair_radius_j.data(), pl.xi.data(), ws.pair_force.data(), s.lx,
                        law.k_n, law.k_t, law.mu_p, law.dt};
}

ForcePass::ForcePass(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time)
    : s_(s), ws_(ws), details_(details), kick_time_(kick_time) {
  const std::int64_t m = static_cast<std::int64_t>(s.pairs.size());
  ws.pair_force.resize(m + 1);
  ws.pair_force[m] = PairForce{0.0, 0.0, 0.0, 0.0};  // PairGather's zero record
  if (details) {
    for (auto* v : {&ws.pair_fn, &ws.pair_ft, &ws.pair_ut, &ws.pair_fx, &ws.pair_fy}) v->resize(m);
    ws.pair_state.resize(m);
  }
  nchunks_ = (m + kChunk - 1) / kChunk;
  ws.chunk_dissipation_collisional.resize(nchunks_);
  ws.chunk_dissipation_sliding.resize(nchunks_);
  ws.chunk_spring_change.resize(nchunks_);
  data_ = pair_kernel_data(s, law, ws);
  pair_details_ = PairDetails{ws.pair_fn.data(), ws.pair_ft.data(), ws.pair_ut.data(), ws.pair_fx.data(),
                              ws.pair_fy.data(), reinterpret_cast<unsigned char*>(ws.pair_state.data())};
  ws.balance.prepare(team_size());
}

void ForcePass::run_in_team(int t, int threads) {
  ForceWorkspace& ws = ws_;
  Grains& g = s_.grains;
  const std::int64_t m = static_cast<std::int64_t>(s_.pairs.size());
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  const auto started = std::chrono::steady_clock::now();
  const auto [c_begin, c_end] = ws.balance.range(t, threads, nchunks_, 1);
  for (std::int64_t c = c_begin; c < c_end; ++c) {
    LaneSums sums;
    run_pair_kernel(ws.kernel, data_, c * kChunk, std::min(m, (c + 1) * kChunk), sums, details_ ? &pair_details_ : nullptr);
    const RangeSums r = reduce(sums);
    ws.chunk_dissipation_collisional[c] = r.dissipation_collisional;
    ws.chunk_dissipation_sliding[c] = r.dissipation_sliding;
    ws.chunk_spring_change[c] = r.sliding_spring_energy_change;
  }
  const auto pairs_done = std::chrono::steady_clock::now();
#pragma omp barrier
  // Each particle sums its own contacts (gather_block), whichever thread has it.
  const auto gather_started = std::chrono::steady_clock::now();
  const auto [k_begin, k_end] = ws.balance.range(t, threads, n, kGatherAlign);
  for (std::int64_t b = k_begin; b < k_end; b += kGatherBlock)
    gather_block(reinterpret_cast<const double*>(ws.pair_force.data()), ws.gather.slots.data(), n,
                 ws.gather.overflow_begin.data(), ws.gather.overflow.data(), b, std::min(k_end, b + kGatherBlock),
                 s_.bulk_count, kick_time_, ws.inverse_mass.data(), ws.inverse_inertia.data(), g.fx.data(),
                 g.fy.data(), g.torque.data(), g.vx.data(), g.vy.data(), g.w.data());
  const std::chrono::duration<double> busy =
      (pairs_done - started) + (std::chrono::steady_clock::now() - gather_started);
  ws.balance.record(t, busy.count());
}

ForceTotals ForcePass::finish() {
  ForceTotals totals;
  for (std::int64_t c = 0; c < nchunks_; ++c) {
    totals.dissipation_collisional += ws_.chunk_dissipation_collisional[c];
    totals.dissipation_sliding += ws_.chunk_dissipation_sliding[c];
    totals.sliding_spring_energy_change += ws_.chunk_spring_change[c];
  }
  const Grains& g = s_.grains;
  for (int wall = 0; wall < 2; ++wall) {
    double fx = 0, fy = 0;
    const std::int64_t begin = s_.bulk_count + static_cast<std::int64_t>(wall) * s_.wall_count;
    for (std::int64_t k = begin; k < begin + s_.wall_count; ++k) {
      fx += g.fx[k];
      fy += g.fy[k];
    }
    s_.walls[wall].force_x = fx;
    s_.walls[wall].force_y = fy;
  }
  return totals;
}

ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time) {
  ForcePass pass(s, law, ws, details, kick_time);
#pragma omp parallel
  {
    const auto [t, threads] = team_position();
    pass.run_in_team(t, threads);
  }
  return pass.finish();
}

}  // namespace granflow
