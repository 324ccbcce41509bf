// A checkpoint file (sim/checkpoint: read_checkpoint, what `sim resume` loads): the file
// checksum, verified before libhdf5 reads anything, then our reads of every field, the field
// checksum and the size checks. The structure-aware mutator (h5_mutator.hpp) reseals what it
// changes, so that its checkpoints get past both checksums to the checks behind them; byte
// mutations are left unsealed and must be refused by the file checksum.
#include "checkpoint.hpp"
#include "fuzz_support.hpp"
#include "h5_mutator.hpp"

using namespace granflow;

GRANFLOW_HDF5_MUTATOR([](const std::filesystem::path& file) {
  try {
    reseal_checkpoint(file);
  } catch (const IoError&) {
  }
})

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = fuzz::scratch() / "checkpoint.h5";
  fuzz::write_file(file, data, size);
  fuzz::expect_clean_rejection("fuzz_checkpoint", [&] { (void)read_checkpoint(file); });
  return 0;
}
