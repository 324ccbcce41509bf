#include "forces.hpp"

#include "periodic.hpp"

namespace granflow {

namespace {
constexpr std::int64_t kChunk = 2048;  // pairs per reduction chunk, independent of threads
}

ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details) {
  Grains& g = s.grains;
  PairList& pl = s.pairs;
  const std::int64_t m = static_cast<std::int64_t>(pl.size());
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  const double lx = s.lx;
  ws.pair_fx.resize(m);
  ws.pair_fy.resize(m);
  ws.pair_torque_i.resize(m);
  ws.pair_torque_j.resize(m);
  if (details) {
    ws.pair_fn.resize(m);
    ws.pair_ft.resize(m);
    ws.pair_ut.resize(m);
    ws.pair_state.resize(m);
  }
  const std::int64_t nchunks = (m + kChunk - 1) / kChunk;
  ws.chunk_dissipation_collisional.assign(nchunks, 0.0);
  ws.chunk_dissipation_sliding.assign(nchunks, 0.0);
  ws.chunk_spring_change.assign(nchunks, 0.0);

#pragma omp parallel
  {
#pragma omp for schedule(static)
    for (std::int64_t c = 0; c < nchunks; ++c) {
      double dc = 0, ds = 0, de = 0;
      const std::int64_t end = std::min(m, (c + 1) * kChunk);
      for (std::int64_t p = c * kChunk; p < end; ++p) {
        const std::int32_t i = pl.i[p], j = pl.j[p];
        const double dx = minimum_image(g.x[j] - g.x[i], lx);
        const double dy = g.y[j] - g.y[i];
        const double m_eff = g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]);
        const ContactResult r = evaluate_contact(law, dx, dy, g.radius[i], g.radius[j], g.vx[j] - g.vx[i],
                                                 g.vy[j] - g.vy[i], g.w[i], g.w[j], m_eff, pl.xi[p]);
        ws.pair_fx[p] = r.fx;
        ws.pair_fy[p] = r.fy;
        ws.pair_torque_i[p] = r.torque_i;
        ws.pair_torque_j[p] = r.torque_j;
        dc += r.dissipation_collisional;
        ds += r.dissipation_sliding;
        de += r.sliding_spring_energy_change;
        if (details) {
          ws.pair_fn[p] = r.f_n;
          ws.pair_ft[p] = r.f_t;
          ws.pair_ut[p] = r.u_t;
          ws.pair_state[p] = r.state;
        }
      }
      ws.chunk_dissipation_collisional[c] = dc;
      ws.chunk_dissipation_sliding[c] = ds;
      ws.chunk_spring_change[c] = de;
    }
    // Each particle sums its own contacts: first those where it is i, then where it is j.
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < n; ++k) {
      double fx = 0, fy = 0, t = 0;
      for (std::int64_t p = ws.index.first_begin[k]; p < ws.index.first_begin[k + 1]; ++p) {
        fx -= ws.pair_fx[p];
        fy -= ws.pair_fy[p];
        t += ws.pair_torque_i[p];
      }
      for (std::int64_t q = ws.index.second_begin[k]; q < ws.index.second_begin[k + 1]; ++q) {
        const std::int64_t p = ws.index.second_pairs[q];
        fx += ws.pair_fx[p];
        fy += ws.pair_fy[p];
        t += ws.pair_torque_j[p];
      }
      g.fx[k] = fx;
      g.fy[k] = fy;
      g.torque[k] = t;
    }
  }

  ForceTotals totals;
  for (std::int64_t c = 0; c < nchunks; ++c) {
    totals.dissipation_collisional += ws.chunk_dissipation_collisional[c];
    totals.dissipation_sliding += ws.chunk_dissipation_sliding[c];
    totals.sliding_spring_energy_change += ws.chunk_spring_change[c];
  }
  for (int w = 0; w < 2; ++w) {
    double fx = 0, fy = 0;
    const std::int64_t first = s.bulk_count + static_cast<std::int64_t>(w) * s.wall_count;
    for (std::int64_t k = first; k < first + s.wall_count; ++k) {
      fx += g.fx[k];
      fy += g.fy[k];
    }
    s.walls[w].force_x = fx;
    s.walls[w].force_y = fy;
  }
  return totals;
}

}  // namespace granflow
