#pragma once
// File-level helpers of the storage tests: a small file-size limit, and which pages of a file are
// in the page cache.
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <csignal>
#include <cstddef>
#include <vector>

namespace granflow::testing {

// Writes past `bytes` fail (EFBIG) in this process while it lives; SIGXFSZ is ignored meanwhile.
class SmallFileLimit {
 public:
  explicit SmallFileLimit(std::size_t bytes) : signal_(std::signal(SIGXFSZ, SIG_IGN)) {
    EXPECT_EQ(getrlimit(RLIMIT_FSIZE, &before_), 0);
    rlimit small = before_;
    small.rlim_cur = bytes;
    EXPECT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  }
  ~SmallFileLimit() {
    setrlimit(RLIMIT_FSIZE, &before_);
    std::signal(SIGXFSZ, signal_);
  }
  SmallFileLimit(const SmallFileLimit&) = delete;
  SmallFileLimit& operator=(const SmallFileLimit&) = delete;

 private:
  rlimit before_{};
  void (*signal_)(int);
};

// Whether each 4 KiB page of the file open as `fd`, over its first `bytes`, is in the page cache.
inline std::vector<bool> pages_in_cache(int fd, std::size_t bytes) {
  constexpr std::size_t kPage = 4096;
  std::vector<unsigned char> in((bytes + kPage - 1) / kPage);
  void* map = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
  EXPECT_NE(map, MAP_FAILED);
  if (map == MAP_FAILED) return std::vector<bool>(in.size(), false);
  EXPECT_EQ(::mincore(map, bytes, in.data()), 0);
  ::munmap(map, bytes);
  std::vector<bool> v;
  for (unsigned char c : in) v.push_back((c & 1) != 0);
  return v;
}

}  // namespace granflow::testing
