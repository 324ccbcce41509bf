#pragma once
// The parameters of one run (DESIGN.md §1) and the quantities derived from them.
// Reduced units: mean grain diameter D = 1, normal stiffness k_n = 1, mean grain mass m = 1.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace granflow {

// The four diameters of the mixture, in equal numbers (paper, Appendix 1).
inline constexpr double kDiameters[4] = {0.82, 0.94, 1.06, 1.18};
// 2D mass density rho = m / (pi/4 <d^2>), so that the mean grain mass is exactly 1.
double mass_density();

struct Parameters {
  double mu_p = 0.3;               // interparticle friction coefficient
  double inertial_number = 1e-2;   // target I = gdot D sqrt(rho/P)
  double delta = 1.5848931924611134e-4;  // P / k_n = 10^-3.8
  double restitution = 0.1;        // binary restitution coefficient e
  int grains = 3700;               // bulk grains N
  std::uint64_t seed = 1;          // preparation seed
  std::optional<double> pre_strain;    // unset = auto: max(0.2, Delta^-1/2 I)
  double production_strain = 0.3;
  double sample_strain = 5e-4;         // d_eps between observable samples
  std::optional<double> frame_strain;  // unset = auto: min(5e-4, I/10)
  double checkpoint_every_minutes = 10.0;
  double dt_factor = 0.06;             // dt = dt_factor sqrt(m/k_n)
  double wall_mass_ratio = 50.0;       // M / m
  double wall_damping = 1.0;           // eta / sqrt(m k_n)
  double skin = 0.3;                   // Verlet skin, in D
  int threads = 0;                     // 0 = OpenMP's default; not part of the physics
  int compress_trajectory = 0;         // 1 = deflate the trajectory segments; not part of the physics

  // Derived quantities.
  double pressure() const { return delta; }  // P = Delta k_n, force per unit length
  double time_step() const { return dt_factor; }
  double shear_rate() const;                 // target gdot = I sqrt(P/rho) / D
  double resolved_pre_strain() const;
  double resolved_frame_strain() const;
  // The compaction stage's averaging window, in time steps (not rounded): two pressure times
  // D / sqrt(P/rho), at least 200 steps (DESIGN.md §3).
  double compaction_window_steps() const;
};

// The compaction stage ends after at most this many windows (sim/protocol).
inline constexpr int kCompactionMaxWindows = 400;

// The longest run validate() accepts, in time steps: exact in a double, far from int64 overflow
// (and some 30 years of computing at 10^6 steps per second).
inline constexpr double kMaxRunSteps = 1e15;

// Throws InputError naming the first parameter outside its valid range and that range.
void validate(const Parameters& p);

// The valid range of a parameter, by option name (e.g. "mu-p" -> "[0, inf)"), as validate() states it.
std::string valid_range(const std::string& option);

// The resolved parameters as an INI file re-readable as --config (keys are the option names).
// `threads` is left out: it does not change results.
std::string to_ini(const Parameters& p);
// The to_ini keys whose values are integers (the seed unsigned); the others are real numbers, or
// "auto" where unset (trajectory.h5 types its /parameters attributes by them).
inline constexpr const char* kIntegerKeys[] = {"grains", "seed", "compress-trajectory"};

// A hash of the parameters that decide the physics (all of to_ini but kKeysOutsideTheHash), as 16
// hex digits.
std::string parameter_hash(const Parameters& p);
// The to_ini keys parameter_hash leaves out: production-strain, which `sim resume` may extend, and
// two that change no result. (It sets their fields to fixed values: keep the two lists alike.)
inline constexpr const char* kKeysOutsideTheHash[] = {"production-strain", "checkpoint-every-minutes",
                                                      "compress-trajectory"};

// One parameter whose value differs between two INI texts as to_ini writes them.
struct ParameterChange {
  std::string key, before, after;
};
// The keys (in `after`'s order, then those only in `before`) whose values differ; a key missing
// from one side reads as "(none)".
std::vector<ParameterChange> parameter_changes(const std::string& before_ini, const std::string& after_ini);

// A parameter history: the changes `sim resume --allow-parameter-change` accepted, each with the
// step and stage of the checkpoint it was made at, as the text of a JSON array of {"step",
// "stage", "key", "before", "after"}, oldest first; empty for none. The checkpoint and
// trajectory.h5 keep it; sim status and analyze read it.
struct RecordedChange {
  std::int64_t step = 0;
  std::string stage;
  ParameterChange change;
};
// `history` with `changes` appended, made at `step` in `stage`.
std::string with_recorded_changes(const std::string& history, const std::vector<ParameterChange>& changes,
                                  std::int64_t step, const std::string& stage);
// Its changes; InputError for a text that is not such a history.
std::vector<RecordedChange> recorded_changes(const std::string& history);

// Shortest decimal text that reads back to exactly the same double.
std::string exact_decimal(double x);

}  // namespace granflow
