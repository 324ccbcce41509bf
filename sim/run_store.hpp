#pragma once
// A run directory's trajectory store and checkpoints, kept in step (docs/STORAGE.md): frames and
// samples go into the open segment; a checkpoint seals it, writes the checkpoint that counts it
// and rewrites trajectory.h5. Used by `sim run`/`sim resume` and by `sim bench --storage`.
#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "checkpoint.hpp"
#include "error.hpp"
#include "h5.hpp"
#include "parameters.hpp"
#include "observables.hpp"
#include "state.hpp"
#include "trajectory_store.hpp"
#include "granflow/version.hpp"

namespace granflow {

inline std::string creator_version() { return fmt::format("{} ({})", kVersion, kGitCommit); }

// The run directory's trajectory store and checkpoints, kept in step: a segment is sealed, then
// the checkpoint that counts it is written, then trajectory.h5 is rewritten to map it.
class RunStore {
 public:
  RunStore(std::filesystem::path dir, const Parameters& p, StoreCounters counters, std::int64_t checkpoint_step)
      : dir_(std::move(dir)), params_(p), counters_(std::move(counters)), checkpoint_step_(checkpoint_step) {}

  void frame(const SimState& s) {
    open_segment(s);
    Frame f;
    f.step = s.protocol.step;
    f.time = static_cast<double>(s.protocol.step) * params_.time_step();
    f.strain = s.protocol.shear_rate * params_.time_step() * static_cast<double>(s.protocol.step - s.protocol.shear_start_step);
    const Grains& g = s.grains;
    f.x = g.x.data(), f.y = g.y.data(), f.vx = g.vx.data(), f.vy = g.vy.data(), f.w = g.w.data();
    f.image = g.image.data();
    for (int w = 0; w < 2; ++w) {
      f.wall_position[w][0] = s.walls[w].x_shift;
      f.wall_position[w][1] = s.walls[w].y;
      f.wall_velocity[w][0] = s.walls[w].vx;
      f.wall_velocity[w][1] = s.walls[w].vy;
    }
    writer_->append_frame(f);
  }

  void sample(const SimState& s, const ObservableSeries& series) {
    open_segment(s);
    writer_->append_samples(series, series.samples() - 1);
  }

  // Seals the open segment, writes a checkpoint that counts it, rewrites trajectory.h5.
  void checkpoint(const SimState& s) {
    if (writer_) {
      writer_->seal();
      counters_.segment_frames.push_back(writer_->frames());
      counters_.segment_samples.push_back(writer_->samples());
      writer_.reset();
      if (staging_) {
        const std::string path = staging_->whole_page_writes();
        if (!path.empty() && path != logged_write_path_) write_path_note_ = logged_write_path_ = path;
      }
    }
    Checkpoint c;
    c.state = s;
    c.store = counters_;
    c.run_ini = to_ini(params_);
    c.parameter_hash = parameter_hash(params_);
    c.parameter_history = parameter_history_;
    save_checkpoint(dir_ / "checkpoints", c);
    checkpoint_step_ = s.protocol.step;
    write_index(s);
    // The stage-end checkpoint after compaction knows the production's frames: the staging
    // memory is faulted in during the pre-strain, not while the first frames are staged.
    if (s.protocol.stage == Stage::kPreStrain || s.protocol.stage == Stage::kProduction) prepare_staging(s);
  }
  // Makes (or remakes, for another schema) the segments' staging memory; a background thread
  // faults its pages in.
  void prepare_staging(const SimState& s) {
    if (writer_) return;  // the open segment stages into the current memory until it is sealed
    const StoreSchema schema = schema_of(s);
    if (!staging_ || !(staging_->schema() == schema)) staging_ = std::make_unique<StagingMemory>(schema);
  }
  // How the frames' whole-page pieces went to disk, once after the first segment sealed that
  // wrote some, and again whenever that changes (for the run's log); empty otherwise.
  std::string take_write_path_note() { return std::exchange(write_path_note_, std::string()); }
  // The step of the newest checkpoint this process wrote or resumed from (-1: none yet).
  std::int64_t checkpoint_step() const { return checkpoint_step_; }

  void write_index(const SimState& s) {
    TrajectoryHeader h = header(s);
    std::vector<SegmentExtent> sealed;
    for (std::size_t k = 0; k < counters_.segment_frames.size(); ++k)
      sealed.push_back({counters_.segment_frames[k], counters_.segment_samples[k]});
    write_trajectory_index(dir_, h, sealed);
  }

