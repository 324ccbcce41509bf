// The `analyze` command: a thin front over the analysis library (DESIGN.md §9). Every input is
// read and checked before anything is written, so a bad input leaves no partial output.
#include <fmt/format.h>
#include <unistd.h>

#include <cmath>

#include <boost/program_options.hpp>
#include <iostream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "error.hpp"
#include "granflow/version.hpp"
#include "inputs.hpp"
#include "output.hpp"
#include "parameter_options.hpp"
#include "plots.hpp"
#include "report.hpp"
#include "tables.hpp"
#include "run_directory.hpp"
#include "trajectory_store.hpp"

namespace po = boost::program_options;
using namespace granflow;
using namespace granflow::analyze;

namespace {

const char* kUsage = R"(usage: analyze <command> RUN... [options]

commands:
  summary    RUN... [--json|--csv]           one row per run, with standard errors and stationarity
  autocorr   RUN [--out FILE] [--direct]     C(eps), C~(eps) and origins per lag (CSV)
  fit        RUN... [--nu X|free] [--collapse] [--max-strain 0.01]
  filter     RUN...                          keep/reject with the reason
  exponents  RUN...                          b, c, d, alpha_mu (and mu_c) per mu_p
  phase      RUN...                          I_c(mu_p) where D_slid/D_coll = 1
  table      RUN... [--format md|csv|tex]    the paper's Tables I and II, ours beside
  plot       RUN... --out DIR                PNG pictures (gnuplot)
  report     RUN... --out DIR                all of the above into one folder

RUN is a run directory, its trajectory.h5, a campaign folder (its runs), or a summary file (.json
or .csv) written by `analyze summary`. `analyze <command> --help` lists a command's options;
`analyze --version` gives the version.
)";

struct Parsed {
  po::variables_map vm;
  std::vector<std::string> inputs;
};

Parsed parse(const std::string& command, const std::vector<std::string>& args, po::options_description& desc) {
  desc.add_options()("help,h", "show this help");
  po::options_description all;  // (the runs: positional, not listed in the help)
  all.add(desc).add_options()("inputs", po::value<std::vector<std::string>>(), "runs");
  po::positional_options_description pos;
  pos.add("inputs", -1);
  Parsed p;
  po::command_line_parser parser(args);
  parser.options(all).positional(pos).style(kCommandLineStyle);
  po::store(run_command_line(parser, desc), p.vm);
  po::notify(p.vm);
  if (p.vm.count("inputs")) p.inputs = p.vm["inputs"].as<std::vector<std::string>>();
  (void)command;
  return p;
}

void add_fit_options(po::options_description& d) {
  d.add_options()("nu", po::value<std::string>()->default_value("1.1"), "nu of the fit: a number, or 'free'")(
      "max-strain", po::value<double>()->default_value(0.01, "0.01"), "fit C~ on 0 < eps <= this")(
      "max-lag", po::value<long>()->default_value(-1), "largest lag in frames (-1: half the series)");
}

// `filter` itself lists every run with its verdict, so --include-rejected means nothing there.
void add_filter_options(po::options_description& d, bool with_include_rejected = true) {
  d.add_options()("shear-band-threshold", po::value<double>()->default_value(kShearBandThreshold, fmt::format("{}", kShearBandThreshold)),
                  "reject shear-band score s above this")(
      "resonance-threshold", po::value<double>()->default_value(kWallResonanceThreshold, fmt::format("{}", kWallResonanceThreshold)),
      "reject wall-resonance score RMS(O) I above this")(
      "max-drift", po::value<double>(), "also reject runs whose stationarity score exceeds this");
  if (with_include_rejected)
    d.add_options()("include-rejected", "let runs that fail the filter enter exponents and tables");
}

void add_exponent_options(po::options_description& d) {
  d.add_options()("i-min", po::value<double>()->default_value(0.0, "0"), "smallest I for b, c, d")(
      "i-max", po::value<double>()->default_value(1e300, "1e300: none"), "largest I for b, c, d")(
      "alpha-i-min", po::value<double>()->default_value(std::pow(10.0, -2.5), "10^-2.5 = 0.0031623"),
      "smallest I for alpha_mu (a plain number)")(
      "rolling-mu-p", po::value<double>()->default_value(1.0, "1"),
      "runs with D_slid < D_coll at mu_p >= this are 'rolling', below it 'frictionless'");
}

