// The `sim` command's handling of bad input (DESIGN.md §9): every bad option, value, config
// file, output directory or subcommand gets a message on stderr naming what is wrong (the
// parameter and its valid range for a range error), exit status 2, and creates or changes no
// file. Plus the library side of the same contract: validation bounds, the command line winning
// over a config file, and run.ini round trips. No test here runs a simulation.
#include <fcntl.h>
#include <sched.h>
#include <sys/stat.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <boost/program_options.hpp>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "error.hpp"
#include "parameter_options.hpp"
#include "parameters.hpp"
#include "run_directory.hpp"
#include "text.hpp"
#include "cli_parameters.hpp"
#include "file_support.hpp"
#include "h5.hpp"
#include "sim_process.hpp"
#include "trajectory_store.hpp"

#ifndef GRANFLOW_SIM_BINARY
#error "GRANFLOW_SIM_BINARY (the path of the sim executable) must be defined by the build"
#endif

namespace granflow {
namespace {

namespace fs = std::filesystem;
namespace po = boost::program_options;

// A bad-input run that does not stop by itself within this many seconds is killed (SIGALRM):
// it would have started a simulation.
constexpr unsigned kChildTimeoutSeconds = 20;

void write_text(const fs::path& file, const std::string& text) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  ASSERT_TRUE(out) << "cannot write " << file;
}

using granflow::testing::slurp;
using granflow::testing::Snapshot;
using granflow::testing::snapshot;
using granflow::testing::TempDir;

struct Result {
  bool exited = false;  // false: killed by a signal (status then holds the signal)
  int status = -1;
  std::string out, err;
};

// Runs the sim executable with `args` in the working directory `cwd`, stdin from /dev/null,
// stdout and stderr captured into files in `capture` (which must lie outside `cwd`).
Result run_sim(const std::vector<std::string>& args, const fs::path& cwd, const fs::path& capture,
               unsigned timeout_seconds = kChildTimeoutSeconds, int pending_signal = 0) {
  const pid_t pid = granflow::testing::spawn_sim(args, cwd, capture, timeout_seconds, pending_signal);
  const int wstatus = granflow::testing::wait_status(pid);
  Result r;
  r.exited = WIFEXITED(wstatus);
  r.status = r.exited ? WEXITSTATUS(wstatus) : WTERMSIG(wstatus);
  r.out = slurp(capture / "stdout");
  r.err = slurp(capture / "stderr");
  return r;
}

// The word that follows `prefix` in `text` (up to the next blank); empty, with a failure, if
// `prefix` is not there.
std::string word_after(const std::string& text, const std::string& prefix) {
  const auto at = text.find(prefix);
  if (at == std::string::npos) {
    ADD_FAILURE() << "no '" << prefix << "' in:\n" << text;
    return "";
  }
  const auto from = at + prefix.size();
  return text.substr(from, text.find(' ', from) - from);
}

std::string joined(const std::vector<std::string>& args) {
  std::string s = "sim";
  for (const auto& a : args) s += " '" + a + "'";
  return s;
}

// Each test gets a fresh temporary root: work/ is the working directory of the sim process (and
// holds whatever input files the test prepares), capture/ receives its stdout and stderr.
class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directory(work());
    fs::create_directory(capture());
  }

  fs::path work() const { return root_.path() / "work"; }
  fs::path capture() const { return root_.path() / "capture"; }
  std::string out_dir() const { return (work() / "out").string(); }

  // Runs sim with `args` and expects bad-input handling: exit status 2, nothing on stdout (unless
  // it prints a `report`, as --verify does of damaged data), a message on stderr containing each
  // of `needles` (with the command's prefix once only), and the working directory exactly as it was.
  Result expect_rejected(const std::vector<std::string>& args, const std::vector<std::string>& needles,
                         bool report = false) {
    SCOPED_TRACE(joined(args));
    const Snapshot before = snapshot(work());
    const Result r = run_sim(args, work(), capture());
    EXPECT_TRUE(r.exited) << "killed by signal " << r.status << " (SIGALRM: it did not stop by itself)\nstderr:\n"
                          << r.err.substr(0, 4000);
    if (r.exited) {
      EXPECT_EQ(r.status, kExitBadInput) << "stderr:\n" << r.err.substr(0, 4000);
    }
    if (!report) {
      EXPECT_EQ(r.out, "") << "bad input must print nothing on stdout";
    }
    EXPECT_FALSE(r.err.empty()) << "bad input must be explained on stderr";
    for (const auto& needle : needles)
      EXPECT_NE(r.err.find(needle), std::string::npos) << "stderr does not mention '" << needle << "':\n" << r.err;
    if (!args.empty()) {
      const std::string prefix = "sim " + args[0] + ": ";
      EXPECT_EQ(r.err.find(prefix + prefix), std::string::npos) << "doubled prefix:\n" << r.err;
    }
    const Snapshot after = snapshot(work());
    EXPECT_EQ(after, before) << "a rejected command created, removed or changed files";
    return r;
  }

  // `sim run --out work/out ARGS...`
  std::vector<std::string> run_args(const std::vector<std::string>& args) const {
    std::vector<std::string> all = {"run", "--out", out_dir()};
    all.insert(all.end(), args.begin(), args.end());
    return all;
  }

  TempDir root_;
};

// Valid parameters of a small, short run: should a rejection regress into a run, it ends soon.
const std::vector<std::string> kSmallRun = {"--grains", "50", "--pre-strain", "0", "--production-strain", "0.001",
                                            "--inertial-number", "0.1"};

// ----------------------------------------------------------------------------------------------
// Parameters outside their valid ranges, on the command line.

struct BadValue {
  const char* label;
  std::vector<std::string> args;      // after `sim run --out DIR`
  std::vector<std::string> needles;   // must all appear on stderr
};

std::ostream& operator<<(std::ostream& os, const BadValue& c) { return os << c.label; }

class CliRejectsValue : public CliTest, public ::testing::WithParamInterface<BadValue> {};

TEST_P(CliRejectsValue, ExitsTwoWithMessageAndTouchesNothing) {
  expect_rejected(run_args(GetParam().args), GetParam().needles);
  EXPECT_FALSE(fs::exists(out_dir()));
}

std::string case_name(const ::testing::TestParamInfo<BadValue>& info) { return info.param.label; }

INSTANTIATE_TEST_SUITE_P(
    Cli, CliRejectsValue,
    ::testing::Values(
        // The cases of the issue.
        BadValue{"MuPNegative", {"--mu-p", "-0.1"}, {"mu-p", "[0, inf)"}},
        BadValue{"InertialNumberZero", {"--inertial-number", "0"}, {"inertial-number", "(0, 1)"}},
        BadValue{"InertialNumberOne", {"--inertial-number", "1"}, {"inertial-number", "(0, 1)"}},
        BadValue{"InertialNumberNegative", {"--inertial-number", "-1"}, {"inertial-number", "(0, 1)"}},
        BadValue{"RestitutionZero", {"--restitution", "0"}, {"restitution", "(0, 1]"}},
        BadValue{"RestitutionAboveOne", {"--restitution", "1.5"}, {"restitution", "(0, 1]"}},
        BadValue{"DeltaZero", {"--delta", "0"}, {"delta", "(0, 0.1]"}},
        BadValue{"DeltaTooLarge", {"--delta", "0.2"}, {"delta", "(0, 0.1]"}},
        BadValue{"GrainsTooFew", {"--grains", "49"}, {"grains", "[50, 10000000]"}},
        BadValue{"ProductionStrainZero", {"--production-strain", "0"}, {"production-strain", "(0, inf)"}},
        BadValue{"ProductionStrainNegative", {"--production-strain", "-1"}, {"production-strain", "(0, inf)"}},
        BadValue{"PreStrainNegative", {"--pre-strain", "-1"}, {"pre-strain", "[0, inf) or auto"}},
        BadValue{"SampleStrainZero", {"--sample-strain", "0"}, {"sample-strain", "(0, production-strain]"}},
        // Further ranges of DESIGN.md §1 as implemented by validate().
        BadValue{"MuPNaN", {"--mu-p", "nan"}, {"mu-p", "[0, inf)"}},
        BadValue{"MuPInfinite", {"--mu-p", "inf"}, {"mu-p", "[0, inf)"}},
        BadValue{"DeltaInfinite", {"--delta", "inf"}, {"delta", "(0, 0.1]"}},
        BadValue{"GrainsTooMany", {"--grains", "10000001"}, {"grains", "[50, 10000000]"}},
        BadValue{"SampleStrainAboveProduction",
                 {"--sample-strain", "0.5", "--production-strain", "0.3"},
                 {"sample-strain", "(0, production-strain]"}},
        BadValue{"SampleStrainBelowOneStep", {"--sample-strain", "1e-9"}, {"sample-strain", "(at least one time step;", "set --sample-strain"}},
        BadValue{"FrameStrainZero", {"--frame-strain", "0"}, {"frame-strain", "(0, production-strain] or auto"}},
        BadValue{"FrameStrainAboveProduction",
                 {"--frame-strain", "1", "--production-strain", "0.3"},
                 {"frame-strain", "(0, production-strain] or auto"}},
        BadValue{"CheckpointEveryZero", {"--checkpoint-every-minutes", "0"}, {"checkpoint-every-minutes", "(0, inf)"}},
        BadValue{"DtFactorTooLarge", {"--dt-factor", "0.3"}, {"dt-factor", "(0, 0.2]"}},
        BadValue{"WallMassRatioZero", {"--wall-mass-ratio", "0"}, {"wall-mass-ratio", "[1, 10000]"}},
        BadValue{"WallDampingNegative", {"--wall-damping", "-1"}, {"wall-damping", "[0, min(10, wall-mass-ratio / dt-factor)]"}},
        BadValue{"SkinZero", {"--skin", "0"}, {"skin", "(0, 2]"}},
        BadValue{"ThreadsNegative", {"--threads", "-1"}, {"threads", "[0, 1024]"}},
        // Malformed values: the message names the option and the text it could not read.
        BadValue{"MuPNotANumber", {"--mu-p", "abc"}, {"--mu-p", "'abc'", "not a valid number"}},
        BadValue{"MuPTrailingGarbage", {"--mu-p", "0.1x"}, {"--mu-p", "'0.1x'", "not a valid number"}},
        BadValue{"MuPEmpty", {"--mu-p", ""}, {"--mu-p", "not a valid number"}},
        BadValue{"GrainsNotAnInteger", {"--grains", "1.5"}, {"--grains", "'1.5'", "not a valid integer"}},
        BadValue{"SeedNegative", {"--seed", "-1"}, {"--seed", "'-1'", "not a valid integer"}},
        BadValue{"PreStrainNotAuto", {"--pre-strain", "automatic"}, {"--pre-strain", "'automatic'"}},
        BadValue{"MuPMissingValue", {"--mu-p"}, {"mu-p"}},
        BadValue{"MuPTwice", {"--mu-p", "0.1", "--mu-p", "0.2"}, {"mu-p", "more than once"}},
        // Unknown options.
        BadValue{"UnknownOption", {"--no-such-option", "1"}, {"--no-such-option"}},
        // A unique prefix is not the option (Boost's guessing took --grain for --grains), as in an INI file.
        BadValue{"OptionPrefix", {"--grain", "300"}, {"unrecognised option '--grain', did you mean '--grains'?"}},
        BadValue{"StrayArgument",
                 {"--grains", "50", "--pre-strain", "0", "--production-strain", "0.001", "--inertial-number", "0.1",
                  "extra"},
                 {"unexpected argument 'extra'"}},
        BadValue{"StrayValueAfterOption", {"--mu-p", "0.3", "0.5"}, {"unexpected argument '0.5'"}}),
    case_name);

// ----------------------------------------------------------------------------------------------
// Config files.

TEST_F(CliTest, UnreadableConfigIsRejected) {
  expect_rejected(run_args({"--config", "/nonexistent.ini"}), {"cannot read config file '/nonexistent.ini': it does not exist"});
}

TEST_F(CliTest, MissingRelativeConfigIsRejected) {
  expect_rejected(run_args({"--config", "missing.ini"}), {"cannot read config file 'missing.ini': it does not exist"});
}

TEST_F(CliTest, DirectoryAsConfigIsRejected) {
  // A directory opens as a stream but reads as nothing: it must not pass for an empty config.
  fs::create_directory(work() / "params.ini");
  std::vector<std::string> args = run_args({"--config", (work() / "params.ini").string()});
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  expect_rejected(args, {"cannot read config file", "params.ini': it is a directory"});
}

