#include "tables.hpp"

#include <algorithm>

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "error.hpp"

#ifndef GRANFLOW_SOURCE_DIR
#define GRANFLOW_SOURCE_DIR "."
#endif

namespace granflow::analyze {

namespace fs = std::filesystem;

fs::path default_paper_dir() { return fs::path(GRANFLOW_SOURCE_DIR) / "data" / "paper"; }

namespace {

std::vector<std::vector<std::string>> read_csv(const fs::path& file, std::size_t columns) {
  std::ifstream in(file);
  if (!in) throw InputError(fmt::format("'{}': cannot read the paper's table", file.string()));
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream s(line);
    for (std::string c; std::getline(s, c, ',');) cells.push_back(c);
    if (!line.empty() && line.back() == ',') cells.push_back("");
    if (cells.size() != columns)
      throw InputError(fmt::format("'{}': a row has {} cells, expected {}", file.string(), cells.size(), columns));
    rows.push_back(cells);
  }
  return rows;
}

bool same_mu_p(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(a)); }

std::vector<RunRecord> runs_at(const std::vector<RunRecord>& runs, double mu_p) {
  std::vector<RunRecord> out;
  for (const RunRecord& r : runs)
    if (same_mu_p(r.summary.mu_p, mu_p)) out.push_back(r);
  return out;
}

// Why a row of a table has no runs: none at its mu_p, or the filter left out all of them.
std::string no_runs(const TableOptions& o, double mu_p) {
  const auto left_out = std::count_if(o.left_out_mu_p.begin(), o.left_out_mu_p.end(),
                                      [&](double m) { return same_mu_p(m, mu_p); });
  if (left_out == 0) return "no runs at this mu_p";
  return fmt::format("the filter left out {} run{} at this mu_p: analyze filter says why", left_out,
                     left_out == 1 ? "" : "s");
}

// A CSV row's status: "ok", why there are no runs (no fit was tried), or why the fit failed.
std::string csv_status(bool ok, bool no_runs_here, const std::string& status) {
  return ok ? "ok" : no_runs_here ? status : "failed: " + status;
}

struct Cell {
  std::string text, value, error, status;
  int runs = 0;
};

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::string tex_escape(std::string s) {
  std::string out;
  for (char c : s) {
    if (c == '_' || c == '%' || c == '&' || c == '#') out += '\\';
    if (c == '~') {
      out += "$\\sim$";
      continue;
    }
    if (c == '^') {
      out += "\\^{}";
      continue;
    }
    out += c;
  }
  return out;
}

std::string render(const Table& t, const std::string& format, const std::string& caption) {
  std::ostringstream o;
  if (format == "md") {
    o << "**" << caption << "**\n\n|";
    for (const auto& h : t.header) o << ' ' << h << " |";
    o << "\n|";
    for (std::size_t k = 0; k < t.header.size(); ++k) o << "---|";
    o << '\n';
    for (const auto& r : t.rows) {
      o << '|';
      for (const auto& c : r) o << ' ' << c << " |";
      o << '\n';
    }
  } else if (format == "csv") {
    auto quote = [](const std::string& s) {
      if (s.find_first_of(",\"") == std::string::npos) return s;
      std::string q = "\"";
      for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
      return q + "\"";
    };
    for (std::size_t k = 0; k < t.header.size(); ++k) o << (k ? "," : "") << quote(t.header[k]);
    o << '\n';
    for (const auto& r : t.rows) {
      for (std::size_t k = 0; k < r.size(); ++k) o << (k ? "," : "") << quote(r[k]);
      o << '\n';
    }
  } else if (format == "tex") {
    o << "\\begin{table}\n\\begin{tabular}{|" << std::string(t.header.size(), 'c') << "|}\n\\hline\n";
    for (std::size_t k = 0; k < t.header.size(); ++k) o << (k ? " & " : "") << tex_escape(t.header[k]);
    o << " \\\\\n\\hline\n";
    for (const auto& r : t.rows) {
      for (std::size_t k = 0; k < r.size(); ++k) {
        const std::string& c = r[k];
        o << (k ? " & " : "") << (c.find("\\pm") != std::string::npos ? c : tex_escape(c));
      }
      o << " \\\\\n";
    }
    o << "\\hline\n\\end{tabular}\n\\caption{" << tex_escape(caption) << "}\n\\end{table}\n";
  } else {
    throw InputError(fmt::format("unknown table format '{}' (md, csv or tex)", format));
  }
  return o.str();
}

}  // namespace

std::vector<PaperTable1Row> read_paper_table1(const fs::path& file) {
  std::vector<PaperTable1Row> out;
  for (const auto& c : read_csv(file, 6)) out.push_back({c[0], std::stod(c[1]), c[2], c[3], c[4], c[5]});
  return out;
}

