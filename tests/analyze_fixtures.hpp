#pragma once
// Synthetic run directories in the layout of docs/STORAGE.md, written through common/'s store
// (SegmentWriter, write_trajectory_index), for the analyze tests: no engine involved.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "observables.hpp"
#include "parameters.hpp"
#include "trajectory_store.hpp"

namespace granflow::testing {

struct SyntheticRun {
  Parameters p;
  int frames = 64;
  int samples = 64;
  double ly = 20.0, lx = 16.0;
  // vy of grain i at frame t (the default: independent AR(1) series, correlation 0.9 per frame).
  std::function<double(int i, int t)> vy;
  std::uint64_t noise_seed = 7;
  double lever = 2.0, mu = 0.3, phi = 0.8, chi = 0.2, d_coll = 0.1, d_slid = 0.2;
  double frame_strain = 1e-3;
  double uneven_at = -1;  // a frame index whose strain is shifted (uneven spacing)
  int segment_frames = 0;       // frames per segment (the last one takes the rest); 0 = one segment
  std::int64_t frame_chunk = 16;  // frames per chunk (StoreSchema::frame_chunk)
  std::string parameter_history;  // TrajectoryHeader::parameter_history
  std::int64_t first_sample_step = 0;  // samples every 10 steps from it
};

inline std::vector<std::vector<double>> ar1(int grains, int frames, double a, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<std::vector<double>> v(grains, std::vector<double>(frames));
  for (int i = 0; i < grains; ++i) {
    double x = n(rng);
    for (int t = 0; t < frames; ++t) {
      v[i][t] = x;
      x = a * x + std::sqrt(1 - a * a) * n(rng);
    }
  }
  return v;
}

// Writes run.ini, the segments and trajectory.h5 into `dir`.
inline void write_synthetic_run(const std::filesystem::path& dir, const SyntheticRun& s) {
  namespace fs = std::filesystem;
  fs::create_directories(dir / kSegmentDir);
  {
    std::ofstream ini(dir / "run.ini");
    ini << to_ini(s.p);
  }
  {  // (as a finished run's: analyze judges a run without one by its samples' strain)
    std::ofstream status(dir / "status.json");
    status << R"({"finished": true, "stage": "finished", "step": 0, "strain": 0})" << "\n";
  }
  const int n = s.p.grains;
  StoreSchema schema;
  schema.grains = n;
  schema.profile_bins = static_cast<int>(std::lround(s.ly));
  schema.frame_chunk = s.frame_chunk;
  std::vector<std::vector<double>> noise;
  if (!s.vy) noise = ar1(n, s.frames, 0.9, s.noise_seed);
  std::vector<SegmentExtent> extents;
  {
    const int per_segment = s.segment_frames > 0 ? s.segment_frames : std::max(1, s.frames);
    std::unique_ptr<SegmentWriter> w = std::make_unique<SegmentWriter>(dir / segment_name(0), schema);
    std::vector<double> x(n), y(n), vx(n), vy(n), om(n, 0.0);
    std::vector<std::int32_t> image(2 * n, 0);
    for (int i = 0; i < n; ++i) {
      x[i] = std::fmod(0.37 * i, s.lx);
      y[i] = 0.5 + (s.ly - 1.0) * (i + 0.5) / n;  // spread between the walls at 0 and ly
    }
    for (int t = 0; t < s.frames; ++t) {
      if (t > 0 && t % per_segment == 0) {  // a new segment (samples all go into the last)
        w->seal();
        extents.push_back({w->frames(), w->samples()});
        w = std::make_unique<SegmentWriter>(dir / segment_name(static_cast<std::int64_t>(extents.size())), schema);
      }
      for (int i = 0; i < n; ++i) {
        vx[i] = 0.01 * (y[i] - s.ly / 2);
        vy[i] = s.vy ? s.vy(i, t) : noise[i][t];
      }
      Frame f;
      f.step = 10 * t;
      f.time = 0.6 * t;
      f.strain = s.frame_strain * t + (t == s.uneven_at ? 0.3 * s.frame_strain : 0.0);
      f.x = x.data();
      f.y = y.data();
      f.vx = vx.data();
      f.vy = vy.data();
      f.w = om.data();
      f.image = image.data();
      f.wall_position[0][1] = 0.0;
      f.wall_position[1][1] = s.ly;
      w->append_frame(f);
    }
    ObservableSeries series;
    series.profile_bins = schema.profile_bins;
    std::mt19937_64 rng(s.noise_seed + 1);
    std::normal_distribution<double> g(0.0, 1.0);
    const double gdot = s.p.shear_rate();
    for (int k = 0; k < s.samples; ++k) {
      std::vector<double> scalars;
      for (const auto& o : observable_catalogue()) {
        const std::string name = o.name;
        double v = 0.0;
        if (name == "mu") v = s.mu * (1 + 0.01 * g(rng));
        else if (name == "mu_stress") v = s.mu * (1 + 0.02 * g(rng));
        else if (name == "phi") v = s.phi * (1 + 0.001 * g(rng));
        else if (name == "ly") v = s.ly;
        else if (name == "inertial_number") v = s.p.inertial_number;
        else if (name == "lever") v = s.lever * (1 + 0.02 * g(rng));
        else if (name == "velocity_fluctuation") v = s.lever * gdot;
        else if (name == "sliding_fraction") v = s.chi * (1 + 0.02 * g(rng));
        else if (name == "zeta" || name == "lever_sliding") v = 1.0;
        else if (name == "dissipation_collisional") v = s.d_coll * (1 + 0.02 * g(rng));
        else if (name == "dissipation_sliding") v = s.d_slid * (1 + 0.02 * g(rng));
        else if (name == "coordination") v = 3.5;
        else if (name == "wall_top_y") v = s.ly;
        else if (name == "wall_bottom_vy" || name == "wall_top_vy") v = 1e-9 * g(rng);
        scalars.push_back(v);
      }
      std::vector<double> profile(schema.profile_bins);
      for (int b = 0; b < schema.profile_bins; ++b)
        profile[b] = gdot * ((b + 0.5) / schema.profile_bins * s.ly - s.ly / 2);
      series.append(s.first_sample_step + 10 * k, 0.6 * k, 5e-4 * k, scalars, profile);
    }
    w->append_samples(series, 0);
    w->seal();
    extents.push_back({w->frames(), w->samples()});
  }
  TrajectoryHeader h;
  h.run_ini = to_ini(s.p);
  h.parameter_hash = parameter_hash(s.p);
  h.parameter_history = s.parameter_history;
  h.creator_version = "synthetic test run";
  h.lx = s.lx;
  h.ly_compacted = s.ly;
  h.time_step = s.p.time_step();
  h.diameters.assign(n, 1.0);
  h.masses.assign(n, 1.0);
  h.wall_diameters.assign(2 * 16, 1.0);
  h.wall_offsets.assign(2 * 2 * 16, 0.0);
  h.schema = schema;
  write_trajectory_index(dir, h, extents);
}

}  // namespace granflow::testing
