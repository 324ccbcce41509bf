#include "uncached_writes.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/aio_abi.h>
#include <sys/statfs.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "error.hpp"
#include "run_directory.hpp"

namespace granflow {

namespace {

constexpr long kDepth = 128;  // pieces in flight at once (the AIO context's size)
constexpr const char* kAroundTheCache =
    "around the page cache, where a piece is whole pages (O_DIRECT, submitted together through Linux AIO; the "
    "rest through it)";

bool aligned(std::uint64_t v) { return v % UncachedWrites::kAlignment == 0; }

// Local file systems whose O_DIRECT writes go to the device, around the page cache. Elsewhere
// (tmpfs keeps the pages in memory anyway; NFS, Lustre and GPFS make each piece a synchronous
// request to the server) the store writes through the page cache, as before session 17.
bool writes_around_the_cache(const std::filesystem::path& file) {
  struct statfs info {};
  if (::statfs(file.c_str(), &info) != 0) return false;
  constexpr long kExt4 = 0xEF53, kXfs = 0x58465342, kBtrfs = 0x9123683E;  // (linux/magic.h)
  const long type = static_cast<long>(info.f_type);
  return type == kExt4 || type == kXfs || type == kBtrfs;
}

}  // namespace

UncachedWrites::UncachedWrites() = default;

UncachedWrites::~UncachedWrites() {
  close();
  abandon_context();
}

void UncachedWrites::abandon_context() {
  if (context_ != 0) ::syscall(SYS_io_destroy, context_);  // (waits for any write in flight)
  context_ = 0;
}

void UncachedWrites::open(const std::filesystem::path& file) {
  close();
  if (!writes_around_the_cache(file)) {
    path_taken_ = "through the page cache (the file system is not ext4, XFS or btrfs)";
    return;
  }
  if (!context_tried_) {  // (at the first file that can use it: a run that never does pays nothing)
    context_tried_ = true;
    aio_context_t context = 0;
    if (::syscall(SYS_io_setup, kDepth, &context) == 0) {
      context_ = context;
    } else {
      no_context_ = fmt::format(
          "through the page cache (the kernel gave no AIO context: {}; /proc/sys/fs/aio-nr against aio-max-nr)",
          std::strerror(errno));
    }
  }
  if (context_ == 0) {
    path_taken_ = no_context_;
    return;
  }
  fd_ = ::open(file.c_str(), O_WRONLY | O_DIRECT | O_CLOEXEC);
  // (until a piece goes around the cache: one that is whole pages, write_queued)
  path_taken_ = fd_ >= 0 ? "through the page cache (no piece was whole pages)"
                         : fmt::format("through the page cache (O_DIRECT refused: {})", std::strerror(errno));
  any_around_ = false;
}

void UncachedWrites::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  queued_.clear();
}

void UncachedWrites::queue(const void* data, std::size_t n, std::int64_t at) {
  if (n > 0) queued_.push_back({static_cast<const unsigned char*>(data), n, at});
}

void UncachedWrites::write_queued(int fd, const std::string& what) {
  std::vector<Piece> pieces;
  pieces.swap(queued_);
  // Everything allocated before the first submission: nothing below throws while a write is in
  // flight, except where the context is abandoned first (which waits for them).
  std::vector<Piece> buffered;  // what goes through fd: each piece, or its rest, at most once
  buffered.reserve(pieces.size());
  std::vector<iocb> blocks;
  blocks.reserve(kDepth);
  std::vector<iocb*> submit;
  submit.reserve(kDepth);
  std::vector<io_event> events(kDepth);
  bool refused = false;  // a write around the cache failed: the rest of the file goes through fd
  const auto refuse = [&](const std::string& what_failed, const char* reason) {
    if (refused) return;
    refused = true;
    path_taken_ = fmt::format("through the page cache after {} ({})", what_failed, reason);
  };
  const auto fail_in_flight = [&](const char* why, int error) {
    abandon_context();  // waits for the writes in flight: none outlives this call
    close();
    throw IoError(fmt::format("cannot {}: {}{}", what, why, error != 0 ? std::strerror(error) : ""));
  };
  for (std::size_t first = 0; first < pieces.size();) {
    // The next batch of aligned pieces (the others go through fd).
    blocks.clear();
    for (; first < pieces.size() && static_cast<long>(blocks.size()) < kDepth; ++first) {
      const Piece& p = pieces[first];
      if (fd_ < 0 || refused || !aligned(reinterpret_cast<std::uintptr_t>(p.data)) || !aligned(p.n) ||
          !aligned(static_cast<std::uint64_t>(p.at))) {
        buffered.push_back(p);
        continue;
      }
      iocb b{};
      b.aio_fildes = static_cast<std::uint32_t>(fd_);
      b.aio_lio_opcode = IOCB_CMD_PWRITE;
      b.aio_buf = reinterpret_cast<std::uint64_t>(p.data);
      b.aio_nbytes = p.n;
      b.aio_offset = p.at;
      b.aio_data = first;  // which piece
      blocks.push_back(b);
    }
    submit.clear();
    for (iocb& b : blocks) submit.push_back(&b);
    // Submits the batch and waits for every piece submitted.
    std::size_t next = 0;  // the first piece of the batch not yet submitted
    long in_flight = 0;
    while (next < submit.size() || in_flight > 0) {
      if (next < submit.size() && !refused) {
        const long r = ::syscall(SYS_io_submit, context_, static_cast<long>(submit.size() - next), submit.data() + next);
        if (r > 0) {
          if (!any_around_) path_taken_ = kAroundTheCache;
          any_around_ = true;
          next += static_cast<std::size_t>(r), in_flight += r;
          continue;
        }
        if (r < 0 && errno == EINTR) continue;
        if (!(r < 0 && errno == EAGAIN && in_flight > 0))  // (EAGAIN: wait for room)
          refuse("the kernel refused a submission", r < 0 ? std::strerror(errno) : "none taken");
      }
      if (refused) {
        for (; next < submit.size(); ++next) buffered.push_back(pieces[submit[next]->aio_data]);
      }
      if (in_flight == 0) continue;
      // All at once: one wake-up of this thread, which preempts the engine's (each wake-up also
      // costs them their caches).
      const long got = ::syscall(SYS_io_getevents, context_, in_flight, kDepth, events.data(), nullptr);
      if (got < 0 && errno == EINTR) continue;
      if (got < 0) fail_in_flight("waiting for its writes failed: ", errno);
      for (long e = 0; e < got; ++e, --in_flight) {
        if (events[e].data >= pieces.size()) fail_in_flight("a write's completion names no piece of it", 0);
        const Piece& p = pieces[events[e].data];
        const auto res = static_cast<long long>(events[e].res);
        if (res == static_cast<long long>(p.n)) continue;
        // Short, or failed: the rest through fd, where a failure that is the device's or the
        // disk's (ENOSPC, EIO) is reported as pwrite_all reports it; after a failure, every
        // later piece of this file too.
        const auto done = static_cast<std::size_t>(std::max(0LL, res));
        buffered.push_back({p.data + done, p.n - done, p.at + static_cast<std::int64_t>(done)});
        if (res < 0) refuse("a write around it failed", std::strerror(static_cast<int>(-res)));
      }
    }
  }
  if (refused) close();
  for (const Piece& p : buffered) run_dir::pwrite_all(fd, p.data, p.n, p.at, what);
}

}  // namespace granflow
