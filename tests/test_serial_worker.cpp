// The background writer of the trajectory store (common/serial_worker.hpp): jobs run in order,
// one at a time, and a failure reaches the owner instead of being lost.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include "error.hpp"
#include "serial_worker.hpp"

namespace granflow {
namespace {

TEST(SerialWorker, RunsJobsInOrderOneAtATime) {
  SerialWorker w;
  std::vector<int> order;  // touched only by the worker while a job runs, by us after wait()
  std::atomic<int> running{0}, most{0};
  for (int k = 0; k < 50; ++k)
    w.submit([&, k] {
      most = std::max(most.load(), ++running);
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      order.push_back(k);
      --running;
    });
  w.wait();
  ASSERT_EQ(order.size(), 50u);
  for (int k = 0; k < 50; ++k) EXPECT_EQ(order[k], k);
  EXPECT_EQ(most.load(), 1);
}

TEST(SerialWorker, SubmitReturnsWhileTheJobRuns) {
  SerialWorker w;
  std::atomic<bool> release{false}, done{false};
  w.submit([&] {
    while (!release) std::this_thread::yield();
    done = true;
  });
  EXPECT_FALSE(done.load());  // submit did not wait for the job itself
  release = true;
  w.wait();
  EXPECT_TRUE(done.load());
}

TEST(SerialWorker, AFailureIsRethrownOnceByTheNextSubmitOrWait) {
  SerialWorker w;
  w.submit([] { throw IoError("cannot write 'segment-000000.h5': No space left on device"); });
  bool ran = false;
  try {
    w.submit([&] { ran = true; });
    FAIL() << "the failure was not reported";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("No space left"), std::string::npos);
  }
  EXPECT_FALSE(ran);  // the job after a failure was not started
  EXPECT_NO_THROW(w.wait());  // reported once
  w.submit([] { throw std::runtime_error("second"); });
  EXPECT_THROW(w.wait(), std::runtime_error);
}

TEST(SerialWorker, DestructionWaitsForTheRunningJobAndDoesNotThrow) {
  std::atomic<bool> done{false};
  {
    SerialWorker w;
    w.submit([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      done = true;
      throw IoError("nobody waits for this");
    });
  }
  EXPECT_TRUE(done.load());
  SerialWorker unused;  // never started: nothing to join
}

}  // namespace
}  // namespace granflow
