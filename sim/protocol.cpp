#include "protocol.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <stdexcept>

#include "openmp_team.hpp"
#include "periodic.hpp"
#include "preparation.hpp"
#include "sampling.hpp"

namespace granflow {

Simulation::Simulation(const Parameters& p) : params_(p), law_(ContactLaw::from(p)), state_(prepare_gas(p)) {
  initialize_forces(state_, law_, workspace_, params_.skin);
  series_.profile_bins = 0;
  enter(Stage::kCompaction);
}

Simulation::Simulation(const Parameters& p, SimState saved)
    : params_(p), law_(ContactLaw::from(p)), state_(std::move(saved)) {
  attach_workspace(state_, law_, workspace_);
  series_.profile_bins = state_.protocol.profile_bins;
}

void Simulation::set_production_strain(double strain) {
  params_.production_strain = strain;
  Protocol& pr = state_.protocol;
  if (pr.shear_start_step < 0) return;  // set when shear starts
  const std::int64_t done = pr.production_start_step >= 0 ? pr.step - pr.production_start_step : 0;
  const std::int64_t steps = production_steps_for(pr, strain, params_.time_step());
  // Never below what is done, and always a whole number of sampling intervals.
  const std::int64_t done_rounded = (done + pr.sample_interval - 1) / pr.sample_interval * pr.sample_interval;
  pr.production_steps = std::max(steps, done_rounded);
  if (pr.stage == Stage::kFinished && done < pr.production_steps) {
    // Reopen production where it ended: sampling stays on the same step multiples.
    pr.stage = Stage::kProduction;
    pr.stage_start_step = pr.production_start_step;
  }
}

std::int64_t Simulation::production_steps_for(const Protocol& pr, double strain, double time_step) {
  const double strain_per_step = pr.shear_rate * time_step;
  return std::max<std::int64_t>(1, std::llround(strain / (pr.sample_interval * strain_per_step))) * pr.sample_interval;
}

double strain_at(const Protocol& pr, double dt) {
  if (pr.shear_start_step < 0) return 0.0;
  return pr.shear_rate * dt * static_cast<double>(pr.step - pr.shear_start_step);
}

double Simulation::strain() const { return strain_at(state_.protocol, params_.time_step()); }

void Simulation::enter(Stage next) {
  Protocol& pr = state_.protocol;
  const Stage from = pr.stage;
  pr.stage = next;
  pr.stage_start_step = pr.step;
  state_.interval = IntervalSums{};
  if (next == Stage::kProduction) pr.production_start_step = pr.step;
  if (next == Stage::kCompaction) {
    // The walls close in at their terminal speed P L_x / eta; cap it at sqrt(P/rho), the velocity
    // scale of the pressure, so that a wall cannot run through the gas at large Delta.
    const double eta_cap = std::sqrt(params_.pressure() * mass_density()) * state_.lx;
    // (Never above M / dt, the limit of the wall's explicit integration.)
    for (Wall& w : state_.walls)
      w.damping = std::min(std::max(params_.wall_damping, eta_cap), w.mass / params_.time_step());
    pr.window_steps = std::llround(params_.compaction_window_steps());
    pr.window_count = 0;
    pr.window_ly_sum = 0;
    pr.window_ly_means.clear();
  }
  if (on_stage) on_stage(from, next);
}

ShearSchedule shear_schedule(const Parameters& p) {
  const double strain_per_step = p.shear_rate() * p.time_step();
  ShearSchedule s;
  s.pre_strain_steps = std::llround(p.resolved_pre_strain() / strain_per_step);
  s.sample_interval = std::max<std::int64_t>(1, std::llround(p.sample_strain / strain_per_step));
  s.production_steps =
      std::max<std::int64_t>(1, std::llround(p.production_strain / (s.sample_interval * strain_per_step))) *
      s.sample_interval;
  s.frame_interval = std::max<std::int64_t>(1, std::llround(p.resolved_frame_strain() / strain_per_step));
  return s;
}

void Simulation::start_shear() {
  Protocol& pr = state_.protocol;
  const double ly0 = pr.window_ly_means.back();
  pr.ly_compacted = ly0;
  pr.shear_rate = params_.shear_rate();
  pr.wall_speed = 0.5 * pr.shear_rate * ly0;
  pr.shear_start_step = pr.step;
  const ShearSchedule schedule = shear_schedule(params_);
  pr.pre_strain_steps = schedule.pre_strain_steps;
  pr.sample_interval = schedule.sample_interval;
  pr.production_steps = schedule.production_steps;
  pr.frame_interval = schedule.frame_interval;
  pr.profile_bins = std::max(1, static_cast<int>(std::lround(ly0)));
  series_.profile_bins = pr.profile_bins;

  state_.walls[0].vx = -pr.wall_speed;
  state_.walls[1].vx = pr.wall_speed;
  for (Wall& w : state_.walls) w.damping = params_.wall_damping;
  // Start from the affine profile, to shorten the transient.
  const double y_mid = 0.5 * (state_.walls[0].y + state_.walls[1].y);
  for (std::int32_t k = 0; k < state_.bulk_count; ++k) state_.grains.vx[k] += pr.shear_rate * (state_.grains.y[k] - y_mid);
  place_wall_grains(state_);
  enter(pr.pre_strain_steps > 0 ? Stage::kPreStrain : Stage::kProduction);
}

void Simulation::compaction_window_done() {
  Protocol& pr = state_.protocol;
  pr.window_ly_means.push_back(pr.window_ly_sum / static_cast<double>(pr.window_count));
  pr.window_ly_sum = 0;
  pr.window_count = 0;
  const auto& m = pr.window_ly_means;
  const std::size_t k = m.size();
  bool steady = false;
  if (k >= static_cast<std::size_t>(kCompactionMinWindows)) {
    const double tol = kCompactionTolerance * m[k - 1];
    steady = std::abs(m[k - 1] - m[k - 2]) < tol && std::abs(m[k - 2] - m[k - 3]) < tol;
  }
  if (!steady && k >= static_cast<std::size_t>(kCompactionMaxWindows)) {
    state_.protocol.compaction_capped = true;
    steady = true;
  }
  if (steady) start_shear();
}

bool Simulation::step() {
  Protocol& pr = state_.protocol;
  if (pr.stage == Stage::kFinished) return false;
  const Stage stage = pr.stage;
  const bool sample_now =
      stage == Stage::kProduction && (pr.step + 1 - pr.stage_start_step) % pr.sample_interval == 0;
  account(advance(state_, law_, workspace_, params_.skin, sample_now), sample_now);
  return pr.stage != Stage::kFinished;
}

void Simulation::account(const StepResult& r, bool sample_now) {
  Protocol& pr = state_.protocol;
  const Stage stage = pr.stage;
  const double dt = params_.time_step();
  EnergyTotals& e = state_.energy;
  e.external_work += r.external_power * dt;
  e.dissipated_collisional += r.forces.dissipation_collisional * dt;
  e.dissipated_sliding += r.forces.dissipation_sliding * dt;
  e.dissipated_wall += r.wall_damping_power * dt;
  e.sliding_spring_change += r.forces.sliding_spring_energy_change;

  IntervalSums& iv = state_.interval;
  ++iv.steps;  // (the walls' forces from the result: in a region of plain steps the next step runs)
  iv.shear_force += 0.5 * (r.wall_force_x[0] - r.wall_force_x[1]);
  iv.normal_force += 0.5 * (r.wall_force_y[1] - r.wall_force_y[0]);
  iv.dissipation_collisional += r.forces.dissipation_collisional;
  iv.dissipation_sliding += r.forces.dissipation_sliding;
  iv.wall_damping += r.wall_damping_power;
  iv.sliding_spring_change += r.forces.sliding_spring_energy_change;
  iv.external_work_rate += r.external_power;

  const std::int64_t in_stage = pr.step - pr.stage_start_step;
  switch (stage) {
    case Stage::kCompaction:
      pr.window_ly_sum += r.ly;
      if (++pr.window_count == pr.window_steps) compaction_window_done();
      break;
    case Stage::kPreStrain:
      if (in_stage >= pr.pre_strain_steps) enter(Stage::kProduction);
      break;
    case Stage::kProduction:
      if (sample_now) {
        std::vector<double> profile;
        const std::vector<double> scalars = sample_observables(state_, workspace_, params_, profile);
        series_.append(pr.step, static_cast<double>(pr.step) * dt, strain(), scalars, profile);
        state_.interval = IntervalSums{};
        if (on_sample) on_sample(series_);
      }
      if (on_frame && in_stage % pr.frame_interval == 0) on_frame(state_);
      if (in_stage >= pr.production_steps) enter(Stage::kFinished);
      break;
    default: break;
  }
}

std::int64_t Simulation::plain_steps_ahead() const {
  const Protocol& pr = state_.protocol;
  const std::int64_t after = pr.step + 1 - pr.stage_start_step;  // the next step's in_stage in account()
  // Steps before the first k >= 0 with (after + k) a multiple of `every`.
  const auto before_multiple = [after](std::int64_t every) { return (every - after % every) % every; };
  switch (pr.stage) {
    case Stage::kCompaction: return pr.window_steps - pr.window_count - 1;  // the last one ends a window
    case Stage::kPreStrain: return std::max<std::int64_t>(0, pr.pre_strain_steps - after);
    case Stage::kProduction: {
      std::int64_t plain = std::min(before_multiple(pr.sample_interval), std::max<std::int64_t>(0, pr.production_steps - after));
      if (on_frame) plain = std::min(plain, before_multiple(pr.frame_interval));
      return plain;
    }
    default: return 0;
  }
}

void Simulation::run(const std::function<bool()>& stop, std::int64_t max_steps) {
  std::int64_t taken = 0;
  for (;;) {
    if (max_steps >= 0 && taken >= max_steps) return;
    std::int64_t plain = plain_steps_ahead();
    if (max_steps >= 0) plain = std::min(plain, max_steps - taken);
    if (plain > 1 && team_size() > 1) {
      bool stopped = false;
      std::exception_ptr stop_failure;  // (so that the step under way is accounted too)
      const Stage stage = state_.protocol.stage;
      taken += advance_steps(state_, law_, workspace_, params_.skin, plain, [&](const StepResult& r) {
        account(r, false);
        if (state_.protocol.stage != stage) throw std::logic_error("Simulation::run: a plain step changed the stage");
        if (stop && !stop_failure) {  // (still called after the one more step that may follow)
          try {
            if (stop()) stopped = true;
          } catch (...) {
            stop_failure = std::current_exception();
            stopped = true;
          }
        }
        return !stopped;
      });
      if (stop_failure) std::rethrow_exception(stop_failure);
      if (stopped) return;
      continue;
    }
    ++taken;
    if (!step()) return;
    if (stop && stop()) return;
  }
}

double Simulation::stage_progress() const {
  const Protocol& pr = state_.protocol;
  const double in_stage = static_cast<double>(pr.step - pr.stage_start_step);
  switch (pr.stage) {
    case Stage::kCompaction:
      return std::min(1.0, in_stage / (static_cast<double>(pr.window_steps) * kCompactionMaxWindows));
    case Stage::kPreStrain: return in_stage / static_cast<double>(std::max<std::int64_t>(1, pr.pre_strain_steps));
    case Stage::kProduction: return in_stage / static_cast<double>(std::max<std::int64_t>(1, pr.production_steps));
    case Stage::kFinished: return 1.0;
    default: return 0.0;
  }
}

double Simulation::elastic_energy() const {
  const Grains& g = state_.grains;
  const PairList& pl = state_.pairs;
  double e = 0;
  for (std::size_t q = 0; q < pl.size(); ++q) {
    const std::int32_t i = pl.i[q], j = pl.j[q];
    const double dx = minimum_image(g.x[j] - g.x[i], state_.lx), dy = g.y[j] - g.y[i];
    const double overlap = g.radius[i] + g.radius[j] - std::sqrt(dx * dx + dy * dy);
    if (overlap <= 0) continue;
    e += 0.5 * law_.k_n * overlap * overlap + 0.5 * law_.k_t * pl.xi[q] * pl.xi[q];
  }
  return e;
}

}  // namespace granflow

