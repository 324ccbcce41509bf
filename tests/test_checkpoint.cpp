// Checkpoints: a round trip restores everything (the continued run is bitwise the uninterrupted
// one), corrupt files are refused with the previous generation used instead, and a checkpoint
// of a future format is refused naming both versions.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <omp.h>

#include <filesystem>
#include <cstring>
#include <fstream>

#include "checkpoint.hpp"
#include "file_support.hpp"
#include "protocol.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;

namespace granflow {
namespace {
using testing::corrupt_byte;
using testing::same_bits;

Parameters tiny() {
  Parameters p;
  p.grains = 120;
  p.delta = 1e-2;
  p.inertial_number = 0.05;
  p.pre_strain = 0.02;
  p.production_strain = 0.03;
  p.seed = 5;
  return p;
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / fmt_dir();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  static std::string fmt_dir() {
    return "granflow-ckpt-" + std::to_string(::getpid()) + "-" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
  }
  fs::path dir_;
};

Checkpoint checkpoint_of(const Simulation& sim) {
  Checkpoint c;
  c.state = sim.state();
  c.store.segment_frames = {3, 4};
  c.store.segment_samples = {1, 2};
  c.run_ini = to_ini(sim.parameters());
  c.parameter_hash = parameter_hash(sim.parameters());
  return c;
}

// Rewrites a checkpoint's format version and reseals it (both checksums), as a granflow of that
// version would have written it.
void set_format_version(const fs::path& file, std::int64_t version) {
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  hid_t root = H5Oopen(f, "/checkpoint", H5P_DEFAULT);
  hid_t attr = H5Aopen(root, "format_version", H5P_DEFAULT);
  H5Awrite(attr, H5T_NATIVE_INT64, &version);
  H5Aclose(attr);
  H5Oclose(root);
  H5Fclose(f);
  reseal_checkpoint(file);
}

std::vector<double> all_values(const ObservableSeries& s) {
  std::vector<double> v(s.strain);
  for (const auto& x : s.values) v.insert(v.end(), x.begin(), x.end());
  v.insert(v.end(), s.velocity_profile.begin(), s.velocity_profile.end());
  return v;
}

TEST_F(CheckpointTest, RoundTripContinuesBitwiseInEveryStage) {
  Simulation reference(tiny());
  reference.run();
  ASSERT_GT(reference.observables().samples(), 5u);
  const std::int64_t end = reference.state().protocol.step;
  // Interrupt at several steps spread over compaction, pre-strain and production.
  for (std::int64_t stop : {std::int64_t{1}, end / 3, end - 40, end - 3}) {
    Simulation first(tiny());
    while (first.state().protocol.step < stop) first.step();
    write_checkpoint(dir_ / "c.h5", checkpoint_of(first));
    const Checkpoint c = read_checkpoint(dir_ / "c.h5");
    EXPECT_EQ(c.store.segment_frames, (std::vector<std::int64_t>{3, 4}));
    EXPECT_EQ(c.parameter_hash, parameter_hash(tiny()));
    omp_set_num_threads(stop % 2 ? 1 : 2);  // resume with another thread count
    Simulation second(tiny(), c.state);
    second.run();
    omp_set_num_threads(2);
    // The samples taken after the interruption equal the reference's last ones.
    const auto& ref = reference.observables();
    const auto& got = second.observables();
    ASSERT_LE(got.samples(), ref.samples());
    const std::size_t offset = ref.samples() - got.samples();
    for (std::size_t k = 0; k < got.samples(); ++k) EXPECT_EQ(got.step[k], ref.step[offset + k]);
    ObservableSeries tail = ref;
    for (auto* v : {&tail.strain, &tail.time}) v->erase(v->begin(), v->begin() + offset);
    for (auto& v : tail.values) v.erase(v.begin(), v.begin() + offset);
    tail.velocity_profile.erase(tail.velocity_profile.begin(),
                                tail.velocity_profile.begin() + offset * static_cast<std::size_t>(ref.profile_bins));
    EXPECT_TRUE(same_bits(all_values(got), all_values(tail))) << "interrupted at step " << stop;
    EXPECT_TRUE(same_bits(second.state().grains.x, reference.state().grains.x)) << "interrupted at step " << stop;
    EXPECT_TRUE(same_bits(second.state().grains.w, reference.state().grains.w));
    EXPECT_TRUE(same_bits(second.state().pairs.xi, reference.state().pairs.xi));
    EXPECT_EQ(second.state().energy.external_work, reference.state().energy.external_work);
  }
}

// The threads' ranges of the particle and pair arrays begin on cache lines only if the arrays do
// (state.hpp), in a fresh run and in one read back from a checkpoint alike.
TEST_F(CheckpointTest, ParticleAndPairArraysBeginOnACacheLine) {
  Simulation fresh(tiny());
  while (fresh.state().protocol.step < 50) fresh.step();
  write_checkpoint(dir_ / "c.h5", checkpoint_of(fresh));
  const Checkpoint c = read_checkpoint(dir_ / "c.h5");
  const Simulation resumed(tiny(), c.state);
  for (const SimState* s : std::initializer_list<const SimState*>{&fresh.state(), &c.state, &resumed.state()}) {
    const Grains& g = s->grains;
    const auto on_a_line = [](const void* p) { return reinterpret_cast<std::uintptr_t>(p) % 64 == 0; };
    for (const auto* v : {&g.x, &g.y, &g.vx, &g.vy, &g.w, &g.fx, &g.fy, &g.torque, &g.radius, &g.mass, &s->pairs.xi,
                          &s->pairs.x_at_build, &s->pairs.y_at_build}) {
      ASSERT_FALSE(v->empty());
      EXPECT_TRUE(on_a_line(v->data()));
    }
    for (const auto* v : {&g.image, &s->pairs.i, &s->pairs.j}) {
      ASSERT_FALSE(v->empty());
      EXPECT_TRUE(on_a_line(v->data()));
    }
  }
}

TEST_F(CheckpointTest, ExtendingProductionEqualsTheLongerRun) {
  Parameters longer = tiny();
  longer.production_strain = 0.06;
  Simulation reference(longer);
  reference.run();
  Simulation shorter(tiny());
  shorter.run();
  ASSERT_TRUE(shorter.finished());
  Simulation extended(longer, shorter.state());
  extended.set_production_strain(0.06);
  EXPECT_FALSE(extended.finished());
  extended.run();
  EXPECT_EQ(extended.state().protocol.step, reference.state().protocol.step);
  EXPECT_TRUE(same_bits(extended.state().grains.vx, reference.state().grains.vx));
  EXPECT_EQ(shorter.observables().samples() + extended.observables().samples(), reference.observables().samples());
}

TEST_F(CheckpointTest, BitFlipsAnywhereAreDetected) {
  Simulation sim(tiny());
  for (int k = 0; k < 50; ++k) sim.step();
  write_checkpoint(dir_ / "c.h5", checkpoint_of(sim));
  const auto size = fs::file_size(dir_ / "c.h5");
  int detected = 0, tried = 0;
  for (std::uintmax_t at = 0; at < size; at += size / 97 + 1) {
    fs::copy_file(dir_ / "c.h5", dir_ / "d.h5", fs::copy_options::overwrite_existing);
    corrupt_byte(dir_ / "d.h5", at);
    ++tried;
    try {
      const Checkpoint c = read_checkpoint(dir_ / "d.h5");
      // Not expected (counted below); if it ever happens, the state must at least be exact.
      EXPECT_EQ(0, std::memcmp(c.state.grains.x.data(), sim.state().grains.x.data(), c.state.grains.x.size() * 8));
    } catch (const CheckpointError& e) {
      ++detected;
      EXPECT_NE(std::string(e.what()).find("d.h5"), std::string::npos);
    }
  }
  EXPECT_EQ(detected, tried);  // the file checksum covers every byte, its own trailer too
}

TEST_F(CheckpointTest, FileChecksumIsVerifiedBeforeHdf5ReadsTheFile) {
  Simulation sim(tiny());
  write_checkpoint(dir_ / "c.h5", checkpoint_of(sim));
  const auto size = fs::file_size(dir_ / "c.h5");
  // Without its trailer the file is a valid HDF5 checkpoint of format 1, which is refused.
  fs::copy_file(dir_ / "c.h5", dir_ / "old.h5");
  fs::resize_file(dir_ / "old.h5", size - 32);
  ASSERT_GT(H5Fis_hdf5((dir_ / "old.h5").c_str()), 0);
  try {
    read_checkpoint(dir_ / "old.h5");
    FAIL() << "expected CheckpointError";
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("old.h5"), std::string::npos) << msg;
    EXPECT_NE(msg.find("no file checksum"), std::string::npos) << msg;
    // (format 2 brought the file checksum: a file without one is damaged or of format 1)
    EXPECT_NE(msg.find("older than checkpoint format version " + std::to_string(kFirstFormatWithTrailer)),
              std::string::npos)
        << msg;
  }
  // A flip in the HDF5 superblock is refused by the checksum, not reported by HDF5.
  fs::copy_file(dir_ / "c.h5", dir_ / "flip.h5");
  corrupt_byte(dir_ / "flip.h5", 10);
  try {
    read_checkpoint(dir_ / "flip.h5");
    FAIL() << "expected CheckpointError";
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("file checksum mismatch"), std::string::npos) << e.what();
  }
  // Bytes appended after the trailer.
  fs::copy_file(dir_ / "c.h5", dir_ / "long.h5");
  std::ofstream(dir_ / "long.h5", std::ios::app | std::ios::binary) << "x";
  EXPECT_THROW(read_checkpoint(dir_ / "long.h5"), CheckpointError);
  // Resealed, it verifies again.
  reseal_checkpoint(dir_ / "long.h5");
  EXPECT_EQ(read_checkpoint(dir_ / "long.h5").state.protocol.step, sim.state().protocol.step);
}

