#include "forces.hpp"

#include "periodic.hpp"

namespace granflow {

namespace {
constexpr std::int64_t kChunk = 256;  // pairs per reduction chunk, independent of threads
}

void attach_workspace(const SimState& s, const ContactLaw& law, ForceWorkspace& ws) {
  const Grains& g = s.grains;
  const std::size_t n = g.size(), m = s.pairs.size();
  ws.index.build(s.pairs, n);
  ws.inverse_mass.resize(n);
  ws.inverse_inertia.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    ws.inverse_mass[k] = 1.0 / g.mass[k];
    ws.inverse_inertia[k] = 2.0 / (g.mass[k] * g.radius[k] * g.radius[k]);
  }
  ws.pair_damping.resize(m);
  for (std::size_t p = 0; p < m; ++p) {
    const std::int32_t i = s.pairs.i[p], j = s.pairs.j[p];
    ws.pair_damping[p] = law.damping_coefficient(g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]));
  }
}

ForceTotals compute_forces(SimState& s, const ContactLaw& law, ForceWorkspace& ws, bool details, double kick_time) {
  Grains& g = s.grains;
  PairList& pl = s.pairs;
  const std::int64_t m = static_cast<std::int64_t>(pl.size());
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  const double lx = s.lx;
  ws.pair_force.resize(m);
  if (details) {
    for (auto* v : {&ws.pair_fn, &ws.pair_ft, &ws.pair_ut, &ws.pair_fx, &ws.pair_fy}) v->resize(m);
    ws.pair_state.resize(m);
  }
  const std::int64_t nchunks = (m + kChunk - 1) / kChunk;
  ws.chunk_dissipation_collisional.resize(nchunks);
  ws.chunk_dissipation_sliding.resize(nchunks);
  ws.chunk_spring_change.resize(nchunks);
  const double* x = g.x.data();
  const double* y = g.y.data();
  const double* vx = g.vx.data();
  const double* vy = g.vy.data();
  const double* w = g.w.data();
  const double* radius = g.radius.data();
  const std::int32_t* pi = pl.i.data();
  const std::int32_t* pj = pl.j.data();
  double* xi = pl.xi.data();
  const double* damping = ws.pair_damping.data();
  PairForce* out = ws.pair_force.data();

#pragma omp parallel
  {
#pragma omp for schedule(static)
    for (std::int64_t c = 0; c < nchunks; ++c) {
      double dc = 0, ds = 0, de = 0;
      const std::int64_t end = std::min(m, (c + 1) * kChunk);
      for (std::int64_t p = c * kChunk; p < end; ++p) {
        const std::int32_t i = pi[p], j = pj[p];
        const double dx = minimum_image(x[j] - x[i], lx);
        const double dy = y[j] - y[i];
        const double reach = radius[i] + radius[j];
        if (dx * dx + dy * dy >= reach * reach) {  // open: the common case, kept cheap
          xi[p] = 0.0;
          out[p] = PairForce{0.0, 0.0, 0.0, 0.0};
          if (details) {
            ws.pair_state[p] = ContactState::kOpen;
            ws.pair_fn[p] = ws.pair_ft[p] = ws.pair_ut[p] = ws.pair_fx[p] = ws.pair_fy[p] = 0.0;
          }
          continue;
        }
        const ContactResult r = evaluate_contact(law, dx, dy, radius[i], radius[j], vx[j] - vx[i], vy[j] - vy[i], w[i],
                                                 w[j], damping[p], xi[p]);
        out[p] = PairForce{r.fx, r.fy, r.torque_i, r.torque_j};
        dc += r.dissipation_collisional;
        ds += r.dissipation_sliding;
        de += r.sliding_spring_energy_change;
        if (details) {
          ws.pair_fn[p] = r.f_n;
          ws.pair_ft[p] = r.f_t;
          ws.pair_ut[p] = r.u_t;
          ws.pair_fx[p] = r.fx;
          ws.pair_fy[p] = r.fy;
          ws.pair_state[p] = r.state;
        }
      }
      ws.chunk_dissipation_collisional[c] = dc;
      ws.chunk_dissipation_sliding[c] = ds;
      ws.chunk_spring_change[c] = de;
    }
    // Each particle sums its own contacts: first those where it is i, then where it is j.
    const std::int64_t* first = ws.index.first_begin.data();
    const std::int64_t* second = ws.index.second_begin.data();
    const std::int64_t* second_pairs = ws.index.second_pairs.data();
    const double* inverse_mass = ws.inverse_mass.data();
    const double* inverse_inertia = ws.inverse_inertia.data();
    const bool kick = kick_time > 0.0;
    const std::int64_t nb = s.bulk_count;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < n; ++k) {
      double fx = 0, fy = 0, t = 0;
      for (std::int64_t p = first[k]; p < first[k + 1]; ++p) {
        fx -= out[p].fx;
        fy -= out[p].fy;
        t += out[p].torque_i;
      }
      for (std::int64_t q = second[k]; q < second[k + 1]; ++q) {
        const PairForce& f = out[second_pairs[q]];
        fx += f.fx;
        fy += f.fy;
        t += f.torque_j;
      }
      g.fx[k] = fx;
      g.fy[k] = fy;
      g.torque[k] = t;
      if (kick && k < nb) {
        g.vx[k] += fx * inverse_mass[k] * kick_time;
        g.vy[k] += fy * inverse_mass[k] * kick_time;
        g.w[k] += t * inverse_inertia[k] * kick_time;
      }
    }
  }

  ForceTotals totals;
  for (std::int64_t c = 0; c < nchunks; ++c) {
    totals.dissipation_collisional += ws.chunk_dissipation_collisional[c];
    totals.dissipation_sliding += ws.chunk_dissipation_sliding[c];
    totals.sliding_spring_energy_change += ws.chunk_spring_change[c];
  }
  for (int wall = 0; wall < 2; ++wall) {
    double fx = 0, fy = 0;
    const std::int64_t begin = s.bulk_count + static_cast<std::int64_t>(wall) * s.wall_count;
    for (std::int64_t k = begin; k < begin + s.wall_count; ++k) {
      fx += g.fx[k];
      fy += g.fy[k];
    }
    s.walls[wall].force_x = fx;
    s.walls[wall].force_y = fy;
  }
  return totals;
}

}  // namespace granflow
