#include "parameter_options.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "error.hpp"

namespace po = boost::program_options;

namespace granflow {

po::options_description parameter_options() {
  const Parameters d;
  po::options_description desc("Run parameters (reduced units: D = 1, k_n = 1, m = 1)");
  // Values are read as text and converted by parameters_from, so that a malformed value is
  // reported with its option name and valid range in one consistent message.
  // Each with its valid range from valid_range(), the table validate()'s messages quote.
  auto opt = [&](const char* name, const std::string& def, const char* help) {
    desc.add_options()(name, po::value<std::string>()->value_name("X"),
                       fmt::format("{}; valid {} (default {})", help, valid_range(name), def).c_str());
  };
  opt("mu-p", exact_decimal(d.mu_p), "interparticle friction coefficient mu_p");
  opt("inertial-number", exact_decimal(d.inertial_number), "target inertial number I = gdot D sqrt(rho/P)");
  opt("delta", exact_decimal(d.delta), "Delta = P/k_n");
  opt("restitution", exact_decimal(d.restitution), "binary restitution coefficient e");
  opt("grains", std::to_string(d.grains), "number of bulk grains N");
  opt("seed", std::to_string(d.seed), "random seed of the preparation");
  opt("pre-strain", "auto = max(0.2, Delta^-1/2 I)", "shear strain before production");
  opt("production-strain", exact_decimal(d.production_strain), "strain of the production stage");
  opt("sample-strain", exact_decimal(d.sample_strain),
      "strain between observable samples d_eps (the default: one time step where that is more)");
  opt("frame-strain", "auto = min(5e-4, I/10)", "strain between velocity frames (at least one time step)");
  opt("checkpoint-every-minutes", exact_decimal(d.checkpoint_every_minutes), "wall-clock minutes between checkpoints");
  opt("dt-factor", exact_decimal(d.dt_factor), "time step in units of sqrt(m/k_n)");
  opt("wall-mass-ratio", exact_decimal(d.wall_mass_ratio), "wall mass M/m");
  opt("wall-damping", exact_decimal(d.wall_damping), "wall damping eta / sqrt(m k_n)");
  opt("skin", exact_decimal(d.skin), "Verlet skin in D (speed only: results do not depend on it)");
  opt("threads", "0 = all cores", "OpenMP threads (results do not depend on it)");
  opt("compress-trajectory", "0", "1 = deflate the trajectory segments (smaller, slower)");
  return desc;
}

namespace {

// Reads the protected parts of a Boost error (the derived-class member-pointer idiom; never built).
struct OptionErrorParts : po::error_with_option_name {
  static const std::map<std::string, std::string>& substitutions(const po::error_with_option_name& e) {
    return e.*(&OptionErrorParts::m_substitutions);
  }
  static const std::map<std::string, string_pair>& defaults(const po::error_with_option_name& e) {
    return e.*(&OptionErrorParts::m_substitution_defaults);
  }
  static std::string prefix(const po::error_with_option_name& e) {
    return (e.*(&OptionErrorParts::get_canonical_option_prefix))();
  }
};

}  // namespace

std::string did_you_mean(const po::options_description& desc, const std::string& typed, bool with_dashes) {
  const auto normal = [](std::string t) {
    t.erase(0, t.find_first_not_of('-'));
    for (char& ch : t) ch = ch == '_' ? '-' : static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return t;
  };
  const std::string want = normal(typed);
  std::vector<std::string> begun;
  for (const auto& option : desc.options()) {
    const std::string& name = option->long_name();
    if (name.empty()) continue;
    if (normal(name) == want) return fmt::format(", did you mean '{}{}'?", with_dashes ? "--" : "", name);
    if (want.size() >= 2 && name.rfind(want, 0) == 0) begun.push_back((with_dashes ? "--" : "") + name);
  }
  if (begun.empty() || begun.size() > 4) return "";
  return fmt::format(", did you mean '{}'?", fmt::join(begun, "' or '"));
}

po::parsed_options run_command_line(po::command_line_parser& parser, const po::options_description& desc) {
  try {
    return parser.run();
  } catch (const po::unknown_option& e) {  // (with what it may have meant: prefixes are not taken)
    throw InputError(option_error_message(e) + did_you_mean(desc, e.get_option_name(), true));
  }
}

std::string option_error_message(const po::error& e) {
  const auto* named = dynamic_cast<const po::error_with_option_name*>(&e);
  if (!named) return e.what();
  // Boost's what() replaces each placeholder until none is left, so a value that holds one
  // (an option named --%canonical_option%, a config line '%invalid_line%') loops forever. The
  // same substitutions here, in one pass that never rescans what it inserted.
  std::map<std::string, std::string> subs = OptionErrorParts::substitutions(*named);
  subs["canonical_option"] = named->get_option_name();
  subs["prefix"] = OptionErrorParts::prefix(*named);
  if (std::none_of(subs.begin(), subs.end(), [](const auto& kv) { return kv.second.find('%') != std::string::npos; }))
    return e.what();  // nothing to loop on: Boost's own message, exactly
  std::string text = named->m_error_template;
  for (const auto& [key, from_to] : OptionErrorParts::defaults(*named)) {
    if (subs.count(key) && !subs[key].empty()) continue;
    for (std::size_t at = text.find(from_to.first); !from_to.first.empty() && at != std::string::npos;
         at = text.find(from_to.first, at + from_to.second.size()))
      text.replace(at, from_to.first.size(), from_to.second);
  }
  std::string out;
  for (std::size_t k = 0; k < text.size();) {
    const std::size_t end = text[k] == '%' ? text.find('%', k + 1) : std::string::npos;
    const auto it = end == std::string::npos ? subs.end() : subs.find(text.substr(k + 1, end - k - 1));
    if (it == subs.end()) {
      out += text[k++];
    } else {
      out += it->second;
      k = end + 1;
    }
  }
  return out;
}

namespace {

template <class T>
T parse_number(const std::string& name, const std::string& text) {
  T value{};
  const char* first = text.data();
  const char* last = text.data() + text.size();
  while (first < last && (*first == ' ' || *first == '\t')) ++first;
  while (last > first && (last[-1] == ' ' || last[-1] == '\t' || last[-1] == '\r')) --last;
  if (first < last && *first == '+') ++first;
  auto [ptr, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || ptr != last || first == last)
    throw InputError(fmt::format("option --{}: '{}' is not a valid {}; valid range {}", name, text,
                                 std::is_integral_v<T> ? "integer" : "number", valid_range(name)));
  return value;
}

}  // namespace

Parameters parameters_from(const po::variables_map& vm) {
  Parameters p;
  auto get = [&](const char* name, auto& field) {
    if (!vm.count(name)) return;
    field = parse_number<std::decay_t<decltype(field)>>(name, vm[name].as<std::string>());
  };
  auto get_auto = [&](const char* name, std::optional<double>& field) {
    if (!vm.count(name)) return;
    const auto& text = vm[name].as<std::string>();
    if (text == "auto") field.reset();
    else field = parse_number<double>(name, text);
  };
  get("mu-p", p.mu_p);
  get("inertial-number", p.inertial_number);
  get("delta", p.delta);
  get("restitution", p.restitution);
  get("grains", p.grains);
  get("seed", p.seed);
  get_auto("pre-strain", p.pre_strain);
  get("production-strain", p.production_strain);
  get("sample-strain", p.sample_strain);
  get_auto("frame-strain", p.frame_strain);
  get("checkpoint-every-minutes", p.checkpoint_every_minutes);
  get("dt-factor", p.dt_factor);
  get("wall-mass-ratio", p.wall_mass_ratio);
  get("wall-damping", p.wall_damping);
  get("skin", p.skin);
  get("threads", p.threads);
  get("compress-trajectory", p.compress_trajectory);
  // At large I and Delta one time step is more strain than the default sampling interval (5.4e-4
  // against 5e-4 at I = 0.1, Delta = 1e-2): unless it was given, the interval is then one step,
  // as run.ini records. (A value given shorter than a step is refused by validate, saying so.)
  const double strain_per_step = p.shear_rate() * p.time_step();
  if (!vm.count("sample-strain") && p.sample_strain < strain_per_step) p.sample_strain = strain_per_step;
  validate(p);
  return p;
}

namespace {
std::string trimmed(const std::string& s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t\r") - first + 1);
}
}  // namespace

std::vector<std::string> ini_lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text.rfind("\xEF\xBB\xBF", 0) == 0 ? text.substr(3) : text);  // (a UTF-8 byte-order mark)
  for (std::string line; std::getline(in, line);) {
    for (std::size_t k = 0; k < line.size(); ++k)
      if ((line[k] == '#' || line[k] == ';') && (k == 0 || line[k - 1] == ' ' || line[k - 1] == '\t')) {
        line.resize(k);
        break;
      }
    out.push_back(trimmed(line));
  }
  return out;
}

