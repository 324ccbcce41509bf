#include "run_record.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <sstream>

#include "error.hpp"

namespace granflow::analyze {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// The double fields of Summary, by their §9 names.
const std::vector<std::pair<const char*, double Summary::*>>& double_fields() {
  static const std::vector<std::pair<const char*, double Summary::*>> f = {
      {"mu_p", &Summary::mu_p},
      {"inertial_number", &Summary::inertial_number},
      {"inertial_number_target", &Summary::inertial_number_target},
      {"delta", &Summary::delta},
      {"restitution", &Summary::restitution},
      {"mu", &Summary::mu},
      {"mu_stress", &Summary::mu_stress},
      {"phi", &Summary::phi},
      {"lever", &Summary::lever},
      {"sliding_fraction", &Summary::sliding_fraction},
      {"zeta", &Summary::zeta},
      {"lever_sliding", &Summary::lever_sliding},
      {"dissipation_collisional", &Summary::dissipation_collisional},
      {"dissipation_sliding", &Summary::dissipation_sliding},
      {"dissipation_ratio", &Summary::dissipation_ratio},
      {"energy_balance_residual", &Summary::energy_balance_residual},
      {"shear_band_score", &Summary::shear_band_score},
      {"wall_resonance_score", &Summary::wall_resonance_score},
      {"strain", &Summary::strain},
  };
  return f;
}

double get_double(const nlohmann::json& j, const std::string& key, const std::string& source, bool required) {
  if (!j.contains(key)) {
    if (required) throw InputError(fmt::format("'{}': summary field '{}' is missing", source, key));
    return kNan;
  }
  const auto& v = j.at(key);
  if (v.is_null()) return kNan;
  if (!v.is_number()) throw InputError(fmt::format("'{}': summary field '{}' is not a number", source, key));
  return v.get<double>();
}

std::string fmt_double(double x) { return std::isfinite(x) ? fmt::format("{:.17g}", x) : std::string(""); }

}  // namespace

