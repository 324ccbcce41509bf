#pragma once
// A summary file as `analyze` reads it (analyze/inputs load_inputs: JSON or CSV rows, a
// correlation curve without a fit is fitted) and everything it renders from the rows.
#include <filesystem>
#include <vector>

#include "commands.hpp"
#include "fuzz_support.hpp"
#include "inputs.hpp"
#include "tables.hpp"

namespace granflow::fuzz {

inline void read_summary_like_analyze(const char* target, const std::filesystem::path& file) {
  using namespace granflow::analyze;
  std::vector<RunRecord> runs;
  expect_clean_rejection(target, [&] { runs = load_inputs({file.string()}, LoadOptions{}); });
  if (runs.empty()) return;
  // Each command on its own: one refusing the rows (no correlation curve to fit, say) must not
  // keep the others from meeting them.
  expect_clean_rejection(target, [&] {
    for (const char* format : {"table", "json", "csv"}) (void)render_summary(runs, format);
  });
  expect_clean_rejection(target, [&] { (void)render_fits(runs, FitOptions{}, false, true); });
  expect_clean_rejection(target, [&] { (void)render_fits(runs, FitOptions{}, true, false); });
  expect_clean_rejection(target, [&] { (void)render_filter(runs, FilterOptions{}, false); });
  expect_clean_rejection(target, [&] { (void)render_exponents(runs, ExponentOptions{}, true); });
  expect_clean_rejection(target, [&] { (void)render_phase(runs, false); });
  expect_clean_rejection(target, [&] {
    const TableOptions t;
    (void)render_table1(runs, t);
    (void)render_table2(runs, t);
  });
}

}  // namespace granflow::fuzz