struct BadConfig {
  const char* label;
  std::string content;
  std::vector<std::string> needles;
};

std::ostream& operator<<(std::ostream& os, const BadConfig& c) { return os << c.label; }

class CliRejectsConfig : public CliTest, public ::testing::WithParamInterface<BadConfig> {};

TEST_P(CliRejectsConfig, ExitsTwoWithMessageAndTouchesNothing) {
  const fs::path config = work() / "bad.ini";
  write_text(config, GetParam().content);
  expect_rejected(run_args({"--config", config.string()}), GetParam().needles);
  EXPECT_FALSE(fs::exists(out_dir()));
}

std::string config_case_name(const ::testing::TestParamInfo<BadConfig>& info) { return info.param.label; }

INSTANTIATE_TEST_SUITE_P(
    Cli, CliRejectsConfig,
    ::testing::Values(
        BadConfig{"GarbageLine", "mu-p = 0.3\nthis is not ini\n",
                  {"bad.ini', line 2: 'this is not ini' is not a 'key = value' line"}},
        BadConfig{"UnknownKey", "foo = 1\n", {"bad.ini', line 1: unknown key 'foo'"}},
        BadConfig{"EmptyKey", "= 60\n", {"bad.ini', line 1: no key before '='"}},
        BadConfig{"UnderscoreKey", "grains = 100\nmu_p = 0.5\n", {"line 2: unknown key 'mu_p', did you mean 'mu-p'?"}},
        BadConfig{"CapitalKey", "Grains = 100\n", {"line 1: unknown key 'Grains', did you mean 'grains'?"}},
        BadConfig{"MalformedValue", "grains = 100\nmu-p = notanumber\n",
                  {"bad.ini', line 2: option --mu-p: 'notanumber' is not a valid number"}},
        BadConfig{"ValueOutOfRange", "# e\n\nrestitution = 1.5\n",
                  {"bad.ini', line 3: parameter restitution = 1.5 is outside its valid range (0, 1]"}},
        BadConfig{"CampaignSection", "mu-p = 0.3\n[grid]\nmu-p = 0.3\n", {"bad.ini", "line 2", "[grid]", "campaign file"}},
        BadConfig{"UnclosedSection", "[run\nmu-p = 0.3\n", {"bad.ini", "line 1", "malformed section header '[run'"}},
        BadConfig{"DuplicateKey", "mu-p = 0.3\n[run]\nmu-p = 0.4\n", {"bad.ini", "line 3: mu-p is given again (first on line 1)"}},
        BadConfig{"OutInConfig", "out = somewhere\n", {"bad.ini", "out"}}),
    config_case_name);

// A bad value on the command line beside a good config file: the message names the option, not
// the file.
TEST_F(CliTest, ABadCommandLineValueBesideAConfigDoesNotBlameTheFile) {
  const fs::path config = work() / "good.ini";
  write_text(config, "mu-p = 0.3\n");
  const Result r = expect_rejected(run_args({"--config", config.string(), "--restitution", "1.5"}), {"restitution", "(0, 1]"});
  EXPECT_EQ(r.err.find("good.ini"), std::string::npos) << r.err;
}

// A bad value in a config file that the command line overrides is not used, so the run goes on,
// but the file is named with the value's line (it would be refused wherever it is used alone).
TEST_F(CliTest, ABadConfigValueTheCommandLineOverridesIsWarnedOf) {
  const fs::path config = work() / "half-bad.ini";
  write_text(config, "wall-damping = -1\nmu-p = 0.3\nrestitution = 1.5\n");
  std::vector<std::string> args =
      run_args({"--config", config.string(), "--restitution", "0.5", "--wall-damping", "1"});
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  Result r = run_sim(args, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  // Each of them, in the order of their lines (one did not hide the other), on stderr and in run.log.
  const std::string first = "config file '" + config.string() + "', line 1: parameter wall-damping = -1 is outside";
  const std::string second = "config file '" + config.string() +
                             "', line 3: parameter restitution = 1.5 is outside its valid range (0, 1] (not used: the "
                             "command line gives this parameter)";
  EXPECT_NE(r.err.find("sim run: warning: " + first), std::string::npos) << r.err;
  EXPECT_LT(r.err.find(first), r.err.find("sim run: warning: " + second)) << r.err;
  EXPECT_NE(r.err.find("sim run: warning: " + second), std::string::npos) << r.err;
  const std::string log = slurp(fs::path(out_dir()) / "run.log");
  EXPECT_NE(log.find("WARNING: " + first), std::string::npos) << log;
  EXPECT_NE(log.find("WARNING: " + second), std::string::npos) << log;
  EXPECT_NE(slurp(fs::path(out_dir()) / "run.ini").find("restitution = 0.5\n"), std::string::npos);
  fs::remove_all(out_dir());
  write_text(config, "mu-p = 0.3\nrestitution = 0.2\nwall-damping = 0.5\n");  // (good values overridden: nothing to say)
  r = run_sim(args, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("warning"), std::string::npos) << r.err;
}

// ----------------------------------------------------------------------------------------------
// The output directory.

TEST_F(CliTest, MissingOutIsRejected) {
  expect_rejected({"run", "--mu-p", "0.3"}, {"--out", "required"});
}

// Never a run inside another run's directory (a user test made one in another's segments/):
// refused, nothing created; a campaign's folder, which is no run, holds its runs.
TEST_F(CliTest, OutInsideAnotherRunIsRejected) {
  const fs::path other = work() / "other";
  fs::create_directories(other / "segments");
  fs::create_directories(other / "checkpoints");
  write_text(other / "run.ini", to_ini(Parameters{}));
  for (const fs::path& inside : {other / "segments" / "nested", other / "new", work() / "x" / ".." / "other" / "y"}) {
    std::vector<std::string> args = {"run", "--out", inside.string()};
    args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
    expect_rejected(args, {"is inside the run directory '" + other.string() + "'"});
    EXPECT_FALSE(fs::exists(inside)) << inside;
  }
}

// Started with its standard error closed (`2>&-`), sim opens it on /dev/null first: no file
// of the run takes their numbers (its progress went into the run's .lock; a user test), and the
// run is whole.
TEST_F(CliTest, ClosedStandardStreamsNeverReachTheRunsFiles) {
  std::string command = std::string(GRANFLOW_SIM_BINARY) + " run --out '" + out_dir() + "'";
  for (const std::string& a : kSmallRun) command += " " + a;
  const int rc = std::system((command + " > '" + (capture() / "stdout").string() + "' 2>&-").c_str());
  ASSERT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 0);
  EXPECT_EQ(fs::file_size(fs::path(out_dir()) / ".lock"), 0u);
  EXPECT_NE(slurp(fs::path(out_dir()) / "run.log").find("] summary: "), std::string::npos);
  const Result verified = run_sim({"status", out_dir(), "--verify"}, work(), capture());
  EXPECT_EQ(verified.status, 0) << verified.err;
}

TEST_F(CliTest, EmptyOutIsRejected) {
  std::vector<std::string> args = {"run", "--out", ""};
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  expect_rejected(args, {"--out"});
}

// More threads than cores runs (results do not depend on it), with a warning: each step waits for
// a thread that shares a core.
TEST_F(CliTest, MoreThreadsThanCoresAreWarnedOf) {
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  ASSERT_EQ(::sched_getaffinity(0, sizeof cpus, &cpus), 0);
  const int cores = CPU_COUNT(&cpus);
  std::vector<std::string> args = run_args(kSmallRun);
  args.insert(args.end(), {"--threads", std::to_string(cores + 1)});
  Result r = run_sim(args, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
#ifdef _OPENMP
  EXPECT_NE(r.err.find(fmt::format("WARNING: {} threads on the {} core(s)", cores + 1, cores)), std::string::npos) << r.err;
#endif
  fs::remove_all(work() / "out");
  args = run_args(kSmallRun);
  args.insert(args.end(), {"--threads", std::to_string(cores)});
  r = run_sim(args, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("core(s) this process may run on"), std::string::npos) << r.err;
}

TEST_F(CliTest, OutWhereNoDirectoryCanBeMadeIsRejected) {
  // (A file where a parent directory would be: no user, root included, can make the directory.)
  write_text(work() / "afile", "x");
  std::vector<std::string> args = {"run", "--out", (work() / "afile" / "run").string()};
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  expect_rejected(args, {"--out", "afile/run", "cannot create the run directory"});
}

TEST_F(CliTest, OutThatCannotBeWrittenIsRejected) {
  if (::geteuid() == 0) GTEST_SKIP() << "root writes in any directory";
  fs::create_directory(work() / "readonly");
  fs::permissions(work() / "readonly", fs::perms::owner_read | fs::perms::owner_exec);
  std::vector<std::string> args = {"run", "--out", (work() / "readonly").string()};
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  expect_rejected(args, {"cannot write in", "readonly"});
  fs::permissions(work() / "readonly", fs::perms::owner_all);
}

TEST_F(CliTest, NonEmptyOutIsNotModified) {
  fs::create_directories(work() / "out" / "sub");
  write_text(work() / "out" / "observables.h5", std::string("precious run data\0\x01\x02", 20));
  write_text(work() / "out" / "run.ini", "mu-p = 0.7\n");
  write_text(work() / "out" / "sub" / "notes.txt", "keep me\n");
  // A directory holding a run: the message points at `sim resume`.
  expect_rejected(run_args(kSmallRun), {"--out", "already holds a run", "sim resume", out_dir()});
  EXPECT_EQ(slurp(work() / "out" / "run.ini"), "mu-p = 0.7\n");
  fs::remove(work() / "out" / "run.ini");
  expect_rejected(run_args(kSmallRun), {"--out", "not empty", out_dir()});
}

TEST_F(CliTest, NonEmptyOutGivenRelativelyIsNotModified) {
  fs::create_directory(work() / "out");
  write_text(work() / "out" / ".hidden", "x");
  std::vector<std::string> args = {"run", "--out", "out"};
  args.insert(args.end(), kSmallRun.begin(), kSmallRun.end());
  expect_rejected(args, {"--out", "not empty"});
}

TEST_F(CliTest, OutThatIsAFileIsRejected) {
  write_text(work() / "out", "a file, not a directory\n");
  expect_rejected(run_args(kSmallRun), {"--out", "not a directory"});
}

TEST_F(CliTest, NonEmptyOutWithBadParameterReportsTheParameter) {
  fs::create_directory(work() / "out");
  write_text(work() / "out" / "run.ini", "mu-p = 0.7\n");
  expect_rejected(run_args({"--mu-p", "-1"}), {"mu-p", "[0, inf)"});
}

// ----------------------------------------------------------------------------------------------
// sim status.

TEST_F(CliTest, StatusOfNonRunDirectoryIsRejected) {
  fs::create_directory(work() / "notarun");
  write_text(work() / "notarun" / "data.txt", "hello\n");
  expect_rejected({"status", (work() / "notarun").string()}, {"not a run directory", "run.ini"});
  expect_rejected({"status", "notarun", "--json"}, {"not a run directory", "run.ini"});
}

TEST_F(CliTest, StatusOfMissingDirectoryIsRejected) {
  expect_rejected({"status", "does-not-exist"}, {"'does-not-exist' is not a run directory: it does not exist"});
  write_text(work() / "afile", "x\n");
  expect_rejected({"status", "afile"}, {"'afile' is not a run directory: it is not a directory"});
}

TEST_F(CliTest, StatusOfEmptyDirectoryIsRejected) {
  fs::create_directory(work() / "empty");
  expect_rejected({"status", "empty"}, {"not a run directory"});
}

TEST_F(CliTest, StatusWithoutStatusJsonIsRejectedUnlessInPreparation) {
  fs::create_directory(work() / "run");
  write_text(work() / "run" / "run.ini", to_ini(Parameters{}));
  expect_rejected({"status", "run"}, {"not a run directory", "status.json"});
  // With its checkpoints folder, as sim run makes it before it prepares the grains: a run in its
  // preparation (or killed there), which status describes.
  fs::create_directory(work() / "run" / "checkpoints");
  const Result r = run_sim({"status", "run", "--json"}, work(), capture());
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"stage\": \"preparation\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"finished\": false"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"running\": false"), std::string::npos) << r.out;
  const Result text = run_sim({"status", "run"}, work(), capture());
  EXPECT_NE(text.out.find("sim resume run starts it"), std::string::npos) << text.out;
}