nlohmann::json json_number(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json fit_estimate(const DecorrelationFit& f, double x) { return f.ok ? json_number(x) : nlohmann::json(nullptr); }

const std::vector<std::string>& estimated_fields() {
  static const std::vector<std::string> f = {"inertial_number", "mu", "mu_stress", "phi", "lever",
                                             "sliding_fraction", "zeta", "lever_sliding",
                                             "dissipation_collisional", "dissipation_sliding", "dissipation_ratio"};
  return f;
}

double RunRecord::value(const std::string& field) const {
  for (const auto& [name, member] : double_fields())
    if (field == name) return summary.*member;
  if (field == "eps_v") return eps_v();
  if (field == "grains") return summary.grains;
  return kNan;
}

double RunRecord::error(const std::string& field) const {
  if (field == "eps_v") return eps_v_error();
  const auto it = estimates.find(field);
  return it == estimates.end() ? kNan : it->second.error;
}

double RunRecord::eps_v() const { return fit && fit->ok ? fit->eps_v.at(0).value : kNan; }
double RunRecord::eps_v_error() const { return fit && fit->ok ? fit->eps_v.at(0).error : kNan; }

nlohmann::json to_json(const RunRecord& r) {
  nlohmann::json j = granflow::to_json(r.summary);
  j["source"] = r.source;
  for (const std::string& f : estimated_fields()) {
    const auto it = r.estimates.find(f);
    j[f + "_error"] = json_number(it == r.estimates.end() ? kNan : it->second.error);
    j[f + "_drift"] = json_number(it == r.estimates.end() ? kNan : it->second.drift);
    j[f + "_correlation_time"] = json_number(it == r.estimates.end() ? kNan : it->second.correlation_time);
  }
  j["lever_shear_rate"] = "measured";  // (rows without it are older: their levers at the imposed rate)
  // (The fields without a plateau: their errors are lower bounds.)
  nlohmann::json no_plateau = nlohmann::json::array();
  for (const std::string& f : estimated_fields())
    if (const auto it = r.estimates.find(f); it != r.estimates.end() && !it->second.plateau && std::isfinite(it->second.error))
      no_plateau.push_back(f);
  j["errors_without_plateau"] = no_plateau;
  j["stationarity_score"] = json_number(r.stationarity_score);
  j["seed"] = r.seed;
  j["parameter_hash"] = r.parameter_hash;
  j["code_version"] = r.code_version;
  if (!r.unfinished.empty()) j["unfinished"] = r.unfinished;  // (only then: finished runs' rows stay as they were)
  if (!r.mixed_parameters.empty()) j["mixed_parameters"] = r.mixed_parameters;  // (likewise)
  if (r.fit) {
    const DecorrelationFit& f = *r.fit;
    j["fit_ok"] = f.ok;
    j["fit_status"] = f.status;
    j["eps_v"] = fit_estimate(f, f.eps_v.empty() ? kNan : f.eps_v[0].value);
    j["eps_v_error"] = fit_estimate(f, f.eps_v.empty() ? kNan : f.eps_v[0].error);
    j["eta"] = fit_estimate(f, f.eta.value);
    j["eta_error"] = fit_estimate(f, f.eta.error);
    j["nu"] = fit_estimate(f, f.nu.value);
    j["nu_error"] = fit_estimate(f, f.nu.error);
    j["fit_chi2_dof"] = json_number(f.chi2_dof);
    j["fit_warnings"] = f.warnings;
  }
  if (r.correlation) j["correlation"] = {{"eps", r.correlation->eps}, {"c_tilde", r.correlation->c_tilde}};
  return j;
}

RunRecord record_from_json(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) throw InputError(fmt::format("'{}': a summary row is not a JSON object", source));
  RunRecord r;
  r.source = j.contains("source") && j["source"].is_string() ? j["source"].get<std::string>() : source;
  for (const auto& [name, member] : double_fields()) r.summary.*member = get_double(j, name, source, true);
  const double grains = get_double(j, "grains", source, true), samples = get_double(j, "samples", source, true);
  // Whole numbers in range before the conversions (a double beyond the target type is undefined).
  if (!(grains >= 0 && grains <= 1e9 && grains == std::floor(grains)) ||
      !(samples >= 0 && samples <= 9007199254740992.0 && samples == std::floor(samples)))
    throw InputError(fmt::format("'{}': 'grains' and 'samples' must be counts (whole numbers >= 0)", source));
  r.summary.grains = static_cast<int>(grains);
  r.summary.samples = static_cast<std::size_t>(samples);
  if (!j.contains("homogeneous") || !j["homogeneous"].is_boolean())
    throw InputError(fmt::format("'{}': summary field 'homogeneous' is missing or not true/false", source));
  r.summary.homogeneous = j["homogeneous"].get<bool>();
  // Values no run can have (a hand-edited file): refused by name, not fitted or dropped quietly.
  const auto refuse = [&](const std::string& field, double value, const char* must) {
    throw InputError(fmt::format("'{}': summary field '{}' is {}: it must be {}", source, field, value, must));
  };
  if (!(r.summary.mu_p >= 0)) refuse("mu_p", r.summary.mu_p, ">= 0");
  if (!(r.summary.inertial_number_target > 0)) refuse("inertial_number_target", r.summary.inertial_number_target, "> 0");
  if (std::isfinite(r.summary.inertial_number) && !(r.summary.inertial_number > 0))
    refuse("inertial_number", r.summary.inertial_number, "> 0 (or null)");
  for (const auto& [field, value] : {std::pair<const char*, double>{"lever", r.summary.lever},
                                     {"lever_sliding", r.summary.lever_sliding}})
    if (std::isfinite(value) && !(value > 0)) refuse(field, value, "> 0 (or null)");
  for (const auto& [field, value] : {std::pair<const char*, double>{"phi", r.summary.phi},
                                     {"sliding_fraction", r.summary.sliding_fraction}})
    if (std::isfinite(value) && !(value >= 0 && value <= 1)) refuse(field, value, "a fraction in [0, 1] (or null)");
  for (const std::string& f : estimated_fields()) {
    r.estimates[f] = {get_double(j, f + "_error", source, false), get_double(j, f + "_drift", source, false), true,
                      get_double(j, f + "_correlation_time", source, false)};
    if (r.estimates[f].error < 0) refuse(f + "_error", r.estimates[f].error, ">= 0 (a standard error), or null");
  }
  // A row written before 2026-12-18 has its levers at the imposed shear rate: taken to the
  // measured one, as summarize now computes them from the same samples (to_measured_shear_rate).
  if (!j.contains("lever_shear_rate") || j["lever_shear_rate"] != "measured") {
    const double factor = to_measured_shear_rate(r.summary);
    if (std::isfinite(factor)) {
      for (const auto& [name, member] : double_fields())
        if (divides_by_shear_rate(name)) r.summary.*member *= factor, r.estimates[name].error *= factor;
      r.levers_converted = true;
    }
  }
  if (j.contains("errors_without_plateau") && j["errors_without_plateau"].is_array())
    for (const auto& f : j["errors_without_plateau"])
      if (f.is_string())
        if (const auto it = r.estimates.find(f.get<std::string>()); it != r.estimates.end()) it->second.plateau = false;
  r.stationarity_score = get_double(j, "stationarity_score", source, false);
  if (j.contains("seed") && j["seed"].is_number_unsigned()) r.seed = j["seed"].get<std::uint64_t>();
  if (j.contains("parameter_hash") && j["parameter_hash"].is_string()) r.parameter_hash = j["parameter_hash"];
  if (j.contains("code_version") && j["code_version"].is_string()) r.code_version = j["code_version"];
  if (j.contains("unfinished") && j["unfinished"].is_string()) r.unfinished = j["unfinished"];
  if (j.contains("mixed_parameters") && j["mixed_parameters"].is_string()) r.mixed_parameters = j["mixed_parameters"];
  if (j.contains("fit_ok") && !j["fit_ok"].is_null()) {  // (an empty CSV cell: no fit was made)
    DecorrelationFit f;
    f.ok = j["fit_ok"].is_boolean() && j["fit_ok"].get<bool>();
    if (j.contains("fit_status") && j["fit_status"].is_string()) f.status = j["fit_status"];
    f.eps_v = {{get_double(j, "eps_v", source, false), get_double(j, "eps_v_error", source, false)}};
    f.eta = {get_double(j, "eta", source, false), get_double(j, "eta_error", source, false)};
    f.nu = {get_double(j, "nu", source, false), get_double(j, "nu_error", source, false)};
    f.chi2_dof = get_double(j, "fit_chi2_dof", source, false);
    for (const auto& [field, value] : {std::pair<const char*, double>{"eps_v_error", f.eps_v[0].error},
                                       {"eta_error", f.eta.error}, {"nu_error", f.nu.error}})
      if (value < 0) refuse(field, value, ">= 0 (a standard error), or null");
    if (j.contains("fit_warnings") && j["fit_warnings"].is_array())
      for (const auto& w : j["fit_warnings"])
        if (w.is_string()) f.warnings.push_back(w);
    if (f.ok && !std::isfinite(f.eps_v[0].value))
      throw InputError(fmt::format("'{}': fit_ok is true but eps_v is missing", source));
    r.fit = f;
  }
  if (j.contains("correlation")) {
    const auto& c = j["correlation"];
    try {
      CorrelationCurve curve{c.at("eps").get<std::vector<double>>(), c.at("c_tilde").get<std::vector<double>>()};
      if (curve.eps.size() != curve.c_tilde.size()) throw InputError("lengths differ");
      // (A curve edited out of order fits to nonsense: eps_v = 5.7e-283 from one reversed.)
      for (std::size_t k = 0; k < curve.eps.size(); ++k) {
        if (!std::isfinite(curve.eps[k]) || !std::isfinite(curve.c_tilde[k]))
          throw InputError(fmt::format("entry {} is not finite", k));
        if (k == 0 ? curve.eps[0] < 0 : !(curve.eps[k] > curve.eps[k - 1]))
          throw InputError(fmt::format("eps is not increasing from 0 at entry {} ({})", k, curve.eps[k]));
      }
      r.correlation = curve;
    } catch (const std::exception& e) {
      throw InputError(fmt::format("'{}': malformed correlation curve ({})", source, e.what()));
    }
  }
  return r;
}

