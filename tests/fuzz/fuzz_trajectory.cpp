// trajectory.h5 of a run directory (common/trajectory_store TrajectoryReader, through analyze's
// TrajectoryBlocks, load_run and the autocorrelation, and `sim status`). The directory holds the
// fixture run's run.ini, status.json and sealed segment, so a trajectory.h5 whose virtual datasets
// map them reads real data; the input may just as well be a self-contained file.
#include "h5_mutator.hpp"
#include "run_readers.hpp"

using namespace granflow;

GRANFLOW_HDF5_MUTATOR()

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto dir = fuzz::fixture_run("trajectory");
  fuzz::write_file(dir / kTrajectoryFile, data, size);
  fuzz::read_run_like_analyze("fuzz_trajectory", dir);
  return 0;
}
