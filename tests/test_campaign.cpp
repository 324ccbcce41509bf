// `sim campaign`: grid expansion, log ranges, bad campaign files, the cost estimate, and a local
// campaign run end to end (killed, re-run: finished runs skipped, interrupted ones resumed).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "campaign.hpp"
#include "error.hpp"
#include "file_support.hpp"
#include "parameter_options.hpp"
#include "parameters.hpp"
#include "sim_process.hpp"
#include "trajectory_store.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace granflow;
using namespace granflow::campaign;

namespace {

using granflow::testing::slurp;
using granflow::testing::TempDir;

void write(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
}

// Starts the sim executable in `cwd` with stdout/stderr into files of `capture`; returns the pid.
pid_t spawn_sim(const std::vector<std::string>& args, const fs::path& cwd, const fs::path& capture) {
  return granflow::testing::spawn_sim(args, cwd, capture, 300);
}

struct Result {
  int status = -1;  // exit status, or 128 + signal
  std::string out, err;
};

Result wait_sim(pid_t pid, const fs::path& capture) {
  const int w = granflow::testing::wait_status(pid);
  Result r;
  r.status = WIFEXITED(w) ? WEXITSTATUS(w) : 128 + WTERMSIG(w);
  r.out = slurp(capture / "stdout");
  r.err = slurp(capture / "stderr");
  return r;
}

Result run_sim(const std::vector<std::string>& args, const fs::path& cwd, const fs::path& capture) {
  return wait_sim(spawn_sim(args, cwd, capture), capture);
}

// Every path below `root` (relative), for "nothing was created or changed" checks.
std::map<std::string, std::string> listing(const fs::path& root) {
  std::map<std::string, std::string> m;
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it)
    m[fs::relative(it->path(), root).string()] = it->is_regular_file() ? slurp(it->path()) : "<dir>";
  return m;
}

class CampaignFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directory(work());
    fs::create_directory(capture());
  }
  fs::path work() const { return tmp_.path() / "work"; }
  fs::path capture() const { return tmp_.path() / "capture"; }
  fs::path file(const std::string& text, const std::string& name = "c.ini") const {
    write(work() / name, text);
    return work() / name;
  }

 private:
  TempDir tmp_;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Values and grids

TEST(CampaignValues, ListsPowersAndRanges) {
  EXPECT_EQ(parse_values("0, 0.002, 0.02", "k"), (std::vector<double>{0, 0.002, 0.02}));
  EXPECT_EQ(parse_values("10^-3.8", "k"), (std::vector<double>{1.5848931924611134e-4}));  // the README's Delta
  EXPECT_EQ(parse_values("range(1, 3, 1)", "k"), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(parse_values("5, range(1, 2, 1)", "k"), (std::vector<double>{5, 1, 2}));
}

TEST(CampaignValues, LogRangeIsInclusiveAndExactOnTheDecades) {
  // The paper's I: 10^-4.1 to 10^-1.3 in steps of 0.2 decades = 15 values.
  const auto v = parse_values("logrange(-4.1, -1.3, 0.2)", "k");
  ASSERT_EQ(v.size(), 15u);
  for (std::size_t k = 0; k < v.size(); ++k) {
    const double exponent = std::round((-4.1 + 0.2 * k) * 10) / 10;
    EXPECT_NEAR(v[k], std::pow(10.0, exponent), 1e-15 * v[k]) << k;
    if (k > 0) {
      EXPECT_NEAR(v[k] / v[k - 1], std::pow(10.0, 0.2), 1e-14);
    }
  }
  // Each value is the double nearest the true power of ten (decimals to 24 digits, read by strtod):
  // no drift to 10^-3.4999999999999996, no ulp error of std::pow.
  EXPECT_EQ(v[0], std::strtod("7.94328234724281502065918e-5", nullptr));
  EXPECT_EQ(v[3], std::strtod("3.16227766016837933199889e-4", nullptr));
  EXPECT_EQ(v.back(), std::strtod("5.01187233627272285115e-2", nullptr));
  EXPECT_EQ(parse_values("10^-3.8", "k")[0], std::strtod("1.58489319246111348520e-4", nullptr));
  EXPECT_EQ(parse_values("logrange(-3, -3, 0.5)", "k"), (std::vector<double>{1e-3}));
  EXPECT_EQ(parse_values("logrange(-3, -1, 1)", "k"), (std::vector<double>{1e-3, 1e-2, 1e-1}));
}

TEST(CampaignValues, MalformedValuesNameTheKey) {
  for (const char* bad : {"abc", "logrange(-3, -1)", "logrange(-1, -3, 0.2)", "logrange(-3, -1, 0)", "0.1, 0.1",
                          "0.1,,0.2", "range(1, 2, 1", "logarithm(1,2,3)", "1e400"}) {
    try {
      parse_values(bad, "[grid] mu-p");
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("[grid] mu-p"), std::string::npos) << e.what();
    }
  }
}

TEST_F(CampaignFiles, GridExpandsAsAProductWithSharedParameters) {
  const fs::path f = file(R"(# a comment
[campaign]
name = g
out = somewhere
[grid]
mu-p = 0.1, 2        ; inline comment
inertial-number = logrange(-3, -2, 0.5)
seed = 1, 2
grains = 400
[run]
production-strain = 0.5
pre-strain = 0.25
)");
  const Campaign c = load_campaign(f);
  EXPECT_EQ(c.name, "g");
  EXPECT_EQ(c.out, fs::path("somewhere"));
  EXPECT_EQ(c.axes, (std::vector<std::string>{"mu-p", "inertial-number", "seed"}));
  ASSERT_EQ(c.points.size(), 2u * 3u * 2u);
  // The first key varies slowest; names hold only the axes that vary.
  EXPECT_EQ(c.points[0].name, "mu0.1_I0.001_s1");
  EXPECT_EQ(c.points[1].name, "mu0.1_I0.001_s2");
  EXPECT_EQ(c.points[2].name, "mu0.1_I0.003162_s1");
  EXPECT_EQ(c.points[11].name, "mu2_I0.01_s2");
  for (const auto& p : c.points) {
    EXPECT_EQ(p.params.grains, 400);
    EXPECT_EQ(p.params.production_strain, 0.5);
    EXPECT_EQ(p.params.pre_strain.value(), 0.25);
    EXPECT_EQ(p.params.delta, Parameters{}.delta);  // not given: the default
  }
  EXPECT_EQ(c.points[5].params.mu_p, 0.1);
  EXPECT_EQ(c.points[5].params.inertial_number, 1e-2);
  EXPECT_EQ(c.points[6].params.mu_p, 2.0);
  EXPECT_EQ(c.points[6].params.seed, 1u);
  // --out wins over [campaign] out; without either the folder is campaigns/NAME.
  EXPECT_EQ(load_campaign(f, fs::path("x")).out, fs::path("x"));
  const Campaign single = load_campaign(file("[grid]\nmu-p = 0.3\n", "single.ini"));
  ASSERT_EQ(single.points.size(), 1u);
  EXPECT_EQ(single.points[0].name, "run");
  EXPECT_EQ(single.out, fs::path("campaigns") / "single");
}

