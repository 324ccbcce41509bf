#pragma once
// The signals that ask `sim run`, `sim resume` and a campaign to stop cleanly (SIGTERM, SIGINT,
// SIGUSR1, SIGHUP: a preemption, Ctrl-C, SLURM's warning, a lost terminal), and their handler.
#include <pthread.h>

#include <array>
#include <csignal>

namespace granflow {

inline constexpr std::array<int, 4> kStopSignals = {SIGTERM, SIGINT, SIGUSR1, SIGHUP};

// Sends the stop signals to `handler` (which may only set a flag), with SA_RESTART so that a
// write the signal interrupts goes on, and unblocks them: a launcher may start the process with
// them blocked (the mask survives exec), and they would then never arrive, a preemption ending
// in SIGKILL. One already pending arrives now. Call it before any thread is started.
inline void handle_stop_signals(void (*handler)(int)) {
  sigset_t ours;
  sigemptyset(&ours);
  for (int sig : kStopSignals) sigaddset(&ours, sig);
  struct sigaction sa {};
  sa.sa_handler = handler;
  sa.sa_flags = SA_RESTART;
  sa.sa_mask = ours;  // (one handler at a time on a thread; other threads may run theirs)
  for (int sig : kStopSignals) sigaction(sig, &sa, nullptr);
  pthread_sigmask(SIG_UNBLOCK, &ours, nullptr);
}

}  // namespace granflow
