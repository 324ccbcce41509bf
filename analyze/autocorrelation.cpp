#include "autocorrelation.hpp"

#include <fftw3.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <mutex>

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
  double* real = nullptr;
  fftw_complex* spectrum = nullptr;
  fftw_plan forward = nullptr, backward = nullptr;
  ~Impl() {
    std::lock_guard<std::mutex> lock(planner_mutex());
    if (forward) fftw_destroy_plan(forward);
    if (backward) fftw_destroy_plan(backward);
    fftw_free(real);
    fftw_free(spectrum);
  }
};

FftAutocorrelator::FftAutocorrelator(std::size_t length, std::size_t max_lag)
    : impl_(std::make_unique<Impl>()), length_(length), max_lag_(max_lag), padded_(fast_fft_length(2 * length)) {
  if (length == 0) throw InputError("autocorrelation of an empty series");
  if (max_lag >= length) throw InputError(fmt::format("maximum lag {} must be below the series length {}", max_lag, length));
  std::lock_guard<std::mutex> lock(planner_mutex());
  impl_->real = fftw_alloc_real(padded_);
  impl_->spectrum = fftw_alloc_complex(padded_ / 2 + 1);
  if (!impl_->real || !impl_->spectrum) throw std::bad_alloc();
  const int n = static_cast<int>(padded_);
  impl_->forward = fftw_plan_dft_r2c_1d(n, impl_->real, impl_->spectrum, FFTW_ESTIMATE);
  impl_->backward = fftw_plan_dft_c2r_1d(n, impl_->spectrum, impl_->real, FFTW_ESTIMATE);
  if (!impl_->forward || !impl_->backward)
    throw std::runtime_error(fmt::format("FFTW: cannot plan a transform of length {}", padded_));
}

FftAutocorrelator::~FftAutocorrelator() = default;

void FftAutocorrelator::accumulate(const double* x, std::size_t stride, double* out) {
  double* r = impl_->real;
  for (std::size_t t = 0; t < length_; ++t) r[t] = x[t * stride];
  std::fill(r + length_, r + padded_, 0.0);
  fftw_execute(impl_->forward);
  fftw_complex* s = impl_->spectrum;
  for (std::size_t k = 0; k < padded_ / 2 + 1; ++k) {
    s[k][0] = s[k][0] * s[k][0] + s[k][1] * s[k][1];
    s[k][1] = 0.0;
  }
  fftw_execute(impl_->backward);
  const double scale = 1.0 / static_cast<double>(padded_);
  for (std::size_t k = 0; k <= max_lag_; ++k) out[k] += r[k] * scale;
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
// and Q(k) = sum_{t>=k} v_t.
struct BinSums {
  std::vector<double> raw, head, tail;
  double total = 0;
  long grains = 0;
};

}  // namespace

AutocorrResult autocorrelate_run(const fs::path& run, const AutocorrOptions& o) {
  const TrajectoryBlocks reader(run);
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
  std::vector<BinSums> sums(bins);
  for (auto& b : sums) {
    b.raw.assign(K, 0.0);
    b.head.assign(K, 0.0);
    b.tail.assign(K, 0.0);
  }
  std::unique_ptr<FftAutocorrelator> fft;
  if (!o.direct) fft = std::make_unique<FftAutocorrelator>(T, K - 1);

  // In --direct mode the bin means are needed before the sums (an independent check of the
  // correction above): a first pass over the data.
  std::vector<double> direct_mean(bins, 0.0);
  // Blocks of whole 256-grain chunk columns where they fit (docs/STORAGE.md's chunking).
  long block = std::max<long>(1, std::min<long>(n, static_cast<long>(o.block_bytes / (8 * T))));
  if (block > 256 && block < n) block -= block % 256;
  if (o.direct) {
    std::vector<long> count(bins, 0);
    for (long g0 = 0; g0 < n; g0 += block) {
      const long g = std::min(block, n - g0);
      const std::vector<double> v = reader.velocity_component(1, g0, g);
      for (long j = 0; j < g; ++j) {
        const int b = bin_of[g0 + j];
        if (b < 0) continue;
        for (std::size_t t = 0; t < T; ++t) direct_mean[b] += v[t * g + j];
        count[b] += static_cast<long>(T);
      }
    }
    for (int b = 0; b < bins; ++b)
      if (count[b]) direct_mean[b] /= static_cast<double>(count[b]);
  }

  std::vector<double> series(T);
  for (long g0 = 0; g0 < n; g0 += block) {
    const long g = std::min(block, n - g0);
    const std::vector<double> v = reader.velocity_component(1, g0, g);
    for (long j = 0; j < g; ++j) {
      const int b = bin_of[g0 + j];
      if (b < 0) continue;
      const double* x = v.data() + j;
      for (std::size_t t = 0; t < T; ++t)
        if (!std::isfinite(x[t * g])) throw InputError(fmt::format("'{}': non-finite velocity of grain {} at frame {}", file, g0 + j, t));
      BinSums& s = sums[b];
      ++s.grains;
      if (o.direct) {
        for (std::size_t t = 0; t < T; ++t) series[t] = x[t * g] - direct_mean[b];
        direct_lag_sums(series.data(), T, 1, K - 1, s.raw.data());
        continue;
      }
      fft->accumulate(x, static_cast<std::size_t>(g), s.raw.data());
      double total = 0;
      for (std::size_t t = 0; t < T; ++t) total += x[t * g];
      s.total += total;
      // head(k) = total - sum of the last k values; tail(k) = total - sum of the first k values.
      double first = 0, last = 0;
      for (std::size_t k = 0; k < K; ++k) {
        s.head[k] += total - last;
        s.tail[k] += total - first;
        first += x[k * g];
        last += x[(T - 1 - k) * g];
      }
    }
  }

  AutocorrResult r;
  r.frames = frames;
  r.grains = bulk;
  r.frame_strain = d_eps;
  r.padded_length = fft ? fft->padded_length() : 0;
  r.c.assign(K, 0.0);
  for (const BinSums& s : sums) {
    if (s.grains == 0) continue;
    const double m = o.direct ? 0.0 : s.total / (static_cast<double>(s.grains) * static_cast<double>(T));
    for (std::size_t k = 0; k < K; ++k)
      r.c[k] += s.raw[k] - m * (s.head[k] + s.tail[k]) + static_cast<double>(s.grains) * static_cast<double>(T - k) * m * m;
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
