#include "serial_worker.hpp"

#include <utility>

namespace granflow {

SerialWorker::~SerialWorker() {
  {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return !busy_; });
    stop_ = true;
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void SerialWorker::settle(std::unique_lock<std::mutex>& lock) {
  changed_.wait(lock, [&] { return !busy_; });
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

void SerialWorker::wait() {
  std::unique_lock lock(mutex_);
  settle(lock);
}

void SerialWorker::submit(std::function<void()> job) {
  std::unique_lock lock(mutex_);
  settle(lock);
  // Started first: if it cannot start (throws), nothing is marked busy for the destructor to wait on.
  if (!thread_.joinable()) thread_ = std::thread([this] { loop(); });
  job_ = std::move(job);
  busy_ = true;
  lock.unlock();
  changed_.notify_all();
}

void SerialWorker::loop() {
  std::unique_lock lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return busy_ || stop_; });
    if (!busy_) return;  // stopped with nothing to do
    std::function<void()> job = std::move(job_);
    lock.unlock();
    std::exception_ptr failure;
    try {
      job();
    } catch (...) {
      failure = std::current_exception();
    }
    lock.lock();
    error_ = failure;
    busy_ = false;
    changed_.notify_all();
  }
}

}  // namespace granflow
