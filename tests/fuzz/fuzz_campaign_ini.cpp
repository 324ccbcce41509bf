// A campaign file (sim/campaign load_campaign: [campaign], [grid] lists and ranges, [run]), what
// `sim campaign FILE` reads first; the expansion validates every grid point's parameters.
#include "campaign.hpp"
#include "fuzz_support.hpp"

using namespace granflow;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = fuzz::scratch() / "campaign.ini";
  fuzz::write_file(file, data, size);
  fuzz::expect_clean_rejection("fuzz_campaign_ini", [&] {
    const campaign::Campaign c = campaign::load_campaign(file, fuzz::scratch() / "campaign-out");
    for (const auto& p : c.points) (void)estimate_cost(p.params);
  });
  return 0;
}
