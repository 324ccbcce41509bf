// The `sim` command: a thin front over the engine library (DESIGN.md §9).
#include <fmt/format.h>

#include <boost/program_options.hpp>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <algorithm>
#include <charconv>
#include <filesystem>
#include <csignal>
#include <cstring>
#include <iostream>
#include <set>
#include <string>
#include <vector>

#include "bench.hpp"
#include "campaign.hpp"
#include "error.hpp"
#include "parameter_options.hpp"
#include "run.hpp"
#include "run_directory.hpp"
#include "trajectory_store.hpp"
#include "granflow/version.hpp"

namespace po = boost::program_options;
namespace fs = std::filesystem;
using namespace granflow;

namespace {

const char* kUsage = R"(usage: sim <command> [options]

commands:
  run     --out DIR [--config FILE.ini] [parameters]   run the paper's protocol into DIR
  resume  DIR [--production-strain X] [--verify] [--threads N] [--allow-parameter-change]
                                                       continue from the newest valid checkpoint
  status  DIR [--json] [--verify]                      stage, strain, progress and averages of a run
  bench   [--grains N] [--steps S] [--threads T]       time the steady-shear benchmark case
  campaign FILE.ini [--jobs K] [--dry-run] [--status [--json] [--verify]] [--slurm]   a grid of runs, locally or on SLURM

`sim <command> --help` lists a command's options.
)";

po::variables_map parse(const std::vector<std::string>& args, const po::options_description& desc,
                        const po::positional_options_description* positional = nullptr) {
  po::variables_map vm;
  auto parser = po::command_line_parser(args).options(desc).style(kCommandLineStyle);
  if (positional) parser.positional(*positional);
  const po::parsed_options parsed = run_command_line(parser, desc);
  if (!positional) {
    // Without a positional description Boost silently drops stray arguments: reject them.
    const auto extra = po::collect_unrecognized(parsed.options, po::include_positional);
    if (!extra.empty()) throw InputError(fmt::format("unexpected argument '{}'", extra.front()));
  }
  po::store(parsed, vm);
  return vm;
}

int cmd_run(const std::vector<std::string>& args) {
  po::options_description general("sim run");
  general.add_options()("help,h", "show this help")("out", po::value<std::string>()->value_name("DIR"),
                                                     "run directory to create (must be new or empty)")(
      "config", po::value<std::string>()->value_name("FILE.ini"),
      "read parameters from an INI file: 'key = value' lines, keys the option names, at the top or under "
      "[run]; comments from a '#' or ';' at the line's start or after a blank; the command line wins");
  po::options_description params = parameter_options();
  po::options_description all;
  all.add(general).add(params);
  po::variables_map vm = parse(args, all);
  if (vm.count("help")) {
    std::cout << all << "\n";
    return kExitOk;
  }
  std::set<std::string> on_command_line;  // (the rest of the values given came from --config)
  for (const auto& [key, value] : vm)
    if (!value.defaulted()) on_command_line.insert(key);
  ConfigLines from_config;  // (the keys the file gave that the command line did not, with their lines)
  std::vector<std::string> warnings;  // (for run.log too)
  if (vm.count("config")) {
    from_config = parse_config_file(vm["config"].as<std::string>(), params, vm);
    ConfigLines overridden;
    for (const std::string& key : on_command_line)
      if (const auto it = from_config.find(key); it != from_config.end()) {
        overridden.insert(*it);
        from_config.erase(it);
      }
    // (Not used, so not refused; but the file is wrong, and would be wherever it is used alone.)
    for (const std::string& error : overridden_value_errors(vm["config"].as<std::string>(), params, overridden)) {
      warnings.push_back(fmt::format("{} (not used: the command line gives this parameter)", error));
      std::cerr << "sim run: warning: " << warnings.back() << "\n";
    }
  }
  po::notify(vm);
  if (!vm.count("out")) throw InputError("--out DIR is required");
  Parameters p;
  try {
    p = parameters_from(vm);
  } catch (const InputError& e) {
    // A bad value from the config file: name the file and the line (as for its unknown keys).
    if (vm.count("config"))
      if (auto located = config_value_error(e.what(), vm["config"].as<std::string>(), from_config))
        throw InputError(*located);
    throw;
  }
  return execute_run(p, vm["out"].as<std::string>(), warnings);
}

