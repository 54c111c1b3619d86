// pthead-sim-ptu: serves a simulated FLIR PTU on a pseudo-terminal until
// interrupted, so that a serial driver (or a person with a terminal program)
// can talk to it.
#include <signal.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "cli_checks.h"
#include "pthead/json_io.h"
#include "pthead/sim/config.h"
#include "pthead/sim/ptu_firmware.h"
#include "pthead/version.h"

namespace {

// Serves the unit on `link` (or TCP `tcp_port` when >= 0) until SIGINT or SIGTERM.
int Serve(const pthead::sim::FirmwareConfig& c, const std::string& link, int tcp_port) {
  // Block the stop signals before any thread starts, then wait for one.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  auto ptu = tcp_port >= 0 ? pthead::sim::ServedPtu::StartTcp(c, tcp_port)
                           : pthead::sim::ServedPtu::Start(c, link);
  if (!ptu) {
    std::cerr << "pthead-sim-ptu: " << ptu.error().message << "\n";
    return 1;
  }
  std::error_code ec;
  std::cout << "pthead-sim-ptu: serving a simulated PTU at " << (*ptu)->device();
  if (tcp_port < 0) std::cout << " (-> " << std::filesystem::read_symlink(link, ec).string() << ")";
  std::cout << "; Ctrl-C stops it" << std::endl;
  int sig = 0;
  sigwait(&stop, &sig);
  std::cout << "pthead-sim-ptu: stopped" << std::endl;
  return 0;
}

int Run(int argc, char** argv) {
  CLI::App app{
      "pthead-sim-ptu: a simulated FLIR/Directed Perception pan-tilt unit on a "
      "pseudo-terminal",
      "pthead-sim-ptu"};
  app.set_version_flag("--version", std::string("pthead-sim-ptu ") + pthead::kVersion);
  std::string link = "/tmp/pthead-sim-ptu", config_file;
  int tcp_port = -1;
  pthead::sim::FirmwareConfig c;
  app.add_option("--link", link, "Path of the symlink to the pty (the device to open)")
      ->capture_default_str();
  app.add_option("--tcp", tcp_port,
                 "Serve it as an Ethernet unit on this TCP port of 127.0.0.1 instead (0: a free "
                 "one); the device is then tcp:127.0.0.1:PORT")
      ->check(CLI::Range(0, 65535));
  app.add_option("-c,--config", config_file,
                 "Take the unit and firmware from a daemon config's sim.pan_tilt and "
                 "sim.firmware (the flags below override it)");
  app.add_option("--time-scale", c.unit.time_scale, "Run moves this many times faster")
      ->capture_default_str();
  app.add_option("--drop-every", c.faults.drop_every, "Drop every n-th reply (0: none)")
      ->capture_default_str();
  app.add_option("--corrupt-every", c.faults.corrupt_every, "Garble every n-th reply (0: none)")
      ->capture_default_str();
  app.add_option("--delay-ms", c.faults.delay_ms, "Delay every reply")->capture_default_str();
  app.add_option("--hang-up-after", c.faults.hang_up_after,
                 "Hang up after this many commands (0: never)")
      ->capture_default_str();
  // Parse twice: first for --config, whose values the other flags override.
  try {
    app.parse(argc, argv);
    if (!config_file.empty()) {
      auto doc = pthead::json_io::ReadFile(config_file);
      if (!doc) {
        std::cerr << "pthead-sim-ptu: " << doc.error().message << "\n";
        return 1;
      }
      auto sim = pthead::sim::SimConfigFromJson(*doc, config_file);
      if (!sim) {
        std::cerr << "pthead-sim-ptu: " << sim.error().message << "\n";
        return 1;
      }
      c = sim->firmware;
      app.parse(argc, argv);
    }
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (!(c.unit.time_scale > 0)) {
    std::cerr << "pthead-sim-ptu: --time-scale must be positive\n";
    return 2;
  }
  return Serve(c, link, tcp_port);
}

}  // namespace

int main(int argc, char** argv) {
  return pthead::tools::RunGuarded("pthead-sim-ptu", Run, argc, argv);
}
