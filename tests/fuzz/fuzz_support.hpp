#pragma once
// Shared pieces of the libFuzzer targets (tests/fuzz/README.md). Each target writes the fuzz
// input to a file in a per-process temporary directory and hands it to the real reader, as
// `sim` or `analyze` would meet it. A reader may reject an input only with granflow's own error
// types (InputError, IoError and their subclasses); anything else that escapes — another
// exception, a crash, undefined behaviour, a leak, an HDF5 object left open — is a bug, and
// the target turns it into a crash that libFuzzer (or the replay driver) reports.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

namespace granflow::fuzz {

// The per-process scratch directory (created on first use under $TMPDIR or /tmp, removed at exit).
const std::filesystem::path& scratch();

// A read-only copy of the fixture run of tests/fuzz/fixtures/run (run.ini, status.json,
// trajectory.h5, segments/) in its own subdirectory of scratch(), made once per process.
std::filesystem::path fixture_run(const std::string& name);

// Writes the bytes to `file` (truncating).
void write_file(const std::filesystem::path& file, const std::uint8_t* data, std::size_t size);

// Runs `body`; InputError and IoError are the expected outcome of a bad input and are swallowed.
// Any other exception aborts with its type and message. Afterwards no HDF5 object may be open
// (a handle leak would also keep files open across inputs): that aborts too.
void expect_clean_rejection(const char* target, const std::function<void()>& body);

// std::cout and std::cerr go nowhere while one of these lives (readers that print reports).
class QuietStdStreams {
 public:
  QuietStdStreams();
  ~QuietStdStreams();
  QuietStdStreams(const QuietStdStreams&) = delete;
  QuietStdStreams& operator=(const QuietStdStreams&) = delete;

 private:
  std::streambuf* out_;
  std::streambuf* err_;
};

}  // namespace granflow::fuzz
