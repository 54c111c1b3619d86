// ptheadd: the pan-tilt head daemon.
#include <CLI/CLI.hpp>
#include <iostream>

#include "pthead/daemon/config.h"
#include "pthead/version.h"

int main(int argc, char** argv) {
  CLI::App app{
      "ptheadd: drives a pan-tilt camera head and calibrates its camera; serves "
      "JSON-RPC on a Unix socket",
      "ptheadd"};
  app.set_version_flag("--version", std::string("ptheadd ") + pthead::kVersion);
  std::string config_file, socket, state_dir, log_level;
  bool check = false;
  app.add_option("-c,--config", config_file, "Config file (docs/config.md)")->required();
  app.add_option("--socket", socket, "Socket path (overrides the config's \"socket\")");
  app.add_option("--state-dir", state_dir, "State folder (overrides \"state_dir\")");
  app.add_option("--log-level", log_level, "trace, debug, info, warn or error");
  app.add_flag("--check-config", check, "Validate the config and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  auto config = pthead::daemon::LoadConfig(config_file);
  if (!config) {
    std::cerr << "ptheadd: " << config.error().message << "\n";
    return 1;
  }
  if (check) {
    std::cout << "ptheadd: " << config_file << " is valid (pan_tilt " << config->pan_tilt.driver
              << ", camera " << config->camera.driver << ", chart " << config->chart.Describe()
              << ")\n";
    return 0;
  }
  std::cerr << "ptheadd: this build validates its config but does not serve yet (the service "
               "arrives with the daemon issue); use --check-config\n";
  return 1;
}
