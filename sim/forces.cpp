#include "forces.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "periodic.hpp"

namespace granflow {

namespace {
constexpr std::int64_t kChunk = 256;  // pairs per reduction chunk, independent of threads (a multiple of 8)

// One record (kRecordDoubles: fx, fy, torque, 0) as one vector: the same IEEE additions lane by
// lane as on its doubles one at a time.
typedef double Record __attribute__((vector_size(kRecordDoubles * sizeof(double))));
inline void add_record(Record& sum, const double* r) {  // (by reference: no vector in the ABI)
  Record v;
  std::memcpy(&v, r, sizeof v);
  sum += v;
}

// Particles [begin, end) sum their records (PairGather): the slots in order, then any overflow;
// then the bulk grains (k < kick_end) take the half-kick of kick_time (if > 0) with their new
// force. Each clone (one per instruction set, chosen when the program loads) adds a record with
// one 256-bit add (AVX2, AVX-512) or two 128-bit ones: the same IEEE operations per component.
[[gnu::target_clones("avx512f", "avx2", "default")]] void gather_block(
    const double* __restrict records, std::int64_t n, const std::int32_t* __restrict overflow_begin,
    std::int64_t begin, std::int64_t end, std::int64_t kick_end, double kick_time,
    const double* __restrict inverse_mass, const double* __restrict inverse_inertia, double* __restrict fx,
    double* __restrict fy, double* __restrict torque, double* __restrict vx, double* __restrict vy,
    double* __restrict w) {
  constexpr std::int64_t kSlotDoubles = kRecordDoubles * PairGather::kSlots;
  const double* overflow = records + kSlotDoubles * n;
  for (std::int64_t k = begin; k < end; ++k) {
    Record sum{};
    for (int slot = 0; slot < PairGather::kSlots; ++slot)
      add_record(sum, records + kSlotDoubles * k + kRecordDoubles * slot);
    for (std::int64_t e = overflow_begin[k]; e < overflow_begin[k + 1]; ++e)
      add_record(sum, overflow + kRecordDoubles * e);
    fx[k] = sum[0];
    fy[k] = sum[1];
    torque[k] = sum[2];
  }
  if (kick_time > 0.0)
    for (std::int64_t k = begin; k < std::min(end, kick_end); ++k) {
      vx[k] += fx[k] * inverse_mass[k] * kick_time;
      vy[k] += fy[k] * inverse_mass[k] * kick_time;
      w[k] += torque[k] * inverse_inertia[k] * kick_time;
    }
}
}  // namespace

void PairGather::build(const PairList& pairs, std::size_t n, std::vector<std::int32_t>& record_i,
                       std::vector<std::int32_t>& record_j) {
  const std::size_t m = pairs.size();
  PairIndex index;
  index.build(pairs, n);
  // Count first, so that a list too large is refused before anything here changes.
  const std::int64_t slot_records = static_cast<std::int64_t>(kSlots) * static_cast<std::int64_t>(n);
  std::int64_t overflow_records = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const std::int64_t count =
        (index.first_begin[k + 1] - index.first_begin[k]) + (index.second_begin[k + 1] - index.second_begin[k]);
    overflow_records += std::max<std::int64_t>(0, count - kSlots);
  }
  if (slot_records + overflow_records >= (std::int64_t{1} << 31))
    throw std::length_error("more than 2^31 force records: the gather's 32-bit indices overflow");
  record_i.resize(m);
  record_j.resize(m);
  overflow_begin.assign(n + 1, 0);
  std::int32_t overflowing = 0;
  for (std::size_t k = 0; k < n; ++k) {
    int used = 0;
    const auto next_record = [&]() -> std::int32_t {
      if (used < kSlots) return static_cast<std::int32_t>(static_cast<std::int64_t>(k) * kSlots + used++);
      return static_cast<std::int32_t>(slot_records + overflowing++);
    };
    for (std::int64_t p = index.first_begin[k]; p < index.first_begin[k + 1]; ++p) record_i[p] = next_record();
    for (std::int64_t q = index.second_begin[k]; q < index.second_begin[k + 1]; ++q)
      record_j[index.second_pairs[q]] = next_record();
    overflow_begin[k + 1] = overflowing;
  }
  const std::int64_t blocks = (static_cast<std::int64_t>(n) + kBlock - 1) / kBlock;
  block_first_pair.assign(blocks, std::numeric_limits<std::int64_t>::max());
  block_end_pair.assign(blocks, 0);
  for (std::size_t k = 0; k < n; ++k) {
    std::int64_t& first = block_first_pair[k / kBlock];
    std::int64_t& end = block_end_pair[k / kBlock];
    if (index.first_begin[k] < index.first_begin[k + 1]) {  // its pairs as i: a range
      first = std::min(first, index.first_begin[k]);
      end = std::max(end, index.first_begin[k + 1]);
    }
    if (index.second_begin[k] < index.second_begin[k + 1]) {  // as j: ascending
      first = std::min(first, index.second_pairs[index.second_begin[k]]);
      end = std::max(end, index.second_pairs[index.second_begin[k + 1] - 1] + 1);
    }
  }
  records.assign(static_cast<std::size_t>(kRecordDoubles * (slot_records + overflow_records)), 0.0);
  pair_count = m;
}

