// The observables of an H5MD file (common/observables read_observables: /observables/<name>/value
// and /observables/strain/{step,time,value}), and the production summary made from them
// (common/summary), with the fixture run's parameters.
#include "fuzz_support.hpp"
#include "h5_mutator.hpp"
#include "h5.hpp"
#include "observables.hpp"
#include "run_directory.hpp"
#include "summary.hpp"

using namespace granflow;

GRANFLOW_HDF5_MUTATOR()

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = fuzz::scratch() / "observables.h5";
  static const Parameters p = run_dir::read_parameters(fuzz::fixture_run("observables"));
  fuzz::write_file(file, data, size);
  fuzz::expect_clean_rejection("fuzz_observables", [&] {
    const ObservableSeries s = read_observables(h5::File::open_read(file));
    if (s.samples() > 0) (void)to_json(summarize(p, s));
  });
  return 0;
}