std::optional<std::string> ini_section(const std::string& line, const std::string& at) {
  if (line.empty() || line.front() != '[') return std::nullopt;
  if (line.back() != ']') throw InputError(fmt::format("{}: malformed section header '{}' (no closing ']')", at, line));
  return trimmed(line.substr(1, line.size() - 2));
}

std::optional<std::pair<std::string, std::string>> ini_key_value(const std::string& line) {
  const auto eq = line.find('=');
  if (eq == std::string::npos) return std::nullopt;
  return std::make_pair(trimmed(line.substr(0, eq)), trimmed(line.substr(eq + 1)));
}

std::vector<std::pair<std::string, std::string>> ini_entries(const std::string& text) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const std::string& line : ini_lines(text))
    if (const auto kv = ini_key_value(line); kv && line.front() != '[') out.push_back(*kv);
  return out;
}

ConfigLines parse_config_file(const std::filesystem::path& file, const po::options_description& desc,
                              po::variables_map& vm) {
  errno = 0;
  std::ifstream in(file);
  const int open_errno = errno;
  // A directory opens as an ifstream but reads as nothing: it must not pass for an empty config.
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec))
    throw InputError(fmt::format("cannot read config file '{}': it is a directory", file.string()));
  if (!in)
    throw InputError(fmt::format("cannot read config file '{}': {}", file.string(),
                                 open_errno == ENOENT ? std::string("it does not exist")
                                 : open_errno != 0    ? std::string(std::strerror(open_errno))
                                                      : std::string("it cannot be opened")));
  std::stringstream raw;
  raw << in.rdbuf();
  if (in.bad()) throw InputError(fmt::format("cannot read config file '{}'", file.string()));
  // Boost's parser knows '#' comments only, and reads a section's keys as "section.key": it gets
  // the lines without comments, and without the [run] header, line for line.
  const std::vector<std::string> lines = ini_lines(raw.str());
  std::string text;
  ConfigLines key_lines;  // (a key given twice is named with both lines)
  for (std::size_t k = 0; k < lines.size(); ++k) {
    const std::string at = fmt::format("config file '{}', line {}", file.string(), k + 1);
    if (const auto section = ini_section(lines[k], at)) {
      if (*section != "run")
        throw InputError(fmt::format("{}: section [{}] is not part of a run config (its keys stand before any section "
                                     "or under [run]; [campaign] and [grid] belong in a campaign file, for sim "
                                     "campaign)",
                                     at, *section));
      text += '\n';
      continue;
    }
    if (const auto kv = ini_key_value(lines[k])) {
      if (const auto [first, fresh] = key_lines.emplace(kv->first, k + 1); !fresh)
        throw InputError(fmt::format("{}: {} is given again (first on line {})", at, kv->first, first->second));
      // (Named here, with its line; Boost's parser would name the key only.)
      if (kv->first.empty()) throw InputError(fmt::format("{}: no key before '='", at));
      if (!desc.find_nothrow(kv->first, false)) {
        const std::string meant = did_you_mean(desc, kv->first, false);
        throw InputError(fmt::format("{}: unknown key '{}'{}", at, kv->first,
                                     meant.empty() ? std::string(" (sim run --help lists the keys)") : meant));
      }
    } else if (!lines[k].empty()) {
      throw InputError(fmt::format("{}: '{}' is not a 'key = value' line", at, lines[k]));
    }
    text += lines[k] + '\n';
  }
  try {
    std::istringstream stripped(text);
    const po::parsed_options parsed = po::parse_config_file(stripped, desc, /*allow_unregistered=*/false);
    po::store(parsed, vm);
  } catch (const po::error& e) {
    throw InputError(fmt::format("config file '{}': {}", file.string(), option_error_message(e)));
  }
  return key_lines;
}

