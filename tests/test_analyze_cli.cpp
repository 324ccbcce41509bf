// The `analyze` program: every subcommand on bad input (missing, empty, non-HDF5, truncated,
// wrong layout) exits 2 naming the file and leaves no output; end to end on a synthetic archive,
// tables rebuilt from a summary file equal those from the runs.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fcntl.h>
#include <nlohmann/json.hpp>
#include <sys/file.h>
#include <sys/stat.h>

#include "analyze_fixtures.hpp"
#include "file_support.hpp"
#include "h5.hpp"
#include "sealed_data.hpp"

namespace fs = std::filesystem;

namespace {

struct Result {
  int status;
  std::string out, err;
};

std::string slurp(const fs::path& f) {
  std::ifstream in(f);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class AnalyzeCli : public ::testing::Test {
 protected:
  fs::path dir_ = fs::temp_directory_path() / ("granflow-analyze-cli-" + std::to_string(::getpid()));
  void SetUp() override {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  Result run(const std::string& args) {
    const std::string cmd = std::string(GRANFLOW_ANALYZE_BINARY) + " " + args + " > " + (dir_ / "stdout").string() +
                            " 2> " + (dir_ / "stderr").string();
    const int rc = std::system(cmd.c_str());
    return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, slurp(dir_ / "stdout"), slurp(dir_ / "stderr")};
  }
};

const std::vector<std::string> kCommands = {"summary", "autocorr", "fit", "filter", "exponents",
                                            "table", "phase", "plot", "report"};

}  // namespace

TEST_F(AnalyzeCli, BadInputsExit2NamingTheFileWithoutOutput) {
  // The bad inputs.
  const fs::path missing = dir_ / "no-such-run";
  const fs::path empty_dir = dir_ / "empty-run";
  fs::create_directories(empty_dir);
  const fs::path empty_file = dir_ / "empty.h5";
  std::ofstream(empty_file).close();
  const fs::path text = dir_ / "text-run";
  fs::create_directories(text);
  {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.frames = 8;
    granflow::testing::write_synthetic_run(text, s);
    std::ofstream(text / "trajectory.h5") << "this is not HDF5\n";
  }
  const fs::path truncated = dir_ / "truncated-run";
  {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.frames = 8;
    granflow::testing::write_synthetic_run(truncated, s);
    fs::resize_file(truncated / "trajectory.h5", fs::file_size(truncated / "trajectory.h5") / 2);
  }
  const fs::path truncated_segment = dir_ / "truncated-segment-run";
  {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.frames = 8;
    granflow::testing::write_synthetic_run(truncated_segment, s);
    const fs::path seg = truncated_segment / "segments" / "segment-000000.h5";
    fs::resize_file(seg, fs::file_size(seg) / 3);
  }
  const fs::path wrong = dir_ / "wrong-run";
  {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.frames = 8;
    granflow::testing::write_synthetic_run(wrong, s);
    fs::remove(wrong / "trajectory.h5");
    granflow::h5::File f = granflow::h5::File::create(wrong / "trajectory.h5");
    granflow::h5::write(f, "/data", std::vector<double>{1, 2, 3});
  }
  const fs::path empty_json = dir_ / "empty.json";
  std::ofstream(empty_json).close();
  const fs::path bad_json = dir_ / "bad.json";
  std::ofstream(bad_json) << "[{\"mu_p\": 0.3}]";

  struct Case {
    fs::path input, named;
  };
  const std::vector<Case> cases = {{missing, missing},
                                   {empty_dir, empty_dir},
                                   {empty_file, empty_file},
                                   {text, text / "trajectory.h5"},
                                   {truncated, truncated / "trajectory.h5"},
                                   {truncated_segment, truncated_segment},
                                   {wrong / "trajectory.h5", wrong / "trajectory.h5"},
                                   {empty_json, empty_json},
                                   {bad_json, bad_json}};
  for (const std::string& command : kCommands)
    for (const Case& c : cases) {
      if (command == "autocorr" && c.input.extension() == ".json") continue;  // autocorr reads runs only
      const fs::path out = dir_ / "out";
      const bool out_dir = command == "plot" || command == "report";
      const Result r = run(command + " " + c.input.string() + " --out " + out.string());
      EXPECT_EQ(r.status, 2) << command << " " << c.input << ": " << r.err;
      EXPECT_NE(r.err.find(c.named.string()), std::string::npos) << command << " " << c.input << ": " << r.err;
      EXPECT_FALSE(fs::exists(out)) << command << " " << c.input;
      EXPECT_TRUE(r.out.empty()) << command;
      // Nothing staged is left behind either.
      for (const auto& e : fs::directory_iterator(dir_))
        EXPECT_EQ(e.path().filename().string().find(".out.tmp"), std::string::npos) << command;
      (void)out_dir;
    }
}

TEST_F(AnalyzeCli, UsageErrorsExit2) {
  const Result none = run("");
  EXPECT_EQ(none.status, 2);
  EXPECT_EQ(none.out, "") << "bad usage must print nothing on stdout";
  EXPECT_NE(none.err.find("usage: analyze"), std::string::npos) << none.err;
  for (const std::string bad : {"--shear-band-threshold -1", "--resonance-threshold nan", "--max-drift -0.5"}) {
    const Result r = run("filter " + dir_.string() + " " + bad);
    EXPECT_EQ(r.status, 2) << bad;
    EXPECT_NE(r.err.find("a threshold must be a number >= 0"), std::string::npos) << bad << ": " << r.err;
  }
  // Option values no fit can use, named before any input is read (an acceptance test found them
  // accepted with exit 0: "0 points", or a run moved to another regime).
  for (const auto& [bad, says] : std::vector<std::pair<std::string, std::string>>{
           {"exponents x --i-min 0.1 --i-max 0.01", "is not below --i-max"},
           {"exponents x --rolling-mu-p -1", "--rolling-mu-p -1: it must be a number >= 0"},
           {"table x --alpha-i-min -3", "--alpha-i-min -3: it must be a number >= 0"},
           {"autocorr x --max-lag -5", "--max-lag -5: give a lag >= 1"},
           {"summary x --max-lag -2", "--max-lag -2"},
           {"fit x --max-strain inf", "--max-strain inf: it must be a positive (finite) strain"},
           {"fit x --nu inf", "--nu 'inf' is neither a positive number nor 'free'"},
           {"summary x --max-lag 0", "--max-lag 0: give a lag >= 1"},
           // (phase takes no fit's or exponents' options: they changed nothing, silently)
           {"phase x --nu free", "unrecognised option '--nu'"},
           {"phase x --i-min 0.02", "unrecognised option '--i-min'"}}) {
    const Result r = run(bad);
    EXPECT_EQ(r.status, 2) << bad;
    EXPECT_NE(r.err.find(says), std::string::npos) << bad << ": " << r.err;
    EXPECT_EQ(r.out, "") << bad;
  }
  const Result version = run("--version");
  EXPECT_EQ(version.status, 0) << version.err;
  EXPECT_EQ(version.out.rfind("granflow analyze ", 0), 0u) << version.out;
  EXPECT_EQ(run("nonsense x").status, 2);
  EXPECT_EQ(run("summary").status, 2);
  EXPECT_EQ(run("fit x --nu banana").status, 2);
  EXPECT_EQ(run("plot " + dir_.string()).status, 2);  // --out DIR is required
}

TEST_F(AnalyzeCli, OptionErrorsNamingBoostPlaceholdersExit2) {
  // Boost.Program_options' own what() loops forever on these (found by fuzzing run.ini);
  // `timeout` turns such a hang into status 124.
  auto run_with_timeout = [&](const std::string& args) {
    const std::string cmd = "timeout 60 " + std::string(GRANFLOW_ANALYZE_BINARY) + " " + args + " 2> " +
                            (dir_ / "stderr").string();
    const int rc = std::system(cmd.c_str());
    return Result{WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, "", slurp(dir_ / "stderr")};
  };
  const Result unknown = run_with_timeout("summary --%canonical_option%");
  EXPECT_EQ(unknown.status, 2);
  EXPECT_NE(unknown.err.find("unrecognised option '--%canonical_option%'"), std::string::npos) << unknown.err;
  const Result value = run_with_timeout("fit x --max-strain %value%");
  EXPECT_EQ(value.status, 2);
  EXPECT_NE(value.err.find("('%value%')"), std::string::npos) << value.err;
}

// Three runs of one mu_p with AR(1) velocities decorrelating over different numbers of frames.
std::vector<std::string> three_synthetic_runs(const fs::path& dir) {
  std::vector<std::string> runs;
  const double frame_strain[] = {2e-4, 4e-4, 8e-4};
  for (int k = 0; k < 3; ++k) {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.p.inertial_number = 1e-3 * (1 << k);
    s.frames = 400;
    s.frame_strain = frame_strain[k];
    s.lever = 4.0 / (1 << k);
    s.noise_seed = 10 + k;
    const fs::path d = dir / ("run" + std::to_string(k));
    granflow::testing::write_synthetic_run(d, s);
    runs.push_back(d.string());
  }
  return runs;
}

TEST_F(AnalyzeCli, EndToEndOnSyntheticArchives) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const std::string all = runs[0] + " " + runs[1] + " " + runs[2];
  Result r = run("summary " + all + " --json --out " + (dir_ / "s.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("summary " + all + " --csv --out " + (dir_ / "s.csv").string());
  ASSERT_EQ(r.status, 0) << r.err;
  const Result from_runs = run("table " + all + " --format csv");
  ASSERT_EQ(from_runs.status, 0) << from_runs.err;
  const Result from_json = run("table " + (dir_ / "s.json").string() + " --format csv");
  ASSERT_EQ(from_json.status, 0) << from_json.err;
  EXPECT_EQ(from_runs.out, from_json.out);
  // Fit options apply to a summary's curves as to the runs' (an acceptance test found exponents
  // from a JSON summary keeping its stored nu = 1.1 fits under --nu free).
  for (const std::string options : {"--nu free", "--nu 0.9", "--max-strain 0.005"}) {
    const Result e_runs = run("exponents " + all + " " + options), e_json = run("exponents " + (dir_ / "s.json").string() + " " + options);
    ASSERT_EQ(e_runs.status, 0) << e_runs.err;
    EXPECT_EQ(e_runs.out, e_json.out) << options;
    const Result t_runs = run("table " + all + " --format csv " + options),
                 t_json = run("table " + (dir_ / "s.json").string() + " --format csv " + options);
    EXPECT_EQ(t_runs.out, t_json.out) << options;
  }
  EXPECT_NE(run("exponents " + all + " --nu free").out, run("exponents " + all).out);  // (the options matter here)
  // A summary's curves end at its --max-strain (0.01): asked for more, the fits say they cannot.
  const Result further = run("exponents " + (dir_ / "s.json").string() + " --max-strain 0.05");
  EXPECT_EQ(further.status, 0) << further.err;
  EXPECT_NE(further.err.find("short of --max-strain 0.05"), std::string::npos) << further.err;
  // The CSV carries the fit's status and warnings and the fields without a plateau, and gives
  // them back as the JSON has them (lists with commas and several entries included).
  const nlohmann::json json_rows = nlohmann::json::parse(slurp(dir_ / "s.json"));
  nlohmann::json listed = json_rows;
  listed[0]["fit_warnings"] = {"eta and eps_v strongly correlated (r = 0.990), say", "a second"};
  listed[0]["errors_without_plateau"] = {"mu", "phi"};  // (in the order of the fields)
  ASSERT_TRUE(listed[0]["mu_correlation_time"].is_number()) << listed[0].dump();
  std::ofstream(dir_ / "listed.json") << listed.dump();
  ASSERT_EQ(run("summary " + (dir_ / "listed.json").string() + " --no-correlation --csv --out " +
                (dir_ / "listed.csv").string()).status, 0);
  const std::string header = slurp(dir_ / "listed.csv").substr(0, slurp(dir_ / "listed.csv").find('\n'));
  for (const char* column : {"fit_status", "fit_warnings", "errors_without_plateau", "lever_shear_rate", "mu_correlation_time"})
    EXPECT_NE(header.find(column), std::string::npos) << column;
  const Result from_csv = run("summary " + (dir_ / "listed.csv").string() + " --no-correlation --json");
  ASSERT_EQ(from_csv.status, 0) << from_csv.err;
  const nlohmann::json csv_rows = nlohmann::json::parse(from_csv.out);
  ASSERT_EQ(csv_rows.size(), json_rows.size());
  for (std::size_t k = 0; k < json_rows.size(); ++k)
    for (const char* field : {"fit_ok", "fit_status", "fit_warnings", "errors_without_plateau", "eps_v", "lever",
                              "mu_correlation_time", "phi_correlation_time"})
      EXPECT_EQ(csv_rows[k][field], listed[k][field]) << field << " of row " << k;
  // A row written before the levers were at the measured shear rate is converted when read.
  nlohmann::json older = json_rows;
  older[0].erase("lever_shear_rate");
  std::ofstream(dir_ / "older.json") << older.dump();
  const Result converted = run("summary " + (dir_ / "older.json").string() + " --json");
  ASSERT_EQ(converted.status, 0) << converted.err;
  EXPECT_NE(converted.err.find("before the levers were at the measured shear rate"), std::string::npos) << converted.err;
  const double factor = json_rows[0]["inertial_number_target"].get<double>() / json_rows[0]["inertial_number"].get<double>();
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(converted.out)[0]["lever"].get<double>(), json_rows[0]["lever"].get<double>() * factor);
  EXPECT_EQ(nlohmann::json::parse(converted.out)[1]["lever"], json_rows[1]["lever"]);
  // The CSV summary has no curves: Table I is the same, Table II cannot be made from it.
  const Result t1_csv = run("table " + (dir_ / "s.csv").string() + " --format csv --which 1");
  const Result t1_runs = run("table " + all + " --format csv --which 1");
  EXPECT_EQ(t1_csv.out, t1_runs.out);
  // ... and `fit` on it says why there is nothing to fit, not that the runs had no frames.
  r = run("fit " + (dir_ / "s.csv").string());
  EXPECT_EQ(r.status, 2);
  // It names the file given, and the row's run.
  EXPECT_NE(r.err.find(fmt::format("'{}' (a row of '{}'): no correlation curve to fit: a CSV summary carries none",
                                   runs[0], (dir_ / "s.csv").string())),
            std::string::npos)
      << r.err;
  // A JSON summary's curves end at its --max-strain (0.01): a fit asked to reach further says so,
  // and the runs themselves, given beside it in either order, are the ones fitted.
  r = run("fit " + (dir_ / "s.json").string() + " --max-strain 0.05");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("short of --max-strain 0.05"), std::string::npos) << r.out;
  const Result runs_first = run("fit " + all + " " + (dir_ / "s.json").string() + " --collapse --max-strain 0.05");
  const Result summary_first = run("fit " + (dir_ / "s.json").string() + " " + all + " --collapse --max-strain 0.05");
  EXPECT_EQ(runs_first.status, 0) << runs_first.err;
  EXPECT_EQ(runs_first.out, summary_first.out);
  EXPECT_EQ(runs_first.out.find("short of"), std::string::npos) << runs_first.out;
  // ... and `plot` from it says which pictures it cannot draw, and why.
  r = run("plot " + (dir_ / "s.csv").string() + " --out " + (dir_ / "csv-plots").string());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: no c_tilde.png (no run has a correlation curve"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "csv-plots" / "mu.png"));
  // `filter` lists every run with its verdict: --include-rejected would do nothing there.
  r = run("filter " + all + " --include-rejected");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("include-rejected"), std::string::npos) << r.err;
  for (const std::string c : {"fit", "filter", "exponents", "phase"}) {
    r = run(c + " " + all);
    EXPECT_EQ(r.status, 0) << c << ": " << r.err;
    EXPECT_FALSE(r.out.empty()) << c;
  }
  r = run("fit " + all + " --collapse");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.find("one run at this mu_p"), std::string::npos) << r.out;
  r = run("fit " + runs[0] + " --collapse");
  EXPECT_NE(r.out.find("warning: one run at this mu_p"), std::string::npos) << r.out;
  r = run("fit " + all + " --collapse");
  // Each run of a collapse is listed with the index its warnings use (eps_v[k]), in the order of
  // I, and of the source at the same I (say, two seeds): the same whatever the order of the inputs.
  EXPECT_NE(r.out.find("  [0] " + runs[0] + "  I = "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("  [2] " + runs[2] + "  I = "), std::string::npos) << r.out;
  {
    auto rows = nlohmann::json::parse(slurp(dir_ / "s.json"));
    ASSERT_EQ(rows.size(), 3u);
    rows[1]["inertial_number"] = rows[0]["inertial_number"];  // as another seed of the same point
    rows[1]["seed"] = 99;
    { std::ofstream(dir_ / "tied.json") << rows.dump(); }
    std::reverse(rows.begin(), rows.end());
    { std::ofstream(dir_ / "tied-reversed.json") << rows.dump(); }
    const Result tied = run("fit " + (dir_ / "tied.json").string() + " --collapse");
    const Result reversed = run("fit " + (dir_ / "tied-reversed.json").string() + " --collapse");
    EXPECT_EQ(tied.status, 0) << tied.err;
    EXPECT_NE(tied.out.find("[1] " + runs[1]), std::string::npos) << tied.out;
    EXPECT_EQ(tied.out, reversed.out);
  }
  r = run("autocorr " + runs[0] + " --out " + (dir_ / "c.csv").string());
  ASSERT_EQ(r.status, 0) << r.err;
  {  // (six '#' lines, then the header: docs/ANALYSIS.md tells numpy users to skip six)
    std::istringstream lines(slurp(dir_ / "c.csv"));
    std::string line;
    for (int k = 0; k < 6; ++k) {
      std::getline(lines, line);
      EXPECT_EQ(line.rfind("# ", 0), 0u) << k << ": " << line;
    }
    std::getline(lines, line);
    EXPECT_EQ(line, "eps,C,C_tilde,origins");
  }
  r = run("report " + all + " --out " + (dir_ / "report").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "report" / "index.md"));
  EXPECT_TRUE(fs::exists(dir_ / "report" / "table1.tex"));
  EXPECT_TRUE(fs::exists(dir_ / "report" / "plots" / "c_tilde.png"));
  EXPECT_NE(slurp(dir_ / "report" / "index.md").find("Provenance"), std::string::npos);
  // The plots of a quantity against I carry each point's standard error as an error bar.
  EXPECT_NE(slurp(dir_ / "report" / "plots" / "plots.gp").find("\"mu.dat\" index 0 using 1:2:3 with yerrorlines"),
            std::string::npos);
  {
    std::istringstream dat(slurp(dir_ / "report" / "plots" / "mu.dat"));
    int points = 0, with_error = 0;
    for (std::string line; std::getline(dat, line);) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream cols(line);
      double i = 0, mu = 0, error = -1;
      ASSERT_TRUE(cols >> i >> mu >> error) << line;
      ++points;
      with_error += error > 0 && error < mu;
    }
    EXPECT_EQ(points, 3);
    EXPECT_EQ(with_error, 3);
  }
  // An existing non-empty --out folder is refused, untouched.
  r = run("plot " + all + " --out " + (dir_ / "report").string());
  EXPECT_EQ(r.status, 2);
  EXPECT_TRUE(fs::exists(dir_ / "report" / "index.md"));
}

