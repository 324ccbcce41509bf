#pragma once
// Typed errors. Library code throws; each program's main() maps them to the exit statuses of
// DESIGN.md §9: 0 success, 2 bad usage or bad input, 3 interrupted after a clean checkpoint (or,
// `sim resume`, before the run went on: nothing changed), 1 anything else.
#include <stdexcept>
#include <string>

namespace granflow {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitInterrupted = 3;

// A wrong option, an impossible parameter, a missing or malformed input file.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A failure while reading or writing run data (HDF5, file system).
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The integration became unstable: a position or velocity is no longer finite.
class InstabilityError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace granflow
