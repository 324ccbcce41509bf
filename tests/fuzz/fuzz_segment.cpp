// A sealed segment file (segments/segment-000000.h5) read through the fixture run's
// trajectory.h5, whose virtual datasets map it: what `analyze` and `sim status` meet when a
// segment is damaged while trajectory.h5 is intact.
#include "h5_mutator.hpp"
#include "run_readers.hpp"

using namespace granflow;

GRANFLOW_HDF5_MUTATOR()

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto dir = fuzz::fixture_run("segment");
  fuzz::write_file(dir / segment_name(0), data, size);
  fuzz::read_run_like_analyze("fuzz_segment", dir);
  return 0;
}