TEST_F(CheckpointTest, CorruptNewestFallsBackToThePreviousWithAWarning) {
  Simulation sim(tiny());
  for (int k = 0; k < 20; ++k) sim.step();
  save_checkpoint(dir_, checkpoint_of(sim));
  const std::int64_t older = sim.state().protocol.step;
  for (int k = 0; k < 20; ++k) sim.step();
  save_checkpoint(dir_, checkpoint_of(sim));
  ASSERT_TRUE(fs::exists(previous_checkpoint_path(dir_)));
  EXPECT_EQ(load_checkpoint(dir_).checkpoint.state.protocol.step, sim.state().protocol.step);
  EXPECT_TRUE(load_checkpoint(dir_).warnings.empty());

  // Truncated newest.
  fs::resize_file(newest_checkpoint_path(dir_), fs::file_size(newest_checkpoint_path(dir_)) / 2);
  LoadedCheckpoint loaded = load_checkpoint(dir_);
  EXPECT_EQ(loaded.checkpoint.state.protocol.step, older);
  ASSERT_EQ(loaded.warnings.size(), 1u);
  EXPECT_NE(loaded.warnings[0].find("checkpoint.h5"), std::string::npos);

  // Both corrupt: a clear error naming both files, and nothing deleted.
  corrupt_byte(previous_checkpoint_path(dir_), fs::file_size(previous_checkpoint_path(dir_)) / 2);
  fs::resize_file(previous_checkpoint_path(dir_), fs::file_size(previous_checkpoint_path(dir_)) - 100);
  try {
    load_checkpoint(dir_);
    FAIL() << "expected CheckpointError";
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("checkpoint.h5"), std::string::npos);
    EXPECT_NE(msg.find("checkpoint.prev.h5"), std::string::npos);
  }
  EXPECT_TRUE(fs::exists(newest_checkpoint_path(dir_)));
  EXPECT_TRUE(fs::exists(previous_checkpoint_path(dir_)));
}