// --max-lag: -1 (half the series) or a lag >= 0 in frames; -5 is a typing error, not -1.
long checked_max_lag(const po::variables_map& vm) {
  const long lag = vm["max-lag"].as<long>();
  if (lag < -1 || lag == 0)
    throw InputError(fmt::format("--max-lag {}: give a lag >= 1 in frames, or -1 for half the series", lag));
  return lag;
}

FitOptions fit_options(const po::variables_map& vm) {
  FitOptions f;
  if (vm.count("max-strain")) {
    f.max_strain = vm["max-strain"].as<double>();
    if (!(f.max_strain > 0) || !std::isfinite(f.max_strain))
      throw InputError(fmt::format("--max-strain {}: it must be a positive (finite) strain", f.max_strain));
  }
  if (vm.count("nu")) {
    const std::string nu = vm["nu"].as<std::string>();
    if (nu == "free") {
      f.nu_free = true;
    } else {
      try {
        std::size_t used = 0;
        f.nu = std::stod(nu, &used);
        if (used != nu.size() || !(f.nu > 0) || !std::isfinite(f.nu)) throw std::invalid_argument(nu);
      } catch (const std::exception&) {
        throw InputError(fmt::format("--nu '{}' is neither a positive number nor 'free'", nu));
      }
    }
  }
  return f;
}

LoadOptions load_options(const po::variables_map& vm, bool correlate) {
  LoadOptions l;
  l.correlate = correlate;
  l.verify = !vm.count("no-verify");
  l.fit = fit_options(vm);
  if (vm.count("max-lag")) l.autocorr.max_lag = checked_max_lag(vm), l.max_lag_given = !vm["max-lag"].defaulted();
  return l;
}

FilterOptions filter_options(const po::variables_map& vm) {
  FilterOptions f;
  f.shear_band_threshold = vm["shear-band-threshold"].as<double>();
  f.resonance_threshold = vm["resonance-threshold"].as<double>();
  if (vm.count("max-drift")) f.max_drift = vm["max-drift"].as<double>();
  // Scores are >= 0: a negative threshold would reject every run, and NaN would keep every one.
  for (const auto& [name, value] : {std::pair<const char*, double>{"shear-band-threshold", f.shear_band_threshold},
                                    {"resonance-threshold", f.resonance_threshold}, {"max-drift", f.max_drift}})
    if (!(value >= 0)) throw InputError(fmt::format("--{} {}: a threshold must be a number >= 0", name, value));
  return f;
}

ExponentOptions exponent_options(const po::variables_map& vm) {
  ExponentOptions e;
  e.i_min = vm["i-min"].as<double>();
  e.i_max = vm["i-max"].as<double>();
  e.alpha_i_min = vm["alpha-i-min"].as<double>();
  e.regimes.rolling_mu_p = vm["rolling-mu-p"].as<double>();
  // (A range that holds no I, or a negative bound, fits nothing: say so instead of "0 points".)
  for (const auto& [name, value] : {std::pair<const char*, double>{"i-min", e.i_min}, {"i-max", e.i_max},
                                    {"alpha-i-min", e.alpha_i_min}, {"rolling-mu-p", e.regimes.rolling_mu_p}})
    if (!(value >= 0)) throw InputError(fmt::format("--{} {}: it must be a number >= 0", name, value));
  if (!(e.i_min < e.i_max))
    throw InputError(fmt::format("--i-min {} is not below --i-max {}: no I lies between them", e.i_min, e.i_max));
  return e;
}

// The command's runs, each counted once: a run given again is named on stderr (drop_repeated_runs).
// `notes`, if given, gets them too (the report keeps them in its index).
std::vector<RunRecord> load_runs(const std::string& command, const std::vector<std::string>& inputs,
                                 const LoadOptions& o, std::vector<std::string>* notes = nullptr) {
  std::vector<std::string> said;
  std::vector<RunRecord> runs;
  {
    ProgressLine progress("analyze " + command, ::isatty(STDERR_FILENO) != 0, std::cerr,
                          terminal_width());  // (erased before the notes)
    LoadOptions shown = o;
    shown.progress = &progress;
    runs = load_inputs(inputs, shown, &said);
  }
  for (const std::string& note : said) std::cerr << fmt::format("analyze {}: warning: {}\n", command, note);
  if (notes) *notes = said;
  return runs;
}

// Prints `text`, or writes it atomically to --out FILE (a closed standard output is an IoError).
void emit(const po::variables_map& vm, const std::vector<std::string>& inputs, const std::string& text) {
  write_output_file(vm.count("out") ? vm["out"].as<std::string>() : "-", text, inputs);
}