// The same run given again (its trajectory.h5, a copy of its directory, a summary file beside its
// runs) is counted once, and each repeat is named on stderr: counted twice, it would be two
// independent points of every fit (smaller error bars, or a singular fit from copies alone).
TEST_F(AnalyzeCli, ARunGivenAgainIsCountedOnce) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const std::string all = runs[0] + " " + runs[1] + " " + runs[2];
  const fs::path copy = dir_ / "copy-of-run0";
  fs::copy(runs[0], copy, fs::copy_options::recursive);
  const Result once = run("exponents " + all + " --json");
  ASSERT_EQ(once.status, 0) << once.err;
  EXPECT_EQ(once.err, "");
  const Result again = run("exponents " + all + " " + runs[0] + "/trajectory.h5 " + copy.string() + " --json");
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_EQ(again.out, once.out);
  for (const std::string& repeat : {runs[0] + "/trajectory.h5", copy.string()})
    EXPECT_NE(again.err.find("warning: '" + repeat + "' is the same run as '" + runs[0] + "'"), std::string::npos)
        << again.err;
  Result r = run("summary " + all + " --json --out " + (dir_ / "s.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("exponents " + (dir_ / "s.json").string() + " " + all + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, once.out);
  // (the JSON rows carry their curves: kept, as the first)
  EXPECT_NE(r.err.find("'" + runs[1] + "' is the same run as '" + runs[1] + "' (a row of '" + (dir_ / "s.json").string() +
                       "')"),
            std::string::npos)
      << r.err;
  // A row written before its run was extended: other samples and values, the same run directory.
  // The run, with more samples, is kept.
  {
    nlohmann::json rows = nlohmann::json::parse(slurp(dir_ / "s.json"));
    nlohmann::json& list = rows.is_array() ? rows : rows["runs"];
    ASSERT_TRUE(list.is_array() && list.size() == 3) << rows.dump();
    for (nlohmann::json& row : list) {
      row["samples"] = row["samples"].get<double>() - 1;
      row["mu"] = row["mu"].get<double>() * 1.01;
    }
    std::ofstream(dir_ / "older.json") << rows.dump();
  }
  r = run("exponents " + (dir_ / "older.json").string() + " " + all + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, once.out);
  EXPECT_NE(r.err.find("counted once, as '" + runs[0] + "'"), std::string::npos) << r.err;
  // A CSV row carries no correlation curve: its run, given after it, takes its place, so Table II
  // (the collapse fits of the curves) is the one of the runs alone.
  r = run("summary " + all + " --csv --out " + (dir_ / "s.csv").string());
  ASSERT_EQ(r.status, 0) << r.err;
  const Result table = run("table " + all + " --format csv");
  ASSERT_EQ(table.status, 0) << table.err;
  r = run("table " + (dir_ / "s.csv").string() + " " + all + " --format csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, table.out);
  EXPECT_NE(r.err.find("counted once, as '" + runs[2] + "'"), std::string::npos) << r.err;
  // Two different runs of one parameter hash (a run resumed with a new mu-p has the hash of a fresh
  // run at that mu-p) are both counted: their values differ.
  granflow::testing::SyntheticRun other;
  other.p.grains = 60;
  other.p.inertial_number = 1e-3;
  other.frames = 400;
  other.frame_strain = 2e-4;
  other.lever = 4.0;
  other.noise_seed = 99;
  granflow::testing::write_synthetic_run(dir_ / "other", other);
  r = run("summary " + runs[0] + " " + (dir_ / "other").string() + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");
}

// --out never replaces run data or an input: a run's files, its segments, a campaign's marker.
TEST_F(AnalyzeCli, OutIsNeverRunDataOrAnInput) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const fs::path run0 = runs[0];
  { std::ofstream(dir_ / "campaign.json") << R"({"format": "granflow-campaign", "runs": []})"; }
  ASSERT_TRUE(fs::exists(run0 / "segments" / "segment-000000.h5"));
  const auto before = [&](const fs::path& f) { return slurp(f); };
  const std::vector<std::pair<std::string, fs::path>> cases = {
      {"summary " + runs[0] + " --json --out ", run0 / "trajectory.h5"},
      {"summary " + runs[0] + " --json --out ", run0 / "notes.json"},
      {"autocorr " + runs[0] + " --out ", run0 / "segments" / "segment-000000.h5"},
      {"summary " + runs[0] + " --json --out ", dir_ / "campaign.json"}};
  for (const auto& [command, out] : cases) {
    const bool existed = fs::exists(out);
    const std::string was = existed ? before(out) : "";
    const Result r = run(command + out.string());
    EXPECT_EQ(r.status, 2) << command << out << r.err;
    EXPECT_NE(r.err.find("write it elsewhere"), std::string::npos) << r.err;
    EXPECT_EQ(fs::exists(out), existed) << out;
    if (existed) {
      EXPECT_EQ(before(out), was) << out;
    }
  }
  // A summary file given as input is not overwritten by its own table either.
  Result r = run("summary " + runs[0] + " " + runs[1] + " --json --out " + (dir_ / "s.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string summary = slurp(dir_ / "s.json");
  r = run("summary " + (dir_ / "s.json").string() + " --json --out " + (dir_ / "s.json").string());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("is an input"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir_ / "s.json"), summary);
  // Beside the runs (not inside one) is fine.
  r = run("summary " + runs[0] + " --json --out " + (dir_ / "beside.json").string());
  EXPECT_EQ(r.status, 0) << r.err;
  // A folder of plots or a report is held to the same rule as a file: not inside a run directory
  // (nor its segments), which a new folder was.
  for (const auto& [command, out] : std::vector<std::pair<std::string, fs::path>>{
           {"plot", run0 / "plots"}, {"report", run0 / "segments" / "report"},
           {"report", dir_ / "into-segments" / ".." / "report"}, {"report", dir_ / "state"}}) {
    // (a link and '..' that lead into the run directory; a campaign folder's own folder name)
    if (!fs::exists(dir_ / "into-segments")) fs::create_directory_symlink(run0 / "segments", dir_ / "into-segments");
    r = run(command + " " + runs[0] + " --out " + out.string());
    EXPECT_EQ(r.status, 2) << command << " " << out << ": " << r.err;
    EXPECT_NE(r.err.find("is inside "), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
  EXPECT_FALSE(fs::exists(run0 / "report"));
}

// --out names a file to replace whole, but a FIFO or a device (/dev/null) is written to as it is,
// and a symbolic link's target is replaced, the link kept: each was replaced by a regular file,
// which as root turned /dev/null into one. '-' is standard output, '' and a file as a folder are
// refused by what they are.
TEST_F(AnalyzeCli, OutWritesThroughLinksAndIntoFifos) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const Result plain = run("summary " + runs[0] + " --no-correlation --csv");
  ASSERT_EQ(plain.status, 0) << plain.err;
  ASSERT_FALSE(plain.out.empty());
  const fs::path fifo = dir_ / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  // (Its reading end open first, so that the writer never waits, and reads what fits in the pipe.)
  const int read_end = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK);
  ASSERT_GE(read_end, 0);
  Result r = run("summary " + runs[0] + " --no-correlation --csv --out " + fifo.string());
  std::string read_back(1 << 16, '\0');
  const ssize_t got = ::read(read_end, read_back.data(), read_back.size());
  ::close(read_end);
  read_back.resize(got > 0 ? static_cast<std::size_t>(got) : 0);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(read_back, plain.out);
  EXPECT_TRUE(fs::is_fifo(fifo));
  std::ofstream(dir_ / "target.csv") << "old\n";
  fs::create_symlink("target.csv", dir_ / "link.csv");
  fs::create_symlink("new.csv", dir_ / "dangling.csv");
  for (const char* link : {"link.csv", "dangling.csv"}) {
    r = run("summary " + runs[0] + " --no-correlation --csv --out " + (dir_ / link).string());
    EXPECT_EQ(r.status, 0) << link << ": " << r.err;
    EXPECT_TRUE(fs::is_symlink(dir_ / link)) << link;
    EXPECT_EQ(slurp(dir_ / link), plain.out) << link;
  }
  EXPECT_EQ(slurp(dir_ / "target.csv"), plain.out);
  EXPECT_EQ(slurp(dir_ / "new.csv"), plain.out);
  r = run("summary " + runs[0] + " --no-correlation --csv --out -");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, plain.out);
  EXPECT_FALSE(fs::exists(fs::current_path() / "-"));  // (analyze runs in this process's directory)
  // This process's own stream is written through: `>> file` keeps what the file held (the file
  // was replaced by the shell's redirection target's new copy).
  std::ofstream(dir_ / "all.csv") << "before\n";
  ASSERT_EQ(std::system((std::string(GRANFLOW_ANALYZE_BINARY) + " summary " + runs[0] +
                         " --no-correlation --csv --out /dev/stdout >> " + (dir_ / "all.csv").string())
                            .c_str()),
            0);
  EXPECT_EQ(slurp(dir_ / "all.csv"), "before\n" + plain.out);
  // A link to /dev/stdout is the stream too (following it to the file stdout is redirected to,
  // the write replaced that file).
  fs::create_symlink("/dev/stdout", dir_ / "to-stdout");
  ASSERT_EQ(std::system((std::string(GRANFLOW_ANALYZE_BINARY) + " summary " + runs[0] +
                         " --no-correlation --csv --out " + (dir_ / "to-stdout").string() + " >> " +
                         (dir_ / "all.csv").string())
                            .c_str()),
            0);
  EXPECT_EQ(slurp(dir_ / "all.csv"), "before\n" + plain.out + plain.out);
  // Two summaries appended into one file read back (the second header is skipped).
  std::ofstream(dir_ / "bad-row.csv") << plain.out << "1,2,3\n";  // (a bad row is named by its line)
  r = run("summary " + (dir_ / "bad-row.csv").string() + " --csv");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("(line 3)"), std::string::npos) << r.err;
  std::ofstream(dir_ / "twice.csv") << plain.out << plain.out;
  r = run("summary " + (dir_ / "twice.csv").string() + " --csv");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, plain.out);  // (one row: the same run twice)
  // A descriptor that is not open is refused before the work; a closed standard output is a
  // failure, not a success with the output lost.
  r = run("summary " + runs[0] + " --no-correlation --csv --out /dev/fd/57");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("descriptor 57 is not open"), std::string::npos) << r.err;
  for (const char* out : {" --out -", ""}) {
    const int closed = std::system((std::string(GRANFLOW_ANALYZE_BINARY) + " summary " + runs[0] + " --no-correlation --csv" +
                                    out + " >&- 2>/dev/null")
                                       .c_str());
    EXPECT_EQ(WIFEXITED(closed) ? WEXITSTATUS(closed) : -1, 1) << out;
  }
  // A file replaced keeps its permissions (a private one stayed private only by chance).
  std::ofstream(dir_ / "private.csv") << "old\n";
  fs::permissions(dir_ / "private.csv", fs::perms::owner_read | fs::perms::owner_write);
  r = run("summary " + runs[0] + " --no-correlation --csv --out " + (dir_ / "private.csv").string());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(fs::status(dir_ / "private.csv").permissions() & fs::perms::all, fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_EQ(slurp(dir_ / "private.csv"), plain.out);
  fs::create_symlink("loop-b", dir_ / "loop-a");
  fs::create_symlink("loop-a", dir_ / "loop-b");
  r = run("summary " + runs[0] + " --no-correlation --csv --out " + (dir_ / "loop-a").string());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("a loop of symbolic links"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::is_symlink(dir_ / "loop-a") && fs::is_symlink(dir_ / "loop-b"));
  // A dangling link as a report's folder: the folder it names, held to the same rules before the
  // work (it failed after it, exit 1, renaming over the link).
  fs::create_symlink(fs::path(runs[0]) / "newplots", dir_ / "into-run");
  r = run("plot " + runs[0] + " --out " + (dir_ / "into-run").string());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("is inside run directory"), std::string::npos) << r.err;
  fs::create_symlink(dir_ / "new-report", dir_ / "to-new");
  r = run("report " + runs[0] + " --out " + (dir_ / "to-new").string());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::is_symlink(dir_ / "to-new"));
  EXPECT_TRUE(fs::exists(dir_ / "new-report" / "index.md"));
  r = run("report " + runs[0] + " --out -");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("writes a folder, not to standard output"), std::string::npos) << r.err;
  r = run("summary " + runs[0] + " --no-correlation --csv --out ''");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("--out '': name a file"), std::string::npos) << r.err;
  r = run("summary " + runs[0] + " --no-correlation --csv --out " + (dir_ / "target.csv" / "x").string());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("target.csv' is not a folder"), std::string::npos) << r.err;
}