TEST_F(CliTest, StatusWithMalformedFilesIsRejected) {
  fs::create_directory(work() / "run");
  write_text(work() / "run" / "run.ini", "this is not ini\n");
  write_text(work() / "run" / "status.json", "{}\n");
  expect_rejected({"status", "run"}, {"run.ini"});
  write_text(work() / "run" / "run.ini", "mu-p = -1\n");
  expect_rejected({"status", "run"}, {"run.ini", "mu-p", "[0, inf)"});
  write_text(work() / "run" / "run.ini", to_ini(Parameters{}));
  write_text(work() / "run" / "status.json", "{ not json\n");
  expect_rejected({"status", "run"}, {"status.json", "malformed"});
  // Valid JSON, and still damaged: the fields every status.json has, of their types.
  write_text(work() / "run" / "status.json", R"({"stage": 5, "step": "x", "finished": false, "strain": 0})");
  expect_rejected({"status", "run", "--json"}, {"status.json", "malformed: its \"stage\" is 5, not a string"});
  write_text(work() / "run" / "status.json", R"({"stage": "production", "step": 10, "strain": 0.1})");
  expect_rejected({"status", "run"}, {"status.json", "\"finished\" is missing, not true or false"});
}

TEST_F(CliTest, StatusUsageErrorsAreRejected) {
  expect_rejected({"status"}, {"run directory is required"});
  expect_rejected({"status", "a", "b"}, {"b"});
  fs::create_directory(work() / "notarun");
  expect_rejected({"status", "notarun", "--no-such-option"}, {"--no-such-option"});
}

// ----------------------------------------------------------------------------------------------
// Commands.

// ----------------------------------------------------------------------------------------------
// sim resume.
class CliResumeTest : public CliTest {
 protected:
  // A small finished run in work/run.
  // Returns what the run printed (stderr: the estimate, the progress).
  std::string make_run() {
    const Result r = run_sim({"run", "--out", (work() / "run").string(), "--grains", "60", "--delta", "1e-2",
                              "--inertial-number", "0.05", "--pre-strain", "0.01", "--production-strain", "0.01"},
                             work(), capture(), 600);  // a real run: slow under sanitizers on a busy machine
    EXPECT_TRUE(r.exited);
    EXPECT_EQ(r.status, 0) << r.err;
    return r.err;
  }
  fs::path run() const { return work() / "run"; }
  // Writes run.ini back with `from` replaced by `to`; returns the new text.
  std::string edit_run_ini(const std::string& from, const std::string& to) const {
    std::string ini = slurp(run() / "run.ini");
    const auto at = ini.find(from);
    if (at == std::string::npos) {
      ADD_FAILURE() << "run.ini has no '" << from << "':\n" << ini;
      return ini;
    }
    ini.replace(at, from.size(), to);
    write_text(run() / "run.ini", ini);
    return ini;
  }
};

// `sim run` says first what the run will cost, with the shear's steps and the frames exactly as
// the run then takes them, and its progress (a pipe here: a line per 5 %) ends at 100 %.
TEST_F(CliResumeTest, ARunSaysItsCostFirstAndItsProgressEndsAtTheEnd) {
  const std::string err = make_run();
  const std::string log = slurp(run() / "run.log");
  const auto number_after = [](const std::string& text, const std::string& what) -> long {
    const auto at = text.find(what);
    return at == std::string::npos ? -1 : std::stol(text.substr(at + what.size()));
  };
  const std::string shear = log.substr(std::min(log.size(), log.find("] shear: gdot")));  // (the run's own counts)
  const long pre = number_after(shear, "pre-strain "), production = number_after(shear, ", production ");
  const long frame_every = number_after(shear, "frame every ");
  ASSERT_GT(pre, 0) << log;
  ASSERT_GT(frame_every, 0) << log;
  EXPECT_EQ(err.rfind("sim: ", 0), 0u) << err;
  EXPECT_NE(err.find(fmt::format("{} steps of shear (pre-strain {}, production {})", pre + production, pre, production)),
            std::string::npos)
      << err << log;
  EXPECT_NE(err.find(fmt::format("; {} frames, ", production / frame_every)), std::string::npos) << err;
  EXPECT_EQ(number_after(log, "samples, "), production / frame_every) << log;  // ("N samples, M frames")
  EXPECT_NE(log.find("] estimated: "), std::string::npos) << log;
  const std::string last = err.substr(err.rfind('\n', err.size() - 2) + 1);
  EXPECT_EQ(last.rfind("finished    100.0%", 0), 0u) << err;
  // status.json names its last checkpoint as text and, for scripts, as its step, UTC time and reason.
  const auto status = nlohmann::json::parse(slurp(run() / "status.json"));
  EXPECT_EQ(status.at("last_checkpoint_step"), status.at("step")) << status;
  EXPECT_EQ(status.at("last_checkpoint_reason"), "end") << status;
  const std::string utc = status.at("last_checkpoint_utc");
  EXPECT_EQ(utc.size(), std::string("2026-12-18T03:24:35Z").size()) << utc;
  EXPECT_EQ(utc.substr(10, 1) + utc.substr(19), "TZ") << utc;
  EXPECT_NE(status.at("last_checkpoint").get<std::string>().find(fmt::format("(step {}, end)", status.at("step").get<long>())),
            std::string::npos)
      << status;
}

TEST_F(CliResumeTest, NotARunIsRejected) {
  fs::create_directory(work() / "notarun");
  expect_rejected({"resume", (work() / "notarun").string()}, {"not a run directory", "run.ini"});
  expect_rejected({"resume"}, {"run directory is required"});
}

TEST_F(CliResumeTest, BothCheckpointsCorruptIsRejectedNamingBothAndDeletingNothing) {
  make_run();
  Result r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(nlohmann::json::parse(r.out).at("checkpoint_warnings").empty()) << r.out;
  // sim status reads the checkpoints too: the newest truncated, it warns (a resume falls back).
  const fs::path newest = run() / "checkpoints" / "checkpoint.h5";
  fs::resize_file(newest, fs::file_size(newest) / 3);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("checkpoint_warnings").size(), 1u) << r.out;
  EXPECT_NE(r.err.find("sim status: warning: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("checkpoint.prev.h5"), std::string::npos) << r.err;
  const fs::path previous = run() / "checkpoints" / "checkpoint.prev.h5";
  ASSERT_TRUE(fs::exists(previous));
  fs::resize_file(previous, fs::file_size(previous) / 3);
  expect_rejected({"resume", run().string()}, {"no valid checkpoint", "checkpoint.h5", "checkpoint.prev.h5"});
  // ... and with both, it says the run cannot be continued, however finished status.json says it is.
  r = expect_rejected({"status", run().string(), "--json"}, {"no valid checkpoint", "sim resume cannot continue"}, true);
  const auto damaged = nlohmann::json::parse(r.out);
  EXPECT_EQ(damaged.at("finished"), true);
  EXPECT_NE(damaged.at("checkpoint_error").get<std::string>().find("checkpoint.prev.h5"), std::string::npos) << r.out;
  // With none at all: a finished run is still an archive (it cannot be extended); an unfinished
  // one cannot be continued, and status does not say to continue it.
  fs::remove(newest);
  fs::remove(previous);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("the run cannot be extended"), std::string::npos) << r.out;
  std::string status = slurp(run() / "status.json");
  const auto at = status.find("\"finished\": true");
  ASSERT_NE(at, std::string::npos) << status;
  write_text(run() / "status.json", status.replace(at, 16, "\"finished\": false"));
  r = expect_rejected({"status", run().string()}, {"no checkpoint in", "sim resume cannot continue"}, true);
  EXPECT_EQ(r.out.find("continue with"), std::string::npos) << r.out;
}

TEST_F(CliResumeTest, ChangedParametersAreRefusedUnlessAllowed) {
  make_run();
  const std::string ini = edit_run_ini("mu-p = 0.3", "mu-p = 0.5");
  expect_rejected({"resume", run().string()},
                  {"no longer matches the checkpoint: it changes mu-p 0.3 -> 0.5", "--allow-parameter-change"});
  // A parameter the checkpoint's state has fixed is refused even when allowed: the resumed run
  // would simulate the old grains while run.ini, the archive and the summary named the new count.
  edit_run_ini("grains = 60", "grains = 80");
  expect_rejected({"resume", run().string(), "--allow-parameter-change"},
                  {"run.ini' changes grains 60 -> 80", "even with --allow-parameter-change", "mu-p and restitution"});
  // The skin too: the saved pair list was built with the old one, and a larger one would let
  // contacts close before the next rebuild.
  write_text(run() / "run.ini", ini);
  edit_run_ini("skin = 0.3", "skin = 0.5");
  expect_rejected({"resume", run().string(), "--allow-parameter-change"}, {"changes skin 0.3 -> 0.5"});
  // A finished run that the resume does not extend would only be relabelled by the new mu-p.
  write_text(run() / "run.ini", ini);
  expect_rejected({"resume", run().string(), "--allow-parameter-change"},
                  {"is finished and this resume does not extend it", "mu-p 0.3 -> 0.5"});
  // The contact law's mu-p, allowed: the run goes on (here: it is extended), saying what changed.
  write_text(run() / "run.ini", ini);
  const Result r =
      run_sim({"resume", run().string(), "--allow-parameter-change", "--production-strain", "0.02"}, work(), capture(), 600);
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0) << r.err;
  const std::string warning = "parameters changed since the checkpoint (mu-p 0.3 -> 0.5;";
  EXPECT_NE(r.err.find(warning), std::string::npos) << r.err;
  EXPECT_NE(slurp(run() / "run.log").find("WARNING: " + warning), std::string::npos) << slurp(run() / "run.log");
  // The change stays on record, for sim status and analyze (in trajectory.h5), across later resumes.
  for (int pass = 0; pass < 2; ++pass) {
    const Result status = run_sim({"status", run().string(), "--json"}, work(), capture());
    ASSERT_EQ(status.status, 0) << status.err;
    const auto changes = nlohmann::json::parse(status.out).at("parameter_changes");
    ASSERT_EQ(changes.size(), 1u) << status.out;
    EXPECT_EQ(changes[0].at("key"), "mu-p");
    EXPECT_EQ(changes[0].at("before"), "0.3");
    EXPECT_EQ(changes[0].at("after"), "0.5");
    EXPECT_EQ(changes[0].at("stage"), "finished");  // (the finished run, then extended)
    if (pass == 0) {
      const Result again = run_sim({"resume", run().string(), "--production-strain", "0.03"}, work(), capture(), 600);
      ASSERT_EQ(again.status, 0) << again.err;
    }
  }
  // A second change is appended to the first.
  edit_run_ini("restitution = 0.1", "restitution = 0.2");
  const Result second = run_sim({"resume", run().string(), "--allow-parameter-change", "--production-strain", "0.04"},
                                work(), capture(), 600);
  ASSERT_EQ(second.status, 0) << second.err;
  const Result status = run_sim({"status", run().string(), "--json"}, work(), capture());
  const auto changes = nlohmann::json::parse(status.out).at("parameter_changes");
  ASSERT_EQ(changes.size(), 2u) << status.out;
  EXPECT_EQ(changes[0].at("key"), "mu-p");
  EXPECT_EQ(changes[1].at("key"), "restitution");
  EXPECT_GT(changes[1].at("step").get<std::int64_t>(), changes[0].at("step").get<std::int64_t>());
}

// sim status on a run whose archive is damaged or incomplete: bad input (exit 2, the file named),
// as analyze has it, not an internal error (exit 1).
// A finished run whose status.json is lost: the checkpoint says where it is (not "preparation").
TEST_F(CliResumeTest, StatusWithoutStatusJsonReadsTheCheckpoint) {
  make_run();
  Result r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto with = nlohmann::json::parse(r.out);
  fs::remove(run() / "status.json");
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto without = nlohmann::json::parse(r.out);
  EXPECT_EQ(without.at("stage"), "finished") << r.out;
  EXPECT_EQ(without.at("finished"), true) << r.out;
  EXPECT_EQ(without.at("step"), with.at("step")) << r.out;
  EXPECT_EQ(without.at("strain"), with.at("strain")) << r.out;
  r = run_sim({"status", run().string()}, work(), capture());
  EXPECT_NE(r.out.find("status.json is missing: sim resume " + run().string() + " writes it again"), std::string::npos)
      << r.out;
}