TEST_F(CampaignFiles, ThePresetsExpand) {
  const fs::path dir = fs::path(GRANFLOW_CAMPAIGN_PRESETS);
  const Campaign paper = load_campaign(dir / "paper.ini");
  EXPECT_EQ(paper.points.size(), 9u * 15u);
  for (const auto& p : paper.points) {
    EXPECT_EQ(p.params.grains, 3700);
    EXPECT_EQ(p.params.delta, 1.5848931924611134e-4);
  }
  EXPECT_EQ(paper.points.front().params.inertial_number, std::strtod("7.94328234724281502065918e-5", nullptr));
  EXPECT_EQ(paper.points.back().params.mu_p, 10.0);
  EXPECT_GE(load_campaign(dir / "quick.ini").points.size(), 3u);
  EXPECT_EQ(load_campaign(dir / "smoke.ini").points.size(), 3u);
}

// ---------------------------------------------------------------------------------------------
// Cost

TEST(CampaignCost, ShearStepsFollowTheProtocol) {
  // The README's run: mu_p = 0.3, I = 1e-2, Delta = 10^-3.8, N = 1000: pre-strain 117 606 steps and
  // production 44 400.
  Parameters p;
  p.grains = 1000;
  const Cost c = estimate_cost(p);
  EXPECT_EQ(c.shear_steps, 117606 + 44400);
  EXPECT_EQ(c.particles, 1000 + 2 * 32);
  EXPECT_DOUBLE_EQ(c.particle_steps(), static_cast<double>(c.particles) * static_cast<double>(c.steps()));
  // About 1481/I steps per unit strain at dt = 0.06 and the paper's Delta.
  p.inertial_number = 1e-3;
  const double strain = std::max(0.2, 1e-3 / std::sqrt(p.delta)) + 0.3;
  EXPECT_NEAR(static_cast<double>(estimate_cost(p).shear_steps), strain * 1481 / 1e-3, 1e-3 * strain * 1481 / 1e-3);
}

TEST(CampaignCost, CompactionIsRoughlyRightFromDelta1e2To1e5) {
  // Compaction steps of runs at mu_p = 0.3, seed 3 (session 21; docs/PHYSICS.md, "Protocol"): within
  // a third of the estimate, which is fitted to their means over mu_p = 0, 0.3 and 1.
  struct Measured {
    int grains;
    double delta;
    double steps;
  };
  for (const Measured m : {Measured{1000, 1.5848931924611134e-4, 56259}, Measured{1000, 1e-2, 14174},
                           Measured{200, 1e-5, 530505}, Measured{200, 1e-3, 15327}, Measured{3700, 1e-2, 25364},
                           Measured{3700, 1e-3, 44802}, Measured{3700, 1.5848931924611134e-4, 76986}}) {
    Parameters p;
    p.grains = m.grains;
    p.delta = m.delta;
    const double ratio = static_cast<double>(estimate_cost(p).compaction_steps) / m.steps;
    EXPECT_GT(ratio, 0.75) << m.grains << " grains, Delta " << m.delta;
    EXPECT_LT(ratio, 1.0 / 0.75) << m.grains << " grains, Delta " << m.delta;
  }
}

TEST(CampaignCost, FramesAndTheirBytes) {
  Parameters p;  // the README's run: 44 400 production steps, a frame every 74
  p.grains = 1000;
  const Cost c = estimate_cost(p);
  EXPECT_EQ(c.frames, 600);
  // x, y, vx, vy, w, 2 images; step, time, strain, walls: 48088 bytes a frame, in chunk rows of
  // 256 frames, the third allocated whole; then 600 samples of the observables (~0.5 kB each).
  EXPECT_GE(c.trajectory_bytes, 768.0 * (48 * 1000 + 88));
  EXPECT_LE(c.trajectory_bytes, 768.0 * (48 * 1000 + 88) + 600 * 1000.0);
  EXPECT_EQ(c.stored_bytes(true), 0.5 * c.trajectory_bytes);
  EXPECT_EQ(format_bytes(0), "0 B");
  EXPECT_EQ(format_bytes(999), "999 B");
  EXPECT_EQ(format_bytes(1000), "1.0 kB");
  EXPECT_EQ(format_bytes(c.trajectory_bytes), "37 MB");
  EXPECT_EQ(format_bytes(1.78e14), "178 TB");
}

TEST(CampaignCost, WarningsForARunThatWillNotFitOrNotEnd) {
  Parameters p;
  p.grains = 1000;
  const Cost c = estimate_cost(p);
  EXPECT_TRUE(cost_warnings(c, 1e12, false).empty());
  const auto full = cost_warnings(c, 1e6, false);
  ASSERT_EQ(full.size(), 1u);
  EXPECT_NE(full[0].find("37 MB"), std::string::npos) << full[0];
  EXPECT_NE(full[0].find("1.0 MB free"), std::string::npos) << full[0];
  EXPECT_EQ(cost_warnings(c, 0.6 * c.trajectory_bytes, true).size(), 0u);  // compressed, it fits
  p.inertial_number = 1e-8;  // ~7e10 steps of shear, 8e13 particle-steps
  const auto slow = cost_warnings(estimate_cost(p), 1e30, false);
  ASSERT_EQ(slow.size(), 1u);
  EXPECT_NE(slow[0].find("days on 1 thread at 20 ns"), std::string::npos) << slow[0];
  EXPECT_TRUE(cost_warnings(estimate_cost(p), 1e30, false, 16).empty());  // ~1.2 days on 16
}

TEST(CampaignCost, ScheduleRunsLongestFirst) {
  EXPECT_EQ(schedule_seconds({2, 3, 2, 3, 2}, 2), 7.0);
  EXPECT_EQ(schedule_seconds({2, 3, 2, 3, 2}, 1), 12.0);
  EXPECT_EQ(schedule_seconds({5, 1}, 8), 5.0);
  EXPECT_EQ(schedule_seconds({}, 2), 0.0);
}

// A file saved with a UTF-8 byte-order mark (as some Windows editors do) reads as without it.
TEST_F(CampaignFiles, AByteOrderMarkIsNotPartOfTheFirstLine) {
  const Campaign c = load_campaign(file("\xEF\xBB\xBF# saved by an editor that marks UTF-8\n[grid]\nmu-p = 0.1, 0.5\n"));
  EXPECT_EQ(c.points.size(), 2u);
}

