#pragma once
// Everything `analyze` and `sim status` read from a run directory, as the fuzz targets of
// trajectory.h5 and of a segment file drive it: each reader on its own, so that one rejecting the
// input does not keep the others from meeting it.
#include <filesystem>

#include "fuzz_support.hpp"
#include "inputs.hpp"
#include "run.hpp"
#include "trajectory_blocks.hpp"
#include "trajectory_store.hpp"

namespace granflow::fuzz {

inline void read_run_like_analyze(const char* target, const std::filesystem::path& dir) {
  using namespace granflow::analyze;
  // `analyze summary DIR`: the trajectory, run.ini, the observables, the summary, block
  // averages, the velocity autocorrelation and its fit.
  expect_clean_rejection(target, [&] {
    LoadOptions o;
    o.correlate = true;
    (void)load_run(dir, o);
  });
  // The reader's other views.
  expect_clean_rejection(target, [&] {
    const TrajectoryReader r(dir);
    (void)r.frame_strains();
    (void)r.parameters_ini();
    if (r.grains() > 0) (void)r.grain_velocity_series(r.grains() - 1);
    if (r.frames() > 0) (void)r.frame_velocities(r.frames() - 1);
  });
  // `analyze plot` and the homogeneity scores: positions and walls of a frame (the velocity
  // blocks are read by the autocorrelation in load_run).
  expect_clean_rejection(target, [&] {
    const TrajectoryBlocks b(dir);
    (void)b.creator_version();
    if (b.frames() > 0) {
      (void)b.positions(0);
      (void)b.wall_positions(b.frames() - 1);
    }
  });
  // `sim status DIR --json` (the plain-text form prints the same fields: fuzz_status_json).
  expect_clean_rejection(target, [&] {
    const QuietStdStreams quiet;
    (void)print_status(dir, true);
  });
  // `sim status DIR --verify`: every sealed segment's data against its checksums.
  expect_clean_rejection(target, [&] {
    const QuietStdStreams quiet;
    (void)print_status(dir, true, true);
  });
}

}  // namespace granflow::fuzz
