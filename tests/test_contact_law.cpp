// Binary collisions solved by hand: restitution, contact duration, energy and momentum
// conservation, Coulomb sliding and sticking, and the direction of friction.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "test_support.hpp"

namespace granflow {
namespace {

using testing::free_grains;
using testing::GrainSpec;
using testing::law_for;

struct CollisionRecord {
  SimState state;
  double contact_time = 0;       // interpolated time from first to last overlap crossing
  int contact_steps = 0;
  int sliding_steps = 0, rolling_steps = 0;
  int compressive_steps = 0, compressive_rolling_steps = 0;  // steps with f_N > 0
  double max_cap_error = 0;      // max | |f_T| - mu_p max(f_N,0) | over sliding steps, relative to f_N
  bool friction_opposed = true;  // f_T U_T <= 0 whenever sliding
  double max_momentum_error = 0, max_angular_momentum_error = 0;
};

double overlap_of(const SimState& s) {
  const double dx = s.grains.x[1] - s.grains.x[0], dy = s.grains.y[1] - s.grains.y[0];
  return s.grains.radius[0] + s.grains.radius[1] - std::sqrt(dx * dx + dy * dy);
}

void momenta(const SimState& s, double& px, double& py, double& lz) {
  px = py = lz = 0;
  for (int k = 0; k < 2; ++k) {
    const auto& g = s.grains;
    px += g.mass[k] * g.vx[k];
    py += g.mass[k] * g.vy[k];
    lz += g.mass[k] * (g.x[k] * g.vy[k] - g.y[k] * g.vx[k]) + 0.5 * g.mass[k] * g.radius[k] * g.radius[k] * g.w[k];
  }
}

// Two grains approach along x (with an optional tangential velocity) until they have separated
// again; the engine's own integrator and force loop do the work. Coordinates stay near the
// origin so that round-off in r x p stays at the level of the momenta themselves.
CollisionRecord collide(double r1, double r2, double speed, double tangential, double mu_p, double e,
                        double dt_factor = 0.06) {
  CollisionRecord rec;
  const double gap = 0.37 * speed * dt_factor;  // contact starts part-way through a step
  rec.state = free_grains({{1.0, 1.0, 0.5 * speed, 0.5 * tangential, 0.0, r1},
                           {1.0 + r1 + r2 + gap, 1.0, -0.5 * speed, -0.5 * tangential, 0.0, r2}});
  SimState& s = rec.state;
  const ContactLaw law = law_for(mu_p, e, dt_factor);
  ForceWorkspace ws;
  initialize_forces(s, law, ws, 0.3);
  double px0, py0, lz0;
  momenta(s, px0, py0, lz0);
  double p_scale = 0, l_scale = 0;
  for (int k = 0; k < 2; ++k) {
    const auto& g = s.grains;
    const double v = std::hypot(g.vx[k], g.vy[k]);
    p_scale += g.mass[k] * v;
    l_scale += g.mass[k] * std::hypot(g.x[k], g.y[k]) * v;
  }
  double prev = overlap_of(s);
  double t_start = -1, t_end = -1;
  for (int n = 1; n < 10'000'000; ++n) {
    advance(s, law, ws, 0.3, true);
    const double ov = overlap_of(s);
    const double t = n * law.dt;
    if (prev <= 0 && ov > 0) t_start = t - law.dt * ov / (ov - prev);
    if (prev > 0 && ov <= 0) t_end = t - law.dt * ov / (ov - prev);
    if (ov > 0 && !ws.pair_state.empty()) {
      ++rec.contact_steps;
      if (ws.pair_state[0] == ContactState::kSliding) {
        ++rec.sliding_steps;
        const double cap = mu_p * std::max(ws.pair_fn[0], 0.0);
        rec.max_cap_error = std::max(rec.max_cap_error, std::abs(std::abs(ws.pair_ft[0]) - cap) / std::abs(ws.pair_fn[0]));
        if (ws.pair_ft[0] * ws.pair_ut[0] > 0) rec.friction_opposed = false;
      } else if (ws.pair_state[0] == ContactState::kRolling) {
        ++rec.rolling_steps;
      }
      if (ws.pair_fn[0] > 0) {
        ++rec.compressive_steps;
        if (ws.pair_state[0] == ContactState::kRolling) ++rec.compressive_rolling_steps;
      }
    }
    double px, py, lz;
    momenta(s, px, py, lz);
    rec.max_momentum_error = std::max({rec.max_momentum_error, std::abs(px - px0) / p_scale, std::abs(py - py0) / p_scale});
    rec.max_angular_momentum_error = std::max(rec.max_angular_momentum_error, std::abs(lz - lz0) / l_scale);
    prev = ov;
    if (t_end > 0) break;  // separated: no force acts any more
  }
  rec.contact_time = t_end - t_start;
  return rec;
}

// An independent plain implementation of the scheme for two grains head-on along x: kick,
// drift, force with the half-step velocity, kick; the oracle for the engine at the default dt.
double reference_head_on_restitution(double r1, double r2, double speed, double e, double dt_factor) {
  const double m1 = testing::grain_mass(r1), m2 = testing::grain_mass(r2);
  const double m_eff = m1 * m2 / (m1 + m2);
  const double g_n = 2 * ContactLaw::damping_ratio(e) * std::sqrt(m_eff);
  const double dt = dt_factor, gap = 0.37 * speed * dt_factor;
  double x1 = 1.0, x2 = 1.0 + r1 + r2 + gap, v1 = 0.5 * speed, v2 = -0.5 * speed, f = 0;  // f: force on 2
  bool touched = false;
  for (int n = 0; n < 10'000'000; ++n) {
    v1 -= 0.5 * dt * f / m1;
    v2 += 0.5 * dt * f / m2;
    x1 += v1 * dt;
    x2 += v2 * dt;
    const double overlap = r1 + r2 - (x2 - x1);
    f = overlap > 0 ? overlap - g_n * (v2 - v1) : 0.0;
    v1 -= 0.5 * dt * f / m1;
    v2 += 0.5 * dt * f / m2;
    if (overlap > 0) touched = true;
    if (touched && overlap <= 0) break;
  }
  return -(v2 - v1) / (-speed);
}

double effective_mass(double r1, double r2) {
  const double m1 = testing::grain_mass(r1), m2 = testing::grain_mass(r2);
  return m1 * m2 / (m1 + m2);
}

class HeadOn : public ::testing::TestWithParam<std::pair<int, int>> {};

double restitution_of(const CollisionRecord& rec, double speed) {
  return -(rec.state.grains.vx[1] - rec.state.grains.vx[0]) / (-speed);
}

// At the default time step the engine does exactly what the scheme prescribes (oracle above).
// The scheme itself only reaches e to O(dt): at dt = 0.06 the damping force jumps at the
// contact's opening and closing inside a step, and e depends on that phase by up to ~15 % for
// the smallest pair (docs/PHYSICS.md); so e itself is checked where the scheme has converged.
TEST_P(HeadOn, EngineMatchesTheReferenceSchemeAtTheDefaultTimeStep) {
  const double r1 = kDiameters[GetParam().first] / 2, r2 = kDiameters[GetParam().second] / 2;
  const CollisionRecord rec = collide(r1, r2, 0.01, 0.0, 0.0, 0.1);
  EXPECT_NEAR(restitution_of(rec, 0.01), reference_head_on_restitution(r1, r2, 0.01, 0.1, 0.06), 1e-10);
}

TEST_P(HeadOn, RestitutionConvergesToE) {
  const double r1 = kDiameters[GetParam().first] / 2, r2 = kDiameters[GetParam().second] / 2;
  const CollisionRecord rec = collide(r1, r2, 0.01, 0.0, 0.0, 0.1, 2e-4);
  EXPECT_NEAR(restitution_of(rec, 0.01), 0.1, 0.1 * 1e-3) << "radii " << r1 << ", " << r2;
}

TEST_P(HeadOn, ContactLastsTheDampedHalfPeriod) {
  const double r1 = kDiameters[GetParam().first] / 2, r2 = kDiameters[GetParam().second] / 2;
  const CollisionRecord rec = collide(r1, r2, 0.01, 0.0, 0.0, 0.1, 0.006);
  const double m_eff = effective_mass(r1, r2);
  const double g_n = 2 * ContactLaw::damping_ratio(0.1) * std::sqrt(m_eff);
  const double t_c = std::numbers::pi / std::sqrt(1.0 / m_eff - std::pow(g_n / (2 * m_eff), 2));
  EXPECT_NEAR(rec.contact_time, t_c, 0.01 * t_c);
}

TEST_P(HeadOn, ElasticFrictionlessCollisionConservesEnergy) {
  const double r1 = kDiameters[GetParam().first] / 2, r2 = kDiameters[GetParam().second] / 2;
  SimState before = free_grains({{0, 0, 0.005, 0, 0, r1}, {1, 0, -0.005, 0, 0, r2}});
  const double ke0 = testing::kinetic_energy(before);
  // The scheme's energy error across a collision shrinks with dt; 1e-6 needs dt = 0.001.
  const CollisionRecord rec = collide(r1, r2, 0.01, 0.0, 0.0, 1.0, 0.001);
  EXPECT_NEAR(testing::kinetic_energy(rec.state), ke0, 1e-6 * ke0);
}

std::vector<std::pair<int, int>> all_size_pairs() {
  std::vector<std::pair<int, int>> v;
  for (int a = 0; a < 4; ++a)
    for (int b = a; b < 4; ++b) v.emplace_back(a, b);
  return v;
}
INSTANTIATE_TEST_SUITE_P(AllSizePairs, HeadOn, ::testing::ValuesIn(all_size_pairs()));

TEST(Oblique, GrazingFastContactSlidesAtTheCoulombBound) {
  // Tangential speed 10x the normal speed: the trial force always exceeds mu_p f_N.
  const CollisionRecord rec = collide(0.47, 0.53, 0.01, 0.1, 0.3, 0.1);
  ASSERT_GT(rec.contact_steps, 10);
  // At the very end f_N turns tensile (damping while separating): the cap is then 0, still sliding.
  EXPECT_EQ(rec.sliding_steps, rec.contact_steps);
  EXPECT_LT(rec.max_cap_error, 1e-12);
  EXPECT_TRUE(rec.friction_opposed);
}

TEST(Oblique, SlowTangentialContactSticks) {
  // |U_T| well below 2 mu_p |U_N|: the spring stays inside the cone while the contact pushes.
  // (Once f_N turns tensile, on the way out, the cone is empty and the contact slides.)
  const CollisionRecord rec = collide(0.47, 0.53, 0.01, 0.0005, 0.3, 0.1);
  ASSERT_GT(rec.compressive_steps, 10);
  EXPECT_EQ(rec.compressive_rolling_steps, rec.compressive_steps);
}

TEST(Oblique, LinearAndAngularMomentumAreConservedToRoundOff) {
  for (double tangential : {0.1, 0.0005, 0.004}) {
    const CollisionRecord rec = collide(0.41, 0.59, 0.01, tangential, 0.3, 0.1);
    EXPECT_LT(rec.max_momentum_error, 1e-13) << tangential;
    EXPECT_LT(rec.max_angular_momentum_error, 1e-13) << tangential;
  }
}

TEST(Oblique, FrictionReducesTheRelativeSlidingVelocity) {
  const CollisionRecord rec = collide(0.5, 0.5, 0.01, 0.1, 0.3, 0.1);
  const auto& g = rec.state.grains;
  // Relative tangential velocity of the contact points after separation (t = (0, 1) here).
  const double ut_after = (g.vy[1] - g.vy[0]) - (g.radius[0] * g.w[0] + g.radius[1] * g.w[1]);
  EXPECT_LT(std::abs(ut_after), 0.1);
  EXPECT_GT(ut_after, -0.1);
  // Spin was given in the sense that opposes the slip of each grain's contact point.
  EXPECT_NE(g.w[0], 0.0);
  EXPECT_EQ(std::signbit(g.w[0]), std::signbit(g.w[1]));
}

TEST(ContactLaw, FrictionlessHasNoTangentialForce) {
  const ContactLaw law = law_for(0.0, 0.1);
  double xi = 0.3;
  const ContactResult r = evaluate_contact(law, 0.99, 0.0, 0.5, 0.5, -0.01, 0.05, 0.2, -0.1, law.damping_coefficient(0.4), xi);
  EXPECT_EQ(r.f_t, 0.0);
  EXPECT_EQ(xi, 0.0);
  EXPECT_EQ(r.dissipation_sliding, 0.0);
  EXPECT_NE(r.state, ContactState::kSliding);
}

TEST(ContactLaw, OpenContactForgetsHistory) {
  const ContactLaw law = law_for(0.3, 0.1);
  double xi = 0.01;
  const ContactResult r = evaluate_contact(law, 1.01, 0.0, 0.5, 0.5, 0, 0, 0, 0, law.damping_coefficient(0.4), xi);
  EXPECT_EQ(r.state, ContactState::kOpen);
  EXPECT_EQ(xi, 0.0);
  EXPECT_EQ(r.fx, 0.0);
}

TEST(ContactLaw, HandSolvedStaticContact) {
  // j at (0.99, 0) from i: overlap 0.01, no motion: f_N = k_n 0.01 along +x on j.
  const ContactLaw law = law_for(0.3, 0.1);
  double xi = 0.0;
  const ContactResult r = evaluate_contact(law, 0.99, 0.0, 0.5, 0.5, 0, 0, 0, 0, law.damping_coefficient(0.4), xi);
  const double overlap = 1.0 - 0.99;
  EXPECT_DOUBLE_EQ(r.f_n, overlap);
  EXPECT_DOUBLE_EQ(r.fx, overlap);
  EXPECT_EQ(r.fy, 0.0);
  EXPECT_EQ(r.state, ContactState::kRolling);
}

TEST(ContactLaw, HistorySpringAndSlidingRescaleByHand) {
  // Overlap 0.01 along x, j moves up at u: U_T = u (t = (0, 1)). One step: xi = u dt.
  ContactLaw law = law_for(10.0, 0.1);
  const double m_eff = 0.4, u = 1e-3;
  const double g_n = law.damping_factor * std::sqrt(m_eff);
  double xi = 0.0;
  ContactResult r = evaluate_contact(law, 0.99, 0.0, 0.5, 0.5, 0.0, u, 0, 0, g_n, xi);
  EXPECT_DOUBLE_EQ(xi, u * law.dt);
  EXPECT_DOUBLE_EQ(r.f_t, -law.k_t * u * law.dt - 0.5 * g_n * u);
  EXPECT_EQ(r.state, ContactState::kRolling);
  EXPECT_DOUBLE_EQ(r.dissipation_collisional, 0.5 * g_n * u * u);
  // With a small mu_p the same contact slides: f_T = -mu_p f_N, xi = -f_T / k_t.
  law.mu_p = 0.01;
  xi = 0.0;
  r = evaluate_contact(law, 0.99, 0.0, 0.5, 0.5, 0.0, u, 0, 0, g_n, xi);
  const double f_n = (1.0 - 0.99) - g_n * 0.0;
  EXPECT_EQ(r.state, ContactState::kSliding);
  EXPECT_DOUBLE_EQ(r.f_t, -0.01 * f_n);
  EXPECT_DOUBLE_EQ(xi, 0.01 * f_n / law.k_t);
  EXPECT_DOUBLE_EQ(r.dissipation_sliding, 0.01 * f_n * u);
  EXPECT_EQ(r.dissipation_collisional, 0.0);
}

TEST(ContactLaw, TorquesActAtTheContactPointAndBalanceAngularMomentum) {
  const ContactLaw law = law_for(0.5, 0.1);
  double xi = 0.0;
  const double dx = 0.6, dy = 0.7;  // |r| = 0.922
  const ContactResult r = evaluate_contact(law, dx, dy, 0.45, 0.55, 0.001, -0.002, 0.01, 0.02, law.damping_coefficient(0.4), xi);
  // Total torque about i's centre: torque_i + torque_j + (r_j - r_i) x F_j = 0.
  const double total = r.torque_i + r.torque_j + (dx * r.fy - dy * r.fx);
  EXPECT_NEAR(total, 0.0, 1e-16);
}

TEST(ContactLaw, DampingRatioGivesRestitution) {
  for (double e : {0.1, 0.5, 0.9}) {
    const double beta = ContactLaw::damping_ratio(e);
    EXPECT_NEAR(std::exp(-beta * std::numbers::pi / std::sqrt(1 - beta * beta)), e, 1e-14);
  }
  EXPECT_EQ(ContactLaw::damping_ratio(1.0), 0.0);
}

}  // namespace
}  // namespace granflow
