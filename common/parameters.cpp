#include "parameters.hpp"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <numbers>
#include <sstream>

#include "error.hpp"
#include "parameter_options.hpp"

namespace granflow {

double mass_density() {
  double mean_d2 = 0;
  for (double d : kDiameters) mean_d2 += d * d / 4.0;
  return 1.0 / (std::numbers::pi / 4.0 * mean_d2);
}

double Parameters::shear_rate() const { return inertial_number * std::sqrt(pressure() / mass_density()); }

double Parameters::resolved_pre_strain() const {
  return pre_strain ? *pre_strain : std::max(0.2, inertial_number / std::sqrt(delta));
}

double Parameters::resolved_frame_strain() const {
  // (auto: at least one time step, as at large I and Delta, where min(5e-4, I/10) is less)
  return frame_strain ? *frame_strain : std::max(std::min(5e-4, inertial_number / 10.0), shear_rate() * time_step());
}

double Parameters::compaction_window_steps() const {
  const double t_pressure = 1.0 / std::sqrt(pressure() / mass_density());  // D / sqrt(P/rho)
  return std::max(200.0, 2.0 * t_pressure / time_step());
}

std::string valid_range(const std::string& option) {
  static const std::pair<const char*, const char*> ranges[] = {
      {"mu-p", "[0, inf)"},
      {"inertial-number", "(0, 1)"},
      {"delta", "(0, 0.1]"},
      {"restitution", "(0, 1]"},
      {"grains", "[50, 10000000]"},
      {"seed", "[0, 18446744073709551615]"},
      {"pre-strain", "[0, inf) or auto"},
      {"production-strain", "(0, inf)"},
      {"sample-strain", "(0, production-strain]"},
      {"frame-strain", "(0, production-strain] or auto"},
      {"checkpoint-every-minutes", "(0, inf)"},
      {"dt-factor", "(0, 0.2]"},
      {"wall-mass-ratio", "[1, 10000]"},
      {"wall-damping", "[0, min(10, wall-mass-ratio / dt-factor)]"},
      {"skin", "(0, 2]"},
      {"threads", "[0, 1024] (0 = all cores)"},
      {"compress-trajectory", "0 or 1"},
  };
  for (const auto& [name, range] : ranges)
    if (option == name) return range;
  return "(see sim run --help)";
}

namespace {

void require(bool ok, const std::string& name, double value, const std::string& range = "") {
  if (!ok)
    throw InputError(fmt::format("parameter {} = {} is outside its valid range {}", name, value,
                                 range.empty() ? valid_range(name) : range));
}

}  // namespace

void validate(const Parameters& p) {
  auto finite = [](double x) { return std::isfinite(x); };
  require(finite(p.mu_p) && p.mu_p >= 0, "mu-p", p.mu_p);
  require(finite(p.inertial_number) && p.inertial_number > 0 && p.inertial_number < 1, "inertial-number",
          p.inertial_number);
  require(finite(p.delta) && p.delta > 0 && p.delta <= 0.1, "delta", p.delta);
  require(finite(p.restitution) && p.restitution > 0 && p.restitution <= 1, "restitution", p.restitution);
  require(p.grains >= 50 && p.grains <= 10'000'000, "grains", p.grains);
  if (p.pre_strain) require(finite(*p.pre_strain) && *p.pre_strain >= 0, "pre-strain", *p.pre_strain);
  require(finite(p.production_strain) && p.production_strain > 0, "production-strain", p.production_strain);
  require(finite(p.sample_strain) && p.sample_strain > 0 && p.sample_strain <= p.production_strain, "sample-strain",
          p.sample_strain,
          finite(p.sample_strain) && p.sample_strain > p.production_strain
              ? fmt::format("(0, production-strain] = (0, {}] (the samples' interval, {} by default, cannot be longer "
                            "than the production)",
                            exact_decimal(p.production_strain), exact_decimal(Parameters{}.sample_strain))
              : std::string());
  if (p.frame_strain)
    require(finite(*p.frame_strain) && *p.frame_strain > 0 && *p.frame_strain <= p.production_strain, "frame-strain",
            *p.frame_strain);
  require(finite(p.checkpoint_every_minutes) && p.checkpoint_every_minutes > 0, "checkpoint-every-minutes",
          p.checkpoint_every_minutes);
  require(finite(p.dt_factor) && p.dt_factor > 0 && p.dt_factor <= 0.2, "dt-factor", p.dt_factor);
  // A wall lighter than a grain is not resolved by the time step; walls much heavier or more
  // damped than the defaults (50, 1) creep so slowly under the pressure that the compaction stage
  // takes them for steady before the packing is dense (tested: 10^5 stops at phi = 0.50).
  require(finite(p.wall_mass_ratio) && p.wall_mass_ratio >= 1 && p.wall_mass_ratio <= 1e4, "wall-mass-ratio",
          p.wall_mass_ratio);
  // The wall's damping is integrated explicitly: eta dt / M <= 1 keeps it stable and monotone.
  const double max_wall_damping = std::min(10.0, p.wall_mass_ratio / p.dt_factor);
  require(finite(p.wall_damping) && p.wall_damping >= 0 && p.wall_damping <= max_wall_damping, "wall-damping",
          p.wall_damping,
          fmt::format("[0, min(10, wall-mass-ratio / dt-factor)] = [0, {}]", exact_decimal(max_wall_damping)));
  require(finite(p.skin) && p.skin > 0 && p.skin <= 2, "skin", p.skin);
  require(p.threads >= 0 && p.threads <= 1024, "threads", p.threads);
  require(p.compress_trajectory == 0 || p.compress_trajectory == 1, "compress-trajectory", p.compress_trajectory);
  // The sampling intervals must each span at least one time step.
  const double strain_per_step = p.shear_rate() * p.time_step();
  // (Given values only: the defaults are at least one step, parameters_from and resolved_frame_strain.)
  require(p.sample_strain >= strain_per_step, "sample-strain", p.sample_strain,
          fmt::format("[{0}, production-strain] (at least one time step; at this inertial-number and delta, "
                      "set --sample-strain {0} or more)",
                      exact_decimal(strain_per_step)));
  require(p.resolved_frame_strain() >= strain_per_step, "frame-strain", p.resolved_frame_strain(),
          fmt::format("[{0}, production-strain] (at least one time step; at this inertial-number and delta, "
                      "set --frame-strain {0} or more)",
                      exact_decimal(strain_per_step)));
  // Step counters are 64-bit integers and strains are step counts times a double: keep the
  // run's length where both are exact.
  const double sheared_steps = (p.resolved_pre_strain() + p.production_strain) / strain_per_step;
  if (!(sheared_steps <= kMaxRunSteps))
    throw InputError(fmt::format(
        "the run would take {:.3g} time steps of shear (pre-strain + production-strain = {} at {} strain per step), "
        "more than the limit of {:.0e}: raise inertial-number, delta or dt-factor, or shorten the strains",
        sheared_steps, exact_decimal(p.resolved_pre_strain() + p.production_strain), exact_decimal(strain_per_step),
        kMaxRunSteps));
  const double compaction_steps = kCompactionMaxWindows * p.compaction_window_steps();
  if (!(compaction_steps <= kMaxRunSteps))
    throw InputError(fmt::format("the compaction could take {:.3g} time steps, more than the limit of {:.0e}: raise "
                                 "delta or dt-factor",
                                 compaction_steps, kMaxRunSteps));
}

std::string exact_decimal(double x) {
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, res.ptr);
}