namespace {
constexpr const char* kWarningSeparator = "; ";  // between the entries of a list in a CSV cell
}  // namespace

std::vector<std::string> csv_columns() {
  std::vector<std::string> c;
  for (const auto& [name, member] : double_fields()) c.push_back(name);
  c.insert(c.end(), {"grains", "samples", "homogeneous"});
  for (const std::string& f : estimated_fields())
    c.push_back(f + "_error"), c.push_back(f + "_drift"), c.push_back(f + "_correlation_time");
  c.insert(c.end(), {"errors_without_plateau", "stationarity_score", "fit_ok", "fit_status", "eps_v", "eps_v_error", "eta", "eta_error", "nu",
                     "nu_error", "fit_chi2_dof", "fit_warnings", "lever_shear_rate", "seed", "parameter_hash",
                     "code_version", "source",
                     // (empty but for a run the filter rejects for them; a CSV without them reads as empty)
                     "unfinished", "mixed_parameters"});
  return c;
}

std::string to_csv_row(const RunRecord& r) {
  const nlohmann::json j = to_json(r);
  std::ostringstream out;
  bool first = true;
  for (const std::string& c : csv_columns()) {
    if (!first) out << ',';
    first = false;
    if (!j.contains(c) || j[c].is_null()) continue;
    const auto& v = j[c];
    if (v.is_boolean()) out << (v.get<bool>() ? "true" : "false");
    else if (v.is_number_float()) out << fmt_double(v.get<double>());
    else if (v.is_number()) out << v.dump();
    else {
      std::string s;
      if (v.is_array()) {  // (fit_warnings, errors_without_plateau: one cell, "; " between them)
        for (const auto& w : v)
          if (w.is_string()) s += (s.empty() ? "" : kWarningSeparator) + w.get<std::string>();
      } else {
        s = v.get<std::string>();
      }
      if (s.find_first_of(",\"\n") != std::string::npos) {
        std::string q = "\"";
        for (char ch : s) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
        s = q + "\"";
      }
      out << s;
    }
  }
  return out.str();
}

