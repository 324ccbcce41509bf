#pragma once
// A structure-aware mutator for the HDF5 fuzz targets (libFuzzer builds only). Byte flips in an
// HDF5 file mostly test libhdf5's own parser (whose metadata checksums refuse most of them); what
// granflow's readers must cope with is a well-formed file with the wrong content. So most
// mutations go through the HDF5 library on a copy of the input: values of datasets and
// attributes set to edge cases (NaN, infinities, huge, negative, off by one), datasets reshaped
// (a dimension changed, the rank changed, a huge declared shape with no storage behind it),
// retyped, or deleted, links and attributes deleted, strings (run.ini) edited line by line. The
// rest are libFuzzer's byte mutations, which keep libhdf5 itself exercised on damaged files.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>

namespace granflow::fuzz {

// `after` (optional) runs on the mutated file before it is read back, e.g. to re-seal a checkpoint.
std::size_t mutate_hdf5(std::uint8_t* data, std::size_t size, std::size_t max_size, unsigned seed,
                        const std::function<void(const std::filesystem::path&)>& after = {});

}  // namespace granflow::fuzz

// In a libFuzzer build, GRANFLOW_HDF5_MUTATOR(after) defines the target's custom mutator.
#ifdef GRANFLOW_LIBFUZZER
#define GRANFLOW_HDF5_MUTATOR(...)                                                                        \
  extern "C" std::size_t LLVMFuzzerCustomMutator(std::uint8_t* data, std::size_t size, std::size_t max_size, \
                                                 unsigned int seed) {                                     \
    return granflow::fuzz::mutate_hdf5(data, size, max_size, seed __VA_OPT__(, ) __VA_ARGS__);           \
  }
#else
#define GRANFLOW_HDF5_MUTATOR(...)
#endif