namespace granflow {

namespace {
template <class T, class A>
std::size_t bytes(const std::vector<T, A>& v) {
  return v.capacity() * sizeof(T);
}
}  // namespace

void Simulation::set_records_near_span(std::int64_t span) {
  workspace_.near_span = span;
  attach_workspace(state_, law_, workspace_);
}

std::size_t Simulation::memory_bytes() const {
  const SimState& s = state_;
  const Grains& g = s.grains;
  std::size_t b = 0;
  for (const auto* v : {&g.x, &g.y, &g.vx, &g.vy, &g.w, &g.fx, &g.fy, &g.torque, &g.radius, &g.mass, &s.pairs.xi,
                        &s.pairs.x_at_build, &s.pairs.y_at_build})
    b += bytes(*v);
  b += bytes(s.wall_dx) + bytes(s.wall_dy) + bytes(g.image) + bytes(s.pairs.i) + bytes(s.pairs.j);
  const ForceWorkspace& w = workspace_;
  b += bytes(w.gather.overflow_begin) + bytes(w.gather.areas) + bytes(w.gather.handed_over) +
       bytes(w.gather.slot_base) + bytes(w.gather.far) + bytes(w.gather.pair_count_of) +
       bytes(w.gather.index.first_begin) + bytes(w.gather.index.second_begin) + bytes(w.gather.index.second_pairs) +
       bytes(w.gather.block_first_pair) + bytes(w.gather.block_end_pair);
  b += bytes(w.pair_blocks) + bytes(w.inverse_mass) + bytes(w.inverse_inertia);
  // The per-pair details are made at the first sample step and kept: counted as a run that samples
  // holds them, so that the figure does not depend on whether a sample step has run yet.
  const std::size_t m = s.pairs.size();
  for (const auto* v : {&w.pair_fn, &w.pair_ft, &w.pair_ut, &w.pair_fx, &w.pair_fy})
    b += std::max(v->capacity(), m) * sizeof(double);
  b += std::max(w.pair_state.capacity(), m) * sizeof(ContactState);
  return b;
}

}  // namespace granflow
