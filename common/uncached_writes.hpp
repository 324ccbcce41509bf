#pragma once
// Writes around the page cache (O_DIRECT), submitted together (Linux native AIO), for the
// trajectory store's large, page-aligned pieces. A buffered write first copies its bytes into
// fresh page-cache pages, and fdatasync then submits them: 2 ms of the writing thread's time per
// 3 MiB hand-off on the VMs measured, time the engine's threads lose when both cores run them.
// The same pieces around the cache, one system call each, took 1.6-1.8 ms; submitted together,
// 0.65 ms (docs/PERFORMANCE.md, storage, session 17). Durability is unchanged: fdatasync on any
// descriptor of the file covers these writes too.
#include <linux/aio_abi.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace granflow {

class UncachedWrites {
 public:
  static constexpr std::size_t kAlignment = 4096;  // bytes: a page, and any disk's logical block

  // Its submission queue (an AIO context) is set up at the first open() of a file that can use
  // it, and kept for every later one: tearing one down waits for the kernel's RCU grace period
  // (30 ms measured), which a checkpoint would otherwise wait for. Where the kernel refuses, every
  // write goes through the caller's descriptor.
  UncachedWrites();
  ~UncachedWrites();
  UncachedWrites(const UncachedWrites&) = delete;
  UncachedWrites& operator=(const UncachedWrites&) = delete;

  // Opens `file` (which exists) a second time, for writing around the cache, until close() (or
  // the next open). Only on ext4, XFS and btrfs: elsewhere (tmpfs, NFS, Lustre, GPFS), or where
  // the file system refuses O_DIRECT, its writes go through the caller's descriptor.
  void open(const std::filesystem::path& file);
  void close();
  // Queues n bytes from `data` (which stays valid until write_queued returns) for offset `at`.
  void queue(const void* data, std::size_t n, std::int64_t at);
  // Writes everything queued, and empties the queue: the pieces whose address, size and offset
  // are multiples of kAlignment around the cache, all submitted before any is waited for; the
  // others, and the rest of any that fails or is written short around the cache, through `fd`,
  // with run_dir::pwrite_all (after a failure, every later piece of the file too). A failure
  // throws IoError "cannot <what>: <the system's reason>"; no write is in flight then.
  void write_queued(int fd, const std::string& what);
  // Whether the open file's writes go around the cache (false: all through the caller's descriptor).
  bool available() const { return fd_ >= 0; }
  // How the last file opened had its whole-page pieces written, for the run's log: "around the
  // page cache (...)", or "through the page cache (<why>)"; empty before the first open().
  const std::string& path_taken() const { return path_taken_; }

 private:
  struct Piece {
    const unsigned char* data;
    std::size_t n;
    std::int64_t at;
  };
  void abandon_context();  // io_destroy, which waits for the writes in flight
  int fd_ = -1;
  aio_context_t context_ = 0;  // 0: none
  bool context_tried_ = false;
  std::string path_taken_;
  std::string no_context_;  // why io_setup failed, if it did
  bool any_around_ = false;  // a piece of the open file went around the cache
  std::vector<Piece> queued_;
};

}  // namespace granflow
