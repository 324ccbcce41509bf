#include "campaign.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "checkpoint.hpp"
#include "error.hpp"
#include "parameter_options.hpp"
#include "preparation.hpp"
#include "protocol.hpp"
#include "run_directory.hpp"
#include "text.hpp"
#include "trajectory_store.hpp"
#include "stop_signals.hpp"
#include "verify.hpp"
#include "granflow/version.hpp"

namespace fs = std::filesystem;
namespace po = boost::program_options;
using nlohmann::json;

namespace granflow::campaign {

namespace {

// ---------------------------------------------------------------------------------------------
// The campaign file

// The grid keys (option names), with the prefix each gets in a run directory's name.
struct Axis {
  const char* key;
  const char* prefix;
  bool integer;
};
constexpr Axis kAxes[] = {{"mu-p", "mu", false},      {"inertial-number", "I", false}, {"grains", "N", true},
                          {"delta", "D", false},      {"restitution", "e", false},     {"seed", "s", true}};

std::string trim(std::string s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "";
  const auto last = s.find_last_not_of(" \t\r\n");
  return s.substr(first, last - first + 1);
}

double parse_double(const std::string& text, const std::string& where) {
  const std::string t = trim(text);
  double v = 0;
  const char* first = t.data();
  const char* last = t.data() + t.size();
  if (first < last && *first == '+') ++first;
  auto [ptr, ec] = std::from_chars(first, last, v);
  if (ec != std::errc() || ptr != last || first == last || !std::isfinite(v))
    throw InputError(fmt::format("{}: '{}' is not a number", where, t));
  return v;
}

// 10^x for a decimal exponent x (rounded to 1e-9, so that logrange(-4.1, -1.3, 0.2) gives 10^-3.5,
// not 10^-3.4999999999999996), computed in long double so that the result is the double nearest
// the true value: `10^-3.8` is 1.5848931924611134e-4, the default Delta, bit for bit (std::pow is
// one ulp off there).
double pow10_clean(long double exponent) {
  return static_cast<double>(std::pow(10.0L, std::round(exponent * 1e9L) / 1e9L));
}

long double parse_long_double(const std::string& text, const std::string& where) {
  const std::string t = trim(text);
  char* end = nullptr;
  errno = 0;
  const long double v = std::strtold(t.c_str(), &end);
  if (t.empty() || end != t.c_str() + t.size() || errno != 0 || !std::isfinite(v) || t.find_first_of("xXnN") != std::string::npos)
    throw InputError(fmt::format("{}: '{}' is not a number", where, t));
  return v;
}

double parse_number_item(const std::string& text, const std::string& where) {
  const std::string t = trim(text);
  if (t.rfind("10^", 0) == 0) return pow10_clean(parse_long_double(t.substr(3), where));
  return parse_double(t, where);
}

// Splits at commas that are not inside parentheses.
std::vector<std::string> split_items(const std::string& text, const std::string& where) {
  std::vector<std::string> items;
  std::string cur;
  int depth = 0;
  for (char c : text) {
    if (c == '(') ++depth;
    if (c == ')' && --depth < 0) throw InputError(fmt::format("{}: unbalanced ')' in '{}'", where, trim(text)));
    if (c == ',' && depth == 0) {
      items.push_back(trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (depth != 0) throw InputError(fmt::format("{}: unbalanced '(' in '{}'", where, trim(text)));
  items.push_back(trim(cur));
  return items;
}

std::vector<double> expand_range(const std::string& item, const std::string& where, bool logarithmic) {
  const std::string fname = logarithmic ? "logrange" : "range";
  const auto open = item.find('('), close = item.rfind(')');
  if (close != item.size() - 1 || trim(item.substr(0, open)) != fname)
    throw InputError(fmt::format("{}: '{}' is malformed; write {}(FROM, TO, STEP)", where, item, fname));
  const auto args = split_items(item.substr(open + 1, close - open - 1), where);
  if (args.size() != 3)
    throw InputError(fmt::format("{}: {}(FROM, TO, STEP) takes 3 numbers, '{}' has {}", where, fname, item, args.size()));
  const long double from = parse_long_double(args[0], where), to = parse_long_double(args[1], where),
                    step = parse_long_double(args[2], where);
  if (!(step > 0)) throw InputError(fmt::format("{}: the STEP of '{}' must be > 0", where, item));
  if (to < from) throw InputError(fmt::format("{}: '{}' runs backwards (TO < FROM)", where, item));
  const long double count = std::floor((to - from) / step + 1e-9L) + 1;
  if (count > 100000)
    throw InputError(fmt::format("{}: '{}' has {} values (at most 100000)", where, item, static_cast<double>(count)));
  std::vector<double> out;
  for (int k = 0; k < static_cast<int>(count); ++k) {
    const long double x = std::round((from + k * step) * 1e9L) / 1e9L;
    out.push_back(logarithmic ? pow10_clean(x) : static_cast<double>(x));
  }
  return out;
}

struct Entry {
  std::string value;
  int line = 0;
};
struct Sections {
  std::map<std::string, Entry> campaign, grid, run;
};

Sections read_sections(const fs::path& file, std::string& text) {
  std::ifstream in(file);
  std::error_code ec;
  if (!in || fs::is_directory(file, ec)) throw InputError(fmt::format("cannot read campaign file '{}'", file.string()));
  std::stringstream ss;
  ss << in.rdbuf();
  text = ss.str();
  Sections s;
  std::map<std::string, Entry>* current = nullptr;
  std::string section;
  const std::vector<std::string> lines = ini_lines(text);
  for (std::size_t k = 0; k < lines.size(); ++k) {
    const std::string& line = lines[k];
    const int n = static_cast<int>(k) + 1;
    if (line.empty()) continue;
    const std::string at = fmt::format("campaign file '{}', line {}", file.string(), n);
    if (const auto name = ini_section(line, at)) {
      section = *name;
      if (section == "campaign") current = &s.campaign;
      else if (section == "grid") current = &s.grid;
      else if (section == "run") current = &s.run;
      else throw InputError(fmt::format("{}: unknown section [{}] (known: [campaign], [grid], [run])", at, section));
      continue;
    }
    const auto kv = ini_key_value(line);
    if (!kv) throw InputError(fmt::format("{}: expected 'key = value', got '{}'", at, line));
    const auto& [key, value] = *kv;
    if (!current) throw InputError(fmt::format("{}: key '{}' comes before any section ([campaign], [grid] or [run])", at, key));
    if (key.empty()) throw InputError(fmt::format("{}: a key is missing before '='", at));
    if (value.empty()) throw InputError(fmt::format("{}: key '{}' has no value", at, key));
    if (current->count(key))
      throw InputError(fmt::format("{}: key '{}' is given twice in [{}] (first on line {})", at, key, section,
                                   current->at(key).line));
    (*current)[key] = Entry{value, n};
  }
  return s;
}

std::string point_value_text(double v, bool integer) {
  return integer ? fmt::format("{}", static_cast<long long>(v)) : exact_decimal(v);
}

std::string name_part(const Axis& a, double v) {
  std::string s = a.integer ? fmt::format("{}{}", a.prefix, static_cast<long long>(v)) : fmt::format("{}{:.4g}", a.prefix, v);
  return s;
}

}  // namespace

int run_exit_status(int wait_status, bool stopping) {
  // (The signal may be the one the campaign forwarded, Ctrl-C's SIGINT or a SIGTERM to the whole
  // process group: any stop signal.)
  const bool ended_by_stop = stopping && WIFSIGNALED(wait_status) &&
                             std::find(kStopSignals.begin(), kStopSignals.end(), WTERMSIG(wait_status)) !=
                                 kStopSignals.end();
  if (ended_by_stop) return kExitInterrupted;
  return WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : 128 + WTERMSIG(wait_status);
}

namespace {

// ---------------------------------------------------------------------------------------------
// Small helpers for the campaign folder

fs::path self_binary() {
  std::error_code ec;
  fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw IoError("cannot resolve /proc/self/exe");
  return p;
}

std::string read_text(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::optional<json> read_json(const fs::path& file) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    return json::parse(in);
  } catch (const json::exception&) {
    return std::nullopt;  // being rewritten, or damaged: treat as absent
  }
}

// The fields of a run's status.json that the campaign reads, each only when it has its type
// (a pid only when it can be one); a file that is damaged or not an object is absent. The file
// is rewritten while we read it, and may be damaged: its fields are hints, never trusted.
std::optional<json> read_status_fields(const fs::path& file) {
  const std::optional<json> j = read_json(file);
  if (!j || !j->is_object()) return std::nullopt;
  json out = json::object();
  auto well_typed = [](const std::string& k, const json& v) {
    if (k == "finished") return v.is_boolean();
    if (k == "stage" || k == "host") return v.is_string();
    if (k == "pid")
      return v.is_number_integer() && v.get<std::int64_t>() > 0 && v.get<std::int64_t>() <= std::numeric_limits<pid_t>::max();
    if (k == "step" || k == "strain" || k == "steps_per_second" || k == "eta_seconds") return v.is_number();
    return false;
  };
  for (auto it = j->begin(); it != j->end(); ++it)
    if (well_typed(it.key(), it.value())) out[it.key()] = it.value();
  return out;
}

std::string format_duration(double s) {
  if (!std::isfinite(s)) return "--";
  const long t = std::lround(s);
  return fmt::format("{}:{:02}:{:02}", t / 3600, (t / 60) % 60, t % 60);
}

// A run's state as seen from its files: interrupted = stopped with a checkpoint to go on from
// (a signal, a preemption, a crash); pending = not started, or stopped before its first checkpoint.
enum class State { kDone, kRunning, kFailed, kInterrupted, kPending };
constexpr int kStates = 5;
const char* state_name(State s) {
  switch (s) {
    case State::kDone: return "done";
    case State::kRunning: return "running";
    case State::kFailed: return "failed";
    case State::kInterrupted: return "interrupted";
    case State::kPending: return "pending";
  }
  return "?";
}

struct RunView {
  std::string name;
  Parameters params;
  Cost cost;
  State state = State::kPending;
  std::optional<json> status;  // status.json
  std::string failure;         // state/NAME.failed
  std::string problem;         // what is wrong with a done run's files (trajectory.h5 missing)
  double remaining_particle_steps = 0;
  double progress = 0;  // estimated fraction of the run's steps done
};

bool process_runs(long pid, const std::string& needle) {
  if (pid <= 0) return false;
  if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno != EPERM) return false;
  std::string cmdline = read_text(fmt::format("/proc/{}/cmdline", pid));
  std::replace(cmdline.begin(), cmdline.end(), '\0', ' ');
  return cmdline.find(needle) != std::string::npos;
}

double seconds_since_modified(const fs::path& f) {
  std::error_code ec;
  const auto t = fs::last_write_time(f, ec);
  if (ec) return INFINITY;
  return std::chrono::duration<double>(fs::file_time_type::clock::now() - t).count();
}

// Whether the last line of run.log says the run stopped after a signal's checkpoint.
bool stopped_cleanly(const fs::path& log) {
  std::string text = read_text(log);
  while (!text.empty() && text.back() == '\n') text.pop_back();
  const auto nl = text.rfind('\n');
  return text.find("interrupted by signal", nl == std::string::npos ? 0 : nl) != std::string::npos;
}

RunView inspect(const fs::path& dir, const Point& point) {
  RunView v;
  v.name = point.name;
  v.params = point.params;
  v.cost = estimate_cost(point.params);
  const fs::path run = dir / "runs" / point.name;
  v.status = read_status_fields(run / run_dir::kStatus);
  const fs::path failed = dir / "state" / (point.name + ".failed");
  std::error_code ec;
  const bool finished = v.status && v.status->value("finished", false);
  const std::optional<bool> held = run_dir::lock_held(run);  // (whether a process of this machine holds it)
  // A status.json that cannot be read, of a run none here runs: its checkpoint says where it is.
  const bool status_damaged = !v.status && fs::exists(run / run_dir::kStatus, ec) && held == false &&
                              fs::is_directory(run / "checkpoints", ec) && any_checkpoint(run / "checkpoints");
  if (status_damaged) {
    v.state = State::kInterrupted;
    v.problem = fmt::format("its status.json cannot be read: sim resume {} writes it again", shell_word(run.string()));
    try {
      const LoadedCheckpoint c = load_checkpoint(run / "checkpoints");
      const Protocol& at = c.checkpoint.state.protocol;
      if (at.stage == Stage::kFinished) v.state = State::kDone;
      v.status = json{{"stage", stage_name(at.stage)}, {"step", at.step},
                      {"strain", strain_at(at, v.params.time_step())}, {"finished", at.stage == Stage::kFinished}};
    } catch (const CheckpointError& e) {
      v.problem += fmt::format(", and no checkpoint verifies ({})", e.what());
    }
  } else if (finished) {
    v.state = State::kDone;
    // (The archive users open: a copy without it is incomplete, though its segments verify.)
    if (!fs::exists(run / kTrajectoryFile, ec))
      v.problem = fmt::format("{} is missing (an incomplete copy?): sim resume {} writes it again", kTrajectoryFile,
                              shell_word((run).string()));
  } else if (v.status && process_runs(v.status->value("pid", 0L), "runs/" + point.name)) {
    v.state = State::kRunning;
  } else if (held == true) {
    v.state = State::kRunning;  // (just started or resumed)
  } else if (const double since = std::min(seconds_since_modified(run / run_dir::kStatus),
                                           seconds_since_modified(run / run_dir::kLog));
             fs::exists(run, ec) && !stopped_cleanly(run / run_dir::kLog) && since < 60 &&
             // (not when its status.json says this machine, whose processes and locks are seen,
             // nor when its failure was recorded after its last write)
             !(v.status && run_dir::written_here(*v.status) && held == false) &&
             !(fs::exists(failed, ec) && seconds_since_modified(failed) <= since)) {
    v.state = State::kRunning;  // elsewhere (another node of a cluster), or just started
  } else if (fs::exists(failed, ec)) {
    v.state = State::kFailed;
    v.failure = trim(read_text(failed));  // (without the file's trailing newline)
  } else if (fs::is_directory(run / "checkpoints", ec) && any_checkpoint(run / "checkpoints")) {
    v.state = State::kInterrupted;
  }
  // Remaining work: exact once shear has started (strain is known), estimated before.
  const double total = v.cost.particle_steps();
  if (v.state == State::kDone) {
    v.remaining_particle_steps = 0;
  } else if (v.status) {
    const std::string stage = v.status->value("stage", "");
    const double step = v.status->value("step", 0.0);
    const double strain_per_step = v.params.shear_rate() * v.params.time_step();
    const double strain = v.status->value("strain", 0.0);
    double steps_left = 0;
    if (stage == "gas" || stage == "compaction")
      steps_left = std::max(static_cast<double>(v.cost.compaction_steps) - step, 0.0) + static_cast<double>(v.cost.shear_steps);
    else
      steps_left = std::max(0.0, (v.params.resolved_pre_strain() + v.params.production_strain - strain) / strain_per_step);
    v.remaining_particle_steps = std::min(total, steps_left * static_cast<double>(v.cost.particles));
  } else {
    v.remaining_particle_steps = total;
  }
  v.progress = total > 0 ? 1.0 - v.remaining_particle_steps / total : 1.0;
  return v;
}

// ---------------------------------------------------------------------------------------------
// Speed: a short `sim bench` run as a child process

struct Speed {
  double ns_per_particle_step = 0;
  int threads = 1;
  std::string how;
};

Speed measure_speed(const fs::path& sim, int threads) {
  const std::string cmd = fmt::format("'{}' bench --grains 500 --steps 4000 --prepare-strain 0 --threads {} 2>/dev/null",
                                      sim.string(), threads);
  std::FILE* f = ::popen(cmd.c_str(), "r");
  if (!f) throw IoError("cannot start sim bench");
  std::string out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, f)) out += buf;
  const int rc = ::pclose(f);
  Speed s;
  s.threads = threads;
  s.how = fmt::format("sim bench --grains 500 --steps 4000 --threads {}, measured now", threads);
  const auto at = out.find("ns_per_particle_step=");
  if (rc != 0 || at == std::string::npos) throw IoError(fmt::format("sim bench failed: {}", trim(out)));
  s.ns_per_particle_step = std::strtod(out.c_str() + at + std::strlen("ns_per_particle_step="), nullptr);
  return s;
}

int cores() { return std::max(1u, std::thread::hardware_concurrency()); }

// More threads than cores: the runs share cores and take longer. Empty if they do not.
std::string oversubscription_warning(int jobs, int threads) {
  if (jobs * threads <= cores()) return {};
  const std::string instead = threads > cores()
                                  ? fmt::format("--jobs 1 --threads-per-run {} would not", cores())
                                  : fmt::format("--jobs {} would not", std::max(1, cores() / threads));
  return fmt::format("--jobs {} x {} thread(s) per run is {} threads on the {} cores here: the runs share cores and take "
                     "longer; {}",
                     jobs, threads, jobs * threads, cores(), instead);
}

int resolve_threads(const Options& o) { return o.threads_per_run > 0 ? o.threads_per_run : std::max(1, cores() / o.jobs); }

// ---------------------------------------------------------------------------------------------
// The campaign folder

std::string config_name(const Point& p) { return p.name + ".ini"; }

json expansion_json(const Campaign& c) {
  json runs = json::array();
  for (std::size_t k = 0; k < c.points.size(); ++k) {
    const Point& p = c.points[k];
    const Cost cost = estimate_cost(p.params);
    runs.push_back({{"index", k},
                    {"name", p.name},
                    {"parameter_hash", parameter_hash(p.params)},
                    {"mu_p", p.params.mu_p},
                    {"inertial_number", p.params.inertial_number},
                    {"grains", p.params.grains},
                    {"delta", p.params.delta},
                    {"restitution", p.params.restitution},
                    {"seed", p.params.seed},
                    {"particles", cost.particles},
                    {"estimated_steps", cost.steps()},
                    {"estimated_particle_steps", cost.particle_steps()}});
  }
  return runs;
}

// A campaign folder this user can write in (bad input otherwise: nothing is written).
void check_writable(const fs::path& dir) {
  if (::access(dir.c_str(), W_OK) != 0) {
    const int error = errno;
    throw InputError(fmt::format("campaign folder '{}' cannot be written ({})", dir.string(), std::strerror(error)));
  }
}

// Checks that an existing folder is this campaign's (same runs, same parameters). Reads only.
void check_existing(const Campaign& c) {
  std::error_code ec;
  if (!fs::exists(c.out, ec)) return;
  if (!fs::is_directory(c.out, ec))
    throw InputError(fmt::format("campaign folder '{}' exists and is not a directory", c.out.string()));
  if (!is_campaign_dir(c.out)) {
    if (!fs::is_empty(c.out, ec))
      throw InputError(fmt::format("'{}' exists, is not empty and is not a campaign folder (no {}): choose another out",
                                   c.out.string(), kMarker));
    return;
  }
  const json marker = run_dir::read_campaign_marker(c.out);
  std::set<std::string> stored, wanted;
  for (const auto& r : marker["runs"]) stored.insert(r["name"].get<std::string>());
  for (const auto& p : c.points) {
    wanted.insert(p.name);
    const fs::path cfg = c.out / "configs" / config_name(p);
    if (fs::exists(cfg, ec) && read_text(cfg) != to_ini(p.params))
      throw InputError(fmt::format(
          "campaign folder '{}' was made from a different campaign file: the parameters of run {} differ from {}; "
          "restore the file or choose another out (existing runs are never overwritten)",
          c.out.string(), p.name, cfg.string()));
  }
  if (stored != wanted) {
    // (Name a few of the runs in which they differ: the counts alone may be equal.)
    const auto some = [](const std::set<std::string>& a, const std::set<std::string>& b) {
      std::vector<std::string> only;
      std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(only));
      const std::size_t n = only.size();
      if (n > 4) only.resize(4);
      return fmt::format("{}{}", fmt::join(only, ", "), n > 4 ? fmt::format(" and {} more", n - 4) : "");
    };
    const std::string there = some(stored, wanted), here = some(wanted, stored);
    throw InputError(fmt::format(
        "campaign folder '{}' was made from a different grid ({} runs there, {} in the file; {}{}{}); restore the "
        "file or choose another out (existing runs are never overwritten)",
        c.out.string(), stored.size(), wanted.size(), there.empty() ? "" : "only there: " + there,
        !there.empty() && !here.empty() ? "; " : "", here.empty() ? "" : "only in the file: " + here));
  }
}

