#include "bench.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <stdexcept>

#include "neighbor_list.hpp"
#include "openmp_team.hpp"
#include "pair_kernel.hpp"
#include "protocol.hpp"
#include "run_store.hpp"
#include "thread_round_trip.hpp"

namespace granflow {

namespace fs = std::filesystem;

SimState tile_state(const SimState& s, int copies) {
  if (copies <= 1) return s;
  SimState t = s;
  const std::size_t nb = static_cast<std::size_t>(s.bulk_count), nw = static_cast<std::size_t>(s.wall_count);
  t.bulk_count = s.bulk_count * copies;
  t.wall_count = s.wall_count * copies;
  t.lx = s.lx * copies;
  const std::size_t n = nb * copies + 2 * nw * copies;
  t.grains.resize(n);
  auto copy_particle = [&](std::size_t from, std::size_t to, int c) {
    const Grains& g = s.grains;
    Grains& h = t.grains;
    h.x[to] = g.x[from] + c * s.lx;
    h.y[to] = g.y[from];
    h.vx[to] = g.vx[from], h.vy[to] = g.vy[from], h.w[to] = g.w[from];
    h.fx[to] = g.fx[from], h.fy[to] = g.fy[from], h.torque[to] = g.torque[from];
    h.radius[to] = g.radius[from], h.mass[to] = g.mass[from] * (from >= nb ? copies : 1);
    h.image[to] = 0;
  };
  for (int c = 0; c < copies; ++c)
    for (std::size_t k = 0; k < nb; ++k) copy_particle(k, c * nb + k, c);
  t.wall_dx.assign(2 * nw * copies, 0.0);
  t.wall_dy.assign(2 * nw * copies, 0.0);
  for (int w = 0; w < 2; ++w)
    for (int c = 0; c < copies; ++c)
      for (std::size_t q = 0; q < nw; ++q) {
        const std::size_t to = w * nw * copies + c * nw + q;
        copy_particle(nb + w * nw + q, nb * copies + to, c);
        t.wall_dx[to] = s.wall_dx[w * nw + q] + c * s.lx;
        t.wall_dy[to] = s.wall_dy[w * nw + q];
      }
  for (Wall& wall : t.walls) {
    wall.mass *= copies;
    wall.damping *= copies;
    wall.force_ext_y *= copies;
    wall.force_x *= copies;
    wall.force_y *= copies;
    wall.damping_force_y *= copies;
  }
  t.pairs = PairList{};
  return t;
}

namespace {
// `copies` copies of the prepared state as one simulation (tile_state), their seams let settle.
std::unique_ptr<Simulation> tiled_simulation(const Parameters& p, const SimState& prepared, int copies) {
  Parameters tiled = p;
  tiled.grains = p.grains * copies;
  SimState start = tile_state(prepared, copies);
  if (copies > 1) rebuild_pairs(start.grains, start.bulk_count, start.lx, p.skin, start.pairs);
  auto sim = std::make_unique<Simulation>(tiled, std::move(start));
  for (std::int64_t k = 0; k < 200 && copies > 1; ++k) sim->step();
  return sim;
}

double seconds_of_steps(Simulation& sim, std::int64_t steps) {
  const auto t0 = std::chrono::steady_clock::now();
  // As `sim run` steps (Simulation::run: the plain steps in one parallel region).
  if (steps > 0) sim.run({}, steps);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double ns_per_particle_step(const Simulation& sim, std::int64_t steps, double seconds) {
  return seconds * 1e9 / (static_cast<double>(steps) * static_cast<double>(sim.state().particle_count()));
}

// BenchOptions::alternate_tiles: every size built first, then the rounds (odd ones backwards, so
// that no size always follows the same one).
std::vector<SizeRounds> alternate_sizes(const BenchOptions& o, const Parameters& p, const SimState& prepared) {
  if (o.rounds < 1) throw std::invalid_argument("run_bench: an alternation needs at least one round");
  const int most = *std::max_element(o.alternate_tiles.begin(), o.alternate_tiles.end());
  if (*std::min_element(o.alternate_tiles.begin(), o.alternate_tiles.end()) < 1)
    throw std::invalid_argument("run_bench: a size needs at least one copy");
  std::vector<std::unique_ptr<Simulation>> sims;
  std::vector<SizeRounds> sizes;
  for (int copies : o.alternate_tiles) {
    sims.push_back(tiled_simulation(p, prepared, copies));
    SizeRounds s;
    s.tiles = copies;
    s.particles = static_cast<std::int64_t>(sims.back()->state().particle_count());
    s.steps = (o.steps * most + copies - 1) / copies;  // the same particle-steps as the largest
    sizes.push_back(s);
  }
  for (int round = 0; round < o.rounds; ++round)
    for (std::size_t q = 0; q < sizes.size(); ++q) {
      const std::size_t k = round % 2 == 0 ? q : sizes.size() - 1 - q;
      Simulation& sim = *sims[k];
      sizes[k].ns_per_particle_step.push_back(
          ns_per_particle_step(sim, sizes[k].steps, seconds_of_steps(sim, sizes[k].steps)));
    }
  for (std::size_t k = 0; k < sizes.size(); ++k)
    sizes[k].bytes_per_particle =
        static_cast<double>(sims[k]->memory_bytes()) / static_cast<double>(sizes[k].particles);
  return sizes;
}
}  // namespace

BenchResult run_bench(const BenchOptions& o) {
  // Before the preparation: a build without OpenMP cannot give a team of more than one.
  const auto ask_for_threads = [](int threads) {
    if (!set_team_size(threads))
      throw std::invalid_argument(
          fmt::format("{} threads asked: this build runs on {} (no OpenMP)", threads, team_size()));
  };
  if (o.phase_times && (!o.alternate_threads.empty() || !o.alternate_tiles.empty() || !o.storage_dir.empty()))
    throw std::invalid_argument("run_bench: phase_times times the plain bench, not the alternations or the output");
  const int asked_before = team_size();
  for (int threads : o.alternate_threads) ask_for_threads(threads);
  set_team_size(asked_before);
  if (o.threads > 0) ask_for_threads(o.threads);
  Parameters p;
  p.mu_p = 0.3;
  p.inertial_number = 1e-2;
  p.delta = o.delta;
  p.grains = o.grains;
  p.seed = o.seed;
  p.pre_strain = o.prepare_strain;
  p.production_strain = 1e6;  // never finishes while timing
  p.compress_trajectory = o.compress_trajectory ? 1 : 0;
  validate(p);
  Simulation prepared(p);
  prepared.run([&] { return prepared.state().protocol.stage == Stage::kProduction; });
  BenchResult r;
  r.pair_kernel = pair_kernel_name(best_pair_kernel());
  if (!o.alternate_tiles.empty()) {
    r.sizes = alternate_sizes(o, p, prepared.state());
    r.threads = team_size();
    return r;
  }
  const std::unique_ptr<Simulation> simulation = tiled_simulation(p, prepared.state(), o.tile);
  Simulation& sim = *simulation;
  const Parameters& tiled = sim.parameters();
  auto timed = [&](auto&& after) {  // --steps steps, then after(), timed together
    const double stepping = seconds_of_steps(sim, o.steps);
    const auto t0 = std::chrono::steady_clock::now();
    after();
    return stepping + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  if (!o.storage_dir.empty()) {
    // The production stage's output as `sim run` writes it, against none, in alternate rounds.
    const fs::path dir = o.storage_dir;
    fs::create_directories(dir / kSegmentDir);
    fs::create_directories(dir / "checkpoints");
    RunStore store(dir, tiled, StoreCounters{}, -1);
    store.prepare_staging(sim.state());  // as `sim run` does at the checkpoint before production
    std::int64_t frames = 0;
    for (int round = 0; round < o.rounds; ++round) {
      StorageRound sr;
      const auto without = [&] { sr.seconds_without = timed([] {}); };  // (no callbacks: `with` clears its own)
      const auto with = [&] {
        frames = 0;
        double in_store = 0;
        auto store_call = [&](auto&& call) {
          const auto t0 = std::chrono::steady_clock::now();
          call();
          in_store += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        };
        sim.on_frame = [&](const SimState& s) {
          store_call([&] { store.frame(s); });
          ++frames;
        };
        sim.on_sample = [&](const ObservableSeries& series) { store_call([&] { store.sample(sim.state(), series); }); };
        double before_checkpoint = 0;
        sr.seconds_with = timed([&] {
          before_checkpoint = in_store;
          store_call([&] { store.checkpoint(sim.state()); });
        });
        sr.seconds_in_storage = in_store;
        sr.seconds_in_checkpoint = in_store - before_checkpoint;
        sim.on_frame = nullptr;  // (they refer to this call's locals, and to the store)
        sim.on_sample = nullptr;
      };
      if (round % 2 == 0) {
        without();
        with();
      } else {
        with();
        without();
      }
      r.storage_rounds.push_back(sr);
    }
    r.frames_per_round = frames;
    std::uintmax_t bytes = 0;
    for (const fs::directory_entry& e : fs::recursive_directory_iterator(dir / kSegmentDir))
      if (e.is_regular_file()) bytes += e.file_size();
    r.segment_bytes_per_round = static_cast<double>(bytes) / o.rounds;
  }
  if (o.alternate_threads.empty()) {
    if (o.phase_times) sim.phase_times().enable(team_size());
    r.seconds = timed([] {});
    r.ns_per_particle_step = ns_per_particle_step(sim, o.steps, r.seconds);
    if (o.phase_times) {
      const PhaseTimes& times = sim.phase_times();
      sim.phase_times().disable();
      r.steps = o.steps;
      r.region_steps = times.threads() > 0 ? times.steps(0) : 0;  // (every thread counts the same steps)
      for (int t = 0; t < times.threads() && r.region_steps > 0; ++t) {
        std::array<double, kStepPhases> per_step{};
        for (int p = 0; p < kStepPhases; ++p)
          per_step[static_cast<std::size_t>(p)] =
              times.seconds(t, static_cast<StepPhase>(p)) / static_cast<double>(times.steps(t));
        r.phase_seconds_per_step.push_back(per_step);
      }
    }
  } else {
    if (o.rounds < 1) throw std::invalid_argument("run_bench: an alternation needs at least one round");
    const int saved = team_size();
    for (int threads : o.alternate_threads) r.alternation.push_back(ThreadRounds{threads, {}});
    // Odd rounds run the counts backwards, so that no count always follows the same one (a
    // change of count resets the threads' shares, thread_balance.hpp).
    for (int round = 0; round < o.rounds; ++round) {
      r.round_trip_ns.push_back(thread_round_trip_ns());
      for (std::size_t k = 0; k < r.alternation.size(); ++k) {
        ThreadRounds& t = r.alternation[round % 2 == 0 ? k : r.alternation.size() - 1 - k];
        set_team_size(t.threads);
        t.ns_per_particle_step.push_back(ns_per_particle_step(sim, o.steps, timed([] {})));
      }
    }
    set_team_size(saved);
  }
  r.threads = team_size();
  r.particles = static_cast<std::int64_t>(sim.state().particle_count());
  r.bytes_per_particle = static_cast<double>(sim.memory_bytes()) / static_cast<double>(r.particles);
  return r;
}

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}
double least(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }
}  // namespace

std::string alternation_report(const BenchResult& r) {
  for (const ThreadRounds& t : r.alternation)
    if (t.ns_per_particle_step.size() != r.alternation.front().ns_per_particle_step.size() ||
        t.ns_per_particle_step.empty())
      throw std::invalid_argument("alternation_report: every thread count needs the same, non-zero number of rounds");
  std::string out;
  if (r.alternation.empty()) return out;
  for (const ThreadRounds& t : r.alternation)
    out += fmt::format("threads={} ns_per_particle_step_min={:.2f} ns_per_particle_step_median={:.2f} rounds={:.2f}\n",
                       t.threads, least(t.ns_per_particle_step),
                       median(t.ns_per_particle_step), fmt::join(t.ns_per_particle_step, ","));
  const ThreadRounds& first = r.alternation.front();
  for (std::size_t k = 1; k < r.alternation.size(); ++k) {
    const ThreadRounds& t = r.alternation[k];
    std::vector<double> ratios;
    for (std::size_t q = 0; q < t.ns_per_particle_step.size(); ++q)
      ratios.push_back(first.ns_per_particle_step[q] / t.ns_per_particle_step[q]);
    const double of_minima = least(first.ns_per_particle_step) / least(t.ns_per_particle_step);
    out += fmt::format("speedup threads={}->{} of_minima={:.2f} median_of_rounds={:.2f}\n", first.threads, t.threads,
                       of_minima, median(ratios));
  }
  if (!r.round_trip_ns.empty()) {
    std::vector<double> measured;  // (a round whose region got one thread has none: NaN)
    for (double ns : r.round_trip_ns)
      if (std::isfinite(ns)) measured.push_back(ns);
    out += fmt::format("thread_round_trip_ns_median={:.1f} rounds={:.1f}\n",
                       measured.empty() ? std::numeric_limits<double>::quiet_NaN() : median(measured),
                       fmt::join(r.round_trip_ns, ","));
  }
  return out;
}

std::string size_report(const BenchResult& r) {
  if (r.sizes.empty()) throw std::invalid_argument("size_report: no sizes");
  for (const SizeRounds& s : r.sizes)
    if (s.ns_per_particle_step.size() != r.sizes.front().ns_per_particle_step.size() || s.ns_per_particle_step.empty())
      throw std::invalid_argument("size_report: every size needs the same, non-zero number of rounds");
  std::string out;
  std::vector<double> minima;
  for (const SizeRounds& s : r.sizes) {
    minima.push_back(least(s.ns_per_particle_step));
    out += fmt::format(
        "tiles={} particles={} steps={} bytes_per_particle={:.0f} ns_per_particle_step_min={:.2f} "
        "ns_per_particle_step_median={:.2f} rounds={:.2f}\n",
        s.tiles, s.particles, s.steps, s.bytes_per_particle, minima.back(), median(s.ns_per_particle_step),
        fmt::join(s.ns_per_particle_step, ","));
  }
  std::vector<double> spreads;  // per round: its slowest size over its fastest
  for (std::size_t q = 0; q < r.sizes.front().ns_per_particle_step.size(); ++q) {
    std::vector<double> round;
    for (const SizeRounds& s : r.sizes) round.push_back(s.ns_per_particle_step[q]);
    spreads.push_back(*std::max_element(round.begin(), round.end()) / least(round));
  }
  const auto slowest = std::max_element(minima.begin(), minima.end()), fastest = std::min_element(minima.begin(), minima.end());
  out += fmt::format("cost_in_n spread_of_minima={:.2f} (tiles={} over tiles={}) spread_median_of_rounds={:.2f} "
                     "rounds_spread={:.2f}\n",
                     *slowest / *fastest, r.sizes[slowest - minima.begin()].tiles, r.sizes[fastest - minima.begin()].tiles,
                     median(spreads), fmt::join(spreads, ","));
  return out;
}

std::string phase_report(const BenchResult& r) {
  if (r.steps < 1) throw std::invalid_argument("phase_report: no timed steps");
  std::string out = fmt::format("phase_times region_steps={} of steps={} us_per_step={:.2f} (all timed steps, the timer on)\n",
                                r.region_steps, r.steps, 1e6 * r.seconds / static_cast<double>(r.steps));
  if (r.phase_seconds_per_step.empty() || r.region_steps == 0)
    return out + "phase_times none: no timed step ran in a parallel region (one thread steps without one)\n";
  for (std::size_t t = 0; t < r.phase_seconds_per_step.size(); ++t) {
    out += fmt::format("phase_times thread={}", t);
    double sum = 0;
    for (int p = 0; p < kStepPhases; ++p) {
      const double us = 1e6 * r.phase_seconds_per_step[t][static_cast<std::size_t>(p)];
      out += fmt::format(" {}={:.2f}", step_phase_name(static_cast<StepPhase>(p)), us);
      sum += us;
    }
    out += fmt::format(" sum={:.2f} (us per region step)\n", sum);
  }
  return out;
}

std::string storage_report(const BenchResult& r) {
  if (r.storage_rounds.empty()) throw std::invalid_argument("storage_report: no rounds");
  std::vector<double> without, with, in_storage, in_checkpoint, overhead, blocking;
  for (const StorageRound& sr : r.storage_rounds) {
    without.push_back(sr.seconds_without);
    with.push_back(sr.seconds_with);
    in_storage.push_back(sr.seconds_in_storage);
    in_checkpoint.push_back(sr.seconds_in_checkpoint);
    overhead.push_back(sr.overhead_percent());
    blocking.push_back(sr.blocking_percent());
  }
  return fmt::format(
             "storage_overhead_percent={:.2f} seconds_without={:.3f} seconds_with={:.3f} storage_blocking_percent={:.2f} "
             "seconds_in_storage={:.3f} seconds_in_checkpoint={:.3f} frames_per_round={} segment_bytes_per_round={:.0f} "
             "rounds={}\n",
             100.0 * (least(with) - least(without)) / least(without), least(without), least(with),
             100.0 * least(in_storage) / least(without), least(in_storage), least(in_checkpoint), r.frames_per_round,
             r.segment_bytes_per_round, r.storage_rounds.size()) +
         fmt::format("paired_overhead_percent_median={:.2f} paired_blocking_percent_median={:.2f}\n", median(overhead),
                     median(blocking)) +
         fmt::format("rounds_overhead_percent={:.2f} rounds_blocking_percent={:.2f} rounds_seconds_without={:.3f} "
                     "rounds_seconds_with={:.3f}\n",
                     fmt::join(overhead, ","), fmt::join(blocking, ","), fmt::join(without, ","), fmt::join(with, ","));
}

}  // namespace granflow
