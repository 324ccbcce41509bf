#include "run.hpp"

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <fcntl.h>
#include <sched.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <array>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cerrno>
#include <thread>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>

#include "campaign.hpp"
#include "checkpoint.hpp"
#include "cost.hpp"
#include "error.hpp"
#include "openmp_team.hpp"
#include "parameter_options.hpp"
#include "protocol.hpp"
#include "run_store.hpp"
#include "run_directory.hpp"
#include "text.hpp"
#include "summary.hpp"
#include "trajectory_store.hpp"
#include "stop_signals.hpp"
#include "verify.hpp"
#include "granflow/version.hpp"

namespace fs = std::filesystem;

namespace granflow {

namespace {

using Clock = std::chrono::steady_clock;
// The first stop signal (0: none). Lock-free, so that handlers may set it: they can run at once on
// two of the run's threads.
std::atomic<int> g_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

// The first signal is the one the run reports (a second, as from a launcher that sends TERM then
// INT, changes nothing: the checkpoint at the next step boundary is the same).
extern "C" void on_signal(int sig) {
  int none = 0;
  g_signal.compare_exchange_strong(none, sig);
}

// --threads: said on stderr where the build cannot give them (run.log records the team it got).
void ask_for_threads(int threads) {
  if (!set_team_size(threads))
    std::cerr << fmt::format("sim: WARNING: --threads {} asked, {} thread(s) used (a build without OpenMP runs on one)\n",
                             threads, team_size());
  // (The threads meet at every step: where they share cores, each step waits for a descheduled one.)
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  if (::sched_getaffinity(0, sizeof cpus, &cpus) == 0 && team_size() > CPU_COUNT(&cpus))
    std::cerr << fmt::format("sim: WARNING: {} threads on the {} core(s) this process may run on: they will share cores, "
                             "and every step waits for the slowest; --threads {} or fewer is faster (results do not "
                             "depend on it)\n",
                             team_size(), CPU_COUNT(&cpus), CPU_COUNT(&cpus));
}

std::string time_text(std::chrono::system_clock::time_point when) {
  return fmt::format("{:%Y-%m-%d %H:%M:%S}", fmt::localtime(std::chrono::system_clock::to_time_t(when)));
}

std::string now_text() { return time_text(std::chrono::system_clock::now()); }

class RunLog {
 public:
  explicit RunLog(const fs::path& file) : out_(file, std::ios::app) {}
  template <class... A>
  void line(fmt::format_string<A...> f, A&&... a) {
    out_ << "[" << now_text() << "] " << fmt::format(f, std::forward<A>(a)...) << "\n";
    out_.flush();
  }

 private:
  std::ofstream out_;
};

double eta_seconds(const Simulation& sim, double steps_per_second) {
  const auto& pr = sim.state().protocol;
  if (pr.shear_start_step < 0 || steps_per_second <= 0) return NAN;
  const std::int64_t end = pr.shear_start_step + pr.pre_strain_steps + pr.production_steps;
  return static_cast<double>(end - pr.step) / steps_per_second;
}

// A progress line on stderr: rewritten in place on a terminal, a plain line every 5 % otherwise.
class Progress {
 public:
  Progress() : tty_(::isatty(STDERR_FILENO) != 0), last_print_(Clock::now()) {}

  // `last`: the final line, printed whatever the interval (without it a run's progress ended at
  // the last multiple of 256 steps, 95 % on a pipe).
  void update(const Simulation& sim, double steps_per_second, bool last = false) {
    const auto& pr = sim.state().protocol;
    const double f = sim.stage_progress();
    const auto now = Clock::now();
    const double eta = pr.stage == Stage::kCompaction ? NAN : eta_seconds(sim, steps_per_second);
    const std::string text = fmt::format("{:<11} {:5.1f}%  strain {:.4f}  {:.0f} steps/s  ETA {}", stage_name(pr.stage),
                                         100 * f, sim.strain(), steps_per_second, format_eta(eta));
    if (tty_) {
      if (!last && now - last_print_ < std::chrono::milliseconds(500)) return;
      std::cerr << "\r" << text << "\033[K" << (last ? "\n" : "") << std::flush;
    } else {
      const int bucket = static_cast<int>(f * 20);
      if (!last && pr.stage == last_stage_ && bucket == last_bucket_) return;
      if (!last && pr.stage == Stage::kCompaction && pr.stage == last_stage_ && now - last_print_ < std::chrono::seconds(30))
        return;
      last_bucket_ = bucket;
      last_stage_ = pr.stage;
      std::cerr << text << "\n";
    }
    last_print_ = now;
  }
  static std::string format_eta(double s) {
    if (!std::isfinite(s)) return "--";
    const long t = std::lround(s);
    return fmt::format("{}:{:02}:{:02}", t / 3600, (t / 60) % 60, t % 60);
  }