// Creates (or completes) the folder: configs, the copy of the campaign file, then the marker.
void create_folder(const Campaign& c, const json& extra) {
  run_dir::check_not_inside_a_run(c.out, fmt::format("the campaign folder '{}'", c.out.string()));
  check_existing(c);
  for (const char* sub : {"configs", "runs", "logs", "state"}) {
    std::error_code ec;
    fs::create_directories(c.out / sub, ec);  // (a path where no folder can be made is bad input)
    if (ec)
      throw InputError(fmt::format("campaign folder '{}': cannot create {} ({})", c.out.string(), sub, ec.message()));
  }
  check_writable(c.out);
  for (const auto& p : c.points) {
    const fs::path cfg = c.out / "configs" / config_name(p);
    if (!fs::exists(cfg)) run_dir::write_atomically(cfg, to_ini(p.params));
  }
  if (!fs::exists(c.out / "campaign.ini")) run_dir::write_atomically(c.out / "campaign.ini", c.source_text);
  json m = read_json(c.out / kMarker).value_or(json::object());
  m["format"] = kFormat;
  m["format_version"] = 1;
  m["name"] = c.name;
  m["creator"] = fmt::format("granflow {} ({})", kVersion, kGitCommit);
  m["axes"] = c.axes;
  m["runs"] = expansion_json(c);
  m.update(extra);
  run_dir::write_atomically(c.out / kMarker, m.dump(2) + "\n");
}

