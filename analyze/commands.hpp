#pragma once
// The text each `analyze` subcommand prints (DESIGN.md §9), as functions of already loaded run
// records, so that `report` can write the same text into its folder and tests can call them.
#include <string>
#include <vector>

#include "autocorrelation.hpp"
#include "decorrelation_fit.hpp"
#include "exponents.hpp"
#include "homogeneity.hpp"
#include "run_record.hpp"

namespace granflow::analyze {

// "table" (aligned text), "json" or "csv".
std::string render_summary(const std::vector<RunRecord>& runs, const std::string& format);
// CSV with a commented header: eps, C, C_tilde, origins.
std::string render_autocorr(const AutocorrResult& r, const std::string& source);
// Per-run fits (from the records' correlation curves) or one collapse fit per mu_p.
std::string render_fits(const std::vector<RunRecord>& runs, const FitOptions& o, bool collapse, bool json);
std::string render_filter(const std::vector<RunRecord>& runs, const FilterOptions& o, bool json);
std::string render_exponents(const std::vector<RunRecord>& runs, const ExponentOptions& o, bool json);
std::string render_phase(const std::vector<RunRecord>& runs, bool json);

}  // namespace granflow::analyze
