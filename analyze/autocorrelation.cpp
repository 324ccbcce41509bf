#include "autocorrelation.hpp"

#include <fftw3.h>
#include <fmt/format.h>
#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <initializer_list>
#include <mutex>
#include <new>
#include <system_error>
#include <thread>
#include <utility>

#include "error.hpp"
#include "trajectory_blocks.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

std::size_t fast_fft_length(std::size_t m) {
  if (m <= 1) return 1;
  for (std::size_t n = m;; ++n) {
    std::size_t r = n;
    for (std::size_t p : {2u, 3u, 5u, 7u})
      while (r % p == 0) r /= p;
    if (r == 1) return n;
  }
}

namespace {
std::mutex& planner_mutex() {  // FFTW's planner is not thread-safe
  static std::mutex m;
  return m;
}
}  // namespace

struct FftAutocorrelator::Impl {
  double* real = nullptr;  // the padded series; its zeros past the series are written once
  double* lags = nullptr;  // the backward transform's output
  fftw_complex* spectrum = nullptr;
  fftw_plan forward = nullptr, backward = nullptr;
  ~Impl() {
    std::lock_guard<std::mutex> lock(planner_mutex());
    if (forward) fftw_destroy_plan(forward);
    if (backward) fftw_destroy_plan(backward);
    fftw_free(real);
    fftw_free(lags);
    fftw_free(spectrum);
  }
};

FftAutocorrelator::FftAutocorrelator(std::size_t length, std::size_t max_lag)
    : impl_(std::make_unique<Impl>()), length_(length), max_lag_(max_lag), padded_(fast_fft_length(length + max_lag)) {
  if (length == 0) throw InputError("autocorrelation of an empty series");
  if (max_lag >= length) throw InputError(fmt::format("maximum lag {} must be below the series length {}", max_lag, length));
  std::lock_guard<std::mutex> lock(planner_mutex());
  impl_->real = fftw_alloc_real(padded_);
  impl_->lags = fftw_alloc_real(padded_);
  impl_->spectrum = fftw_alloc_complex(padded_ / 2 + 1);
  if (!impl_->real || !impl_->lags || !impl_->spectrum) throw std::bad_alloc();
  const int n = static_cast<int>(padded_);
  // Out of place, FFTW_ESTIMATE: the forward plan leaves its input alone (FFTW_PRESERVE_INPUT
  // is the default of an out-of-place r2c transform), so the padding stays zero.
  impl_->forward = fftw_plan_dft_r2c_1d(n, impl_->real, impl_->spectrum, FFTW_ESTIMATE | FFTW_PRESERVE_INPUT);
  impl_->backward = fftw_plan_dft_c2r_1d(n, impl_->spectrum, impl_->lags, FFTW_ESTIMATE);
  if (!impl_->forward || !impl_->backward)
    throw std::runtime_error(fmt::format("FFTW: cannot plan a transform of length {}", padded_));
  std::fill(impl_->real, impl_->real + padded_, 0.0);
}

FftAutocorrelator::~FftAutocorrelator() = default;

void FftAutocorrelator::add_power(const double* x, std::size_t stride, double* power) {
  double* r = impl_->real;
  if (stride == 1) std::copy(x, x + length_, r);
  else
    for (std::size_t t = 0; t < length_; ++t) r[t] = x[t * stride];
  fftw_execute(impl_->forward);
  const fftw_complex* s = impl_->spectrum;
  for (std::size_t k = 0; k < padded_ / 2 + 1; ++k) power[k] += s[k][0] * s[k][0] + s[k][1] * s[k][1];
}

void FftAutocorrelator::add_lag_sums(const double* power, double* out) {
  fftw_complex* s = impl_->spectrum;
  for (std::size_t k = 0; k < padded_ / 2 + 1; ++k) {
    s[k][0] = power[k];
    s[k][1] = 0.0;
  }
  fftw_execute(impl_->backward);
  const double* r = impl_->lags;
  const double scale = 1.0 / static_cast<double>(padded_);
  for (std::size_t k = 0; k <= max_lag_; ++k) out[k] += r[k] * scale;
}

