#pragma once
// Runs the `sim` executable from a test: its own process, working directory `cwd`, stdin from
// /dev/null, stdout and stderr into files of `capture` (outside `cwd`), killed by SIGALRM after
// `alarm_seconds` should it hang or simulate for too long; `pending_signal`, if not 0, is raised
// with the signal blocked before the exec, so that it is pending when sim starts (as one sent at
// its first instruction). Plus what such tests share: temporary
// directories, file contents, and snapshots of a directory tree for "nothing changed" checks.
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#ifndef GRANFLOW_SIM_BINARY
#error "GRANFLOW_SIM_BINARY must name the sim executable"
#endif

namespace granflow::testing {

inline pid_t spawn_sim(const std::vector<std::string>& args, const std::filesystem::path& cwd,
                       const std::filesystem::path& capture, unsigned alarm_seconds, int pending_signal = 0) {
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
    if (pending_signal != 0) {  // (the mask and the pending signal survive exec too)
      sigset_t set;
      sigemptyset(&set);
      sigaddset(&set, pending_signal);
      if (::sigprocmask(SIG_BLOCK, &set, nullptr) != 0 || ::raise(pending_signal) != 0) ::_exit(126);
    }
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

inline std::string slurp(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A fresh directory under the system's temporary directory, removed with its contents.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "granflow-test") {
    std::string pattern = (std::filesystem::temp_directory_path() / (prefix + "-XXXXXX")).string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Everything observable about a directory tree: for each entry (relative path) its type,
// permissions and modification time, and for regular files their size and full content, for
// symbolic links their target. Equal snapshots mean nothing was created, removed or changed.
using Snapshot = std::map<std::string, std::string>;

inline std::string describe_entry(const std::filesystem::path& p) {
  namespace fs = std::filesystem;
  const fs::file_status st = fs::symlink_status(p);
  std::ostringstream d;
  d << "perms=" << static_cast<unsigned>(st.permissions());
  std::error_code ec;
  if (fs::is_symlink(st)) {
    d << " symlink -> " << fs::read_symlink(p).string();
    return d.str();
  }
  d << " mtime=" << fs::last_write_time(p, ec).time_since_epoch().count();
  if (fs::is_directory(st)) {
    d << " dir";
  } else if (fs::is_regular_file(st)) {
    d << " file size=" << fs::file_size(p) << " content=" << slurp(p);
  } else {
    d << " other type=" << static_cast<int>(st.type());
  }
  return d.str();
}

inline Snapshot snapshot(const std::filesystem::path& root) {
  namespace fs = std::filesystem;
  Snapshot s;
  s["."] = describe_entry(root);
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it)
    s[fs::relative(it->path(), root).string()] = describe_entry(it->path());
  return s;
}

}  // namespace granflow::testing
