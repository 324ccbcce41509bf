#pragma once
// Runs the `sim` executable from a test: its own process, working directory `cwd`, stdin from
// /dev/null, stdout and stderr into files of `capture` (outside `cwd`), killed by SIGALRM after
// `alarm_seconds` should it hang or simulate for too long.
#include <fcntl.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#ifndef GRANFLOW_SIM_BINARY
#error "GRANFLOW_SIM_BINARY must name the sim executable"
#endif

namespace granflow::testing {

inline pid_t spawn_sim(const std::vector<std::string>& args, const std::filesystem::path& cwd,
                       const std::filesystem::path& capture, unsigned alarm_seconds) {
  const std::string binary = GRANFLOW_SIM_BINARY;
  const std::string out_file = (capture / "stdout").string(), err_file = (capture / "stderr").string();
  const std::string dir = cwd.string();
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(binary.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    // Child: only async-signal-safe calls from here on.
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(out_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0 || ::dup2(in, 0) < 0 || ::dup2(out, 1) < 0 || ::dup2(err, 2) < 0) ::_exit(126);
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    ::alarm(alarm_seconds);  // survives exec
    ::execv(binary.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

// Waits for `pid` (retrying on EINTR) and returns its raw wait status.
inline int wait_status(pid_t pid) {
  int w = 0;
  while (::waitpid(pid, &w, 0) < 0)
    if (errno != EINTR) throw std::runtime_error("waitpid failed");
  return w;
}

}  // namespace granflow::testing
