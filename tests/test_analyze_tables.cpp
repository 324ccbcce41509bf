// Tables I and II regenerated from the committed summaries under data/test-summaries equal the
// committed expected files (regenerate them with the commands in data/test-summaries/README.md
// when the analysis changes on purpose).
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "commands.hpp"
#include "homogeneity.hpp"
#include "inputs.hpp"
#include "tables.hpp"

using namespace granflow::analyze;

namespace {
std::string slurp(const std::string& f) {
  std::ifstream in(f);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
const std::string kDir = std::string(GRANFLOW_SOURCE_DIR) + "/data/test-summaries/";
}  // namespace

TEST(AnalyzeTables, RegeneratedFromCommittedSummaries) {
  const auto all = load_inputs({kDir + "summaries.json"}, {});
  ASSERT_EQ(all.size(), 27u);
  const auto kept = kept_runs(all, {}, false);
  EXPECT_EQ(kept.size(), 26u);  // one run has a shear band
  TableOptions o;
  o.paper_dir = std::string(GRANFLOW_SOURCE_DIR) + "/data/paper";
  for (const char* format : {"md", "csv", "tex"}) {
    o.format = format;
    EXPECT_EQ(render_table1(kept, o), slurp(kDir + "expected-table1." + format)) << format;
    EXPECT_EQ(render_table2(kept, o), slurp(kDir + "expected-table2." + format)) << format;
  }
}

// A row whose runs the filter left out says so (and how many), not that there are none: here
// every run fails a shear-band threshold below any score.
TEST(AnalyzeTables, ARowWhoseRunsTheFilterLeftOutSaysSo) {
  const auto all = load_inputs({kDir + "summaries.json"}, {});
  FilterOptions strict;
  strict.shear_band_threshold = -1;
  TableOptions o;
  o.paper_dir = std::string(GRANFLOW_SOURCE_DIR) + "/data/paper";
  ASSERT_TRUE(kept_runs(all, strict, false, &o.left_out_mu_p).empty());
  EXPECT_EQ(o.left_out_mu_p.size(), all.size());
  std::vector<double> none;
  EXPECT_EQ(kept_runs(all, strict, true, &none).size(), all.size());
  EXPECT_TRUE(none.empty());  // (--include-rejected: none left out)
  const std::string left_out = "the filter left out 9 runs at this mu_p: analyze filter says why";
  // (the mu_p cell of a markdown row: the first in Table II, the second in Table I)
  const auto cell = [](const std::string& line, int k) {
    std::size_t at = 0;
    for (int n = 0; n <= k; ++n) at = line.find('|', at) + 1;
    return line.substr(at + 1, line.find('|', at) - at - 2);
  };
  for (int which : {1, 2}) {
    const std::string table = which == 1 ? render_table1({}, o) : render_table2({}, o);
    std::istringstream in(table);
    int rows = 0;
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("| ", 0) != 0 || line.find("— (") == std::string::npos) continue;  // (a row of a failed value)
      const std::string mu_p = cell(line, which == 1 ? 1 : 0);
      const bool ran = mu_p == "0" || mu_p == "0.3" || mu_p == "10";
      EXPECT_NE(line.find(ran ? left_out : "no runs at this mu_p"), std::string::npos) << line;
      ++rows;
    }
    EXPECT_GE(rows, 3) << table;
  }
}

TEST(AnalyzeTables, PaperValuesAreTranscribed) {
  const auto t1 = read_paper_table1(default_paper_dir() / "table1.csv");
  ASSERT_EQ(t1.size(), 9u);
  EXPECT_EQ(t1[1].measured, "1.10");
  EXPECT_EQ(t1[5].exponent, "alpha_mu");
  const auto t2 = read_paper_table2(default_paper_dir() / "table2.csv");
  ASSERT_EQ(t2.size(), 9u);
  EXPECT_EQ(t2.back().eta, "0.75");
}

TEST(AnalyzeTables, ErrorsToTwoDigits) {
  EXPECT_EQ(format_with_error(0.4837, 0.0312), "0.484 ± 0.031");
  EXPECT_EQ(format_with_error(1.2, 0.31), "1.20 ± 0.31");
  EXPECT_EQ(format_with_error(12.34, 1.5), "12.3 ± 1.5");
}

// The text summary's columns line up whatever the widths of the values ("0.849258 ± 0.000032"
// overflowed a fixed width and pushed the rest of its row aside): every row's last column starts
// where the header's does, counted in characters ("±" is two bytes).
TEST(AnalyzeTables, TextSummaryColumnsLineUp) {
  auto all = load_inputs({kDir + "summaries.json"}, {});
  ASSERT_FALSE(all.empty());
  all[0].summary.phi = 0.849258;
  all[0].estimates["phi"].error = 0.000032;
  all[1].source = "a/run/directory/with/a/very/long/name/indeed";
  const std::string text = render_summary(all, "table");
  auto chars_before = [](const std::string& line, std::size_t byte) {
    std::size_t n = 0;
    for (std::size_t k = 0; k < byte; ++k) n += (static_cast<unsigned char>(line[k]) & 0xC0) != 0x80;
    return n;
  };
  std::istringstream in(text);
  std::string header, line;
  std::getline(in, header);
  const std::size_t column = chars_before(header, header.find("homogeneous"));
  std::size_t rows = 0;
  while (std::getline(in, line) && line.rfind("(errors", 0) != 0) {
    const std::size_t last = line.find_last_of(' ') + 1;
    EXPECT_EQ(chars_before(line, last), column) << line;
    ++rows;
  }
  EXPECT_EQ(rows, all.size());
  EXPECT_NE(text.find("0.849258 ± 0.000032"), std::string::npos);
}
