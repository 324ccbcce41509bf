#pragma once
// The velocity autocorrelation C(eps) = <V^y_i(0) V^y_i(eps)> of DESIGN.md §6: per grain, a
// zero-padded FFT (FFTW; plans made once per series length and reused), divided by the number of
// origins T - k at each lag k (the unbiased estimate), checked against the direct O(T^2) sum.
// The transform is linear, so the power spectra of the grains of one height bin are summed and
// transformed back once per bin.
#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "trajectory_blocks.hpp"

namespace granflow::analyze {

// Smallest n >= m of the form 2^a 3^b 5^c 7^d (FFTW's fast lengths).
std::size_t fast_fft_length(std::size_t m);

// Raw lag sums R(k) = sum_{t=0}^{T-1-k} x_t x_{t+k}, k = 0..max_lag, through one FFT pair of a
// padded length >= T + max_lag (so no lag up to max_lag wraps). The plans are made in the
// constructor and reused.
class FftAutocorrelator {
 public:
  FftAutocorrelator(std::size_t length, std::size_t max_lag);
  ~FftAutocorrelator();
  FftAutocorrelator(const FftAutocorrelator&) = delete;
  FftAutocorrelator& operator=(const FftAutocorrelator&) = delete;
  std::size_t length() const { return length_; }
  std::size_t padded_length() const { return padded_; }
  // Adds R(k) of x[0], x[stride], ..., x[(T-1) stride] to out[0..max_lag].
  void accumulate(const double* x, std::size_t stride, double* out);
  // The two halves of accumulate, for sums over many series: add_power adds |X_j|^2 of the
  // padded series to power[0..spectrum_length()); add_lag_sums adds the R(k) of a power
  // spectrum (a sum of them: the sum of the R(k)) to out[0..max_lag].
  std::size_t spectrum_length() const { return padded_ / 2 + 1; }
  void add_power(const double* x, std::size_t stride, double* power);
  void add_lag_sums(const double* power, double* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::size_t length_, max_lag_, padded_;
};

// The same sums by the direct O(T max_lag) loop.
void direct_lag_sums(const double* x, std::size_t length, std::size_t stride, std::size_t max_lag, double* out);

// C(k) = R(k) / (T - k) for one series (the unbiased autocorrelation), FFT or direct.
std::vector<double> autocorrelation(const std::vector<double>& x, std::size_t max_lag, bool direct = false);

struct AutocorrOptions {
  bool direct = false;                 // O(T^2) sums instead of the FFT
  long max_lag = -1;                   // frames; -1 = half the series
  double wall_distance = 3.0;          // bulk = farther than this from both wall lines (D)
  // Grains are read in blocks of at most block_bytes / (8 T) grains, one whole chunk column
  // where that allows: the vy series of two blocks are in memory (the next block is read while
  // one is transformed), about 2 x block_bytes at most.
  std::size_t block_bytes = 64u << 20;
  // Frames are read a few whole chunk rows at a time, up to about slab_bytes per read.
  std::size_t slab_bytes = 8u << 20;
  // If given, told the fraction of the work done, in [0, 1], as each slab of frames is read and
  // each grain's sums are made (from the threads that do it, one at a time: it must be safe to
  // call from any thread), and of which pass over the frames ("" where there is one; --direct
  // makes two: "pass 1/2, means", "pass 2/2, sums"), each pass from 0 to 1.
  std::function<void(const std::string& pass, double fraction)> on_progress;
};

struct AutocorrResult {
  std::vector<double> eps;         // lag strain
  std::vector<double> c;           // C(eps), in (D sqrt(k_n/m))^2
  std::vector<double> c_tilde;     // C / C(0)
  std::vector<long> origins;       // time origins per grain at each lag, T - k
  long grains = 0;                 // bulk grains that entered
  long frames = 0;
  double frame_strain = 0;         // strain between frames
  std::size_t padded_length = 0;   // FFT length (0 for --direct)
};

// C(eps) of vy over the bulk grains of a run (a run directory or its trajectory.h5). Bulk and the
// y bin of each grain are decided at the first frame; the time-mean profile of vy per bin of
// about 1 D (the mean velocity profile) is subtracted, exactly, through per-bin lag sums. Grains
// are read in blocks (AutocorrOptions::block_bytes), so memory stays bounded for any N. Uneven frame
// spacing is an InputError.
AutocorrResult autocorrelate_run(const std::filesystem::path& run, const AutocorrOptions& o);
// The same from a run already open (analyze autocorr checks the sealed data through it first).
AutocorrResult autocorrelate_run(const TrajectoryBlocks& reader, const AutocorrOptions& o);

}  // namespace granflow::analyze