std::vector<PaperTable2Row> read_paper_table2(const fs::path& file) {
  std::vector<PaperTable2Row> out;
  for (const auto& c : read_csv(file, 2)) out.push_back({std::stod(c[0]), c[1]});
  return out;
}

std::pair<std::string, std::string> value_and_error(double value, double error) {
  if (!std::isfinite(value)) return {"—", ""};
  if (!std::isfinite(error) || error <= 0) return {fmt::format("{:.3g}", value), ""};
  const int decimals = std::max(0, 1 - static_cast<int>(std::floor(std::log10(error))));
  return {fmt::format("{:.{}f}", value, decimals), fmt::format("{:.{}f}", error, decimals)};
}

std::string format_with_error(double value, double error, bool tex) {
  const auto [v, e] = value_and_error(value, error);
  if (e.empty()) return v;
  return tex ? fmt::format("${} \\pm {}$", v, e) : fmt::format("{} ± {}", v, e);
}

std::string render_table1(const std::vector<RunRecord>& runs, const TableOptions& o) {
  const bool tex = o.format == "tex", csv = o.format == "csv";
  Table t;
  t.header = csv ? std::vector<std::string>{"regime", "mu_p", "relation", "prediction", "paper", "ours", "ours_error",
                                            "runs", "status"}
                 : std::vector<std::string>{"regime", "mu_p", "relation", "prediction", "paper", "ours", "runs"};
  for (const PaperTable1Row& p : read_paper_table1(o.paper_dir / "table1.csv")) {
    ExponentOptions eo = o.exponents;
    eo.regime = p.regime;
    const std::vector<RunRecord> at = runs_at(runs, p.mu_p);
    const ExponentSet e = exponents_for(at, eo);
    double v = std::nan(""), err = std::nan("");
    int n = 0;
    bool ok = false;
    std::string status;
    if (p.exponent == "alpha_mu") {
      v = e.alpha_mu.exponent, err = e.alpha_mu.error, n = e.alpha_mu.points, ok = e.alpha_mu.ok, status = e.alpha_mu.status;
    } else {
      const PowerLawFit& f = p.exponent == "b" ? e.b : p.exponent == "c" ? e.c : e.d;
      v = f.exponent, err = f.error, n = f.points, ok = f.ok, status = f.status;
    }
    if (!ok) v = err = std::nan("");
    const bool no_runs_here = at.empty();
    if (no_runs_here) status = no_runs(o, p.mu_p);
    std::vector<std::string> row = {p.regime, fmt::format("{}", p.mu_p), p.relation, p.prediction,
                                    fmt::format("{} = {}", p.exponent, p.measured)};
    if (csv) {
      row[4] = p.measured;
      row.push_back(std::isfinite(v) ? fmt::format("{:.6g}", v) : "");
      row.push_back(std::isfinite(err) ? fmt::format("{:.3g}", err) : "");
      row.push_back(std::to_string(n));
      row.push_back(csv_status(ok, no_runs_here, status));
    } else {
      row.push_back(ok ? format_with_error(v, err, tex) : (tex ? "--" : "— (" + status + ")"));
      row.push_back(std::to_string(n));
    }
    t.rows.push_back(row);
  }
  return render(t, o.format, "Table I: scaling exponents per regime (paper beside ours)");
}

std::string render_table2(const std::vector<RunRecord>& runs, const TableOptions& o) {
  const bool tex = o.format == "tex", csv = o.format == "csv";
  Table t;
  t.header = csv ? std::vector<std::string>{"mu_p", "paper_eta", "eta", "eta_error", "runs", "status"}
                 : std::vector<std::string>{"mu_p", "paper eta", "our eta (collapse)", "runs"};
  for (const PaperTable2Row& p : read_paper_table2(o.paper_dir / "table2.csv")) {
    std::vector<CorrelationCurve> curves;
    const auto at = runs_at(runs, p.mu_p);
    for (const RunRecord& r : at)
      if (r.correlation) curves.push_back(*r.correlation);
    DecorrelationFit f;
    if (curves.empty()) f.status = at.empty() ? no_runs(o, p.mu_p) : "no runs with a correlation curve";
    else f = fit_collapse(curves, o.fit);
    const int n = static_cast<int>(curves.size());
    if (csv) {
      t.rows.push_back({fmt::format("{}", p.mu_p), p.eta, f.ok ? fmt::format("{:.6g}", f.eta.value) : "",
                        f.ok ? fmt::format("{:.3g}", f.eta.error) : "", std::to_string(n),
                        csv_status(f.ok, at.empty(), f.status)});
    } else {
      t.rows.push_back({fmt::format("{}", p.mu_p), p.eta,
                        f.ok ? format_with_error(f.eta.value, f.eta.error, tex) : (tex ? "--" : "— (" + f.status + ")"),
                        std::to_string(n)});
    }
  }
  return render(t, o.format, "Table II: exponent eta of the fit of C(eps)/C(0) (paper beside ours)");
}

}  // namespace granflow::analyze