TEST_F(CheckpointTest, FutureFormatVersionIsRefusedNamingBothVersions) {
  Simulation sim(tiny());
  write_checkpoint(dir_ / "c.h5", checkpoint_of(sim));
  set_format_version(dir_ / "c.h5", kCheckpointFormat + 1);  // as a future granflow would have written it
  try {
    read_checkpoint(dir_ / "c.h5");
    FAIL() << "expected CheckpointError";
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("version " + std::to_string(kCheckpointFormat + 1)), std::string::npos) << msg;
    EXPECT_NE(msg.find("version " + std::to_string(kCheckpointFormat)), std::string::npos) << msg;
  }
}

// The parameter history (format 3) round-trips; a version-2 checkpoint, which has none, is still
// read, with an empty one, so that runs checkpointed before it can be resumed.
TEST_F(CheckpointTest, ParameterHistoryRoundTripsAndVersion2IsReadWithoutIt) {
  Simulation sim(tiny());
  Checkpoint c = checkpoint_of(sim);
  c.parameter_history = R"([{"after":"0.5","before":"0.3","key":"mu-p","stage":"production","step":42}])";
  write_checkpoint(dir_ / "c.h5", c);
  EXPECT_EQ(read_checkpoint(dir_ / "c.h5").parameter_history, c.parameter_history);
  // As granflow of format 2 wrote it: no history, version 2.
  {
    hid_t f = H5Fopen((dir_ / "c.h5").c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(H5Ldelete(f, "/checkpoint/parameter_history", H5P_DEFAULT), 0);
    H5Fclose(f);
  }
  set_format_version(dir_ / "c.h5", 2);
  const Checkpoint back = read_checkpoint(dir_ / "c.h5");
  EXPECT_EQ(back.parameter_history, "");
  EXPECT_TRUE(same_bits(back.state.grains.x, c.state.grains.x));
  EXPECT_EQ(back.run_ini, c.run_ini);
  // A version-3 file without its history is damaged, not old: refused.
  set_format_version(dir_ / "c.h5", 3);
  EXPECT_THROW(read_checkpoint(dir_ / "c.h5"), CheckpointError);
}

TEST_F(CheckpointTest, PairListOutOfOrderOrRepeatedIsRefused) {
  // The force loop relies on the list rebuild_pairs makes: sorted by (i, j), each pair once.
  Simulation sim(tiny());
  ASSERT_GT(sim.state().pairs.size(), 2u);
  const auto refused = [&](const std::string& name, auto&& spoil) {
    Checkpoint c = checkpoint_of(sim);
    spoil(c.state.pairs);
    write_checkpoint(dir_ / name, c);  // checksummed: only the check of the list can refuse it
    try {
      read_checkpoint(dir_ / name);
      ADD_FAILURE() << name << ": expected CheckpointError";
    } catch (const CheckpointError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("out of order or repeated"), std::string::npos) << msg;
      EXPECT_NE(msg.find(name), std::string::npos) << msg;
    }
  };
  refused("swapped.h5", [](PairList& l) {
    const std::size_t last = l.size() - 1;
    std::swap(l.i[0], l.i[last]);
    std::swap(l.j[0], l.j[last]);
    std::swap(l.xi[0], l.xi[last]);
  });
  refused("repeated.h5", [](PairList& l) {
    l.i[1] = l.i[0];
    l.j[1] = l.j[0];
  });
  write_checkpoint(dir_ / "intact.h5", checkpoint_of(sim));
  EXPECT_EQ(read_checkpoint(dir_ / "intact.h5").state.pairs.i, sim.state().pairs.i);
}

