#include "inputs.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <tuple>

#include <nlohmann/json.hpp>

#include "block_average.hpp"
#include "error.hpp"
#include "parameter_options.hpp"
#include "run_directory.hpp"
#include "sealed_data.hpp"
#include "text.hpp"
#include "trajectory_blocks.hpp"

namespace granflow::analyze {

namespace fs = std::filesystem;

namespace {
constexpr const char* kNoSamplesYet = "no production samples yet";
}  // namespace

fs::path run_directory_of(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(fmt::format("'{}' does not exist", path.string()));
  // (A link to a trajectory.h5, or a directory holding one: the run is the link's target's
  // directory, where its segments, run.ini and status are.)
  const fs::path file = trajectory_file(path);
  if (fs::is_directory(path, ec) && file == path / kTrajectoryFile) return path;
  return file.has_parent_path() ? file.parent_path() : fs::path(".");
}

void add_estimates(RunRecord& r, const ObservableSeries& series) {
  double worst = std::nan("");
  for (const std::string& f : estimated_fields()) {
    Estimate e;
    std::vector<double> x;
    BlockError b;
    if (f == "dissipation_ratio") {
      b = block_error_ratio(series["dissipation_sliding"], series["dissipation_collisional"]);
      std::vector<double> ratio;
      for (std::size_t k = 0; k < series.samples(); ++k)
        ratio.push_back(series["dissipation_sliding"][k] / series["dissipation_collisional"][k]);
      e.drift = stationarity_score(ratio);
    } else {
      // Every other estimated field is the mean of the observable of the same name (the levers
      // taken to the measured shear rate, as summarize does).
      x = series[f];
      b = block_error(x);
      if (divides_by_shear_rate(f)) b.error *= to_measured_shear_rate(r.summary);
      e.drift = stationarity_score(x);
    }
    e.error = b.error;
    e.plateau = b.plateau();
    e.correlation_time = b.correlation_time;
    if (std::isfinite(e.drift) && !(std::abs(e.drift) <= worst)) worst = std::abs(e.drift);
    r.estimates[f] = e;
  }
  r.stationarity_score = worst;
}

// The changes of a parameter history (Checkpoint::parameter_history) that some of the samples
// precede, as "mu-p 0.3 -> 0.5 at step 12345"; empty if none. A sample at a step up to the
// change's was taken with the old values. (The history's stage does not tell: the checkpoint at
// the pre-strain's end is already in production, before any sample.)
std::string changes_during_production(const std::string& history, const ObservableSeries& series) {
  std::string out;
  if (series.samples() == 0) return out;
  for (const RecordedChange& c : recorded_changes(history))
    if (series.step.front() <= c.step)
      out += fmt::format("{}{} {} -> {} at step {}", out.empty() ? "" : ", ", c.change.key, c.change.before,
                         c.change.after, c.step);
  return out;
}

void verify_run_data(const fs::path& dir, const TrajectoryReader& reader,
                     const std::function<void(const std::string&, double)>& progress) {
  // (Its progress through the hook asked before each segment: the line is the caller's.)
  const std::size_t segments = reader.segment_frames().size();
  std::size_t checked = 0;
  const auto tell = [&] {
    if (progress) progress("", static_cast<double>(checked++) / static_cast<double>(std::max<std::size_t>(1, segments)));
    return false;
  };
  const SealedDataVerdict v =
      verify_sealed_segments(dir, reader.segment_frames(), reader.segment_samples(), "", tell);
  if (!v.ok())
    throw InputError(fmt::format("'{}': {}; or give --no-verify to analyse the run as it is", dir.string(), v.problem()));
}

std::string short_curve_warning(const RunRecord& r, const FitOptions& o) {
  if (r.summary_file.empty() || !r.correlation || r.correlation->eps.size() < 2) return {};
  const std::vector<double>& eps = r.correlation->eps;
  if (eps.back() + 1.5 * (eps[1] - eps[0]) >= o.max_strain) return {};
  return fmt::format("the curve stored in '{}' reaches eps = {:.4g}, short of --max-strain {}: the fit covers that "
                     "range only (give the run directory to fit further)",
                     r.summary_file, eps.back(), o.max_strain);
}

RunRecord load_run(const fs::path& path, const LoadOptions& o) {
  const fs::path dir = run_directory_of(path);
  RunRecord r;
  r.source = path.string();
  try {
    if (o.progress) o.progress->update(o.at);
    const TrajectoryBlocks reader(path);  // first: a bad trajectory is named before run.ini
    if (o.verify)
      verify_run_data(dir, reader.reader(),
                      o.progress ? o.progress->reporter(o.at, "verifying") : std::function<void(const std::string&, double)>{});
    const Parameters p = run_dir::read_parameters(dir);
    const ObservableSeries series = reader.reader().observables();
    if (series.samples() == 0) throw InputError(kNoSamplesYet);
    r.summary = summarize(p, series);
    add_estimates(r, series);
    r.seed = p.seed;
    r.parameter_hash = parameter_hash(p);
    r.code_version = reader.creator_version();
    // Whether it finished: its status.json says; without one that can be read (a copy without
    // it, or damaged), whether its samples cover the production strain run.ini asks for: they
    // lie one interval apart up to its end, so a finished run's end less than one interval short
    // of it, and one a sample short a whole interval or more.
    std::string status_problem;
    if (fs::exists(dir / run_dir::kStatus)) {
      try {
        const nlohmann::json status = run_dir::read_status(dir);
        if (status["finished"] == false) {
          // (Running or stopped, where this machine can tell: its lock, for a run written here.)
          const std::optional<bool> held = run_dir::lock_held(dir);
          const std::string state = held == true ? "still running (a process holds its lock)"
                                    : held == false && run_dir::written_here(status)
                                        ? fmt::format("stopped: sim resume {} continues it", shell_word(dir.string()))
                                        : fmt::format("still running, or stopped: sim resume {} continues it",
                                                      shell_word(dir.string()));
          r.unfinished = fmt::format("stage {}, {} samples so far; {}", status["stage"].get<std::string>(),
                                     series.samples(), state);
        }
      } catch (const InputError& e) {
        status_problem = fmt::format("its status.json cannot be read ({})", e.what());
      }
    } else {
      status_problem = "it has no status.json";
    }
    const double covered = r.summary.strain, interval = covered / static_cast<double>(series.samples());
    if (!status_problem.empty() && !(covered + interval * (1 - 1e-6) >= p.production_strain))
      r.unfinished = fmt::format("{}, and its {} samples cover a production strain of {:.4g} of the {} its run.ini asks "
                                 "for; stopped, or still running: sim resume {} continues it",
                                 status_problem, series.samples(), covered, p.production_strain, shell_word(dir.string()));
    r.mixed_parameters = changes_during_production(reader.reader().parameter_history(), series);
    if (o.correlate && reader.frames() >= 3) {
      AutocorrOptions ao = o.autocorr;
      if (o.progress) ao.on_progress = o.progress->reporter(o.at, "C(eps)");
      const AutocorrResult c = autocorrelate_run(reader, ao);
      CorrelationCurve curve;
      for (std::size_t k = 0; k < c.eps.size() && c.eps[k] <= o.fit.max_strain * (1 + 1e-12); ++k) {
        curve.eps.push_back(c.eps[k]);
        curve.c_tilde.push_back(c.c_tilde[k]);
      }
      r.correlation = curve;
      r.fit = fit_decorrelation(curve, o.fit);
    }
  } catch (const InputError& e) {
    const std::string msg = e.what();
    throw InputError(msg.find(path.string()) != std::string::npos || msg.find(dir.string()) != std::string::npos
                         ? msg
                         : fmt::format("'{}': {}", path.string(), msg));
  } catch (const std::exception& e) {
    // HDF5 and file system errors on input are bad input, named with the file.
    const std::string msg = e.what();
    throw InputError(msg.find(dir.string()) != std::string::npos ? msg : fmt::format("'{}': {}", path.string(), msg));
  }
  return r;
}

namespace {

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  bool quoted = false;
  for (std::size_t k = 0; k < line.size(); ++k) {
    const char c = line[k];
    if (quoted) {
      if (c == '"' && k + 1 < line.size() && line[k + 1] == '"') cell += '"', ++k;
      else if (c == '"') quoted = false;
      else cell += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      cells.push_back(cell);
      cell.clear();
    } else if (c != '\r') {
      cell += c;
    }
  }
  cells.push_back(cell);
  return cells;
}

}  // namespace

