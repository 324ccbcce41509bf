#include "progress.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <ostream>

namespace granflow::analyze {

ProgressLine::ProgressLine(std::string prefix, bool terminal, std::ostream& out, Clock::duration every,
                           Clock::time_point started)
    : prefix_(std::move(prefix)), terminal_(terminal), out_(out), every_(every), started_(started),
      last_line_(started) {}

ProgressLine::~ProgressLine() {
  if (terminal_ && shown_) out_ << "\r\033[K" << std::flush;
}

std::string ProgressLine::text(const std::string& prefix, const LoadProgress& p, double seconds) {
  std::string s = fmt::format("{}: run {} of {}, {}", prefix, p.run, p.runs, p.source);
  if (!p.phase.empty()) {
    s += ": " + p.phase;
    if (p.fraction >= 0) s += fmt::format(" {:.0f} %", std::floor(100 * std::min(1.0, p.fraction)));
  }
  return s + fmt::format(" ({:.0f} s)", std::floor(seconds));
}

void ProgressLine::update(const LoadProgress& p, Clock::time_point now) {
  const std::lock_guard<std::mutex> lock(mutex_);
  const double seconds = std::max(0.0, std::chrono::duration<double>(now - started_).count());
  if (terminal_) {
    // (The reports come per run and per block of grains: a few per second are enough to see.)
    const Clock::duration redraw = std::min<Clock::duration>(every_, std::chrono::milliseconds(200));
    if (shown_ && p.run == last_run_ && now - last_line_ < redraw) return;
    out_ << "\r\033[K" << text(prefix_, p, seconds) << std::flush;
    shown_ = true;
    last_run_ = p.run;
    last_line_ = now;
    return;
  }
  if (now - last_line_ < every_) return;
  out_ << text(prefix_, p, seconds) << "\n" << std::flush;
  last_line_ = now;
}

std::function<void(const std::string&, double)> ProgressLine::reporter(LoadProgress at, std::string phase) {
  at.phase = std::move(phase);
  return [this, at](const std::string& pass, double fraction) {
    LoadProgress now = at;
    if (!pass.empty()) now.phase += " (" + pass + ")";
    now.fraction = fraction;
    update(now);
  };
}

std::string ProgressLine::verify_label(const LoadProgress& p) const {
  return fmt::format("{}: run {} of {}, {}: verifying", prefix_, p.run, p.runs, p.source);
}

}  // namespace granflow::analyze