  // Removes segments the checkpoint does not count (written after it, perhaps half-written).
  std::vector<std::string> discard_unsealed() {
    std::vector<std::string> removed;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir_ / kSegmentDir, ec)) {
      const std::string name = entry.path().filename().string();
      std::int64_t index = -1;
      if (std::sscanf(name.c_str(), "segment-%ld.h5", &index) == 1 && index >= counters_.next_segment()) {
        std::filesystem::remove(entry.path(), ec);
        removed.push_back(name);
      }
    }
    // Temporary files of writes a kill interrupted (the renamed results are what counts).
    for (const std::filesystem::path& d : {dir_, dir_ / "checkpoints", dir_ / kSegmentDir})
      for (const auto& entry : std::filesystem::directory_iterator(d, ec))
        if (entry.path().filename().string().find(".tmp.") != std::string::npos) std::filesystem::remove(entry.path(), ec);
    return removed;
  }

  // Throws InputError unless every segment the checkpoint counts is there with its rows.
  void verify_sealed() const {
    for (std::size_t k = 0; k < counters_.segment_frames.size(); ++k) {
      const std::filesystem::path file = dir_ / segment_name(static_cast<std::int64_t>(k));
      try {
        check_segment_extent(file, counters_.segment_frames[k], counters_.segment_samples[k]);
      } catch (const std::exception& e) {
        throw InputError(fmt::format("sealed segment '{}' is missing or damaged ({}): the run cannot be continued "
                                     "without it (nothing was changed)",
                                     file.string(), e.what()));
      }
    }
  }

  std::int64_t sealed_frames() const {
    std::int64_t n = 0;
    for (auto f : counters_.segment_frames) n += f;
    return n;
  }
  std::int64_t sealed_samples() const {
    std::int64_t n = 0;
    for (auto f : counters_.segment_samples) n += f;
    return n;
  }
  void set_parameters(const Parameters& p) { params_ = p; }
  // Checkpoint::parameter_history: carried from checkpoint to checkpoint, and into trajectory.h5.
  const std::string& parameter_history() const { return parameter_history_; }
  void set_parameter_history(std::string history) { parameter_history_ = std::move(history); }

 private:
  void open_segment(const SimState& s) {
    if (writer_) return;
    prepare_staging(s);
    writer_ = std::make_unique<SegmentWriter>(dir_ / segment_name(counters_.next_segment()), staging_->schema(),
                                              staging_.get());
  }
  StoreSchema schema_of(const SimState& s) const {
    StoreSchema schema;
    schema.grains = s.bulk_count;
    schema.profile_bins = s.protocol.profile_bins;
    const std::int64_t frames = s.protocol.frame_interval > 0 ? s.protocol.production_steps / s.protocol.frame_interval : 1;
    schema.frame_chunk = frame_chunk_for(frames, s.bulk_count);
    schema.compress = params_.compress_trajectory != 0;
    return schema;
  }
  TrajectoryHeader header(const SimState& s) const {
    TrajectoryHeader h;
    h.run_ini = to_ini(params_);
    h.parameter_hash = parameter_hash(params_);
    h.parameter_history = parameter_history_;
    h.creator_version = creator_version();
    h.lx = s.lx;
    h.ly_compacted = s.protocol.ly_compacted;
    h.time_step = params_.time_step();
    if (const Protocol& pr = s.protocol; pr.shear_start_step >= 0) {
      const double per_step = pr.shear_rate * h.time_step;
      h.pre_strain = static_cast<double>(pr.pre_strain_steps) * per_step;
      h.sample_strain = static_cast<double>(pr.sample_interval) * per_step;
      h.frame_strain = static_cast<double>(pr.frame_interval) * per_step;
      h.production_strain = static_cast<double>(pr.production_steps) * per_step;
    }
    for (std::int32_t k = 0; k < s.bulk_count; ++k) {
      h.diameters.push_back(2 * s.grains.radius[k]);
      h.masses.push_back(s.grains.mass[k]);
    }
    for (std::size_t k = s.bulk_count; k < s.particle_count(); ++k) h.wall_diameters.push_back(2 * s.grains.radius[k]);
    for (std::size_t k = 0; k < s.wall_dx.size(); ++k) {
      h.wall_offsets.push_back(s.wall_dx[k]);
      h.wall_offsets.push_back(s.wall_dy[k]);
    }
    h.schema = schema_of(s);
    return h;
  }

  std::filesystem::path dir_;
  Parameters params_;
  StoreCounters counters_;
  std::string parameter_history_;
  std::int64_t checkpoint_step_;
  std::unique_ptr<StagingMemory> staging_;  // before writer_: outlives it
  std::string logged_write_path_, write_path_note_;  // (the log's, not restart state)
  std::unique_ptr<SegmentWriter> writer_;
};


}  // namespace granflow
