#pragma once
// Parses `sim run` arguments the way sim/main.cpp's cmd_run does (reading `--config` if given),
// without running anything: for tests of the command line's parameter handling.
#include <boost/program_options.hpp>
#include <string>
#include <vector>

#include "parameter_options.hpp"
#include "parameters.hpp"

namespace granflow::testing {

inline Parameters parameters_like_cmd_run(const std::vector<std::string>& args) {
  namespace po = boost::program_options;
  po::options_description general("sim run");
  general.add_options()("out", po::value<std::string>())("config", po::value<std::string>());
  const po::options_description params = parameter_options();
  po::options_description all;
  all.add(general).add(params);
  po::variables_map vm;
  po::store(po::command_line_parser(args).options(all).run(), vm);
  if (vm.count("config")) parse_config_file(vm["config"].as<std::string>(), params, vm);
  po::notify(vm);
  return parameters_from(vm);
}

}  // namespace granflow::testing