// Reads the points of an existing campaign folder back from its configs.
std::vector<Point> folder_points(const fs::path& dir, json& marker) {
  marker = run_dir::read_campaign_marker(dir);
  std::vector<Point> points;
  for (const auto& r : marker["runs"]) {
    Point p;
    p.name = r["name"].get<std::string>();
    p.params = read_parameter_file(dir / "configs" / (p.name + ".ini"));
    points.push_back(std::move(p));
  }
  return points;
}

// ---------------------------------------------------------------------------------------------
// Status

struct Overview {
  std::vector<RunView> runs;
  int counts[kStates] = {};
  double remaining_particle_steps = 0;
  double eta_seconds = NAN;
  std::string eta_basis;
  int count(State s) const { return counts[static_cast<int>(s)]; }
  // "2 done, 1 running, 0 failed, 1 interrupted, 3 pending"
  std::string counts_text() const {
    std::vector<std::string> parts;
    for (int k = 0; k < kStates; ++k) parts.push_back(fmt::format("{} {}", counts[k], state_name(static_cast<State>(k))));
    return fmt::format("{}", fmt::join(parts, ", "));
  }
};

Overview overview(const fs::path& dir, const std::vector<Point>& points, const json& marker) {
  Overview ov;
  double running_rate = 0;  // particle-steps per second per running run, averaged
  int rate_count = 0;
  for (const auto& p : points) {
    RunView v = inspect(dir, p);
    ++ov.counts[static_cast<int>(v.state)];
    ov.remaining_particle_steps += v.remaining_particle_steps;
    if (v.state == State::kRunning && v.status) {
      const double sps = v.status->value("steps_per_second", 0.0);
      if (sps > 0) {
        running_rate += sps * static_cast<double>(v.cost.particles);
        ++rate_count;
      }
    }
    ov.runs.push_back(std::move(v));
  }
  // Speed of one run: measured by the running runs, else the bench recorded at launch.
  double rate = 0;
  int slots = std::max(1, ov.count(State::kRunning));
  if (rate_count > 0) {
    rate = running_rate / rate_count;
    ov.eta_basis = fmt::format("speed of the {} running runs", rate_count);
  } else if (marker.contains("ns_per_particle_step") && marker["ns_per_particle_step"].get<double>() > 0) {
    rate = 1e9 / marker["ns_per_particle_step"].get<double>();
    const int jobs = marker.value("jobs", 1);
    ov.eta_basis = fmt::format("bench speed recorded at launch, {} job{}", jobs, jobs == 1 ? "" : "s");
  }
  if (ov.count(State::kRunning) == 0) slots = std::max(1, marker.value("jobs", 1));
  if (rate > 0) {
    std::vector<double> seconds;
    for (const auto& v : ov.runs)
      if (v.remaining_particle_steps > 0 && v.state != State::kFailed) seconds.push_back(v.remaining_particle_steps / rate);
    ov.eta_seconds = schedule_seconds(seconds, slots);
  }
  return ov;
}

// Each run's sealed data against its checksums (`sim status CAMPAIGN --verify`): none for a run
// with no checkpoint yet (nothing sealed).
std::vector<std::optional<SealedDataVerdict>> verify_runs(const fs::path& dir, const std::vector<RunView>& runs) {
  std::vector<std::optional<SealedDataVerdict>> verdicts;
  for (const auto& v : runs) {
    const fs::path run = dir / "runs" / v.name;
    std::error_code ec;
    if (!fs::is_directory(run / "checkpoints", ec) || !any_checkpoint(run / "checkpoints")) {
      verdicts.emplace_back();
      continue;
    }
    try {
      verdicts.emplace_back(verify_sealed_data(run, fmt::format("sim status: {}: verifying", v.name)));
    } catch (const InputError& e) {  // (no checkpoint that verifies: what it counts cannot be known)
      SealedDataVerdict damaged;
      damaged.unreadable.push_back(e.what());
      verdicts.emplace_back(damaged);
    }
  }
  return verdicts;
}