TEST_F(CliResumeTest, StatusOfADamagedArchiveExits2NamingTheFile) {
  make_run();
  const fs::path segment = run() / "segments" / "segment-000000.h5";
  const fs::path kept = work() / "segment.kept";
  fs::rename(segment, kept);
  // (The status all the same, for scripts, with what cannot be read.)
  Result r = expect_rejected({"status", run().string(), "--json"}, {"segment-000000.h5", "missing or unreadable"}, true);
  EXPECT_EQ(nlohmann::json::parse(r.out).at("finished"), true) << r.out;
  EXPECT_NE(r.out.find("\"trajectory_error\""), std::string::npos) << r.out;
  fs::rename(kept, segment);
  const fs::path index = run() / "trajectory.h5";
  fs::resize_file(index, 2000);
  r = expect_rejected({"status", run().string()}, {"trajectory.h5"}, true);
  EXPECT_NE(r.out.find("trajectory_error"), std::string::npos) << r.out;
}

// sim status --verify reads every sealed segment against the checksums written at its seal: a bit
// flipped in the raw data (which HDF5 and the plain status do not see) is named, exit status 2,
// and nothing is written.
TEST_F(CliResumeTest, StatusVerifyNamesAFlippedBitInASealedSegment) {
  make_run();
  Result r = run_sim({"status", run().string(), "--json", "--verify"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto clean = nlohmann::json::parse(r.out);
  const auto segments = std::distance(fs::directory_iterator(run() / "segments"), fs::directory_iterator());
  EXPECT_EQ(clean.at("verified_segments"), segments) << r.out;
  EXPECT_TRUE(clean.at("segments_without_checksums").empty()) << r.out;
  const fs::path segment = run() / "segments" / "segment-000000.h5";
  const haddr_t chunk = testing::first_chunk_address(segment, "/particles/bulk/position/value");
  ASSERT_NE(chunk, HADDR_UNDEF);
  testing::corrupt_byte(segment, chunk + 8);
  const std::string flipped = slurp(segment);
  r = run_sim({"status", run().string()}, work(), capture());
  EXPECT_EQ(r.status, 0) << "the plain status reads no raw data: " << r.err;
  const std::string named = "segments/segment-000000.h5 /particles/bulk/position/value";
  r = expect_rejected({"status", run().string(), "--verify"},
                      {"no longer match the checksums", named, "restore those segment files"}, true);
  EXPECT_NE(r.out.find("verified                   false"), std::string::npos) << r.out;
  // For scripts: the status with what is damaged, and exit 2.
  r = expect_rejected({"status", run().string(), "--verify", "--json"}, {named}, true);
  const auto damaged = nlohmann::json::parse(r.out);
  EXPECT_EQ(damaged.at("verified"), false);
  ASSERT_EQ(damaged.at("damaged_data").size(), 1u) << r.out;
  EXPECT_NE(damaged["damaged_data"][0].get<std::string>().find(named), std::string::npos) << r.out;
  EXPECT_TRUE(damaged.at("unreadable_data").empty()) << r.out;
  EXPECT_EQ(damaged.at("stage"), clean.at("stage"));
  // A resume told to verify goes no further, changing nothing (a plain one reads no raw data).
  expect_rejected({"resume", run().string(), "--verify", "--production-strain", "1"},
                  {named, "not continued (nothing was changed)"});
  EXPECT_EQ(slurp(segment), flipped);
  expect_rejected({"status", (work() / "no-such-run").string(), "--verify"}, {"no-such-run"});
  // Two sealed segments swapped (each sums to its own checksums): named by their frame steps. (A
  // checkpoint at every check of the clock, each 256 steps: many segments.)
  const fs::path many = work() / "many";
  r = run_sim({"run", "--out", many.string(), "--grains", "60", "--delta", "1e-2", "--inertial-number", "0.05",
               "--pre-strain", "0.01", "--production-strain", "0.3", "--checkpoint-every-minutes", "1e-6"},
              work(), capture(), 600);
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_GE(std::distance(fs::directory_iterator(many / "segments"), fs::directory_iterator()), 3);
  // (two neighbours of the same shape: the plain status's reader would refuse another shape)
  const auto shape = [&](std::int64_t k) {
    const h5::File f = h5::File::open_read(many / segment_name(k));
    return std::make_pair(h5::read_int64s(f, "/particles/bulk/position/step").size(),
                          h5::read_int64s(f, "/observables/strain/step").size());
  };
  const auto count = std::distance(fs::directory_iterator(many / "segments"), fs::directory_iterator());
  std::int64_t first = 1;
  while (first + 1 < count && !(shape(first) == shape(first + 1) && shape(first).first > 0)) ++first;
  ASSERT_LT(first + 1, count) << "no two neighbouring segments of the same shape";
  r = run_sim({"status", many.string(), "--verify"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("verified                   true"), std::string::npos) << r.out;
  r = run_sim({"resume", many.string(), "--verify", "--production-strain", "0.31"}, work(), capture(), 600);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find(fmt::format("verified {} sealed segments", count)), std::string::npos) << r.err;
  const fs::path a = many / segment_name(first), b = many / segment_name(first + 1);
  fs::rename(a, work() / "a.h5");
  fs::rename(b, a);
  fs::rename(work() / "a.h5", b);
  // (Both are named: either may be in the other's place.)
  expect_rejected({"status", many.string(), "--verify"},
                  {"segments out of step order", fmt::format("{} and {}", segment_name(first), segment_name(first + 1)),
                   "restore the segment files"},
                  true);
  fs::rename(a, work() / "a.h5");  // (back in their places)
  fs::rename(b, a);
  fs::rename(work() / "a.h5", b);
  // A missing segment: the status all the same, naming it, and exit 2 (plain and verified).
  fs::rename(b, work() / "b.h5");
  r = expect_rejected({"status", many.string(), "--json"}, {b.filename().string(), "missing or unreadable"}, true);
  EXPECT_NE(nlohmann::json::parse(r.out).at("trajectory_error").get<std::string>().find(b.filename().string()),
            std::string::npos)
      << r.out;
  r = expect_rejected({"status", many.string(), "--json", "--verify"}, {b.filename().string()}, true);
  const auto missing = nlohmann::json::parse(r.out);
  EXPECT_EQ(missing.at("verified"), false);
  ASSERT_EQ(missing.at("unreadable_data").size(), 1u) << r.out;
  // A FIFO in its place: named, not waited on forever (HDF5 would open it and block).
  ASSERT_EQ(::mkfifo(b.c_str(), 0644), 0);
  r = expect_rejected({"status", many.string(), "--json"}, {b.filename().string(), "not a regular file"}, true);
  expect_rejected({"resume", many.string(), "--verify"}, {b.filename().string()});
  fs::remove(b);
  fs::rename(work() / "b.h5", b);
  // Checksums removed since the seal: a dataset's, or a whole segment's after one that has them.
  {
    const hid_t file = H5Fopen(b.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    const hid_t ds = H5Dopen2(file, "/particles/bulk/velocity/value", H5P_DEFAULT);
    ASSERT_GE(H5Adelete(ds, kChecksumAttribute), 0);
    H5Dclose(ds);
    H5Fclose(file);
  }
  r = expect_rejected({"status", many.string(), "--verify", "--json"},
                      {b.filename().string(), "/particles/bulk/velocity/value (its checksum is missing"}, true);
  {
    const hid_t file = H5Fopen(b.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    ASSERT_GE(H5Adelete(file, kChecksumKindAttribute), 0);
    H5Fclose(file);
  }
  // The kind removed while the other datasets keep their checksums: named as such (it passed as
  // a segment sealed before checksums, a second acceptance test found).
  r = expect_rejected({"status", many.string(), "--verify", "--json"},
                      {fmt::format("{} / ({} is missing", segment_name(first + 1), kChecksumKindAttribute)}, true);
  // Every checksum removed: a segment without them sealed after one with them.
  granflow::testing::strip_checksums(b);
  r = expect_rejected({"status", many.string(), "--verify", "--json"},
                      {fmt::format("{} (no checksums, though {}", segment_name(first + 1), segment_name(first))}, true);
  EXPECT_TRUE(nlohmann::json::parse(r.out).at("segments_without_checksums").empty()) << r.out;
  // In a compressed segment the same flip leaves a chunk that does not inflate (here; or inflates to
  // other data, with another zlib): named either way.
  const fs::path compressed = work() / "compressed";
  r = run_sim({"run", "--out", compressed.string(), "--grains", "60", "--delta", "1e-2", "--inertial-number", "0.05",
               "--pre-strain", "0.01", "--production-strain", "0.01", "--compress-trajectory", "1"},
              work(), capture(), 600);
  ASSERT_EQ(r.status, 0) << r.err;
  r = run_sim({"status", compressed.string(), "--verify"}, work(), capture());
  EXPECT_EQ(r.status, 0) << r.err;
  const fs::path deflated = compressed / "segments" / "segment-000000.h5";
  testing::corrupt_byte(deflated, testing::first_chunk_address(deflated, "/particles/bulk/position/value") + 8);
  expect_rejected({"status", compressed.string(), "--verify"},
                  {"segments/segment-000000.h5 /particles/bulk/position/value"}, true);
}

// A signal that reaches `sim resume` before the run goes on (SLURM preempting a job whose resume is
// still reading its archive with --verify) ends it with exit status 3 and nothing changed: nothing
// was computed, so there is nothing to checkpoint. The signal is pending at sim's start, raised
// while blocked (a launcher may start a program with signals blocked: sim unblocks its own). A
// later resume goes on as if none had come.
TEST_F(CliResumeTest, ASignalBeforeTheRunGoesOnChangesNothing) {
  make_run();
  const Snapshot before = snapshot(work());
  for (const bool verify : {true, false}) {
    std::vector<std::string> args = {"resume", run().string(), "--production-strain", "0.02"};
    if (verify) args.emplace_back("--verify");
    const Result r = run_sim(args, work(), capture(), kChildTimeoutSeconds, SIGTERM);
    ASSERT_TRUE(r.exited) << "killed by signal " << r.status << " (a blocked SIGTERM must reach the handler)";
    EXPECT_EQ(r.status, 3) << r.err;
    EXPECT_NE(r.err.find("stopped by signal 15 before the run was continued"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("nothing was changed"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("(0 of its ") != std::string::npos && r.err.find(" sealed segments checked)") != std::string::npos,
              verify)
        << r.err;
    EXPECT_EQ(snapshot(work()), before) << (verify ? "with" : "without") << " --verify";
  }
  const Result r = run_sim({"resume", run().string(), "--production-strain", "0.02", "--verify"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const Result status = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(status.status, 0) << status.err;
  EXPECT_EQ(nlohmann::json::parse(status.out).at("finished"), true) << status.out;
  EXPECT_NEAR(nlohmann::json::parse(status.out).at("production_strain").get<double>(), 0.02, 1e-3) << status.out;
}

// `sim run` started with SIGTERM pending (blocked by its launcher) stops at its first step with a
// checkpoint and exit 3, and a resume finishes it: where the blocked signal never arrived and the
// run went on to its end.
TEST_F(CliResumeTest, ARunStartedWithASignalPendingStopsAtItsFirstStep) {
  const Result r = run_sim({"run", "--out", run().string(), "--grains", "60", "--delta", "1e-2", "--inertial-number",
                            "0.05", "--pre-strain", "0.01", "--production-strain", "0.01"},
                           work(), capture(), 600, SIGTERM);
  ASSERT_TRUE(r.exited) << "killed by signal " << r.status;
  EXPECT_EQ(r.status, 3) << r.err;
  Result status = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(status.status, 0) << status.err;
  EXPECT_EQ(nlohmann::json::parse(status.out).at("finished"), false) << status.out;
  const Result resumed = run_sim({"resume", run().string()}, work(), capture(), 600);
  ASSERT_EQ(resumed.status, 0) << resumed.err;
  status = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_EQ(nlohmann::json::parse(status.out).at("finished"), true) << status.out;
}

// sim status says whether a process runs the run now (it holds DIR/.lock), and for an unfinished
// run that none runs (killed, preempted), how to go on, with no stale ETA.
TEST_F(CliResumeTest, StatusSaysWhetherAProcessRunsIt) {
  make_run();
  // Written on this machine, whose locks this process sees, with none held: not running, however
  // fresh the file (a SIGKILL, a copy of the directory).
  Result r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"running\": false"), std::string::npos) << r.out;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("host"), run_dir::host_name());
  // Written on another node (whose locks this one may not see), just now: a process there could
  // be writing it, so "running" is unknown.
  const std::string here = fmt::format("\"host\": \"{}\"", run_dir::host_name());
  const auto elsewhere = [&] {
    std::string status = slurp(run() / "status.json");
    const auto at = status.find(here);
    ASSERT_NE(at, std::string::npos) << status;
    write_text(run() / "status.json", status.replace(at, here.size(), "\"host\": \"another-node\""));
  };
  elsewhere();
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"running\": null"), std::string::npos) << r.out;
  const auto age = [&] {  // (older than the minute in which a running process rewrites it)
    fs::last_write_time(run() / "status.json", fs::file_time_type::clock::now() - std::chrono::hours(1));
  };
  age();
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"running\": false"), std::string::npos) << r.out;
  const int fd = ::open((run() / ".lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_NE(r.out.find("\"running\": true"), std::string::npos) << r.out;
  ::close(fd);
  // As a kill in production leaves it: status.json says unfinished, with an ETA.
  std::string status = slurp(run() / "status.json");
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"\"finished\": true", "\"finished\": false"},
                                 {"\"eta_seconds\": 0.0", "\"eta_seconds\": 12.5"}}) {
    const auto at = status.find(from);
    ASSERT_NE(at, std::string::npos) << status;
    status.replace(at, from.size(), to);
  }
  write_text(run() / "status.json", status);
  r = run_sim({"status", run().string()}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("running unknown: no process here holds"), std::string::npos) << r.out;
  age();
  r = run_sim({"status", run().string()}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("not running (no sim process holds"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("continue with: sim resume " + run().string()), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("eta_seconds                null"), std::string::npos) << r.out;
}

