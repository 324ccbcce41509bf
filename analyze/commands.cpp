#include "commands.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "error.hpp"
#include "inputs.hpp"
#include "phase_boundary.hpp"
#include "tables.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {

std::string g(double x, int digits = 4) { return std::isfinite(x) ? fmt::format("{:.{}g}", x, digits) : "nan"; }

// Characters, not bytes: "±" and "…" are two and three bytes of UTF-8 but one column each.
std::size_t display_width(const std::string& s) {
  std::size_t n = 0;
  for (const char c : s) n += (static_cast<unsigned char>(c) & 0xC0) != 0x80;
  return n;
}

// Each column as wide as its widest cell, so that no value pushes the rest of its row aside;
// `align` has '<' (left) or '>' (right) for each column.
std::string aligned_columns(const std::vector<std::vector<std::string>>& rows, const std::string& align) {
  std::vector<std::size_t> width(align.size(), 0);
  for (const auto& row : rows)
    for (std::size_t k = 0; k < row.size(); ++k) width[k] = std::max(width[k], display_width(row[k]));
  std::string out;
  for (const auto& row : rows) {
    std::string line;
    for (std::size_t k = 0; k < row.size(); ++k) {
      const std::string pad(width[k] - display_width(row[k]), ' ');
      const bool last = k + 1 == row.size();
      if (k) line += ' ';
      line += align[k] == '<' ? row[k] + (last ? "" : pad) : pad + row[k];
    }
    line.erase(line.find_last_not_of(' ') + 1);  // (an empty last cell leaves no blanks behind)
    out += line + '\n';
  }
  return out;
}

// A record has no curve when it comes from a CSV summary row, from a JSON one written with
// --no-correlation, or from a run with fewer than 3 frames.
const CorrelationCurve& curve_to_fit(const RunRecord& r) {
  if (r.correlation) return *r.correlation;
  if (r.summary_file.empty())
    throw InputError(fmt::format("'{}': no correlation curve to fit: the run has fewer than 3 velocity frames", r.source));
  throw InputError(fmt::format(
      "'{}' (a row of '{}'): no correlation curve to fit: {}; give the run directories, or a JSON summary written "
      "without --no-correlation",
      r.source, r.summary_file,
      fs::path(r.summary_file).extension() == ".csv"
          ? "a CSV summary carries none"
          : "the summary was written with --no-correlation, or the run has fewer than 3 velocity frames"));
}

nlohmann::json fit_json(const DecorrelationFit& f) {
  nlohmann::json j = {{"ok", f.ok},
                      {"status", f.status},
                      {"eta", fit_estimate(f, f.eta.value)},
                      {"eta_error", fit_estimate(f, f.eta.error)},
                      {"nu", fit_estimate(f, f.nu.value)},
                      {"nu_error", fit_estimate(f, f.nu.error)},
                      {"chi2_dof", json_number(f.chi2_dof)},
                      {"points", f.points},
                      {"dof", f.dof},
                      {"starts_tried", f.starts_tried},
                      {"warnings", f.warnings}};
  nlohmann::json ev = nlohmann::json::array();
  for (const auto& e : f.eps_v) ev.push_back({{"value", fit_estimate(f, e.value)}, {"error", fit_estimate(f, e.error)}});
  j["eps_v"] = ev;
  return j;
}

nlohmann::json power_json(const PowerLawFit& f) {
  return {{"ok", f.ok}, {"status", f.status}, {"value", json_number(f.exponent)}, {"error", json_number(f.error)},
          {"prefactor", json_number(f.prefactor)}, {"chi2_dof", json_number(f.chi2_dof)}, {"points", f.points}};
}

}  // namespace