int cmd_resume(const std::vector<std::string>& args) {
  ResumeOptions o;
  po::options_description desc("sim resume DIR");
  desc.add_options()("help,h", "show this help")("dir", po::value<std::string>()->value_name("DIR"), "run directory")(
      "production-strain", po::value<std::string>()->value_name("X"),
      "set the production strain (a larger value extends a finished run)")(
      "allow-parameter-change",
      "continue although run.ini changes mu-p or restitution since the checkpoint (any other change is refused)")(
      "threads", po::value<std::string>()->value_name("N"), "OpenMP threads (results do not depend on it)")(
      "verify", "first read every sealed segment back against its checksums, and refuse to go on if any differ "
                "(as sim status --verify)");
  po::positional_options_description pos;
  pos.add("dir", 1);
  po::variables_map vm = parse(args, desc, &pos);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return kExitOk;
  }
  if (!vm.count("dir")) throw InputError("a run directory is required: sim resume DIR");
  o.verify = vm.count("verify") > 0;
  // Reuse the parameter parser for the two numeric options, for the same messages.
  po::variables_map numbers;
  if (vm.count("production-strain")) numbers.emplace("production-strain", vm["production-strain"]);
  if (vm.count("threads")) numbers.emplace("threads", vm["threads"]);
  const Parameters parsed = parameters_from(numbers);
  if (vm.count("production-strain")) o.production_strain = parsed.production_strain;
  o.threads = parsed.threads;
  o.allow_parameter_change = vm.count("allow-parameter-change") > 0;
  return execute_resume(vm["dir"].as<std::string>(), o);
}

int cmd_status(const std::vector<std::string>& args) {
  po::options_description desc("sim status DIR");
  desc.add_options()("help,h", "show this help")("json", "print one JSON object")(
      "verify", "also read every sealed segment and compare its data with the checksums written when it was sealed "
                "(exit 2 if any differ)")("dir", po::value<std::string>()->value_name("DIR"), "run directory");
  po::positional_options_description pos;
  pos.add("dir", 1);
  po::variables_map vm = parse(args, desc, &pos);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return kExitOk;
  }
  if (!vm.count("dir")) throw InputError("a run directory is required: sim status DIR");
  return print_status(vm["dir"].as<std::string>(), vm.count("json") > 0, vm.count("verify") > 0);
}

// "1,2,4": the values of a list option (--alternate-threads, --alternate-tiles), each in
// [1, 1024]; `what` names one value ("thread count"), `whats` several, `example` a valid list.
std::vector<int> count_list(const std::string& option, const std::string& text, const std::string& what,
                            const std::string& whats, const std::string& example) {
  std::vector<int> counts;
  std::size_t at = 0;
  while (at <= text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const std::string item = text.substr(at, comma - at);
    int value = 0;
    const auto [end, error] = std::from_chars(item.data(), item.data() + item.size(), value);
    if (item.empty() || error != std::errc{} || end != item.data() + item.size() || value < 1 || value > 1024)
      throw InputError(fmt::format("{} '{}': '{}' is not a {} in [1, 1024] (expected a list like {})", option, text,
                                   item, what, example));
    counts.push_back(value);
    at = comma + 1;
  }
  if (counts.size() < 2)
    throw InputError(fmt::format("{} '{}': give at least two {}, like {}", option, text, whats, example));
  return counts;
}

