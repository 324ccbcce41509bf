#include "forces.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "periodic.hpp"

namespace granflow {

namespace {
constexpr int kMaxTeam = 1024;  // threads (sim's --threads limit)
constexpr std::int64_t kChunk = 256;  // pairs per reduction chunk, independent of threads (a multiple of 8)
constexpr std::size_t kRingAboveBytes = std::size_t{6} << 20;  // the records' size above which they are ringed (32 768 particles)

// One record (kRecordDoubles: fx, fy, torque, 0) as one vector: the same IEEE additions lane by
// lane as on its doubles one at a time.
typedef double Record __attribute__((vector_size(kRecordDoubles * sizeof(double))));
inline void add_record(Record& sum, const double* r) {  // (by reference: no vector in the ABI)
  Record v;
  std::memcpy(&v, r, sizeof v);
  sum += v;
}

// The half-kick of kick_time (if > 0) of the bulk grains (k < kick_end) among [begin, end) with
// their new force.
inline void half_kick(std::int64_t begin, std::int64_t end, std::int64_t kick_end, double kick_time,
                      const double* __restrict inverse_mass, const double* __restrict inverse_inertia,
                      const double* __restrict fx, const double* __restrict fy, const double* __restrict torque,
                      double* __restrict vx, double* __restrict vy, double* __restrict w) {
  if (kick_time > 0.0)
    for (std::int64_t k = begin; k < std::min(end, kick_end); ++k) {
      vx[k] += fx[k] * inverse_mass[k] * kick_time;
      vy[k] += fy[k] * inverse_mass[k] * kick_time;
      w[k] += torque[k] * inverse_inertia[k] * kick_time;
    }
}

// Adds record r to sum if keep, else +0 (the bits masked: no branch).
typedef long long RecordBits __attribute__((vector_size(kRecordDoubles * sizeof(double))));
inline void add_record_if(Record& sum, const double* r, bool keep) {
  Record v;
  std::memcpy(&v, r, sizeof v);
  const RecordBits mask = RecordBits{} - static_cast<long long>(keep);  // all ones where kept
  sum += (Record)((RecordBits)v & mask);
}

// What the gather's steps share: the gather's places, the particles' arrays.
struct GatherView {
  const std::int32_t* slot_base;
  const std::int32_t* pair_count_of;
  const std::int32_t* overflow_begin;
  std::int64_t overflow_at;
  std::int64_t kick_end;
  double kick_time;
  const double *inverse_mass, *inverse_inertia;
  double *fx, *fy, *torque, *vx, *vy, *w;
};

// Without a ring (one area, each particle's slots at kSlots k, never another's, the unused ones
// zero since the list was built): particles [begin, end) sum their records, the slots in order,
// then any overflow; then the half-kick. Each clone (one per instruction set, chosen when the
// program loads) adds a record with one 256-bit add (AVX2, AVX-512) or two 128-bit ones: the same
// IEEE operations per component. (No mask, no slot places to load: a few % of a step at 3820.)
[[gnu::target_clones("avx512f", "avx2", "default")]] void gather_plain(
    const double* __restrict records, const std::int32_t* __restrict overflow_begin, std::int64_t overflow_at,
    std::int64_t begin, std::int64_t end, std::int64_t kick_end, double kick_time,
    const double* __restrict inverse_mass, const double* __restrict inverse_inertia, double* __restrict fx,
    double* __restrict fy, double* __restrict torque, double* __restrict vx, double* __restrict vy,
    double* __restrict w) {
  constexpr std::int64_t kSlotDoubles = kRecordDoubles * PairGather::kSlots;
  const double* overflow = records + kRecordDoubles * overflow_at;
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
  half_kick(begin, end, kick_end, kick_time, inverse_mass, inverse_inertia, fx, fy, torque, vx, vy, w);
}

// Ringed: particles [begin, end), all of whose records are in `area`: each sums its records (PairGather),
// its slots in order (those past its pair count masked: they may hold another particle's), then
// any overflow; then the half-kick.
[[gnu::target_clones("avx512f", "avx2", "default")]] void gather_own(const GatherView& v,
                                                                     const double* __restrict area,
                                                                     std::int64_t begin, std::int64_t end) {
  const double* overflow = area + kRecordDoubles * v.overflow_at;
  for (std::int64_t k = begin; k < end; ++k) {
    Record sum{};
    const double* slots = area + kRecordDoubles * static_cast<std::int64_t>(v.slot_base[k]);
    const std::int32_t count = v.pair_count_of[k];
    for (int slot = 0; slot < PairGather::kSlots; ++slot)
      add_record_if(sum, slots + kRecordDoubles * slot, slot < count);
    for (std::int64_t e = v.overflow_begin[k]; e < v.overflow_begin[k + 1]; ++e)
      add_record(sum, overflow + kRecordDoubles * e);
    v.fx[k] = sum[0];
    v.fy[k] = sum[1];
    v.torque[k] = sum[2];
  }
  half_kick(begin, end, v.kick_end, v.kick_time, v.inverse_mass, v.inverse_inertia, v.fx, v.fy, v.torque, v.vx, v.vy,
            v.w);
}

// The first and one past the last pair of particle k (its pairs as j come first: i < k).
inline std::pair<std::int64_t, std::int64_t> pairs_of_particle(const PairIndex& x, std::int64_t k) {
  const bool as_j = x.second_begin[k] < x.second_begin[k + 1], as_i = x.first_begin[k] < x.first_begin[k + 1];
  if (!as_j && !as_i) return {0, 0};
  return {as_j ? x.second_pairs[x.second_begin[k]] : x.first_begin[k],
          as_i ? x.first_begin[k + 1] : x.second_pairs[x.second_begin[k + 1] - 1] + 1};
}

// Ringed: particles [begin, end), some of whose pairs run on other threads: the ring slots that
// this thread's pairs [pairs_begin, pairs_end) wrote are copied to handed_over (each particle's
// own places; each slot has one pair, so no two threads write the same one). Far slots and the
// overflow stay in the area: their places are their own.
void hand_over(const GatherView& v, const PairGather& g, const double* __restrict area, double* __restrict handed_over,
               std::int64_t begin, std::int64_t end, std::int64_t pairs_begin, std::int64_t pairs_end) {
  for (std::int64_t k = begin; k < end; ++k) {
    if (g.far[k]) continue;
    const std::int64_t used = std::min<std::int64_t>(v.pair_count_of[k], PairGather::kSlots);
    const double* from = area + kRecordDoubles * static_cast<std::int64_t>(v.slot_base[k]);
    double* to = handed_over + kRecordDoubles * PairGather::kSlots * k;
    const auto [first, last] = pairs_of_particle(g.index, k);
    if (first >= pairs_begin && last <= pairs_end) {  // all its pairs this thread's (most)
      std::memcpy(to, from, sizeof(double) * kRecordDoubles * used);
      continue;
    }
    for (std::int64_t r = 0; r < used; ++r) {
      const std::int64_t p = g.slot_pair(k, r);
      if (p >= pairs_begin && p < pairs_end)
        std::memcpy(to + kRecordDoubles * r, from + kRecordDoubles * r, sizeof(double) * kRecordDoubles);
    }
  }
}

// Ringed, after the barrier: particles [begin, end) read each record where the thread that ran its
// pair left it (a ring slot in handed_over; a far slot or the overflow in that thread's area),
// in their sums' order; then the half-kick. bounds: each thread's first pair, then the list's end.
void gather_shared(const GatherView& v, const PairGather& g, const double* areas, std::int64_t area_doubles,
                   const double* __restrict handed_over, const std::int64_t* bounds, int threads, std::int64_t begin,
                   std::int64_t end) {
  const auto area_of = [&](std::int64_t r, std::int64_t k) {  // the area of the thread that ran k's record r's pair
    const std::int64_t p = g.slot_pair(k, r);
    return areas + area_doubles * (std::upper_bound(bounds, bounds + threads + 1, p) - bounds - 1);
  };
  for (std::int64_t k = begin; k < end; ++k) {
    Record sum{};
    const std::int64_t count = v.pair_count_of[k];
    if (g.far[k])
      for (std::int64_t r = 0; r < std::min<std::int64_t>(count, PairGather::kSlots); ++r)
        add_record(sum, area_of(r, k) + kRecordDoubles * (static_cast<std::int64_t>(v.slot_base[k]) + r));
    else  // every ring slot is in handed_over, whoever ran its pair
      for (int slot = 0; slot < PairGather::kSlots; ++slot)
        add_record_if(sum, handed_over + kRecordDoubles * (PairGather::kSlots * k + slot), slot < count);
    for (std::int64_t r = PairGather::kSlots; r < count; ++r)
      add_record(sum, area_of(r, k) + kRecordDoubles * (v.overflow_at + v.overflow_begin[k] + r - PairGather::kSlots));
    v.fx[k] = sum[0];
    v.fy[k] = sum[1];
    v.torque[k] = sum[2];
  }
  half_kick(begin, end, v.kick_end, v.kick_time, v.inverse_mass, v.inverse_inertia, v.fx, v.fy, v.torque, v.vx, v.vy,
            v.w);
}
}  // namespace

void PairGather::ensure_areas(int threads) {
  const std::size_t needed = static_cast<std::size_t>(kRecordDoubles * area_records * (ringed() ? std::max(threads, 1) : 1));
  if (areas.size() < needed) areas.resize(needed, 0.0);
}

void PairGather::build(const PairList& pairs, std::size_t n, std::vector<std::int32_t>& record_i,
                       std::vector<std::int32_t>& record_j, std::int64_t near_span_wanted) {
  const std::size_t m = pairs.size();
  const std::int64_t nn = static_cast<std::int64_t>(n);
  // (the areas this workspace had)
  const int threads = area_records > 0 ? static_cast<int>(areas.size() / (kRecordDoubles * area_records)) : 1;
  // Checked first, so that a list refused leaves the gather as it was.
  PairIndex fresh;
  fresh.build(pairs, n);
  for (std::size_t p = 0; p < m; ++p)  // (the ring's windows rest on it: a pair's j lies at or past its i)
    if (pairs.j[p] <= pairs.i[p]) throw std::invalid_argument("PairGather: a pair whose j is not past its i");
  std::vector<std::int32_t> counts(n);  // each particle's pairs
  std::int64_t overflow_records = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const std::int64_t count =
        (fresh.first_begin[k + 1] - fresh.first_begin[k]) + (fresh.second_begin[k + 1] - fresh.second_begin[k]);
    counts[k] = static_cast<std::int32_t>(count);  // (kept only if the check below passes)
    overflow_records += std::max<std::int64_t>(0, count - kSlots);
  }
  if (kSlots * nn + overflow_records >= (std::int64_t{1} << 31))
    throw std::length_error("more than 2^31 force records: the gather's 32-bit indices overflow");
  index = std::move(fresh);
  // The ring pays only where the records of all particles would not stay in cache (on the VM of
  // session 12 it cost ~10 % at 1064 and ~5 % at 15 960 particles and saved ~10 % at 63 840;
  // docs/PERFORMANCE.md), and where at most 1/8 of the particles are far at the widest span (in a
  // system not numbered along rows, every area would hold most of the old records). A near span
  // asked for (tests) rings any size; a negative one (tests) rings none.
  near_span = 0;
  ring = nn;
  std::vector<std::int64_t> reach_back;  // how far back each particle's pairs as j reach
  const bool large = kRecordDoubles * sizeof(double) * kSlots * n > kRingAboveBytes;
  if (near_span_wanted > 0 || (near_span_wanted == 0 && large)) {
    reach_back.assign(n, 0);
    for (std::size_t p = 0; p < m; ++p)
      reach_back[pairs.j[p]] = std::max<std::int64_t>(reach_back[pairs.j[p]], pairs.j[p] - pairs.i[p]);
    std::int64_t chunk_span = 0;  // the most particles one chunk's pairs span
    for (std::size_t c = 0; c < m; c += kChunk)
      chunk_span = std::max<std::int64_t>(chunk_span, pairs.i[std::min(m, c + kChunk) - 1] - pairs.i[c]);
    const auto far_count = [&](std::int64_t span) {
      return std::count_if(reach_back.begin(), reach_back.end(), [&](std::int64_t r) { return r > span; });
    };
    near_span = near_span_wanted;
    if (near_span <= 0)
      for (near_span = 64; near_span < 1024 && far_count(near_span) * 8 > nn;) near_span *= 2;
    // Written but not yet read, at any moment of a thread's pass: particles within
    // [first particle of the current chunk - 2 kBlock, last one + near_span] (its blocks are read
    // in order, as soon as their last pair has run). The ring is longer, so that no two of them
    // share a place; it keeps a margin of 2 kBlock more.
    if (near_span_wanted > 0 || far_count(near_span) * 8 <= nn)
      ring = std::min(chunk_span + near_span + 4 * kBlock + 1, nn);
  }
  // Without a ring (ring = n) every particle's slots are its own, in one area.
  const bool ringed = ring < nn;
  slot_base.assign(n, 0);
  far.assign(n, 0);
  std::int64_t far_particles = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const std::int64_t kk = static_cast<std::int64_t>(k);
    far[k] = ringed && reach_back[k] > near_span;
    slot_base[k] = static_cast<std::int32_t>(kSlots * (!ringed ? kk : far[k] ? ring + far_particles++ : kk % ring));
  }
  overflow_at = kSlots * (ringed ? ring + far_particles : nn);
  pair_count_of = std::move(counts);
  record_i.resize(m);
  record_j.resize(m);
  overflow_begin.assign(n + 1, 0);
  std::int32_t overflowing = 0;
  for (std::size_t k = 0; k < n; ++k) {
    int used = 0;
    const auto next_record = [&]() -> std::int32_t {
      if (used < kSlots) return slot_base[k] + used++;
      return static_cast<std::int32_t>(overflow_at + overflowing++);
    };
    for (std::int64_t p = index.first_begin[k]; p < index.first_begin[k + 1]; ++p) record_i[p] = next_record();
    for (std::int64_t q = index.second_begin[k]; q < index.second_begin[k + 1]; ++q)
      record_j[index.second_pairs[q]] = next_record();
    overflow_begin[k + 1] = overflowing;
  }
  const std::int64_t blocks = (nn + kBlock - 1) / kBlock;
  block_first_pair.assign(blocks, std::numeric_limits<std::int64_t>::max());
  block_end_pair.assign(blocks, 0);
  for (std::int64_t k = 0; k < nn; ++k) {
    const auto [first, end] = pairs_of_particle(index, k);
    if (first == end) continue;  // (no pairs)
    block_first_pair[k / kBlock] = std::min(block_first_pair[k / kBlock], first);
    block_end_pair[k / kBlock] = std::max(block_end_pair[k / kBlock], end);
  }
  area_records = (overflow_at + overflow_records + 1) / 2 * 2;
  areas.assign(0, 0.0);
  ensure_areas(threads);
  handed_over.assign(ringed ? static_cast<std::size_t>(kRecordDoubles * kSlots * nn) : 0, 0.0);
  pair_count = m;
}

