// run.ini, the INI reader of `sim run --config`, `sim resume`, `sim status` and `analyze`
// (common/parameter_options: Boost.Program_options' config parser, then parameters_from and
// validate). An accepted file must survive the round trip to_ini -> read -> to_ini unchanged,
// which is what run.ini of a resumed run relies on.
#include <cstdio>
#include <cstdlib>

#include "fuzz_support.hpp"
#include "parameters.hpp"
#include "run_directory.hpp"

using namespace granflow;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto dir = [] {
    const auto d = fuzz::scratch() / "ini";
    std::filesystem::create_directories(d);
    return d;
  }();
  fuzz::write_file(dir / run_dir::kParameters, data, size);
  fuzz::expect_clean_rejection("fuzz_ini", [&] {
    const Parameters p = run_dir::read_parameters(dir);
    const std::string ini = to_ini(p);
    (void)parameter_hash(p);
    const auto again = fuzz::scratch() / "ini-again";
    std::filesystem::create_directories(again);
    fuzz::write_file(again / run_dir::kParameters, reinterpret_cast<const std::uint8_t*>(ini.data()), ini.size());
    const Parameters q = run_dir::read_parameters(again);
    if (to_ini(q) != ini) {
      std::fprintf(stderr, "fuzz_ini: BUG: run.ini does not survive a round trip:\n%s\n---\n%s\n", ini.c_str(),
                   to_ini(q).c_str());
      std::abort();
    }
  });
  return 0;
}
