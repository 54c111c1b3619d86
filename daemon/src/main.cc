// ptheadd: the pan-tilt head daemon.
#include <systemd/sd-daemon.h>

#include <spdlog/sinks/base_sink.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>
#include <asio/post.hpp>
#include <asio/signal_set.hpp>
#include <asio/steady_timer.hpp>
#include <csignal>
#include <cstdlib>
#include <iostream>

#include "pthead/daemon/config.h"
#include "pthead/daemon/devices.h"
#include "pthead/daemon/head.h"
#include "pthead/daemon/server.h"
#include "pthead/daemon/service.h"
#include "pthead/daemon/store.h"
#include "pthead/version.h"

namespace {

using namespace pthead::daemon;

// Log lines as events on the "log" topic.
class EventSink : public spdlog::sinks::base_sink<std::mutex> {
 public:
  EventSink(asio::io_context& io, Service& service) : io_(io), service_(service) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    nlohmann::json event = {{"level", std::string(spdlog::level::to_string_view(msg.level).data(),
                                                  spdlog::level::to_string_view(msg.level).size())},
                            {"message", std::string(msg.payload.data(), msg.payload.size())}};
    asio::post(io_, [this, event] { service_.Publish("log", event); });
  }
  void flush_() override {}

 private:
  asio::io_context& io_;
  Service& service_;
};

int Run(Config config) {
  auto store = Store::Open(config.state_dir);
  if (!store) {
    spdlog::critical("{}", store.error().message);
    return 1;
  }
  auto devices = Devices::Open(config);
  if (!devices) {
    spdlog::critical("cannot open the devices: {}", devices.error().message);
    return 1;
  }
  auto head = Head::Start(std::move(*devices), config);
  if (!head) {
    spdlog::critical("cannot start the head: {}", head.error().message);
    return 1;
  }
  spdlog::info("pan-tilt unit: {}", (*head)->DescribeUnit());
  spdlog::info("camera: {}", (*head)->DescribeCamera());
  spdlog::info("state folder: {}", store->dir().string());

  asio::io_context io;
  Service service(io, config, std::move(*head), std::move(*store));
  const int passed = sd_listen_fds(1);
  if (passed > 1) {
    spdlog::critical("systemd passed {} sockets; ptheadd takes one", passed);
    return 1;
  }
  auto server = Server::Listen(io, service, config.server, config.socket,
                               passed == 1 ? SD_LISTEN_FDS_START : -1);
  if (!server) {
    spdlog::critical("{}", server.error().message);
    return 1;
  }
  spdlog::info("serving on {}", passed == 1 ? "the socket systemd passed" : config.socket);
  auto sink = std::make_shared<EventSink>(io, service);
  sink->set_level(spdlog::level::info);
  spdlog::default_logger()->sinks().push_back(sink);

  asio::signal_set signals(io, SIGTERM, SIGINT);
  signals.async_wait([&](const asio::error_code& ec, int signal) {
    if (ec) return;
    spdlog::info("{}: stopping the motors and closing", signal == SIGTERM ? "SIGTERM" : "SIGINT");
    sd_notify(0, "STOPPING=1");
    service.Shutdown();
    (*server)->Close();
    io.stop();
  });

  // The watchdog proves the IO thread alive; STATUS says what the head does.
  std::uint64_t watchdog_us = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_us) > 0 && watchdog_us > 0;
  asio::steady_timer timer(io);
  std::function<void()> tick = [&] {
    const std::string status = "STATUS=" + service.Summary();
    sd_notify(0, (watchdog ? "WATCHDOG=1\n" + status : status).c_str());
    timer.expires_after(watchdog ? std::chrono::microseconds(watchdog_us / 2)
                                 : std::chrono::microseconds(1'000'000));
    timer.async_wait([&](const asio::error_code& ec) {
      if (!ec) tick();
    });
  };
  sd_notify(0, ("READY=1\nSTATUS=" + service.Summary()).c_str());
  tick();
  io.run();
  spdlog::default_logger()->sinks().pop_back();
  server->reset();
  spdlog::info("stopped");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "ptheadd: drives a pan-tilt camera head and calibrates its camera; serves "
      "JSON-RPC on a Unix socket (docs/protocol.md)",
      "ptheadd"};
  app.set_version_flag("--version", std::string("ptheadd ") + pthead::kVersion);
  std::string config_file, socket, state_dir, log_level;
  bool check = false;
  app.add_option("-c,--config", config_file, "Config file (docs/config.md)")->required();
  app.add_option("--socket", socket, "Socket path (overrides the config's \"socket\")");
  app.add_option("--state-dir", state_dir, "State folder (overrides \"state_dir\")");
  app.add_option("--log-level", log_level, "trace, debug, info, warn or error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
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
    // What start-up checks before it opens a device.
    if (pthead::Status groups = pthead::daemon::CheckGroups(config->server); !groups) {
      std::cerr << "ptheadd: " << config_file << ": " << groups.error().message << "\n";
      return 1;
    }
    std::cout << "ptheadd: " << config_file << " is valid (pan_tilt " << config->pan_tilt.driver
              << ", camera " << config->camera.driver << ", chart " << config->chart.Describe()
              << ")\n";
    return 0;
  }
  if (!socket.empty()) config->socket = socket;
  if (!state_dir.empty()) config->state_dir = state_dir;
  if (!log_level.empty()) config->log_level = log_level;

  // To stderr; journald adds its own timestamps.
  auto logger = std::make_shared<spdlog::logger>("ptheadd",
                                                 std::make_shared<spdlog::sinks::stderr_sink_mt>());
  logger->set_pattern(std::getenv("JOURNAL_STREAM") != nullptr ? "<%l> %v"
                                                               : "%Y-%m-%d %H:%M:%S.%e %l: %v");
  logger->set_level(spdlog::level::from_str(config->log_level));
  logger->flush_on(spdlog::level::trace);
  spdlog::set_default_logger(logger);
  std::signal(SIGPIPE, SIG_IGN);
  spdlog::info("ptheadd {} starting with {}", pthead::kVersion, config_file);
  // A bug that throws out of a request costs only that request (Service);
  // one that throws out of the start or the loop ends the daemon with a
  // sentence, the motors halted by the head's destructor, never an abort.
  try {
    return Run(std::move(*config));
  } catch (const std::exception& e) {
    spdlog::critical("failed inside ptheadd ({}); please report it", e.what());
    return 1;
  }
}
