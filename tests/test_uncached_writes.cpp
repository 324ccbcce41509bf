// UncachedWrites (common/uncached_writes.hpp): what it writes reads back byte for byte; the
// aligned pieces leave no page in the page cache (mincore), the others go through the caller's
// descriptor; a failure names the write and the system's reason.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/statfs.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "error.hpp"
#include "file_support.hpp"
#include "uncached_writes.hpp"

namespace granflow {
namespace {

namespace fs = std::filesystem;
constexpr std::size_t kPage = UncachedWrites::kAlignment;

using testing::SmallFileLimit;

class UncachedWritesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    file_ = fs::temp_directory_path() / ("granflow-uncached-" + std::to_string(::getpid()) + "-" + info->name());
    fd_ = ::open(file_.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0644);
    ASSERT_GE(fd_, 0);
    void* p = nullptr;
    ASSERT_EQ(::posix_memalign(&p, kPage, 16 * kPage), 0);
    buffer_.reset(static_cast<unsigned char*>(p));
    for (std::size_t i = 0; i < 16 * kPage; ++i) buffer_.get()[i] = static_cast<unsigned char>(i * 7 + i / kPage);
  }
  void TearDown() override {
    if (fd_ >= 0) ::close(fd_);
    std::error_code ec;
    fs::remove(file_, ec);
  }
  std::vector<unsigned char> contents() const {
    std::vector<unsigned char> v(fs::file_size(file_));
    EXPECT_EQ(::pread(fd_, v.data(), v.size(), 0), static_cast<ssize_t>(v.size()));
    return v;
  }
  // Whether each page of the file [0, pages) is in the page cache.
  std::vector<bool> resident(std::size_t pages) const { return testing::pages_in_cache(fd_, pages * kPage); }
  const unsigned char* at(std::size_t offset) const { return buffer_.get() + offset; }
  fs::path file_;
  int fd_ = -1;
  std::unique_ptr<unsigned char, decltype(&std::free)> buffer_{nullptr, &std::free};
};

TEST_F(UncachedWritesTest, AlignedPiecesBypassThePageCacheAndTheOthersDoNot) {
  UncachedWrites w;
  w.open(file_);
  if (!w.available()) GTEST_SKIP() << "no O_DIRECT or AIO for " << file_;
  // What the run's log says: nothing around the cache yet, then something.
  EXPECT_EQ(w.path_taken(), "through the page cache (no piece was whole pages)");
  // Pages 0, 2-3 and 6 around the cache, out of order and in one batch; then 100 bytes in page 9
  // (unaligned) through the descriptor.
  w.queue(at(6 * kPage), kPage, 6 * kPage);
  w.queue(at(0), kPage, 0);
  w.queue(at(2 * kPage), 2 * kPage, 2 * kPage);
  w.write_queued(fd_, "write the test file");
  ASSERT_EQ(fs::file_size(file_), 7 * kPage);
  const std::vector<bool> before = resident(7);
  for (std::size_t page : {0, 2, 3, 6}) EXPECT_FALSE(before[page]) << "page " << page << " is in the page cache";
  w.queue(at(9 * kPage + 40), 100, 9 * kPage + 40);
  w.write_queued(fd_, "write the test file");
  EXPECT_TRUE(resident(10)[9]) << "the unaligned piece did not go through the page cache";
  EXPECT_EQ(w.path_taken().rfind("around the page cache, where a piece is whole pages (O_DIRECT", 0), 0u) << w.path_taken();

  const std::vector<unsigned char> v = contents();
  ASSERT_EQ(v.size(), 9 * kPage + 140);
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::size_t page = i / kPage;
    const bool written = page == 0 || page == 2 || page == 3 || page == 6 || (i >= 9 * kPage + 40);
    ASSERT_EQ(v[i], written ? buffer_.get()[i] : 0) << "byte " << i;
  }
}

TEST_F(UncachedWritesTest, ManyMorePiecesThanTheQueueHoldsInOneCall) {
  UncachedWrites w;
  w.open(file_);
  if (!w.available()) GTEST_SKIP() << "no O_DIRECT or AIO for " << file_;
  // 300 one-page pieces (the queue holds 128 in flight), each page's bytes from buffer page p % 16.
  for (std::size_t p = 0; p < 300; ++p) w.queue(at((p % 16) * kPage), kPage, static_cast<std::int64_t>(p * kPage));
  w.write_queued(fd_, "write the test file");
  const std::vector<unsigned char> v = contents();
  ASSERT_EQ(v.size(), 300 * kPage);
  for (std::size_t p = 0; p < 300; ++p)
    ASSERT_EQ(std::memcmp(v.data() + p * kPage, at((p % 16) * kPage), kPage), 0) << "page " << p;
}

