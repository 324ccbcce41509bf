#pragma once
// The plain, obviously-correct force loop: the oracle the fast one (sim/forces.cpp) is tested
// against. One pass over the pairs in order, forces added straight onto the particles.
#include <vector>

#include "contact_law.hpp"
#include "state.hpp"

namespace granflow::testing {

struct ReferenceForces {
  std::vector<double> fx, fy, torque;  // per particle
  std::vector<double> xi;              // per pair, after the update
  std::vector<ContactState> state;     // per pair
  double dissipation_collisional = 0, dissipation_sliding = 0;
};

inline ReferenceForces reference_forces(const SimState& s, const ContactLaw& law) {
  const Grains& g = s.grains;
  ReferenceForces out;
  out.fx.assign(g.size(), 0.0);
  out.fy.assign(g.size(), 0.0);
  out.torque.assign(g.size(), 0.0);
  out.xi.assign(s.pairs.xi.begin(), s.pairs.xi.end());
  out.state.assign(s.pairs.size(), ContactState::kOpen);
  for (std::size_t p = 0; p < s.pairs.size(); ++p) {
    const int i = s.pairs.i[p], j = s.pairs.j[p];
    double dx = g.x[j] - g.x[i];
    if (dx > s.lx / 2) dx -= s.lx;
    if (dx < -s.lx / 2) dx += s.lx;
    const double dy = g.y[j] - g.y[i];
    const double m_eff = g.mass[i] * g.mass[j] / (g.mass[i] + g.mass[j]);
    const ContactResult r = evaluate_contact(law, dx, dy, g.radius[i], g.radius[j], g.vx[j] - g.vx[i], g.vy[j] - g.vy[i],
                                             g.w[i], g.w[j], law.damping_coefficient(m_eff), out.xi[p]);
    out.fx[j] += r.fx;
    out.fy[j] += r.fy;
    out.fx[i] -= r.fx;
    out.fy[i] -= r.fy;
    out.torque[i] += r.torque_i;
    out.torque[j] += r.torque_j;
    out.state[p] = r.state;
    out.dissipation_collisional += r.dissipation_collisional;
    out.dissipation_sliding += r.dissipation_sliding;
  }
  return out;
}

}  // namespace granflow::testing
