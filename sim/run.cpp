#include "run.hpp"

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>

#include "error.hpp"
#include "h5.hpp"
#include "protocol.hpp"
#include "run_directory.hpp"
#include "summary.hpp"
#include "granflow/version.hpp"

namespace fs = std::filesystem;

namespace granflow {

namespace {

using Clock = std::chrono::steady_clock;

std::string now_text() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  return fmt::format("{:%Y-%m-%d %H:%M:%S}", fmt::localtime(t));
}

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

// A progress line on stderr: rewritten in place on a terminal, a plain line every 5 % otherwise.
class Progress {
 public:
  Progress() : tty_(::isatty(STDERR_FILENO) != 0), last_print_(Clock::now()) {}

  void update(const Simulation& sim, double steps_per_second) {
    const auto& pr = sim.state().protocol;
    const double f = sim.stage_progress();
    const auto now = Clock::now();
    const double eta = pr.stage == Stage::kCompaction ? NAN : eta_seconds(sim, steps_per_second);
    const std::string text = fmt::format("{:<11} {:5.1f}%  strain {:.4f}  {:.0f} steps/s  ETA {}", stage_name(pr.stage),
                                         100 * f, strain(sim), steps_per_second, format_eta(eta));
    if (tty_) {
      if (now - last_print_ < std::chrono::milliseconds(500)) return;
      std::cerr << "\r" << text << "\033[K" << std::flush;
    } else {
      const int bucket = static_cast<int>(f * 20);
      if (pr.stage == last_stage_ && bucket == last_bucket_) return;
      if (pr.stage == Stage::kCompaction && pr.stage == last_stage_ && now - last_print_ < std::chrono::seconds(30)) return;
      last_bucket_ = bucket;
      last_stage_ = pr.stage;
      std::cerr << text << "\n";
    }
    last_print_ = now;
  }
  void done() {
    if (tty_) std::cerr << "\n";
  }

  static double strain(const Simulation& sim) {
    const auto& pr = sim.state().protocol;
    if (pr.shear_start_step < 0) return 0.0;
    return pr.shear_rate * sim.parameters().time_step() * static_cast<double>(pr.step - pr.shear_start_step);
  }
  static double eta_seconds(const Simulation& sim, double steps_per_second) {
    const auto& pr = sim.state().protocol;
    if (pr.shear_start_step < 0 || steps_per_second <= 0) return NAN;
    const std::int64_t end = pr.shear_start_step + pr.pre_strain_steps + pr.production_steps;
    return static_cast<double>(end - pr.step) / steps_per_second;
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

nlohmann::json status_json(const Simulation& sim, double steps_per_second) {
  const auto& pr = sim.state().protocol;
  nlohmann::json j;
  j["stage"] = stage_name(pr.stage);
  j["step"] = pr.step;
  j["strain"] = Progress::strain(sim);
  j["finished"] = sim.finished();
  j["last_checkpoint"] = nullptr;
  j["steps_per_second"] = steps_per_second;
  const double eta = Progress::eta_seconds(sim, steps_per_second);
  j["eta_seconds"] = std::isfinite(eta) ? nlohmann::json(eta) : nlohmann::json(nullptr);
  j["samples"] = sim.observables().samples();
  j["updated"] = now_text();
  return j;
}

}  // namespace

int execute_run(const Parameters& p, const fs::path& out) {
  run_dir::check_usable_for_new_run(out);
  fs::create_directories(out);
  if (p.threads > 0) omp_set_num_threads(p.threads);
  run_dir::write_atomically(out / run_dir::kParameters, to_ini(p));
  RunLog log(out / run_dir::kLog);
  log.line("granflow {} ({}) sim run, {} threads, parameter hash {}", kVersion, kGitCommit, omp_get_max_threads(),
           parameter_hash(p));

  Simulation sim(p);
  const auto& st = sim.state();
  log.line("prepared: N = {} bulk grains, 2 x {} wall grains, Lx = {:.6g}, gas Ly = {:.6g}, seed {}", st.bulk_count,
           st.wall_count, st.lx, st.ly(), p.seed);
  sim.on_stage = [&](Stage from, Stage to) {
    const auto& pr = sim.state().protocol;
    if (from == Stage::kCompaction) {
      log.line("compaction done at step {}: Ly0 = {:.8g} after {} windows of {} steps{}", pr.step, pr.ly_compacted,
               pr.window_ly_means.size(), pr.window_steps,
               sim.compaction_capped() ? " (WARNING: Ly not steady within the maximum compaction time)" : "");
      log.line("shear: gdot = {:.6g}, V_w = {:.6g}, pre-strain {} steps, production {} steps, sample every {} steps",
               pr.shear_rate, pr.wall_speed, pr.pre_strain_steps, pr.production_steps, pr.sample_interval);
    }
    log.line("stage {} -> {} at step {}", stage_name(from), stage_name(to), pr.step);
  };

  Progress progress;
  const auto start = Clock::now();
  auto last_status = start;
  std::int64_t steps_done = 0;
  double steps_per_second = 0;
  std::size_t samples_written = 0;
  sim.run([&] {
    ++steps_done;
    if (steps_done % 256 != 0) return false;
    const auto now = Clock::now();
    const double elapsed = std::chrono::duration<double>(now - start).count();
    steps_per_second = elapsed > 0 ? steps_done / elapsed : 0;
    progress.update(sim, steps_per_second);
    if (now - last_status > std::chrono::seconds(10)) {
      run_dir::write_atomically(out / run_dir::kStatus, status_json(sim, steps_per_second).dump(2) + "\n");
      // Keep the observables on disk as production goes on.
      if (sim.observables().samples() >= samples_written + 50) {
        run_dir::write_observables_file(out, p, sim.observables());
        samples_written = sim.observables().samples();
      }
      last_status = now;
    }
    return false;
  });
  progress.done();
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  steps_per_second = elapsed > 0 ? steps_done / elapsed : 0;
  run_dir::write_observables_file(out, p, sim.observables());
  run_dir::write_atomically(out / run_dir::kStatus, status_json(sim, steps_per_second).dump(2) + "\n");
  const Summary summary = summarize(p, sim.observables());
  const auto& e = sim.state().energy;
  log.line("finished at step {} in {:.1f} s ({:.0f} steps/s); {} samples", sim.state().protocol.step, elapsed,
           steps_per_second, summary.samples);
  log.line("energy since start: external work {:.8g}, dissipated collisional {:.8g}, sliding {:.8g}, wall {:.8g}",
           e.external_work, e.dissipated_collisional, e.dissipated_sliding, e.dissipated_wall);
  log.line("summary: {}", to_json(summary).dump());
  std::cout << to_json(summary).dump(2) << "\n";
  return kExitOk;
}

int print_status(const fs::path& dir, bool json) {
  const Parameters p = run_dir::read_parameters(dir);
  nlohmann::json j = run_dir::read_status(dir);
  const fs::path obs = dir / run_dir::kObservables;
  if (fs::exists(obs)) {
    const h5::File f = h5::File::open_read(obs);
    const ObservableSeries series = read_observables(f);
    if (series.samples() > 0) {
      // The summary's `strain` is the production strain; status keeps the total shear strain.
      nlohmann::json summary = to_json(summarize(p, series));
      summary["production_strain"] = summary["strain"];
      summary.erase("strain");
      j.update(summary);
    }
  }
  if (json) {
    std::cout << j.dump(2) << "\n";
  } else {
    for (auto it = j.begin(); it != j.end(); ++it) std::cout << fmt::format("{:<26} {}\n", it.key(), it.value().dump());
  }
  return kExitOk;
}

}  // namespace granflow
