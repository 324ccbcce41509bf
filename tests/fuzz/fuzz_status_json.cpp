// status.json (common/run_directory read_status) and what reads its fields: `sim status DIR`
// (beside the fixture run's run.ini and trajectory) and `sim status CAMPAIGN` (a campaign folder
// whose one run has this status.json).
#include "campaign.hpp"
#include "fuzz_support.hpp"
#include "run.hpp"
#include "run_directory.hpp"

using namespace granflow;
namespace fs = std::filesystem;

namespace {

// A campaign folder of one run, as `sim campaign` makes it (campaign.json, configs/, runs/).
fs::path campaign_fixture() {
  const fs::path dir = fuzz::scratch() / "campaign";
  fs::create_directories(dir / "configs");
  fs::create_directories(dir / "runs");
  fs::create_directories(dir / "logs");
  fs::create_directories(dir / "state");
  const fs::path run = fuzz::fixture_run("campaign/runs/run");
  fs::copy_file(run / run_dir::kParameters, dir / "configs" / "run.ini");
  run_dir::write_atomically(dir / campaign::kMarker,
                            R"({"format": "granflow-campaign", "format_version": 1, "name": "fuzz", "axes": [],)"
                            R"( "runs": [{"name": "run"}], "ns_per_particle_step": 100.0})");
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fs::path run = fuzz::fixture_run("status");
  static const fs::path campaign_dir = campaign_fixture();
  fuzz::write_file(run / run_dir::kStatus, data, size);
  fuzz::write_file(campaign_dir / "runs" / "run" / run_dir::kStatus, data, size);
  fuzz::expect_clean_rejection("fuzz_status_json", [&] { (void)run_dir::read_status(run); });
  fuzz::expect_clean_rejection("fuzz_status_json", [&] {
    const fuzz::QuietStdStreams quiet;
    (void)print_status(run, true);
    (void)print_status(run, false);
  });
  fuzz::expect_clean_rejection("fuzz_status_json", [&] {
    const fuzz::QuietStdStreams quiet;
    (void)campaign::print_campaign_status(campaign_dir, true);
    (void)campaign::print_campaign_status(campaign_dir, false);
  });
  return 0;
}