std::optional<std::string> config_value_error(const std::string& what, const std::filesystem::path& file,
                                              const ConfigLines& lines) {
  // (The two forms parse_number and validate name a key in.)
  for (const auto& [key, line] : lines)
    if (what.find("--" + key + ":") != std::string::npos || what.find("parameter " + key + " ") != std::string::npos)
      return fmt::format("config file '{}', line {}: {}", file.string(), line, what);
  return std::nullopt;
}

std::vector<std::string> overridden_value_errors(const std::filesystem::path& file, const po::options_description& desc,
                                                 const ConfigLines& overridden) {
  std::vector<std::pair<std::size_t, std::string>> found;  // (line, error)
  if (overridden.empty()) return {};
  po::variables_map own;
  parse_config_file(file, desc, own);
  po::notify(own);
  for (const auto& [key, line] : overridden) {
    po::variables_map alone = own;  // (the used values and this one: another bad one would hide it)
    for (const auto& other : overridden)
      if (other.first != key) alone.erase(other.first);
    try {
      parameters_from(alone);
    } catch (const InputError& e) {
      if (auto located = config_value_error(e.what(), file, ConfigLines{{key, line}})) found.emplace_back(line, *located);
    }
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (auto& [line, error] : found) out.push_back(std::move(error));
  return out;
}

Parameters read_parameter_file(const std::filesystem::path& file) {
  po::variables_map vm;
  const ConfigLines lines = parse_config_file(file, parameter_options(), vm);
  po::notify(vm);
  try {
    return parameters_from(vm);
  } catch (const InputError& e) {
    throw InputError(config_value_error(e.what(), file, lines).value_or(fmt::format("{}: {}", file.string(), e.what())));
  }
}

}  // namespace granflow