std::string to_ini(const Parameters& p) {
  auto opt = [](const std::optional<double>& v) { return v ? exact_decimal(*v) : std::string("auto"); };
  std::string s;
  s += "# granflow run parameters (reduced units: D = 1, k_n = 1, m = 1); re-usable as --config\n";
  s += fmt::format("mu-p = {}\n", exact_decimal(p.mu_p));
  s += fmt::format("inertial-number = {}\n", exact_decimal(p.inertial_number));
  s += fmt::format("delta = {}\n", exact_decimal(p.delta));
  s += fmt::format("restitution = {}\n", exact_decimal(p.restitution));
  s += fmt::format("grains = {}\n", p.grains);
  s += fmt::format("seed = {}\n", p.seed);
  s += fmt::format("pre-strain = {}\n", opt(p.pre_strain));
  s += fmt::format("production-strain = {}\n", exact_decimal(p.production_strain));
  s += fmt::format("sample-strain = {}\n", exact_decimal(p.sample_strain));
  s += fmt::format("frame-strain = {}\n", opt(p.frame_strain));
  s += fmt::format("checkpoint-every-minutes = {}\n", exact_decimal(p.checkpoint_every_minutes));
  s += fmt::format("dt-factor = {}\n", exact_decimal(p.dt_factor));
  s += fmt::format("wall-mass-ratio = {}\n", exact_decimal(p.wall_mass_ratio));
  s += fmt::format("wall-damping = {}\n", exact_decimal(p.wall_damping));
  s += fmt::format("skin = {}\n", exact_decimal(p.skin));
  s += fmt::format("compress-trajectory = {}\n", p.compress_trajectory);
  return s;
}

std::vector<ParameterChange> parameter_changes(const std::string& before_ini, const std::string& after_ini) {
  const auto before = ini_entries(before_ini), after = ini_entries(after_ini);
  const auto value_in = [](const auto& list, const std::string& key) -> std::string {
    for (const auto& [k, v] : list)
      if (k == key) return v;
    return "(none)";
  };
  std::vector<ParameterChange> changes;
  for (const auto& [key, value] : after)
    if (const std::string old = value_in(before, key); old != value) changes.push_back({key, old, value});
  for (const auto& [key, value] : before)
    if (value_in(after, key) == "(none)") changes.push_back({key, value, "(none)"});
  return changes;
}

std::string with_recorded_changes(const std::string& history, const std::vector<ParameterChange>& changes,
                                  std::int64_t step, const std::string& stage) {
  if (changes.empty()) return history;
  nlohmann::json h = history.empty() ? nlohmann::json::array() : nlohmann::json::parse(history);
  for (const ParameterChange& c : changes)
    h.push_back({{"step", step}, {"stage", stage}, {"key", c.key}, {"before", c.before}, {"after", c.after}});
  return h.dump();
}

std::vector<RecordedChange> recorded_changes(const std::string& history) {
  std::vector<RecordedChange> out;
  if (history.empty()) return out;
  try {
    for (const auto& c : nlohmann::json::parse(history))
      out.push_back({c.at("step").get<std::int64_t>(), c.at("stage").get<std::string>(),
                     {c.at("key").get<std::string>(), c.at("before").get<std::string>(), c.at("after").get<std::string>()}});
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("malformed parameter history ({})", e.what()));
  }
  return out;
}

std::string parameter_hash(const Parameters& p) {
  // FNV-1a over the canonical INI text: stable across platforms and builds. The fields of
  // kKeysOutsideTheHash set to fixed values.
  Parameters q = p;
  q.production_strain = 1;
  q.checkpoint_every_minutes = 1;
  q.compress_trajectory = 0;
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : to_ini(q)) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return fmt::format("{:016x}", h);
}

}  // namespace granflow
