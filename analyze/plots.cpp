#include "plots.hpp"

#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "exponents.hpp"
#include "phase_boundary.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {

struct Series {
  std::string title;
  std::vector<std::vector<double>> rows;  // x, y[, y error]
};

struct Plot {
  std::string name, xlabel, ylabel;
  bool logx = false, logy = false;
  std::string style = "linespoints";
  std::vector<Series> series;
  std::string why_empty = "no run has the values";  // (said when it has nothing to draw)
  std::string left_out = "";  // the runs a log axis cannot show, said in the picture's title
};

std::string quote(const std::string& s) {
  std::string q;
  for (char c : s) q += c == '"' ? std::string("\\\"") : std::string(1, c);
  return "\"" + q + "\"";
}

// Writes NAME.dat and appends the plot to the script; returns false when there is nothing to plot.
bool emit(const Plot& p, const fs::path& dir, std::ostringstream& script) {
  std::vector<const Series*> nonempty;
  for (const Series& s : p.series)
    if (!s.rows.empty()) nonempty.push_back(&s);
  if (nonempty.empty()) return false;
  std::ofstream dat(dir / (p.name + ".dat"));
  dat << "# columns: " << p.xlabel << ", " << p.ylabel
      << (nonempty.front()->rows.front().size() >= 3 ? ", its standard error" : "") << '\n';  // (no blank line: gnuplot's index counts blocks)
  for (const Series* s : nonempty) {
    dat << "# " << s->title << '\n';
    for (const auto& r : s->rows) {
      for (std::size_t k = 0; k < r.size(); ++k) dat << (k ? " " : "") << fmt::format("{:.10g}", r[k]);
      dat << '\n';
    }
    dat << "\n\n";
  }
  script << "set output " << quote(p.name + ".png") << "\nunset logscale\n";
  if (p.logx) script << "set logscale x\n";
  if (p.logy) script << "set logscale y\n";
  script << "set title " << quote(p.left_out) << "\n";
  script << "set xlabel " << quote(p.xlabel) << "\nset ylabel " << quote(p.ylabel) << "\nplot ";
  for (std::size_t k = 0; k < nonempty.size(); ++k) {
    const bool err = nonempty[k]->rows.front().size() >= 3;
    const std::string err_style = p.style == "linespoints" ? "yerrorlines" : "yerrorbars";
    script << (k ? ", \\\n     " : "") << quote(p.name + ".dat") << " index " << k << " using 1:2"
           << (err ? ":3 with " + err_style : " with " + p.style) << " title " << quote(nonempty[k]->title);
  }
  script << "\n\n";
  return true;
}

std::string mu_p_title(double m) { return fmt::format("mu_p = {}", m); }

}  // namespace

