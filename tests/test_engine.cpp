// The engine beyond one contact: the wall's equation of motion, x-periodicity, the neighbour
// list against brute force, history across rebuilds, energy bookkeeping, determinism.
#include <gtest/gtest.h>
#include <omp.h>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <cstring>
#include <random>
#include <set>

#include "bench.hpp"
#include "cost.hpp"
#include "error.hpp"
#include "neighbor_list.hpp"
#include "observables.hpp"
#include "periodic.hpp"
#include "protocol.hpp"
#include "sampling.hpp"
#include "test_support.hpp"

namespace granflow {
namespace {

using testing::free_grains;
using testing::law_for;

// Two walls of mass M and damping eta at y = 0 and one grain far away (no contact); the top wall
// pulled by F. Forces initialised for `law`.
SimState forced_walls(double mass, double eta, double force, const ContactLaw& law, ForceWorkspace& ws) {
  SimState s = free_grains({{50, 50, 0, 0, 0, 0.5}});
  for (Wall& w : s.walls) {
    w.mass = mass;
    w.damping = eta;
    w.y = 0.0;
  }
  s.walls[1].force_ext_y = force;
  initialize_forces(s, law, ws, 0.3);
  return s;
}

// M y'' + eta y' = F from rest: v = F/eta (1 - exp(-eta t/M)), y = F/eta (t - M/eta (1 - exp(-eta t/M))).
double wall_error(double dt_factor, double& v_error) {
  const double mass = 50.0, eta = 1.0, force = 0.02;
  const ContactLaw law = law_for(0.3, 0.1, dt_factor);
  ForceWorkspace ws;
  SimState s = forced_walls(mass, eta, force, law, ws);
  const double t_end = 150.0;
  const int steps = static_cast<int>(std::lround(t_end / law.dt));
  for (int n = 0; n < steps; ++n) advance(s, law, ws, 0.3, false);
  const double t = steps * law.dt, decay = std::exp(-eta * t / mass);
  const double v = force / eta * (1 - decay), y = force / eta * (t - mass / eta * (1 - decay));
  v_error = std::abs(s.walls[1].vy - v) / v;
  EXPECT_EQ(s.walls[0].y, 0.0);  // the unforced wall stays put
  return std::abs(s.walls[1].y - y) / y;
}

TEST(Wall, FollowsTheDampedEquationOfMotion) {
  // The damping uses the half-step velocity, so the scheme is first order in eta dt / M.
  double v_err_coarse, v_err_fine;
  const double y_err_coarse = wall_error(0.06, v_err_coarse);
  const double y_err_fine = wall_error(0.006, v_err_fine);
  EXPECT_LT(y_err_coarse, 1e-3);
  EXPECT_LT(v_err_coarse, 1e-3);
  EXPECT_LT(y_err_fine, 1e-4);
  EXPECT_LT(v_err_fine, 1e-4);
  // First order: ten times smaller step, about ten times smaller error.
  EXPECT_NEAR(y_err_coarse / y_err_fine, 10.0, 2.0);
}

// The wall's half-step velocity obeys v' = v (1 - eta dt / M) + F dt / M (damping from the
// half-step velocity, integrator.cpp): at eta = M / dt it is F / eta after one step and stays
// there (the limit the compaction stage caps eta at); beyond 2 M / dt the scheme diverges.
std::vector<double> wall_velocities(double eta_dt_over_m, int steps) {
  const double mass = 50.0, force = 0.02;
  const ContactLaw law = law_for(0.3, 0.1, 0.06);
  ForceWorkspace ws;
  SimState s = forced_walls(mass, eta_dt_over_m * mass / law.dt, force, law, ws);
  std::vector<double> v;
  for (int n = 0; n < steps; ++n) {
    const double y0 = s.walls[1].y;
    advance(s, law, ws, 0.3, false);
    v.push_back((s.walls[1].y - y0) / law.dt);  // the half-step velocity of this step's drift
  }
  return v;
}

TEST(Wall, AtTheDampingCapMOverDtReachesTheTerminalVelocityInOneStep) {
  const double terminal = 0.02 / (50.0 / 0.06);  // F / eta
  const std::vector<double> v = wall_velocities(1.0, 20);
  EXPECT_NEAR(v[0], 0.5 * 0.02 / 50.0 * 0.06, 1e-18);  // first drift: half a kick (F/M dt/2) from rest
  for (std::size_t n = 1; n < v.size(); ++n) EXPECT_NEAR(v[n], terminal, 1e-12 * terminal) << "step " << n;
  // Above 2 M/dt the half-step velocity's error grows by |1 - eta dt/M| > 1 per step.
  const std::vector<double> w = wall_velocities(2.5, 40);
  EXPECT_GT(std::abs(w.back() - terminal / 2.5), 1e3 * std::abs(w[1] - terminal / 2.5));
}

TEST(Protocol, CompactionDampingIsCappedAtTheWallsMassOverDt) {
  // The compaction raises eta to sqrt(P rho) L_x (the velocity scale of the pressure), but never
  // above M/dt: here sqrt(P rho) L_x > M/dt = 1/0.2.
  Parameters p;
  p.grains = 400;
  p.delta = 0.1;
  p.dt_factor = 0.2;
  p.wall_mass_ratio = 1.0;
  p.wall_damping = 1.0;
  Simulation capped(p);
  const double cap = p.wall_mass_ratio / p.time_step();
  ASSERT_GT(std::sqrt(p.pressure() * mass_density()) * capped.state().lx, cap);
  ASSERT_EQ(capped.state().protocol.stage, Stage::kCompaction);
  for (const Wall& w : capped.state().walls) EXPECT_EQ(w.damping, cap);
  // With the defaults the cap does not bite: eta = max(wall-damping, sqrt(P rho) L_x).
  Parameters d;
  d.grains = 400;
  Simulation free(d);
  const double eta_cap = std::sqrt(d.pressure() * mass_density()) * free.state().lx;
  for (const Wall& w : free.state().walls) EXPECT_EQ(w.damping, std::max(d.wall_damping, eta_cap));
}

// Runs an oblique frictional collision of two grains placed around x0 in a box of period lx.
SimState periodic_collision(double x0, double lx) {
  SimState s = free_grains({{x0 - 0.52, 3.0, 0.01, 0.004, 0.01, 0.47}, {x0 + 0.5, 3.2, -0.01, 0.0, -0.02, 0.53}}, lx);
  for (std::size_t k = 0; k < s.grains.size(); ++k)
    if (s.grains.x[k] < 0) {
      s.grains.x[k] += lx;
      s.grains.image[k] = -1;
    }
  const ContactLaw law = law_for(0.3, 0.1);
  ForceWorkspace ws;
  initialize_forces(s, law, ws, 0.3);
  for (int n = 0; n < 600; ++n) advance(s, law, ws, 0.3, false);
  return s;
}

TEST(Periodic, PairAcrossTheBoundaryInteractsAsInTheMiddle) {
  const double lx = 20.0;
  const SimState middle = periodic_collision(10.0, lx);
  const SimState edge = periodic_collision(0.0, lx);
  for (int k = 0; k < 2; ++k) {
    double dx = middle.grains.x[k] - 10.0 - (edge.grains.x[k] + edge.grains.image[k] * lx);
    EXPECT_NEAR(dx, 0.0, 1e-12);
    EXPECT_NEAR(middle.grains.y[k], edge.grains.y[k], 1e-12);
    EXPECT_NEAR(middle.grains.vx[k], edge.grains.vx[k], 1e-13);
    EXPECT_NEAR(middle.grains.vy[k], edge.grains.vy[k], 1e-13);
    EXPECT_NEAR(middle.grains.w[k], edge.grains.w[k], 1e-13);
  }
  // The collision really happened: the velocities changed.
  EXPECT_GT(std::abs(middle.grains.vx[0] - 0.01), 1e-3);
}

TEST(Periodic, DriftWrapsAndCountsImagesAsWrapX) {
  // The integrator's branch-free drift (a vectorised clone of kick_drift) against wrap_x, with
  // enough grains for the vector loop: grains crossing x = Lx and x = 0, one crossing three
  // periods in one step and one landing a hair below 0 (x + Lx rounds to Lx), both on the rare
  // path, the others drifting inside; far apart, so no forces. Bitwise the same x and images.
  const double lx = 100.0;
  const ContactLaw law = law_for(0.3, 0.1);
  const double v = 1.0 / law.dt;
  std::vector<testing::GrainSpec> specs;
  for (int k = 0; k < 40; ++k) specs.push_back({0.25 + 2.5 * k, 3.0 + (k % 2), 1e-3 * k, 0.0, 0.0, 0.5});
  specs[9] = {99.99, 10.0, 0.5 * v, 0.0, 0.0, 0.5};  // (each in its own row: no contacts)
  specs[17] = {0.01, 13.0, -0.5 * v, 0.0, 0.0, 0.5};
  specs[26] = {65.25, 16.0, 250.0 * v, 0.0, 0.0, 0.5};
  specs[35] = {0.0, 19.0, -1e-15 / law.dt, 0.0, 0.0, 0.5};
  SimState s = free_grains(specs, lx);
  ForceWorkspace ws;
  initialize_forces(s, law, ws, 0.3);
  CacheLineVector<double> x = s.grains.x;
  CacheLineVector<std::int32_t> image = s.grains.image;
  for (std::size_t k = 0; k < x.size(); ++k) {
    x[k] += s.grains.vx[k] * law.dt;
    wrap_x(x[k], image[k], lx);
  }
  const StepResult r = advance(s, law, ws, 0.3, false);
  EXPECT_EQ(s.pairs.size(), 0u);  // no pair within reach: no force changed a velocity
  EXPECT_EQ(0, std::memcmp(s.grains.x.data(), x.data(), x.size() * sizeof(double)));
  EXPECT_EQ(s.grains.image, image);
  EXPECT_EQ(image[9], 1);
  EXPECT_EQ(image[17], -1);
  EXPECT_EQ(image[26], 3);
  EXPECT_EQ(x[35], 0.0);  // wrap_x's rounding guard
  EXPECT_EQ(image[35], 0);
  EXPECT_EQ(std::count(image.begin(), image.end(), 0), 37);
  EXPECT_TRUE(r.rebuilt);  // they moved more than skin/2
}

TEST(Periodic, AnUnstableGrainStopsTheStepWithAClearError) {
  // A grain whose velocity is not a number, or so large that it crosses more periods in one step
  // than an image counter holds: the step throws InstabilityError naming the grain (from the
  // list rebuild, outside any parallel region), with no undefined conversion on the way.
  const double lx = 100.0;
  const ContactLaw law = law_for(0.3, 0.1);
  for (const double vx : {std::numeric_limits<double>::quiet_NaN(), 1e300, -1e300}) {
    SCOPED_TRACE(vx);
    std::vector<testing::GrainSpec> specs;
    for (int k = 0; k < 20; ++k) specs.push_back({0.25 + 5.0 * k, 3.0, 0.0, 0.0, 0.0, 0.5});
    SimState s = free_grains(specs, lx);
    ForceWorkspace ws;
    initialize_forces(s, law, ws, 0.3);
    s.grains.vx[13] = vx;
    try {
      advance(s, law, ws, 0.3, false);
      ADD_FAILURE() << "no InstabilityError";
    } catch (const InstabilityError& e) {
      EXPECT_NE(std::string(e.what()).find("grain 13 has a position that is not finite or far outside the box"),
                std::string::npos)
          << e.what();
    }
  }
}

// A random dense packing of n grains in a periodic box, for list tests.
SimState random_packing(int n, double lx, double ly, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0, lx), uy(0, ly), uv(-0.01, 0.01);
  std::vector<testing::GrainSpec> specs;
  for (int k = 0; k < n; ++k) specs.push_back({ux(rng), uy(rng), uv(rng), uv(rng), uv(rng), 0.5 * kDiameters[k % 4]});
  return free_grains(specs, lx);
}

TEST(NeighbourList, FindsExactlyThePairsWithinReach) {
  const double skin = 0.3, lx = 12.0;
  SimState s = random_packing(150, lx, 10.0, 3);
  rebuild_pairs(s.grains, s.bulk_count, lx, skin, s.pairs);
  std::set<std::pair<int, int>> brute;
  for (int i = 0; i < 150; ++i)
    for (int j = i + 1; j < 150; ++j) {
      double dx = s.grains.x[j] - s.grains.x[i];
      dx -= lx * std::nearbyint(dx / lx);
      const double dy = s.grains.y[j] - s.grains.y[i];
      const double reach = s.grains.radius[i] + s.grains.radius[j] + skin;
      if (dx * dx + dy * dy < reach * reach) brute.insert({i, j});
    }
  std::set<std::pair<int, int>> listed;
  for (std::size_t p = 0; p < s.pairs.size(); ++p) {
    listed.insert({s.pairs.i[p], s.pairs.j[p]});
    if (p > 0) {
      EXPECT_TRUE(s.pairs.i[p - 1] < s.pairs.i[p] || (s.pairs.i[p - 1] == s.pairs.i[p] && s.pairs.j[p - 1] < s.pairs.j[p]));
    }
  }
  EXPECT_EQ(listed, brute);
  EXPECT_EQ(listed.size(), s.pairs.size());
}

// A random packing of 150 grains (L_x = 12) with its list (skin 0.3), each pair's history
// labelled by its grains, then every grain moved up by 0.05: a rebuild carries most over.
SimState listed_and_lifted(unsigned seed) {
  SimState s = random_packing(150, 12.0, 10.0, seed);
  rebuild_pairs(s.grains, s.bulk_count, 12.0, 0.3, s.pairs);
  for (std::size_t p = 0; p < s.pairs.size(); ++p) s.pairs.xi[p] = 1e-3 * (s.pairs.i[p] + 0.001 * s.pairs.j[p]);
  for (auto& y : s.grains.y) y += 0.05;
  return s;
}

TEST(NeighbourList, TheSameListAndHistoriesForAnyTeam) {
  // Each thread lists the neighbours of its own range of grains and copies them to their places
  // (teams of 1 to 5 threads, more than this machine's cores; 150 grains: ranges of 30 to 150).
  const double skin = 0.3, lx = 12.0;
  const SimState s = listed_and_lifted(7);
  const int saved = omp_get_max_threads();
  const std::vector<int> teams = {1, 2, 3, 5};
  std::vector<PairList> lists;
  for (int threads : teams) {
    omp_set_num_threads(threads);
    PairList pairs = s.pairs;
    rebuild_pairs(s.grains, s.bulk_count, lx, skin, pairs);
    lists.push_back(pairs);
  }
  omp_set_num_threads(saved);
  ASSERT_GT(lists[0].size(), 150u);
  for (std::size_t k = 1; k < lists.size(); ++k) {
    SCOPED_TRACE(fmt::format("team {} against one thread", teams[k]));
    EXPECT_EQ(lists[k].i, lists[0].i);
    EXPECT_EQ(lists[k].j, lists[0].j);
    EXPECT_EQ(lists[k].xi, lists[0].xi);
  }
}

TEST(NeighbourList, RebuildKeepsTheHistoryOfPersistingPairs) {
  const double skin = 0.3, lx = 12.0;
  SimState s = listed_and_lifted(5);
  // Move every grain a little more (not enough to change much) and rebuild.
  for (std::size_t k = 0; k < s.grains.size(); ++k) s.grains.x[k] = std::fmod(s.grains.x[k] + 0.02 * (k % 3), lx);
  const PairList before = s.pairs;
  rebuild_pairs(s.grains, s.bulk_count, lx, skin, s.pairs);
  int carried = 0;
  for (std::size_t p = 0; p < s.pairs.size(); ++p) {
    bool found = false;
    for (std::size_t q = 0; q < before.size(); ++q)
      if (before.i[q] == s.pairs.i[p] && before.j[q] == s.pairs.j[p]) {
        EXPECT_EQ(s.pairs.xi[p], before.xi[q]);
        found = true;
        ++carried;
      }
    if (!found) {
      EXPECT_EQ(s.pairs.xi[p], 0.0);
    }
  }
  EXPECT_GT(carried, 100);
}

TEST(NeighbourList, WallGrainsNeverPairWithEachOther) {
  Parameters p;
  p.grains = 60;
  p.delta = 1e-2;
  Simulation sim(p);
  const SimState& s = sim.state();
  for (std::size_t q = 0; q < s.pairs.size(); ++q) EXPECT_FALSE(s.is_wall_grain(s.pairs.i[q]) && s.is_wall_grain(s.pairs.j[q]));
}

Parameters small_shear() {
  Parameters p;
  p.grains = 200;
  p.delta = 1e-2;
  p.inertial_number = 0.05;
  p.mu_p = 0.3;
  p.seed = 11;
  return p;
}

struct Balance {
  double work, kinetic, elastic, dissipated;
  // History-spring energy stored (+) or released (-) in sliding steps: paper Eq. 3 counts it as
  // dissipated, but it is still in the springs (and counted in the elastic energy).
  double sliding_spring;
  double residual() const { return (work - kinetic - elastic - (dissipated - sliding_spring)) / work; }
};

double total_kinetic_energy(const SimState& s) {
  double e = testing::kinetic_energy(s);
  for (const Wall& w : s.walls) e += 0.5 * w.mass * w.vy * w.vy;  // the walls' x motion is imposed
  return e;
}

// Work of the external forces on the walls against the change of kinetic and elastic energy
// plus everything dissipated, over `steps` steps of shear.
Balance energy_balance(Parameters p, int steps) {
  Simulation sim(p);
  while (sim.state().protocol.stage != Stage::kProduction) sim.step();
  const EnergyTotals e0 = sim.state().energy;
  const double k0 = total_kinetic_energy(sim.state()), el0 = sim.elastic_energy();
  for (int n = 0; n < steps; ++n) sim.step();
  const EnergyTotals e1 = sim.state().energy;
  Balance b;
  b.work = e1.external_work - e0.external_work;
  b.kinetic = total_kinetic_energy(sim.state()) - k0;
  b.elastic = sim.elastic_energy() - el0;
  b.dissipated = (e1.dissipated_collisional - e0.dissipated_collisional) + (e1.dissipated_sliding - e0.dissipated_sliding) +
                 (e1.dissipated_wall - e0.dissipated_wall);
  b.sliding_spring = e1.sliding_spring_change - e0.sliding_spring_change;
  return b;
}

TEST(EnergyBookkeeping, WallWorkEqualsEnergyChangePlusDissipation) {
  Parameters p = small_shear();
  const Balance b = energy_balance(p, 2000);
  EXPECT_GT(b.dissipated, 0.5 * b.work);  // a real test: most of the work is dissipated
  EXPECT_LT(std::abs(b.residual()), 0.01) << "work " << b.work << " dKE " << b.kinetic << " dEel " << b.elastic
                                         << " dissipated " << b.dissipated
                                         << " sliding spring " << b.sliding_spring;
}

TEST(EnergyBookkeeping, ElasticFrictionalGrainsCloseTheBalance) {
  // With e = 1 only sliding (and the walls) dissipate.
  Parameters p = small_shear();
  p.restitution = 1.0;
  const Balance b = energy_balance(p, 2000);
  EXPECT_GT(b.dissipated, 0.3 * b.work);
  EXPECT_LT(std::abs(b.residual()), 0.01);
}

TEST(EnergyBookkeeping, FrictionlessResidualIsFirstOrderInTheTimeStep) {
  // Without friction all dissipation is normal damping, estimated with the half-step velocity;
  // the work it really does differs at O(dt). At the default dt the residual is about 2 %
  // (docs/PHYSICS.md); it halves with dt, which shows no term is missing.
  Parameters p = small_shear();
  p.mu_p = 0.0;
  p.dt_factor = 0.03;
  const Balance coarse = energy_balance(p, 2000);
  p.dt_factor = 0.015;
  const Balance fine = energy_balance(p, 4000);
  EXPECT_EQ(coarse.sliding_spring, 0.0);
  EXPECT_LT(std::abs(fine.residual()), 0.01);
  EXPECT_NEAR(coarse.residual() / fine.residual(), 2.0, 0.6);
}

std::vector<unsigned char> bytes_of(const ObservableSeries& s) {
  std::vector<unsigned char> out;
  auto add = [&](const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    out.insert(out.end(), c, c + n);
  };
  add(s.step.data(), s.step.size() * sizeof(std::int64_t));
  add(s.strain.data(), s.strain.size() * sizeof(double));
  for (const auto& v : s.values) add(v.data(), v.size() * sizeof(double));
  add(s.velocity_profile.data(), s.velocity_profile.size() * sizeof(double));
  return out;
}

Parameters tiny_run() {
  Parameters p = small_shear();
  p.pre_strain = 0.05;
  p.production_strain = 0.05;
  return p;
}

TEST(Determinism, SameSeedGivesBitwiseIdenticalObservables) {
  Simulation a(tiny_run()), b(tiny_run());
  a.run();
  b.run();
  ASSERT_GT(a.observables().samples(), 10u);
  EXPECT_EQ(bytes_of(a.observables()), bytes_of(b.observables()));
  Parameters other = tiny_run();
  other.seed = 12;
  Simulation c(other);
  c.run();
  EXPECT_NE(bytes_of(a.observables()), bytes_of(c.observables()));
}

TEST(Determinism, OneAndTwoThreadsGiveBitwiseIdenticalObservables) {
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  Simulation a(tiny_run());
  a.run();
  omp_set_num_threads(2);
  Simulation b(tiny_run());
  b.run();
  omp_set_num_threads(saved);
  ASSERT_GT(a.observables().samples(), 10u);
  EXPECT_EQ(bytes_of(a.observables()), bytes_of(b.observables()));
  EXPECT_EQ(0, std::memcmp(a.state().grains.x.data(), b.state().grains.x.data(), a.state().grains.x.size() * sizeof(double)));
}

TEST(Determinism, PhaseTimesChangeNoResultAndCountOnlyStepsWholeInARegion) {
  // `sim bench --phase-times`: the timer on changes no bit, steps outside a region (step())
  // count nothing, and the threads count the same steps.
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
  Simulation a(tiny_run()), b(tiny_run());
  b.phase_times().enable(2);
  for (int k = 0; k < 20; ++k) {
    a.step();
    b.step();
  }
  for (int t = 0; t < 2; ++t) {
    EXPECT_EQ(b.phase_times().steps(t), 0);
    for (int p = 0; p < kStepPhases; ++p) EXPECT_EQ(b.phase_times().seconds(t, static_cast<StepPhase>(p)), 0.0);
  }
  std::int64_t left_a = 2000, left_b = 2000;
  a.run([&] { return --left_a == 0; });
  b.run([&] { return --left_b == 0; });
  ASSERT_EQ(a.state().protocol.step, b.state().protocol.step);
  EXPECT_TRUE(testing::same_bits(a.state().grains.x, b.state().grains.x));
  EXPECT_TRUE(testing::same_bits(a.state().grains.w, b.state().grains.w));
  EXPECT_TRUE(testing::same_bits(a.state().pairs.xi, b.state().pairs.xi));
  EXPECT_EQ(bytes_of(a.observables()), bytes_of(b.observables()));
  const PhaseTimes& times = b.phase_times();
  EXPECT_GT(times.steps(0), 1000);  // (most steps are plain; those that rebuild the list end outside)
  EXPECT_LT(times.steps(0), 2000);
  EXPECT_EQ(times.steps(1), times.steps(0));
  EXPECT_GT(times.seconds(0, StepPhase::kPairs), 0.0);
  EXPECT_GT(times.seconds(1, StepPhase::kPairs), 0.0);
  EXPECT_GT(times.seconds(0, StepPhase::kStepEnd), 0.0);
  omp_set_num_threads(saved);
}

TEST(Determinism, RunStepsAsStepDoesOnTwoThreads) {
  // Simulation::run runs the plain steps of two threads in one parallel region (advance_steps):
  // the same steps as step() in a loop, stop() after every one, the callbacks at the same steps.
  const int saved = omp_get_max_threads();
  omp_set_num_threads(2);
  struct Trace {
    std::vector<std::int64_t> frames, samples, stages, stops;
  };
  const auto traced = [](Simulation& sim, Trace& trace) {
    // Outside any parallel region: the store's staging of a frame is a region of its own.
    sim.on_frame = [&](const SimState& st) {
      EXPECT_FALSE(omp_in_parallel());
      trace.frames.push_back(st.protocol.step);
    };
    sim.on_sample = [&](const ObservableSeries& series) {
      EXPECT_FALSE(omp_in_parallel());
      trace.samples.push_back(series.step.back());
    };
    sim.on_stage = [&](Stage, Stage) { trace.stages.push_back(sim.state().protocol.step); };
  };
  Parameters p = tiny_run();
  p.sample_strain = 1e-2;  // ~37 steps (~2 at the default): plain steps between samples
  p.frame_strain = 3.3e-3;  // frames between samples, and on some
  p.production_strain = 0.2;
  Trace by_step, by_run;
  Simulation a(p), b(p);
  traced(a, by_step);
  traced(b, by_run);
  while (a.step()) by_step.stops.push_back(a.state().protocol.step);
  b.run([&] {
    by_run.stops.push_back(b.state().protocol.step);
    return false;
  });
  ASSERT_GT(by_step.frames.size(), 10u);
  ASSERT_GT(by_step.samples.size(), 10u);
  EXPECT_EQ(by_run.frames, by_step.frames);
  EXPECT_EQ(by_run.samples, by_step.samples);
  // What `sim run` and `sim campaign` estimate before the run: its shear steps and frames exactly.
  const Cost cost = estimate_cost(p);
  EXPECT_EQ(static_cast<std::int64_t>(by_step.frames.size()), cost.frames);
  EXPECT_EQ(cost.shear_steps, a.state().protocol.pre_strain_steps + a.state().protocol.production_steps);
  EXPECT_GE(cost.trajectory_bytes, static_cast<double>(cost.frames) * static_cast<double>(48 * p.grains + 88));
  EXPECT_EQ(by_run.stages, by_step.stages);
  EXPECT_EQ(by_run.stops, by_step.stops);  // after every step but the last, which finished the run
  EXPECT_EQ(bytes_of(a.observables()), bytes_of(b.observables()));
  EXPECT_TRUE(testing::same_bits(a.state().grains.x, b.state().grains.x));
  EXPECT_TRUE(testing::same_bits(a.state().grains.vy, b.state().grains.vy));
  EXPECT_TRUE(testing::same_bits(a.state().pairs.xi, b.state().pairs.xi));
  EXPECT_TRUE(testing::same_bits(a.state().walls[1].vy, b.state().walls[1].vy));
  EXPECT_EQ(a.state().energy.dissipated_sliding, b.state().energy.dissipated_sliding);

  // A stop inside a run of plain steps stops after the step under way (one more than asked,
  // whose stop() is called too), and the run goes on from it; a count of steps stops exactly.
  Simulation c(p), d(p);
  std::int64_t calls = 0;
  c.run([&] { return ++calls == 1234; });
  EXPECT_EQ(c.state().protocol.step, calls);
  EXPECT_GE(calls, 1234);
  EXPECT_LE(calls, 1235);
  c.run([&] { return ++calls >= 1234 + 777; });
  EXPECT_EQ(c.state().protocol.step, calls);
  EXPECT_GE(calls, 1234 + 777);
  EXPECT_LE(calls, 1234 + 778);
  d.run({}, calls);  // (the same steps in other regions: the same bits)
  EXPECT_EQ(d.state().protocol.step, calls);
  EXPECT_TRUE(testing::same_bits(c.state().grains.x, d.state().grains.x));
  EXPECT_TRUE(testing::same_bits(c.state().grains.vx, d.state().grains.vx));
  EXPECT_TRUE(testing::same_bits(c.state().pairs.xi, d.state().pairs.xi));
  EXPECT_EQ(c.state().energy.dissipated_collisional, d.state().energy.dissipated_collisional);
  EXPECT_EQ(bytes_of(c.observables()), bytes_of(d.observables()));
  d.run({}, 1);
  EXPECT_EQ(d.state().protocol.step, calls + 1);
  // An exception from stop() inside the region reaches the caller, after the step it followed and
  // at most the one under way, which is accounted like any other: the run goes on from there as
  // one that never stopped.
  const std::int64_t before = c.state().protocol.step;
  EXPECT_THROW(c.run([&]() -> bool { throw std::runtime_error("stop"); }), std::runtime_error);
  EXPECT_GE(c.state().protocol.step, before + 1);
  EXPECT_LE(c.state().protocol.step, before + 2);
  c.run({}, 300);
  d.run({}, c.state().protocol.step - d.state().protocol.step);
  ASSERT_EQ(c.state().protocol.step, d.state().protocol.step);
  EXPECT_TRUE(testing::same_bits(c.state().grains.vy, d.state().grains.vy));
  EXPECT_EQ(c.state().energy.external_work, d.state().energy.external_work);
  EXPECT_EQ(c.state().energy.dissipated_sliding, d.state().energy.dissipated_sliding);
  EXPECT_EQ(c.state().interval.steps, d.state().interval.steps);
  EXPECT_EQ(c.state().interval.shear_force, d.state().interval.shear_force);
  EXPECT_EQ(bytes_of(c.observables()), bytes_of(d.observables()));
  omp_set_num_threads(saved);
}

TEST(Determinism, ARingOfForceRecordsGivesBitwiseTheSameRun) {
  // The ring of force records (PairGather) rings only systems above 32 768 particles; a small near
  // span rings this one, its walls, list rebuilds and every stage included, on teams whose shares
  // follow their speed: the run must be bitwise that of the one-area layout on one thread. With a
  // span of 64 every wall grain is far (places of its own); with 300 some of the top wall's are
  // not, so their ring slots are handed over and read after the barrier by the wall's thread. (1480
  // grains: 1560 particles, whose last gather block, 1536-1559, holds only top-wall grains.)
  Parameters p = tiny_run();
  p.grains = 1480;
  p.pre_strain = 0.01;
  p.production_strain = 0.01;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  Simulation a(p);
  a.run();
  ASSERT_FALSE(a.workspace().gather.ringed());
  ASSERT_GT(a.observables().samples(), 10u);
  for (const auto& [threads, span] : {std::pair{2, 64}, std::pair{3, 300}}) {
    SCOPED_TRACE(fmt::format("{} threads, near span {}", threads, span));
    omp_set_num_threads(threads);
    Simulation b(p);
    b.set_records_near_span(span);
    b.run();
    const PairGather& gather = b.workspace().gather;
    ASSERT_TRUE(gather.ringed());  // (ring < particles: each thread's ring is used again)
    const auto top = gather.far.begin() + b.state().first_wall_grain(1);
    const auto far_in_top_wall = std::count(top, top + b.state().wall_count, 1);
    if (span == 64) {
      EXPECT_LT(3 * gather.ring, static_cast<std::int64_t>(b.state().grains.size()));
      EXPECT_EQ(far_in_top_wall, b.state().wall_count);
    } else {
      EXPECT_LT(far_in_top_wall, b.state().wall_count);
    }
    EXPECT_EQ(bytes_of(a.observables()), bytes_of(b.observables()));
    EXPECT_TRUE(testing::same_bits(a.state().grains.x, b.state().grains.x));
    EXPECT_TRUE(testing::same_bits(a.state().grains.vx, b.state().grains.vx));
    EXPECT_TRUE(testing::same_bits(a.state().grains.w, b.state().grains.w));
    EXPECT_TRUE(testing::same_bits(a.state().pairs.xi, b.state().pairs.xi));
    EXPECT_TRUE(testing::same_bits(a.state().walls[1].vy, b.state().walls[1].vy));
  }
  omp_set_num_threads(saved);
}

TEST(Determinism, ALargeSystemRingsItsRecordsByItselfWithTheSameBits) {
  // Above 32 768 particles the gather rings the force records by itself, with a near span of its
  // own choice (PairGather::build): 70 copies of a sheared 500-grain system side by side (38 360
  // particles with the walls' grains, the seams where copies meet) stepped on two threads whose
  // shares follow their speed, list rebuilds and sampling steps included, must give bitwise the
  // same steps as the one-area layout (near span -1) on one thread.
  Parameters p = small_shear();
  p.grains = 500;
  p.pre_strain = 0.01;
  p.production_strain = 1.0;  // (not reached)
  Simulation prepared(p);
  while (prepared.state().protocol.stage != Stage::kProduction) prepared.step();
  constexpr int kCopies = 70;
  Parameters tiled = p;
  tiled.grains = p.grains * kCopies;
  SimState start = tile_state(prepared.state(), kCopies);
  rebuild_pairs(start.grains, start.bulk_count, start.lx, p.skin, start.pairs);
  const auto steps_on = [&](int threads, std::int64_t near_span) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    auto sim = std::make_unique<Simulation>(tiled, start);
    if (near_span != 0) sim->set_records_near_span(near_span);
    for (int k = 0; k < 400; ++k) sim->step();
    omp_set_num_threads(saved);
    return sim;
  };
  const auto ringed = steps_on(2, 0);
  const auto one_area = steps_on(1, -1);
  const PairGather& gather = ringed->workspace().gather;
  const std::int64_t n = static_cast<std::int64_t>(ringed->state().grains.size());
  ASSERT_GT(n, 32768);
  ASSERT_TRUE(gather.ringed());
  EXPECT_FALSE(one_area->workspace().gather.ringed());
  EXPECT_GE(gather.near_span, 64);
  EXPECT_LE(gather.near_span, 1024);
  EXPECT_LT(10 * gather.ring, n);  // (the ring is a few hundred particles, whatever N)
  const auto far = std::count(gather.far.begin(), gather.far.end(), 1);
  EXPECT_GE(far, 2 * ringed->state().wall_count);  // the walls' grains at least,
  EXPECT_LE(8 * far, n);                           // and at most an eighth
  const SimState &a = ringed->state(), &b = one_area->state();
  ASSERT_NE(a.pairs.x_at_build, start.pairs.x_at_build);  // the list was rebuilt on the way
  ASSERT_GT(ringed->observables().samples(), 0u);
  EXPECT_EQ(bytes_of(ringed->observables()), bytes_of(one_area->observables()));
  EXPECT_TRUE(testing::same_bits(a.grains.x, b.grains.x));
  EXPECT_TRUE(testing::same_bits(a.grains.y, b.grains.y));
  EXPECT_TRUE(testing::same_bits(a.grains.vx, b.grains.vx));
  EXPECT_TRUE(testing::same_bits(a.grains.vy, b.grains.vy));
  EXPECT_TRUE(testing::same_bits(a.grains.w, b.grains.w));
  EXPECT_TRUE(testing::same_bits(a.pairs.xi, b.pairs.xi));
  EXPECT_TRUE(testing::same_bits(a.walls[0].y, b.walls[0].y));
  EXPECT_TRUE(testing::same_bits(a.walls[1].force_x, b.walls[1].force_x));
}