// A campaign folder stands for its runs, in the campaign's order; a run without production
// samples yet is skipped with a note. The same table as from the runs named one by one.
TEST_F(AnalyzeCli, ACampaignFolderIsItsRuns) {
  const fs::path camp = dir_ / "camp";
  fs::create_directories(camp / "runs");
  const std::vector<std::string> runs = three_synthetic_runs(camp / "runs");
  { std::ofstream(camp / "campaign.json") << R"({"format": "granflow-campaign", "runs": [{"name": "run2"},
      {"name": "run0"}, {"name": "later"}, {"name": "run1"}]})"; }
  Result r = run("table " + camp.string() + " --format csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find(fmt::format("'{}' (run later of campaign '{}') is skipped: not started",
                                   (camp / "runs" / "later").string(), camp.string())),
            std::string::npos)
      << r.err;
  const Result one_by_one = run("table " + runs[2] + " " + runs[0] + " " + runs[1] + " --format csv");
  ASSERT_EQ(one_by_one.status, 0) << one_by_one.err;
  EXPECT_EQ(r.out, one_by_one.out);
  // The report keeps the notes with it: its index names the run it skipped.
  r = run("report " + camp.string() + " --out " + (dir_ / "report").string());
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string index = slurp(dir_ / "report" / "index.md");
  EXPECT_NE(index.find("Notes on the inputs"), std::string::npos) << index;
  EXPECT_NE(index.find("(run later of campaign"), std::string::npos) << index;
  // A run whose archive is damaged stops the analysis (it is not skipped as one not yet started).
  fs::create_directories(camp / "runs" / "later");
  { std::ofstream(camp / "runs" / "later" / "trajectory.h5") << "not HDF5"; }
  fs::copy_file(fs::path(runs[0]) / "run.ini", camp / "runs" / "later" / "run.ini");
  r = run("table " + camp.string() + " --format csv");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find((camp / "runs" / "later" / "trajectory.h5").string()), std::string::npos) << r.err;
  fs::remove_all(camp / "runs" / "later");
  // A run whose trajectory.h5 is missing, but not its segments (an incomplete copy), stops it too:
  // it was skipped as not started, a point gone from every table.
  fs::copy(runs[0], camp / "runs" / "later", fs::copy_options::recursive);
  fs::remove(camp / "runs" / "later" / "trajectory.h5");
  r = run("table " + camp.string() + " --format csv");  // (segments but no checkpoint: stopped before its first)
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("(run later of campaign '" + camp.string() + "') is skipped: not started"), std::string::npos)
      << r.err;
  fs::create_directories(camp / "runs" / "later" / "checkpoints");
  std::ofstream(camp / "runs" / "later" / "checkpoints" / "checkpoint.h5") << "a checkpoint";
  r = run("table " + camp.string() + " --format csv");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("(run later of campaign '" + camp.string() + "'): trajectory.h5 is missing, though the run has "
                       "checkpoints"),
            std::string::npos)
      << r.err;
  fs::remove_all(camp / "runs" / "later");
  // A damaged marker is named; a campaign with nothing to analyse yet says so.
  { std::ofstream(camp / "campaign.json") << R"({"format": "granflow-campaign", "runs": 3})"; }
  r = run("summary " + camp.string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("campaign.json' is damaged: \"runs\" is not a list"), std::string::npos) << r.err;
  { std::ofstream(camp / "campaign.json") << R"({"format": "granflow-campaign", "runs": [{"name": "later"}]})"; }
  r = run("summary " + camp.string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("none of the runs given has production samples yet"), std::string::npos) << r.err;
}

