#pragma once
// The contact law of DESIGN.md §2, as a pure function of geometry, velocities, parameters and
// the tangential history spring. The same law serves grain–grain and grain–wall contacts.
#include <algorithm>
#include <cmath>

#include "parameters.hpp"

namespace granflow {

struct ContactLaw {
  double k_n = 1.0;             // normal stiffness (force per unit overlap)
  double k_t = 0.5;             // tangential stiffness, k_n / 2
  double mu_p = 0.0;            // Coulomb coefficient
  double damping_factor = 0.0;  // g_n = damping_factor * sqrt(m_eff) = 2 beta sqrt(m_eff k_n)
  double dt = 0.06;             // time step, for the history spring

  static ContactLaw from(const Parameters& p);
  // g_n for a pair of effective mass m_eff (m_i m_j / (m_i + m_j); a wall grain counts as M).
  double damping_coefficient(double m_eff) const { return damping_factor * std::sqrt(m_eff); }
  // beta = -ln e / sqrt(pi^2 + ln^2 e): the damping ratio that gives restitution e head-on.
  static double damping_ratio(double restitution);
};

enum class ContactState : unsigned char { kOpen = 0, kRolling = 1, kSliding = 2 };

struct ContactResult {
  double fx = 0, fy = 0;          // force on j (on i it is opposite)
  double torque_i = 0, torque_j = 0;
  double f_n = 0, f_t = 0;        // normal and tangential components of the force on j
  double u_n = 0, u_t = 0;        // relative velocity of j w.r.t. i at the contact, along n and t
  double dissipation_collisional = 0;  // g_n U_N^2 (+ g_t U_T^2 when rolling), a power
  double dissipation_sliding = 0;      // -f_T U_T when sliding, a power
  // Change of the history spring's energy k_t xi^2 / 2 in a sliding step. Paper Eq. 3 counts all
  // of -f_T U_T as dissipated; the part released from (or stored in) the spring while sliding is
  // this; the energy bookkeeping needs it to close (docs/PHYSICS.md).
  double sliding_spring_energy_change = 0;
  ContactState state = ContactState::kOpen;
};

// dx, dy: r_j - r_i (minimum image). dvx, dvy: v_j - v_i. w_i, w_j: angular velocities.
// g_n: the pair's normal damping coefficient, law.damping_coefficient(m_eff). xi: the history
// spring, updated in place (reset to 0 when the contact is open).
//
// Lever arms: the torques act at the contact point, half-way through the overlap, at distances
// l_i = R_i - delta/2 and l_j = R_j - delta/2 from the centres (l_i + l_j = |r_ij|), and U uses
// the same arms. This keeps angular momentum exactly conserved and the power of the contact
// forces exactly f_N U_N + f_T U_T; DESIGN.md writes R_i, which differs by delta/(2R) <= Delta.
inline ContactResult evaluate_contact(const ContactLaw& law, double dx, double dy, double r_i, double r_j, double dvx,
                                      double dvy, double w_i, double w_j, double g_n, double& xi) {
  ContactResult c;
  const double dist2 = dx * dx + dy * dy;
  const double reach = r_i + r_j;
  if (dist2 >= reach * reach) {
    xi = 0.0;  // an open contact forgets its history
    return c;
  }
  const double dist = std::sqrt(dist2);
  const double inv_dist = 1.0 / dist;
  const double nx = dx * inv_dist, ny = dy * inv_dist;
  const double tx = -ny, ty = nx;
  const double overlap = reach - dist;
  const double l_i = r_i - 0.5 * overlap, l_j = r_j - 0.5 * overlap;
  c.u_n = dvx * nx + dvy * ny;
  c.u_t = dvx * tx + dvy * ty - (l_i * w_i + l_j * w_j);
  c.f_n = law.k_n * overlap - g_n * c.u_n;
  c.dissipation_collisional = g_n * c.u_n * c.u_n;
  c.state = ContactState::kRolling;
  if (law.mu_p > 0.0) {
    const double g_t = 0.5 * g_n;
    const double xi_before = xi;
    xi += c.u_t * law.dt;
    double f_t = -law.k_t * xi - g_t * c.u_t;
    const double cap = law.mu_p * std::max(c.f_n, 0.0);
    if (std::abs(f_t) > cap) {
      c.state = ContactState::kSliding;
      f_t = std::copysign(cap, f_t);
      xi = -f_t / law.k_t;  // Cundall–Strack: the spring holds the Coulomb force
      c.dissipation_sliding = -f_t * c.u_t;
      c.sliding_spring_energy_change = 0.5 * law.k_t * (xi * xi - xi_before * xi_before);
    } else {
      c.dissipation_collisional += g_t * c.u_t * c.u_t;
    }
    c.f_t = f_t;
  } else {
    xi = 0.0;  // frictionless: no tangential force at all, and no contact counts as sliding
  }
  c.fx = c.f_n * nx + c.f_t * tx;
  c.fy = c.f_n * ny + c.f_t * ty;
  c.torque_i = -l_i * c.f_t;
  c.torque_j = -l_j * c.f_t;
  return c;
}

}  // namespace granflow
