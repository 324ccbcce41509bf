#pragma once
// A background thread that runs one job at a time: the trajectory store hands it a staged chunk
// row to write while the engine goes on stepping. At most one job is in flight, so the memory
// staged is bounded; a job's failure (an IoError for a full disk) is rethrown to the owner by the
// next submit() or wait(), so nothing is lost silently.
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

namespace granflow {

class SerialWorker {
 public:
  SerialWorker() = default;
  // Waits for the running job; a failure nobody waited for is dropped (the owner is failing anyway).
  ~SerialWorker();
  SerialWorker(const SerialWorker&) = delete;
  SerialWorker& operator=(const SerialWorker&) = delete;

  // Waits for the previous job (rethrowing its exception), then starts `job` in the background.
  void submit(std::function<void()> job);
  // Waits until no job runs; rethrows the exception of the last job, if it failed.
  void wait();

 private:
  void loop();
  // With the lock held: waits until no job runs, then rethrows the last job's failure, if any.
  void settle(std::unique_lock<std::mutex>& lock);
  std::mutex mutex_;
  std::condition_variable changed_;
  std::function<void()> job_;
  bool busy_ = false, stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;  // started by the first submit()
};

}  // namespace granflow