// A run that is not finished (its status.json says so) is named on stderr and rejected by the
// filter, from its directory and from a summary file written from it; a finished one is kept.
TEST_F(AnalyzeCli, AnUnfinishedRunIsNamedAndRejected) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const std::string all = runs[0] + " " + runs[1] + " " + runs[2];
  Result r = run("filter " + all);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.find("unfinished"), std::string::npos) << r.out;
  { std::ofstream(fs::path(runs[1]) / "status.json") << R"({"finished": false, "stage": "production", "step": 12000, "strain": 0.21})"; }
  r = run("filter " + all);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("reject  " + runs[1]), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("unfinished: stage production"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("warning: '" + runs[1] + "' is not finished (stage production"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("still running, or stopped: sim resume"), std::string::npos) << r.err;  // (no host: unknown)
  {  // Written on this machine: its lock tells running from stopped.
    char host[256] = {};
    ASSERT_EQ(::gethostname(host, sizeof host - 1), 0);
    std::ofstream(fs::path(runs[1]) / "status.json")
        << nlohmann::json{{"finished", false}, {"stage", "production"}, {"step", 12000}, {"strain", 0.21}, {"host", host}}.dump();
    Result here = run("filter " + runs[1]);
    EXPECT_NE(here.out.find("samples so far; stopped: sim resume " + runs[1]), std::string::npos) << here.out;
    const int fd = ::open((fs::path(runs[1]) / ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
    here = run("filter " + runs[1]);
    ::close(fd);
    EXPECT_NE(here.out.find("samples so far; still running (a process holds its lock)"), std::string::npos) << here.out;
    fs::remove(fs::path(runs[1]) / ".lock");
  }
  r = run("summary " + all + " --json --out " + (dir_ / "s.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("filter " + (dir_ / "s.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("unfinished: stage production"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("reject  " + runs[0]), std::string::npos) << r.out;
  r = run("summary " + all + " --csv --out " + (dir_ / "s.csv").string());
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("filter " + (dir_ / "s.csv").string());
  EXPECT_NE(r.out.find("unfinished: stage production"), std::string::npos) << r.out;
  // Without a status.json that can be read (a copy without it, or damaged), a run is judged by
  // whether its samples cover the production strain its run.ini asks for (a missing one was taken
  // as finished, a damaged one as unfinished).
  fs::remove(fs::path(runs[1]) / "status.json");
  { std::ofstream(fs::path(runs[2]) / "status.json") << "{\"finished\": tr"; }
  r = run("filter " + all);
  ASSERT_EQ(r.status, 0) << r.err;
  for (const auto& [dir, why] : std::vector<std::pair<std::string, std::string>>{
           {runs[1], "it has no status.json"}, {runs[2], "its status.json cannot be read"}}) {
    EXPECT_NE(r.out.find("reject  " + dir), std::string::npos) << r.out;
    EXPECT_NE(r.err.find("'" + dir + "' is not finished (" + why), std::string::npos) << r.err;
  }
  EXPECT_NE(r.err.find("and its 64 samples cover a production strain of 0.032 of the 0.3 its run.ini asks for"),
            std::string::npos)
      << r.err;
  // 64 samples 5e-4 apart, without a status.json: all of a production of 0.032, one short of 0.0325.
  const auto filter_copy_without_status = [&](const std::string& name, double production_strain) {
    granflow::testing::SyntheticRun copy;
    copy.p.grains = 60;
    copy.p.production_strain = production_strain;
    granflow::testing::write_synthetic_run(dir_ / name, copy);
    fs::remove(dir_ / name / "status.json");
    return run("filter " + (dir_ / name).string());
  };
  r = filter_copy_without_status("copied", 0.032);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("keep    " + (dir_ / "copied").string()), std::string::npos) << r.out;
  EXPECT_EQ(r.err.find("not finished"), std::string::npos) << r.err;
  r = filter_copy_without_status("short", 0.0325);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("reject  " + (dir_ / "short").string()), std::string::npos) << r.out;
}

// A run resumed with a changed mu-p during its production (its trajectory.h5's parameter history)
// is named on stderr and rejected by the filter, also from a summary file. A change that every
// sample follows is not: here one made at the checkpoint that ends the pre-strain, whose stage is
// already "production" (Simulation::enter), before the first sample.
TEST_F(AnalyzeCli, ARunWhoseParametersChangedInProductionIsNamedAndRejected) {
  const auto run_with = [&](const std::string& name, std::int64_t first_sample_step, std::uint64_t seed) {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.p.mu_p = 0.5;
    s.p.seed = seed;  // (two runs, not one given twice)
    s.noise_seed = 10 + seed;
    s.first_sample_step = first_sample_step;
    s.parameter_history = R"([{"after":"0.5","before":"0.3","key":"mu-p","stage":"production","step":1234}])";
    granflow::testing::write_synthetic_run(dir_ / name, s);
    return (dir_ / name).string();
  };
  const std::string mixed = run_with("mixed", 1000, 1), clean = run_with("clean", 1235, 2);
  Result r = run("filter " + mixed + " " + clean);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("reject  " + mixed), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("parameters changed during production: mu-p 0.3 -> 0.5 at step 1234"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("keep    " + clean), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("'" + mixed + "' was resumed with changed parameters during its production"), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find(clean), std::string::npos) << r.err;
  r = run("summary " + mixed + " " + clean + " --no-correlation");  // (the text table says it too)
  ASSERT_EQ(r.status, 0) << r.err;
  const auto row_of = [&](const std::string& name) {  // (named less the folder they share, said above)
    const auto at = r.out.find("\n" + name + " ");
    return at == std::string::npos ? std::string() : r.out.substr(at + 1, r.out.find('\n', at + 1) - at - 1);
  };
  EXPECT_EQ(r.out.rfind("runs in " + dir_.string() + "/:\n", 0), 0u) << r.out;
  const std::string note = "parameters changed in production";
  EXPECT_EQ(row_of("mixed").rfind(note), row_of("mixed").size() - note.size()) << r.out;
  EXPECT_EQ(row_of("clean").find(note), std::string::npos) << r.out;
  EXPECT_FALSE(row_of("clean").empty()) << r.out;
  for (const char* format : {"json", "csv"}) {  // (a summary keeps it, in either format)
    const std::string file = (dir_ / (std::string("s.") + format)).string();
    r = run("summary " + mixed + " " + clean + " --no-correlation --" + format + " --out " + file);
    ASSERT_EQ(r.status, 0) << r.err;
    r = run("filter " + file);
    EXPECT_NE(r.out.find("parameters changed during production: mu-p 0.3 -> 0.5 at step 1234"), std::string::npos)
        << format << ": " << r.out;
    EXPECT_NE(r.out.find("keep    " + clean), std::string::npos) << format << ": " << r.out;
  }
}

// --out FILE naming a folder: bad input (exit 2) named before any run is read, not a failed rename
// after the work (exit 1).
TEST_F(AnalyzeCli, AnOutFileThatIsAFolderIsRefused) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  fs::create_directory(dir_ / "folder");
  for (const std::string c : {"summary", "fit", "filter", "exponents", "table", "phase"}) {
    const Result r = run(c + " " + runs[0] + " --out " + (dir_ / "folder").string());
    EXPECT_EQ(r.status, 2) << c << ": " << r.err;
    EXPECT_NE(r.err.find("is a folder: --out names the file to write"), std::string::npos) << c << ": " << r.err;
    EXPECT_TRUE(fs::is_empty(dir_ / "folder")) << c;
  }
}

// A summary file edited by hand into values no run can have is refused by name (it was taken:
// a negative error made the whole b fit unweighted, I <= 0 dropped the row quietly).
TEST_F(AnalyzeCli, ImpossibleSummaryValuesAreRefused) {
  const std::string committed = std::string(GRANFLOW_SOURCE_DIR) + "/data/results/quick/summary.json";
  const nlohmann::json rows = nlohmann::json::parse(slurp(committed));
  ASSERT_TRUE(rows.is_array() && !rows.empty());
  for (const auto& [field, value] : std::vector<std::pair<std::string, double>>{
           {"lever_error", -0.1}, {"inertial_number", 0.0}, {"inertial_number", -0.1}, {"mu_p", -0.3},
           {"inertial_number_target", 0.0}, {"eps_v_error", -1.0}, {"lever", -2.0}, {"phi", 1.7},
           {"sliding_fraction", 1.5}, {"lever_sliding", 0.0}}) {
    nlohmann::json edited = rows;
    edited[0][field] = value;
    const fs::path file = dir_ / "edited.json";
    std::ofstream(file) << edited.dump();
    const Result r = run("exponents " + file.string());
    EXPECT_EQ(r.status, 2) << field << " = " << value;
    EXPECT_NE(r.err.find("summary field '" + field + "'"), std::string::npos) << field << ": " << r.err;
    EXPECT_EQ(r.out, "") << field;
  }
  // A curve out of order is refused, naming the entry (reversed, it fitted to eps_v = 5.7e-283).
  {
    nlohmann::json edited = rows;
    ASSERT_TRUE(edited[0].contains("correlation"));
    auto& eps = edited[0]["correlation"]["eps"];
    std::reverse(eps.begin(), eps.end());
    const fs::path file = dir_ / "reversed.json";
    std::ofstream(file) << edited.dump();
    const Result r = run("exponents " + file.string());
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_NE(r.err.find("malformed correlation curve (eps is not increasing from 0 at entry 1"), std::string::npos)
        << r.err;
  }
  // The committed file itself is taken; runs the filter rejects are counted on stderr.
  const Result ok = run("exponents " + committed);
  EXPECT_EQ(ok.status, 0) << ok.err;
  EXPECT_EQ(ok.err, "");
  const Result strict = run("exponents " + committed + " --shear-band-threshold 0");
  EXPECT_EQ(strict.status, 0) << strict.err;
  EXPECT_NE(strict.err.find(fmt::format("{} of {} runs failed the filter and are left out: none is left", rows.size(),
                                        rows.size())),
            std::string::npos)
      << strict.err;
}

// A bit flipped in a sealed segment (the disk, a bad copy) stops analyze, naming the segment and
// the dataset, before it enters C(eps) or an average (an acceptance test: one velocity set to
// 1e3 gave C(0) = 8.44 with exit 0); --no-verify reads the data as they are.
TEST_F(AnalyzeCli, DamagedSealedDataAreRefusedUnlessNotVerified) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const Result before = run("summary " + runs[0] + " --json");
  ASSERT_EQ(before.status, 0) << before.err;
  const fs::path seg = fs::path(runs[0]) / granflow::segment_name(0);
  const haddr_t chunk = granflow::testing::first_chunk_address(seg, "/particles/bulk/velocity/value");
  ASSERT_NE(chunk, HADDR_UNDEF);
  granflow::testing::corrupt_byte(seg, chunk + 100);
  for (const std::string command : {"summary", "autocorr", "fit", "exponents", "table"}) {
    const Result r = run(command + " " + runs[0]);
    EXPECT_EQ(r.status, 2) << command << ": " << r.err;
    EXPECT_NE(r.err.find(granflow::segment_name(0) + " /particles/bulk/velocity/value"), std::string::npos)
        << command << ": " << r.err;
    EXPECT_NE(r.err.find(runs[0]), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--no-verify"), std::string::npos) << r.err;
    EXPECT_EQ(r.out, "") << command;
  }
  const Result as_is = run("summary " + runs[0] + " --json --no-verify");
  EXPECT_EQ(as_is.status, 0) << as_is.err;
  EXPECT_EQ(run("autocorr " + runs[0] + " --no-verify").status, 0);
  // The other runs are untouched and pass.
  EXPECT_EQ(run("summary " + runs[1] + " " + runs[2]).status, 0);
  // As sim status --verify: the checksums' kind removed from a segment whose datasets carry them
  // is damage, not a segment sealed before checksums (a second acceptance test turned the check
  // off so).
  granflow::testing::remove_checksum_kind(seg);
  const Result no_kind = run("summary " + runs[0]);
  EXPECT_EQ(no_kind.status, 2) << no_kind.err;
  EXPECT_NE(no_kind.err.find("granflow_checksum_kind is missing"), std::string::npos) << no_kind.err;
  // Two segments swapped: each matches its own checksums, but their frame steps do not follow.
  granflow::testing::SyntheticRun multi;
  multi.p.grains = 60;
  multi.frames = 400;
  multi.frame_strain = 2e-4;
  multi.segment_frames = 100;
  const fs::path m = dir_ / "multi";
  granflow::testing::write_synthetic_run(m, multi);
  ASSERT_EQ(run("summary " + m.string() + " --no-correlation").status, 0);
  fs::rename(m / granflow::segment_name(1), m / "swap.h5");
  fs::rename(m / granflow::segment_name(2), m / granflow::segment_name(1));
  fs::rename(m / "swap.h5", m / granflow::segment_name(2));
  const Result swapped = run("summary " + m.string() + " --no-correlation");
  EXPECT_EQ(swapped.status, 2) << swapped.err;
  EXPECT_NE(swapped.err.find("out of step order"), std::string::npos) << swapped.err;
}

// The check of sealed data stops where its `stop` says, before the next segment (sim resume
// --verify on a signal): the segments checked so far are counted, damage in one of them is still
// found, and a segment it did not reach is not read.
TEST_F(AnalyzeCli, TheSealedDataCheckStopsBeforeTheNextSegmentWhenAsked) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 30;
  s.frames = 64;
  s.segment_frames = 16;  // four segments
  const fs::path run_dir = dir_ / "segmented";
  granflow::testing::write_synthetic_run(run_dir, s);
  const granflow::TrajectoryReader reader(run_dir);
  const auto frames = reader.segment_frames(), samples = reader.segment_samples();
  ASSERT_EQ(frames.size(), 4u);
  const auto stop_at_call = [](int n) {
    return [n, calls = 0]() mutable { return ++calls >= n; };
  };
  granflow::SealedDataVerdict v = granflow::verify_sealed_segments(run_dir, frames, samples, "", stop_at_call(3));
  EXPECT_TRUE(v.interrupted);
  EXPECT_EQ(v.segments, 2);  // (asked before segments 0, 1 and 2: stopped before 2)
  EXPECT_TRUE(v.ok());
  nlohmann::json j;
  v.add_to(j);
  EXPECT_EQ(j.at("verified"), false) << "an interrupted check has not verified the run";
  v = granflow::verify_sealed_segments(run_dir, frames, samples, "", stop_at_call(100));
  EXPECT_FALSE(v.interrupted);
  EXPECT_EQ(v.segments, 4);
  // Damage in segment 3, which a check stopped before it does not reach; then in segment 0.
  for (const std::int64_t damaged : {3, 0}) {
    const fs::path seg = run_dir / granflow::segment_name(damaged);
    const haddr_t chunk = granflow::testing::first_chunk_address(seg, "/particles/bulk/velocity/value");
    ASSERT_NE(chunk, HADDR_UNDEF);
    granflow::testing::corrupt_byte(seg, chunk + 8);
    v = granflow::verify_sealed_segments(run_dir, frames, samples, "", stop_at_call(3));
    EXPECT_EQ(v.ok(), damaged == 3) << "segment " << damaged;
    EXPECT_TRUE(v.interrupted);
    EXPECT_FALSE(granflow::verify_sealed_segments(run_dir, frames, samples, "").ok());
  }
}