void FftAutocorrelator::accumulate(const double* x, std::size_t stride, double* out) {
  std::vector<double> power(spectrum_length(), 0.0);
  add_power(x, stride, power.data());
  add_lag_sums(power.data(), out);
}

void direct_lag_sums(const double* x, std::size_t length, std::size_t stride, std::size_t max_lag, double* out) {
  for (std::size_t k = 0; k <= max_lag && k < length; ++k) {
    double sum = 0;
    for (std::size_t t = 0; t + k < length; ++t) sum += x[t * stride] * x[(t + k) * stride];
    out[k] += sum;
  }
}

std::vector<double> autocorrelation(const std::vector<double>& x, std::size_t max_lag, bool direct) {
  if (x.empty()) throw InputError("autocorrelation of an empty series");
  max_lag = std::min(max_lag, x.size() - 1);
  std::vector<double> c(max_lag + 1, 0.0);
  if (direct) {
    direct_lag_sums(x.data(), x.size(), 1, max_lag, c.data());
  } else {
    FftAutocorrelator fft(x.size(), max_lag);
    fft.accumulate(x.data(), 1, c.data());
  }
  for (std::size_t k = 0; k <= max_lag; ++k) c[k] /= static_cast<double>(x.size() - k);
  return c;
}

namespace {

// Per-bin sums that turn raw lag sums of v into lag sums of v - m_bin (m_bin the bin's time mean):
// sum_t (v_t - m)(v_{t+k} - m) = R(k) - m (H(k) + Q(k)) + (T - k) m^2, with H(k) = sum_{t<T-k} v_t
// and Q(k) = sum_{t>=k} v_t. R is summed as power spectra (FFT) or lag sums (--direct); H and Q
// (summed over the bin's grains) come at the end from the bin's frame-by-frame sum of v.
struct BinSums {
  double* raw = nullptr;    // --direct: the lag sums of the fluctuations
  double* sum = nullptr;    // FFT: sum over the grains of v_t, t = 0..T-1
  double* power = nullptr;  // FFT: the summed power spectrum
  long grains = 0;
};

// Uncleared memory for the large buffers (series, slabs, per-bin sums: tens of MiB each), 2 MiB
// aligned and advised onto transparent huge pages: on the 2-core development VM the first touch
// of a fresh 4 KiB page costs about 5 us (0.6 s for 128 MiB; 0.02 to 0.4 s on huge pages).
class BlockBuffer {
 public:
  explicit BlockBuffer(std::size_t doubles) {
    constexpr std::size_t kHuge = 2u << 20;
    const std::size_t bytes = std::max<std::size_t>(kHuge, (doubles * sizeof(double) + kHuge - 1) / kHuge * kHuge);
    data_ = static_cast<double*>(std::aligned_alloc(kHuge, bytes));
    if (!data_) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    madvise(data_, bytes, MADV_HUGEPAGE);  // advice only: without huge pages it works the same
#endif
  }
  ~BlockBuffer() { std::free(data_); }
  BlockBuffer(const BlockBuffer&) = delete;
  BlockBuffer& operator=(const BlockBuffer&) = delete;
  double* data() const { return data_; }

