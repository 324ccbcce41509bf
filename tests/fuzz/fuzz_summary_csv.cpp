// A summary file in CSV (analyze/inputs load_summary_file, analyze/run_record), as written by
// `analyze summary --csv` and read back by every analyze command; summary_readers.hpp.
#include "summary_readers.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = granflow::fuzz::scratch() / "summaries.csv";
  granflow::fuzz::write_file(file, data, size);
  granflow::fuzz::read_summary_like_analyze("fuzz_summary_csv", file);
  return 0;
}
