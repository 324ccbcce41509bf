#pragma once
// The mapping between Parameters and command-line / INI options (Boost.Program_options).
// The option names are those of DESIGN.md §9, and run.ini uses the same keys.
#include <boost/program_options.hpp>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "parameters.hpp"

namespace granflow {

// The command lines' style: Boost's default without its guessing, which took a unique prefix of an
// option for the option (--grain 300 ran with grains = 300), as an INI file never does, and which
// an option added later would turn into an error in a user's scripts.
inline constexpr int kCommandLineStyle = boost::program_options::command_line_style::default_style &
                                         ~boost::program_options::command_line_style::allow_guessing;

// Every parameter of DESIGN.md §1 as an option, with its default and unit in the help text.
boost::program_options::options_description parameter_options();

// Builds Parameters from parsed options (defaults for what is absent) and validates them.
// Throws InputError naming the offending option.
Parameters parameters_from(const boost::program_options::variables_map& vm);

// INI text as run configs and campaign files both read it, so that a [run] section can move
// between them. ini_lines: its lines, the first without a UTF-8 byte-order mark, each without its
// comment (from a '#' or ';' that starts the line or follows a blank) and its surrounding blanks;
// line n of the file is element n - 1.
std::vector<std::string> ini_lines(const std::string& text);
// The name a line of ini_lines opens a section with, trimmed ("[ run ]": "run"); nullopt for a line
// that opens none. InputError "`at`: malformed section header ..." for a '[' without its ']'.
std::optional<std::string> ini_section(const std::string& line, const std::string& at);
// The key and value of a "key = value" line of ini_lines, each trimmed; nullopt without '='.
std::optional<std::pair<std::string, std::string>> ini_key_value(const std::string& line);
// The key = value entries of an INI text read as ini_lines, in order (sections are not told apart).
std::vector<std::pair<std::string, std::string>> ini_entries(const std::string& text);

// Parses a config file into `vm` (values already present, e.g. from the command line, win).
// Read as ini_lines; keys may stand under a [run] section header (as in a campaign file) or
// before any. Throws InputError for an unreadable file, another section, an unknown key
// or a malformed value, naming the file.
// Returns the line each key stands on.
using ConfigLines = std::map<std::string, std::size_t>;
ConfigLines parse_config_file(const std::filesystem::path& file, const boost::program_options::options_description& desc,
                              boost::program_options::variables_map& vm);

// An error of parameters_from (`what`) about a value that a config file gave, with the file and
// the value's line: "config file 'F', line 3: option --mu-p: 'abc' is not a valid number ...";
// nullopt where the message names no key of `lines` (another key's value, or none).
std::optional<std::string> config_value_error(const std::string& what, const std::filesystem::path& file,
                                              const ConfigLines& lines);

// The values of a config file that the command line overrides (`overridden`, their keys and
// lines) are never used, but a bad one is still an error in the file: each is checked with the
// file's values that are used (parameters_from of those and it alone), and each error about one
// of them is returned, located (config_value_error), in the order of their lines.
std::vector<std::string> overridden_value_errors(const std::filesystem::path& file,
                                                 const boost::program_options::options_description& desc,
                                                 const ConfigLines& overridden);

// The message of a Boost.Program_options error, as its what() gives it, but safe: Boost's own
// what() loops forever when an option name or value holds one of its placeholders
// (`--%canonical_option%`). Use it instead of what() for every po::error.
std::string option_error_message(const boost::program_options::error& e);
// The options of `desc` that `typed` (an unknown option or INI key, dashes before it or not) may
// have meant: the one it names but for case and '_' for '-', else those it begins (the unique
// prefixes Boost once took). ", did you mean 'grains'?" or "" (with_dashes: "--grains").
std::string did_you_mean(const boost::program_options::options_description& desc, const std::string& typed,
                         bool with_dashes);
// parser.run(), an unknown option refused as InputError with what it may have meant among `desc`'s
// (sim's and analyze's command lines, which take no prefixes).
boost::program_options::parsed_options run_command_line(boost::program_options::command_line_parser& parser,
                                                        const boost::program_options::options_description& desc);

// Reads and validates a run.ini file.
Parameters read_parameter_file(const std::filesystem::path& file);

}  // namespace granflow
