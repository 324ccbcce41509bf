#pragma once
// `analyze report`: every table, text and picture into one folder with an index.md linking them,
// and a provenance note (the runs, their parameters and the code versions) for every table.
#include <filesystem>
#include <vector>

#include "exponents.hpp"
#include "homogeneity.hpp"
#include "plots.hpp"
#include "run_record.hpp"
#include "tables.hpp"

namespace granflow::analyze {

struct ReportOptions {
  FilterOptions filter;
  bool include_rejected = false;
  TableOptions tables;
  PlotOptions plots;
  std::vector<std::string> notes;  // on the inputs (repeats, skipped and unfinished runs), for the index
};

// `all` are every loaded run (the filter decides which enter the tables). Writes into `dir`,
// which exists and is empty (the caller stages it).
void write_report(const std::vector<RunRecord>& all, const std::filesystem::path& dir, const ReportOptions& o);

}  // namespace granflow::analyze