int cmd_bench(const std::vector<std::string>& args) {
  BenchOptions o;
  po::options_description desc("sim bench (mu_p = 0.3, I = 1e-2, Delta = 10^-3.8, steady shear)");
  desc.add_options()("help,h", "show this help")("grains", po::value<int>(&o.grains)->default_value(o.grains),
                                                  "bulk grains N (>= 50)")(
      "steps", po::value<std::int64_t>(&o.steps)->default_value(o.steps), "timed steps (>= 1)")(
      "threads", po::value<int>(&o.threads)->default_value(0), "OpenMP threads (0 = all cores)")(
      "prepare-strain", po::value<double>(&o.prepare_strain)->default_value(o.prepare_strain),
      "shear strain after compaction before timing")(
      "delta", po::value<double>(&o.delta)->default_value(o.delta, "10^-3.8"),
      "P / k_n (the benchmark case's 10^-3.8; a larger value compacts faster, for quick checks)")(
      "seed", po::value<std::uint64_t>(&o.seed)->default_value(o.seed), "preparation seed")(
      "tile", po::value<int>(&o.tile)->default_value(1),
      "time K copies of the prepared system side by side in x (K N grains, for large systems)")(
      "storage", po::value<std::string>(&o.storage_dir)->value_name("DIR"),
      "also time the trajectory and checkpoint output into the new directory DIR: rounds of --steps without and "
      "with it, each round's two halves one after the other (44400 steps = the paper point's production of 0.3; "
      "an even --rounds balances which half runs first)")(
      "compress-trajectory", po::value<int>()->default_value(0),
      "with --storage: 1 = deflate the trajectory segments, as sim run --compress-trajectory 1 does (its cost "
      "against the bytes it saves: segment_bytes_per_round)")(
      "rounds", po::value<int>(&o.rounds)->default_value(o.rounds),
      "with --storage, --alternate-threads or --alternate-tiles: rounds of each kind (>= 1)")(
      "alternate-threads", po::value<std::string>()->value_name("T1,T2,..."),
      "time --steps with each of these thread counts in turn, --rounds times, on one prepared system (their "
      "speed-ups from the same rounds, unlike separate runs on a machine whose speed drifts); before each round, "
      "the round trip of a cache line between two threads (thread_round_trip_ns)")(
      "alternate-tiles", po::value<std::string>()->value_name("K1,K2,..."),
      "build each of these numbers of copies of the prepared system side by side (K N grains), then time them in "
      "turn, --rounds times, each over the same particle-steps (the largest --steps steps): the cost in N from "
      "the same rounds")(
      "phase-times", po::bool_switch(&o.phase_times),
      "also print each thread's microseconds per step in each phase of the steps that run whole in one parallel "
      "region (its work between the barriers, and its waits at them; the timer's own cost is in the figures); "
      "two or more threads, without --storage or the alternations");
  po::variables_map vm = parse(args, desc);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return kExitOk;
  }
  po::notify(vm);
  if (o.grains < 50) throw InputError(fmt::format("--grains = {} is outside its valid range [50, inf)", o.grains));
  if (o.steps < 1) throw InputError(fmt::format("--steps = {} is outside its valid range [1, inf)", o.steps));
  if (o.threads < 0) throw InputError(fmt::format("--threads = {} is outside its valid range [0, 1024]", o.threads));
  if (o.tile < 1 || o.tile > 1024) throw InputError(fmt::format("--tile = {} is outside its valid range [1, 1024]", o.tile));
  if (!(o.prepare_strain >= 0))
    throw InputError(fmt::format("--prepare-strain = {} is outside its valid range [0, inf)", o.prepare_strain));
  if (o.rounds < 1) throw InputError(fmt::format("--rounds = {} is outside its valid range [1, inf)", o.rounds));
  const int compress = vm["compress-trajectory"].as<int>();
  if (compress != 0 && compress != 1)
    throw InputError(fmt::format("--compress-trajectory = {} is not 0 or 1", compress));
  o.compress_trajectory = compress == 1;
  if (o.compress_trajectory && o.storage_dir.empty())
    throw InputError("--compress-trajectory 1 compresses the output that --storage times: give --storage DIR too");
  if (vm.count("alternate-threads")) {
    o.alternate_threads = count_list("--alternate-threads", vm["alternate-threads"].as<std::string>(), "thread count",
                                     "thread counts", "1,2");
    if (!o.storage_dir.empty()) throw InputError("--alternate-threads and --storage time different things: give one");
  }
  if (vm.count("alternate-tiles")) {
    o.alternate_tiles = count_list("--alternate-tiles", vm["alternate-tiles"].as<std::string>(), "number of copies",
                                   "sizes", "1,4,16");
    for (const char* other : {"alternate-threads", "storage"})
      if (vm.count(other))
        throw InputError(fmt::format("--alternate-tiles and --{} time different things: give one", other));
    if (!vm["tile"].defaulted()) throw InputError("--alternate-tiles gives the sizes: leave out --tile");
  }
  if (o.phase_times) {
    for (const char* other : {"alternate-threads", "alternate-tiles", "storage"})
      if (vm.count(other)) throw InputError(fmt::format("--phase-times times the plain bench: leave out --{}", other));
    if (o.threads == 1) throw InputError("--phase-times splits the steps of two or more threads: give --threads 2 or more");
  }
  if (!o.storage_dir.empty() && fs::exists(o.storage_dir) && !fs::is_empty(o.storage_dir))
    throw InputError(fmt::format("--storage '{}' exists and is not an empty directory: choose a new one", o.storage_dir));
  const BenchResult r = run_bench(o);
  if (!r.sizes.empty()) {
    std::cout << fmt::format("threads={} pair_kernel={} rounds={}\n", r.threads, r.pair_kernel, o.rounds)
              << size_report(r);
    return kExitOk;
  }
  if (!r.alternation.empty()) {
    std::cout << fmt::format("particles={} bytes_per_particle={:.0f} pair_kernel={} steps={}\n", r.particles,
                             r.bytes_per_particle, r.pair_kernel, o.steps)
              << alternation_report(r);
    return kExitOk;
  }
  std::cout << fmt::format("ns_per_particle_step={:.2f} threads={} particles={} bytes_per_particle={:.0f} pair_kernel={}\n",
                           r.ns_per_particle_step, r.threads, r.particles, r.bytes_per_particle, r.pair_kernel);
  if (!o.storage_dir.empty()) std::cout << storage_report(r);
  if (o.phase_times) std::cout << phase_report(r);
  return kExitOk;
}

