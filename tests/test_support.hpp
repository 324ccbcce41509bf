#pragma once
// Small hand-built states for physics tests: a few bulk grains, walls without grains far away;
// and a small sheared packing with walls.
#include <cmath>
#include <cstring>
#include <numbers>
#include <vector>

#include "contact_law.hpp"
#include "forces.hpp"
#include "integrator.hpp"
#include "parameters.hpp"
#include "protocol.hpp"
#include "state.hpp"

namespace granflow::testing {

struct GrainSpec {
  double x, y, vx, vy, w, radius;
};

// Bit for bit (memcmp: +0 and -0 differ, and equal NaNs agree; no memcmp of empty vectors, whose
// data() may be null).
template <class T, class A>
bool same_bits(const std::vector<T, A>& a, const std::vector<T, A>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}
inline bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

inline double grain_mass(double radius) { return mass_density() * std::numbers::pi * radius * radius; }

// A state of free grains: no wall grains, walls massive, far away and unforced.
inline SimState free_grains(const std::vector<GrainSpec>& specs, double lx = 100.0) {
  SimState s;
  s.bulk_count = static_cast<std::int32_t>(specs.size());
  s.wall_count = 0;
  s.lx = lx;
  s.grains.resize(specs.size());
  for (std::size_t k = 0; k < specs.size(); ++k) {
    const GrainSpec& g = specs[k];
    s.grains.x[k] = g.x;
    s.grains.y[k] = g.y;
    s.grains.vx[k] = g.vx;
    s.grains.vy[k] = g.vy;
    s.grains.w[k] = g.w;
    s.grains.radius[k] = g.radius;
    s.grains.mass[k] = grain_mass(g.radius);
  }
  for (Wall& w : s.walls) {
    w.mass = 1.0;
    w.y = 0.0;
  }
  s.walls[1].y = 1.0;
  return s;
}

inline ContactLaw law_for(double mu_p, double restitution, double dt_factor = 0.06) {
  Parameters p;
  p.mu_p = mu_p;
  p.restitution = restitution;
  p.dt_factor = dt_factor;
  return ContactLaw::from(p);
}

inline double kinetic_energy(const SimState& s) {
  double e = 0;
  for (std::int32_t k = 0; k < s.bulk_count; ++k) {
    const auto& g = s.grains;
    e += 0.5 * g.mass[k] * (g.vx[k] * g.vx[k] + g.vy[k] * g.vy[k]) +
         0.25 * g.mass[k] * g.radius[k] * g.radius[k] * g.w[k] * g.w[k];
  }
  return e;
}

// A small sheared packing with walls (300 grains, in production), prepared once per test program.
inline const Simulation& sheared_with_walls() {
  static const Simulation* sim = [] {
    Parameters p;
    p.grains = 300;
    p.delta = 1e-2;
    p.inertial_number = 0.05;
    p.pre_strain = 0.02;
    auto* s = new Simulation(p);
    while (s->state().protocol.stage != Stage::kProduction) s->step();
    return s;
  }();
  return *sim;
}

}  // namespace granflow::testing