// A link to a run's trajectory.h5 (a folder of links to archived runs), given as the file or as
// the folder holding it, reads the run it points to: its segments are checked where they are
// (they were looked for beside the link, exit 2), and the values are the run's own.
TEST_F(AnalyzeCli, ALinkToATrajectoryReadsTheRunItPointsTo) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 60;
  s.frames = 48;
  s.segment_frames = 16;  // three segments
  const fs::path run_dir = dir_ / "archive" / "run";
  granflow::testing::write_synthetic_run(run_dir, s);
  fs::create_directories(dir_ / "links");
  fs::create_symlink("../archive/run/trajectory.h5", dir_ / "links" / "trajectory.h5");
  fs::create_symlink(run_dir / "trajectory.h5", dir_ / "run.h5");
  const auto values = [&](const fs::path& input) {
    const Result r = run("summary " + input.string() + " --json");
    EXPECT_EQ(r.status, 0) << input << ": " << r.err;
    nlohmann::json j = nlohmann::json::parse(r.out.empty() ? "[{}]" : r.out).at(0);
    j.erase("run");
    j.erase("source");
    return j;
  };
  const nlohmann::json own = values(run_dir);
  ASSERT_TRUE(own.contains("mu")) << own;
  EXPECT_EQ(values(dir_ / "links"), own);
  EXPECT_EQ(values(dir_ / "links" / "trajectory.h5"), own);
  EXPECT_EQ(values(dir_ / "run.h5"), own);
  const auto curve = [&](const fs::path& input) {
    const fs::path csv = dir_ / "c.csv";
    const Result r = run("autocorr " + input.string() + " --out " + csv.string());
    EXPECT_EQ(r.status, 0) << input << ": " << r.err;
    std::string text = slurp(csv);
    const auto at = text.find("# run:");  // (the one line that names the input)
    if (at != std::string::npos) text.erase(at, text.find('\n', at) - at);
    return text;
  };
  EXPECT_EQ(curve(dir_ / "links"), curve(run_dir));
  EXPECT_FALSE(curve(run_dir).empty());
}