TEST_F(UncachedWritesTest, WithNoFileOpenEverythingGoesThroughTheDescriptor) {
  UncachedWrites w;  // open() never called (as where the file system refuses O_DIRECT)
  EXPECT_FALSE(w.available());
  w.queue(at(0), 2 * kPage, 0);
  w.queue(at(5 * kPage), 10, 5 * kPage);
  w.write_queued(fd_, "write the test file");
  EXPECT_TRUE(resident(2)[0]);
  const std::vector<unsigned char> v = contents();
  ASSERT_EQ(v.size(), 5 * kPage + 10);
  EXPECT_EQ(std::memcmp(v.data(), at(0), 2 * kPage), 0);
  EXPECT_EQ(std::memcmp(v.data() + 5 * kPage, at(5 * kPage), 10), 0);
  // After close() too, and the queue of a closed writer is empty.
  w.open(file_);
  w.queue(at(0), kPage, 0);
  w.close();
  w.write_queued(-1, "write nothing");  // (a write through fd -1 would throw)
}

TEST_F(UncachedWritesTest, AFailedWriteNamesItAndTheSystemsReasonOnceNothingIsInFlight) {
  UncachedWrites w;
  w.open(file_);
  const bool around_the_cache = w.available();
  const SmallFileLimit limit(16 * kPage);
  std::string message;
  for (std::size_t p : {0, 20, 1, 30})  // two within the limit, two past it
    w.queue(at(p % 16 * kPage), kPage, static_cast<std::int64_t>(p * kPage));
  try {
    w.write_queued(fd_, "write 'the test file'");
  } catch (const IoError& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("cannot write 'the test file': File too large"), std::string::npos) << message;
  // Around the cache, every piece was submitted before the failure was known: those within the
  // limit are in the file. (Through the descriptor the first failure stops the writes.)
  if (!around_the_cache) return;
  const std::vector<unsigned char> v = contents();
  ASSERT_GE(v.size(), 2 * kPage);
  EXPECT_EQ(std::memcmp(v.data(), at(0), 2 * kPage), 0);
  EXPECT_EQ(w.path_taken(), "through the page cache after a write around it failed (File too large)");
}


TEST_F(UncachedWritesTest, AShortWriteAroundTheCacheIsFinishedThroughTheDescriptor) {
  UncachedWrites w;
  w.open(file_);
  if (!w.available()) GTEST_SKIP() << "no O_DIRECT or AIO for " << file_;
  // Pages 12-19 in one piece, the limit at page 16: the kernel writes pages 12-15 and reports a
  // short write; the rest, through the descriptor, fails as the limit says.
  std::string message;
  {
    const SmallFileLimit limit(16 * kPage);
    w.queue(at(0), 8 * kPage, 12 * kPage);
    try {
      w.write_queued(fd_, "write 'the test file'");
    } catch (const IoError& e) {
      message = e.what();
    }
  }
  EXPECT_NE(message.find("cannot write 'the test file': File too large"), std::string::npos) << message;
  const std::vector<unsigned char> v = contents();
  ASSERT_EQ(v.size(), 16 * kPage);
  EXPECT_EQ(std::memcmp(v.data() + 12 * kPage, at(0), 4 * kPage), 0);
  // Later writes still work (the same descriptor and queue).
  w.queue(at(3 * kPage), kPage, 2 * kPage);
  w.write_queued(fd_, "write 'the test file'");
  EXPECT_EQ(std::memcmp(contents().data() + 2 * kPage, at(3 * kPage), kPage), 0);
}


TEST_F(UncachedWritesTest, OnExt4XfsAndBtrfsWritesGoAroundTheCacheAndOnNothingElse) {
  struct statfs info {};
  ASSERT_EQ(::statfs(file_.c_str(), &info), 0);
  const long type = static_cast<long>(info.f_type);
  const bool local_disk = type == 0xEF53 || type == 0x58465342 || type == 0x9123683E;  // ext4, XFS, btrfs
  aio_context_t context = 0;  // does the kernel give this process an AIO context?
  const bool aio = ::syscall(SYS_io_setup, 1, &context) == 0;
  if (aio) ::syscall(SYS_io_destroy, context);
  UncachedWrites w;
  w.open(file_);
  if (local_disk && aio) {
    EXPECT_TRUE(w.available()) << file_ << " is on ext4, XFS or btrfs";
  } else {
    EXPECT_FALSE(w.available()) << file_ << " is on a file system of type " << std::hex << type;
    EXPECT_EQ(w.path_taken().rfind("through the page cache (", 0), 0u) << w.path_taken();
  }
  // tmpfs (where O_DIRECT keeps the pages in memory anyway, kernel >= 6.6) never.
  const fs::path shm = "/dev/shm";
  if (fs::is_directory(shm) && ::statfs(shm.c_str(), &info) == 0 && static_cast<long>(info.f_type) == 0x01021994) {
    const fs::path there = shm / file_.filename();
    ::close(::open(there.c_str(), O_WRONLY | O_CREAT, 0644));
    w.open(there);
    EXPECT_FALSE(w.available());
    EXPECT_EQ(w.path_taken(), "through the page cache (the file system is not ext4, XFS or btrfs)");
    w.close();
    fs::remove(there);
  }
}

}  // namespace
}  // namespace granflow
