#include "uncached_writes.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/aio_abi.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "error.hpp"
#include "run_directory.hpp"

namespace granflow {

namespace {

constexpr long kDepth = 128;  // pieces in flight at once (the AIO context's size)

bool aligned(std::uint64_t v) { return v % UncachedWrites::kAlignment == 0; }

}  // namespace

UncachedWrites::UncachedWrites() {
  aio_context_t context = 0;
  if (::syscall(SYS_io_setup, kDepth, &context) == 0) context_ = context;
}

UncachedWrites::~UncachedWrites() {
  close();
  if (context_ != 0) ::syscall(SYS_io_destroy, static_cast<aio_context_t>(context_));
}

void UncachedWrites::open(const std::filesystem::path& file) {
  close();
  if (context_ != 0) fd_ = ::open(file.c_str(), O_WRONLY | O_DIRECT | O_CLOEXEC);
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
  std::vector<Piece> buffered;  // what goes through fd
  bool refused = false;         // the file system refused a write around the cache: no more
  int failure = 0;              // errno of the first write that failed around the cache
  std::vector<iocb> blocks;
  std::vector<iocb*> submit;
  std::vector<io_event> events(kDepth);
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
    // Submits the batch and waits for every piece submitted: none is in flight when this returns
    // or throws.
    std::size_t next = 0;  // the first piece of the batch not yet submitted
    long in_flight = 0;
    while (next < submit.size() || in_flight > 0) {
      if (next < submit.size() && !refused) {
        const long r = ::syscall(SYS_io_submit, static_cast<aio_context_t>(context_),
                                 static_cast<long>(submit.size() - next), submit.data() + next);
        if (r > 0) {
          next += static_cast<std::size_t>(r), in_flight += r;
          continue;
        }
        if (r < 0 && errno == EINTR) continue;
        if (!(r < 0 && errno == EAGAIN && in_flight > 0)) refused = true;  // (EAGAIN: wait for room)
      }
      if (refused) {
        for (; next < submit.size(); ++next) buffered.push_back(pieces[submit[next]->aio_data]);
      }
      if (in_flight == 0) continue;
      // All at once: one wake-up of this thread, which preempts the engine's (each wake-up also
      // costs them their caches).
      const long got = ::syscall(SYS_io_getevents, static_cast<aio_context_t>(context_), in_flight, kDepth,
                                 events.data(), nullptr);
      if (got < 0 && errno == EINTR) continue;
      if (got < 0)  // not with a valid context; nothing can then be known of the pieces in flight
        throw IoError(fmt::format("cannot {}: waiting for its writes failed: {}", what, std::strerror(errno)));
      for (long e = 0; e < got; ++e, --in_flight) {
        const Piece& p = pieces[events[e].data];
        const auto res = static_cast<long long>(events[e].res);
        if (res == static_cast<long long>(p.n)) continue;
        if (res >= 0) {  // short: the rest through fd
          const auto done = static_cast<std::size_t>(res);
          buffered.push_back({p.data + done, p.n - done, p.at + static_cast<std::int64_t>(done)});
        } else if (res == -EINVAL) {  // refused after all: this one and every later one through fd
          buffered.push_back(p);
          refused = true;
        } else if (failure == 0) {
          failure = static_cast<int>(-res);
        }
      }
    }
  }
  if (refused) close();
  if (failure != 0) throw IoError(fmt::format("cannot {}: {}", what, std::strerror(failure)));
  for (const Piece& p : buffered) run_dir::pwrite_all(fd, p.data, p.n, p.at, what);
}

}  // namespace granflow