// What to do about failed runs: the same command retries them, which cannot help one that failed
// on its own data (exit status 2: no valid checkpoint, a damaged segment) until that is mended.
std::string retry_advice(bool bad_input) {
  return std::string("run the campaign again to retry them") +
         (bad_input ? "; one that failed with exit status 2 (bad input: its log says what, such as no valid "
                      "checkpoint) fails again until its run directory is mended or removed"
                    : "");
}

// After a campaign's status: exit status 1 if a run has failed (for scripts that poll it), saying so.
int failed_runs(const Overview& ov, const fs::path& dir) {
  int failed = 0;
  bool bad_input = false;
  for (const RunView& v : ov.runs)
    if (v.state == State::kFailed) {
      ++failed;
      bad_input = bad_input || v.failure.rfind(fmt::format("exit status {} ", kExitBadInput), 0) == 0;
    }
  if (failed == 0) return kExitOk;
  std::cerr << fmt::format("sim status: {} run(s) of '{}' failed (state/NAME.failed and logs/NAME.log say how); {}\n",
                           failed, dir.string(), retry_advice(bad_input));
  return kExitFailure;
}

int show_status(const fs::path& dir, const std::vector<Point>& points, const json& marker, bool as_json,
                bool verify) {
  const Overview ov = overview(dir, points, marker);
  const auto verdicts = verify ? verify_runs(dir, ov.runs) : std::vector<std::optional<SealedDataVerdict>>{};
  // (Damaged data: the status with the verdicts, for scripts, and exit 2 with what is wrong.)
  std::vector<std::string> damaged;
  for (std::size_t k = 0; k < verdicts.size(); ++k)
    if (verdicts[k] && !verdicts[k]->ok()) damaged.push_back(fmt::format("{}: {}", ov.runs[k].name, verdicts[k]->problem()));
  for (const RunView& v : ov.runs)
    if (!v.problem.empty()) damaged.push_back(fmt::format("{}: {}", v.name, v.problem));
  const auto verified = [&] {
    if (damaged.empty()) return kExitOk;
    throw InputError(fmt::format("'{}': the data of {} of its runs are damaged or incomplete. {}", dir.string(),
                                 damaged.size(), fmt::join(damaged, ". ")));
  };
  const int n = static_cast<int>(points.size());
  const int done = ov.count(State::kDone);
  if (as_json) {
    json j;
    j["campaign"] = marker.value("name", "");
    j["directory"] = dir.string();
    j["started"] = true;
    j["runs"] = n;
    for (int k = 0; k < kStates; ++k) j[state_name(static_cast<State>(k))] = ov.counts[k];
    j["finished"] = done == n;
    j["remaining_particle_steps"] = ov.remaining_particle_steps;
    j["eta_seconds"] = std::isfinite(ov.eta_seconds) ? json(ov.eta_seconds) : json(nullptr);
    json list = json::array();
    for (const auto& v : ov.runs) {
      json r{{"name", v.name}, {"state", state_name(v.state)}, {"progress", v.progress}};
      if (v.status) {
        for (const char* k : {"stage", "step", "strain", "steps_per_second", "eta_seconds"})
          if (v.status->contains(k)) r[k] = (*v.status)[k];
      }
      if (!v.failure.empty()) r["failure"] = v.failure;
      if (!v.problem.empty()) r["problem"] = v.problem;
      if (verify) {
        const auto& verdict = verdicts[list.size()];
        if (verdict)
          verdict->add_to(r);
        else
          r["verified"] = nullptr;  // (nothing sealed yet)
      }
      list.push_back(r);
    }
    j["list"] = list;
    if (verify) j["verified"] = damaged.empty();
    std::cout << j.dump(2) << "\n";
    verified();
    return failed_runs(ov, dir);
  }
  std::cout << fmt::format("campaign {} ({}): {} runs: {}\n", marker.value("name", ""), dir.string(), n,
                           ov.counts_text());
  if (done == n)
    std::cout << "finished\n";
  else
    std::cout << fmt::format("ETA {} ({:.3g} particle-steps left; {})\n", format_duration(ov.eta_seconds),
                             ov.remaining_particle_steps, ov.eta_basis.empty() ? "no speed known yet" : ov.eta_basis);
  std::size_t width = 4;
  for (const auto& v : ov.runs) width = std::max(width, v.name.size());
  std::cout << fmt::format("{:<{}}  {:<11} {:<11} {:>9} {:>6}  {}\n", "name", width, "state", "stage", "strain", "done",
                           "steps/s");
  for (std::size_t k = 0; k < ov.runs.size(); ++k) {
    const RunView& v = ov.runs[k];
    const std::string stage = v.status ? v.status->value("stage", "-") : "-";
    const std::string strain = v.status ? fmt::format("{:.4f}", v.status->value("strain", 0.0)) : "-";
    const std::string sps =
        v.state == State::kRunning && v.status ? fmt::format("{:.0f}", v.status->value("steps_per_second", 0.0)) : "";
    std::string checked;
    if (verify) {
      const auto& verdict = verdicts[k];
      checked = !verdict        ? "  verify: nothing sealed yet"
                : verdict->ok() ? "  " + verdict->summary()
                                : "  DAMAGED sealed data (named on stderr)";
    }
    std::cout << fmt::format("{:<{}}  {:<11} {:<11} {:>9} {:>5.1f}%  {}{}{}\n", v.name, width, state_name(v.state), stage,
                             strain, 100 * v.progress, sps, v.failure.empty() ? "" : "  " + v.failure,
                             (v.problem.empty() ? "" : "  " + v.problem) + checked);
  }
  verified();
  return failed_runs(ov, dir);
}

// ---------------------------------------------------------------------------------------------
// Dry run

