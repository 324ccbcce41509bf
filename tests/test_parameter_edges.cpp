// The parameter-edge matrix: every run parameter (DESIGN.md §1 and the run options) at, just
// inside and just outside each end of its valid range, through the real `sim run`:
//  - a value inside the range runs to the end: exit 0, a finished run, no error on stderr;
//  - a value outside is refused: exit 2, a message naming the parameter, nothing created;
//  - a value inside the range whose run is too large for a test (10^7 grains, 1024 threads, a
//    run of 10^14 steps) is checked to pass validation only.
// "Just inside/outside" is the neighbouring double (std::nextafter) or integer. The ranges are
// those of `sim run --help` and docs/RELIABILITY.md.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "error.hpp"
#include "parameter_options.hpp"
#include "parameters.hpp"
#include "cli_parameters.hpp"
#include "sim_process.hpp"

namespace granflow {
namespace {

namespace fs = std::filesystem;
using testing::slurp;
using testing::snapshot;
using testing::TempDir;

enum class Expect { kRuns, kRefused, kValidOnly };

struct Edge {
  std::string label;
  std::map<std::string, std::string> set;  // options replacing or adding to the small run's
  Expect expect;
  std::string needle;  // for kRefused: must appear on stderr
};

std::ostream& operator<<(std::ostream& os, const Edge& e) { return os << e.label; }

// A run of a few thousand steps: 50 grains, Delta = 0.005 (a short compaction), no pre-strain,
// a production of 0.001 at I = 0.1.
const std::map<std::string, std::string> kSmallRun = {{"grains", "50"},
                                                     {"delta", "0.005"},
                                                     {"pre-strain", "0"},
                                                     {"production-strain", "0.001"},
                                                     {"inertial-number", "0.1"},
                                                     {"threads", "1"}};

std::string num(double x) { return exact_decimal(x); }
std::string above(double x) { return num(std::nextafter(x, std::numeric_limits<double>::infinity())); }
std::string below(double x) { return num(std::nextafter(x, -std::numeric_limits<double>::infinity())); }

// The small run's strain per time step, the lower end of the sampling intervals.
double small_run_strain_per_step() {
  Parameters p;
  p.inertial_number = 0.1;
  p.delta = 0.005;
  return p.shear_rate() * p.time_step();
}

std::vector<std::string> arguments(const Edge& e, const std::string& out) {
  std::map<std::string, std::string> all = kSmallRun;
  for (const auto& [k, v] : e.set) all[k] = v;
  std::vector<std::string> args = {"run", "--out", out};
  for (const auto& [k, v] : all) {
    args.push_back("--" + k);
    args.push_back(v);
  }
  return args;
}

class ParameterEdge : public ::testing::TestWithParam<Edge> {};

TEST_P(ParameterEdge, HasTheDocumentedResult) {
  const Edge& e = GetParam();
  TempDir root("granflow-edge");
  const fs::path work = root.path() / "work", capture = root.path() / "capture";
  fs::create_directories(work);
  fs::create_directories(capture);
  const std::string out = (work / "run").string();
  const std::vector<std::string> args = arguments(e, out);

  if (e.expect == Expect::kValidOnly) {
    // The same parsing and validation as `sim run`, without the run.
    std::vector<std::string> opts(args.begin() + 1, args.end());
    EXPECT_NO_THROW(validate(testing::parameters_like_cmd_run(opts)));
    return;
  }
  const testing::Snapshot before = snapshot(work);
  // Generous: runs with two threads crawl under sanitizers on a busy 2-core machine.
  const pid_t pid = testing::spawn_sim(args, work, capture, 900);
  const int w = testing::wait_status(pid);
  const std::string err = slurp(capture / "stderr");
  ASSERT_TRUE(WIFEXITED(w)) << "killed by signal " << WTERMSIG(w) << "\n" << err.substr(0, 3000);
  if (e.expect == Expect::kRefused) {
    EXPECT_EQ(WEXITSTATUS(w), kExitBadInput) << err;
    EXPECT_NE(err.find(e.needle), std::string::npos) << "stderr does not name '" << e.needle << "':\n" << err;
    EXPECT_EQ(snapshot(work), before) << "a refused run created or changed files";
  } else {
    EXPECT_EQ(WEXITSTATUS(w), kExitOk) << err.substr(0, 3000);
    EXPECT_EQ(err.find("error"), std::string::npos) << err.substr(0, 3000);
    const std::string status = slurp(fs::path(out) / "status.json");
    EXPECT_NE(status.find("\"finished\": true"), std::string::npos) << status;
  }
}

std::vector<Edge> edges() {
  const double step = small_run_strain_per_step();
  const std::string max_u64 = std::to_string(std::numeric_limits<std::uint64_t>::max());
  // Near I = 1, Delta = 0.1 or dt-factor = 0.2 a strain step exceeds the default sampling
  // interval: sample every 0.01.
  const std::map<std::string, std::string> coarse = {{"production-strain", "0.01"}, {"sample-strain", "0.01"},
                                                     {"frame-strain", "0.01"}};
  auto with = [](std::map<std::string, std::string> m, const std::string& k, const std::string& v) {
    m[k] = v;
    return m;
  };
  const auto R = Expect::kRuns, X = Expect::kRefused, V = Expect::kValidOnly;
  const std::string too_long = "time steps";  // the run-length limit's message
  return {
      // mu_p in [0, inf): the paper's 0 and 10 both run.
      {"MuP_0", {{"mu-p", "0"}}, R, ""},
      {"MuP_JustAbove0", {{"mu-p", above(0)}}, R, ""},
      {"MuP_JustBelow0", {{"mu-p", below(0)}}, X, "mu-p"},
      {"MuP_10", {{"mu-p", "10"}}, R, ""},
      {"MuP_Largest", {{"mu-p", num(std::numeric_limits<double>::max())}}, R, ""},
      {"MuP_Inf", {{"mu-p", "inf"}}, X, "mu-p"},
      // I in (0, 1); near 0 the run would be endless: refused by the run-length limit.
      {"I_0", {{"inertial-number", "0"}}, X, "inertial-number"},
      {"I_JustAbove0", {{"inertial-number", above(0)}}, X, too_long},
      {"I_1e-13", {{"inertial-number", "1e-13"}}, V, ""},
      {"I_JustBelow1", with(coarse, "inertial-number", below(1)), R, ""},
      {"I_1", with(coarse, "inertial-number", "1"), X, "inertial-number"},
      // Delta in (0, 0.1].
      {"Delta_0", {{"delta", "0"}}, X, "delta"},
      {"Delta_JustAbove0", {{"delta", above(0)}}, X, too_long},
      {"Delta_0.1", with(coarse, "delta", "0.1"), R, ""},
      {"Delta_JustBelow0.1", with(coarse, "delta", below(0.1)), R, ""},
      {"Delta_JustAbove0.1", with(coarse, "delta", above(0.1)), X, "delta"},
      // e in (0, 1].
      {"Restitution_0", {{"restitution", "0"}}, X, "restitution"},
      {"Restitution_JustAbove0", {{"restitution", above(0)}}, R, ""},
      {"Restitution_JustBelow1", {{"restitution", below(1)}}, R, ""},
      {"Restitution_1", {{"restitution", "1"}}, R, ""},
      {"Restitution_JustAbove1", {{"restitution", above(1)}}, X, "restitution"},
      // N in [50, 10^7].
      {"Grains_49", {{"grains", "49"}}, X, "grains"},
      {"Grains_50", {{"grains", "50"}}, R, ""},
      {"Grains_51", {{"grains", "51"}}, R, ""},
      {"Grains_9999999", {{"grains", "9999999"}}, V, ""},
      {"Grains_10000000", {{"grains", "10000000"}}, V, ""},
      {"Grains_10000001", {{"grains", "10000001"}}, X, "grains"},
      // seed in [0, 2^64 - 1].
      {"Seed_0", {{"seed", "0"}}, R, ""},
      {"Seed_Largest", {{"seed", max_u64}}, R, ""},
      {"Seed_Negative", {{"seed", "-1"}}, X, "seed"},
      {"Seed_2To64", {{"seed", "18446744073709551616"}}, X, "seed"},
      // pre-strain in [0, inf) or auto.
      {"PreStrain_0", {{"pre-strain", "0"}}, R, ""},
      {"PreStrain_JustAbove0", {{"pre-strain", above(0)}}, R, ""},
      {"PreStrain_JustBelow0", {{"pre-strain", below(0)}}, X, "pre-strain"},
      {"PreStrain_Auto", {{"pre-strain", "auto"}}, R, ""},
      {"PreStrain_1e300", {{"pre-strain", "1e300"}}, X, too_long},
      {"PreStrain_Inf", {{"pre-strain", "inf"}}, X, "pre-strain"},
      // production-strain in (0, inf), and at least one sampling interval of at least one step.
      {"ProductionStrain_0", {{"production-strain", "0"}}, X, "production-strain"},
      {"ProductionStrain_JustAbove0", {{"production-strain", above(0)}}, X, "sample-strain"},
      {"ProductionStrain_OneStep",
       {{"production-strain", num(step)}, {"sample-strain", num(step)}, {"frame-strain", num(step)}}, R, ""},
      {"ProductionStrain_1e300", {{"production-strain", "1e300"}}, X, too_long},
      {"ProductionStrain_Inf", {{"production-strain", "inf"}}, X, "production-strain"},
      // sample-strain in [one step, production-strain].
      {"SampleStrain_0", {{"sample-strain", "0"}}, X, "sample-strain"},
      {"SampleStrain_JustBelowOneStep", {{"sample-strain", below(step)}}, X, "at least one time step"},
      {"SampleStrain_OneStep", {{"sample-strain", num(step)}}, R, ""},
      {"SampleStrain_Production", {{"sample-strain", "0.001"}}, R, ""},
      {"SampleStrain_JustAboveProduction", {{"sample-strain", above(0.001)}}, X, "sample-strain"},
      // frame-strain in [one step, production-strain] or auto.
      {"FrameStrain_0", {{"frame-strain", "0"}}, X, "frame-strain"},
      {"FrameStrain_JustBelowOneStep", {{"frame-strain", below(step)}}, X, "at least one time step"},
      {"FrameStrain_OneStep", {{"frame-strain", num(step)}}, R, ""},
      {"FrameStrain_Production", {{"frame-strain", "0.001"}}, R, ""},
      {"FrameStrain_JustAboveProduction", {{"frame-strain", above(0.001)}}, X, "frame-strain"},
      {"FrameStrain_Auto", {{"frame-strain", "auto"}}, R, ""},
      // checkpoint-every-minutes in (0, inf).
      {"CheckpointEvery_0", {{"checkpoint-every-minutes", "0"}}, X, "checkpoint-every-minutes"},
      {"CheckpointEvery_JustAbove0", {{"checkpoint-every-minutes", above(0)}}, R, ""},
      {"CheckpointEvery_1e300", {{"checkpoint-every-minutes", "1e300"}}, R, ""},
      {"CheckpointEvery_Inf", {{"checkpoint-every-minutes", "inf"}}, X, "checkpoint-every-minutes"},
      // dt-factor in (0, 0.2]; near 0 the run would be endless.
      {"DtFactor_0", {{"dt-factor", "0"}}, X, "dt-factor"},
      {"DtFactor_JustAbove0", {{"dt-factor", above(0)}}, X, too_long},
      {"DtFactor_JustBelow0.2", with(coarse, "dt-factor", below(0.2)), R, ""},
      {"DtFactor_0.2", with(coarse, "dt-factor", "0.2"), R, ""},
      {"DtFactor_JustAbove0.2", with(coarse, "dt-factor", above(0.2)), X, "dt-factor"},
      // wall-mass-ratio in [1, 10^4].
      {"WallMass_JustBelow1", {{"wall-mass-ratio", below(1)}}, X, "wall-mass-ratio"},
      {"WallMass_1", {{"wall-mass-ratio", "1"}}, R, ""},
      {"WallMass_JustAbove1", {{"wall-mass-ratio", above(1)}}, R, ""},
      {"WallMass_JustBelow1e4", {{"wall-mass-ratio", below(1e4)}}, R, ""},
      {"WallMass_1e4", {{"wall-mass-ratio", "10000"}}, R, ""},
      {"WallMass_JustAbove1e4", {{"wall-mass-ratio", above(1e4)}}, X, "wall-mass-ratio"},
      // wall-damping in [0, min(10, M/m / dt-factor)].
      {"WallDamping_JustBelow0", {{"wall-damping", below(0)}}, X, "wall-damping"},
      {"WallDamping_0", {{"wall-damping", "0"}}, R, ""},
      {"WallDamping_JustAbove0", {{"wall-damping", above(0)}}, R, ""},
      {"WallDamping_10", {{"wall-damping", "10"}}, R, ""},
      {"WallDamping_JustAbove10", {{"wall-damping", above(10)}}, X, "wall-damping"},
      {"WallDamping_StabilityLimit", with(with(with(coarse, "wall-damping", "5"), "wall-mass-ratio", "1"), "dt-factor", "0.2"),
       R, ""},
      {"WallDamping_JustAboveStabilityLimit",
       with(with(with(coarse, "wall-damping", above(5)), "wall-mass-ratio", "1"), "dt-factor", "0.2"), X, "= [0, 5]"},
      // skin in (0, 2].
      {"Skin_0", {{"skin", "0"}}, X, "skin"},
      {"Skin_JustAbove0", {{"skin", above(0)}}, R, ""},
      {"Skin_2", {{"skin", "2"}}, R, ""},
      {"Skin_JustAbove2", {{"skin", above(2)}}, X, "skin"},
      // threads in [0, 1024] (1024 threads on this 2-core machine: valid, but too slow to run here).
      {"Threads_Negative", {{"threads", "-1"}}, X, "threads"},
      {"Threads_0", {{"threads", "0"}}, R, ""},
      {"Threads_2", {{"threads", "2"}}, R, ""},
      {"Threads_1024", {{"threads", "1024"}}, V, ""},
      {"Threads_1025", {{"threads", "1025"}}, X, "threads"},
      // compress-trajectory in {0, 1}.
      {"Compress_Negative", {{"compress-trajectory", "-1"}}, X, "compress-trajectory"},
      {"Compress_0", {{"compress-trajectory", "0"}}, R, ""},
      {"Compress_1", {{"compress-trajectory", "1"}}, R, ""},
      {"Compress_2", {{"compress-trajectory", "2"}}, X, "compress-trajectory"},
  };
}

std::string edge_name(const ::testing::TestParamInfo<Edge>& info) {
  std::string s = info.param.label;
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

INSTANTIATE_TEST_SUITE_P(Parameters, ParameterEdge, ::testing::ValuesIn(edges()), edge_name);

// Where one time step is more strain than the default intervals (I = 0.1, Delta = 1e-2: 5.4e-4
// against 5e-4), the defaults become one step; given values shorter than a step are refused.
TEST(SamplingIntervals, DefaultsAreAtLeastOneStep) {
  const Parameters p = testing::parameters_like_cmd_run({"--inertial-number", "0.1", "--delta", "1e-2"});
  const double step = p.shear_rate() * p.time_step();
  ASSERT_GT(step, 5e-4);
  EXPECT_EQ(p.sample_strain, step);
  EXPECT_EQ(p.resolved_frame_strain(), step);
  EXPECT_FALSE(p.frame_strain.has_value()) << "auto stays auto in run.ini";
  // run.ini records the interval so chosen, and reads back to it (a resume's hash agrees).
  TempDir dir("granflow-intervals");
  { std::ofstream(dir.path() / "run.ini") << to_ini(p); }
  const Parameters again = read_parameter_file(dir.path() / "run.ini");
  EXPECT_EQ(again.sample_strain, step);
  EXPECT_EQ(parameter_hash(again), parameter_hash(p));
  for (const char* key : {"--sample-strain", "--frame-strain"})
    EXPECT_THROW(testing::parameters_like_cmd_run({"--inertial-number", "0.1", "--delta", "1e-2", key, "5e-4"}),
                 InputError)
        << key;
  // Where a step is less, the defaults are DESIGN.md's.
  const Parameters paper = testing::parameters_like_cmd_run({});
  EXPECT_EQ(paper.sample_strain, 5e-4);
  EXPECT_EQ(paper.resolved_frame_strain(), std::min(5e-4, paper.inertial_number / 10));
}

}  // namespace
}  // namespace granflow