// The text summary names each run in full but for the folders all share (said above it): names
// cut to 28 characters made runs of two seeds' folders look the same.
TEST_F(AnalyzeCli, TheTextSummaryTellsRunsInLongPathsApart) {
  const std::string deep = "a_folder_with_a_rather_long_name/production_runs";
  std::vector<std::string> names;
  for (int seed : {1, 2}) {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.p.seed = static_cast<std::uint64_t>(seed);
    const fs::path run_dir = dir_ / fmt::format("seed{}", seed) / deep / "mu0.3_I0.1";
    granflow::testing::write_synthetic_run(run_dir, s);
    names.push_back(run_dir.string());
  }
  const Result r = run("summary " + names[0] + " " + names[1] + " --no-correlation");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.rfind("runs in " + dir_.string() + "/:\n", 0), 0u) << r.out;
  for (int seed : {1, 2})
    EXPECT_NE(r.out.find(fmt::format("\nseed{}/{}/mu0.3_I0.1 ", seed, deep)), std::string::npos) << r.out;
  // The same with a trailing '/' and a '..' step: the paths are compared as the folders they name.
  const Result odd = run("summary " + names[0] + "/ " + (dir_ / "seed2" / deep / ".." / "production_runs" / "mu0.3_I0.1").string() +
                         " --no-correlation");
  ASSERT_EQ(odd.status, 0) << odd.err;
  EXPECT_EQ(odd.out.rfind("runs in " + dir_.string() + "/:\n", 0), 0u) << odd.out;
  for (int seed : {1, 2})
    EXPECT_NE(odd.out.find(fmt::format("\nseed{}/{}/mu0.3_I0.1 ", seed, deep)), std::string::npos) << odd.out;
  const Result one = run("summary " + names[0] + " --no-correlation");  // (one run: its name as given)
  ASSERT_EQ(one.status, 0) << one.err;
  EXPECT_NE(one.out.find("\n" + names[0] + " "), std::string::npos) << one.out;
}