std::vector<RunRecord> load_summary_file(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(fmt::format("'{}': cannot be read", path.string()));
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string text = buf.str();
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw InputError(fmt::format("'{}' is empty", path.string()));
  if (const std::size_t bad = first_invalid_utf8(text); bad != std::string::npos)
    throw InputError(fmt::format("'{}' is not UTF-8 text (line {}, byte {})", path.string(),
                                 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(bad), '\n'), bad));
  std::vector<RunRecord> out;
  const std::string name = path.string();
  if (path.extension() == ".json") {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
      throw InputError(fmt::format("'{}' is not valid JSON: {}", name, e.what()));
    }
    if (j.is_object() && j.contains("runs")) j = j["runs"];
    if (j.is_object()) j = nlohmann::json::array({j});
    if (!j.is_array()) throw InputError(fmt::format("'{}': expected an array of summary rows", name));
    // (A bad row is named by its place and run: the message alone does not say which of many.)
    const auto row_of = [](const nlohmann::json& row, std::size_t k) {
      return row.is_object() && row.contains("source") && row["source"].is_string()
                 ? fmt::format("row {}, run {}", k + 1, row["source"].get<std::string>())
                 : fmt::format("row {}", k + 1);
    };
    for (std::size_t k = 0; k < j.size(); ++k) {
      try {
        out.push_back(record_from_json(j[k], name));
      } catch (const InputError& e) {
        throw InputError(fmt::format("{} ({})", e.what(), row_of(j[k], k)));
      }
    }
  } else {
    std::istringstream lines(text);
    std::string line, header_line;
    std::getline(lines, header_line);
    const std::vector<std::string> header = split_csv_line(header_line);
    for (const char* required : {"mu_p", "inertial_number", "homogeneous"})
      if (std::find(header.begin(), header.end(), required) == header.end())
        throw InputError(fmt::format("'{}': not a summary CSV (no column '{}')", name, required));
    // (A column named twice is ambiguous: the last one would win, a hand-made 'mu' over ours.)
    for (std::size_t a = 0; a < header.size(); ++a)
      for (std::size_t b = a + 1; b < header.size(); ++b)
        if (!header[a].empty() && header[a] == header[b])
          throw InputError(fmt::format("'{}': column '{}' is named twice (columns {} and {})", name, header[a], a + 1, b + 1));
    for (int number = 2; std::getline(lines, line); ++number) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      const std::vector<std::string> cells = split_csv_line(line);
      if (cells == header) continue;  // (the header again: two summaries appended into one file)
      try {
        out.push_back(record_from_csv(header, cells, name));
      } catch (const InputError& e) {
        throw InputError(fmt::format("{} (line {})", e.what(), number));
      }
    }
  }
  if (out.empty()) throw InputError(fmt::format("'{}' holds no summary rows", name));
  return out;
}