int run(const std::string& command, const std::vector<std::string>& args) {
  po::options_description desc("analyze " + command);
  const bool out_dir = command == "plot" || command == "report";
  desc.add_options()("out", po::value<std::string>()->value_name(out_dir ? "DIR" : "FILE"),
                     out_dir ? "folder to create (new or empty)" : "write to FILE instead of standard output")(
      "no-verify", "do not check the runs' sealed segments against their checksums first (faster; damage then "
                   "enters the results)");
  if (command == "summary") {
    desc.add_options()("json", "JSON output")("csv", "CSV output")(
        "no-correlation", "skip the autocorrelation and fit (no eps_v; faster)");
    add_fit_options(desc);
  } else if (command == "autocorr") {
    desc.add_options()("direct", "the direct O(T^2) sum instead of the FFT (a check)")(
        "max-lag", po::value<long>()->default_value(-1), "largest lag in frames (-1: half the series)");
  } else if (command == "fit") {
    desc.add_options()("collapse", "one fit per mu_p: shared eta (and nu), one eps_v per run")("json", "JSON output");
    add_fit_options(desc);
    add_filter_options(desc);
  } else if (command == "filter") {
    desc.add_options()("json", "JSON output");
    add_filter_options(desc, false);
  } else if (command == "phase") {
    // (The crossing of D_slid/D_coll = 1 needs no fit of C~ and no range of I: only the filter.)
    add_filter_options(desc);
    desc.add_options()("json", "JSON output");
  } else if (command == "exponents" || command == "table" || command == "plot" || command == "report") {
    add_fit_options(desc);
    add_filter_options(desc);
    add_exponent_options(desc);
    if (command == "exponents") desc.add_options()("json", "JSON output");
    if (command == "table")
      desc.add_options()("format", po::value<std::string>()->default_value("md"), "md, csv or tex")(
          "which", po::value<std::string>()->default_value("both"), "1, 2 or both")(
          "paper-dir", po::value<std::string>(), "folder of the paper's table1.csv and table2.csv");
  } else {
    throw InputError(fmt::format("unknown command '{}'\n{}", command, kUsage));
  }
  const Parsed p = parse(command, args, desc);
  const po::variables_map& vm = p.vm;
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return kExitOk;
  }
  if (p.inputs.empty()) throw InputError("no RUN given");
  if (!out_dir && vm.count("out")) check_output_file(vm["out"].as<std::string>(), p.inputs);  // (before the work)

  if (command == "autocorr") {
    if (p.inputs.size() != 1) throw InputError("autocorr takes exactly one RUN");
    AutocorrOptions ao;
    ao.direct = vm.count("direct") > 0;
    ao.max_lag = checked_max_lag(vm);
    AutocorrResult r;
    try {
      ProgressLine progress("analyze autocorr", ::isatty(STDERR_FILENO) != 0, std::cerr, terminal_width());
      LoadProgress at{1, 1, run_name(p.inputs[0]), "", -1};
      progress.update(at);
      const std::filesystem::path dir = run_directory_of(p.inputs[0]);
      const TrajectoryBlocks reader(p.inputs[0]);
      if (!vm.count("no-verify")) verify_run_data(dir, reader.reader(), progress.reporter(at, "verifying"));
      ao.on_progress = progress.reporter(at, ao.direct ? "C(eps) direct" : "C(eps)");
      r = autocorrelate_run(reader, ao);
    } catch (const InputError&) {
      throw;
    } catch (const std::exception& e) {
      throw InputError(fmt::format("'{}': {}", p.inputs[0], e.what()));
    }
    emit(vm, p.inputs, render_autocorr(r, p.inputs[0]));
    return kExitOk;
  }
  if (command == "summary") {
    if (vm.count("json") && vm.count("csv")) throw InputError("--json and --csv exclude each other");
    const auto runs = load_runs(command, p.inputs, load_options(vm, !vm.count("no-correlation")));
    emit(vm, p.inputs, render_summary(runs, vm.count("json") ? "json" : vm.count("csv") ? "csv" : "table"));
    return kExitOk;
  }
  if (command == "filter") {
    const FilterOptions fo = filter_options(vm);  // (checked before the work)
    const auto runs = load_runs(command, p.inputs, load_options(vm, false));
    emit(vm, p.inputs, render_filter(runs, fo, vm.count("json") > 0));
    return kExitOk;
  }

  const FilterOptions fo = filter_options(vm);
  // (Checked before the work, as the filter's: the commands that fit exponents have --i-min.)
  const ExponentOptions eo = vm.count("i-min") ? exponent_options(vm) : ExponentOptions{};
  const bool include_rejected = vm.count("include-rejected") > 0;
  if (out_dir && !vm.count("out")) throw InputError("--out DIR is required");
  std::unique_ptr<StagingDir> staging;
  if (out_dir) staging = std::make_unique<StagingDir>(vm["out"].as<std::string>());  // checks DIR first
  std::vector<std::string> notes;
  const auto all = load_runs(command, p.inputs, load_options(vm, command != "phase"), &notes);
  std::vector<double> left_out_mu_p;  // (for the tables' rows without runs)
  const auto runs = kept_runs(all, fo, include_rejected, &left_out_mu_p);
  if (runs.size() < all.size() && command != "report")  // (the report's filter.txt and index say it)
    std::cerr << fmt::format("analyze {}: note: {} of {} runs failed the filter and are left out{} (analyze filter "
                             "says why; --include-rejected lets them in)\n",
                             command, all.size() - runs.size(), all.size(), runs.empty() ? ": none is left" : "");
  for (const std::string& w : command == "fit" && !vm.count("collapse") ? std::vector<std::string>{} : mixed_systems(runs)) {
    std::cerr << fmt::format("analyze {}: warning: {}\n", command, w);
    notes.push_back(w);  // (the report's index)
  }
  if (command == "fit") {
    emit(vm, p.inputs, render_fits(runs, fit_options(vm), vm.count("collapse") > 0, vm.count("json") > 0));
    return kExitOk;
  }
  if (command == "exponents") {
    emit(vm, p.inputs, render_exponents(runs, eo, vm.count("json") > 0));
    return kExitOk;
  }
  if (command == "phase") {
    emit(vm, p.inputs, render_phase(runs, vm.count("json") > 0));
    return kExitOk;
  }
  TableOptions to;
  to.exponents = eo;
  to.fit = fit_options(vm);
  to.left_out_mu_p = left_out_mu_p;
  if (command == "table") {
    to.format = vm["format"].as<std::string>();
    if (to.format != "md" && to.format != "csv" && to.format != "tex")
      throw InputError(fmt::format("--format '{}': md, csv or tex", to.format));
    if (vm.count("paper-dir")) to.paper_dir = vm["paper-dir"].as<std::string>();
    const std::string which = vm["which"].as<std::string>();
    if (which != "1" && which != "2" && which != "both") throw InputError(fmt::format("--which '{}': 1, 2 or both", which));
    std::string text;
    if (which != "2") text += render_table1(runs, to);
    if (which == "both") text += to.format == "csv" ? "\n" : "\n";
    if (which != "1") text += render_table2(runs, to);
    emit(vm, p.inputs, text);
    return kExitOk;
  }
  PlotOptions po_;
  po_.fit = to.fit;
  if (command == "plot") {
    std::vector<std::string> not_drawn;
    write_plots(runs, staging->path(), po_, &not_drawn);
    for (const std::string& name : not_drawn)
      std::cerr << fmt::format("analyze plot: note: no {}\n", name);
  } else {
    ReportOptions ro;
    ro.filter = fo;
    ro.include_rejected = include_rejected;
    ro.tables = to;
    ro.plots = po_;
    ro.notes = notes;
    write_report(all, staging->path(), ro);
  }
  staging->commit();
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  run_dir::reopen_closed_standard_streams();  // (before any file is opened)
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    (argc < 2 ? std::cerr : std::cout) << kUsage;  // (bad usage: nothing on stdout, as sim does)
    return argc < 2 ? kExitBadInput : kExitOk;
  }
  const std::string command = argv[1];
  if (command == "--version") {
    std::cout << fmt::format("granflow analyze {} ({})\n", kVersion, kGitCommit);
    return kExitOk;
  }
  const std::vector<std::string> args(argv + 2, argv + argc);
  if (const std::string warning = vds_prefix_warning(); !warning.empty())
    std::cerr << "analyze: warning: " << warning << "\n";
  try {
    return run(command, args);
  } catch (const po::error& e) {
    std::cerr << fmt::format("analyze {}: {}\n", command, option_error_message(e));
    return kExitBadInput;
  } catch (const InputError& e) {
    std::cerr << fmt::format("analyze {}: {}\n", command, e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << fmt::format("analyze {}: error: {}\n", command, e.what());
    return kExitFailure;
  }
}