RunRecord record_from_csv(const std::vector<std::string>& header, const std::vector<std::string>& row,
                          const std::string& source) {
  if (row.size() != header.size())
    throw InputError(fmt::format("'{}': a row has {} cells, the header {}", source, row.size(), header.size()));
  nlohmann::json j;
  static const std::vector<std::string> known = csv_columns();
  for (std::size_t k = 0; k < header.size(); ++k) {
    const std::string& h = header[k];
    const std::string& v = row[k];
    if (std::find(known.begin(), known.end(), h) == known.end()) continue;  // (a user's own column, as JSON's keys)
    if (v.empty()) {
      j[h] = nullptr;
    } else if (h == "homogeneous" || h == "fit_ok") {
      if (v != "true" && v != "false") throw InputError(fmt::format("'{}': column {} is '{}', not true/false", source, h, v));
      j[h] = v == "true";
    } else if (h == "source" || h == "parameter_hash" || h == "code_version" || h == "fit_status" ||
               h == "lever_shear_rate" ||
               h == "unfinished" || h == "mixed_parameters") {
      j[h] = v;
    } else if (h == "fit_warnings" || h == "errors_without_plateau") {
      j[h] = nlohmann::json::array();
      for (std::size_t at = 0; at <= v.size();) {
        const std::size_t end = std::min(v.find(kWarningSeparator, at), v.size());
        j[h].push_back(v.substr(at, end - at));
        at = end + std::strlen(kWarningSeparator);
      }
    } else if (h == "seed") {
      std::uint64_t seed = 0;
      const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), seed);
      if (ec != std::errc() || end != v.data() + v.size())
        throw InputError(fmt::format("'{}': column seed is '{}', not a whole number in [0, 2^64)", source, v));
      j[h] = seed;
    } else {
      try {
        std::size_t used = 0;
        j[h] = std::stod(v, &used);
        if (used != v.size()) throw std::invalid_argument(v);
      } catch (const std::exception&) {
        throw InputError(fmt::format("'{}': column {} is '{}', not a number", source, h, v));
      }
    }
  }
  return record_from_json(j, source);
}

}  // namespace granflow::analyze