std::string render_summary(const std::vector<RunRecord>& runs, const std::string& format) {
  std::ostringstream o;
  if (format == "json") {
    nlohmann::json a = nlohmann::json::array();
    for (const RunRecord& r : runs) a.push_back(to_json(r));
    o << a.dump(2) << '\n';
  } else if (format == "csv") {
    const auto cols = csv_columns();
    for (std::size_t k = 0; k < cols.size(); ++k) o << (k ? "," : "") << cols[k];
    o << '\n';
    for (const RunRecord& r : runs) o << to_csv_row(r) << '\n';
  } else {
    // Each "value ± error" in two columns, the value right-aligned and its error left, so that
    // the ± signs of a column line up.
    const std::vector<std::pair<const char*, const char*>> estimated = {
        {"mu", "mu"}, {"phi", "phi"}, {"L", "lever"}, {"chi", "sliding_fraction"}, {"eps_v", "eps_v"}};
    std::vector<std::string> header = {"run", "mu_p", "I"};
    std::string align = "<>>";
    for (const auto& [label, field] : estimated) header.insert(header.end(), {label, ""}), align += "><";
    header.insert(header.end(), {"Ds/Dc", "s", "drift", "homogeneous", "note"});
    align += ">>><<";
    std::vector<std::vector<std::string>> rows = {header};
    // Runs are named in full, less the folders that all of them share (said above the table):
    // names cut to a length made two runs of two seeds' folders look the same.
    const auto normal = [](const std::string& source) {  // (without './', '..' steps or a trailing '/')
      std::filesystem::path p = std::filesystem::path(source).lexically_normal();
      return p.has_filename() || !p.has_parent_path() ? p : p.parent_path();
    };
    std::vector<std::filesystem::path> common;
    for (std::size_t k = 0; k < runs.size(); ++k) {
      const std::filesystem::path folder = normal(runs[k].source).parent_path();
      std::vector<std::filesystem::path> parts(folder.begin(), folder.end());
      if (k == 0) common = parts;
      std::size_t same = 0;
      while (same < common.size() && same < parts.size() && common[same] == parts[same]) ++same;
      common.resize(same);
    }
    std::filesystem::path shared;
    for (const auto& part : common) shared /= part;
    if (runs.size() > 1 && !shared.empty()) o << fmt::format("runs in {}/:\n", shared.string());
    for (const RunRecord& r : runs) {
      const std::string src =
          runs.size() > 1 && !shared.empty() ? normal(r.source).lexically_relative(shared).string() : r.source;
      std::vector<std::string> row = {src, g(r.summary.mu_p, 3), g(r.summary.inertial_number, 4)};
      for (const auto& [label, field] : estimated) {
        const auto [value, error] = value_and_error(r.value(field), r.error(field));
        const auto it = r.estimates.find(field);
        const bool lower_bound = it != r.estimates.end() && !it->second.plateau;
        row.insert(row.end(), {value, error.empty() ? "" : "± " + error + (lower_bound ? "*" : "")});
      }
      row.insert(row.end(), {g(r.summary.dissipation_ratio, 3), g(r.summary.shear_band_score, 2),
                             g(r.stationarity_score, 2), r.summary.homogeneous ? "yes" : "no",
                             // (what the filter rejects a run for besides its scores; stderr says more)
                             !r.unfinished.empty()         ? "unfinished"
                             : !r.mixed_parameters.empty() ? "parameters changed in production"
                                                           : ""});
      rows.push_back(row);
    }
    o << aligned_columns(rows, align);
    o << fmt::format("(errors: block-averaged standard errors, * a lower bound: the blocking curve does not level off, or "
                     "the run is shorter than 50 correlation times; Ds/Dc: D_slid/D_coll; s: the shear-band score, which "
                     "analyze filter rejects above {}; drift: largest |second half - first half| / its standard error)\n",
                     kShearBandThreshold);
  }
  return o.str();
}

std::string render_autocorr(const AutocorrResult& r, const std::string& source) {
  std::ostringstream o;
  o << "# C(eps) = <V^y_i(0) V^y_i(eps)> over bulk grains, mean profile subtracted; C_tilde = C/C(0)\n";
  o << fmt::format("# run: {}\n# grains: {}\n# frames: {}\n# frame_strain: {:.17g}\n# method: {}\n", source, r.grains,
                   r.frames, r.frame_strain,
                   r.padded_length ? fmt::format("fft (padded length {})", r.padded_length) : std::string("direct"));
  o << "eps,C,C_tilde,origins\n";
  for (std::size_t k = 0; k < r.eps.size(); ++k)
    o << fmt::format("{:.17g},{:.17g},{:.17g},{}\n", r.eps[k], r.c[k], r.c_tilde[k], r.origins[k]);
  return o.str();
}