int cmd_campaign(const std::vector<std::string>& args) {
  campaign::Options o;
  po::options_description desc("sim campaign FILE.ini (grid format: data/campaigns/*.ini, README)");
  desc.add_options()("help,h", "show this help")("file", po::value<std::string>()->value_name("FILE.ini"), "campaign file")(
      "jobs", po::value<int>(&o.jobs)->default_value(1), "runs at a time on this machine")(
      "threads-per-run", po::value<int>(&o.threads_per_run)->default_value(0), "threads of each run (0 = cores / jobs)")(
      "out", po::value<std::string>()->value_name("DIR"), "campaign folder (default: [campaign] out, else campaigns/NAME)")(
      "dry-run", "print the runs and their estimated cost; write nothing")(
      "ns-per-particle-step", po::value<double>()->value_name("X"), "speed for the estimates (default: a short sim bench)")(
      "status", "done/running/failed/interrupted/pending and an ETA")("json", "with --status: one JSON object")(
      "verify", "with --status: also read each run's sealed segments back against their checksums (as sim status "
                "--verify)")(
      "slurm", "write CAMPAIGN/slurm.sh, a job array with one task per run")(
      "partition", po::value<std::string>(&o.slurm_options.partition), "--slurm: partition")(
      "time", po::value<std::string>(&o.slurm_options.time)->default_value(o.slurm_options.time),
      "--slurm: time limit of one task")("account", po::value<std::string>(&o.slurm_options.account), "--slurm: account")(
      "cpus-per-task", po::value<int>(&o.slurm_options.cpus_per_task)->default_value(1), "--slurm: threads of each run")(
      "max-running", po::value<int>(&o.slurm_options.max_running)->default_value(0)->value_name("N"),
      "--slurm: at most N tasks at once (the array's %N; 0: no limit)")(
      "sbatch", po::value<std::vector<std::string>>(&o.slurm_options.extra)->value_name("OPTION"),
      "--slurm: one more #SBATCH option (repeatable), e.g. --sbatch=--qos=long");
  po::positional_options_description pos;
  pos.add("file", 1);
  po::variables_map vm = parse(args, desc, &pos);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return kExitOk;
  }
  po::notify(vm);
  if (!vm.count("file")) throw InputError("a campaign file is required: sim campaign FILE.ini");
  o.file = vm["file"].as<std::string>();
  if (vm.count("out")) o.out = vm["out"].as<std::string>();
  if (vm.count("ns-per-particle-step")) o.ns_per_particle_step = vm["ns-per-particle-step"].as<double>();
  o.dry_run = vm.count("dry-run") > 0;
  o.status = vm.count("status") > 0;
  o.json = vm.count("json") > 0;
  o.verify = vm.count("verify") > 0;
  o.slurm = vm.count("slurm") > 0;
  return campaign::execute_campaign(o);
}