// An accepted change is checkpointed before the resumed run steps: killed right after its start,
// the run goes on with a plain resume (a SLURM requeue's), with no flag to give again.
TEST_F(CliResumeTest, AnAcceptedChangeSurvivesAKillBeforeTheNextCheckpoint) {
  make_run();
  edit_run_ini("mu-p = 0.3", "mu-p = 0.5");
  const pid_t pid = granflow::testing::spawn_sim(
      {"resume", run().string(), "--allow-parameter-change", "--production-strain", "2"}, work(), capture(), 600);
  bool started = false;
  for (int k = 0; k < 2000 && !started; ++k) {  // (up to 20 s)
    started = slurp(run() / "run.log").find("with the changed parameters") != std::string::npos;  // (checkpointed)
    if (!started) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid, SIGKILL);
  granflow::testing::wait_status(pid);
  ASSERT_TRUE(started) << slurp(run() / "run.log");
  ASSERT_EQ(slurp(run() / "run.log").find("sim: the run"), std::string::npos);
  // The next one: plain, and with a production strain it finishes soon.
  const Result r = run_sim({"resume", run().string(), "--production-strain", "0.02"}, work(), capture(), 600);
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("no longer matches the checkpoint"), std::string::npos) << r.err;
}

TEST_F(CliResumeTest, BadProductionStrainIsRejected) {
  make_run();
  expect_rejected({"resume", run().string(), "--production-strain", "-1"}, {"production-strain", "(0, inf)"});
  expect_rejected({"resume", run().string(), "--production-strain", "x"}, {"production-strain"});
}

// A run read from inside another run's directory: sim reads the segments beside trajectory.h5, as
// HDF5 does, and a segment of the working directory's own (here another shape) is neither blamed
// nor read. Where a segment is missing beside trajectory.h5, the working directory's, which HDF5
// would read in its place, is refused, named (before, the first case gave "replaced or damaged",
// exit 2, and a resume from there ran to its end and then exited 1).
TEST_F(CliResumeTest, ARunReadFromAnotherRunsDirectoryUsesItsOwnSegments) {
  make_run();
  const fs::path other = work() / "other";
  fs::create_directories(other / "segments");
  {
    const h5::File f = h5::File::create(other / "segments" / "segment-000000.h5");
    h5::create_group(f, "/observables");
    h5::create_group(f, "/observables/coordination");
    h5::write(f, "/observables/coordination/value", std::vector<double>{1.0});
  }
  const std::string target = "../run";
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"status", target, "--json"}, {"status", target, "--verify"},
        {"resume", target, "--production-strain", "0.02"}}) {
    SCOPED_TRACE(joined(args));
    const Result r = run_sim(args, other, capture(), 600);
    ASSERT_TRUE(r.exited);
    EXPECT_EQ(r.status, 0) << r.err;
  }
  const Result status = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(status.status, 0) << status.err;
  EXPECT_EQ(nlohmann::json::parse(status.out).at("finished"), true) << status.out;
  // HDF5 would take every segment from under HDF5_VDS_PREFIX first, the run's own beside it
  // notwithstanding: sim and analyze unset it, saying so.
  ASSERT_EQ(::setenv("HDF5_VDS_PREFIX", other.c_str(), 1), 0);
  const Result prefixed = run_sim({"status", run().string(), "--verify"}, work(), capture());
  ::unsetenv("HDF5_VDS_PREFIX");
  EXPECT_EQ(prefixed.status, 0) << prefixed.err;
  EXPECT_NE(prefixed.err.find("HDF5_VDS_PREFIX=" + other.string() + " is ignored"), std::string::npos) << prefixed.err;
  fs::remove(run() / "segments" / "segment-000000.h5");
  const Result missing = run_sim({"status", target}, other, capture());
  ASSERT_TRUE(missing.exited);
  EXPECT_EQ(missing.status, kExitBadInput) << missing.err;
  EXPECT_NE(missing.err.find("segment ../run/segments/segment-000000.h5 is missing or unreadable, and HDF5 would read "
                             "segments/segment-000000.h5 in the working directory"),
            std::string::npos)
      << missing.err;
}

// A resume that starts while another sim holds the run (ending it: its end checkpoint being
// written) reads the run only once it holds the lock, as that process left it. Here the newest
// checkpoint appears while the resume waits for the lock: it goes on from it (the run is finished,
// nothing to do), not from the older one it had read before it waited (it then discarded the
// finished run's sealed segment as "written after the checkpoint": a user test).
TEST_F(CliResumeTest, AResumeReadsTheRunOnlyOnceItHoldsTheLock) {
  make_run();
  const fs::path newest = run() / "checkpoints" / "checkpoint.h5", kept = work() / "newest.h5";
  fs::copy_file(newest, kept);
  const Snapshot segments = snapshot(run() / "segments");
  fs::remove(newest);  // (as while the holder replaces it: only the older generation there)
  const int fd = ::open((run() / ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);  // (not the child's)
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX), 0);
  const pid_t resume = granflow::testing::spawn_sim({"resume", run().string()}, work(), capture(), 600);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // (it tries the lock for a second or so)
  fs::copy_file(kept, newest);
  ::close(fd);  // (the holder's end)
  const int status = granflow::testing::wait_status(resume);
  const std::string err = slurp(capture() / "stderr");
  ASSERT_TRUE(WIFEXITED(status)) << err;
  EXPECT_EQ(WEXITSTATUS(status), 0) << err;
  EXPECT_NE(err.find("is already finished"), std::string::npos) << err;
  EXPECT_EQ(err.find("warning"), std::string::npos) << err;  // (no fall-back to the older checkpoint)
  EXPECT_EQ(snapshot(run() / "segments"), segments);
  EXPECT_EQ(slurp(run() / "run.log").find("discarded segment"), std::string::npos);
}

// A finished run whose trajectory.h5 is gone (an incomplete copy) is not "finished, verified":
// sim status says what is missing and how to mend it, with exit 2 (it said nothing, and --verify
// "verified": the segments are there); sim resume writes it again.
TEST_F(CliResumeTest, AMissingTrajectoryIsNamedByStatus) {
  make_run();
  fs::remove(run() / "trajectory.h5");
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"status", run().string()}, {"status", run().string(), "--verify"}}) {
    const Result r = run_sim(args, work(), capture());
    EXPECT_EQ(r.status, kExitBadInput) << joined(args) << ": " << r.err;
    EXPECT_NE(r.err.find("trajectory.h5' is missing (an incomplete copy?): restore it, or sim resume " + run().string() +
                         " writes it again"),
              std::string::npos)
        << r.err;
  }
  const Result resumed = run_sim({"resume", run().string()}, work(), capture(), 600);
  ASSERT_EQ(resumed.status, 0) << resumed.err;
  EXPECT_EQ(run_sim({"status", run().string(), "--verify"}, work(), capture()).status, 0);
  EXPECT_TRUE(fs::exists(run() / "trajectory.h5"));
}

// A damaged trajectory.h5 or status.json is named in the status, which the checkpoint completes,
// with how to mend it, and exit 2 (a damaged trajectory.h5 got no remedy, and a malformed
// status.json stopped the status altogether: a user test); sim resume writes both again. A
// status that cannot be written fails.
TEST_F(CliResumeTest, ADamagedTrajectoryOrStatusIsNamedByStatusWithItsRemedy) {
  make_run();
  const Result good = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(good.status, 0) << good.err;
  Result r = good;
  const nlohmann::json before = nlohmann::json::parse(good.out);
  const fs::path copy = work() / "trajectory-copy.h5";
  fs::copy_file(run() / "trajectory.h5", copy);
  {  // (a file that opens, with a group gone: trajectory.h5's own damage all the same)
    const hid_t f = H5Fopen((run() / "trajectory.h5").c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    EXPECT_GE(H5Ldelete(f, "/granflow/segments", H5P_DEFAULT), 0);
    H5Fclose(f);
  }
  r = run_sim({"status", run().string()}, work(), capture());
  EXPECT_EQ(r.status, kExitBadInput) << r.err;
  EXPECT_NE(r.err.find("(damaged, or an incomplete copy?): restore it, or sim resume " + run().string() +
                       " writes it again"),
            std::string::npos)
      << r.err;
  fs::copy_file(copy, run() / "trajectory.h5", fs::copy_options::overwrite_existing);
  fs::resize_file(run() / "trajectory.h5", 3000);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_EQ(r.status, kExitBadInput) << r.err;
  nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("finished"), true) << r.out;
  EXPECT_NE(j.at("trajectory_error").get<std::string>().find(
                "(damaged, or an incomplete copy?): restore it, or sim resume " + run().string() + " writes it again"),
            std::string::npos)
      << r.out;
  write_text(run() / "status.json", "{\"stage\": ");
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_EQ(r.status, kExitBadInput) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_NE(j.at("status_error").get<std::string>().find("status.json' is malformed"), std::string::npos) << r.out;
  for (const char* key : {"stage", "step", "finished", "resume_from_step"}) EXPECT_EQ(j.at(key), before.at(key)) << key;
  r = run_sim({"status", run().string()}, work(), capture());
  EXPECT_NE(r.out.find("status.json is damaged: sim resume " + run().string() + " writes it again"), std::string::npos)
      << r.out;
  {  // While a process holds the run, it writes status.json again within seconds: no damage.
    const int fd = ::open((run() / ".lock").c_str(), O_RDWR | O_CLOEXEC);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::flock(fd, LOCK_EX), 0);
    r = run_sim({"status", run().string()}, work(), capture());
    ::close(fd);
    EXPECT_EQ(r.err.find("status.json"), std::string::npos) << r.err;  // (only the damaged trajectory.h5 is named)
    EXPECT_NE(r.out.find("status.json cannot be read now; stage, step and strain are those of the checkpoint at step"),
              std::string::npos)
        << r.out;
  }
  const Result resumed = run_sim({"resume", run().string()}, work(), capture(), 600);
  ASSERT_EQ(resumed.status, 0) << resumed.err;
  r = run_sim({"status", run().string(), "--json", "--verify"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("mu"), before.at("mu"));
  EXPECT_FALSE(j.contains("trajectory_error") || j.contains("status_error")) << r.out;
  // A status that cannot be written is no status: exit 1 (it was 0, and a script took nothing for it).
  const int closed = std::system(fmt::format("{} status '{}' >&- 2> '{}'", GRANFLOW_SIM_BINARY, run().string(),
                                             (capture() / "stderr").string())
                                     .c_str());
  ASSERT_TRUE(WIFEXITED(closed));
  EXPECT_EQ(WEXITSTATUS(closed), 1);
  EXPECT_NE(slurp(capture() / "stderr").find("sim status: error: cannot write standard output"), std::string::npos);
}

