// A summary file in JSON (analyze/inputs load_summary_file, analyze/run_record), as written by
// `analyze summary --json` and read back by every analyze command; summary_readers.hpp.
#include "summary_readers.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = granflow::fuzz::scratch() / "summaries.json";
  granflow::fuzz::write_file(file, data, size);
  granflow::fuzz::read_summary_like_analyze("fuzz_summary_json", file);
  return 0;
}