std::string render_fits(const std::vector<RunRecord>& runs, const FitOptions& fo, bool collapse, bool json) {
  std::ostringstream o;
  nlohmann::json all = nlohmann::json::array();
  auto header = [&] {
    o << fmt::format("C~ = [1 + (eps/eps_v)^nu]^-eta on 0 < eps <= {}, nu {}\n", fo.max_strain,
                     fo.nu_free ? std::string("free") : fmt::format("fixed at {}", fo.nu));
  };
  if (!json) header();
  if (!collapse) {
    for (const RunRecord& r : runs) {
      DecorrelationFit f = fit_decorrelation(curve_to_fit(r), fo);
      if (const std::string w = short_curve_warning(r, fo); !w.empty()) f.warnings.push_back(w);
      if (json) {
        nlohmann::json j = fit_json(f);
        j["source"] = r.source;
        j["mu_p"] = r.summary.mu_p;
        j["inertial_number"] = json_number(r.summary.inertial_number);
        all.push_back(j);
        continue;
      }
      o << fmt::format("{}  mu_p = {}  I = {}: ", r.source, r.summary.mu_p, g(r.summary.inertial_number));
      if (f.ok)
        o << fmt::format("eps_v = {}  eta = {}  nu = {}  chi2/dof = {}  ({})\n",
                         format_with_error(f.eps_v[0].value, f.eps_v[0].error), format_with_error(f.eta.value, f.eta.error),
                         fo.nu_free ? format_with_error(f.nu.value, f.nu.error) : g(f.nu.value), g(f.chi2_dof, 3), f.status);
      else
        o << "FIT FAILED: " << f.status << '\n';
      for (const auto& w : f.warnings) o << "  warning: " << w << '\n';
    }
  } else {
    for (const auto& group : group_by_mu_p(runs)) {
      std::vector<CorrelationCurve> curves;
      for (const RunRecord& r : group) curves.push_back(curve_to_fit(r));
      DecorrelationFit f = fit_collapse(curves, fo);
      for (std::size_t c = 0; c < group.size(); ++c)
        if (const std::string w = short_curve_warning(group[c], fo); !w.empty())
          f.warnings.push_back(fmt::format("[{}]: {}", c, w));
      if (group.size() == 1)
        f.warnings.push_back("one run at this mu_p: its collapse is the run's own fit, with nothing to collapse onto");
      if (json) {
        nlohmann::json j = fit_json(f);
        j["mu_p"] = group.front().summary.mu_p;
        nlohmann::json src = nlohmann::json::array();
        for (const RunRecord& r : group) src.push_back(r.source);
        j["sources"] = src;
        all.push_back(j);
        continue;
      }
      o << fmt::format("collapse mu_p = {} ({} runs): ", group.front().summary.mu_p, group.size());
      if (!f.ok)
        o << "FIT FAILED: " << f.status << '\n';
      else
        o << fmt::format("eta = {}  nu = {}  chi2/dof = {}\n", format_with_error(f.eta.value, f.eta.error),
                         fo.nu_free ? format_with_error(f.nu.value, f.nu.error) : g(f.nu.value), g(f.chi2_dof, 3));
      // Each run with its index, which the fit's status and warnings use (eps_v[k]).
      for (std::size_t c = 0; c < group.size(); ++c)
        o << fmt::format("  [{}] {}  I = {}{}\n", c, group[c].source, g(group[c].summary.inertial_number),
                         f.ok ? ": eps_v = " + format_with_error(f.eps_v[c].value, f.eps_v[c].error) : "");
      for (const auto& w : f.warnings) o << "  warning: " << w << '\n';
    }
  }
  if (json) o << all.dump(2) << '\n';
  return o.str();
}

