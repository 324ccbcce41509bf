#include "report.hpp"

#include <fmt/format.h>

#include <fstream>
#include <sstream>

#include "commands.hpp"
#include "granflow/version.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {

void write(const fs::path& file, const std::string& text) {
  std::ofstream out(file);
  out << text;
  if (!out) throw std::runtime_error(fmt::format("cannot write '{}'", file.string()));
}

std::string provenance(const std::vector<RunRecord>& runs) {
  std::ostringstream o;
  o << fmt::format("Made by granflow analyze {} ({}).\n\n", kVersion, kGitCommit);
  // (The rest of a run's parameters, the strains and the time step, are in its run.ini, which
  // the parameter hash identifies.)
  o << "| run | mu_p | I target | Delta | e | N | seed | strain the samples cover (samples) | parameter hash | code that ran it "
       "|\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (const RunRecord& r : runs)
    o << fmt::format("| {} | {} | {:.4g} | {:.4g} | {} | {} | {} | {:.4g} ({}) | {} | {} |\n", r.source, r.summary.mu_p,
                     r.summary.inertial_number_target, r.summary.delta, r.summary.restitution, r.summary.grains, r.seed,
                     r.summary.strain, r.summary.samples, r.parameter_hash.empty() ? "—" : r.parameter_hash,
                     r.code_version.empty() ? "—" : r.code_version);
  return o.str();
}

}  // namespace

void write_report(const std::vector<RunRecord>& all, const fs::path& dir, const ReportOptions& o) {
  TableOptions tables = o.tables;
  const std::vector<RunRecord> kept = kept_runs(all, o.filter, o.include_rejected, &tables.left_out_mu_p);
  write(dir / "summary.json", render_summary(all, "json"));
  write(dir / "summary.csv", render_summary(all, "csv"));
  write(dir / "summary.txt", render_summary(all, "table"));
  write(dir / "filter.txt", render_filter(all, o.filter, false));
  bool curves = !kept.empty();
  for (const RunRecord& r : kept) curves = curves && r.correlation.has_value();
  if (curves) {
    write(dir / "fits.txt", render_fits(kept, o.tables.fit, false, false));
    write(dir / "collapse.txt", render_fits(kept, o.tables.fit, true, false));
  }
  write(dir / "exponents.txt", render_exponents(kept, o.tables.exponents, false));
  write(dir / "exponents.json", render_exponents(kept, o.tables.exponents, true));
  write(dir / "phase.txt", render_phase(kept, false));
  for (const char* format : {"md", "csv", "tex"}) {
    TableOptions t = tables;
    t.format = format;
    write(dir / fmt::format("table1.{}", format), render_table1(kept, t));
    write(dir / fmt::format("table2.{}", format), render_table2(kept, t));
  }
  fs::create_directory(dir / "plots");
  const std::vector<std::string> pngs = write_plots(kept, dir / "plots", o.plots);
  write(dir / "provenance.md", provenance(kept));

  std::ostringstream idx;
  idx << "# granflow analysis report\n\n";
  idx << fmt::format("{} runs read, {} enter the tables ({}).\n\n", all.size(), kept.size(),
                     o.include_rejected ? "rejected runs included on request" : "runs that pass the homogeneity filter");
  if (!o.notes.empty()) {  // (what analyze said on stderr about the inputs, kept with the report)
    idx << "Notes on the inputs:\n\n";
    for (const std::string& note : o.notes) idx << "- " << note << "\n";
    idx << "\n";
  }
  TableOptions md = tables;
  md.format = "md";
  idx << "## Table I\n\n" << render_table1(kept, md) << "\n[md](table1.md) · [csv](table1.csv) · [tex](table1.tex)\n\n";
  idx << "## Table II\n\n" << render_table2(kept, md) << "\n[md](table2.md) · [csv](table2.csv) · [tex](table2.tex)\n\n";
  idx << "Both tables come from the runs listed under Provenance below.\n\n";
  idx << "## Details\n\n- [summary](summary.txt) ([json](summary.json), [csv](summary.csv))\n"
      << "- [homogeneity filter](filter.txt)\n";
  if (curves) idx << "- [per-run fits](fits.txt), [collapse fits](collapse.txt)\n";
  idx << "- [exponents](exponents.txt) ([json](exponents.json))\n- [phase boundary](phase.txt)\n\n";
  idx << "## Pictures\n\n";
  for (const std::string& p : pngs) idx << fmt::format("![{0}](plots/{0})\n\n", p);
  idx << "## Provenance\n\n" << provenance(kept);
  write(dir / "index.md", idx.str());
}

}  // namespace granflow::analyze