void attach_workspace(const SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  const Grains& g = s.grains;
  const std::size_t n = g.size(), m = s.pairs.size();
  std::vector<std::int32_t> record_i, record_j;
  ws.gather.build(s.pairs, n, record_i, record_j, ws.near_span);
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
                        pl.xi.data(), ws.gather.area(0), s.lx, law.k_n, law.k_t, law.mu_p, law.dt};
}

ForcePass::ForcePass(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time,
                     int threads)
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
  if (threads > kMaxTeam) throw std::length_error("ForcePass: more than 1024 threads");
  ws.gather.ensure_areas(threads);
  data_ = pair_kernel_data(s, law, ws);
  pair_details_ = PairDetails{ws.pair_fn.data(), ws.pair_ft.data(), ws.pair_ut.data(), ws.pair_fx.data(),
                              ws.pair_fy.data(), reinterpret_cast<unsigned char*>(ws.pair_state.data())};
  ws.balance.prepare(threads);
}

void ForcePass::run_in_team(int t, int threads) {
  ForceWorkspace& ws = ws_;
  Grains& g = s_.grains;
  PairGather& pg = ws.gather;
  const std::int64_t m = static_cast<std::int64_t>(s_.pairs.size());
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  const auto started = std::chrono::steady_clock::now();
  const auto pairs_of = [&](int u) {  // thread u's pairs: whole chunks
    const auto [c_begin, c_end] = ws.balance.range(u, threads, nchunks_, 1);
    return std::make_pair(std::min(m, c_begin * kChunk), std::min(m, c_end * kChunk));
  };
  const auto [c_begin, c_end] = ws.balance.range(t, threads, nchunks_, 1);
  const auto [k_begin, k_end] = ws.balance.range(t, threads, n, PairGather::kBlock);
  const auto [pairs_begin, pairs_end] = pairs_of(t);
  const std::int64_t b_begin = k_begin / PairGather::kBlock;
  const std::int64_t b_end = (k_end + PairGather::kBlock - 1) / PairGather::kBlock;
  const bool ringed = pg.ringed();
  PairKernelData data = data_;
  double* const area = pg.area(ringed ? t : 0);
  data.records = area;
  const GatherView view{pg.slot_base.data(), pg.pair_count_of.data(), pg.overflow_begin.data(), pg.overflow_at,
                        s_.bulk_count, kick_time_, ws.inverse_mass.data(), ws.inverse_inertia.data(), g.fx.data(),
                        g.fy.data(), g.torque.data(), g.vx.data(), g.vy.data(), g.w.data()};
  const auto particles = [&](std::int64_t b) {
    return std::make_pair(b * PairGather::kBlock, std::min(n, (b + 1) * PairGather::kBlock));
  };
  const auto gather = [&](std::int64_t begin, std::int64_t end) {  // ringed: all their records in this thread's area
    if (ringed)
      gather_own(view, area, begin, end);
    else
      gather_plain(area, pg.overflow_begin.data(), pg.overflow_at, begin, end, s_.bulk_count, kick_time_,
                   ws.inverse_mass.data(), ws.inverse_inertia.data(), g.fx.data(), g.fy.data(), g.torque.data(),
                   g.vx.data(), g.vy.data(), g.w.data());
  };
  // Block b is this thread's to gather as soon as its last pair has run if it is among this
  // thread's particles, all bulk grains, and all its pairs are this thread's: it then reads only
  // records this thread wrote, and no other thread reads its particles' values. (Each wall's
  // grains are gathered after the barrier by the thread that drifts the wall and ran their pairs.)
  const std::int64_t nb = s_.bulk_count;
  const auto own = [&](std::int64_t b) {
    return b >= b_begin && b < b_end && particles(b).second <= nb && pg.block_first_pair[b] >= pairs_begin &&
           pg.block_end_pair[b] <= pairs_end;
  };
  // In order: this thread's particles' blocks and (ringed) the blocks its pairs write in its ring
  // (particles up to near_span past its last pair's i), each once this thread's last pair of it
  // has run: gathered if own, else (ringed) its records handed over. In order, so that the
  // particles written and not yet read stay within the ring's span (PairGather::build).
  std::int64_t window_begin = b_begin, window_end = b_end;
  if (ringed && pairs_begin < pairs_end) {
    window_begin = std::min(window_begin, static_cast<std::int64_t>(s_.pairs.i[pairs_begin]) / PairGather::kBlock);
    const std::int64_t last = std::min(n - 1, s_.pairs.i[pairs_end - 1] + pg.near_span);
    window_end = std::max(window_end, last / PairGather::kBlock + 1);
  }
  std::int64_t next = window_begin;
  const auto settle_ready = [&](std::int64_t pairs_done) {
    for (; next < window_end; ++next) {
      const bool mine = own(next);
      if (!mine && !ringed) continue;  // (one area: read after the barrier, where it is)
      if (std::min(pg.block_end_pair[next], pairs_end) > pairs_done) return;
      if (mine) {
        const auto [begin, end] = particles(next);
        gather(begin, end);
      } else {
        const auto [begin, end] = particles(next);
        hand_over(view, pg, area, pg.handed_over.data(), begin, end, pairs_begin, pairs_end);
      }
    }
  };
  settle_ready(pairs_begin);
  for (std::int64_t c = c_begin; c < c_end; ++c) {
    LaneSums sums;
    const std::int64_t chunk_end = std::min(m, (c + 1) * kChunk);
    run_pair_kernel(ws.kernel, data, c * kChunk, chunk_end, sums, details_ ? &pair_details_ : nullptr);
    const RangeSums r = reduce(sums);
    ws.chunk_dissipation_collisional[c] = r.dissipation_collisional;
    ws.chunk_dissipation_sliding[c] = r.dissipation_sliding;
    ws.chunk_spring_change[c] = r.sliding_spring_energy_change;
    settle_ready(chunk_end);
  }
  settle_ready(pairs_end);  // (ringed: all of the window, every block's last pair of this thread has run)
  const auto pairs_done = std::chrono::steady_clock::now();
  ws.phases.mark(t, StepPhase::kPairs);
  step_barrier(ws, threads);
  ws.phases.mark(t, StepPhase::kWaitAfterPairs);
  // Now that every thread has run its pairs (and handed its records over): this thread's bulk
  // grains in blocks that share a pair with another thread's range (its edges), and the grains of
  // the walls it drifts, with the walls' totals (so a wall's values stay on one thread's core).
  const auto gather_started = std::chrono::steady_clock::now();
  std::int64_t bounds[kMaxTeam + 1];
  if (ringed)
    for (int u = 0; u <= threads; ++u) bounds[u] = u < threads ? pairs_of(u).first : m;
  const auto gather_after_barrier = [&](std::int64_t begin, std::int64_t end) {
    if (ringed)
      gather_shared(view, pg, pg.area(0), kRecordDoubles * pg.area_records, pg.handed_over.data(), bounds, threads,
                    begin, end);
    else
      gather(begin, end);
  };
  for (std::int64_t b = b_begin; b < b_end; ++b) {
    const auto [begin, end] = particles(b);
    if (!own(b) && begin < nb) gather_after_barrier(begin, std::min(end, nb));
  }
  for (int wall = 0; wall < 2; ++wall) {
    if (t != wall_thread(wall, threads)) continue;
    const std::int64_t begin = s_.first_wall_grain(wall), end = begin + s_.wall_count;
    gather_after_barrier(begin, end);
    double fx = 0, fy = 0;
    for (std::int64_t k = begin; k < end; ++k) {
      fx += g.fx[k];
      fy += g.fy[k];
    }
    s_.walls[wall].force_x = fx;
    s_.walls[wall].force_y = fy;
  }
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
  return totals;
}

ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time) {
  ForcePass pass(s, law, ws, details, kick_time, team_size());
  ws.barrier.reset(team_size());
  run_in_parallel([&](int t, int threads) { pass.run_in_team(t, threads); });
  return pass.finish();
}

}  // namespace granflow