std::vector<std::string> drop_repeated_runs(std::vector<RunRecord>& runs, const std::vector<std::string>& origins) {
  const auto same_bits = [](double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); };
  // (The same samples, bit for bit, by the means of a few observables, which are finite.)
  const auto same_samples = [&](const Summary& x, const Summary& y) {
    return x.samples > 0 && x.samples == y.samples && std::isfinite(x.mu) && same_bits(x.mu, y.mu) &&
           same_bits(x.phi, y.phi) && same_bits(x.lever, y.lever) && same_bits(x.sliding_fraction, y.sliding_fraction) &&
           same_bits(x.dissipation_ratio, y.dissipation_ratio);
  };
  const auto same_system = [](const RunRecord& a, const RunRecord& b) {
    const Summary &x = a.summary, &y = b.summary;
    return a.seed == b.seed && x.mu_p == y.mu_p && x.inertial_number_target == y.inertial_number_target &&
           x.delta == y.delta && x.restitution == y.restitution && x.grains == y.grains;
  };
  // One run: the same hash and mu; or the same system and samples (two copies of a run written
  // with other frame strains or checkpoint intervals, which its hash counts).
  const auto repeats = [&](const RunRecord& a, const RunRecord& b) {
    if (!same_system(a, b)) return false;
    const bool same_hash = !a.parameter_hash.empty() && a.parameter_hash == b.parameter_hash;
    return (same_hash && a.summary.samples == b.summary.samples && same_bits(a.summary.mu, b.summary.mu)) ||
           same_samples(a.summary, b.summary);
  };
  // The same run directory too: a summary row written before the run was extended has other
  // values. (Resolved once per record: run_directory_of, canonical; empty if that holds no run.ini,
  // as the folder of a summary file.)
  const auto run_dir_of = [](const std::string& source) {
    std::error_code ec;
    if (!fs::exists(source, ec)) return std::string();
    const fs::path canonical = fs::canonical(run_directory_of(source), ec);
    return ec || !fs::exists(canonical / run_dir::kParameters, ec) ? std::string() : canonical.string();
  };
  // The longest series, then what a table can use, then the curve that reaches furthest (a
  // summary's ends at its --max-strain; a run's is computed to the one asked now).
  const auto rank = [](const RunRecord& r) {
    const double reach = r.correlation && !r.correlation->eps.empty() ? r.correlation->eps.back() : 0.0;
    return std::make_tuple(r.summary.samples, r.correlation ? 2 : r.fit ? 1 : 0, reach);
  };
  struct Kept {
    RunRecord record;
    std::string origin, dir;
  };
  std::vector<std::string> notes;
  std::vector<Kept> kept;
  for (std::size_t k = 0; k < runs.size(); ++k) {
    RunRecord& r = runs[k];
    const std::string origin = k < origins.size() ? origins[k] : fmt::format("'{}'", r.source);
    const std::string dir = run_dir_of(r.source);
    const auto same = std::find_if(kept.begin(), kept.end(), [&](const Kept& c) {
      return repeats(c.record, r) || (!dir.empty() && dir == c.dir);
    });
    if (same == kept.end()) {
      kept.push_back({std::move(r), origin, dir});
      continue;
    }
    const bool better = rank(r) > rank(same->record);
    const std::string& keeps = better ? origin : same->origin;
    notes.push_back(fmt::format("{} is the same run as {} (parameter hash {}): counted once, as {}",
                                better ? same->origin : origin, keeps, r.parameter_hash, keeps));
    if (better) *same = {std::move(r), origin, dir};
  }
  // Two runs of other systems (seed, mu_p, I, Delta, e or N) whose samples give bit-identical
  // means hold the same data (a segment copied from one run into the other): said, both counted.
  for (std::size_t a = 0; a < kept.size(); ++a)
    for (std::size_t b = a + 1; b < kept.size(); ++b) {
      const Summary &x = kept[a].record.summary, &y = kept[b].record.summary;
      if (x.samples > 1 && same_samples(x, y))  // (other systems, or they would be one run)
        notes.push_back(fmt::format("{} and {} have bit-identical samples ({} of them) though they are different runs: "
                                    "one holds the other's data (a segment copied between them?); both are counted",
                                    kept[a].origin, kept[b].origin, x.samples));
    }
  runs.clear();
  for (Kept& c : kept) runs.push_back(std::move(c.record));
  return notes;
}

