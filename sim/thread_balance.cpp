#include "thread_balance.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace granflow {

namespace {
constexpr double kBlend = 0.5;  // weight of the new measurement: follows a change within a few periods
// A share stays within [kLow, kHigh] / threads: one preemption (milliseconds, against a period's
// few hundred microseconds to tens of milliseconds of work) must not hand one thread everything.
constexpr double kLow = 0.5, kHigh = 1.5;
}  // namespace

void ThreadBalance::prepare(int threads) {
  const auto n = static_cast<std::size_t>(std::max(threads, 1));
  if (slots_.size() != n) {
    assign(std::vector<double>(n, 1.0));
  } else if (++calls_ % kPeriod == 0) {
    rebalance();
    set_bounds();
  }
}

void ThreadBalance::set_bounds() {
  bounds_.assign(slots_.size() + 1, 0.0);
  for (std::size_t t = 0; t < slots_.size(); ++t) bounds_[t + 1] = bounds_[t] + slots_[t].share;
}

void ThreadBalance::assign(const std::vector<double>& shares) {
  double total = 0;
  for (double f : shares) {
    if (!(f > 0) || !std::isfinite(f)) throw std::invalid_argument("ThreadBalance::assign: shares must be positive and finite");
    total += f;
  }
  if (shares.empty()) throw std::invalid_argument("ThreadBalance::assign: no shares");
  slots_.assign(shares.size(), Slot{});
  for (std::size_t t = 0; t < shares.size(); ++t) slots_[t].share = shares[t] / total;
  set_bounds();
  calls_ = 0;
}

void ThreadBalance::rebalance() {
  const auto n = static_cast<double>(slots_.size());
  std::vector<double> speed(slots_.size());
  double total = 0;
  for (std::size_t t = 0; t < slots_.size(); ++t) {
    if (!(slots_[t].seconds > 0)) {  // a thread without work or time: nothing learnt
      for (Slot& s : slots_) s.seconds = 0;
      return;
    }
    speed[t] = slots_[t].share / slots_[t].seconds;  // share of the work per second
    total += speed[t];
  }
  double sum = 0;
  for (std::size_t t = 0; t < slots_.size(); ++t) {
    const double target = std::clamp(speed[t] / total, kLow / n, kHigh / n);
    slots_[t].share = (1 - kBlend) * slots_[t].share + kBlend * target;
    sum += slots_[t].share;
  }
  for (Slot& s : slots_) {
    s.share /= sum;
    s.seconds = 0;
  }
}

std::pair<std::int64_t, std::int64_t> ThreadBalance::range(int t, int threads, std::int64_t count,
                                                           std::int64_t align) const {
  const auto boundary = [&](int k) -> std::int64_t {
    if (k >= threads) return count;
    const double f = threads == this->threads() ? bounds_[static_cast<std::size_t>(k)]
                                                : static_cast<double>(k) / static_cast<double>(threads);
    const auto items = static_cast<std::int64_t>(f * static_cast<double>(count));
    return std::min(count, items / align * align);
  };
  return {boundary(t), boundary(t + 1)};
}

}  // namespace granflow