TEST_F(CheckpointTest, KillBetweenRenamesKeepsTheNewCheckpoint) {
  Simulation sim(tiny());
  save_checkpoint(dir_, checkpoint_of(sim));
  for (int k = 0; k < 10; ++k) sim.step();
  // Simulate a kill after the new generation was written and the newest moved away.
  write_checkpoint(dir_ / "checkpoint.new.h5", checkpoint_of(sim));
  fs::rename(newest_checkpoint_path(dir_), previous_checkpoint_path(dir_));
  const LoadedCheckpoint loaded = load_checkpoint(dir_);
  EXPECT_EQ(loaded.checkpoint.state.protocol.step, sim.state().protocol.step);
  EXPECT_TRUE(loaded.warnings.empty()) << loaded.warnings.front();  // (the normal end of such a kill)
}

// Two kills: one between save_checkpoint's renames (checkpoint.prev.h5 and a complete
// checkpoint.new.h5, no checkpoint.h5), then one while the resumed run writes its next
// checkpoint. The resume renames checkpoint.new.h5 into place first, so the second kill cannot
// destroy the only copy of that state: the run goes on from it, with no warning (before, the next
// save wrote over checkpoint.new.h5 and the load went back to the older generation).
TEST_F(CheckpointTest, AResumeCompletesAnInterruptedSaveBeforeItsNextOne) {
  Simulation sim(tiny());
  save_checkpoint(dir_, checkpoint_of(sim));
  for (int k = 0; k < 10; ++k) sim.step();
  const std::int64_t newer = sim.state().protocol.step;
  write_checkpoint(dir_ / "checkpoint.new.h5", checkpoint_of(sim));
  fs::rename(newest_checkpoint_path(dir_), previous_checkpoint_path(dir_));
  LoadedCheckpoint loaded = load_checkpoint(dir_);
  ASSERT_EQ(loaded.file, dir_ / "checkpoint.new.h5");
  complete_interrupted_save(dir_, loaded);
  EXPECT_EQ(loaded.file, newest_checkpoint_path(dir_));
  EXPECT_FALSE(fs::exists(dir_ / "checkpoint.new.h5"));
  for (int k = 0; k < 10; ++k) sim.step();
  write_checkpoint(dir_ / "checkpoint.new.h5", checkpoint_of(sim));  // the next save, killed while it writes
  fs::resize_file(dir_ / "checkpoint.new.h5", fs::file_size(dir_ / "checkpoint.new.h5") / 3);
  loaded = load_checkpoint(dir_);
  EXPECT_EQ(loaded.checkpoint.state.protocol.step, newer);
  EXPECT_TRUE(loaded.warnings.empty()) << loaded.warnings.front();
  complete_interrupted_save(dir_, loaded);  // (loaded from checkpoint.h5: nothing to do)
  EXPECT_EQ(loaded.file, newest_checkpoint_path(dir_));
}