int dry_run(const Campaign& c, const Options& o) {
  check_existing(c);  // (the folder the real run would refuse, refused here too)
  if (std::error_code ec; fs::exists(c.out, ec)) check_writable(c.out);
  const int threads = resolve_threads(o);
  Speed speed;
  if (o.ns_per_particle_step) {
    speed = {*o.ns_per_particle_step, threads, "given with --ns-per-particle-step"};
  } else {
    speed = measure_speed(o.sim_binary, threads);
  }
  std::cout << fmt::format("campaign {}: {} runs into {}{}\n", c.name, c.points.size(), c.out.string(),
                           c.axes.empty() ? "" : fmt::format(" (grid: {})", fmt::join(c.axes, " x ")));
  std::cout << fmt::format("speed: {:.1f} ns per particle-step at {} thread(s) per run ({})\n", speed.ns_per_particle_step,
                           speed.threads, speed.how);
  std::size_t width = 4;
  for (const auto& p : c.points) width = std::max(width, p.name.size());
  std::cout << fmt::format("{:>4}  {:<{}} {:>6} {:>10} {:>6} {:>10} {:>5} {:>5} {:>9} {:>11} {:>11} {:>9} {:>8}\n", "#",
                           "name", width, "mu_p", "I", "N", "delta", "e", "seed", "particles", "compaction", "shear steps",
                           "p-steps", "hours");
  double total = 0, bytes = 0;
  bool compressed = false;
  std::vector<double> seconds;
  for (std::size_t k = 0; k < c.points.size(); ++k) {
    const Point& p = c.points[k];
    const Cost cost = estimate_cost(p.params);
    const double s = cost.particle_steps() * speed.ns_per_particle_step * 1e-9;
    total += cost.particle_steps();
    bytes += cost.stored_bytes(p.params.compress_trajectory);
    compressed = compressed || p.params.compress_trajectory;
    seconds.push_back(s);
    std::cout << fmt::format("{:>4}  {:<{}} {:>6g} {:>10.4g} {:>6} {:>10.4g} {:>5g} {:>5} {:>9} {:>11} {:>11} {:>9.3g} {:>8.3g}\n",
                             k, p.name, width, p.params.mu_p, p.params.inertial_number, p.params.grains, p.params.delta,
                             p.params.restitution, p.params.seed, cost.particles, cost.compaction_steps, cost.shear_steps,
                             cost.particle_steps(), s / 3600);
  }
  const double serial = total * speed.ns_per_particle_step * 1e-9;
  std::cout << fmt::format("total: {:.4g} particle-steps = {:.3g} run-hours at {} thread(s) per run\n", total, serial / 3600,
                           threads);
  std::cout << fmt::format("wall time with --jobs {}: about {:.3g} h (longest runs first, {} cores here; assumes the jobs "
                           "do not slow each other)\n",
                           o.jobs, schedule_seconds(seconds, o.jobs) / 3600, cores());
  if (const std::string w = oversubscription_warning(o.jobs, threads); !w.empty())
    std::cout << "WARNING: " << w << " (the estimate counts each job at its own speed)\n";
  // The campaign folder may not exist yet: the free space is that of its nearest existing parent.
  fs::path existing = fs::absolute(c.out);
  std::error_code ec;
  while (!fs::exists(existing, ec) && existing.has_parent_path() && existing != existing.parent_path())
    existing = existing.parent_path();
  const fs::space_info space = fs::space(existing, ec);
  std::cout << fmt::format("trajectories: about {} in all{}; {}\n", format_bytes(bytes),
                           compressed ? " (compressed runs counted at half, roughly)" : "",
                           ec ? "free space unknown" : format_bytes(static_cast<double>(space.available)) + " free there");
  if (!ec && bytes > static_cast<double>(space.available))
    std::cout << "WARNING: the trajectories will not fit: runs stop when the disk is full (a larger frame-strain in "
                 "[run] writes fewer frames)\n";
  std::cout << "(compaction steps are an estimate; shear steps and frames follow from I, Delta, dt and the strains)\n";
  if (is_campaign_dir(c.out)) {
    json marker;
    const Overview ov = overview(c.out, folder_points(c.out, marker), marker);
    std::cout << fmt::format("the folder exists: its runs {} (a run goes on with these; the costs above are of "
                             "whole runs)\n",
                             ov.counts_text());
  }
  std::cout << "dry run: nothing written\n";
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// SLURM

void check_slurm_word(const std::string& what, const std::string& v) {
  if (const auto at = v.find_first_not_of(kPlainWordCharacters); at != std::string::npos)
    throw InputError(fmt::format("--{} '{}' holds a character SLURM does not accept here ('{}')", what, v, v[at]));
}

// sbatch's --time formats: minutes, minutes:seconds, hours:minutes:seconds, days-hours,
// days-hours:minutes, days-hours:minutes:seconds, or unlimited/infinite.
// Returns the limit in seconds (infinite for none). (No std::regex: GCC 12 warns inside it under
// the sanitizers' flags, and -Werror makes that an error.)
double check_slurm_time(const std::string& v) {
  if (v.empty()) return INFINITY;
  std::string lower;
  for (char ch : v) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  if (lower == "unlimited" || lower == "infinite") return INFINITY;
  const auto bad = [&] {
    return InputError(fmt::format("--time '{}' is not a SLURM time limit (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or "
                                  "D-HH:MM:SS, e.g. 24:00:00 or 2-00:00:00)",
                                  v));
  };
  // Numbers separated by ':' (at most three), after an optional "D-".
  const auto fields = [&](const std::string& text) {
    std::vector<double> out;
    std::size_t from = 0;
    while (true) {
      const std::size_t to = std::min(text.find(':', from), text.size());
      const std::string digits = text.substr(from, to - from);
      if (digits.empty() || digits.size() > 9 ||
          !std::all_of(digits.begin(), digits.end(), [](char ch) { return ch >= '0' && ch <= '9'; }))
        throw bad();
      out.push_back(std::stod(digits));
      if (to == text.size()) break;
      from = to + 1;
    }
    if (out.size() > 3) throw bad();
    return out;
  };
  double seconds = 0;
  if (const auto dash = v.find('-'); dash != std::string::npos) {
    const std::vector<double> days = fields(v.substr(0, dash)), rest = fields(v.substr(dash + 1));
    if (days.size() != 1) throw bad();
    seconds = days[0] * 86400;
    const double unit[] = {3600, 60, 1};  // hours[:minutes[:seconds]]
    for (std::size_t k = 0; k < rest.size(); ++k) seconds += rest[k] * unit[k];
  } else {
    const std::vector<double> f = fields(v);
    seconds = f.size() == 3 ? f[0] * 3600 + f[1] * 60 + f[2]  // hours:minutes:seconds
                            : f[0] * 60 + (f.size() == 2 ? f[1] : 0);  // minutes[:seconds]
  }
  // ("A time limit of zero requests that no time limit be imposed"; SLURM counts whole minutes,
  // rounding seconds up.)
  return seconds == 0 ? INFINITY : std::ceil(seconds / 60) * 60;
}

std::string slurm_script(const Campaign& c, const SlurmOptions& s, const fs::path& sim) {
  const fs::path dir = fs::absolute(c.out).lexically_normal();
  std::string runs;
  for (const auto &p : c.points) {
    runs += ' ';
    runs += shell_quote(p.name);
  }
  std::string h;
  h += "#!/bin/bash\n";
  h += fmt::format("# granflow campaign '{}': {} runs, one SLURM array task each. Written by `sim campaign --slurm`.\n",
                   c.name, c.points.size());
  h += fmt::format("# Submit: sbatch {}    Progress: {} status {}\n", shell_word((dir / "slurm.sh").string()),
                   shell_word(sim.string()), shell_word(dir.string()));
  h += "#\n# The task runs `sim run` the first time and `sim resume` on any restart (requeue, preemption,\n"
       "# node failure): it continues from the newest checkpoint, bitwise as if never stopped.\n"
       "# USR1 (120 s before the time limit) and TERM (scontrol requeue, preemption, scancel) are\n"
       "# forwarded to sim, which checkpoints and exits 3; after USR1 the task requeues itself.\n";
  h += fmt::format("#SBATCH --job-name=granflow-{}\n", c.name);
  h += fmt::format("#SBATCH --array=0-{}{}\n", c.points.size() - 1,
                   s.max_running > 0 ? fmt::format("%{}", s.max_running) : "");
  h += "#SBATCH --requeue\n";
  h += "#SBATCH --signal=B:USR1@120\n";
  h += "#SBATCH --open-mode=append\n";
  h += fmt::format("#SBATCH --output={}\n", (dir / "logs" / "slurm-%A_%a.out").string());
  h += "#SBATCH --ntasks=1\n";
  h += fmt::format("#SBATCH --cpus-per-task={}\n", s.cpus_per_task);
  if (!s.time.empty()) h += fmt::format("#SBATCH --time={}\n", s.time);
  if (!s.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", s.partition);
  if (!s.account.empty()) h += fmt::format("#SBATCH --account={}\n", s.account);
  for (const auto& e : s.extra) h += fmt::format("#SBATCH {}\n", e);
  h += "\nset -u\n";
  h += fmt::format("SIM={}\n", shell_quote(sim.string()));
  h += fmt::format("CAMPAIGN={}\n", shell_quote(dir.string()));
  h += fmt::format("RUNS=({})\n", runs.substr(1));
  h += R"SH(if ! [[ "${SLURM_ARRAY_TASK_ID:-}" =~ ^[0-9]+$ ]] || [ "$SLURM_ARRAY_TASK_ID" -ge "${#RUNS[@]}" ]; then
  echo "granflow: SLURM_ARRAY_TASK_ID='${SLURM_ARRAY_TASK_ID:-}' is not a task of this array (0 to $((${#RUNS[@]} - 1))): submit it with sbatch $CAMPAIGN/slurm.sh" >&2
  exit 2
fi
NAME=${RUNS[$SLURM_ARRAY_TASK_ID]}
DIR="$CAMPAIGN/runs/$NAME"
THREADS=${SLURM_CPUS_PER_TASK:-1}
mkdir -p "$CAMPAIGN/state"
echo "granflow: task $SLURM_ARRAY_TASK_ID ($NAME) job ${SLURM_JOB_ID:-?} on $(hostname) restart ${SLURM_RESTART_COUNT:-0} at $(date '+%F %T')"

child=""
requeue_self=0
# The exit statuses of a sim that the forwarded signals end before it can catch them (a string:
# bash before 4.4 takes an empty array for an unbound variable under set -u).
forwarded=""
on_usr1() { requeue_self=1; [ -n "$child" ] && kill -USR1 "$child" 2>/dev/null && forwarded="$forwarded $((128 + $(kill -l USR1)))"; }
on_term() { [ -n "$child" ] && kill -TERM "$child" 2>/dev/null && forwarded="$forwarded $((128 + $(kill -l TERM)))"; }
trap on_usr1 USR1
trap on_term TERM INT HUP

# Whether another process holds the run's lock (a second copy of this task, after a double
# submission): that copy is left to go on, and this one touches nothing.
locked_by_another() { [ -e "$DIR/.lock" ] && command -v flock >/dev/null && ! flock -n "$DIR/.lock" true; }
if locked_by_another; then
  echo "granflow: another process holds $DIR/.lock (a second copy of this task?): leaving $DIR to it"
  exit 1
fi

if [ -f "$DIR/checkpoints/checkpoint.h5" ] || [ -f "$DIR/checkpoints/checkpoint.prev.h5" ] ||
   [ -f "$DIR/checkpoints/checkpoint.new.h5" ]; then
  echo "granflow: sim resume $DIR"
  "$SIM" resume "$DIR" --threads "$THREADS" &
elif [ -f "$DIR/run.ini" ]; then
  # Stopped before its first checkpoint: sim resume starts it again, under the run's lock (so a
  # second copy of this task, after a double submission, is refused and touches nothing).
  echo "granflow: sim resume $DIR (no checkpoint yet: it starts again)"
  "$SIM" resume "$DIR" --threads "$THREADS" &
else
  # No run.ini: stopped before it wrote its parameters, so nothing was computed; cleared (no
  # process held its lock above).
  if [ -e "$DIR" ]; then echo "granflow: $DIR has no run.ini: starting it again"; rm -rf "$DIR"; fi
  echo "granflow: sim run --out $DIR"
  "$SIM" run --config "$CAMPAIGN/configs/$NAME.ini" --out "$DIR" --threads "$THREADS" &
fi
child=$!
# A trapped signal interrupts `wait`: wait again while sim is still checkpointing.
while :; do
  wait "$child"; rc=$?
  kill -0 "$child" 2>/dev/null || break
done
if [ "$rc" -gt 128 ]; then wait "$child" 2>/dev/null; rc=$?; fi
for sent in $forwarded; do
  if [ "$rc" = "$sent" ]; then
    # Ended by the signal it was sent, in its first milliseconds (before main sets the handlers):
    # nothing was computed, so nothing is lost; as a stop after a checkpoint.
    echo "granflow: sim ended by the forwarded signal as it started (exit status $rc): nothing was lost"
    rc=3
  fi
done
case "$rc" in
  0) rm -f "$CAMPAIGN/state/$NAME.failed"; echo "granflow: $NAME finished" ;;
  3) rm -f "$CAMPAIGN/state/$NAME.failed"  # (stopped cleanly: it goes on from its checkpoint)
     echo "granflow: $NAME interrupted (after a checkpoint, or before its resume went on)"
     if [ "$requeue_self" = 1 ] && [ -n "${SLURM_JOB_ID:-}" ]; then
       echo "granflow: requeueing job $SLURM_JOB_ID"
       scontrol requeue "$SLURM_JOB_ID" ||
         echo "granflow: scontrol requeue failed: submit the task again (sbatch --array=$SLURM_ARRAY_TASK_ID $CAMPAIGN/slurm.sh) or run sim campaign again; it resumes from the checkpoint"
     fi ;;
  *) if [ "$rc" = 2 ] && locked_by_another; then  # (refused by the lock that another copy took meanwhile)
       echo "granflow: another process holds $DIR/.lock: leaving $DIR to it"
     else
       echo "exit status $rc (SLURM job ${SLURM_JOB_ID:-?}, see logs/slurm-*_$SLURM_ARRAY_TASK_ID.out)" > "$CAMPAIGN/state/$NAME.failed"
       echo "granflow: $NAME failed with exit status $rc"
     fi ;;
esac
exit "$rc"
)SH";
  return h;
}

