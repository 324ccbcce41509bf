#pragma once
// The paper's protocol (DESIGN.md §3): gas -> compaction under P -> pre-strain -> production,
// sampling the observables every d_eps. Knows nothing of files or the command line.
#include <functional>

#include "contact_law.hpp"
#include "forces.hpp"
#include "integrator.hpp"
#include "observables.hpp"
#include "parameters.hpp"
#include "state.hpp"

namespace granflow {

// Compaction is steady when two successive windows' mean L_y changed by less than this, relative.
inline constexpr double kCompactionTolerance = 1e-4;
inline constexpr int kCompactionMinWindows = 4;

// The shear stages' step counts for `p` (DESIGN.md §3), rounded as the protocol runs them: they
// follow from gdot dt alone, so they are known before the compaction (estimate_cost uses them).
struct ShearSchedule {
  std::int64_t pre_strain_steps = 0;
  std::int64_t sample_interval = 1;   // steps between samples
  std::int64_t production_steps = 0;  // whole sampling intervals, at least one
  std::int64_t frame_interval = 1;    // steps between frames
};
ShearSchedule shear_schedule(const Parameters& p);

class Simulation {
 public:
  // Prepares the gas (stage 0) and enters compaction.
  explicit Simulation(const Parameters& p);
  // Continues from a saved state (a checkpoint), exactly where it stopped.
  Simulation(const Parameters& p, SimState saved);

  // Extends (or shortens, never below what is done) the production stage, e.g. on resume with a
  // larger --production-strain; reopens a finished run.
  void set_production_strain(double strain);
  // The production stage's length in steps for `strain`: whole sampling intervals, at least one
  // (what set_production_strain sets, before its floor of what is done). Needs the shear started.
  static std::int64_t production_steps_for(const Protocol& pr, double strain, double time_step);

  // Advances one time step, moving through the stages; returns false once finished.
  bool step();
  // Advances until finished, until stop() returns true (checked after every step) or, if
  // max_steps >= 0, for at most max_steps steps. The same steps as step() in a loop, the same
  // bits. With more than one thread, the steps between two that sample, write a frame, rebuild the
  // list or change the stage run in one parallel region (advance_steps): there stop() is called
  // on one thread while the others already run the next step's forces, and a true from it takes
  // effect after that next step (whose stop() is called too). So stop() may read the protocol (the
  // step, the stage, strain()) and the observables, but not the particles, pairs or walls; it
  // must not write a checkpoint (return true, write it, and call run again), step the simulation,
  // change the protocol (the production strain) or the callbacks: the count of plain steps is
  // fixed when a region starts (a stage changed inside it throws std::logic_error). After a step
  // run on its own (one that sampled, wrote a frame or changed the stage, or one thread's), stop()
  // is called with no step under way, and its true stops right there. An exception from stop()
  // reaches the caller in the same way, after the step under way, which is accounted.
  void run(const std::function<bool()>& stop = {}, std::int64_t max_steps = -1);
  // The steps from here that will sample nothing, call no callback and change no stage.
  std::int64_t plain_steps_ahead() const;

  bool finished() const { return state_.protocol.stage == Stage::kFinished; }
  const SimState& state() const { return state_; }
  SimState& state() { return state_; }
  const Parameters& parameters() const { return params_; }
  const ObservableSeries& observables() const { return series_; }
  const ContactLaw& law() const { return law_; }
  // Progress through the current stage in [0, 1] (compaction: windows used of the maximum).
  double stage_progress() const;
  // Elastic energy stored in the contact springs (normal and tangential).
  double elastic_energy() const;
  // Bytes held by the state and the force workspace (vector capacities).
  std::size_t memory_bytes() const;
  // Set when compaction hit kCompactionMaxWindows before L_y was steady.
  bool compaction_capped() const { return state_.protocol.compaction_capped; }
  // Shear strain since shear began (0 before).
  double strain() const;
  // Tests: the force records' near span (PairGather, ForceWorkspace::near_span; 0: the gather's
  // own choice; > 0 rings the records of any size, < 0 of none). Changes no result.
  void set_records_near_span(std::int64_t span);
  const ForceWorkspace& workspace() const { return workspace_; }
  // `sim bench --phase-times`: each thread's time per phase of the steps in one parallel region.
  PhaseTimes& phase_times() { return workspace_.phases; }

  // Called on every stage change (from, to).
  std::function<void(Stage, Stage)> on_stage;
  // Called after each production step that is a frame step (state at that step).
  std::function<void(const SimState&)> on_frame;
  // Called with each new sample (already appended to observables()).
  std::function<void(const ObservableSeries&)> on_sample;

 private:
  void enter(Stage next);
  void start_shear();
  void compaction_window_done();
  // The step's bookkeeping after advance(): energy and interval sums, stages, samples, frames.
  void account(const StepResult& r, bool sample_now);

  Parameters params_;
  ContactLaw law_;
  SimState state_;
  ForceWorkspace workspace_;
  ObservableSeries series_;
};

// Shear strain since shear began (0 before) at the protocol's step, with time step `dt`: what
// Simulation::strain gives, for a checkpoint's protocol read without a Simulation.
double strain_at(const Protocol& pr, double dt);

}  // namespace granflow
