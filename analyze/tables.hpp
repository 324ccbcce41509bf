#pragma once
// The paper's Table I (exponents per regime) and Table II (eta per mu_p) regenerated from run
// records, the paper's values (data/paper/table1.csv, table2.csv) beside ours; every one of our
// cells with its standard error and the number of runs behind it. Markdown, CSV or LaTeX.
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "decorrelation_fit.hpp"
#include "exponents.hpp"
#include "run_record.hpp"

namespace granflow::analyze {

struct PaperTable1Row {
  std::string regime;
  double mu_p = 0;
  std::string relation, exponent, prediction, measured;
};
struct PaperTable2Row {
  double mu_p = 0;
  std::string eta;
};

// The default folder of the transcribed tables (data/paper of the source tree).
std::filesystem::path default_paper_dir();
std::vector<PaperTable1Row> read_paper_table1(const std::filesystem::path& file);
std::vector<PaperTable2Row> read_paper_table2(const std::filesystem::path& file);

// "0.48 ± 0.03" with the error to two significant digits (tex: "$0.48 \pm 0.03$").
std::string format_with_error(double value, double error, bool tex = false);
// Its two numbers, for columns: {"0.48", "0.03"}; {"0.48", ""} without an error.
std::pair<std::string, std::string> value_and_error(double value, double error);

struct TableOptions {
  std::string format = "md";  // md, csv, tex
  std::filesystem::path paper_dir = default_paper_dir();
  ExponentOptions exponents;
  FitOptions fit;
  std::vector<double> left_out_mu_p;  // of the runs the filter left out: a row without runs counts them
};

std::string render_table1(const std::vector<RunRecord>& runs, const TableOptions& o);
std::string render_table2(const std::vector<RunRecord>& runs, const TableOptions& o);

}  // namespace granflow::analyze