int write_slurm(const Campaign& c, const Options& o) {
  const SlurmOptions& s = o.slurm_options;
  check_slurm_word("partition", s.partition);
  // (The batch script asks for USR1 120 s before the limit, and then checkpoints and requeues.)
  if (const double limit = check_slurm_time(s.time); limit <= 120)
    throw InputError(fmt::format("--time {} ends a task no later than the time-limit warning, which comes 120 s before "
                                 "the end: each task would checkpoint and requeue itself before it ran a step, for "
                                 "ever; give more than 2 minutes, better 10 or more (0 for none)",
                                 s.time));
  else if (limit < 600)
    std::cerr << fmt::format("sim campaign: warning: --time {} is under 10 minutes: the time-limit warning comes 120 s "
                             "before the end, so each task would run {:.0f} s before it checkpoints and requeues itself\n",
                             s.time, limit - 120);
  if (s.max_running < 0) throw InputError(fmt::format("--max-running = {} is negative (0: no limit)", s.max_running));
  check_slurm_word("account", s.account);
  if (s.cpus_per_task < 1 || s.cpus_per_task > 1024)
    throw InputError(fmt::format("--cpus-per-task = {} is outside its valid range [1, 1024]", s.cpus_per_task));
  for (const auto& e : s.extra) {
    // (One option: sbatch reads every blank-separated word of an #SBATCH line as one, and two
    // would slip the second past the check below.)
    if (e.rfind("--", 0) != 0 || e.find_first_of(" \t\n") != std::string::npos)
      throw InputError(fmt::format("--sbatch '{}' must be one sbatch option starting with --, as --name=value without "
                                   "blanks",
                                   e));
    // The script's own directives: a later #SBATCH line would override one (sbatch takes the last),
    // and the checkpoint before the time limit and the requeue after it depend on them. (sbatch
    // also takes a unique prefix of an option's name for it: a prefix of one of them is refused too.)
    const std::string name = e.substr(2, e.find('=') - 2);
    static const std::map<std::string, std::string> own = {
        {"array", "--max-running for its %N"}, {"requeue", ""}, {"no-requeue", ""}, {"signal", ""},
        {"open-mode", ""}, {"output", ""}, {"ntasks", ""}, {"cpus-per-task", "--cpus-per-task"},
        {"time", "--time"}, {"partition", "--partition"}, {"account", "--account"},
        {"job-name", "name = ... under [campaign] (the job is granflow-NAME)"}};
    // (The script's --output holds sim's messages too: its errors and interruptions would leave
    // the log that the task's own messages point to.)
    if (!name.empty() && std::string("error").rfind(name, 0) == 0)
      throw InputError(fmt::format("--sbatch '{}' would send sim's messages (its errors, its interruptions) away from the "
                                   "task's log, logs/slurm-%A_%a.out, which its own messages point to: leave --error "
                                   "unset",
                                   e));
    for (const auto& [directive, instead] : own)
      if (!name.empty() && directive.rfind(name, 0) == 0)
        throw InputError(fmt::format("--sbatch '{}' would override the script's own --{}{}", e,
                                     directive == "no-requeue" ? "requeue" : directive,
                                     instead.empty() ? ", which its checkpoint before the time limit and its requeue "
                                                       "depend on"
                                                     : fmt::format(": give {}", instead)));
  }
  // (The #SBATCH --output line holds the folder's path: sbatch splits such lines at blanks, stops
  // at quotes, and reads %j, %x, %u, ... in the path as its own placeholders.)
  if (const std::string folder = fs::absolute(c.out).lexically_normal().string();
      folder.find_first_not_of(kPlainWordCharacters) != std::string::npos || folder.find('%') != std::string::npos)
    throw InputError(fmt::format("the campaign folder '{}' has a blank, a quote, a % or another character that an "
                                 "#SBATCH --output line cannot hold as it is: give --out (or [campaign] out) a path of "
                                 "letters, digits and _./-+=:,@",
                                 folder));
  const std::string script = slurm_script(c, s, o.sim_binary);
  create_folder(c, json{{"jobs", static_cast<int>(c.points.size())}, {"launcher", "slurm"}});
  const fs::path file = c.out / "slurm.sh";
  run_dir::write_atomically(file, script);
  fs::permissions(file, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read |
                            fs::perms::others_exec);
  std::cout << fmt::format("wrote {} ({} array tasks)\nsubmit with: sbatch {}\nprogress:    sim status {}\n", file.string(),
                           c.points.size(), shell_word(file.string()), shell_word(c.out.string()));
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// Local run

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_stop(int sig) { g_stop = sig; }

// The lock on the campaign folder. Children inherit its descriptor, so it stays held until the
// last run of a killed coordinator has written its final checkpoint and exited.
class FolderLock {
 public:
  explicit FolderLock(const fs::path& dir) {
    const fs::path file = dir / "state" / "lock";
    fd_ = ::open(file.c_str(), O_RDWR | O_CREAT, 0644);
    if (fd_ < 0) throw IoError(fmt::format("cannot open '{}': {}", file.string(), std::strerror(errno)));
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) {
      write_pid();
      return;
    }
    const std::string holder = trim(read_text(file));
    const long pid = holder.empty() ? 0 : std::strtol(holder.c_str(), nullptr, 10);
    if (pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM) &&
        read_text(fmt::format("/proc/{}/cmdline", pid)).find("campaign") != std::string::npos)
      throw InputError(fmt::format("campaign folder '{}' is being run by sim campaign (pid {})", dir.string(), pid));
    // A coordinator that was killed: its runs are still checkpointing; wait for them.
    std::cerr << "sim campaign: waiting for the runs of a stopped sim campaign to exit...\n";
    for (int k = 0; k < 1200 && !g_stop; ++k) {
      if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) {
      write_pid();
      return;
    }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    throw InputError(fmt::format("campaign folder '{}' is still locked by runs of an earlier sim campaign", dir.string()));
  }
  ~FolderLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  void write_pid() {
    const std::string pid = fmt::format("{}\n", ::getpid());
    if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) < 0)
      throw IoError("cannot write the campaign lock file");
  }
  int fd_ = -1;
};