TEST_F(CampaignFiles, DryRunPrintsTheCostAndWritesNothing) {
  const fs::path f = file("[grid]\nmu-p = 0.1, 0.5\ngrains = 1000\ninertial-number = 1e-2\n");
  const auto before = listing(work());
  const Result r = run_sim({"campaign", f.string(), "--dry-run", "--jobs", "2", "--ns-per-particle-step", "100"}, work(),
                           capture());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(listing(work()), before);
  Parameters p;
  p.grains = 1000;
  const Cost c = estimate_cost(p);
  EXPECT_NE(r.out.find("2 runs"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("mu0.1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(std::to_string(c.shear_steps)), std::string::npos) << r.out;
  char total[64];
  std::snprintf(total, sizeof total, "%.4g particle-steps", 2 * c.particle_steps());
  EXPECT_NE(r.out.find(total), std::string::npos) << r.out;
  char hours[64];  // two equal runs on two jobs: the wall time of one
  std::snprintf(hours, sizeof hours, "about %.3g h", c.particle_steps() * 100e-9 / 3600);
  EXPECT_NE(r.out.find(hours), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("nothing written"), std::string::npos);
  // More jobs than cores: the estimate, which counts each job at its own speed, says it is short.
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (cores >= 2) {  // (--jobs 2 above)
    EXPECT_EQ(r.out.find("WARNING"), std::string::npos) << r.out;
  }
  const Result crowded = run_sim({"campaign", f.string(), "--dry-run", "--jobs", std::to_string(cores + 1),
                                  "--threads-per-run", "1", "--ns-per-particle-step", "100"},
                                 work(), capture());
  EXPECT_EQ(crowded.status, 0) << crowded.err;
  EXPECT_NE(crowded.out.find(fmt::format("WARNING: --jobs {} x 1 thread(s) per run is {} threads on the {} cores here: the "
                                         "runs share cores and take longer; --jobs {} would not",
                                         cores + 1, cores + 1, cores, cores)),
            std::string::npos)
      << crowded.out;
  // Threads per run beyond the cores: the advice is one job of as many threads as cores.
  const Result wide = run_sim({"campaign", f.string(), "--dry-run", "--jobs", "1", "--threads-per-run",
                               std::to_string(cores + 1), "--ns-per-particle-step", "100"},
                              work(), capture());
  EXPECT_EQ(wide.status, 0) << wide.err;
  EXPECT_NE(wide.out.find(fmt::format("--jobs 1 --threads-per-run {} would not", cores)), std::string::npos) << wide.out;
  // The status of a campaign not started yet, also as JSON for scripts; nothing written either.
  const Result st = run_sim({"campaign", f.string(), "--status", "--json"}, work(), capture());
  ASSERT_EQ(st.status, 0) << st.err;
  const json j = json::parse(st.out);
  EXPECT_EQ(j["started"], false);
  EXPECT_EQ(j["runs"], 2);
  EXPECT_EQ(j["pending"], 2);
  EXPECT_EQ(j["finished"], false);
  EXPECT_EQ(listing(work()), before);
}

// ---------------------------------------------------------------------------------------------
// Bad campaign files: exit 2, a message naming the key, nothing created.

TEST_F(CampaignFiles, BadFilesAreRejectedNamingTheKeyAndCreateNothing) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {"[grid]\nmu_p = 0.3\n", {"line 2", "mu_p", "unknown grid key, did you mean 'mu-p'?"}},
      {"[run]\nproduction_strain = 1\n", {"line 2", "unknown parameter, did you mean 'production-strain'?"}},
      {"[grid]\ninertial-number = 2\n", {"inertial-number", "valid range"}},
      {"[grid]\ninertial-number = logrange(-3, -1)\n", {"line 2", "inertial-number", "3 numbers"}},
      {"[grid]\nmu-p = 0.1, zero\n", {"line 2", "mu-p", "'zero' is not a number"}},
      {"[grid]\ngrains = 100.5\n", {"grains", "whole number"}},
      {"[grid]\nmu-p = 1\nmu-p = 2\n", {"line 3", "mu-p", "twice"}},
      {"[grids]\nmu-p = 1\n", {"line 1", "[grids]"}},
      {"mu-p = 1\n", {"line 1", "mu-p", "before any section"}},
      {"[run]\nfriction = 1\n", {"line 2", "friction", "unknown parameter"}},
      {"[run]\nmu-p = 1\n", {"line 2", "mu-p", "[grid]"}},
      {"[run]\nthreads = 2\n", {"threads"}},
      {"[run]\npre-strain = lots\n", {"line 2", "pre-strain", "not a valid number"}},
      {"[campaign]\ncolour = red\n", {"colour"}},
      {"[campaign]\nname = a/b\n", {"name"}},
      {"[grid]\nmu-p\n", {"line 2", "key = value"}},
  };
  for (const auto& [text, needles] : cases) {
    const fs::path f = file(text);
    const auto before = listing(work());
    for (const char* mode : {"--dry-run", "--slurm", ""}) {
      std::vector<std::string> args{"campaign", f.string(), "--ns-per-particle-step", "50", "--out", "camp"};
      if (*mode) args.push_back(mode);
      const Result r = run_sim(args, work(), capture());
      EXPECT_EQ(r.status, 2) << text << mode << r.err;
      for (const auto& n : needles) EXPECT_NE(r.err.find(n), std::string::npos) << text << ": " << r.err;
      EXPECT_EQ(listing(work()), before) << text << mode;
    }
  }
  const Result missing = run_sim({"campaign", "nope.ini"}, work(), capture());
  EXPECT_EQ(missing.status, 2);
  EXPECT_NE(missing.err.find("nope.ini"), std::string::npos);
  const Result jobs = run_sim({"campaign", file("[grid]\nmu-p=1\n").string(), "--jobs", "0"}, work(), capture());
  EXPECT_EQ(jobs.status, 2);
  EXPECT_NE(jobs.err.find("--jobs"), std::string::npos);
}

TEST_F(CampaignFiles, AFolderThatIsNotThisCampaignsIsRefusedUntouched) {
  fs::create_directories(work() / "camp");
  write(work() / "camp" / "data.txt", "precious");
  const fs::path f = file("[grid]\nmu-p = 0.1, 0.5\n");
  const auto before = listing(work());
  Result r = run_sim({"campaign", f.string(), "--out", "camp", "--ns-per-particle-step", "50"}, work(), capture());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not a campaign folder"), std::string::npos) << r.err;
  EXPECT_EQ(listing(work()), before);
  // The dry run refuses it as the run would.
  r = run_sim({"campaign", f.string(), "--out", "camp", "--dry-run", "--ns-per-particle-step", "50"}, work(), capture());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not a campaign folder"), std::string::npos) << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(listing(work()), before);
  // A campaign folder made from another grid.
  r = run_sim({"campaign", f.string(), "--out", "camp2", "--slurm"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path g = file("[grid]\nmu-p = 0.1, 0.6\n", "other.ini");
  const auto made = listing(work());
  r = run_sim({"campaign", g.string(), "--out", "camp2", "--ns-per-particle-step", "50"}, work(), capture());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("different"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("only there: mu0.5; only in the file: mu0.6"), std::string::npos) << r.err;
  EXPECT_EQ(listing(work()), made);
  // A campaign.json that is valid JSON and still damaged: exit 2 naming it and what is wrong.
  const std::string marker = slurp(work() / "camp2" / "campaign.json");
  for (const auto& [text, why] : std::vector<std::pair<std::string, std::string>>{
           {R"({"format": "granflow-campaign", "runs": 5})", "\"runs\" is not a list"},
           {R"({"format": "granflow-campaign", "runs": [{"name": 3}]})", "has no name"},
           {R"({"format": "granflow-campaign", "runs": [{"name": "../x"}]})", "'../x', which is not a directory name"},
           {R"({"format": "granflow-campaign", "runs": [], "name": 1})", "\"name\" is not a string"},
           {R"({"format": "granflow-campaign", "runs": [], "jobs": "2"})", "\"jobs\" is not an integer"},
           {R"({"format": 7, "runs": []})", "not a granflow campaign folder"}}) {
    write(work() / "camp2" / "campaign.json", text);
    const auto damaged = listing(work());
    for (const std::vector<std::string>& args :
         {std::vector<std::string>{"status", "camp2", "--json"},
          std::vector<std::string>{"campaign", f.string(), "--out", "camp2", "--status"}}) {
      r = run_sim(args, work(), capture());
      EXPECT_EQ(r.status, 2) << text << r.err;
      EXPECT_NE(r.err.find(why), std::string::npos) << text << r.err;
      EXPECT_EQ(r.out, "") << text;
    }
    EXPECT_EQ(listing(work()), damaged);
  }
  write(work() / "camp2" / "campaign.json", marker);
}

// ---------------------------------------------------------------------------------------------
// SLURM script

TEST_F(CampaignFiles, SlurmWritesAJobArrayScript) {
  const fs::path f = file("[campaign]\nname = arr\n[grid]\nmu-p = 0.1, 0.5, 2\n");
  const Result r = run_sim({"campaign", f.string(), "--slurm", "--partition", "long", "--time", "2-00:00:00", "--account",
                            "phys", "--cpus-per-task", "4", "--sbatch=--qos=low"},
                           work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path dir = work() / "campaigns" / "arr";
  const std::string s = slurp(dir / "slurm.sh");
  for (const char* needle : {"#SBATCH --array=0-2\n", "#SBATCH --requeue\n", "#SBATCH --signal=B:USR1@120\n",
                             "#SBATCH --partition=long\n", "#SBATCH --time=2-00:00:00\n", "#SBATCH --account=phys\n",
                             "#SBATCH --cpus-per-task=4\n", "#SBATCH --qos=low\n", "RUNS=('mu0.1' 'mu0.5' 'mu2')",
                             "trap on_usr1 USR1", "trap on_term TERM", "resume \"$DIR\"", "scontrol requeue"})
    EXPECT_NE(s.find(needle), std::string::npos) << needle;
  EXPECT_EQ(std::system(("bash -n '" + (dir / "slurm.sh").string() + "'").c_str()), 0);
  EXPECT_TRUE(is_campaign_dir(dir));
  for (const char* run : {"mu0.1", "mu0.5", "mu2"}) EXPECT_TRUE(fs::exists(dir / "configs" / (std::string(run) + ".ini")));
  // Its configs are run.ini files: sim run --config takes them.
  const Parameters back = read_parameter_file(dir / "configs" / "mu2.ini");
  EXPECT_EQ(back.mu_p, 2.0);
  // Status of a campaign that has not run yet: all pending.
  const Result st = run_sim({"status", dir.string(), "--json"}, work(), capture());
  ASSERT_EQ(st.status, 0) << st.err;
  const json j = json::parse(st.out);
  EXPECT_EQ(j["runs"], 3);
  EXPECT_EQ(j["pending"], 3);
  EXPECT_EQ(j["finished"], false);
  // A partition or a time limit SLURM would not take is bad input, and changes nothing; nor does a
  // campaign folder inside a run's directory (it was written there: every task would fail).
  fs::create_directories(work() / "victim" / "checkpoints");
  std::ofstream(work() / "victim" / "run.ini") << to_ini(Parameters{});
  const auto before = listing(work());
  for (const bool slurm : {true, false}) {
    std::vector<std::string> args{"campaign", f.string(), "--out", "victim/segments/camp"};
    if (slurm) args.push_back("--slurm");
    const Result inside = run_sim(args, work(), capture());
    EXPECT_EQ(inside.status, 2) << inside.err;
    EXPECT_NE(inside.err.find("the campaign folder 'victim/segments/camp' is inside the run directory"),
              std::string::npos)
        << inside.err;
  }
  const Result bad = run_sim({"campaign", f.string(), "--slurm", "--partition", "a b"}, work(), capture());
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("--partition"), std::string::npos) << bad.err;
  // A limit that leaves a task a few minutes (USR1 comes 120 s before it): written, with a warning.
  const Result short_limit = run_sim({"campaign", f.string(), "--slurm", "--time", "5", "--out", "short"}, work(), capture());
  EXPECT_EQ(short_limit.status, 0) << short_limit.err;
  EXPECT_NE(short_limit.err.find("--time 5 is under 10 minutes: the time-limit warning comes 120 s before the end, so "
                                 "each task would run 180 s"),
            std::string::npos)
      << short_limit.err;
  EXPECT_NE(slurp(work() / "short" / "slurm.sh").find("#SBATCH --time=5\n"), std::string::npos);
  EXPECT_EQ(r.err.find("under 10 minutes"), std::string::npos) << r.err;
  fs::remove_all(work() / "short");
  // None (SLURM's 0), and at most two tasks at once: no warning.
  const Result none = run_sim({"campaign", f.string(), "--slurm", "--time", "0", "--max-running", "2", "--out", "none"},
                              work(), capture());
  EXPECT_EQ(none.status, 0) << none.err;
  EXPECT_EQ(none.err.find("warning"), std::string::npos) << none.err;
  EXPECT_NE(slurp(work() / "none" / "slurm.sh").find("#SBATCH --array=0-2%2\n"), std::string::npos);
  fs::remove_all(work() / "none");
  for (const char* zero : {"0-0", "00:00", "0-00:00:00"}) {  // (all SLURM's zero)
    const Result z = run_sim({"campaign", f.string(), "--slurm", "--time", zero, "--out", "none"}, work(), capture());
    EXPECT_EQ(z.status, 0) << zero << "\n" << z.err;
    EXPECT_EQ(z.err.find("warning"), std::string::npos) << z.err;
    fs::remove_all(work() / "none");
  }
  // SLURM counts whole minutes: 2:01 is 3 minutes, 60 s before the warning.
  const Result odd = run_sim({"campaign", f.string(), "--slurm", "--time", "2:01", "--out", "odd"}, work(), capture());
  EXPECT_EQ(odd.status, 0) << odd.err;
  EXPECT_NE(odd.err.find("each task would run 60 s"), std::string::npos) << odd.err;
  fs::remove_all(work() / "odd");
  // A limit that leaves no step before the warning: the tasks would requeue themselves for ever.
  const Result no_time = run_sim({"campaign", f.string(), "--slurm", "--time", "2", "--out", "short"}, work(), capture());
  EXPECT_EQ(no_time.status, 2) << no_time.err;
  EXPECT_NE(no_time.err.find("--time 2 ends a task no later than the time-limit warning"), std::string::npos)
      << no_time.err;
  // The script's own directives are not overridden by --sbatch (sbatch takes the last line).
  for (const auto& [option, needle] : std::vector<std::pair<std::string, std::string>>{
           {"--sbatch=--signal=USR2@10", "would override the script's own --signal, which its checkpoint"},
           {"--sbatch=--no-requeue", "would override the script's own --requeue"},
           {"--sbatch=--array=0-2%1", "give --max-running for its %N"},
           {"--sbatch=--time=1:00:00", "give --time"},
           {"--sbatch=--signal B:USR1@5", "as --name=value without blanks"},  // (sbatch splits at blanks)
           {"--sbatch=--qos=x --signal=USR2@10", "as --name=value without blanks"},
           {"--sbatch=--sig=USR1@5", "would override the script's own --signal"},  // (and takes prefixes)
           {"--sbatch=--no-req", "would override the script's own --requeue"},
           {"--sbatch=--job-name=x", "would override the script's own --job-name: give name = ... under [campaign]"},
           {"--sbatch=--error=x.err", "would send sim's messages (its errors, its interruptions) away from the task's log"},
           {"--out=sp ace", "has a blank, a quote, a % or another character that an #SBATCH --output line cannot hold"},
           {"--out=p%j", "has a blank, a quote, a % or another character"}}) {
    std::vector<std::string> args{"campaign", f.string(), "--slurm", option};
    if (option.rfind("--out=", 0) != 0) args.insert(args.end(), {"--out", "over"});
    const Result o = run_sim(args, work(), capture());
    EXPECT_EQ(o.status, 2) << option << "\n" << o.err;
    EXPECT_NE(o.err.find(needle), std::string::npos) << o.err;
  }
  for (const char* time : {"garbage", "1:2:3:4", "2-", "-5", "12h"}) {
    const Result t = run_sim({"campaign", f.string(), "--slurm", "--time", time}, work(), capture());
    EXPECT_EQ(t.status, 2) << time;
    EXPECT_NE(t.err.find("is not a SLURM time limit"), std::string::npos) << t.err;
  }
  EXPECT_EQ(listing(work()), before);
}

// The batch script's start of a run that never reached its first checkpoint, driven by hand
// (scripts/test-slurm drives it under a real SLURM): a directory without run.ini is cleared and
// started again, unless a process holds the run's lock; one with run.ini is started again by
// sim resume, under that lock.
TEST_F(CampaignFiles, SlurmTaskStartsARunThatStoppedBeforeItsFirstCheckpoint) {
  const fs::path f = file("[campaign]\nname = one\n[grid]\ngrains = 60\ndelta = 1e-2\ninertial-number = 0.05\n"
                          "[run]\npre-strain = 0.01\nproduction-strain = 0.01\n");
  Result r = run_sim({"campaign", f.string(), "--slurm", "--out", "camp"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path run = work() / "camp" / "runs" / "run";
  // Verified before it started: nothing sealed yet, so null, and not a failure.
  r = run_sim({"status", (work() / "camp").string(), "--json", "--verify"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(json::parse(r.out)["list"][0]["verified"].is_null()) << r.out;
  EXPECT_EQ(json::parse(r.out)["verified"], true) << r.out;
  const auto task = [&] {
    const std::string log = (work() / "task.log").string();
    const int w = std::system(fmt::format("cd '{}' && SLURM_ARRAY_TASK_ID=0 SLURM_CPUS_PER_TASK=1 bash camp/slurm.sh "
                                          "> '{}' 2>&1",
                                          work().string(), log)
                                  .c_str());
    return std::make_pair(WIFEXITED(w) ? WEXITSTATUS(w) : -1, slurp(log));
  };
  // 0. Not a task of this array: said, exit 2, nothing touched.
  for (const char* id : {"1", "-1", "x"}) {
    const int w = std::system(fmt::format("cd '{}' && SLURM_ARRAY_TASK_ID={} bash camp/slurm.sh > '{}' 2>&1", work().string(),
                                          id, (work() / "bad.log").string())
                                  .c_str());
    EXPECT_EQ(WIFEXITED(w) ? WEXITSTATUS(w) : -1, 2) << id;
    EXPECT_NE(slurp(work() / "bad.log").find("is not a task of this array (0 to 0)"), std::string::npos)
        << slurp(work() / "bad.log");
  }
  EXPECT_FALSE(fs::exists(run));
  // 1. No run.ini, and its lock held (another copy of the task, starting it): left alone.
  fs::create_directories(run);
  write(run / "note", "another task's");
  const int fd = ::open((run / ".lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  auto [rc, log] = task();
  EXPECT_EQ(rc, 1) << log;
  EXPECT_NE(log.find("another process holds"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(run / "note")) << log;
  ::close(fd);
  // 2. The lock free: cleared and run.
  std::tie(rc, log) = task();
  EXPECT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("has no run.ini: starting it again"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(run / "note"));
  EXPECT_EQ(json::parse(slurp(run / "status.json"))["finished"], true) << log;
  // A second copy while a process holds the lock of a run with checkpoints: no failure recorded.
  {
    const int held = ::open((run / ".lock").c_str(), O_RDWR);
    ASSERT_GE(held, 0);
    ASSERT_EQ(::flock(held, LOCK_EX | LOCK_NB), 0);
    std::tie(rc, log) = task();
    EXPECT_EQ(rc, 1) << log;
    EXPECT_NE(log.find("another process holds"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(work() / "camp" / "state" / "run.failed")) << log;
    ::close(held);
  }
  // 3. As a kill during the preparation leaves it: run.ini, no checkpoint. sim resume starts it.
  fs::remove_all(run);
  fs::create_directories(run / "checkpoints");
  fs::create_directories(run / "segments");
  fs::copy_file(work() / "camp" / "configs" / "run.ini", run / "run.ini");
  std::tie(rc, log) = task();
  EXPECT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("sim resume " + (work() / "camp" / "runs" / "run").string() + " (no checkpoint yet"),
            std::string::npos)
      << log;
  EXPECT_EQ(json::parse(slurp(run / "status.json"))["finished"], true) << log;
}

// A task whose sim the forwarded signal ends before sim can catch it (its first milliseconds,
// before main sets the handlers; here a stand-in that never catches it) has lost nothing: it is
// interrupted, as after a checkpoint (exit 3, no failure recorded), not failed with 138 or 143.
TEST_F(CampaignFiles, SlurmTaskWhoseSimTheForwardedSignalEndsAtOnceIsInterrupted) {
  const fs::path f = file("[campaign]\nname = one\n[grid]\ngrains = 60\ndelta = 1e-2\ninertial-number = 0.05\n"
                          "[run]\npre-strain = 0.01\nproduction-strain = 0.01\n");
  Result r = run_sim({"campaign", f.string(), "--slurm", "--out", "camp"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path fake = work() / "fake-sim";
  write(fake, "#!/bin/sh\nexec sleep 30\n");
  fs::permissions(fake, fs::perms::owner_all);
  std::string script = slurp(work() / "camp" / "slurm.sh");
  const auto at = script.find("\nSIM=");
  ASSERT_NE(at, std::string::npos);
  script.replace(at + 1, script.find('\n', at + 1) - at - 1, "SIM=" + fake.string());
  write(work() / "camp" / "slurm.sh", script);
  for (const char* signal : {"USR1", "TERM"}) {
    SCOPED_TRACE(signal);
    const fs::path log = work() / (std::string("task-") + signal + ".log");
    // (The task is signalled once its sim is running, the sleep, a child of the task's bash, and
    // again until it ends: the first may come before bash knows its child's pid. Not as a task of
    // a real job: the test may itself run under SLURM, whose job a requeue would hit.)
    const int w = std::system(fmt::format("cd '{}' && (env -u SLURM_JOB_ID SLURM_ARRAY_TASK_ID=0 bash camp/slurm.sh > '{}' "
                                          "2>&1 & task=$!; for i in $(seq 100); do pgrep -P $task -x sleep >/dev/null "
                                          "&& break; sleep 0.05; done; while kill -{} $task 2>/dev/null; do sleep 0.2; "
                                          "done; wait $task)",
                                          work().string(), log.string(), signal)
                                  .c_str());
    EXPECT_EQ(WIFEXITED(w) ? WEXITSTATUS(w) : -1, 3) << slurp(log);
    EXPECT_NE(slurp(log).find("sim ended by the forwarded signal as it started"), std::string::npos) << slurp(log);
    EXPECT_FALSE(fs::exists(work() / "camp" / "state" / "run.failed")) << slurp(log);
  }
}

// ---------------------------------------------------------------------------------------------
// A local campaign end to end

namespace {

const char* kTinyCampaign = R"([campaign]
name = tiny
[grid]
mu-p = 0, 0.3, 1
inertial-number = 1e-2
grains = 400
delta = 1e-3
[run]
pre-strain = 0.5
production-strain = 1.0
sample-strain = 0.01
frame-strain = 0.02
checkpoint-every-minutes = 0.005
)";

json status_json(const fs::path& run) {
  std::ifstream in(run / "status.json");
  return in ? json::parse(in) : json();
}

// The production averages of a run, as `sim status --json` prints them (17 significant digits).
json summary_of(const fs::path& run, const fs::path& cwd, const fs::path& capture) {
  const Result r = run_sim({"status", run.string(), "--json"}, cwd, capture);
  EXPECT_EQ(r.status, 0) << r.err;
  json j = json::parse(r.out);
  for (const char* volatile_key :
       {"steps_per_second", "eta_seconds", "updated", "pid", "last_checkpoint", "last_checkpoint_utc", "resume_from"})
    j.erase(volatile_key);
  return j;
}

}  // namespace

TEST_F(CampaignFiles, LocalCampaignSurvivesKillsAndSkipsFinishedRuns) {
  const fs::path f = file(kTinyCampaign);
  const fs::path dir = work() / "camp";
  const std::vector<std::string> cmd{"campaign", f.string(), "--out", "camp", "--jobs", "2", "--ns-per-particle-step", "70"};

  // 1. Start, and SIGKILL the coordinator once a run is past compaction: its runs get SIGTERM
  //    (parent-death signal), checkpoint and stop.
  pid_t pid = spawn_sim(cmd, work(), capture());
  bool past_compaction = false;
  for (int k = 0; k < 3000 && !past_compaction; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    for (const char* run : {"mu0", "mu0.3", "mu1"}) {
      const json s = status_json(dir / "runs" / run);
      if (s.is_object() && (s["stage"] == "pre-strain" || s["stage"] == "production")) past_compaction = true;
    }
  }
  ASSERT_TRUE(past_compaction);
  ::kill(pid, SIGKILL);
  Result r = wait_sim(pid, capture());
  EXPECT_EQ(r.status, 128 + SIGKILL);

  // 2. Re-run: waits for the orphaned runs, resumes the interrupted ones; SIGTERM it once a
  //    resumed run is on its way again.
  pid = spawn_sim(cmd, work(), capture());
  for (int k = 0; k < 3000; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (slurp(capture() / "stderr").find("resuming") == std::string::npos) continue;
    bool resumed_and_running = false;
    for (const char* run : {"mu0", "mu0.3", "mu1"}) {
      const std::string log = slurp(dir / "runs" / run / "run.log");
      const auto at = log.find("sim resume");
      if (at != std::string::npos && log.find("checkpoint at", at) != std::string::npos &&
          log.find("finished at", at) == std::string::npos)
        resumed_and_running = true;
    }
    if (resumed_and_running) break;
  }
  ::kill(pid, SIGTERM);
  r = wait_sim(pid, capture());
  {
    EXPECT_EQ(r.status, 3) << r.err;
    EXPECT_NE(r.err.find("interrupted"), std::string::npos) << r.err;
    const Result st = run_sim({"campaign", f.string(), "--out", "camp", "--status", "--json"}, work(), capture());
    ASSERT_EQ(st.status, 0) << st.err;
    const json j = json::parse(st.out);
    EXPECT_EQ(j["runs"], 3);
    EXPECT_EQ(j["running"], 0);
    EXPECT_EQ(j["failed"], 0);
    EXPECT_LT(j["done"].get<int>(), 3);
    // A run stopped with a checkpoint to go on from is "interrupted" (it was "pending", as if it
    // had never started): the one resumed and stopped above, at least; one without a run
    // directory is pending. Each as the run's own status has it.
    EXPECT_EQ(j["done"].get<int>() + j["interrupted"].get<int>() + j["pending"].get<int>(), 3) << j;
    EXPECT_GE(j["interrupted"].get<int>(), 1) << j;
    for (const auto& run : j["list"]) {
      const fs::path rd = dir / "runs" / run["name"].get<std::string>();
      if (!fs::exists(rd)) {
        EXPECT_EQ(run["state"], "pending") << run;
        continue;
      }
      const Result own = run_sim({"status", rd.string(), "--json"}, work(), capture());
      ASSERT_EQ(own.status, 0) << own.err;
      const json o = json::parse(own.out);
      EXPECT_EQ(run["state"], o["finished"] == true ? "done" : !o["resume_from"].is_null() ? "interrupted" : "pending")
          << run << o;
    }
    const Result text = run_sim({"status", dir.string()}, work(), capture());
    EXPECT_NE(text.out.find(fmt::format("{} interrupted, {} pending", j["interrupted"].get<int>(), j["pending"].get<int>())),
              std::string::npos)
        << text.out;
  }

  // 3. Re-run to the end.
  r = run_sim(cmd, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("all 3 runs finished"), std::string::npos) << r.err;
  const int threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / 2);  // cores / jobs
  EXPECT_NE(r.err.find("2 at a time with " + std::to_string(threads) + " thread(s) each"), std::string::npos) << r.err;
  std::string logs;
  for (const char* run : {"mu0", "mu0.3", "mu1"}) logs += slurp(dir / "runs" / run / "run.log");
  EXPECT_NE(logs.find("sim resume"), std::string::npos) << "no run was resumed";
  EXPECT_NE(logs.find("interrupted by signal 15"), std::string::npos);

  // 4. Once more: everything is skipped.
  r = run_sim(cmd, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("3 done, 0 to run"), std::string::npos) << r.err;

  // The dry run of a campaign whose folder exists says how far it is.
  r = run_sim({"campaign", f.string(), "--out", "camp", "--dry-run", "--ns-per-particle-step", "70"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("the folder exists: its runs 3 done, 0 running, 0 failed, 0 interrupted, 0 pending"), std::string::npos) << r.out;

  // 5. sim status CAMPAIGN_DIR.
  const Result st = run_sim({"status", dir.string(), "--json"}, work(), capture());
  ASSERT_EQ(st.status, 0) << st.err;
  const json j = json::parse(st.out);
  EXPECT_EQ(j["started"], true);
  EXPECT_EQ(j["done"], 3);
  EXPECT_EQ(j["finished"], true);
  EXPECT_EQ(j["eta_seconds"], 0.0);
  const Result text = run_sim({"status", dir.string()}, work(), capture());
  EXPECT_NE(text.out.find("3 done, 0 running, 0 failed, 0 interrupted, 0 pending"), std::string::npos) << text.out;

  // 6. Each run equals the same run done without interruption, bit for bit in its averages.
  for (const char* run : {"mu0", "mu0.3", "mu1"}) {
    const fs::path ref = work() / (std::string("ref-") + run);
    const Result rr = run_sim({"run", "--config", (dir / "configs" / (std::string(run) + ".ini")).string(), "--out",
                               ref.string(), "--threads", "1"},
                              work(), capture());
    ASSERT_EQ(rr.status, 0) << rr.err;
    EXPECT_EQ(summary_of(dir / "runs" / run, work(), capture()), summary_of(ref, work(), capture())) << run;
  }

  // 7. sim status CAMPAIGN_DIR --verify: every run's sealed data against its checksums; a flipped
  //    bit in one run is named with it, after the status, with exit 2.
  Result v = run_sim({"status", dir.string(), "--json", "--verify"}, work(), capture());
  ASSERT_EQ(v.status, 0) << v.err;
  json verified = json::parse(v.out);
  EXPECT_EQ(verified["verified"], true) << v.out;
  for (const auto& run : verified["list"]) {
    EXPECT_EQ(run["verified"], true) << run;
    EXPECT_GT(run["verified_segments"].get<int>(), 0) << run;
  }
  // (The first segment that holds frames: where the kills fell, the first may hold none, and a
  // byte "16 past" no chunk is in the superblock.)
  std::int64_t k = 0;
  haddr_t chunk = HADDR_UNDEF;
  for (; fs::exists(dir / "runs" / "mu0.3" / granflow::segment_name(k)); ++k)
    if ((chunk = granflow::testing::first_chunk_address(dir / "runs" / "mu0.3" / granflow::segment_name(k),
                                                        "/particles/bulk/velocity/value")) != HADDR_UNDEF)
      break;
  ASSERT_NE(chunk, HADDR_UNDEF) << "no segment of mu0.3 holds frames";
  const fs::path segment = dir / "runs" / "mu0.3" / granflow::segment_name(k);
  granflow::testing::corrupt_byte(segment, chunk + 16);
  v = run_sim({"status", dir.string(), "--json", "--verify"}, work(), capture());
  EXPECT_EQ(v.status, 2) << v.err;
  EXPECT_NE(v.err.find("mu0.3: data that no longer match"), std::string::npos) << v.err;
  EXPECT_NE(v.err.find(segment.filename().string() + " /particles/bulk/velocity/value"), std::string::npos) << v.err;
  verified = json::parse(v.out);
  EXPECT_EQ(verified["verified"], false) << v.out;
  for (const auto& run : verified["list"]) EXPECT_EQ(run["verified"], run["name"] != "mu0.3") << run;
  v = run_sim({"status", dir.string(), "--verify"}, work(), capture());
  EXPECT_EQ(v.status, 2) << v.err;
  EXPECT_NE(v.out.find("DAMAGED"), std::string::npos) << v.out;
  EXPECT_NE(v.out.find("verified "), std::string::npos) << v.out;
  v = run_sim({"campaign", f.string(), "--out", "camp", "--status", "--verify"}, work(), capture());
  EXPECT_EQ(v.status, 2) << v.err;
  EXPECT_NE(v.err.find("mu0.3: data that no longer match"), std::string::npos) << v.err;
  for (const char* alone : {"--verify", "--json"}) {
    v = run_sim({"campaign", f.string(), "--out", "camp", alone}, work(), capture());
    EXPECT_EQ(v.status, 2) << alone;
    EXPECT_NE(v.err.find(fmt::format("{} goes with --status", alone)), std::string::npos) << v.err;
    EXPECT_EQ(v.out, "") << alone;
  }

  // 8. A run killed outright (SIGKILL: status.json says unfinished, just now) whose failure was
  //    recorded: failed at once, on this machine; on another node, running until its files age
  //    or a failure is recorded after them.
  const fs::path killed = dir / "runs" / "mu1" / "status.json";
  json s = json::parse(slurp(killed));
  s["finished"] = false;
  write(killed, s.dump(2));
  write(dir / "state" / "mu1.failed", "exit status 137");
  const auto state_of_mu1 = [&] {
    const Result st = run_sim({"status", dir.string(), "--json"}, work(), capture());
    const json j = json::parse(st.out);
    EXPECT_EQ(st.status, j["failed"] == 0 ? 0 : 1) << st.err;  // (1 with a failed run)
    for (const auto& run : j["list"])
      if (run["name"] == "mu1") return run["state"].get<std::string>();
    return std::string("absent");
  };
  EXPECT_EQ(state_of_mu1(), "failed");
  s["host"] = "another-node";
  write(killed, s.dump(2));  // (after the failure: the run wrote again, on another node)
  EXPECT_EQ(state_of_mu1(), "running");
  write(dir / "state" / "mu1.failed", "exit status 137");  // (recorded after its last write)
  EXPECT_EQ(state_of_mu1(), "failed");

  // A campaign's status whose run `name` is damaged: exit 2, the problem named, the run's entry.
  const auto damaged_entry = [&](const std::string& name, const std::string& problem) {
    const Result st = run_sim({"status", dir.string(), "--json"}, work(), capture());
    EXPECT_EQ(st.status, 2) << st.err;
    EXPECT_NE(st.err.find(name + ": " + problem), std::string::npos) << st.err;
    const json all = json::parse(st.out);
    for (const json& run : all["list"])
      if (run["name"] == name) return run;
    return json::object();
  };

  // 9. A done run whose trajectory.h5 is gone (an incomplete copy) is named, with exit 2 after the
  //    status (it was "done" without a word).
  fs::remove(dir / "runs" / "mu0" / "trajectory.h5");
  const json gone = damaged_entry("mu0", "trajectory.h5 is missing (an incomplete copy?)");
  EXPECT_EQ(gone["state"], "done") << gone;
  EXPECT_NE(gone.value("problem", "").find("trajectory.h5 is missing"), std::string::npos) << gone;

  // 10. A done run whose status.json cannot be read is still done, by its checkpoint, and named,
  //     with exit 2 (it was "running" for a minute, then "interrupted", exit 0: a user test).
  write(dir / "runs" / "mu0.3" / "status.json", "{\"x");
  const json unreadable = damaged_entry("mu0.3", "its status.json cannot be read: sim resume");
  EXPECT_EQ(unreadable["state"], "done") << unreadable;
  EXPECT_EQ(unreadable["stage"], "finished") << unreadable;
}

// The local coordinator's verdict on a run's process, from real wait statuses: a run that a stop
// signal kills once the campaign is stopping (before it set its handlers, in its first
// milliseconds) is interrupted, not failed; the same signal at another time, or SIGKILL, is a
// failure (128 + signal); exit statuses are taken as they are.
TEST(CampaignRunStatus, AStopSignalWhileStoppingIsAnInterruption) {
  const auto wait_status_of = [](auto child) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      child();
      ::_exit(99);
    }
    int status = 0;
    EXPECT_EQ(::waitpid(pid, &status, 0), pid);
    return status;
  };
  const auto killed_by = [&](int sig) {
    return wait_status_of([sig] {
      ::signal(sig, SIG_DFL);
      ::raise(sig);
    });
  };
  for (const int sig : {SIGTERM, SIGINT, SIGUSR1, SIGHUP}) {
    const int status = killed_by(sig);
    ASSERT_TRUE(WIFSIGNALED(status)) << sig;
    EXPECT_EQ(campaign::run_exit_status(status, true), 3) << sig;
    EXPECT_EQ(campaign::run_exit_status(status, false), 128 + sig) << sig;
  }
  EXPECT_EQ(campaign::run_exit_status(killed_by(SIGKILL), true), 128 + SIGKILL);
  for (const int code : {0, 1, 2, 3})
    for (const bool stopping : {false, true})
      EXPECT_EQ(campaign::run_exit_status(wait_status_of([code] { ::_exit(code); }), stopping), code);
}

// A local campaign started with SIGTERM blocked and pending (a launcher's mask survives exec)
// receives it: it starts no run and exits 3, where it ran every run with the signal never seen.
TEST_F(CampaignFiles, ALocalCampaignStartedWithASignalPendingStartsNoRun) {
  const fs::path f = file(kTinyCampaign);
  const pid_t pid = granflow::testing::spawn_sim({"campaign", f.string(), "--out", "camp", "--ns-per-particle-step", "70"},
                                                 work(), capture(), 300, SIGTERM);
  const Result r = wait_sim(pid, capture());
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_NE(r.err.find("interrupted; run the same command again to continue"), std::string::npos) << r.err;
  const fs::path runs = work() / "camp" / "runs";
  EXPECT_TRUE(!fs::exists(runs) || fs::is_empty(runs)) << "a run was started";
}

TEST_F(CampaignFiles, AFailedRunIsReportedAndRetried) {
  const fs::path f = file(std::string(kTinyCampaign).replace(std::string(kTinyCampaign).find("mu-p = 0, 0.3, 1"), 16, "mu-p = 0.3"));
  const fs::path dir = work() / "camp";
  const std::vector<std::string> cmd{"campaign", f.string(), "--out", "camp", "--jobs", "2", "--ns-per-particle-step", "70"};
  // A run directory whose only checkpoint is garbage: `sim resume` refuses it (exit 2).
  Result r = run_sim({"campaign", f.string(), "--out", "camp", "--slurm"}, work(), capture());
  ASSERT_EQ(r.status, 0) << r.err;
  fs::create_directories(dir / "runs" / "run" / "checkpoints");
  write(dir / "runs" / "run" / "checkpoints" / "checkpoint.h5", "not HDF5");
  r = run_sim(cmd, work(), capture());
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("run FAILED with exit status 2"), std::string::npos) << r.err;
  // (A retry cannot mend bad data: the message says so.)
  EXPECT_NE(r.err.find("fails again until its run directory is mended or removed"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(dir / "state" / "run.failed"));
  // The campaign's status: printed, then exit status 1, for scripts that poll it.
  r = run_sim({"status", dir.string()}, work(), capture());
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.out.find("1 failed"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("1 run(s) of"), std::string::npos) << r.err;
  r = run_sim({"status", dir.string(), "--json"}, work(), capture());
  ASSERT_EQ(r.status, 1) << r.err;
  json j = json::parse(r.out);
  EXPECT_EQ(j["failed"], 1);
  EXPECT_NE(j["list"][0]["failure"].get<std::string>().find("exit status 2"), std::string::npos);
  EXPECT_EQ(j["list"][0]["failure"].get<std::string>().find('\n'), std::string::npos) << j["list"][0]["failure"];
  // Repaired (the broken directory moved away), the same command runs it and clears the mark.
  fs::rename(dir / "runs" / "run", work() / "broken");
  r = run_sim(cmd, work(), capture());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(fs::exists(dir / "state" / "run.failed"));
  j = json::parse(run_sim({"status", dir.string(), "--json"}, work(), capture()).out);
  EXPECT_EQ(j["done"], 1);
  EXPECT_EQ(j["failed"], 0);
}
