// A synthetic but physically plausible run directory for timing `analyze` on a long archive
// (docs/PERFORMANCE.md, `analyze autocorr`), written through common/'s store exactly as `sim run`
// writes a run: SegmentWriter per checkpoint interval (sealed), write_trajectory_index after each
// seal, run.ini from to_ini(). No engine involved, so 2^15 frames of 3700 grains take about a
// minute instead of a long simulation.
//
//   build/bench/make_archive DIR [--grains 3700] [--frames 32768] [--segment-frames 0] [--seed 1]
//
// Segments: sim seals one per checkpoint (every 10 minutes of wall time and at each stage end),
// so a production of 2^15 frames of 3700 grains, which sim runs in a few minutes, is one
// segment: the default (--segment-frames 0). --segment-frames F cuts a segment every F frames,
// as the checkpoints of a longer production would (off the 256-frame chunk grid, as wall-clock
// checkpoints fall).
//
// The flow: the paper's point mu_p = 0.3, I = 1e-2, Delta = 10^-3.8 (the defaults of Parameters),
// a frame every 4 steps; grains on a jittered triangular packing of the N = 3700 box (L_x = the
// 60-grain wall's length, L_y = the height at phi = 0.8), a linear shear profile
// vx = gdot (y - L_y/2), and per-grain AR(1) velocity and spin fluctuations of size 2 gdot D
// decorrelating over a strain of 3e-3 (the size of eps_v there); positions follow the
// velocities (x wrapped with its image count, y kept inside the walls). Observables per sample
// are noisy constants of the right size and the linear velocity profile. Fixed seed: the same
// archive every time.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "observables.hpp"
#include "parameters.hpp"
#include "run_directory.hpp"
#include "trajectory_store.hpp"

namespace fs = std::filesystem;
using namespace granflow;