 private:
  double* data_ = nullptr;
};

// The frame ranges read at a time: `rows` whole chunk rows of a segment, each segment's frames
// cut every chunk_frames from its own start, so that a read of one range and a chunk column
// touches whole chunks (without this, the ranges a segment boundary cuts would touch parts of
// two chunks).
std::vector<std::pair<std::int64_t, std::int64_t>> frame_slabs(const TrajectoryBlocks& reader, std::int64_t chunk_frames,
                                                               std::int64_t rows) {
  const std::int64_t frames = reader.frames();
  std::vector<std::int64_t> segments = reader.segment_frames();
  std::int64_t total = 0;
  for (std::int64_t f : segments) total += f;
  if (total != frames) segments = {frames};  // cannot happen for a valid run; any cut is correct
  std::vector<std::pair<std::int64_t, std::int64_t>> slabs;
  std::int64_t begin = 0;
  for (std::int64_t f : segments) {
    for (std::int64_t t = 0; t < f; t += rows * chunk_frames)
      slabs.emplace_back(begin + t, begin + std::min(f, t + rows * chunk_frames));
    begin += f;
  }
  return slabs;
}

// Blocks of grains are shared out among kLanes threads by number (block b to lane b % kLanes),
// each with its own buffers and its own sums, added up lane by lane at the end: the results do
// not depend on how the threads are scheduled, nor on the machine's number of cores.
constexpr int kLanes = 2;

// Calls f(lane, grain, vy) for every grain with bin_of[grain] >= 0, vy its T values, contiguous;
// each lane takes its blocks in order and their grains in order. A block is `block` grains (a
// chunk column), read a few chunk rows (`slabs`) at a time (vx and vy, [frame][grain][2], whole
// chunks straight from the file into a buffer of a few MiB that stays in cache), its bulk grains'
// vy copied out into contiguous series, then handed to f. The lanes run on their own threads
// (lane 0 on the calling one), so one reads and copies while the other transforms; HDF5 is
// called under a mutex, one thread at a time. An exception stops the lanes at the block where it
// was thrown; the one of the earliest block is rethrown (the first in grain order, as one
// thread would find it). `done(fraction)`, if given, as the work goes (from the lanes, in order):
// each grain counts as much for its reading (slab by slab) as for f.
template <class F>
void for_each_bulk_series(const TrajectoryBlocks& reader, const std::vector<int>& bin_of, long block,
                          const std::vector<std::pair<std::int64_t, std::int64_t>>& slabs, F&& f,
                          const std::function<void(double)>& done = {}) {
  const long n = static_cast<long>(bin_of.size());
  block = std::min(block, n);
  const long blocks = (n + block - 1) / block;
  const std::size_t T = static_cast<std::size_t>(reader.frames());
  // Series kept ld apart: with T a power of two, series exactly T apart would all map to the
  // same cache sets.
  const std::size_t ld = (T + 7) / 8 * 8 + 8;
  std::int64_t slab_frames = 1;
  for (const auto& [t0, t1] : slabs) slab_frames = std::max(slab_frames, t1 - t0);
  std::mutex hdf5;
  std::atomic<long> failed{blocks};  // the earliest block that threw
  double finished = 0;  // grains' work done, of 2 n, for `done` (under its mutex: told in order)
  std::mutex progress;
  std::exception_ptr error[kLanes];
  long error_block[kLanes];
  const auto add_done = [&](double grains) {
    if (!done) return;
    const std::lock_guard<std::mutex> lock(progress);
    finished += grains;
    done(std::min(1.0, finished / (2.0 * static_cast<double>(n))));
  };
  auto lane = [&](int l) {
    h5::quiet_errors_in_this_thread();
    try {
      const BlockBuffer slab(2 * static_cast<std::size_t>(slab_frames) * static_cast<std::size_t>(block));
      const BlockBuffer series(ld * static_cast<std::size_t>(block));
      std::vector<long> ids;
      for (long b = l; b < blocks && b < failed.load(); b += kLanes) {
        error_block[l] = b;
        const long first = b * block, g = std::min(block, n - first);
        ids.clear();
        for (long j = 0; j < g; ++j)
          if (bin_of[first + j] >= 0) ids.push_back(j);
        if (ids.empty()) {
          add_done(2.0 * static_cast<double>(g));
          continue;
        }
        const std::size_t row = 2 * static_cast<std::size_t>(g);
        for (const auto& [t0, t1] : slabs) {
          {
            const std::lock_guard<std::mutex> lock(hdf5);
            reader.velocities(t0, t1 - t0, first, g, slab.data());
          }
          add_done(static_cast<double>(g) * static_cast<double>(t1 - t0) / static_cast<double>(T));
          // Transposed in tiles of 8 frames: 8 rows of the slab (in L1) for one cache line of
          // each series.
          const std::size_t frames = static_cast<std::size_t>(t1 - t0);
          for (std::size_t s0 = 0; s0 < frames; s0 += 8) {
            const std::size_t sn = std::min<std::size_t>(8, frames - s0);
            for (std::size_t q = 0; q < ids.size(); ++q) {
              const double* src = slab.data() + s0 * row + 2 * static_cast<std::size_t>(ids[q]) + 1;
              double* dst = series.data() + q * ld + static_cast<std::size_t>(t0) + s0;
              for (std::size_t t = 0; t < sn; ++t) dst[t] = src[t * row];
            }
          }
        }
        add_done(static_cast<double>(g - static_cast<long>(ids.size())));  // (the grains near a wall: no f)
        for (std::size_t q = 0; q < ids.size(); ++q) {
          f(l, first + ids[q], series.data() + q * ld);
          add_done(1.0);
        }
      }
    } catch (...) {
      error[l] = std::current_exception();
      long seen = failed.load();
      while (error_block[l] < seen && !failed.compare_exchange_weak(seen, error_block[l])) {
      }
    }
  };
  for (int l = 0; l < kLanes; ++l) error_block[l] = -1;
  {
    std::vector<std::thread> others;
    std::vector<int> here{0};  // lanes run on this thread (all of them if no thread can be had)
    for (int l = 1; l < kLanes; ++l) {
      try {
        others.emplace_back(lane, l);
      } catch (const std::system_error&) {
        here.push_back(l);
      }
    }
    for (int l : here) lane(l);
    for (std::thread& t : others) t.join();
  }
  int worst = -1;
  for (int l = 0; l < kLanes; ++l)
    if (error[l] && (worst < 0 || error_block[l] < error_block[worst])) worst = l;
  if (worst >= 0) std::rethrow_exception(error[worst]);
}

}  // namespace