pid_t start_child(const fs::path& dir, const Point& p, const fs::path& sim, int threads, bool resume) {
  const fs::path run = fs::absolute(dir / "runs" / p.name).lexically_normal();
  std::vector<std::string> args{sim.string()};
  if (resume) {
    args.insert(args.end(), {"resume", run.string()});
  } else {
    const fs::path cfg = fs::absolute(dir / "configs" / config_name(p)).lexically_normal();
    args.insert(args.end(), {"run", "--config", cfg.string(), "--out", run.string()});
  }
  args.insert(args.end(), {"--threads", std::to_string(threads)});
  const fs::path log = dir / "logs" / (p.name + ".log");
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw IoError(fmt::format("cannot fork: {}", std::strerror(errno)));
  if (pid == 0) {
    // The run checkpoints and stops if the coordinator dies (even by SIGKILL).
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(kExitInterrupted);
    const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    const int in = ::open("/dev/null", O_RDONLY);
    if (out >= 0) {
      ::dup2(out, STDOUT_FILENO);
      ::dup2(out, STDERR_FILENO);
    }
    if (in >= 0) ::dup2(in, STDIN_FILENO);
    struct sigaction sa {};
    sa.sa_handler = SIG_DFL;
    for (int sig : kStopSignals) ::sigaction(sig, &sa, nullptr);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(sim.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

int run_local(const Campaign& c, const Options& o) {
  const int threads = resolve_threads(o);
  check_existing(c);  // before anything is written (and before the bench)
  // Signals: stop starting runs, forward to the running ones, wait for their checkpoints.
  handle_stop_signals(on_stop);

  json extra{{"jobs", o.jobs}, {"threads_per_run", threads}, {"launcher", "local"}};
  if (o.ns_per_particle_step) extra["ns_per_particle_step"] = *o.ns_per_particle_step;
  create_folder(c, extra);
  FolderLock lock(c.out);

  std::vector<RunView> todo;
  int done = 0, elsewhere = 0;
  for (const auto& p : c.points) {
    RunView v = inspect(c.out, p);
    if (v.state == State::kDone) {
      ++done;
    } else if (v.state == State::kRunning) {
      // Not ours (we hold the lock): a SLURM task or a hand-started sim on this folder.
      ++elsewhere;
      std::cerr << fmt::format("sim campaign: {} is running elsewhere (its status is fresh); left to it\n", v.name);
    } else {
      todo.push_back(std::move(v));
    }
  }
  const int n = static_cast<int>(c.points.size());
  std::cerr << fmt::format("sim campaign {}: {} runs, {} done, {} to run, {} at a time with {} thread(s) each\n", c.name, n,
                           done, todo.size(), o.jobs, threads);
  // (Only where the runs to do would crowd the cores: a last run or two with many jobs do not.)
  if (const std::string w = oversubscription_warning(o.jobs, threads);
      !w.empty() && std::min<int>(o.jobs, static_cast<int>(todo.size())) * threads > cores())
    std::cerr << "sim campaign: WARNING: " << w << "\n";
  if (todo.empty()) return elsewhere > 0 ? kExitInterrupted : kExitOk;
  std::stable_sort(todo.begin(), todo.end(),
                   [](const RunView& a, const RunView& b) { return a.remaining_particle_steps > b.remaining_particle_steps; });
  if (!o.ns_per_particle_step && !g_stop) {
    // The bench speed is for the ETA of `sim status` before any run reports its own speed.
    try {
      const Speed s = measure_speed(o.sim_binary, threads);
      json m = read_json(c.out / kMarker).value_or(json::object());
      m["ns_per_particle_step"] = s.ns_per_particle_step;
      run_dir::write_atomically(c.out / kMarker, m.dump(2) + "\n");
    } catch (const std::exception& e) {
      std::cerr << "sim campaign: warning: " << e.what() << "\n";
    }
  }

  std::map<pid_t, std::string> children;
  std::size_t next = 0;
  int failed = 0, failed_bad_input = 0, interrupted = 0;
  bool forwarded = false;
  auto last_report = std::chrono::steady_clock::now();
  while (true) {
    // Reap finished runs.
    int status = 0;
    pid_t pid;
    while ((pid = ::waitpid(-1, &status, WNOHANG)) > 0) {
      const auto it = children.find(pid);
      if (it == children.end()) continue;
      const std::string name = it->second;
      children.erase(it);
      const int rc = run_exit_status(status, g_stop != 0);
      const fs::path marker = c.out / "state" / (name + ".failed");
      if (rc == kExitOk) {
        ++done;
        std::error_code ec;
        fs::remove(marker, ec);
        std::cerr << fmt::format("sim campaign: {} finished ({}/{} done)\n", name, done, n);
      } else if (rc == kExitInterrupted) {
        ++interrupted;
        std::cerr << fmt::format("sim campaign: {} interrupted (after a checkpoint, or before its resume went on)\n",
                                 name);
      } else {
        ++failed;
        if (rc == kExitBadInput) ++failed_bad_input;
        run_dir::write_atomically(marker, fmt::format("exit status {} (see logs/{}.log)\n", rc, name));
        std::cerr << fmt::format("sim campaign: {} FAILED with exit status {}; see {}\n", name, rc,
                                 (c.out / "logs" / (name + ".log")).string());
      }
    }
    if (g_stop && !forwarded) {
      std::cerr << fmt::format("sim campaign: signal {}: stopping {} running run(s) at their next step\n",
                               static_cast<int>(g_stop), children.size());
      for (const auto& [child, name] : children) ::kill(child, SIGTERM);
      forwarded = true;
    }
    while (!g_stop && static_cast<int>(children.size()) < o.jobs && next < todo.size()) {
      const RunView& v = todo[next++];
      const fs::path run = c.out / "runs" / v.name;
      std::error_code ec;
      const bool resume = any_checkpoint(run / "checkpoints");
      if (!resume && fs::exists(run, ec)) {
        // It stopped before its first checkpoint (a crash during preparation): nothing to keep.
        std::cerr << fmt::format("sim campaign: {} has no checkpoint: starting it again\n", v.name);
        fs::remove_all(run);
      }
      fs::remove(c.out / "state" / (v.name + ".failed"), ec);
      const pid_t child = start_child(c.out, {v.name, v.params}, o.sim_binary, threads, resume);
      children[child] = v.name;
      std::cerr << fmt::format("sim campaign: {} {} (pid {})\n", resume ? "resuming" : "starting", v.name, child);
    }
    if (children.empty()) break;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_report > std::chrono::minutes(5)) {
      json m = read_json(c.out / kMarker).value_or(json::object());
      const Overview ov = overview(c.out, c.points, m);
      std::cerr << fmt::format("sim campaign: {}; ETA {}\n", ov.counts_text(), format_duration(ov.eta_seconds));
      last_report = now;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (g_stop && done < n) {
    std::cerr << fmt::format("sim campaign: interrupted; run the same command again to continue\n");
    return kExitInterrupted;
  }
  if (failed > 0) {
    std::cerr << fmt::format("sim campaign: {} run(s) failed (see {}/state); {}\n", failed, c.out.string(),
                             retry_advice(failed_bad_input > 0));
    return kExitFailure;
  }
  if (interrupted > 0) {
    std::cerr << fmt::format("sim campaign: {} run(s) were interrupted from outside; run the command again to continue\n",
                             interrupted);
    return kExitInterrupted;
  }
  if (elsewhere > 0) {
    std::cerr << fmt::format("sim campaign: {} run(s) running elsewhere are not finished yet\n", elsewhere);
    return kExitInterrupted;
  }
  std::cerr << fmt::format("sim campaign {}: all {} runs finished\n", c.name, n);
  return kExitOk;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

std::vector<double> parse_values(const std::string& text, const std::string& where) {
  std::vector<double> out;
  for (const std::string& item : split_items(text, where)) {
    if (item.empty()) throw InputError(fmt::format("{}: empty item in the list '{}'", where, trim(text)));
    if (item.rfind("logrange", 0) == 0) {
      const auto v = expand_range(item, where, true);
      out.insert(out.end(), v.begin(), v.end());
    } else if (item.rfind("range", 0) == 0) {
      const auto v = expand_range(item, where, false);
      out.insert(out.end(), v.begin(), v.end());
    } else {
      out.push_back(parse_number_item(item, where));
    }
  }
  for (std::size_t a = 0; a < out.size(); ++a)
    for (std::size_t b = a + 1; b < out.size(); ++b)
      if (out[a] == out[b]) throw InputError(fmt::format("{}: the value {} appears twice", where, exact_decimal(out[a])));
  return out;
}

Campaign load_campaign(const fs::path& file, const std::optional<fs::path>& out) {
  Campaign c;
  const Sections s = read_sections(file, c.source_text);
  auto where = [&](const char* section, const std::string& key, int line) {
    return fmt::format("campaign file '{}', line {}, [{}] {}", file.string(), line, section, key);
  };
  for (const auto& [key, e] : s.campaign)
    if (key != "name" && key != "out")
      throw InputError(fmt::format("{}: unknown key (known in [campaign]: name, out)", where("campaign", key, e.line)));
  c.name = s.campaign.count("name") ? s.campaign.at("name").value : file.stem().string();
  for (char ch : c.name)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.'))
      throw InputError(fmt::format("{}: '{}' may hold only letters, digits, '_', '-' and '.'",
                                   where("campaign", "name", s.campaign.count("name") ? s.campaign.at("name").line : 0),
                                   c.name));
  if (c.name.empty() || c.name == "." || c.name == "..")
    throw InputError(fmt::format("campaign file '{}': the campaign needs a name ([campaign] name)", file.string()));
  if (out) c.out = *out;
  else if (s.campaign.count("out")) c.out = s.campaign.at("out").value;
  else c.out = fs::path("campaigns") / c.name;

  // [run]: shared parameters, checked here against the option list, validated per point below.
  const po::options_description params = parameter_options();
  po::variables_map shared;
  for (const auto& [key, e] : s.run) {
    // An init-capture: clang 14 (the fuzz build) cannot capture a structured binding itself.
    const bool is_axis =
        std::any_of(std::begin(kAxes), std::end(kAxes), [&name = key](const Axis& a) { return name == a.key; });
    if (is_axis)
      throw InputError(fmt::format("{}: a grid parameter belongs in [grid] (a single value is fine there)",
                                   where("run", key, e.line)));
    if (key == "threads")
      throw InputError(
          fmt::format("{}: threads are set per campaign (--jobs, --threads-per-run), not per run", where("run", key, e.line)));
    if (!params.find_nothrow(key, false)) {
      const std::string meant = did_you_mean(params, key, false);
      throw InputError(fmt::format("{}: unknown parameter{}", where("run", key, e.line),
                                   meant.empty() ? std::string(" (see sim run --help)") : meant));
    }
    shared.emplace(key, po::variable_value(boost::any(e.value), false));
  }

  // [grid]: the axes.
  for (const auto& [key, e] : s.grid)
    if (std::none_of(std::begin(kAxes), std::end(kAxes), [&name = key](const Axis& a) { return name == a.key; }))
      throw InputError(fmt::format(
          "{}: unknown grid key{} (known: mu-p, inertial-number, grains, delta, restitution, seed; other parameters go "
          "in [run])",
          where("grid", key, e.line), did_you_mean(params, key, false)));
  std::vector<std::vector<double>> values;
  std::vector<const Axis*> axes;
  for (const Axis& a : kAxes) {
    std::vector<double> v;
    if (s.grid.count(a.key)) {
      const Entry& e = s.grid.at(a.key);
      v = parse_values(e.value, where("grid", a.key, e.line));
      if (a.integer)
        for (double x : v)
          if (x != std::floor(x) || x < 0 || x > 1.8e19)
            throw InputError(fmt::format("{}: {} is not a whole number", where("grid", a.key, e.line), x));
    }
    values.push_back(v);
    axes.push_back(&a);
    if (v.size() > 1) c.axes.push_back(a.key);
  }
  std::size_t count = 1;
  for (const auto& v : values) count *= std::max<std::size_t>(1, v.size());
  if (count > 100000) throw InputError(fmt::format("campaign file '{}': the grid has {} points (at most 100000)", file.string(), count));

  // Expand: the first axis varies slowest.
  std::vector<std::size_t> index(values.size(), 0);
  std::set<std::string> names;
  for (std::size_t k = 0; k < count; ++k) {
    po::variables_map vm = shared;
    std::vector<std::string> parts, grid_values;  // (the values, for messages about the point)
    for (std::size_t a = 0; a < values.size(); ++a) {
      if (values[a].empty()) continue;
      const double x = values[a][index[a]];
      const std::string text = point_value_text(x, axes[a]->integer);
      vm.emplace(axes[a]->key, po::variable_value(boost::any(text), false));
      grid_values.push_back(fmt::format("{} = {}", axes[a]->key, text));
      if (values[a].size() > 1) parts.push_back(name_part(*axes[a], x));
    }
    Point p;
    p.name = parts.empty() ? "run" : fmt::format("{}", fmt::join(parts, "_"));
    const std::string point =
        grid_values.empty() ? "its one run" : fmt::format("grid point {} ({})", p.name, fmt::join(grid_values, ", "));
    try {
      p.params = parameters_from(vm);
    } catch (const InputError& e) {
      // Name the line of a shared [run] value that the message is about.
      const std::string what = e.what();
      for (const auto& [key, entry] : s.run)
        if (what.find("--" + key + ":") != std::string::npos || what.find("parameter " + key + " ") != std::string::npos)
          throw InputError(fmt::format("{} ({}): {}", where("run", key, entry.line), point, what));
      throw InputError(fmt::format("campaign file '{}', {}: {}", file.string(), point, what));
    }
    if (!names.insert(p.name).second)
      throw InputError(fmt::format("campaign file '{}': two grid points would share the name {} (values that differ only "
                                   "beyond 4 significant digits)",
                                   file.string(), p.name));
    c.points.push_back(std::move(p));
    for (std::size_t a = values.size(); a-- > 0;) {
      if (values[a].size() <= 1) continue;
      if (++index[a] < values[a].size()) break;
      index[a] = 0;
    }
  }
  return c;
}

double schedule_seconds(std::vector<double> seconds, int jobs) {
  if (seconds.empty()) return 0;
  std::sort(seconds.begin(), seconds.end(), std::greater<>());
  std::vector<double> slots(static_cast<std::size_t>(std::max(1, jobs)), 0.0);
  for (double s : seconds) *std::min_element(slots.begin(), slots.end()) += s;
  return *std::max_element(slots.begin(), slots.end());
}

bool is_campaign_dir(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / kMarker, ec);
}

int print_campaign_status(const fs::path& dir, bool as_json, bool verify) {
  json marker;
  const std::vector<Point> points = folder_points(dir, marker);
  return show_status(dir, points, marker, as_json, verify);
}

int execute_campaign(const Options& given) {
  Options o = given;
  if (o.jobs < 1 || o.jobs > 1024) throw InputError(fmt::format("--jobs = {} is outside its valid range [1, 1024]", o.jobs));
  if (o.threads_per_run < 0 || o.threads_per_run > 1024)
    throw InputError(fmt::format("--threads-per-run = {} is outside its valid range [0, 1024] (0 = cores / jobs)",
                                 o.threads_per_run));
  if (o.ns_per_particle_step && !(*o.ns_per_particle_step > 0 && std::isfinite(*o.ns_per_particle_step)))
    throw InputError(fmt::format("--ns-per-particle-step = {} must be > 0", *o.ns_per_particle_step));
  if (int(o.dry_run) + int(o.status) + int(o.slurm) > 1)
    throw InputError("--dry-run, --status and --slurm exclude each other");
  if ((o.json || o.verify) && !o.status)
    throw InputError(fmt::format("{} goes with --status (sim campaign FILE --status {})", o.json ? "--json" : "--verify",
                                 o.json ? "--json" : "--verify"));
  if (o.sim_binary.empty()) o.sim_binary = self_binary();
  const Campaign c = load_campaign(o.file, o.out);
  if (o.dry_run) return dry_run(c, o);
  if (o.status) {
    if (!is_campaign_dir(c.out)) {
      check_existing(c);
      const auto n = static_cast<int>(c.points.size());
      if (o.json)
        std::cout << json{{"campaign", c.name}, {"directory", fs::absolute(c.out).lexically_normal().string()},
                          {"started", false}, {"runs", n},
                          {"done", 0}, {"running", 0}, {"failed", 0}, {"interrupted", 0}, {"pending", n}, {"finished", false}}
                         .dump(2)
                  << "\n";
      else
        std::cout << fmt::format("campaign {} ({}): not started: {} runs pending{}\n", c.name,
                                 fs::absolute(c.out).lexically_normal().string(), n,
                                 c.out.is_relative() ? " (out is relative to the current directory)" : "");
      return kExitOk;
    }
    check_existing(c);
    json marker;
    const std::vector<Point> points = folder_points(c.out, marker);
    return show_status(c.out, points, marker, o.json, o.verify);
  }
  if (o.slurm) return write_slurm(c, o);
  return run_local(c, o);
}

}  // namespace granflow::campaign