// An extension stopped before its first checkpoint leaves run.ini asking for more production than
// the finished checkpoint holds: sim status says the run is not finished and how to go on (it said
// finished), and a plain resume extends it. Status names the checkpoint a resume goes on from; a
// missing newest one is warned of (it was dropped without a word).
TEST_F(CliResumeTest, AnExtensionStoppedBeforeItsFirstCheckpointIsNotFinished) {
  make_run();
  edit_run_ini("production-strain = 0.01\n", "production-strain = 0.02\n");
  Result r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("finished"), false) << r.out;
  EXPECT_EQ(j.at("resume_from"), (run() / "checkpoints" / "checkpoint.h5").string()) << r.out;
  EXPECT_EQ(j.at("resume_from_step"), j.at("step")) << r.out;
  r = run_sim({"status", run().string()}, work(), capture());
  EXPECT_NE(r.out.find("run.ini asks for a production strain of 0.02, more than the"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("continue with: sim resume " + run().string()), std::string::npos) << r.out;
  r = run_sim({"resume", run().string()}, work(), capture(), 600);
  ASSERT_EQ(r.status, 0) << r.err;
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("finished"), true) << r.out;
  const std::int64_t end = j.at("step").get<std::int64_t>();
  fs::remove(run() / "checkpoints" / "checkpoint.h5");
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("resume_from"), (run() / "checkpoints" / "checkpoint.prev.h5").string()) << r.out;
  EXPECT_LT(j.at("resume_from_step").get<std::int64_t>(), end) << r.out;
  ASSERT_EQ(j.at("checkpoint_warnings").size(), 1u) << r.out;
  EXPECT_NE(j.at("checkpoint_warnings")[0].get<std::string>().find("checkpoint.h5' is missing"), std::string::npos)
      << r.out;
  EXPECT_NE(r.err.find("sim status: warning:"), std::string::npos) << r.err;
}

// A run whose stdout is a pipe closed before it prints its summary still exits 0 (it exited 141,
// SIGPIPE), and its summary is in run.log.
TEST_F(CliResumeTest, ARunIntoAClosedPipeExitsZero) {
  const std::string command = fmt::format(
      "cd '{}' && '{}' run --out run --grains 60 --delta 1e-2 --inertial-number 0.05 --pre-strain 0.01 "
      "--production-strain 0.01 2> '{}' | true; echo ${{PIPESTATUS[0]}} > '{}'",
      work().string(), GRANFLOW_SIM_BINARY, (capture() / "stderr").string(), (capture() / "status").string());
  write_text(capture() / "pipe.sh", command + "\n");
  ASSERT_EQ(std::system(("bash '" + (capture() / "pipe.sh").string() + "'").c_str()), 0);
  EXPECT_EQ(slurp(capture() / "status"), "0\n") << slurp(capture() / "stderr");
  EXPECT_NE(slurp(run() / "run.log").find("] summary:"), std::string::npos);
}

// The commands messages give to copy: a path the shell would split or expand comes quoted.
TEST(ShellWord, QuotesOnlyWhatTheShellWouldChange) {
  EXPECT_EQ(shell_word("runs/mu0.3_I1e-2"), "runs/mu0.3_I1e-2");
  EXPECT_EQ(shell_word("/tmp/a b"), "'/tmp/a b'");
  EXPECT_EQ(shell_word("it's"), "'it'\\''s'");
  EXPECT_EQ(shell_word("sp ace \u00fc"), "'sp ace \u00fc'");
  EXPECT_EQ(shell_word("$HOME"), "'$HOME'");
  EXPECT_EQ(shell_word(""), "''");
  EXPECT_EQ(shell_word("-dash"), "./-dash");  // (not an option)
  EXPECT_EQ(shell_word("-a b"), "'./-a b'");
}

// A kill while the first checkpoint was written (files as it leaves them: run.ini, run.log, an
// incomplete checkpoint.new.h5 and nothing else): sim status says it stopped before its first
// checkpoint, and sim resume starts the run again (it refused: "no valid checkpoint", exit 2,
// and a SLURM task would have failed for good).
TEST_F(CliResumeTest, AKillDuringTheFirstCheckpointLeavesARunThatStartsAgain) {
  make_run();
  const fs::path checkpoints = run() / "checkpoints";
  fs::copy_file(checkpoints / "checkpoint.h5", work() / "partial.h5");
  fs::resize_file(work() / "partial.h5", fs::file_size(work() / "partial.h5") / 2);
  for (const fs::path& gone : {checkpoints, run() / "segments"}) {
    fs::remove_all(gone);
    fs::create_directory(gone);
  }
  fs::remove(run() / "trajectory.h5");
  fs::remove(run() / "status.json");
  fs::rename(work() / "partial.h5", checkpoints / "checkpoint.new.h5");
  Result r = run_sim({"status", run().string()}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("stopped before its first checkpoint"), std::string::npos) << r.out;
  r = run_sim({"resume", run().string()}, work(), capture(), 600);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("has no checkpoint yet"), std::string::npos) << r.err;
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("finished"), true) << r.out;
}

TEST_F(CliResumeTest, MissingSealedSegmentIsRefusedBeforeAnyWrite) {
  make_run();
  const fs::path segment = run() / "segments" / "segment-000000.h5";
  ASSERT_TRUE(fs::exists(segment));
  fs::remove(segment);
  expect_rejected({"resume", run().string()}, {"segment-000000.h5", "missing or damaged"});
}

TEST_F(CliResumeTest, RunInUseByAnotherProcessIsRefused) {
  make_run();
  const int fd = ::open((run() / ".lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  expect_rejected({"resume", run().string(), "--production-strain", "0.02"}, {"in use by another sim process"});
  ::close(fd);
}

TEST_F(CliResumeTest, FinishedRunIsReportedAndExtended) {
  make_run();
  // As a kill after the last checkpoint and before status.json leaves it (kill_resume.sh, seed
  // 4399): the resume finds the run finished and says so in status.json too.
  const fs::path status = run() / "status.json";
  std::string stale = slurp(status);
  const auto at = stale.find("\"finished\": true");
  ASSERT_NE(at, std::string::npos) << stale;
  stale.replace(at, std::string("\"finished\": true").size(), "\"finished\": false");
  { std::ofstream(status) << stale; }
  // The same kill leaves run.log without its last lines (the energy totals and the summary): the
  // resume writes them again, the same.
  const fs::path log = run() / "run.log";
  const std::string full = slurp(log);
  const auto energy_at = full.find("] energy since start:");
  ASSERT_NE(energy_at, std::string::npos) << full;
  const auto line_end = [&](std::size_t from) { return full.find('\n', from); };
  const std::string energy = full.substr(energy_at, line_end(energy_at) - energy_at);
  const auto summary_at = full.find("] summary:", energy_at);
  ASSERT_NE(summary_at, std::string::npos) << full;
  const std::string summary = full.substr(summary_at, line_end(summary_at) - summary_at);
  { std::ofstream(log) << full.substr(0, full.rfind('\n', energy_at) + 1); }
  ASSERT_EQ(slurp(log).find("energy since start"), std::string::npos);
  // (an old time: a rewrite within the same second would leave the bytes alike, HDF5's object
  // times having a resolution of one second)
  const auto index_time = fs::file_time_type::clock::now() - std::chrono::hours(24);
  fs::last_write_time(run() / "trajectory.h5", index_time);
  Result r = run_sim({"resume", run().string()}, work(), capture());
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.err.find("already finished"), std::string::npos) << r.err;
  EXPECT_NE(slurp(status).find("\"finished\": true"), std::string::npos) << slurp(status);
  const std::string resumed = slurp(log);
  EXPECT_NE(resumed.find("already finished at step"), std::string::npos) << resumed;
  EXPECT_NE(resumed.find(energy), std::string::npos) << resumed;
  EXPECT_NE(resumed.find(summary), std::string::npos) << resumed;
  // Its archive is left as the run wrote it: /h5md/creator names the code that computed it.
  EXPECT_TRUE(fs::last_write_time(run() / "trajectory.h5") == index_time)
      << "a resume of a finished run rewrote trajectory.h5";
  std::string ext_hint;  // (checked below, where extending the run is)
  {  // Again, now with status.json current, and naming the production it has: nothing is rewritten.
    const auto old_time = fs::file_time_type::clock::now() - std::chrono::hours(24);
    const std::string ini = slurp(run() / "run.ini"), status_text = slurp(status);
    for (const fs::path& file : {run() / "run.ini", status}) fs::last_write_time(file, old_time);
    r = run_sim({"resume", run().string(), "--production-strain", "0.01"}, work(), capture());
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("already finished"), std::string::npos) << r.err;
    for (const fs::path& file : {run() / "run.ini", status})
      EXPECT_TRUE(fs::last_write_time(file) == old_time) << "a resume that changed nothing rewrote " << file;
    EXPECT_EQ(slurp(run() / "run.ini"), ini);
    EXPECT_EQ(slurp(status), status_text);
    // A larger strain that ends at the same step extends nothing either: said, and run.ini kept.
    r = run_sim({"resume", run().string(), "--production-strain", "0.0100001"}, work(), capture());
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("(a production strain of 0.0100001 ends at that step too)"), std::string::npos) << r.err;
    EXPECT_EQ(slurp(run() / "run.ini"), ini);
    EXPECT_TRUE(fs::last_write_time(run() / "run.ini") == old_time);
    // ... and the strain it names as enough to extend the run does.
    ext_hint = word_after(r.err, "pass --production-strain ");
    ASSERT_FALSE(ext_hint.empty());
    EXPECT_GT(std::stod(ext_hint), 0.01) << r.err;
  }
  {  // (on a copy: the test goes on with the run as it is)
    const fs::path copy = work() / "extended-by-the-hint";
    fs::copy(run(), copy, fs::copy_options::recursive);
    fs::remove(copy / ".lock");
    const Result extended = run_sim({"resume", copy.string(), "--production-strain", ext_hint}, work(), capture());
    EXPECT_EQ(extended.status, 0) << extended.err;
    EXPECT_EQ(extended.err.find("already finished"), std::string::npos) << ext_hint << ": " << extended.err;
    EXPECT_GT(nlohmann::json::parse(slurp(copy / "status.json")).at("step").get<long>(),
              nlohmann::json::parse(slurp(status)).at("step").get<long>());
  }
  // A shorter production would leave run.ini naming less than was done: refused, changing nothing.
  expect_rejected({"resume", run().string(), "--production-strain", "0.005"}, {"steps of production", "not cut below what is done"});
  {  // the same from run.ini (production-strain is not in the hash: no flag would be asked for)
    const std::string ini = slurp(run() / "run.ini");
    edit_run_ini("production-strain = 0.01", "production-strain = 0.005");
    const Result refused = expect_rejected({"resume", run().string()},
                                           {"a production strain of 0.005 (run.ini) is less", "run.ini to that"});
    // ... and says what to pass to go on, which works.
    const std::string enough = word_after(refused.err, "To resume it as it is, pass --production-strain ");
    ASSERT_FALSE(enough.empty());
    const Result went_on = run_sim({"resume", run().string(), "--production-strain", enough}, work(), capture());
    EXPECT_EQ(went_on.status, 0) << enough << ": " << went_on.err;
    write_text(run() / "run.ini", ini);
  }
  const std::string index_before_extension = slurp(run() / "trajectory.h5");
  r = run_sim({"resume", run().string(), "--production-strain", "0.02"}, work(), capture());
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(slurp(run() / "run.ini").find("production-strain = 0.02"), std::string::npos);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_NE(r.out.find("\"finished\": true"), std::string::npos) << r.out;
  // An index that lacks the last sealed segment (as a kill between the last checkpoint and the
  // index's replacement leaves it: the one before): a resume that finds the run finished writes
  // it again.
  const auto samples_in = [&](const std::string& json) {
    const auto at = json.find("\"samples\": ");
    return at == std::string::npos ? std::string() : json.substr(at, json.find_first_of(",\n", at) - at);
  };
  const std::string samples = samples_in(r.out);
  ASSERT_FALSE(samples.empty()) << r.out;
  write_text(run() / "trajectory.h5", index_before_extension);
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  ASSERT_NE(samples_in(r.out), samples) << "the old index should map fewer samples: " << r.out;
  r = run_sim({"resume", run().string()}, work(), capture());
  ASSERT_TRUE(r.exited);
  EXPECT_EQ(r.status, 0) << r.err;
  r = run_sim({"status", run().string(), "--json"}, work(), capture());
  EXPECT_EQ(samples_in(r.out), samples) << r.out;
}

