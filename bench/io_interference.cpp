// What writing a trajectory costs threads that compute meanwhile, apart from anything granflow
// does on them: compute threads (as many as the engine's) spin on a fixed arithmetic loop for a
// few seconds while a third thread writes hand-offs shaped as the store's (by default 46 pieces
// of 68 KiB at 1 MiB strides, every 50 ms: ~61 MB/s, the `sim bench --storage` case), each
// followed by fdatasync, through the page cache (pwrite) or around it (UncachedWrites: O_DIRECT,
// one AIO submission), in turns with no writer at all. It prints each mode's compute throughput
// against the rounds without a writer, and the writer thread's CPU time per hand-off.
// (docs/PERFORMANCE.md, storage, session 17.)
//
//   build/bench/io_interference DIR [--seconds 3] [--rounds 3] [--threads 2] [--pieces 46]
//                               [--piece-kib 68] [--interval-ms 50]
#include <fcntl.h>
#include <fmt/format.h>
#include <boost/program_options.hpp>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "error.hpp"
#include "run_directory.hpp"
#include "uncached_writes.hpp"

namespace fs = std::filesystem;
using namespace granflow;

namespace {

struct Options {
  fs::path dir;
  double seconds = 3;
  int rounds = 3, threads = 2, pieces = 46, piece_kib = 68, interval_ms = 50;
};

Options parse(int argc, char** argv) {
  namespace po = boost::program_options;
  Options o;
  std::string dir;
  po::options_description named("io_interference DIR");
  named.add_options()
      ("seconds", po::value(&o.seconds)->default_value(o.seconds), "per mode and round")
      ("rounds", po::value(&o.rounds)->default_value(o.rounds), "rounds of the three modes")
      ("threads", po::value(&o.threads)->default_value(o.threads), "compute threads")
      ("pieces", po::value(&o.pieces)->default_value(o.pieces), "pieces per hand-off")
      ("piece-kib", po::value(&o.piece_kib)->default_value(o.piece_kib), "KiB per piece (a multiple of 4)")
      ("interval-ms", po::value(&o.interval_ms)->default_value(o.interval_ms), "ms between hand-offs");
  po::options_description all;
  all.add(named).add_options()("dir", po::value(&dir));
  po::positional_options_description positional;
  positional.add("dir", 1);
  auto usage = [&](const std::string& why) {
    std::cerr << "io_interference: " << why << "\n" << named;
    std::exit(2);
  };
  try {
    po::variables_map vm;
    po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
    po::notify(vm);
  } catch (const po::error& e) {
    usage(e.what());
  }
  if (dir.empty()) usage("DIR missing");
  o.dir = dir;
  if (!(o.seconds > 0) || o.rounds < 1 || o.threads < 1 || o.pieces < 1 || o.piece_kib < 4 || o.piece_kib % 4 != 0 ||
      o.interval_ms < 1)
    usage("need --seconds > 0, --rounds, --threads, --pieces, --interval-ms >= 1, --piece-kib a multiple of 4");
  return o;
}

double thread_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

enum class Mode { kNone, kBuffered, kUncached };
const char* name(Mode m) { return m == Mode::kNone ? "none" : m == Mode::kBuffered ? "buffered" : "uncached"; }

struct Outcome {
  double work_per_second = 0;      // compute loops, all threads
  double writer_ms_per_hand_off = 0;
  int hand_offs = 0;
  bool around_the_cache = false;  // (uncached: false where the file system refused O_DIRECT)
};

Outcome run(const Options& o, Mode mode, UncachedWrites& uncached, const unsigned char* data) {
  const fs::path file = o.dir / "io_interference.bin";
  std::atomic<bool> stop{false};
  Outcome out;
  std::exception_ptr failure;
  std::thread writer([&] {
    if (mode == Mode::kNone) return;
    try {
      fs::remove(file);
      const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (fd < 0) throw IoError(fmt::format("cannot create '{}'", file.string()));
      if (mode == Mode::kUncached) uncached.open(file), out.around_the_cache = uncached.available();
      const std::size_t piece = static_cast<std::size_t>(o.piece_kib) << 10;
      const int per_chunk = 15;  // hand-offs per chunk row (256 frames / 17)
      const double cpu0 = thread_cpu_seconds();
      auto next = std::chrono::steady_clock::now();
      for (int i = 0; !stop; ++i) {
        for (int c = 0; c < o.pieces; ++c) {
          const auto at = static_cast<std::int64_t>(((i / per_chunk) * o.pieces + c) * per_chunk + i % per_chunk) *
                          static_cast<std::int64_t>(piece);
          if (mode == Mode::kUncached) uncached.queue(data + static_cast<std::size_t>(c) * piece, piece, at);
          else run_dir::pwrite_all(fd, data + static_cast<std::size_t>(c) * piece, piece, at, "write the test file");
        }
        if (mode == Mode::kUncached) uncached.write_queued(fd, "write the test file");
        if (::fdatasync(fd) != 0) throw IoError("cannot sync the test file");
        ++out.hand_offs;
        next += std::chrono::milliseconds(o.interval_ms);
        std::this_thread::sleep_until(next);
      }
      out.writer_ms_per_hand_off = 1e3 * (thread_cpu_seconds() - cpu0) / std::max(1, out.hand_offs);
      uncached.close();
      ::close(fd);
      fs::remove(file);
    } catch (...) {
      failure = std::current_exception();
    }
  });
  std::atomic<long long> loops{0};
  auto compute = [&] {
    volatile double x = 1;
    long long n = 0;
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.seconds);
    while (std::chrono::steady_clock::now() < until) {
      for (int k = 0; k < 20000; ++k) x = x * 1.0000001 + 1e-9;
      ++n;
    }
    loops += n;
  };
  std::vector<std::thread> team;
  for (int t = 0; t < o.threads; ++t) team.emplace_back(compute);
  for (std::thread& t : team) t.join();
  stop = true;
  writer.join();
  if (failure) std::rethrow_exception(failure);
  out.work_per_second = static_cast<double>(loops.load()) / o.seconds;
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  try {
    fs::create_directories(o.dir);
    const std::size_t bytes = static_cast<std::size_t>(o.pieces) * (static_cast<std::size_t>(o.piece_kib) << 10);
    std::unique_ptr<unsigned char, decltype(&std::free)> data(
        static_cast<unsigned char*>(std::aligned_alloc(UncachedWrites::kAlignment, bytes)), &std::free);
    if (!data) throw std::bad_alloc();
    for (std::size_t i = 0; i < bytes; ++i) data.get()[i] = static_cast<unsigned char>(i * 13);
    UncachedWrites uncached;
    fmt::print("io_interference: {} compute threads, {} s per mode, hand-offs of {} x {} KiB every {} ms ({:.1f} MB/s)\n",
               o.threads, o.seconds, o.pieces, o.piece_kib, o.interval_ms, 1e3 * static_cast<double>(bytes) / 1e6 / o.interval_ms);
    std::vector<double> loss[3], writer_ms[3];
    for (int r = 0; r < o.rounds; ++r) {
      const Mode order[3] = {Mode::kNone, r % 2 == 0 ? Mode::kBuffered : Mode::kUncached,
                             r % 2 == 0 ? Mode::kUncached : Mode::kBuffered};
      Outcome got[3];
      for (Mode m : order) got[static_cast<int>(m)] = run(o, m, uncached, data.get());
      fmt::print("round {}:", r + 1);
      for (Mode m : {Mode::kBuffered, Mode::kUncached}) {
        const Outcome& g = got[static_cast<int>(m)];
        const double l = 100.0 * (1.0 - g.work_per_second / got[0].work_per_second);
        loss[static_cast<int>(m)].push_back(l);
        writer_ms[static_cast<int>(m)].push_back(g.writer_ms_per_hand_off);
        fmt::print(" {} compute_loss_percent={:.2f} writer_cpu_ms_per_hand_off={:.3f} hand_offs={}{}", name(m), l,
                   g.writer_ms_per_hand_off, g.hand_offs,
                   m == Mode::kUncached && !g.around_the_cache ? " (O_DIRECT refused: through the cache)" : "");
      }
      fmt::print("\n");
    }
    for (Mode m : {Mode::kBuffered, Mode::kUncached})
      fmt::print("{} compute_loss_percent_median={:.2f} writer_cpu_ms_per_hand_off_median={:.3f}\n", name(m),
                 median(loss[static_cast<int>(m)]), median(writer_ms[static_cast<int>(m)]));
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "io_interference: " << e.what() << "\n";
    return 1;
  }
}