// Runs of one mu_p that differ in N, Delta or e are named before their fits mix them (they were
// fitted together without a word); runs that differ in I and seed only are not.
TEST_F(AnalyzeCli, RunsOfOneMuPThatAreDifferentSystemsAreNamed) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  Result r = run("exponents " + runs[0] + " " + runs[1] + " " + runs[2]);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("differ in"), std::string::npos) << r.err;
  granflow::testing::SyntheticRun s;
  s.p.grains = 120;
  s.p.restitution = 0.5;
  s.p.inertial_number = 8e-3;
  s.frames = 400;
  s.frame_strain = 8e-4;
  s.lever = 0.5;
  granflow::testing::write_synthetic_run(dir_ / "bigger", s);
  const std::string all = runs[0] + " " + runs[1] + " " + runs[2] + " " + (dir_ / "bigger").string();
  for (const std::string command : {"exponents", "table", "phase", "fit --collapse"}) {
    r = run(command + " " + all);
    EXPECT_EQ(r.status, 0) << command << ": " << r.err;
    EXPECT_NE(r.err.find("warning: the 4 runs at mu_p = 0.3 differ in grains (60, 120) and restitution (0.1, 0.5): "
                         "their fits and tables mix different systems"),
              std::string::npos)
        << command << ": " << r.err;
  }
  r = run("fit " + all);  // (one fit per run: nothing mixed)
  EXPECT_EQ(r.err.find("differ in"), std::string::npos) << r.err;
  r = run("report " + all + " --out " + (dir_ / "report").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(slurp(dir_ / "report" / "index.md").find("differ in grains (60, 120)"), std::string::npos);
}