namespace {

struct Options {
  fs::path dir;
  int grains = 3700;
  std::int64_t frames = 32768;
  std::int64_t segment_frames = 0;  // 0: one segment
  std::uint64_t seed = 1;
};

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "make_archive: " << why
            << "\nusage: make_archive DIR [--grains 3700] [--frames 32768] [--segment-frames 0] [--seed 1]\n";
  std::exit(2);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    auto value = [&]() -> std::string {
      if (k + 1 >= argc) usage(a + " needs a value");
      return argv[++k];
    };
    if (a == "--grains") o.grains = std::stoi(value());
    else if (a == "--frames") o.frames = std::stoll(value());
    else if (a == "--segment-frames") o.segment_frames = std::stoll(value());
    else if (a == "--seed") o.seed = std::stoull(value());
    else if (a.starts_with("--")) usage("unknown option " + a);
    else if (o.dir.empty()) o.dir = a;
    else usage("one DIR only");
  }
  if (o.dir.empty()) usage("DIR missing");
  if (o.grains < 16 || o.frames < 2 || o.segment_frames < 0) usage("need --grains >= 16, --frames >= 2, --segment-frames >= 0");
  if (o.segment_frames == 0) o.segment_frames = o.frames;
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  try {
    run_dir::check_usable_for_new_run(o.dir);
    const auto started = std::chrono::steady_clock::now();

    // Parameters: the paper's point; frames every 4 steps; production = exactly the frames.
    Parameters p;
    p.grains = o.grains;
    p.seed = o.seed;
    p.pre_strain = 0.01;
    const double dt = p.time_step(), gdot = p.shear_rate();
    const double strain_per_step = gdot * dt;
    const std::int64_t frame_interval = 4;
    p.frame_strain = frame_interval * strain_per_step;
    const std::int64_t sample_interval = std::max<std::int64_t>(1, std::llround(p.sample_strain / strain_per_step));
    p.production_strain = static_cast<double>(o.frames * frame_interval) * strain_per_step;
    validate(p);

    // The box: as sim's preparation sizes it (walls of 4 round(sqrt(N)/4) touching grains of the
    // mixture; mean diameter 1), the height at packing fraction 0.8.
    const int nw = std::max(8, 4 * static_cast<int>(std::lround(std::sqrt(static_cast<double>(o.grains)) / 4.0)));
    const double lx = static_cast<double>(nw);
    double mean_d2 = 0;
    for (double d : kDiameters) mean_d2 += d * d / 4.0;
    const double ly = static_cast<double>(o.grains) * M_PI / 4.0 * mean_d2 / (0.8 * lx);
    const double rho = mass_density();

    std::mt19937_64 rng(o.seed);
    std::normal_distribution<double> normal(0.0, 1.0);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    const std::size_t n = static_cast<std::size_t>(o.grains);
    std::vector<double> diameter(n), mass(n), x(n), y(n), vx(n), vy(n), w(n);
    std::vector<double> ax(n), ay(n), aw(n);  // AR(1) fluctuations in units of their size
    std::vector<std::int32_t> image(n, 0);
    // A triangular packing of rows, jittered.
    const int columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(o.grains) * lx / ly)));
    const int rows = static_cast<int>((n + columns - 1) / columns);
    for (std::size_t i = 0; i < n; ++i) {
      diameter[i] = kDiameters[i % 4];
      mass[i] = rho * M_PI / 4.0 * diameter[i] * diameter[i];
      const int r = static_cast<int>(i) / columns, c = static_cast<int>(i) % columns;
      x[i] = std::fmod((c + 0.5 * (r % 2) + 0.1 * (uniform(rng) - 0.5)) * lx / columns + lx, lx);
      y[i] = 0.5 + (ly - 1.0) * (r + 0.5 + 0.1 * (uniform(rng) - 0.5)) / rows;
      ax[i] = normal(rng), ay[i] = normal(rng), aw[i] = normal(rng);
    }
    const double sigma_v = 2.0 * gdot, sigma_w = 2.0 * gdot;
    const double a = std::exp(-static_cast<double>(frame_interval) * strain_per_step / 3e-3);
    const double b = std::sqrt(1.0 - a * a);
    const double frame_time = static_cast<double>(frame_interval) * dt;

    TrajectoryHeader h;
    h.run_ini = to_ini(p);
    h.parameter_hash = parameter_hash(p);
    h.creator_version = "0.1.0 (synthetic: bench/make_archive)";
    h.lx = lx;
    h.ly_compacted = ly;
    h.time_step = dt;
    h.diameters = diameter;
    h.masses = mass;
    for (int k = 0; k < 2 * nw; ++k) {
      h.wall_diameters.push_back(1.0);
      h.wall_offsets.push_back(std::fmod(k + 0.5, lx));
      h.wall_offsets.push_back(0.0);
    }
    // The schema as RunStore::schema_of (sim/run_store.hpp) makes it: frames staged a chunk at a time,
    // at most 256 frames or about 64 MiB.
    StoreSchema schema;
    schema.grains = o.grains;
    schema.profile_bins = std::max(1, static_cast<int>(std::lround(ly)));
    const std::int64_t frame_bytes = 48 * static_cast<std::int64_t>(o.grains);
    schema.frame_chunk = std::clamp<std::int64_t>(std::min<std::int64_t>(o.frames, (64 << 20) / frame_bytes), 1, 256);
    h.schema = schema;

    fs::create_directories(o.dir / kSegmentDir);
    fs::create_directories(o.dir / "checkpoints");
    run_dir::write_atomically(o.dir / run_dir::kParameters, h.run_ini);

    const std::int64_t shear_start = 1000000;  // compaction and pre-strain before production
    const std::int64_t production_start = shear_start + std::llround(0.01 / strain_per_step);
    std::vector<SegmentExtent> sealed;
    ObservableSeries series;
    series.profile_bins = schema.profile_bins;
    const std::vector<ObservableInfo>& catalogue = observable_catalogue();
    std::vector<double> scalars(catalogue.size()), profile(schema.profile_bins);
    const std::int64_t production_steps = o.frames * frame_interval;
    std::int64_t frame = 0;
    double top_y = ly, top_vy = 0;
    for (std::int64_t segment = 0; frame < o.frames; ++segment) {
      SegmentWriter writer(o.dir / segment_name(segment), schema);
      const std::int64_t end = std::min(o.frames, frame + o.segment_frames);
      const std::size_t samples_from = series.samples();
      for (; frame < end; ++frame) {
        const std::int64_t in_stage = frame * frame_interval;
        const std::int64_t step = production_start + in_stage;
        const double strain = strain_per_step * static_cast<double>(step - shear_start);
        for (std::size_t i = 0; i < n; ++i) {
          if (frame > 0) {
            ax[i] = a * ax[i] + b * normal(rng);
            ay[i] = a * ay[i] + b * normal(rng);
            aw[i] = a * aw[i] + b * normal(rng);
          }
          vx[i] = gdot * (y[i] - ly / 2) + sigma_v * ax[i];
          vy[i] = sigma_v * ay[i];
          w[i] = -gdot / 2 + sigma_w * aw[i];
          if (frame > 0) {
            x[i] += vx[i] * frame_time;
            y[i] += vy[i] * frame_time;
            if (x[i] >= lx) x[i] -= lx, ++image[i];
            if (x[i] < 0) x[i] += lx, --image[i];
            y[i] = std::clamp(y[i], 0.5, ly - 0.5);
          }
        }
        top_vy = 0.9 * top_vy + 1e-6 * normal(rng);
        top_y += top_vy * frame_time;
        Frame f;
        f.step = step;
        f.time = static_cast<double>(step) * dt;
        f.strain = strain;
        f.x = x.data(), f.y = y.data(), f.vx = vx.data(), f.vy = vy.data(), f.w = w.data();
        f.image = image.data();
        f.wall_position[0][0] = 0.0;
        f.wall_position[0][1] = 0.0;
        f.wall_position[1][0] = std::fmod(gdot * ly * static_cast<double>(step - shear_start) * dt, lx);
        f.wall_position[1][1] = top_y;
        f.wall_velocity[0][0] = -0.5 * gdot * ly;
        f.wall_velocity[1][0] = 0.5 * gdot * ly;
        f.wall_velocity[1][1] = top_vy;
        writer.append_frame(f);
        // The samples of the steps up to the next frame (sim samples every sample_interval steps).
        for (std::int64_t s = in_stage; s < std::min(in_stage + frame_interval, production_steps); ++s) {
          if ((s + 1) % sample_interval != 0) continue;
          for (std::size_t k = 0; k < catalogue.size(); ++k) {
            const std::string name = catalogue[k].name;
            const double g = normal(rng);
            double v = 0.0;
            if (name == "mu") v = 0.38 * (1 + 0.02 * g);
            else if (name == "mu_stress") v = 0.38 * (1 + 0.03 * g);
            else if (name == "phi") v = 0.8 * (1 + 0.001 * g);
            else if (name == "ly") v = top_y;
            else if (name == "inertial_number") v = p.inertial_number * (1 + 0.01 * g);
            else if (name == "lever") v = 2.0 * (1 + 0.02 * g);
            else if (name == "velocity_fluctuation") v = sigma_v * (1 + 0.02 * g);
            else if (name == "sliding_fraction") v = 0.2 * (1 + 0.02 * g);
            else if (name == "zeta" || name == "lever_sliding") v = 1.0 + 0.01 * g;
            else if (name == "dissipation_collisional") v = 1e-7 * (1 + 0.02 * g);
            else if (name == "dissipation_sliding") v = 2e-7 * (1 + 0.02 * g);
            else if (name == "coordination") v = 3.5 + 0.02 * g;
            else if (name == "wall_top_y") v = top_y;
            else if (name == "wall_bottom_vy" || name == "wall_top_vy") v = top_vy;
            scalars[k] = v;
          }
          for (int bin = 0; bin < schema.profile_bins; ++bin)
            profile[bin] = gdot * ((bin + 0.5) / schema.profile_bins * ly - ly / 2) + 0.05 * sigma_v * normal(rng);
          const std::int64_t sample_step = production_start + s + 1;
          series.append(sample_step, static_cast<double>(sample_step) * dt,
                        strain_per_step * static_cast<double>(sample_step - shear_start), scalars, profile);
        }
      }
      writer.append_samples(series, samples_from);
      writer.seal();
      sealed.push_back({writer.frames(), writer.samples()});
      write_trajectory_index(o.dir, h, sealed);
      std::cerr << fmt::format("make_archive: segment {} sealed ({} frames, {} samples), {}/{} frames\n", segment,
                               writer.frames(), writer.samples(), frame, o.frames);
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    std::ofstream(o.dir / run_dir::kLog) << fmt::format(
        "synthetic archive by bench/make_archive: {} grains x {} frames in {} segments (segment frames {}), "
        "frame chunk {}, seed {}, written in {:.1f} s\n",
        o.grains, o.frames, sealed.size(), o.segment_frames, schema.frame_chunk, o.seed, seconds);
    std::cout << fmt::format("{}: {} grains x {} frames, {} segments, {:.1f} s\n", o.dir.string(), o.grains, o.frames,
                             sealed.size(), seconds);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "make_archive: " << e.what() << "\n";
    return 1;
  }
}