void attach_workspace(const SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  const Grains& g = s.grains;
  const std::size_t n = g.size(), m = s.pairs.size();
  std::vector<std::int32_t> record_i, record_j;
  ws.gather.build(s.pairs, n, record_i, record_j);
  ws.inverse_mass.resize(n);
  ws.inverse_inertia.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    ws.inverse_mass[k] = 1.0 / g.mass[k];
    ws.inverse_inertia[k] = 2.0 / (g.mass[k] * g.radius[k] * g.radius[k]);
  }
  ws.pair_blocks.assign((m + kBlockPairs - 1) / kBlockPairs, PairBlock{});
  for (std::size_t p = 0; p < m; ++p) {
    const std::int32_t i = s.pairs.i[p], j = s.pairs.j[p];
    put_pair_constants(ws.pair_blocks.data(), static_cast<std::int64_t>(p),
                       {i, j, record_i[p], record_j[p],
                        law.damping_coefficient(g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j])), g.radius[i],
                        g.radius[j]});
  }
}

PairKernelData pair_kernel_data(SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  Grains& g = s.grains;
  PairList& pl = s.pairs;
  return PairKernelData{g.x.data(), g.y.data(), g.vx.data(), g.vy.data(), g.w.data(), ws.pair_blocks.data(),
                        pl.xi.data(), ws.gather.records.data(), s.lx, law.k_n, law.k_t, law.mu_p, law.dt};
}

ForcePass::ForcePass(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time)
    : s_(s), ws_(ws), details_(details), kick_time_(kick_time) {
  const std::int64_t m = static_cast<std::int64_t>(s.pairs.size());
  if (ws.gather.pair_count != s.pairs.size() || ws.gather.overflow_begin.size() != s.grains.size() + 1 ||
      ws.pair_blocks.size() != (s.pairs.size() + kBlockPairs - 1) / kBlockPairs)
    throw std::logic_error("ForcePass: attach_workspace was not called after the pair list changed");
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
  const PairGather& pg = ws.gather;
  const std::int64_t m = static_cast<std::int64_t>(s_.pairs.size());
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  const auto started = std::chrono::steady_clock::now();
  const auto [c_begin, c_end] = ws.balance.range(t, threads, nchunks_, 1);
  const auto [k_begin, k_end] = ws.balance.range(t, threads, n, PairGather::kBlock);
  const std::int64_t pairs_begin = std::min(m, c_begin * kChunk), pairs_end = std::min(m, c_end * kChunk);
  const std::int64_t b_begin = k_begin / PairGather::kBlock;
  const std::int64_t b_end = (k_end + PairGather::kBlock - 1) / PairGather::kBlock;
  // Block b is this thread's to gather before the barrier if all its pairs are this thread's: it
  // then reads only records this thread wrote, and no other thread reads its particles' values.
  const auto own = [&](std::int64_t b) {
    return pg.block_first_pair[b] >= pairs_begin && pg.block_end_pair[b] <= pairs_end;
  };
  const auto gather = [&](std::int64_t b) {
    gather_block(pg.records.data(), n, pg.overflow_begin.data(), b * PairGather::kBlock,
                 std::min(n, (b + 1) * PairGather::kBlock), s_.bulk_count, kick_time_, ws.inverse_mass.data(),
                 ws.inverse_inertia.data(), g.fx.data(), g.fy.data(), g.torque.data(), g.vx.data(), g.vy.data(),
                 g.w.data());
  };
  // This thread's own blocks, each as soon as its last pair has run (its records still in cache).
  std::int64_t next = b_begin;
  const auto gather_ready = [&](std::int64_t pairs_done) {
    for (; next < b_end; ++next) {
      if (!own(next)) continue;
      if (pg.block_end_pair[next] > pairs_done) return;
      gather(next);
    }
  };
  gather_ready(pairs_begin);
  for (std::int64_t c = c_begin; c < c_end; ++c) {
    LaneSums sums;
    const std::int64_t chunk_end = std::min(m, (c + 1) * kChunk);
    run_pair_kernel(ws.kernel, data_, c * kChunk, chunk_end, sums, details_ ? &pair_details_ : nullptr);
    const RangeSums r = reduce(sums);
    ws.chunk_dissipation_collisional[c] = r.dissipation_collisional;
    ws.chunk_dissipation_sliding[c] = r.dissipation_sliding;
    ws.chunk_spring_change[c] = r.sliding_spring_energy_change;
    gather_ready(chunk_end);  // (after the last chunk, none is left: an own block's pairs are all this thread's)
  }
  const auto pairs_done = std::chrono::steady_clock::now();
#pragma omp barrier
  // The blocks that share a pair with another thread's range (its edges, the walls' grains).
  const auto gather_started = std::chrono::steady_clock::now();
  for (std::int64_t b = b_begin; b < b_end; ++b)
    if (!own(b)) gather(b);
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