// Checkpoints due by the wall clock are found inside runs of plain steps on two threads and written
// between two steps (sim/run.cpp): many of them change nothing of the run's results.
TEST_F(CliTest, IntervalCheckpointsChangeNoResult) {
  const auto run_to = [&](const std::string& name, const std::vector<std::string>& extra) {
    std::vector<std::string> args{"run", "--out", (work() / name).string(), "--grains", "60", "--delta", "1e-2",
                                  "--inertial-number", "0.05", "--pre-strain", "0.01", "--production-strain", "0.01",
                                  "--threads", "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    const Result r = run_sim(args, work(), capture(), 600);
    EXPECT_TRUE(r.exited);
    EXPECT_EQ(r.status, 0) << r.err;
    return slurp(work() / name / "run.log");
  };
  const std::string often = run_to("often", {"--checkpoint-every-minutes", "1e-7"});
  const std::string never = run_to("never", {});
  const auto count = [](const std::string& text, const std::string& what) {
    std::size_t n = 0;
    for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  EXPECT_GE(count(often, "(interval)"), 3u) << often;  // (at every 256th step's check)
  EXPECT_EQ(count(never, "(interval)"), 0u) << never;
  // How the frames went to disk, said once (its first segment with frames; the same for the rest).
  EXPECT_EQ(count(never, "] trajectory frames written "), 1u) << never;
  const auto line_of = [](const std::string& text, const std::string& what) {
    const auto at = text.find(what);
    return at == std::string::npos ? std::string() : text.substr(at, text.find('\n', at) - at);
  };
  for (const char* what : {"] energy since start:", "] summary:", "] finished at step"}) {
    const std::string a = line_of(often, what), b = line_of(never, what);
    EXPECT_FALSE(a.empty()) << what << "\n" << often;
    EXPECT_EQ(a.substr(0, a.find(" (")), b.substr(0, b.find(" (")));  // (the finish line's timing differs)
  }
}

TEST_F(CliTest, UnknownSubcommandIsRejected) {
  expect_rejected({"frobnicate", "--out", out_dir()}, {"unknown command 'frobnicate'", "usage: sim"});
  expect_rejected({"--no-such-option"}, {"unknown command '--no-such-option'"});
  expect_rejected({"Run", "--out", out_dir()}, {"unknown command 'Run'"});
}

TEST_F(CliTest, NoCommandPrintsUsageAndExitsTwo) { expect_rejected({}, {"usage: sim"}); }

TEST_F(CliTest, BenchRejectsBadValues) {
  expect_rejected({"bench", "--grains", "49"}, {"--grains", "[50, inf)"});
  expect_rejected({"bench", "--steps", "0"}, {"--steps", "[1, inf)"});
  expect_rejected({"bench", "--threads", "-1"}, {"--threads", "[0, 1024]"});
  expect_rejected({"bench", "--delta", "0"}, {"delta", "(0, 0.1]"});
  expect_rejected({"bench", "--grains", "abc"}, {"grains"});
  expect_rejected({"bench", "--no-such-option"}, {"--no-such-option"});
  expect_rejected({"bench", "--grains", "50", "--steps", "1", "extra"}, {"unexpected argument 'extra'"});
  expect_rejected({"bench", "--alternate-threads", "1,x"}, {"--alternate-threads '1,x'", "'x' is not a thread count"});
  expect_rejected({"bench", "--alternate-threads", "1,,2"}, {"'' is not a thread count"});
  expect_rejected({"bench", "--alternate-threads", "1,0"}, {"'0' is not a thread count in [1, 1024]"});
  expect_rejected({"bench", "--alternate-threads", "2"}, {"at least two thread counts"});
  expect_rejected({"bench", "--alternate-threads", "1,2", "--storage", out_dir()}, {"--alternate-threads and --storage"});
  expect_rejected({"bench", "--alternate-tiles", "1,x"}, {"--alternate-tiles '1,x'", "'x' is not a number of copies"});
  expect_rejected({"bench", "--alternate-tiles", "0,4"}, {"'0' is not a number of copies in [1, 1024]"});
  expect_rejected({"bench", "--alternate-tiles", "4"}, {"at least two sizes"});
  expect_rejected({"bench", "--alternate-tiles", "1,4", "--alternate-threads", "1,2"},
                  {"--alternate-tiles and --alternate-threads"});
  expect_rejected({"bench", "--alternate-tiles", "1,4", "--storage", out_dir()}, {"--alternate-tiles and --storage"});
  expect_rejected({"bench", "--alternate-tiles", "1,4", "--tile", "2"}, {"leave out --tile"});
  expect_rejected({"bench", "--compress-trajectory", "1"}, {"--compress-trajectory 1", "give --storage DIR"});
  expect_rejected({"bench", "--compress-trajectory", "2", "--storage", out_dir()}, {"--compress-trajectory = 2", "0 or 1"});
}

// The line of `out` that begins with `prefix`, or "" (no std::regex: GCC 12's <regex> warns at -O1).
std::string line_starting(const std::string& out, const std::string& prefix) {
  std::istringstream lines(out);
  for (std::string l; std::getline(lines, l);)
    if (l.rfind(prefix, 0) == 0) return l;
  return std::string{};
}

TEST_F(CliTest, BenchAlternatesThreadCounts) {
  // A tiny, soft system (compaction at the benchmark's Delta = 10^-3.8 alone took 12-20 s here,
  // past the child's time limit on a slow CI machine): what is checked is that both counts ran,
  // each round, and the report's form.
  const Result r = run_sim({"bench", "--grains", "50", "--delta", "1e-2", "--steps", "2", "--prepare-strain", "0",
                            "--alternate-threads", "1,2", "--rounds", "3"},
                           work(), capture());
  ASSERT_TRUE(r.exited && r.status == 0) << r.err;
  const auto line = [&](const std::string& prefix) { return line_starting(r.out, prefix); };
  for (const std::string threads : {"1", "2"}) {
    const std::string l = line("threads=" + threads + " ns_per_particle_step_min=");
    ASSERT_FALSE(l.empty()) << r.out;
    EXPECT_NE(l.find(" ns_per_particle_step_median="), std::string::npos) << l;
    const std::size_t rounds = l.find(" rounds=");
    ASSERT_NE(rounds, std::string::npos) << l;
    EXPECT_EQ(std::count(l.begin() + static_cast<std::ptrdiff_t>(rounds), l.end(), ','), 2) << l;  // 3 rounds
  }
  const std::string speedup = line("speedup threads=1->2 of_minima=");
  EXPECT_NE(speedup.find(" median_of_rounds="), std::string::npos) << r.out;
  const std::string round_trip = line("thread_round_trip_ns_median=");  // one before each round
  ASSERT_FALSE(round_trip.empty()) << r.out;
  EXPECT_EQ(std::count(round_trip.begin(), round_trip.end(), ','), 2) << round_trip;
}

TEST_F(CliTest, BenchAlternatesSizes) {
  // Three sizes of a tiny soft system, 2 steps of the largest a round: what is checked is that each
  // size has its particles (K copies of 50 grains and their walls), ran the same particle-steps in
  // each of the 3 rounds, and the report's form.
  const Result r = run_sim({"bench", "--grains", "50", "--delta", "1e-2", "--steps", "2", "--prepare-strain", "0",
                            "--threads", "1", "--alternate-tiles", "1,2,4", "--rounds", "3"},
                           work(), capture());
  ASSERT_TRUE(r.exited && r.status == 0) << r.err;
  EXPECT_FALSE(line_starting(r.out, "threads=1 pair_kernel=").empty()) << r.out;
  std::int64_t particles_of_one = 0;
  for (const int copies : {1, 2, 4}) {
    const std::string l = line_starting(r.out, "tiles=" + std::to_string(copies) + " particles=");
    ASSERT_FALSE(l.empty()) << r.out;
    const std::int64_t particles = std::stoll(l.substr(l.find("particles=") + 10));
    const std::int64_t steps = std::stoll(l.substr(l.find(" steps=") + 7));
    if (copies == 1) particles_of_one = particles;
    EXPECT_GT(particles_of_one, 50) << l;  // the walls' grains too
    EXPECT_EQ(particles, copies * particles_of_one) << l;
    EXPECT_EQ(steps * copies, 2 * 4) << l;  // the largest's 2 steps' particle-steps
    EXPECT_NE(l.find(" bytes_per_particle="), std::string::npos) << l;
    const std::size_t rounds = l.find(" rounds=");
    ASSERT_NE(rounds, std::string::npos) << l;
    EXPECT_EQ(std::count(l.begin() + static_cast<std::ptrdiff_t>(rounds), l.end(), ','), 2) << l;  // 3 rounds
  }
  const std::string spread = line_starting(r.out, "cost_in_n spread_of_minima=");
  EXPECT_NE(spread.find(" spread_median_of_rounds="), std::string::npos) << r.out;
}

TEST_F(CliTest, BenchTimesTheOutputInPairedRounds) {
  // `--storage`: rounds without and with the output `sim run` writes, on a tiny soft system.
  // What is checked: both kinds ran in every round, frames were written and sealed with a
  // checkpoint, and the report's three lines.
  const fs::path store = work() / "store";
  const Result r = run_sim({"bench", "--grains", "50", "--delta", "1e-2", "--steps", "300", "--prepare-strain", "0",
                            "--threads", "1", "--storage", store.string(), "--rounds", "2"},
                           work(), capture());
  ASSERT_TRUE(r.exited && r.status == 0) << r.err;
  const std::string least = line_starting(r.out, "storage_overhead_percent=");
  ASSERT_FALSE(least.empty()) << r.out;
  EXPECT_NE(least.find(" storage_blocking_percent="), std::string::npos) << least;
  EXPECT_NE(least.find(" rounds=2"), std::string::npos) << least;
  EXPECT_EQ(least.find(" frames_per_round=0 "), std::string::npos) << least;  // frames were written
  EXPECT_NE(line_starting(r.out, "paired_overhead_percent_median=").find(" paired_blocking_percent_median="),
            std::string::npos)
      << r.out;
  const std::string rounds = line_starting(r.out, "rounds_overhead_percent=");
  ASSERT_FALSE(rounds.empty()) << r.out;
  for (const std::string field : {"rounds_overhead_percent=", "rounds_blocking_percent=", "rounds_seconds_without=",
                                  "rounds_seconds_with="}) {
    const std::size_t at = rounds.find(field);
    ASSERT_NE(at, std::string::npos) << rounds;
    const std::string values = rounds.substr(at + field.size(), rounds.find(' ', at) - at - field.size());
    EXPECT_EQ(std::count(values.begin(), values.end(), ','), 1) << rounds;  // two rounds
  }
  EXPECT_FALSE(fs::is_empty(store / "checkpoints"));
  EXPECT_FALSE(fs::is_empty(store / "segments"));

  // `--compress-trajectory 1`: the same output, deflated: fewer bytes in the segments.
  const auto segment_bytes = [](const std::string& line) {
    const std::string field = " segment_bytes_per_round=";
    const std::size_t at = line.find(field);
    return at == std::string::npos ? -1.0 : std::stod(line.substr(at + field.size()));
  };
  const Result deflated = run_sim({"bench", "--grains", "50", "--delta", "1e-2", "--steps", "300", "--prepare-strain",
                                   "0", "--threads", "1", "--storage", (work() / "deflated").string(), "--rounds", "2",
                                   "--compress-trajectory", "1"},
                                  work(), capture());
  ASSERT_TRUE(deflated.exited && deflated.status == 0) << deflated.err;
  const double plain_bytes = segment_bytes(least), deflated_bytes =
      segment_bytes(line_starting(deflated.out, "storage_overhead_percent="));
  EXPECT_GT(deflated_bytes, 0.0) << deflated.out;
  EXPECT_LT(deflated_bytes, plain_bytes) << least << "\n" << deflated.out;
}

TEST_F(CliTest, HelpSucceedsAndTouchesNothing) {
  const Snapshot before = snapshot(work());
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"--help"}, {"run", "--help"}, {"status", "--help"}, {"bench", "--help"}}) {
    SCOPED_TRACE(joined(args));
    const Result r = run_sim(args, work(), capture());
    EXPECT_TRUE(r.exited);
    EXPECT_EQ(r.status, kExitOk);
    EXPECT_FALSE(r.out.empty());
  }
  const Result r = run_sim({"run", "--help"}, work(), capture());
  for (const char* option : {"--out", "--config", "--mu-p", "--inertial-number", "--delta", "--restitution",
                             "--grains", "--seed", "--pre-strain", "--production-strain", "--sample-strain",
                             "--frame-strain", "--checkpoint-every-minutes", "--threads"})
    EXPECT_NE(r.out.find(option), std::string::npos) << option << " missing from sim run --help";
  // Every parameter with its valid range, from the table the messages quote (Boost wraps the lines).
  std::string flat;
  for (char ch : r.out)
    if (ch != '\n') flat += ch;
  std::string unwrapped;
  for (std::size_t k = 0; k < flat.size(); ++k)
    if (!(flat[k] == ' ' && k + 1 < flat.size() && flat[k + 1] == ' ')) unwrapped += flat[k];
  const auto parameters = granflow::parameter_options();
  for (const auto& option : parameters.options()) {
    const std::string name = option->long_name();
    EXPECT_NE(unwrapped.find("valid " + granflow::valid_range(name)), std::string::npos) << name << ":\n" << r.out;
  }
  EXPECT_EQ(snapshot(work()), before);
}