TEST(Protocol, TinyRunPassesAllStages) {
  Parameters p = small_shear();  // N = 200, Delta = 1e-2, I = 0.05
  Simulation sim(p);
  std::vector<Stage> stages{sim.state().protocol.stage};
  sim.on_stage = [&](Stage, Stage to) { stages.push_back(to); };
  sim.run();
  EXPECT_EQ(stages, (std::vector<Stage>{Stage::kCompaction, Stage::kPreStrain, Stage::kProduction, Stage::kFinished}));
  EXPECT_FALSE(sim.compaction_capped());
  const ObservableSeries& o = sim.observables();
  const auto& pr = sim.state().protocol;
  EXPECT_EQ(static_cast<std::int64_t>(o.samples()), pr.production_steps / pr.sample_interval);
  // The samples lie at whole multiples of the sampling interval after production began.
  for (std::size_t k = 1; k < o.samples(); ++k) EXPECT_EQ(o.step[k] - o.step[k - 1], pr.sample_interval);
  double phi = 0, mu = 0;
  for (std::size_t k = 0; k < o.samples(); ++k) {
    phi += o["phi"][k];
    mu += o["mu"][k];
  }
  phi /= o.samples();
  mu /= o.samples();
  EXPECT_GT(phi, 0.7);
  EXPECT_LT(phi, 0.9);
  EXPECT_TRUE(std::isfinite(mu));
  EXPECT_GT(mu, 0.0);
  // Pre-strain = max(0.2, Delta^-1/2 I) = 0.5 here, in whole steps.
  EXPECT_NEAR(pr.pre_strain_steps * pr.shear_rate * p.time_step(), 0.5, pr.shear_rate * p.time_step());
}

