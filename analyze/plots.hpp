#pragma once
// PNG pictures through gnuplot (pngcairo): C~ against eps and against eps/eps_v (the collapse),
// L, eps_v and chi against I, D_slid/D_coll against mu_p, mu(I), phi(I) and the phase diagram;
// log axes where the paper uses them. The data and the gnuplot script are written beside the
// pictures so that each can be redrawn by hand.
#include <filesystem>
#include <string>
#include <vector>

#include "decorrelation_fit.hpp"
#include "run_record.hpp"

namespace granflow::analyze {

struct PlotOptions {
  FitOptions fit;
  std::string gnuplot = "gnuplot";
};

// Writes into `dir` (which exists); returns the PNG file names written, and in `not_drawn` (if
// given) those left out for having nothing to draw, each with why ("eps_v.png (no run has a good
// decorrelation fit)").
// Throws on a gnuplot failure.
std::vector<std::string> write_plots(const std::vector<RunRecord>& runs, const std::filesystem::path& dir,
                                     const PlotOptions& o,
                                     std::vector<std::string>* not_drawn = nullptr);

}  // namespace granflow::analyze