// ----------------------------------------------------------------------------------------------
// The library side: validation, config precedence, run.ini round trips.

using granflow::testing::parameters_like_cmd_run;

std::string input_error_of(const Parameters& p) {
  try {
    validate(p);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(CliValidation, BoundaryValuesAreAccepted) {
  Parameters p;
  p.mu_p = 0;
  EXPECT_NO_THROW(validate(p));
  p = Parameters{};
  p.restitution = 1;
  EXPECT_NO_THROW(validate(p));
  p = Parameters{};
  p.delta = 0.1;
  EXPECT_NO_THROW(validate(p));
  p = Parameters{};
  p.grains = 50;
  EXPECT_NO_THROW(validate(p));
  p = Parameters{};
  p.pre_strain = 0.0;
  EXPECT_NO_THROW(validate(p));
  p = Parameters{};
  p.sample_strain = p.production_strain;
  p.frame_strain = p.production_strain;
  EXPECT_NO_THROW(validate(p));
  EXPECT_NO_THROW(validate(Parameters{}));
}

TEST(CliValidation, BoundaryValuesAreAcceptedFromTheCommandLine) {
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--mu-p", "0"}).mu_p, 0.0);
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--restitution", "1"}).restitution, 1.0);
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--restitution", "+1"}).restitution, 1.0);
  const Parameters p = parameters_like_cmd_run({"--out", "x", "--pre-strain", "auto", "--frame-strain", "auto"});
  EXPECT_FALSE(p.pre_strain.has_value());
  EXPECT_FALSE(p.frame_strain.has_value());
}

TEST(CliValidation, OutOfRangeValuesThrowInputErrorNamingParameterAndRange) {
  Parameters p;
  p.mu_p = -0.1;
  std::string e = input_error_of(p);
  EXPECT_NE(e.find("mu-p"), std::string::npos) << e;
  EXPECT_NE(e.find("[0, inf)"), std::string::npos) << e;
  EXPECT_THROW(validate(p), InputError);

  p = Parameters{};
  p.restitution = 0;
  e = input_error_of(p);
  EXPECT_NE(e.find("restitution"), std::string::npos) << e;
  EXPECT_NE(e.find("(0, 1]"), std::string::npos) << e;

  p = Parameters{};
  p.inertial_number = 1;
  e = input_error_of(p);
  EXPECT_NE(e.find("inertial-number"), std::string::npos) << e;
  EXPECT_NE(e.find("(0, 1)"), std::string::npos) << e;

  p = Parameters{};
  p.delta = std::nextafter(0.1, 1.0);
  EXPECT_THROW(validate(p), InputError);

  p = Parameters{};
  p.grains = 49;
  EXPECT_THROW(validate(p), InputError);
}

TEST(CliConfigPrecedence, CommandLineWinsOverConfigFile) {
  TempDir dir;
  const fs::path config = dir.path() / "run.ini";
  write_text(config, "mu-p = 0.5\ngrains = 1000\nrestitution = 0.5\n");
  const Parameters p = parameters_like_cmd_run({"--out", "x", "--config", config.string(), "--mu-p", "0.2"});
  EXPECT_EQ(p.mu_p, 0.2);
  EXPECT_EQ(p.grains, 1000);       // from the file
  EXPECT_EQ(p.restitution, 0.5);   // from the file
  // Order on the command line does not matter.
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--mu-p", "0.2", "--config", config.string()}).mu_p, 0.2);
  // Without the option the file's value holds.
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--config", config.string()}).mu_p, 0.5);
  // Validation runs on the merged values: an out-of-range value in the file that the command
  // line overrides does no harm.
  write_text(config, "mu-p = -1\n");
  EXPECT_EQ(parameters_like_cmd_run({"--out", "x", "--config", config.string(), "--mu-p", "0.2"}).mu_p, 0.2);
  EXPECT_THROW(parameters_like_cmd_run({"--out", "x", "--config", config.string()}), InputError);
}

// A campaign file's [run] section, comments and all, is a run config as it stands: keys under
// [run] or before any section, comments from '#' or ';' at a line's start or after a blank.
TEST(CliConfigPrecedence, ARunSectionAndSemicolonCommentsAreUnderstood) {
  TempDir dir;
  const fs::path config = dir.path() / "run.ini";
  write_text(config,
             "\xEF\xBB\xBF; from a campaign file, saved with a byte-order mark\nrestitution = 0.5\n[ run ]\r\nmu-p = 0.5 ; "
             "the paper's\r\ngrains = 1000 # N\n");
  const Parameters p = parameters_like_cmd_run({"--out", "x", "--config", config.string()});
  EXPECT_EQ(p.mu_p, 0.5);
  EXPECT_EQ(p.grains, 1000);
  EXPECT_EQ(p.restitution, 0.5);
}

// Every field that to_ini writes, compared bit for bit (threads is not part of run.ini).
void expect_identical(const Parameters& a, const Parameters& b) {
  auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  auto opt_bits = [&](const std::optional<double>& x) { return x ? std::optional<std::uint64_t>(bits(*x)) : std::nullopt; };
  EXPECT_EQ(bits(a.mu_p), bits(b.mu_p));
  EXPECT_EQ(bits(a.inertial_number), bits(b.inertial_number));
  EXPECT_EQ(bits(a.delta), bits(b.delta));
  EXPECT_EQ(bits(a.restitution), bits(b.restitution));
  EXPECT_EQ(a.grains, b.grains);
  EXPECT_EQ(a.seed, b.seed);
  EXPECT_EQ(opt_bits(a.pre_strain), opt_bits(b.pre_strain));
  EXPECT_EQ(bits(a.production_strain), bits(b.production_strain));
  EXPECT_EQ(bits(a.sample_strain), bits(b.sample_strain));
  EXPECT_EQ(opt_bits(a.frame_strain), opt_bits(b.frame_strain));
  EXPECT_EQ(bits(a.checkpoint_every_minutes), bits(b.checkpoint_every_minutes));
  EXPECT_EQ(bits(a.dt_factor), bits(b.dt_factor));
  EXPECT_EQ(bits(a.wall_mass_ratio), bits(b.wall_mass_ratio));
  EXPECT_EQ(bits(a.wall_damping), bits(b.wall_damping));
  EXPECT_EQ(bits(a.skin), bits(b.skin));
}

Parameters round_trip(const Parameters& p) {
  TempDir dir;
  const fs::path file = dir.path() / "run.ini";
  write_text(file, to_ini(p));
  return read_parameter_file(file);
}

// A bad value in a run.ini (as sim resume and the campaign read them) is named with its line; one
// that no key's value causes alone (a run too long) with the file.
TEST(CliRunIni, ABadValueIsNamedWithItsLine) {
  TempDir dir;
  const fs::path file = dir.path() / "run.ini";
  write_text(file, "grains = 100\n\n[run]\nmu-p = -1\n");
  try {
    read_parameter_file(file);
    ADD_FAILURE() << "accepted mu-p = -1";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), fmt::format("config file '{}', line 4: parameter mu-p = -1 is outside its valid "
                                                 "range {}",
                                                 file.string(), valid_range("mu-p")));
  }
  write_text(file, "production-strain = 1e300\n");
  try {
    read_parameter_file(file);
    ADD_FAILURE() << "accepted a run of more steps than the limit";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(file.string() + ": the run would take", 0), 0u) << e.what();
  }
}

TEST(CliRunIni, RoundTripIsExact) {
  Parameters a;
  a.mu_p = 0.1 + 0.2;  // 0.30000000000000004
  a.inertial_number = std::pow(10.0, -2.3);
  a.delta = std::pow(10.0, -2.8);
  a.restitution = 0.5;
  a.grains = 1800;
  a.seed = std::numeric_limits<std::uint64_t>::max();
  a.pre_strain = std::nullopt;  // auto
  a.production_strain = 1.0 / 3.0;
  a.sample_strain = std::nextafter(3e-4, 1.0);
  a.frame_strain = 1.2345678901234567e-4;
  a.checkpoint_every_minutes = 2.5;
  a.dt_factor = 0.05;
  a.wall_mass_ratio = 49.999999999999993;
  a.wall_damping = 0.0;
  a.skin = 0.25;
  ASSERT_NO_THROW(validate(a));
  const std::string ini = to_ini(a);
  EXPECT_NE(ini.find("pre-strain = auto\n"), std::string::npos) << ini;
  EXPECT_EQ(ini.find("threads"), std::string::npos) << ini;
  const Parameters b = round_trip(a);
  expect_identical(a, b);
  EXPECT_FALSE(b.pre_strain.has_value());
  ASSERT_TRUE(b.frame_strain.has_value());
  EXPECT_EQ(to_ini(b), ini);
  EXPECT_EQ(parameter_hash(b), parameter_hash(a));

  // The other way round: explicit pre-strain, auto frame-strain.
  Parameters c = a;
  c.pre_strain = 0.7000000000000001;
  c.frame_strain = std::nullopt;
  ASSERT_NO_THROW(validate(c));
  const std::string ini_c = to_ini(c);
  EXPECT_NE(ini_c.find("frame-strain = auto\n"), std::string::npos) << ini_c;
  const Parameters d = round_trip(c);
  expect_identical(c, d);
  ASSERT_TRUE(d.pre_strain.has_value());
  EXPECT_FALSE(d.frame_strain.has_value());
  EXPECT_EQ(to_ini(d), ini_c);

  // Explicit zero pre-strain and both explicit; extreme but valid doubles.
  Parameters e = a;
  e.pre_strain = 0.0;
  e.frame_strain = e.production_strain;
  e.mu_p = std::numeric_limits<double>::denorm_min();
  e.wall_damping = std::nextafter(10.0, 0.0);
  ASSERT_NO_THROW(validate(e));
  expect_identical(e, round_trip(e));

  // Defaults.
  expect_identical(Parameters{}, round_trip(Parameters{}));
}

// kKeysOutsideTheHash (what sim resume lets change without --allow-parameter-change) is what
// parameter_hash leaves out: changing those three fields changes exactly those keys and not the
// hash; any other key, here mu-p, changes the hash.
TEST(CliRunIni, TheKeysOutsideTheHashAreThoseItIgnores) {
  const Parameters a;
  Parameters b = a;
  b.production_strain = 0.7;
  b.checkpoint_every_minutes = 3;
  b.compress_trajectory = 1;
  EXPECT_EQ(parameter_hash(b), parameter_hash(a));
  std::vector<std::string> changed;
  for (const ParameterChange& c : parameter_changes(to_ini(a), to_ini(b))) changed.push_back(c.key);
  EXPECT_EQ(changed, std::vector<std::string>(std::begin(kKeysOutsideTheHash), std::end(kKeysOutsideTheHash)));
  Parameters c = a;
  c.mu_p = 0.5;
  EXPECT_NE(parameter_hash(c), parameter_hash(a));
  const auto mu = parameter_changes(to_ini(a), to_ini(c));
  ASSERT_EQ(mu.size(), 1u);
  EXPECT_EQ(mu[0].key, "mu-p");
  EXPECT_EQ(mu[0].before, "0.3");
  EXPECT_EQ(mu[0].after, "0.5");
}

TEST(CliRunIni, RoundTripGoesThroughTheConfigPath) {
  // run.ini is re-usable as --config: reading it as a config gives the same parameters.
  Parameters a;
  a.mu_p = 0.7;
  a.inertial_number = 0.0316227766016838;
  a.grains = 1000;
  a.seed = 42;
  a.pre_strain = 0.25;
  TempDir dir;
  const fs::path file = dir.path() / "run.ini";
  write_text(file, to_ini(a));
  expect_identical(a, parameters_like_cmd_run({"--out", "x", "--config", file.string()}));
}

}  // namespace
}  // namespace granflow
