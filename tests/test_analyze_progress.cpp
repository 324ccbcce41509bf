// analyze's progress line (analyze/progress.hpp): what it says, when it writes to a terminal and
// to a log, and the runs load_inputs counts for it.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "analyze_fixtures.hpp"
#include "inputs.hpp"
#include "progress.hpp"
#include "sim_process.hpp"
#include "text.hpp"

using namespace granflow;
using namespace granflow::analyze;
using namespace std::chrono_literals;

namespace {

std::size_t count_of(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

}  // namespace

TEST(AnalyzeProgress, TextNamesTheRunThePhaseAndTheTime) {
  EXPECT_EQ(ProgressLine::text("analyze report", {3, 25, "mu0.3_I0.01", "C(eps)", 0.409}, 12.7),
            "analyze report: run 3 of 25, mu0.3_I0.01: C(eps) 40 % (12 s)");
  EXPECT_EQ(ProgressLine::text("analyze summary", {1, 2, "a", "", -1}, 0.2), "analyze summary: run 1 of 2, a (0 s)");
  EXPECT_EQ(ProgressLine::text("analyze summary", {1, 2, "a", "C(eps)", -1}, 3),
            "analyze summary: run 1 of 2, a: C(eps) (3 s)");
  EXPECT_EQ(ProgressLine::text("x", {1, 1, "a", "C(eps)", 1.0}, 0), "x: run 1 of 1, a: C(eps) 100 % (0 s)");
}

// To a log: nothing for short work, then a plain line at most every interval.
TEST(AnalyzeProgress, ALogGetsALineOnlyAfterEachInterval) {
  std::ostringstream out;
  const auto t0 = ProgressLine::Clock::now();
  {
    ProgressLine line("analyze summary", false, out, 80, 10s, t0);
    line.update({1, 3, "a", "", -1}, t0 + 1s);
    line.update({1, 3, "a", "C(eps)", 0.5}, t0 + 5s);
    EXPECT_EQ(out.str(), "");
    line.update({2, 3, "b", "", -1}, t0 + 11s);
    line.update({2, 3, "b", "C(eps)", 0.5}, t0 + 15s);
    line.update({3, 3, "c", "C(eps)", 0.25}, t0 + 23s);
  }
  EXPECT_EQ(out.str(),
            "analyze summary: run 2 of 3, b (11 s)\n"
            "analyze summary: run 3 of 3, c: C(eps) 25 % (23 s)\n");  // (and nothing at the end)
}

// On a terminal: one line rewritten in place (a new run at once, within a run every 0.2 s at
// most), erased at the end.
TEST(AnalyzeProgress, ATerminalLineIsRewrittenAndErased) {
  std::ostringstream out;
  const auto t0 = ProgressLine::Clock::now();
  {
    ProgressLine line("analyze fit", true, out, 80, 10s, t0);
    line.update({1, 2, "a", "", -1}, t0);
    line.update({1, 2, "a", "C(eps)", 0.1}, t0 + 50ms);  // too soon: not drawn
    line.update({1, 2, "a", "C(eps)", 0.6}, t0 + 300ms);
    line.update({2, 2, "b", "", -1}, t0 + 310ms);  // another run: drawn at once
    EXPECT_EQ(out.str(), "\r\033[Kanalyze fit: run 1 of 2, a (0 s)"
                         "\r\033[Kanalyze fit: run 1 of 2, a: C(eps) 60 % (0 s)"
                         "\r\033[Kanalyze fit: run 2 of 2, b (0 s)");
  }
  EXPECT_EQ(out.str().substr(out.str().size() - 4), "\r\033[K");
  std::ostringstream unused;
  { ProgressLine line("analyze fit", true, unused); }
  EXPECT_EQ(unused.str(), "");  // (nothing to erase)
}

// A line wider than the terminal wraps, and is then not rewritten in place (each redraw left a
// line on an 80-column terminal: a re-test): cut short of the last column, at a character's start.
TEST(AnalyzeProgress, ATerminalLineIsCutToItsWidth) {
  std::ostringstream out;
  const auto t0 = ProgressLine::Clock::now();
  {
    ProgressLine line("analyze summary", true, out, 40, 10s, t0);
    line.update({1, 2, "mu0.3_I0.01_\u00e9\u00e9\u00e9\u00e9\u00e9\u00e9", "C(eps)", 0.5}, t0);
  }
  const std::string drawn = out.str().substr(0, out.str().size() - 4);  // (less the erase at the end)
  ASSERT_EQ(drawn.rfind("\r\033[K", 0), 0u) << drawn;
  const std::string text = drawn.substr(4);
  EXPECT_LE(text.size(), 39u) << text;
  EXPECT_GE(text.size(), 38u) << text;  // (one byte less where a character would be split)
  EXPECT_EQ(text.rfind("analyze summary: run 1 of 2, mu0.3_I0.0", 0), 0u) << text;
  EXPECT_TRUE(is_valid_utf8(text)) << text;
}

TEST(AnalyzeProgress, RunNamesAreTheirDirectories) {
  EXPECT_EQ(run_name("campaign/runs/mu0.3_I0.01"), "mu0.3_I0.01");
  EXPECT_EQ(run_name("campaign/runs/mu0.3_I0.01/"), "mu0.3_I0.01");
  EXPECT_EQ(run_name("campaign/runs/mu0.3_I0.01/trajectory.h5"), "mu0.3_I0.01");
  EXPECT_EQ(run_name("./x/./"), "x");
  EXPECT_EQ(run_name("."), ".");
}

// load_inputs counts the run directories given, shows each as it reads it, and its C(eps).
TEST(AnalyzeProgress, LoadInputsShowsEachRunOfAll) {
  const granflow::testing::TempDir temp("granflow-progress");
  const std::filesystem::path& dir = temp.path();
  granflow::testing::SyntheticRun s;
  s.p.grains = 60;
  s.frames = 40;
  granflow::testing::write_synthetic_run(dir / "first", s);
  s.p.seed = 2;
  granflow::testing::write_synthetic_run(dir / "second", s);
  std::ostringstream out;
  std::size_t loaded = 0;
  {
    ProgressLine line("analyze summary", true, out, 200, 0s);
    LoadOptions o;
    o.progress = &line;
    loaded = load_inputs({(dir / "first").string(), (dir / "second" / "trajectory.h5").string()}, o).size();
  }
  EXPECT_EQ(loaded, 2u);
  const std::string text = out.str();
  EXPECT_EQ(count_of(text, "analyze summary: run 1 of 2, first ("), 1u) << text;
  EXPECT_EQ(count_of(text, "analyze summary: run 2 of 2, second ("), 1u) << text;
  EXPECT_GE(count_of(text, "run 2 of 2, second: C(eps)"), 1u) << text;
  EXPECT_GE(count_of(text, "run 1 of 2, first: verifying"), 1u) << text;  // (the check, through this line)
  EXPECT_EQ(text.find("of 3"), std::string::npos);
}