AutocorrResult autocorrelate_run(const fs::path& run, const AutocorrOptions& o) {
  return autocorrelate_run(TrajectoryBlocks(run), o);
}

AutocorrResult autocorrelate_run(const TrajectoryBlocks& reader, const AutocorrOptions& o) {
  const std::string& file = reader.path();
  const long frames = static_cast<long>(reader.frames());
  if (frames < 1) throw InputError(fmt::format("'{}': no frames to correlate", file));
  const std::vector<double> strain = reader.reader().frame_strains();
  if (static_cast<long>(strain.size()) != frames) throw InputError(fmt::format("'{}': frame strains do not match the frames", file));
  double d_eps = 0;
  if (frames > 1) {
    d_eps = (strain.back() - strain.front()) / static_cast<double>(frames - 1);
    if (!(d_eps > 0)) throw InputError(fmt::format("'{}': frame strains do not increase", file));
    for (long t = 1; t < frames; ++t) {
      const double step = strain[t] - strain[t - 1];
      if (std::abs(step - d_eps) > 1e-6 * d_eps)
        throw InputError(fmt::format("'{}': uneven frame spacing (strain step {} at frame {}, mean {}); the "
                                     "autocorrelation needs equally spaced frames",
                                     file, step, t, d_eps));
    }
  }
  const long max_lag = o.max_lag < 0 ? frames / 2 : o.max_lag;
  if (max_lag >= frames)
    throw InputError(fmt::format("'{}': maximum lag {} frames is not below the {} frames", file, max_lag, frames));

  // Bulk grains and their bins, at the first frame.
  const long n = static_cast<long>(reader.grains());
  const std::vector<double> pos = reader.positions(0);
  const std::vector<double> walls = reader.wall_positions(0);
  const double y_bottom = walls[1], y_top = walls[3];
  const double ly = y_top - y_bottom;
  if (!(ly > 0) || !std::isfinite(ly)) throw InputError(fmt::format("'{}': wall lines out of order at frame 0", file));
  const int bins = std::max(1, static_cast<int>(std::lround(ly)));
  std::vector<int> bin_of(n, -1);
  long bulk = 0;
  for (long i = 0; i < n; ++i) {
    const double y = pos[2 * i + 1];
    if (y - y_bottom > o.wall_distance && y_top - y > o.wall_distance) {
      bin_of[i] = std::clamp(static_cast<int>((y - y_bottom) / ly * bins), 0, bins - 1);
      ++bulk;
    }
  }
  if (bulk == 0) throw InputError(fmt::format("'{}': no bulk grains (farther than {} D from both walls)", file, o.wall_distance));

  const std::size_t T = static_cast<std::size_t>(frames), K = static_cast<std::size_t>(max_lag) + 1;
  // One transform (its own buffers) per lane.
  std::vector<std::unique_ptr<FftAutocorrelator>> fft;
  if (!o.direct)
    for (int l = 0; l < kLanes; ++l) fft.push_back(std::make_unique<FftAutocorrelator>(T, K - 1));
  // Each lane's sums per bin, all in one zeroed buffer on huge pages (tens of MiB for a long run:
  // in 4 KiB pages, first touching them costs a page fault each).
  const std::size_t per_bin = o.direct ? K : T + fft[0]->spectrum_length();
  const std::size_t per_lane = static_cast<std::size_t>(bins) * per_bin;
  const BlockBuffer store(kLanes * per_lane);
  std::fill(store.data(), store.data() + kLanes * per_lane, 0.0);
  std::vector<BinSums> sums[kLanes];
  for (int l = 0; l < kLanes; ++l) {
    sums[l].resize(bins);
    for (int b = 0; b < bins; ++b) {
      double* at = store.data() + l * per_lane + static_cast<std::size_t>(b) * per_bin;
      if (o.direct) {
        sums[l][b].raw = at;
        continue;
      }
      sums[l][b].sum = at;
      sums[l][b].power = at + T;
    }
  }

  // Blocks: at most block_bytes / (8 T) grains; one chunk column (docs/STORAGE.md's chunking)
  // where that allows, so that every chunk is read whole, once, straight into the slab buffer.
  const TrajectoryBlocks::Chunk chunk = reader.velocity_chunk();
  long block = std::max<long>(1, std::min<long>(n, static_cast<long>(o.block_bytes / (8 * T))));
  if (chunk.grains > 0 && block >= chunk.grains) block = std::min<long>(n, chunk.grains);
  // Reads of up to slab_bytes (8 MiB: 8 chunks of 1 MiB, few HDF5 calls, and the slab stays in
  // cache for the copy that follows).
  const std::int64_t chunk_frames = chunk.frames > 0 ? chunk.frames : 256;
  const std::int64_t slab_rows =
      std::max<std::int64_t>(1, static_cast<std::int64_t>(o.slab_bytes) / (16 * chunk_frames * block));
  const auto slabs = frame_slabs(reader, chunk_frames, slab_rows);

  auto check_finite = [&](long grain, const double* x) {
    for (std::size_t t = 0; t < T; ++t)
      if (!std::isfinite(x[t])) throw InputError(fmt::format("'{}': non-finite velocity of grain {} at frame {}", file, grain, t));
  };

  // The lanes' sums (`length` values at `member`) and grain counts, added up into lane 0's in
  // lane order.
  auto add_lanes = [&](std::initializer_list<std::pair<double* BinSums::*, std::size_t>> arrays) {
    for (int l = 1; l < kLanes; ++l)
      for (int b = 0; b < bins; ++b) {
        for (const auto& [member, length] : arrays) {
          double* to = sums[0][b].*member;
          const double* from = sums[l][b].*member;
          for (std::size_t k = 0; k < length; ++k) to[k] += from[k];
        }
        sums[0][b].grains += sums[l][b].grains;
      }
  };

  // A pass over the grains, for o.on_progress.
  const auto report = [&](std::string pass) -> std::function<void(double)> {
    if (!o.on_progress) return {};
    return [&o, pass = std::move(pass)](double done) { o.on_progress(pass, done); };
  };

  if (o.direct) {
    // The bin means first (a first pass), then the direct sums of the fluctuations: an
    // independent check of the correction used with the FFT.
    std::vector<double> mean[kLanes];
    std::vector<long> count[kLanes];
    for (int l = 0; l < kLanes; ++l) mean[l].assign(bins, 0.0), count[l].assign(bins, 0);
    for_each_bulk_series(
        reader, bin_of, block, slabs,
        [&](int l, long grain, const double* x) {
          const int b = bin_of[grain];
          for (std::size_t t = 0; t < T; ++t) mean[l][b] += x[t];
          count[l][b] += static_cast<long>(T);
        },
        report("pass 1/2, means"));
    for (int b = 0; b < bins; ++b) {
      for (int l = 1; l < kLanes; ++l) mean[0][b] += mean[l][b], count[0][b] += count[l][b];
      if (count[0][b]) mean[0][b] /= static_cast<double>(count[0][b]);
    }
    std::vector<double> series[kLanes];
    for (auto& v : series) v.resize(T);
    for_each_bulk_series(
        reader, bin_of, block, slabs,
        [&](int l, long grain, const double* x) {
          check_finite(grain, x);
          const int b = bin_of[grain];
          for (std::size_t t = 0; t < T; ++t) series[l][t] = x[t] - mean[0][b];
          direct_lag_sums(series[l].data(), T, 1, K - 1, sums[l][b].raw);
          ++sums[l][b].grains;
        },
        report("pass 2/2, sums"));
    add_lanes({{&BinSums::raw, K}});
  } else {
    for_each_bulk_series(
        reader, bin_of, block, slabs,
        [&](int l, long grain, const double* x) {
          BinSums& s = sums[l][bin_of[grain]];
          // A NaN or an infinity anywhere makes the (four-way) sum one; the check then names it.
          double part[4] = {0, 0, 0, 0};
          std::size_t t = 0;
          for (; t + 4 <= T; t += 4)
            for (int j = 0; j < 4; ++j) part[j] += x[t + j];
          for (; t < T; ++t) part[0] += x[t];
          if (!std::isfinite((part[0] + part[1]) + (part[2] + part[3]))) check_finite(grain, x);
          ++s.grains;
          fft[l]->add_power(x, 1, s.power);
          for (std::size_t u = 0; u < T; ++u) s.sum[u] += x[u];
        },
        report(""));
    add_lanes({{&BinSums::power, fft[0]->spectrum_length()}, {&BinSums::sum, T}});
  }

  AutocorrResult r;
  r.frames = frames;
  r.grains = bulk;
  r.frame_strain = d_eps;
  r.padded_length = fft.empty() ? 0 : fft[0]->padded_length();
  r.c.assign(K, 0.0);
  std::vector<double> raw(o.direct ? 0 : K);
  for (const BinSums& s : sums[0]) {
    if (s.grains == 0) continue;
    if (o.direct) {
      for (std::size_t k = 0; k < K; ++k) r.c[k] += s.raw[k];
      continue;
    }
    std::fill(raw.begin(), raw.end(), 0.0);
    fft[0]->add_lag_sums(s.power, raw.data());  // the bin's R(k): one backward transform
    double total = 0;
    for (std::size_t t = 0; t < T; ++t) total += s.sum[t];
    const double m = total / (static_cast<double>(s.grains) * static_cast<double>(T));
    // H(k) = total - (sum of the last k frames), Q(k) = total - (sum of the first k frames).
    double first = 0, last = 0;
    for (std::size_t k = 0; k < K; ++k) {
      const double head = total - last, tail = total - first;
      r.c[k] += raw[k] - m * (head + tail) + static_cast<double>(s.grains) * static_cast<double>(T - k) * m * m;
      first += s.sum[k];
      last += s.sum[T - 1 - k];
    }
  }
  for (std::size_t k = 0; k < K; ++k) {
    r.c[k] /= static_cast<double>(bulk) * static_cast<double>(T - k);
    r.eps.push_back(static_cast<double>(k) * d_eps);
    r.origins.push_back(static_cast<long>(T - k));
  }
  for (double c : r.c) r.c_tilde.push_back(r.c[0] > 0 ? c / r.c[0] : std::nan(""));
  return r;
}

}  // namespace granflow::analyze