// Freed memory stays in the process. Each list rebuild frees and allocates ~1 MB of vectors (the
// pair list, its index, the gather's places), and glibc returned the heap's top to the system
// and faulted it in again: attach_workspace took 561 us in a run against 122 us on its own
// (bench_kernels AttachWorkspace), 248 us with these settings, and two-thread steps 2-5 %
// longer (docs/PERFORMANCE.md, session 14). A run then keeps its peak memory, which after the
// preparation hardly changes.
void keep_freed_memory() {
#ifdef __GLIBC__
  mallopt(M_TRIM_THRESHOLD, 1 << 30);   // never trim the heap's top
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // blocks up to 32 MiB from the heap (glibc's most), not mmap
#endif
}

}  // namespace

int main(int argc, char** argv) {
  run_dir::reopen_closed_standard_streams();  // (before any file is opened)
  keep_freed_memory();
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "help" || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? std::cerr : std::cout) << kUsage;
    return args.empty() ? kExitBadInput : kExitOk;
  }
  if (args[0] == "--version") {
    std::cout << fmt::format("granflow {} ({})\n", kVersion, kGitCommit);
    return kExitOk;
  }
  const std::string command = args[0];
  args.erase(args.begin());
  if (const std::string warning = vds_prefix_warning(); !warning.empty())
    std::cerr << "sim: warning: " << warning << "\n";
  // (As early as can be: a stop signal before the handler ends the process by its default action.)
  if (command == "run" || command == "resume") install_signal_handlers();
  // A run's result is its directory: a closed stdout or stderr (sim run ... | head) must not end
  // it, or a campaign between its runs, by SIGPIPE (exit 141); the summary is in run.log too.
  if (command == "run" || command == "resume" || command == "campaign") std::signal(SIGPIPE, SIG_IGN);
  try {
    if (command == "run") return cmd_run(args);
    if (command == "resume") return cmd_resume(args);
    // (What these print is what they are for: one that cannot be written is a failure, exit 1,
    // where a script reading it would otherwise take nothing for an answer.)
    const bool prints_an_answer =
        command == "status" || command == "bench" ||
        (command == "campaign" && std::any_of(args.begin(), args.end(), [](const std::string& a) {
           return a == "--status" || a == "--dry-run";
         }));
    if (prints_an_answer) {
      const int rc = command == "status" ? cmd_status(args) : command == "bench" ? cmd_bench(args) : cmd_campaign(args);
      const bool closed = run_dir::standard_stream_was_closed(STDOUT_FILENO);
      if (closed || !(std::cout << std::flush)) {
        std::cerr << fmt::format("sim {}: error: cannot write standard output: {}\n", command,
                                 closed ? "it was closed when sim started" : std::strerror(errno));
        return kExitFailure;
      }
      return rc;
    }
    if (command == "campaign") return cmd_campaign(args);
    std::cerr << fmt::format("sim: unknown command '{}'\n\n{}", command, kUsage);
    return kExitBadInput;
  } catch (const po::error& e) {
    std::cerr << fmt::format("sim {}: {}\n", command, option_error_message(e));
    return kExitBadInput;
  } catch (const InputError& e) {
    std::cerr << fmt::format("sim {}: {}\n", command, e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << fmt::format("sim {}: error: {}\n", command, e.what());
    return kExitFailure;
  }
}