 private:
  bool tty_;
  Clock::time_point last_print_;
  int last_bucket_ = -1;
  Stage last_stage_ = Stage::kGas;
};

// The newest checkpoint of the run, as status.json names it (step < 0: none yet).
struct LastCheckpoint {
  std::chrono::system_clock::time_point when{};
  std::int64_t step = -1;
  // "start", "interval", "stage end", "signal", "end", "changed parameters"; or, for the one a
  // resume goes on from, "before this resume" (its time: the file's)
  std::string why;
};

nlohmann::json status_json(const Simulation& sim, const RunStore& store, double steps_per_second,
                           const LastCheckpoint& last) {
  const auto& pr = sim.state().protocol;
  nlohmann::json j;
  j["stage"] = stage_name(pr.stage);
  j["step"] = pr.step;
  j["strain"] = sim.strain();
  j["finished"] = sim.finished();
  // As text to read, and as its step, UTC time and reason for scripts.
  const bool any = last.step >= 0;
  j["last_checkpoint"] = any ? nlohmann::json(fmt::format("{} (step {}, {})", time_text(last.when), last.step, last.why))
                             : nlohmann::json(nullptr);
  j["last_checkpoint_step"] = any ? nlohmann::json(last.step) : nlohmann::json(nullptr);
  j["last_checkpoint_utc"] =
      any ? nlohmann::json(fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", fmt::gmtime(std::chrono::system_clock::to_time_t(last.when))))
          : nlohmann::json(nullptr);
  j["last_checkpoint_reason"] = any ? nlohmann::json(last.why) : nlohmann::json(nullptr);
  j["steps_per_second"] = steps_per_second;
  const double eta = eta_seconds(sim, steps_per_second);
  j["eta_seconds"] = std::isfinite(eta) ? nlohmann::json(eta) : nlohmann::json(nullptr);
  j["frames"] = store.sealed_frames();
  j["sealed_samples"] = store.sealed_samples();
  j["pid"] = static_cast<long>(::getpid());
  j["host"] = run_dir::host_name();
  j["updated"] = now_text();
  return j;
}

// A write that failed (a full disk, a quota) has left the run as its last checkpoint has it: the
// checkpoint and the segments it counts are complete and synced; what was written since is
// discarded by the next `sim resume`. Says so, and how to go on (exit status 1).
[[noreturn]] void fail_write(const IoError& e, const fs::path& dir, RunLog& log, std::int64_t checkpoint_step) {
  const std::string where =
      checkpoint_step < 0 ? std::string("it has no checkpoint yet; `sim resume` starts it afresh")
                          : fmt::format("its last checkpoint (step {}) and every segment it counts are intact", checkpoint_step);
  log.line("ERROR: {}; stopped ({})", e.what(), where);
  throw IoError(fmt::format("{}\nsim: the run in '{}' stopped: {}; once the file system has room again, continue "
                            "with: sim resume {}",
                            e.what(), dir.string(), where, shell_word(dir.string())));
}

int drive_unguarded(Simulation& sim, RunStore& store, const fs::path& dir, const Parameters& p, RunLog& log,
                    const LastCheckpoint& loaded);

// A finished run's last lines in run.log: its energy totals and its summary. A resume that finds
// the run finished writes them again (a kill after the last checkpoint may have left them out).
void log_totals(RunLog& log, const Simulation& sim, const Summary& summary) {
  const auto& e = sim.state().energy;
  log.line("energy since start: external work {:.8g}, dissipated collisional {:.8g}, sliding {:.8g}, wall {:.8g}, "
           "spring energy stored while sliding {:.8g}",
           e.external_work, e.dissipated_collisional, e.dissipated_sliding, e.dissipated_wall, e.sliding_spring_change);
  log.line("summary: {}", to_json(summary).dump());
}

// Runs `sim` to the end or to a signal, with checkpoints; returns the exit status.
// `loaded`: the checkpoint the run goes on from.
int drive(Simulation& sim, RunStore& store, const fs::path& dir, const Parameters& p, RunLog& log,
          const LastCheckpoint& loaded) {
  try {
    return drive_unguarded(sim, store, dir, p, log, loaded);
  } catch (const IoError& e) {
    fail_write(e, dir, log, store.checkpoint_step());
  } catch (const InstabilityError& e) {
    // Nothing of the broken state is written; the checkpoint before it stays the newest.
    const std::string what = fmt::format(
        "{} at step {}; the run stopped without writing this state (its last checkpoint is step {}). Check "
        "dt-factor, delta, wall-mass-ratio and wall-damping",
        e.what(), sim.state().protocol.step, store.checkpoint_step());
    log.line("ERROR: {}", what);
    throw InstabilityError(what);
  }
}

int drive_unguarded(Simulation& sim, RunStore& store, const fs::path& dir, const Parameters& p, RunLog& log,
                    const LastCheckpoint& loaded) {
  sim.on_frame = [&](const SimState& s) { store.frame(s); };
  sim.on_sample = [&](const ObservableSeries& series) { store.sample(sim.state(), series); };
  bool stage_ended = false;
  sim.on_stage = [&](Stage from, Stage to) {
    const auto& pr = sim.state().protocol;
    if (from == Stage::kCompaction) {
      log.line("compaction done at step {}: Ly0 = {:.8g} after {} windows of {} steps{}", pr.step, pr.ly_compacted,
               pr.window_ly_means.size(), pr.window_steps,
               sim.compaction_capped() ? " (WARNING: Ly not steady within the maximum compaction time)" : "");
      if (sim.compaction_capped())
        std::cerr << fmt::format("sim: WARNING: the compaction stopped at its maximum time with Ly still changing; "
                                 "the packing may not be dense (see run.log)\n");
      log.line("shear: gdot = {:.6g}, V_w = {:.6g}, pre-strain {} steps, production {} steps, sample every {} steps, "
               "frame every {} steps",
               pr.shear_rate, pr.wall_speed, pr.pre_strain_steps, pr.production_steps, pr.sample_interval,
               pr.frame_interval);
    }
    log.line("stage {} -> {} at step {}", stage_name(from), stage_name(to), pr.step);
    stage_ended = true;
  };

  Progress progress;
  const auto start = Clock::now();
  auto last_status = start, last_checkpoint_time = start;
  const auto checkpoint_every = std::chrono::duration<double>(p.checkpoint_every_minutes * 60.0);
  std::int64_t steps_done = 0;
  double steps_per_second = 0;
  LastCheckpoint last_checkpoint = loaded;
  auto checkpoint = [&](const char* why) {
    store.checkpoint(sim.state());
    last_checkpoint = {std::chrono::system_clock::now(), sim.state().protocol.step, why};
    log.line("checkpoint at step {} ({}): {} frames, {} samples sealed", sim.state().protocol.step, why,
             store.sealed_frames(), store.sealed_samples());
    if (const std::string path = store.take_write_path_note(); !path.empty())
      log.line("trajectory frames written {}", path);
    run_dir::write_atomically(dir / run_dir::kStatus, status_json(sim, store, steps_per_second, last_checkpoint).dump(2) + "\n");
    last_checkpoint_time = Clock::now();
  };
  // A checkpoint that stop() found due is written between two calls of sim.run, where no step is
  // under way (Simulation::run: inside a run of plain steps the next step has begun when stop()
  // is called).
  const char* due = nullptr;
  const auto stop = [&] {
    ++steps_done;
    if (g_signal) return true;
    if (stage_ended) {
      stage_ended = false;
      due = "stage end";
      return true;
    }
    if (steps_done % 256 != 0) return false;
    const auto now = Clock::now();
    const double elapsed = std::chrono::duration<double>(now - start).count();
    steps_per_second = elapsed > 0 ? steps_done / elapsed : 0;
    progress.update(sim, steps_per_second);
    if (now - last_status > std::chrono::seconds(10)) {
      run_dir::write_atomically(dir / run_dir::kStatus, status_json(sim, store, steps_per_second, last_checkpoint).dump(2) + "\n");
      last_status = now;
    }
    if (now - last_checkpoint_time >= checkpoint_every) due = "interval";
    return due != nullptr;
  };
  for (;;) {
    sim.run(stop);
    if (g_signal || !due) break;
    checkpoint(due);
    due = nullptr;
  }
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  steps_per_second = elapsed > 0 ? steps_done / elapsed : 0;
  progress.update(sim, steps_per_second, /*last=*/true);
  if (g_signal) {
    const int sig = g_signal;
    checkpoint("signal");
    log.line("interrupted by signal {} at step {}; continue with: sim resume {}", sig, sim.state().protocol.step,
             shell_word(dir.string()));
    std::cerr << fmt::format("sim: interrupted by signal {} at step {}; checkpoint written; continue with: sim resume {}\n",
                             sig, sim.state().protocol.step, shell_word(dir.string()));
    return kExitInterrupted;
  }
  checkpoint("end");
  const TrajectoryReader reader(dir);
  const Summary summary = summarize(p, reader.observables());
  log.line("finished at step {} ({:.1f} s in this session, {:.0f} steps/s); {} samples, {} frames",
           sim.state().protocol.step, elapsed, steps_per_second, summary.samples, reader.frames());
  log_totals(log, sim, summary);
  std::cout << to_json(summary).dump(2) << "\n";
  return kExitOk;
}

// Holds an exclusive lock on DIR/.lock for the life of the process, so that two sim processes
// never write one run (a requeued job starting while the old one still checkpoints, say).
class RunLock {
 public:
  explicit RunLock(const fs::path& dir) {
    const fs::path file = dir / ".lock";
    fd_ = ::open(file.c_str(), O_RDWR | O_CREAT, 0644);
    if (fd_ < 0) {
      const int error = errno;
      // (A directory this user cannot write, or a read-only file system: bad input, exit 2.)
      if (error == EACCES || error == EPERM || error == EROFS)
        throw InputError(fmt::format("cannot write in '{}' ({}): a run needs a directory it can write",
                                     dir.string(), std::strerror(error)));
      throw IoError(fmt::format("cannot open '{}': {}", file.string(), std::strerror(error)));
    }
    // A second or so of tries: `sim status` takes the lock shared for a moment to see whether a
    // process holds it, and must not make a resume that starts then fail.
    bool locked = false;
    for (int attempt = 0; attempt < 20 && !locked; ++attempt) {
      locked = ::flock(fd_, LOCK_EX | LOCK_NB) == 0;
      if (locked) break;
      if (errno != EWOULDBLOCK) {  // (no lock to be had here: say why, not "in use")
        const int error = errno;
        ::close(fd_);
        throw IoError(fmt::format("cannot lock '{}': {}", file.string(), std::strerror(error)));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (!locked) {
      ::close(fd_);
      throw InputError(fmt::format("'{}' is in use by another sim process (see its status.json); wait for it to stop",
                                   dir.string()));
    }
  }
  ~RunLock() { ::close(fd_); }
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;

 private:
  int fd_ = -1;
};

// The estimate of what a run (or what is left of it) will take, and its warnings (cost_warnings),
// on stderr and in run.log, before the work.
void say_cost(const Cost& cost, const std::string& estimate, const Parameters& p, const fs::path& dir, RunLog& log,
              const char* program) {
  log.line("estimated: {}", estimate);
  std::cerr << program << ": " << estimate << "\n";
  std::error_code ec;
  const fs::space_info space = fs::space(dir, ec);
  for (const std::string& w :
       cost_warnings(cost, ec ? INFINITY : static_cast<double>(space.available), p.compress_trajectory, team_size())) {
    log.line("WARNING: {}", w);
    std::cerr << program << ": WARNING: " << w << "\n";
  }
}

// 34567 -> "35000": an estimate's digits, no more.
std::string two_digits(std::int64_t n) {
  if (n < 100) return std::to_string(n);
  std::int64_t scale = 1;
  while (n / scale >= 100) scale *= 10;
  return std::to_string((n + scale / 2) / scale * scale);
}

// Prepares the gas and runs the whole protocol in `out` (created, holding run.ini); `warnings`
// (given on stderr already) go into run.log.
int start_fresh(const Parameters& p, const fs::path& out, const std::vector<std::string>& warnings = {}) {
  fs::create_directories(out / kSegmentDir);
  fs::create_directories(out / "checkpoints");
  if (p.threads > 0) ask_for_threads(p.threads);
  run_dir::write_atomically(out / run_dir::kParameters, to_ini(p));
  RunLog log(out / run_dir::kLog);
  log.line("granflow {} sim run, {} thread{}, parameter hash {}", creator_version(), team_size(), team_size() == 1 ? "" : "s",
           parameter_hash(p));
  for (const std::string& w : warnings) log.line("WARNING: {}", w);
  const Cost cost = estimate_cost(p);
  const ShearSchedule shear = shear_schedule(p);
  const std::string estimate = fmt::format(
      "{} steps of shear (pre-strain {}, production {}) after a compaction of roughly {} steps; {} frames, {} of "
      "trajectory{}",
      cost.shear_steps, shear.pre_strain_steps, shear.production_steps, two_digits(cost.compaction_steps),
      cost.frames, format_bytes(cost.trajectory_bytes), p.compress_trajectory ? " before compression" : "");
  say_cost(cost, estimate, p, out, log, "sim");
  Simulation sim(p);
  const auto& st = sim.state();
  log.line("prepared: N = {} bulk grains, 2 x {} wall grains, Lx = {:.6g}, gas Ly = {:.6g}, seed {}", st.bulk_count,
           st.wall_count, st.lx, st.ly(), p.seed);
  RunStore store(out, p, StoreCounters{}, -1);
  const LastCheckpoint first{std::chrono::system_clock::now(), 0, "start"};
  try {
    store.checkpoint(sim.state());  // a run is resumable from its first step
    run_dir::write_atomically(out / run_dir::kStatus, status_json(sim, store, 0, first).dump(2) + "\n");
  } catch (const IoError& e) {
    fail_write(e, out, log, store.checkpoint_step());
  }
  return drive(sim, store, out, p, log, first);
}

}  // namespace

void install_signal_handlers() { handle_stop_signals(on_signal); }

int pending_signal() { return g_signal; }

int execute_run(const Parameters& p, const fs::path& out, const std::vector<std::string>& warnings) {
  install_signal_handlers();  // from the start: a signal before the loop is honoured at its first step
  if (fs::exists(out / run_dir::kParameters))
    throw InputError(fmt::format("--out '{}' already holds a run; to continue an unfinished one: sim resume {}",
                                 out.string(), shell_word(out.string())));
  run_dir::check_usable_for_new_run(out);
  std::error_code ec;
  fs::create_directories(out, ec);  // (a path where no directory can be made is bad input)
  if (ec)
    throw InputError(fmt::format("--out '{}': cannot create the run directory ({})", out.string(), ec.message()));
  const RunLock lock(out);
  // (Again under the lock: another `sim run` into the same new directory may have begun there.)
  if (fs::exists(out / run_dir::kParameters))
    throw InputError(fmt::format("--out '{}' already holds a run (another sim began it just now); to continue it: "
                                 "sim resume {}",
                                 out.string(), shell_word(out.string())));
  return start_fresh(p, out, warnings);
}

namespace {
// The parameters a resumed run follows when run.ini changes them (--allow-parameter-change): the
// contact law's, read at every step (each pair's damping is re-derived from it on loading). The
// others the checkpoint's state has fixed, or fixes once shear starts: the grains (their number,
// sizes and preparation), the walls (load, speed, mass, damping), the protocol's step counts
// (pre-strain, samples, frames, the time step they are counted in), and the pair list, built with
// the skin (a larger one would let contacts close before the next rebuild).
constexpr std::array<const char*, 2> kFollowedOnResume = {"mu-p", "restitution"};
bool followed_on_resume(const std::string& key) {
  return std::find(kFollowedOnResume.begin(), kFollowedOnResume.end(), key) != kFollowedOnResume.end();
}

}  // namespace

int execute_resume(const fs::path& dir, const ResumeOptions& o) {
  install_signal_handlers();
  // Every check comes before the first write, so a refused resume changes nothing.
  run_dir::read_parameters(dir);  // (a run directory: a wrong path is named, and gets no lock file)
  if (!fs::is_directory(dir / "checkpoints"))
    throw InputError(fmt::format("'{}' has no checkpoints directory: not a resumable run", dir.string()));
  // Everything the resume goes on from is read under the run's lock: a resume started while another
  // process ends the run must see what that process left (it read the checkpoint first, went on
  // from the one before the run's last, and discarded the finished run's last segment: a user test).
  const RunLock lock(dir);
  Parameters p = run_dir::read_parameters(dir);
  if (!any_checkpoint(dir / "checkpoints") && fs::is_empty(dir / kSegmentDir)) {
    // Killed during preparation, before its first checkpoint: nothing was computed; start over.
    if (o.production_strain) p.production_strain = *o.production_strain;
    if (o.threads > 0) p.threads = o.threads;
    validate(p);
    std::cerr << fmt::format("sim resume: '{}' has no checkpoint yet (stopped during preparation): starting it\n",
                             dir.string());
    return start_fresh(p, dir);
  }
  LoadedCheckpoint loaded;
  try {
    loaded = load_checkpoint(dir / "checkpoints");
  } catch (const CheckpointError& e) {
    throw InputError(e.what());
  }
  const std::string hash = parameter_hash(p);
  const bool parameters_changed = hash != loaded.checkpoint.parameter_hash;
  std::string changed;  // the changes in the hash, for the messages
  std::vector<ParameterChange> accepted;  // ... and for the parameter history
  std::vector<std::string> refused;
  if (parameters_changed) {
    for (const ParameterChange& c : parameter_changes(loaded.checkpoint.run_ini, to_ini(p))) {
      if (std::find_if(std::begin(kKeysOutsideTheHash), std::end(kKeysOutsideTheHash),
                       [&](const char* key) { return c.key == key; }) != std::end(kKeysOutsideTheHash))
        continue;  // (they may change without the flag)
      const std::string text = fmt::format("{} {} -> {}", c.key, c.before, c.after);
      changed += (changed.empty() ? "" : ", ") + text;
      accepted.push_back(c);
      if (!followed_on_resume(c.key)) refused.push_back(text);
    }
  }
  if (parameters_changed && !o.allow_parameter_change)
    throw InputError(fmt::format(
        "'{}' no longer matches the checkpoint: it changes {} (parameter hash {} in run.ini, {} in {}); restore "
        "run.ini{}",
        (dir / run_dir::kParameters).string(), changed.empty() ? "nothing named" : changed, hash,
        loaded.checkpoint.parameter_hash, loaded.file.string(),
        refused.empty() ? " or pass --allow-parameter-change" : ""));
  if (!refused.empty())
    throw InputError(fmt::format(
        "'{}' changes {}: the checkpoint's state has fixed {} (the grains and their preparation, the walls, the "
        "protocol's step counts, the pair list's skin), so a resumed run would not follow the change, even with "
        "--allow-parameter-change (only {} can change); restore run.ini, or start a new run",
        (dir / run_dir::kParameters).string(), fmt::join(refused, ", "), refused.size() == 1 ? "it" : "them",
        fmt::join(kFollowedOnResume, " and ")));
  const double ini_production_strain = p.production_strain;
  if (o.production_strain) {
    p.production_strain = *o.production_strain;
    validate(p);
  }
  const Protocol saved = loaded.checkpoint.state.protocol;  // (a copy: the state moves into the Simulation)
  const std::int64_t done = saved.step - saved.production_start_step;  // production steps
  const bool started = saved.production_start_step >= 0;
  const auto steps_for = [&](double strain) {
    return started ? Simulation::production_steps_for(saved, strain, p.time_step()) : 0;
  };
  // The least production strain that gives `steps` steps or more (whole sampling intervals, as
  // production_steps_for rounds), to six digits where they read back to enough, else every digit.
  const auto least_strain_for = [&](std::int64_t steps) {
    const std::int64_t intervals = (steps + saved.sample_interval - 1) / saved.sample_interval;
    const double least = static_cast<double>(intervals * saved.sample_interval) * saved.shear_rate * p.time_step();
    const std::string six = fmt::format("{:.6g}", least);
    return steps_for(std::stod(six)) >= steps ? six : exact_decimal(least);
  };
  // run.ini names less production than is done (where code before 109df0c cut a run short by
  // clamping): a resume that goes on as it is writes it again.
  const bool ini_names_less = started && steps_for(ini_production_strain) < done;
  {
    // Never below what is done (from --production-strain or run.ini): run.ini would then name less
    // production than the run has.
    const std::int64_t asked = steps_for(p.production_strain);
    if (started && asked < done) {
      const double strain_per_step = saved.shear_rate * p.time_step();
      const std::string enough = least_strain_for(done);
      throw InputError(fmt::format(
          "'{}' has done {} steps of production (strain {:.6g}); a production strain of {} ({}) is less: a run's "
          "production can be extended, not cut below what is done. To resume it as it is, pass "
          "--production-strain {} (what is done) or more{}",
          dir.string(), done, static_cast<double>(done) * strain_per_step, exact_decimal(p.production_strain),
          o.production_strain ? "--production-strain" : "run.ini", enough,
          o.production_strain ? "" : " (or set production-strain in run.ini to that)"));
    }
    // A finished run that is not extended simulates nothing more: a change would only relabel it.
    if (parameters_changed && saved.stage == Stage::kFinished && asked <= done)
      throw InputError(fmt::format(
          "'{}' is finished and this resume does not extend it: run.ini's change ({}) would be simulated nowhere, "
          "and would relabel the run; restore run.ini, or pass a larger --production-strain to go on with it",
          dir.string(), changed));
  }
  if (o.threads > 0) p.threads = o.threads;
  if (p.threads > 0) ask_for_threads(p.threads);
  RunStore store(dir, p, loaded.checkpoint.store, saved.step);
  store.set_parameter_history(
      with_recorded_changes(loaded.checkpoint.parameter_history, accepted, saved.step, stage_name(saved.stage)));
  store.verify_sealed();
  std::string verified;  // (said, and logged once the log is open)
  std::string checked_until;  // where a signal stopped the check
  if (o.verify) {
    const SealedDataVerdict verdict =
        verify_sealed_data(dir, loaded.checkpoint.store, "sim resume: verifying", [] { return g_signal != 0; });
    if (!verdict.ok())
      throw InputError(fmt::format("'{}': {}. The run was not continued (nothing was changed)", dir.string(),
                                   verdict.problem()));
    if (verdict.interrupted) {
      checked_until = fmt::format(" ({} of its {} sealed segments checked)", verdict.segments,
                                  loaded.checkpoint.store.segment_frames.size());
    } else {
      verified = verdict.summary();
      std::cerr << "sim resume: " << verified << "\n";
    }
  }
  // A signal during the checks (a --verify of a large archive takes a while) ends the resume before
  // it changes anything: nothing was computed, so there is nothing to checkpoint.
  if (g_signal) {
    std::cerr << fmt::format(
        "sim resume: stopped by signal {} before the run was continued{} (nothing was changed); to go on: "
        "sim resume {}\n",
        static_cast<int>(g_signal), checked_until, shell_word(dir.string()));
    return kExitInterrupted;
  }

  RunLog log(dir / run_dir::kLog);
  const std::string checkpoint_file = loaded.file.string();
  LastCheckpoint from{std::chrono::time_point_cast<std::chrono::system_clock::duration>(
                          std::chrono::file_clock::to_sys(fs::last_write_time(loaded.file))),
                      saved.step, saved.stage == Stage::kFinished ? "end" : "before this resume"};
  Simulation sim(p, std::move(loaded.checkpoint.state));
  sim.set_production_strain(p.production_strain);
  // (the stage it goes on in: an extended finished run's is production)
  log.line("granflow {} sim resume from {} at step {} ({}), {} thread{}", creator_version(), checkpoint_file,
           sim.state().protocol.step, stage_name(sim.state().protocol.stage), team_size(), team_size() == 1 ? "" : "s");
  if (!verified.empty()) log.line("{}", verified);
  for (const auto& w : loaded.warnings) {
    std::cerr << "sim resume: warning: " << w << "\n";
    log.line("WARNING: {}", w);
  }
  if (parameters_changed) {
    const std::string w = fmt::format("parameters changed since the checkpoint ({}; hash {} -> {}), continuing as asked",
                                      changed, loaded.checkpoint.parameter_hash, hash);
    std::cerr << "sim resume: warning: " << w << "\n";
    log.line("WARNING: {}", w);
  }
  if (!sim.finished()) {  // (an extension, or the rest of an interrupted run)
    const Cost left = remaining_cost(p, sim.state());
    say_cost(left, fmt::format("{} steps to go, {} frames, {} of trajectory{}", left.steps(), left.frames,
                               format_bytes(left.trajectory_bytes), p.compress_trajectory ? " before compression" : ""),
             p, dir, log, "sim resume");
  }
  try {
    // (Only where it changes. A finished run that this resume does not extend keeps its run.ini,
    // unless that names less production than is done: it simulates nothing.)
    if ((!sim.finished() || ini_names_less) && !run_dir::holds(dir / run_dir::kParameters, to_ini(p)))
      run_dir::write_atomically(dir / run_dir::kParameters, to_ini(p));
    complete_interrupted_save(dir / "checkpoints", loaded);
    for (const auto& name : store.discard_unsealed()) log.line("discarded segment {} (written after the checkpoint)", name);
    // A finished run's trajectory.h5 is left as its run wrote it (its creator is the code that
    // computed it) if it maps every sealed segment. A kill between the last checkpoint and the
    // index's replacement leaves the one before, which lacks the last segment: that is rewritten.
    const auto index_current = [&] {
      try {
        const TrajectoryReader reader(dir);
        return reader.frames() == store.sealed_frames() &&
               static_cast<std::int64_t>(reader.observables().samples()) == store.sealed_samples();
      } catch (const std::exception&) {  // (damaged in any way: written again)
        return false;
      }
    };
    if (!sim.finished() || !index_current()) store.write_index(sim.state());
    // An accepted change is checkpointed at once, at the step the run resumes from: a kill before
    // its next checkpoint would otherwise leave run.ini and the newest checkpoint's hash apart,
    // and a plain `sim resume` (a SLURM requeue's) would refuse to go on.
    if (parameters_changed) {
      store.checkpoint(sim.state());
      from = {std::chrono::system_clock::now(), sim.state().protocol.step, "changed parameters"};
      log.line("checkpoint at step {} with the changed parameters", sim.state().protocol.step);
    }
  } catch (const IoError& e) {
    fail_write(e, dir, log, store.checkpoint_step());
  }
  if (sim.finished()) {
    // (A larger strain that rounds to the same sampling intervals extends nothing either.)
    std::cerr << fmt::format(
        "sim resume: '{}' is already finished, after {} steps of production{}; pass --production-strain {} or more "
        "to extend it (by a sampling interval or more)\n",
        dir.string(), done,
        o.production_strain && *o.production_strain > ini_production_strain
            ? fmt::format(" (a production strain of {} ends at that step too)", exact_decimal(*o.production_strain))
            : "",
        least_strain_for(done + 1));
    // A kill after the run's last checkpoint and before its status.json left that file saying
    // unfinished (or missing): it is written again from the checkpoint. A status.json that says
    // finished at this step is left as it is.
    const bool status_current = [&] {
      try {
        const nlohmann::json j = run_dir::read_status(dir);
        return j.value("finished", false) && j.value("step", std::int64_t{-1}) == sim.state().protocol.step;
      } catch (const std::exception&) {
        return false;
      }
    }();
    try {
      if (!status_current)
        run_dir::write_atomically(dir / run_dir::kStatus, status_json(sim, store, 0, from).dump(2) + "\n");
    } catch (const IoError& e) {
      fail_write(e, dir, log, store.checkpoint_step());
    }
    const TrajectoryReader reader(dir);
    const Summary summary = summarize(p, reader.observables());
    log.line("already finished at step {}", sim.state().protocol.step);
    log_totals(log, sim, summary);
    std::cout << to_json(summary).dump(2) << "\n";
    return kExitOk;
  }
  return drive(sim, store, dir, p, log, from);
}

namespace {
// Whether a sim process runs the run now: true if one holds its lock (RunLock; a shared lock is
// refused while it does), false if none does and status.json was written on this machine (its
// `host`) or, which a running process rewrites every 10 s, is older than a minute. Otherwise
// unknown (null): on a file system where locks are local to a node (Lustre's localflock, some
// GPFS set-ups) or refused, a process on another node holds none that this one sees, and only
// the file's age tells (as sim campaign judges it). Opens nothing for writing, and creates no
// file (no lock file: no process ever ran it here).
nlohmann::json run_in_progress(const fs::path& dir, const nlohmann::json& status) {
  const std::optional<bool> held = run_dir::lock_held(dir);
  if (held == true) return true;
  const bool lock_free = held == false;
  // (Written on this machine, whose locks this process sees: none held, none runs it.)
  if (lock_free && run_dir::written_here(status)) return false;
  std::error_code ec;
  const auto written = fs::last_write_time(dir / run_dir::kStatus, ec);
  const bool stale = ec || fs::file_time_type::clock::now() - written > std::chrono::seconds(60);
  if (lock_free && stale) return false;
  return nullptr;
}
}  // namespace

int print_status(const fs::path& dir, bool json, bool verify) {
  if (campaign::is_campaign_dir(dir)) {
    return campaign::print_campaign_status(dir, json, verify);
  }
  const Parameters p = run_dir::read_parameters(dir);
  nlohmann::json running;
  nlohmann::json j;
  std::string hint;              // (a line after the fields of the text output)
  std::string trajectory_error;  // (trajectory.h5 or a segment it maps cannot be read)
  // A damaged status.json of a run with a checkpoint: the status all the same, from the
  // checkpoint, with what is wrong (elsewhere, as for any bad input, the error alone).
  std::string status_error;
  const bool has_status = fs::exists(dir / run_dir::kStatus);
  if (has_status) {
    try {
      j = run_dir::read_status(dir);
    } catch (const InputError& e) {
      if (std::error_code ec; !fs::is_directory(dir / "checkpoints", ec) || !any_checkpoint(dir / "checkpoints")) throw;
      status_error = e.what();
      j = nlohmann::json::object();
    }
  }
  if (!has_status && fs::is_directory(dir / "checkpoints")) {
    running = run_in_progress(dir, nullptr);
    // A run in its preparation (or stopped there): status.json comes after the first checkpoint.
    j = {{"stage", "preparation"}, {"finished", false}, {"running", running},         {"strain", 0.0},
         {"step", 0},              {"last_checkpoint", nullptr}, {"steps_per_second", nullptr},
         {"last_checkpoint_step", nullptr}, {"last_checkpoint_utc", nullptr}, {"last_checkpoint_reason", nullptr}};
    const bool checkpointed = any_checkpoint(dir / "checkpoints");
    if (running == false)
      hint = fmt::format("not running, stopped {} its first checkpoint: sim resume {} {} it",
                         checkpointed ? "after" : "before", shell_word(dir.string()), checkpointed ? "continues" : "starts");
  } else {
    if (!has_status) j = run_dir::read_status(dir);  // (not a run's directory: says so)
    // status.json is the last a process wrote: whether that process still runs, the lock says.
    running = run_in_progress(dir, status_error.empty() ? j : nlohmann::json(nullptr));
    j["running"] = running;
    if (!status_error.empty()) j["status_error"] = status_error;
    const bool finished = j.contains("finished") && j["finished"] == true;
    if (running == false && !finished) {
      j["eta_seconds"] = nullptr;  // (the ETA of a process that is gone)
      hint = fmt::format("not running (no sim process holds {}): continue with: sim resume {}",
                         (dir / ".lock").string(), shell_word(dir.string()));
    } else if (running.is_null() && !finished) {
      hint = fmt::format("running unknown: no process here holds {}, but status.json is under a minute old (a "
                         "process on another node, or one just stopped)",
                         (dir / ".lock").string());
    }
    if (fs::exists(dir / kTrajectoryFile)) {
      ObservableSeries series;
      try {
        const TrajectoryReader reader(dir);
        series = reader.observables();
        const std::string history = reader.parameter_history();
        // The changes a resume accepted: where they fall in production, its averages mix them.
        j["parameter_changes"] = history.empty() ? nlohmann::json::array() : nlohmann::json::parse(history);
      } catch (const InputError& e) {
        trajectory_error = e.what();
      } catch (const IoError& e) {  // a damaged or missing file is bad input (exit 2), as for analyze
        trajectory_error = e.what();
      } catch (const std::exception& e) {  // (its messages name the file; these may not)
        trajectory_error = fmt::format("'{}': {}", (dir / kTrajectoryFile).string(), e.what());
      }
      // (trajectory.h5's own damage, which names it and no segment: sim resume writes it again from
      // the segments, as a missing one.)
      if (const std::string index = (dir / kTrajectoryFile).string();
          !trajectory_error.empty() && trajectory_error.find(index) != std::string::npos &&
          trajectory_error.find(std::string(kSegmentDir) + "/") == std::string::npos)
        trajectory_error += fmt::format(" (damaged, or an incomplete copy?): restore it, or sim resume {} writes it "
                                        "again from the segments",
                                        shell_word(dir.string()));
      // (The status all the same, with what cannot be read, then exit 2: a missing segment, say.)
      if (!trajectory_error.empty()) j["trajectory_error"] = trajectory_error;
      if (series.samples() > 0) {
        // The summary's `strain` is the production strain; status keeps the total shear strain.
        nlohmann::json summary = to_json(summarize(p, series));
        summary["production_strain"] = summary["strain"];
        summary.erase("strain");
        j.update(summary);
      }
    } else {
      // (status.json comes after the first checkpoint, and trajectory.h5 with it: a copy without
      // it is what h5py users open gone, though the segments verify.)
      j["trajectory_error"] = trajectory_error = fmt::format(
          "'{}' is missing (an incomplete copy?): restore it, or sim resume {} writes it again from the segments",
          (dir / kTrajectoryFile).string(), shell_word(dir.string()));
    }
  }
  // The checkpoint a resume would go on from, read whole against its checksum: a run none of whose
  // checkpoints verify cannot be continued, whatever its status.json says.
  std::optional<LoadedCheckpoint> loaded;
  std::string checkpoint_error;
  if (std::error_code ec; fs::is_directory(dir / "checkpoints", ec) && any_checkpoint(dir / "checkpoints")) {
    try {
      loaded = load_checkpoint(dir / "checkpoints");
      j["checkpoint_warnings"] = loaded->warnings;
    } catch (const CheckpointError& e) {
      checkpoint_error = e.what();
    }
  } else if (fs::exists(dir / run_dir::kStatus, ec)) {  // (status.json comes after the first checkpoint)
    const std::string none = fmt::format("no checkpoint in '{}'", (dir / "checkpoints").string());
    if (j.value("finished", false))
      j["checkpoint_warnings"] = {none + ": the run cannot be extended"};
    else
      checkpoint_error = none;
  }
  if (!checkpoint_error.empty()) {
    j["checkpoint_error"] = checkpoint_error;
    hint.clear();  // (no "continue with sim resume": it cannot)
  }
  // Without status.json (lost, damaged, or before the first one), the checkpoint says where the run is.
  if (loaded && (!has_status || !status_error.empty())) {
    const Protocol& at = loaded->checkpoint.state.protocol;
    j["stage"] = stage_name(at.stage);
    j["step"] = at.step;
    j["strain"] = strain_at(at, p.time_step());
    j["finished"] = at.stage == Stage::kFinished;
    if (running == true && !status_error.empty())
      hint = fmt::format("status.json cannot be read now; stage, step and strain are those of the checkpoint at step "
                         "{}: the sim process that holds the run writes status.json again within seconds",
                         at.step);
    else if (at.stage == Stage::kFinished)
      hint = fmt::format("status.json is {}: sim resume {} writes it again", has_status ? "damaged" : "missing",
                         shell_word(dir.string()));
  }
  // Where a resume goes on from (status.json's last_checkpoint is the last one written, which may
  // since be lost or damaged).
  j["resume_from"] = loaded ? nlohmann::json(loaded->file.string()) : nlohmann::json(nullptr);
  j["resume_from_step"] = loaded ? nlohmann::json(loaded->checkpoint.state.protocol.step) : nlohmann::json(nullptr);
  // A finished checkpoint under a run.ini that asks for more production: an extension (sim resume
  // --production-strain) stopped before its first checkpoint. A plain sim resume goes on with it.
  if (loaded && loaded->checkpoint.state.protocol.stage == Stage::kFinished) {
    const Protocol& at = loaded->checkpoint.state.protocol;
    const std::int64_t done = at.step - at.production_start_step;
    if (at.production_start_step >= 0 && Simulation::production_steps_for(at, p.production_strain, p.time_step()) > done) {
      j["finished"] = false;
      if (running == false)  // (unknown: perhaps the extension runs on another node)
        hint = fmt::format("run.ini asks for a production strain of {}, more than the {:.6g} done (an extension "
                           "stopped before its first checkpoint?): continue with: sim resume {}",
                           exact_decimal(p.production_strain), static_cast<double>(done) * at.shear_rate * p.time_step(),
                           shell_word(dir.string()));
    }
  }
  SealedDataVerdict verdict;
  if (verify && checkpoint_error.empty()) {
    verdict = verify_sealed_data(dir, loaded ? loaded->checkpoint.store : StoreCounters{}, "sim status: verifying");
    verdict.add_to(j);
  } else if (verify) {
    j["verified"] = false;  // (what the checkpoints count cannot be known: checkpoint_error says why)
  }
  if (json) {
    std::cout << j.dump(2) << "\n";
  } else {
    for (auto it = j.begin(); it != j.end(); ++it) std::cout << fmt::format("{:<26} {}\n", it.key(), it.value().dump());
    if (!hint.empty()) std::cout << hint << "\n";
  }
  if (loaded)
    for (const std::string& w : loaded->warnings) std::cerr << "sim status: warning: " << w << "\n";
  // (Damage: the status with what is wrong, for scripts, and exit 2 with the message.)
  if (!checkpoint_error.empty())
    throw InputError(fmt::format("'{}': {}; sim resume cannot continue the run", dir.string(), checkpoint_error));
  if (!trajectory_error.empty() && verdict.ok()) throw InputError(trajectory_error);
  // (A process that holds the run rewrites status.json within seconds: caught mid-replacement or
  // damaged, it is no damage of the run's data.)
  if (!status_error.empty() && running != true) throw InputError(status_error);
  if (!verdict.ok()) throw InputError(fmt::format("'{}': {}", dir.string(), verdict.problem()));
  return kExitOk;
}

}  // namespace granflow
