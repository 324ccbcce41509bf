#include "cost.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "preparation.hpp"
#include "protocol.hpp"
#include "trajectory_store.hpp"

namespace granflow {

namespace {

// The segments' data for `frames` frames and `samples` samples, in one segment: its last chunk
// row allocated whole. (Each further segment pads its own; HDF5's metadata comes on top.)
double trajectory_bytes(std::int64_t grains, std::int64_t frames, std::int64_t samples) {
  StoreSchema schema;
  schema.grains = grains;
  schema.profile_bins = static_cast<int>(std::lround(std::sqrt(grains / 0.8)));  // ~L_y in D, roughly square
  const std::int64_t chunk = frame_chunk_for(frames, grains);
  const std::int64_t rows = (frames + chunk - 1) / chunk;
  return static_cast<double>(rows * chunk) * static_cast<double>(frame_bytes(schema)) +
         static_cast<double>(samples) * static_cast<double>(sample_bytes(schema));
}

}  // namespace

Cost estimate_cost(const Parameters& p) {
  Cost c;
  const int nw = wall_grain_count(p.grains);
  c.particles = p.grains + 2 * static_cast<std::int64_t>(nw);
  // Shear: the protocol's own step counts.
  const ShearSchedule shear = shear_schedule(p);
  c.shear_steps = shear.pre_strain_steps + shear.production_steps;
  c.frames = shear.production_steps / shear.frame_interval;
  c.trajectory_bytes = trajectory_bytes(p.grains, c.frames, shear.production_steps / shear.sample_interval);
  // Compaction (an estimate): the walls close from the gas (area fraction 0.5) to about 0.82 at
  // their terminal speed P L_x / eta (eta raised as in Simulation::enter), then the packing settles
  // until L_y holds still, in the protocol's windows: the more of them the taller and softer it is
  // (L_y sqrt(Delta)). The three constants are fitted to the mean window counts over mu_p = 0, 0.3
  // and 1 of 11 runs (N = 200, 1000 and 3700; Delta = 1e-2 to 1e-5), which they give to 0.88-1.11;
  // single runs, with their mu_p and seed, are within a factor 1.6 (docs/PHYSICS.md, "Protocol";
  // CampaignCost tests).
  constexpr double kSettleWindows = 9.13, kClosing = 1.023, kCreep = 8.05;
  const double rho = mass_density(), P = p.pressure(), lx = nw;  // mean diameter 1
  double mean_area = 0;
  for (double d : kDiameters) mean_area += std::numbers::pi * d * d / 16.0;
  const double area = p.grains * mean_area;
  const double ly = area / (0.82 * lx);
  const double distance = area / (kGasPackingFraction * lx) - ly;
  const double eta = std::max(p.wall_damping, std::sqrt(P * rho) * lx);
  const double speed = P * lx / eta;
  const double window_time = p.compaction_window_steps() * p.time_step();
  const double windows = std::min(
      static_cast<double>(kCompactionMaxWindows),
      std::ceil(kSettleWindows + kClosing * distance / (2 * speed) / window_time + kCreep * ly * std::sqrt(p.delta)));
  c.compaction_steps = static_cast<std::int64_t>(windows) * std::llround(p.compaction_window_steps());
  return c;
}

std::string format_bytes(double bytes) {
  const char* units[] = {"B", "kB", "MB", "GB", "TB", "PB", "EB"};
  int k = 0;
  while (bytes >= 999.5 && k < 6) bytes /= 1000, ++k;
  return fmt::format("{:.{}f} {}", bytes, bytes < 9.95 && k > 0 ? 1 : 0, units[k]);
}

std::vector<std::string> cost_warnings(const Cost& c, double available_bytes, bool compressed, int threads) {
  std::vector<std::string> w;
  const double needed = c.stored_bytes(compressed);
  if (needed > available_bytes)
    w.push_back(fmt::format("the trajectory will take about {}{} and its file system has {} free: the run will stop "
                            "when the disk is full (its last checkpoint stays usable: free space, then sim resume); "
                            "a larger --frame-strain writes fewer frames",
                            format_bytes(needed), compressed ? " (compressed, roughly)" : "",
                            format_bytes(available_bytes)));
  // 20 ns per particle-step is one core of the machines in PERFORMANCE.md, rounded up; threads
  // counted as if they scaled perfectly (an optimistic wall time).
  constexpr double kNsPerParticleStep = 20, kWeek = 7 * 24 * 3600.0;
  const int cores = std::max(1, threads);
  const double seconds = c.particle_steps() * kNsPerParticleStep * 1e-9 / cores;
  if (seconds > kWeek)
    w.push_back(fmt::format("{:.3g} steps of {} particles ({:.3g} particle-steps) take about {:.0f} days on {} "
                            "thread{} at {} ns per particle-step and core, at best; the steps per unit strain grow "
                            "as 1/I",
                            static_cast<double>(c.steps()), c.particles, c.particle_steps(), seconds / 86400, cores,
                            cores == 1 ? "" : "s", kNsPerParticleStep));
  return w;
}

Cost remaining_cost(const Parameters& p, const SimState& s) {
  const Protocol& pr = s.protocol;
  if (pr.shear_start_step < 0) return estimate_cost(p);  // (still compacting: all of it)
  Cost c;
  c.particles = static_cast<std::int64_t>(s.particle_count());
  c.shear_steps = std::max<std::int64_t>(0, pr.shear_start_step + pr.pre_strain_steps + pr.production_steps - pr.step);
  const std::int64_t done = pr.production_start_step >= 0 ? pr.step - pr.production_start_step : 0;
  c.frames = std::max<std::int64_t>(0, pr.production_steps / pr.frame_interval - done / pr.frame_interval);
  const std::int64_t samples = std::max<std::int64_t>(0, (pr.production_steps - done) / pr.sample_interval);
  c.trajectory_bytes = trajectory_bytes(s.bulk_count, c.frames, samples);
  return c;
}

}  // namespace granflow
