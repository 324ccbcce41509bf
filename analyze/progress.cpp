#include "progress.hpp"

#include <fmt/format.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <ostream>

namespace granflow::analyze {

std::size_t terminal_width() {
  winsize size{};
  if (::ioctl(STDERR_FILENO, TIOCGWINSZ, &size) == 0 && size.ws_col > 0) return size.ws_col;
  if (const char* columns = std::getenv("COLUMNS"))
    if (const long n = std::strtol(columns, nullptr, 10); n > 0 && n < 10000) return static_cast<std::size_t>(n);
  return 80;
}

ProgressLine::ProgressLine(std::string prefix, bool terminal, std::ostream& out, std::size_t width,
                           Clock::duration every, Clock::time_point started)
    : prefix_(std::move(prefix)), terminal_(terminal), out_(out), width_(width), every_(every), started_(started),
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
    // (The reports come per run, per segment checked and per grain: a few a second are enough.)
    const Clock::duration redraw = std::min<Clock::duration>(every_, std::chrono::milliseconds(200));
    if (shown_ && p.run == last_run_ && now - last_line_ < redraw) return;
    // (Cut short of the last column, where some terminals wrap at once, and at a character's start.)
    std::string line = text(prefix_, p, seconds);
    if (width_ > 1 && line.size() > width_ - 1) {
      std::size_t cut = width_ - 1;
      while (cut > 0 && (static_cast<unsigned char>(line[cut]) & 0xC0) == 0x80) --cut;
      line.resize(cut);
    }
    out_ << "\r\033[K" << line << std::flush;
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

}  // namespace granflow::analyze
