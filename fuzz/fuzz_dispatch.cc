// libFuzzer: the daemon's dispatcher, one request line an input, on the
// simulated head. The fuzzer holds the head for the whole run, so requests
// are parsed and their params checked to the end, but nothing moves: the
// methods that would move answer busy.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "pthead/daemon/devices.h"
#include "pthead/daemon/head.h"
#include "pthead/daemon/service.h"
#include "pthead/daemon/store.h"

namespace {

using namespace pthead::daemon;

class Sink : public Client {
 public:
  void Send(std::string line) override { bytes += line.size(); }
  std::size_t bytes = 0;
};

struct World {
  asio::io_context io;
  std::unique_ptr<Service> service;
  std::optional<Lease> lease;
  std::shared_ptr<Sink> client = std::make_shared<Sink>();

  World() {
    Config config;
    config.chart = {pthead::calib::Chart::Type::kChessboard, 9, 6, 0.025, {}};
    config.state_dir = "/tmp/pthead-fuzz-state";
    auto store = Store::Open(config.state_dir);
    auto devices = Devices::Open(config);
    if (!store || !devices) std::abort();
    auto head = Head::Start(std::move(*devices), config);
    if (!head) std::abort();
    service = std::make_unique<Service>(io, config, std::move(*head), std::move(*store));
    // Held for the run, as by a capture: the fuzzed requests never move the head.
    auto held = service->head().Acquire({Activity::kCapture});
    if (!held) std::abort();
    lease.emplace(std::move(*held));
    service->Connected(client);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static World* world = new World();  // lives for the run, like the daemon
  const std::string line(reinterpret_cast<const char*>(data), size);
  world->service->HandleLine(world->client, line);
  world->io.poll();
  world->client->topics.clear();
  return 0;
}