std::vector<std::string> write_plots(const std::vector<RunRecord>& runs, const fs::path& dir, const PlotOptions& o,
                                     std::vector<std::string>* not_drawn) {
  std::vector<Plot> plots;
  const auto groups = group_by_mu_p(runs);

  Plot ct{"c_tilde", "strain eps", "C~(eps)", true, false, "lines", {}};
  Plot col{"collapse", "eps / eps_v", "C~(eps)", true, false, "lines", {}};
  Plot lever{"lever", "I", "L", true, true, "linespoints", {}};
  Plot epsv{"eps_v", "I", "eps_v", true, true, "linespoints", {}};
  Plot chi{"chi", "I", "chi (sliding fraction)", true, true, "linespoints", {}};
  Plot mu{"mu", "I", "mu", true, false, "linespoints", {}};
  Plot phi{"phi", "I", "phi", true, false, "linespoints", {}};
  Plot ratio{"dissipation_ratio", "mu_p", "D_slid / D_coll", true, true, "points", {}};
  Plot phase{"phase_diagram", "mu_p", "I", true, true, "points", {}};
  Series frictionless{"frictionless runs", {}}, sliding{"sliding runs", {}}, rolling{"rolling runs", {}},
      boundary{"I_c (D_slid = D_coll)", {}}, all_ratio{"runs", {}};

  const auto err = [](double e) { return std::isfinite(e) ? e : 0.0; };  // (an error bar of 0 where unknown)
  for (const auto& g : groups) {
    const std::string title = mu_p_title(g.front().summary.mu_p);
    std::vector<CorrelationCurve> curves;
    std::vector<const RunRecord*> with_curve;
    Series sl{title, {}}, se{title, {}}, sc{title, {}}, sm{title, {}}, sp{title, {}};
    for (const RunRecord& r : g) {
      const double i = r.summary.inertial_number;
      if (r.correlation) {
        Series s{fmt::format("mu_p = {}, I = {:.3g}", r.summary.mu_p, i), {}};
        for (std::size_t k = 1; k < r.correlation->eps.size(); ++k)
          s.rows.push_back({r.correlation->eps[k], r.correlation->c_tilde[k]});
        ct.series.push_back(s);
        curves.push_back(*r.correlation);
        with_curve.push_back(&r);
      }
      // Each point with its standard error (block averages; eps_v: the fit's).
      sl.rows.push_back({i, r.summary.lever, err(r.error("lever"))});
      if (std::isfinite(r.eps_v())) se.rows.push_back({i, r.eps_v(), err(r.eps_v_error())});
      if (r.summary.sliding_fraction > 0)
        sc.rows.push_back({i, r.summary.sliding_fraction, err(r.error("sliding_fraction"))});
      sm.rows.push_back({i, r.summary.mu, err(r.error("mu"))});
      sp.rows.push_back({i, r.summary.phi, err(r.error("phi"))});
      if (r.summary.mu_p > 0) {
        if (r.summary.dissipation_ratio > 0)
          all_ratio.rows.push_back({r.summary.mu_p, r.summary.dissipation_ratio, err(r.error("dissipation_ratio"))});
        const std::string reg = regime_of(r);
        (reg == "sliding" ? sliding : reg == "rolling" ? rolling : frictionless).rows.push_back({r.summary.mu_p, i});
      }
    }
    lever.series.push_back(sl);
    epsv.series.push_back(se);
    chi.series.push_back(sc);
    mu.series.push_back(sm);
    phi.series.push_back(sp);
    if (!curves.empty()) {
      const DecorrelationFit f = fit_collapse(curves, o.fit);
      if (f.ok)
        for (std::size_t c = 0; c < curves.size(); ++c) {
          Series s{fmt::format("mu_p = {}, I = {:.3g}", with_curve[c]->summary.mu_p, with_curve[c]->summary.inertial_number), {}};
          for (std::size_t k = 1; k < curves[c].eps.size(); ++k)
            s.rows.push_back({curves[c].eps[k] / f.eps_v[c].value, curves[c].c_tilde[k]});
          col.series.push_back(s);
        }
    }
    if (g.front().summary.mu_p > 0)
      for (const BoundaryPoint& b : phase_boundary(g))
        if (b.found) boundary.rows.push_back({b.mu_p, b.i_c, err(b.i_c_error)});
  }
  ct.why_empty = "no run has a correlation curve: a CSV summary carries none";
  col.why_empty = "no collapse fit succeeded, or no curves";
  epsv.why_empty = "no run has a good decorrelation fit";
  chi.why_empty = "no run has sliding contacts";
  ratio.why_empty = phase.why_empty = "no frictional run (mu_p > 0)";
  // (Log axes cannot show mu_p = 0 or chi = 0: the pictures say which runs they leave out.)
  std::size_t frictionless_runs = 0, without_sliding = 0;
  for (const RunRecord& r : runs) frictionless_runs += r.summary.mu_p == 0, without_sliding += !(r.summary.sliding_fraction > 0);
  if (frictionless_runs > 0)
    ratio.left_out = phase.left_out = fmt::format("not shown: the {} run{} at mu_p = 0 (log axis)", frictionless_runs,
                                                  frictionless_runs == 1 ? "" : "s");
  if (without_sliding > 0)
    chi.left_out = fmt::format("not shown: {} run{} without sliding contacts, chi = 0 or undefined (log axis)",
                               without_sliding, without_sliding == 1 ? "" : "s");
  if (runs.empty())  // (the reasons above are of runs that lack something; here there are none)
    for (Plot* p : {&ct, &col, &lever, &epsv, &chi, &ratio, &mu, &phi, &phase}) p->why_empty = "no runs (none passed the filter)";
  ratio.series.push_back(all_ratio);
  phase.series = {frictionless, sliding, rolling, boundary};

  std::ostringstream script;
  script << "set terminal pngcairo size 900,650 noenhanced font 'sans,11'\nset key outside right\nset grid\n\n";
  std::vector<std::string> written;
  for (const Plot* p : {&ct, &col, &lever, &epsv, &chi, &ratio, &mu, &phi, &phase})
    if (emit(*p, dir, script)) written.push_back(p->name + ".png");
    else if (not_drawn) not_drawn->push_back(fmt::format("{}.png ({})", p->name, p->why_empty));
  {
    std::ofstream gp(dir / "plots.gp");
    gp << script.str();
  }
  if (written.empty()) return written;
  const std::string cmd = fmt::format("cd '{}' && {} plots.gp > gnuplot.log 2>&1", dir.string(), o.gnuplot);
  const int rc = std::system(cmd.c_str());
  if (rc != 0) {
    std::ifstream log(dir / "gnuplot.log");
    std::stringstream b;
    b << log.rdbuf();
    throw std::runtime_error(fmt::format("gnuplot failed (status {}): {}", rc, b.str()));
  }
  for (const std::string& w : written)
    if (!fs::exists(dir / w)) throw std::runtime_error(fmt::format("gnuplot wrote no '{}'", w));
  return written;
}

}  // namespace granflow::analyze