TEST(Protocol, ImposedWallVelocitiesAndPressure) {
  Parameters p = tiny_run();
  Simulation sim(p);
  sim.run();
  const SimState& s = sim.state();
  EXPECT_EQ(s.walls[1].vx, s.protocol.wall_speed);
  EXPECT_EQ(s.walls[0].vx, -s.protocol.wall_speed);
  EXPECT_DOUBLE_EQ(s.protocol.wall_speed, 0.5 * p.shear_rate() * s.protocol.ly_compacted);
  EXPECT_DOUBLE_EQ(s.walls[1].force_ext_y, -p.pressure() * s.lx);
  EXPECT_DOUBLE_EQ(s.walls[0].force_ext_y, p.pressure() * s.lx);
  // Wall grains never move relative to their wall.
  for (int w = 0; w < 2; ++w)
    for (int q = 0; q < s.wall_count; ++q) {
      const std::size_t k = s.bulk_count + w * s.wall_count + q;
      EXPECT_DOUBLE_EQ(s.grains.y[k], s.walls[w].y + s.wall_dy[w * s.wall_count + q]);
    }
}

}  // namespace
}  // namespace granflow

namespace granflow {
namespace {

TEST(Sampling, DiskAreaBelowALineByHand) {
  const double pi = std::numbers::pi;
  EXPECT_EQ(disk_area_below(0.0, 0.5, -0.5), 0.0);
  EXPECT_DOUBLE_EQ(disk_area_below(0.0, 0.5, 0.5), pi * 0.25);
  EXPECT_DOUBLE_EQ(disk_area_below(0.0, 0.5, 0.0), pi * 0.125);  // half the disk
  // Circular segment of height r/2 below the chord: r^2 (pi/3 - sqrt(3)/4).
  EXPECT_NEAR(disk_area_below(0.0, 1.0, -0.5), pi / 3 - std::sqrt(3.0) / 4, 1e-14);
  // Symmetry: below c plus below -c (mirrored) is the whole disk.
  EXPECT_NEAR(disk_area_below(0.0, 0.7, 0.2) + disk_area_below(0.0, 0.7, -0.2), pi * 0.49, 1e-14);
}

}  // namespace
}  // namespace granflow