std::string run_name(const fs::path& path) {
  fs::path p = path.lexically_normal();
  if (p.filename().empty()) p = p.parent_path();  // ("runs/x/")
  if (p.filename() == kTrajectoryFile && p.has_parent_path()) p = p.parent_path();
  const std::string name = p.filename().string();
  return name.empty() || name == "." || name == ".." ? path.string() : name;
}

namespace {
// The names of a campaign folder's runs (the runs under runs/NAME), from its checked marker.
std::vector<std::string> campaign_run_names(const fs::path& dir) {
  const nlohmann::json marker = run_dir::read_campaign_marker(dir);
  std::vector<std::string> names;
  for (const auto& r : marker["runs"]) names.push_back(r["name"].get<std::string>());
  return names;
}
}  // namespace

std::vector<RunRecord> load_inputs(const std::vector<std::string>& inputs, const LoadOptions& o,
                                   std::vector<std::string>* notes) {
  if (inputs.empty()) throw InputError("no runs given");
  std::vector<RunRecord> out;
  std::vector<std::string> origins;  // each record's input, for the notes on repeats
  int campaigns = 0;
  // The run directories to read, counted first for the progress line (a summary file's rows
  // are read at once).
  LoadOptions each = o;
  each.at.run = 0;
  each.at.runs = 0;
  if (o.progress) {
    std::error_code ec;
    for (const std::string& in : inputs) {
      const fs::path p(in);
      if (fs::is_directory(p, ec) && fs::is_regular_file(p / run_dir::kCampaignMarker, ec)) {
        try {  // (a campaign's runs that have begun; a bad marker is named by the reading below, in order)
          for (const std::string& name : campaign_run_names(p))
            if (fs::exists(p / "runs" / name / kTrajectoryFile, ec)) ++each.at.runs;
        } catch (const std::exception&) {
        }
      } else if (fs::is_directory(p, ec) || (p.extension() != ".json" && p.extension() != ".csv")) {
        ++each.at.runs;
      }
    }
  }
  const auto load_next = [&](const fs::path& run) {
    ++each.at.run;
    each.at.source = run_name(run);
    return load_run(run, each);
  };
  for (const std::string& in : inputs) {
    const fs::path p(in);
    std::error_code ec;
    if (!fs::exists(p, ec)) throw InputError(fmt::format("'{}' does not exist", in));
    const std::string ext = p.extension().string();
    if (!fs::is_directory(p, ec) && (ext == ".json" || ext == ".csv")) {
      bool short_noted = false;
      if (o.max_lag_given && o.correlate && notes)
        notes->push_back(fmt::format("'{}' is a summary: its C~ curves were computed when it was written, and "
                                     "--max-lag does not apply to them (give the run directories for that)",
                                     in));
      bool converted_noted = false;
      for (RunRecord& r : load_summary_file(p)) {
        if (r.levers_converted && notes && !converted_noted) {
          notes->push_back(fmt::format("'{}' was written before the levers were at the measured shear rate (no "
                                       "lever_shear_rate field): its L and L_T are taken there, times I_target/I "
                                       "(docs/PHYSICS.md, Summary)",
                                       in));
          converted_noted = true;
        }
        // A row's C~ curve is fitted again with the current options (--nu, --max-strain), as a
        // run directory would be: the fit stored beside it was made with the summary's own.
        if (r.correlation && o.correlate) r.fit = fit_decorrelation(*r.correlation, o.fit);
        r.summary_file = in;
        if (const std::string w = short_curve_warning(r, o.fit); !w.empty() && notes && !short_noted && o.correlate) {
          notes->push_back(fmt::format("'{}' (and maybe more rows of it): {}", r.source, w));
          short_noted = true;
        }
        origins.push_back(fmt::format("'{}' (a row of '{}')", r.source, in));
        out.push_back(std::move(r));
      }
    } else if (fs::is_directory(p, ec) && fs::is_regular_file(p / run_dir::kCampaignMarker, ec)) {
      ++campaigns;
      // A campaign folder: its runs, in the campaign's order; those without production samples yet
      // are skipped, each with a note.
      for (const std::string& name : campaign_run_names(p)) {
        const fs::path run = p / "runs" / name;
        const std::string origin = fmt::format("'{}' (run {} of campaign '{}')", run.string(), name, in);
        const auto skip = [&](const std::string& why) {
          if (notes) notes->push_back(fmt::format("{} is skipped: {}", origin, why));
        };
        if (!fs::exists(run / kTrajectoryFile, ec)) {
          // (A run with a checkpoint has its trajectory.h5, written right after its first: without
          // it, a copy is incomplete, and the run is not skipped quietly. A run at work on that
          // first checkpoint holds its lock; one stopped before it has at most an unsealed segment
          // and a checkpoint.new.h5.)
          const bool has_checkpoint = fs::exists(run / "checkpoints" / "checkpoint.h5", ec) ||
                                      fs::exists(run / "checkpoints" / "checkpoint.prev.h5", ec);
          if (has_checkpoint && run_dir::lock_held(run) != true)
            throw InputError(fmt::format("{}: {} is missing, though the run has checkpoints (an incomplete copy?): "
                                         "restore it from a copy, or `sim resume {}` writes it again",
                                         origin, kTrajectoryFile, shell_word(run.string())));
          skip("not started, or before its first checkpoint");
          continue;
        }
        try {
          out.push_back(load_next(run));
          origins.push_back(origin);
        } catch (const InputError& e) {  // (a damaged run stops the analysis; one without samples is skipped)
          if (std::string(e.what()).find(kNoSamplesYet) == std::string::npos) throw;
          skip(e.what());
        }
      }
    } else {
      out.push_back(load_next(p));
      origins.push_back(fmt::format("'{}'", in));
    }
  }
  if (out.empty() && campaigns > 0) throw InputError("none of the runs given has production samples yet");
  std::vector<std::string> repeated = drop_repeated_runs(out, origins);
  if (notes) {
    notes->insert(notes->end(), repeated.begin(), repeated.end());
    for (const RunRecord& r : out) {
      if (!r.unfinished.empty())
        notes->push_back(fmt::format("'{}' is not finished ({}): its values are of the samples so far, and the "
                                     "filter rejects it",
                                     r.source, r.unfinished));
      if (!r.mixed_parameters.empty())
        notes->push_back(fmt::format("'{}' was resumed with changed parameters during its production ({}): its "
                                     "averages mix two parameter sets, and the filter rejects it",
                                     r.source, r.mixed_parameters));
    }
  }
  return out;
}

}  // namespace granflow::analyze