std::string render_filter(const std::vector<RunRecord>& runs, const FilterOptions& fo, bool json) {
  std::ostringstream o;
  nlohmann::json all = nlohmann::json::array();
  if (!json)
    o << fmt::format("thresholds: shear band s <= {}, wall resonance RMS(O) I <= {}\n", fo.shear_band_threshold,
                     fo.resonance_threshold);
  for (const RunRecord& r : runs) {
    const FilterDecision d = decide(r, fo);
    if (json) {
      all.push_back({{"source", r.source}, {"keep", d.keep}, {"reason", d.reason},
                     {"shear_band_score", json_number(r.summary.shear_band_score)},
                     {"wall_resonance_score", json_number(r.summary.wall_resonance_score)},
                     {"stationarity_score", json_number(r.stationarity_score)}});
    } else {
      o << fmt::format("{}  {}  s = {}  RMS(O) I = {}  ({})\n", d.keep ? "keep  " : "reject", r.source,
                       g(r.summary.shear_band_score, 3), g(r.summary.wall_resonance_score, 4), d.reason);
    }
  }
  if (json) o << all.dump(2) << '\n';
  return o.str();
}

std::string render_exponents(const std::vector<RunRecord>& runs, const ExponentOptions& eo, bool json) {
  std::ostringstream o;
  nlohmann::json all = nlohmann::json::array();
  for (const auto& group : group_by_mu_p(runs)) {
    const ExponentSet e = exponents_for(group, eo);
    nlohmann::json regimes = nlohmann::json::object();
    for (const auto& [k, v] : e.regimes) regimes[k] = v;
    if (json) {
      all.push_back({{"mu_p", e.mu_p}, {"runs", e.runs}, {"regimes", regimes}, {"b", power_json(e.b)},
                     {"c", power_json(e.c)}, {"d", power_json(e.d)},
                     {"alpha_mu",
                      {{"ok", e.alpha_mu.ok}, {"status", e.alpha_mu.status}, {"value", json_number(e.alpha_mu.exponent)},
                       {"error", json_number(e.alpha_mu.error)}, {"mu_c", json_number(e.alpha_mu.offset)},
                       {"mu_c_error", json_number(e.alpha_mu.offset_error)}, {"chi2_dof", json_number(e.alpha_mu.chi2_dof)},
                       {"points", e.alpha_mu.points}}}});
      continue;
    }
    o << fmt::format("mu_p = {} ({} runs; regimes:", e.mu_p, e.runs);
    for (const auto& [k, v] : e.regimes) o << ' ' << k << ' ' << v;
    o << ")\n";
    auto line = [&](const char* name, const PowerLawFit& f) {
      o << fmt::format("  {:<9} {}   ({} points, chi2/dof {}{})\n", name,
                       f.ok ? format_with_error(f.exponent, f.error) : "failed: " + f.status, f.points, g(f.chi2_dof, 3),
                       f.ok ? ", " + f.status : "");
    };
    line("b", e.b);
    line("c", e.c);
    line("d", e.d);
    o << fmt::format("  {:<9} {}   mu_c = {}   ({} points, chi2/dof {})\n", "alpha_mu",
                     e.alpha_mu.ok ? format_with_error(e.alpha_mu.exponent, e.alpha_mu.error) : "failed: " + e.alpha_mu.status,
                     format_with_error(e.alpha_mu.offset, e.alpha_mu.offset_error), e.alpha_mu.points,
                     g(e.alpha_mu.chi2_dof, 3));
  }
  if (json) o << all.dump(2) << '\n';
  return o.str();
}

std::string render_phase(const std::vector<RunRecord>& runs, bool json) {
  std::ostringstream o;
  nlohmann::json all = nlohmann::json::array();
  if (!json) o << "phase boundary I_c(mu_p): D_slid/D_coll = 1 (log interpolation between bracketing runs)\n";
  for (const auto& group : group_by_mu_p(runs))
    for (const BoundaryPoint& b : phase_boundary(group)) {
      if (json) {
        all.push_back({{"mu_p", b.mu_p}, {"found", b.found}, {"i_c", json_number(b.i_c)}, {"i_c_error", json_number(b.i_c_error)},
                       {"i_low", json_number(b.i_low)}, {"i_high", json_number(b.i_high)}, {"note", b.note}});
        continue;
      }
      if (b.found)
        o << fmt::format("mu_p = {}: I_c = {}  (between I = {} and {}; {})\n", b.mu_p, format_with_error(b.i_c, b.i_c_error),
                         g(b.i_low), g(b.i_high), b.note);
      else
        o << fmt::format("mu_p = {}: no crossing ({})\n", b.mu_p, b.note);
    }
  if (json) o << all.dump(2) << '\n';
  return o.str();
}

}  // namespace granflow::analyze
