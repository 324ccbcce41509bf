#pragma once
// How far analyze is in its long work (reading and correlating runs), for a line on stderr. The
// library reports LoadProgress through a callback and never prints; analyze/main.cpp's
// ProgressLine shows it: on a terminal, one line rewritten in place and erased at the end; to a
// file or pipe (a batch job's log), a plain line when at least `every` has passed since the last
// one, so that short work prints nothing and long work a line every so often. A terminal's line
// is redrawn at once for a new run, and within a run at most every 0.2 s (or `every`, if shorter),
// cut to the terminal's width. terminal_width() is that of standard error (80 if unknown).
#include <chrono>
#include <cstddef>
#include <functional>
#include <iosfwd>
#include <mutex>
#include <string>

namespace granflow::analyze {

std::size_t terminal_width();

struct LoadProgress {
  std::size_t run = 0, runs = 0;  // run `run` (from 1) of `runs` run directories
  std::string source;             // the run's name (its directory's)
  std::string phase;              // e.g. "C(eps)"; empty: the run has just begun
  double fraction = -1;           // of the phase, in [0, 1]; < 0: not known
};

class ProgressLine {
 public:
  using Clock = std::chrono::steady_clock;
  // `prefix`, e.g. "analyze report". `terminal`: whether `out` is one (isatty); `width`, its
  // columns: a longer line is cut to fit (one that wraps is not rewritten in place).
  ProgressLine(std::string prefix, bool terminal, std::ostream& out, std::size_t width = 80,
               Clock::duration every = std::chrono::seconds(10), Clock::time_point started = Clock::now());
  ~ProgressLine();  // erases a terminal's line
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;

  void update(const LoadProgress& p) { update(p, Clock::now()); }
  void update(const LoadProgress& p, Clock::time_point now);  // (safe from any thread)
  // A callback for AutocorrOptions::on_progress: `phase` of run `at` (with the pass it is told, if
  // any, in brackets), at the fraction it is told.
  std::function<void(const std::string&, double)> reporter(LoadProgress at, std::string phase);

  // "analyze report: run 3 of 25, mu0.3_I0.01: C(eps) 40 % (12 s)"
  static std::string text(const std::string& prefix, const LoadProgress& p, double seconds);

 private:
  std::string prefix_;
  bool terminal_;
  std::ostream& out_;
  std::size_t width_;
  Clock::duration every_;
  Clock::time_point started_, last_line_;
  std::size_t last_run_ = 0;  // of the last line shown
  bool shown_ = false;  // a terminal line is up
  std::mutex mutex_;
};

}  // namespace granflow::analyze