// A kill while the first checkpoint is written leaves only an incomplete checkpoint.new.h5: no
// checkpoint yet (a resume starts the run again), where a complete one alone is one.
TEST_F(CheckpointTest, AnIncompleteFirstCheckpointIsNoCheckpoint) {
  Simulation sim(tiny());
  EXPECT_FALSE(any_checkpoint(dir_));
  write_checkpoint(dir_ / "checkpoint.new.h5", checkpoint_of(sim));
  EXPECT_TRUE(any_checkpoint(dir_));
  fs::resize_file(dir_ / "checkpoint.new.h5", fs::file_size(dir_ / "checkpoint.new.h5") / 2);
  EXPECT_FALSE(any_checkpoint(dir_));
  save_checkpoint(dir_, checkpoint_of(sim));
  fs::resize_file(newest_checkpoint_path(dir_), 100);  // (a damaged newest is still one)
  EXPECT_TRUE(any_checkpoint(dir_));
}

// A kill while checkpoint.new.h5 is written leaves it incomplete beside both generations: the
// newest is used, with no warning. Without checkpoint.h5 (deleted, or not copied) the older
// generation is used with one, naming the missing file and the step it goes back to.
TEST_F(CheckpointTest, AMissingNewestIsWarnedOfAndAnIncompleteNewOneIsNot) {
  Simulation sim(tiny());
  save_checkpoint(dir_, checkpoint_of(sim));
  const std::int64_t older = sim.state().protocol.step;
  for (int k = 0; k < 10; ++k) sim.step();
  save_checkpoint(dir_, checkpoint_of(sim));
  write_checkpoint(dir_ / "checkpoint.new.h5", checkpoint_of(sim));
  fs::resize_file(dir_ / "checkpoint.new.h5", fs::file_size(dir_ / "checkpoint.new.h5") / 2);
  LoadedCheckpoint loaded = load_checkpoint(dir_);
  EXPECT_EQ(loaded.file, newest_checkpoint_path(dir_));
  EXPECT_TRUE(loaded.warnings.empty()) << loaded.warnings.front();
  fs::remove(dir_ / "checkpoint.new.h5");
  fs::remove(newest_checkpoint_path(dir_));
  loaded = load_checkpoint(dir_);
  EXPECT_EQ(loaded.file, previous_checkpoint_path(dir_));
  EXPECT_EQ(loaded.checkpoint.state.protocol.step, older);
  ASSERT_EQ(loaded.warnings.size(), 1u);
  EXPECT_NE(loaded.warnings[0].find("checkpoint.h5' is missing"), std::string::npos) << loaded.warnings[0];
  EXPECT_NE(loaded.warnings[0].find("at step " + std::to_string(older)), std::string::npos) << loaded.warnings[0];
  // A truncated newest is named as such, with the format version that brought the file checksum.
  save_checkpoint(dir_, checkpoint_of(sim));
  fs::resize_file(newest_checkpoint_path(dir_), 1000);
  loaded = load_checkpoint(dir_);
  ASSERT_EQ(loaded.warnings.size(), 1u);
  EXPECT_NE(loaded.warnings[0].find("older than checkpoint format version 2"), std::string::npos) << loaded.warnings[0];
}

}  // namespace
}  // namespace granflow