// Two different runs (other seeds) with bit-identical samples hold the same data, as a segment
// copied from one run into another leaves them (its checksums verify): said, where the two were
// counted as independent points without a word.
TEST_F(AnalyzeCli, DifferentRunsWithTheSameSamplesAreNamed) {
  std::vector<std::string> runs;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    granflow::testing::SyntheticRun s;
    s.p.grains = 60;
    s.p.seed = seed;
    s.noise_seed = seed == 3 ? 99 : 7;  // (runs 1 and 2: the same data)
    const fs::path d = dir_ / fmt::format("seed{}", seed);
    granflow::testing::write_synthetic_run(d, s);
    runs.push_back(d.string());
  }
  const Result r = run("summary " + runs[0] + " " + runs[1] + " " + runs[2] + " --no-correlation");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find(fmt::format("'{}' and '{}' have bit-identical samples", runs[0], runs[1])), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find(runs[2]), std::string::npos) << r.err;
  // The same system and samples written with another frame strain (another parameter hash) is the
  // same run, counted once.
  granflow::testing::SyntheticRun again;
  again.p.grains = 60;
  again.p.seed = 1;
  again.p.frame_strain = 2e-3;
  again.noise_seed = 7;
  const fs::path other_frames = dir_ / "seed1-other-frames";
  granflow::testing::write_synthetic_run(other_frames, again);
  const Result once = run("summary " + runs[0] + " " + other_frames.string() + " --no-correlation --json");
  ASSERT_EQ(once.status, 0) << once.err;
  EXPECT_EQ(nlohmann::json::parse(once.out).size(), 1u) << once.out;
  EXPECT_NE(once.err.find("is the same run as"), std::string::npos) << once.err;
}

// A summary CSV with a column of the user's own (before or after ours) reads as without it (it
// was refused: "column user is 'x', not a number"); one written without correlation reads back
// as it was written (its empty fit_ok was read as a failed fit).
TEST_F(AnalyzeCli, ASummaryCsvWithAColumnOfTheUsersOwnReadsBack) {
  const std::vector<std::string> runs = three_synthetic_runs(dir_);
  const fs::path csv = dir_ / "s.csv";
  ASSERT_EQ(run("summary " + runs[0] + " " + runs[1] + " --no-correlation --csv --out " + csv.string()).status, 0);
  const std::string written = slurp(csv);
  Result r = run("summary " + csv.string() + " --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, written);
  std::istringstream lines(written);
  std::string edited, line;
  for (int k = 0; std::getline(lines, line); ++k) edited += (k == 0 ? "user," : "x,") + line + (k == 0 ? ",note2" : ",y") + "\n";
  std::ofstream(dir_ / "edited.csv") << edited;
  r = run("summary " + (dir_ / "edited.csv").string() + " --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, written);
  // A column named as one of ours, added by hand, is ambiguous: refused (the last one won).
  std::istringstream again(written);
  std::string twice;
  for (int k = 0; std::getline(again, line); ++k) twice += line + (k == 0 ? ",mu" : ",99") + "\n";
  std::ofstream(dir_ / "twice.csv") << twice;
  r = run("summary " + (dir_ / "twice.csv").string() + " --csv");
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("column 'mu' is named twice"), std::string::npos) << r.err;
  // A bad row of a JSON summary is named by its place and run.
  ASSERT_EQ(run("summary " + runs[0] + " " + runs[1] + " --no-correlation --json --out " + (dir_ / "s.json").string()).status, 0);
  nlohmann::json rows = nlohmann::json::parse(slurp(dir_ / "s.json"));
  rows[1]["mu_p"] = -1;
  std::ofstream(dir_ / "bad.json") << rows.dump();
  r = run("summary " + (dir_ / "bad.json").string());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("(row 2, run " + rows[1]["source"].get<std::string>() + ")"), std::string::npos) << r.err;
}

// HDF5 reads HDF5_VDS_PREFIX once, when it starts, and takes every segment from under it first:
// analyze drops it before HDF5 starts, so a run's frames are its own, not those of another run of
// the same shape under the prefix (it was unset only in main, after a static object had started
// HDF5: C(eps) and C~ were the other run's beside this run's own means, exit 0; a user test).
TEST_F(AnalyzeCli, HDF5VdsPrefixNeverBringsAnotherRunsFrames) {
  granflow::testing::SyntheticRun s;
  s.p.grains = 60;
  s.frames = 64;
  const fs::path own = dir_ / "own", other = dir_ / "other";
  granflow::testing::write_synthetic_run(own, s);
  s.noise_seed = 99;  // (the same shape, other velocities)
  s.p.seed = 2;
  granflow::testing::write_synthetic_run(other, s);
  const Result alone = run("autocorr " + own.string());
  const Result theirs = run("autocorr " + other.string());
  ASSERT_EQ(alone.status, 0) << alone.err;
  ASSERT_EQ(theirs.status, 0) << theirs.err;
  ASSERT_NE(alone.out, theirs.out);
  const Result summary = run("summary --json " + own.string());
  ASSERT_EQ(summary.status, 0) << summary.err;
  ASSERT_EQ(::setenv("HDF5_VDS_PREFIX", other.c_str(), 1), 0);
  const Result prefixed = run("autocorr " + own.string());
  const Result prefixed_summary = run("summary --json " + own.string());
  ::unsetenv("HDF5_VDS_PREFIX");
  ASSERT_EQ(prefixed.status, 0) << prefixed.err;
  EXPECT_EQ(prefixed.out, alone.out);
  EXPECT_NE(prefixed.err.find("analyze: warning: HDF5_VDS_PREFIX=" + other.string() + " is ignored"), std::string::npos)
      << prefixed.err;
  ASSERT_EQ(prefixed_summary.status, 0) << prefixed_summary.err;
  EXPECT_EQ(nlohmann::json::parse(prefixed_summary.out).dump(), nlohmann::json::parse(summary.out).dump());
}
