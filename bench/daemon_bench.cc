// daemon_bench: ptheadd on the simulated head at real speed (no time
// scaling). Prints
//  - a whole calibration's time against its physical minimum, as the
//    daemon's plan times the paper's sequence: the moves at the unit's
//    reported speed and acceleration, the settles, the frames and the return
//    (target: at most 1.3 times, plus the solve);
//  - the same for a 25-view calibration on the scene (config/sim-scene-near.json:
//    5 x 5 views over +-20 degrees, no chart), against the minimum the daemon
//    reports for its run (minimum_seconds);
//  - `status` latency with 32 clients connected, idle and during a
//    calibration (target: 99th percentile within 1 ms).
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <thread>
#include <vector>

#include "pthead/harness/daemon.h"

namespace {

using pthead::test::Daemon;
using pthead::test::json;
using pthead::test::RpcClient;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Latency {
  double p50_us = 0, p99_us = 0, max_us = 0, per_s = 0;
  size_t n = 0;
};

// `clients` connections each calling status for `seconds`, at `rate_hz`
// each (0: back to back, as fast as the machine allows).
Latency StatusLatency(const std::string& socket, int clients, double seconds, double rate_hz) {
  std::vector<std::unique_ptr<RpcClient>> conns;
  for (int i = 0; i < clients; ++i) conns.push_back(std::make_unique<RpcClient>(socket));
  std::vector<std::vector<double>> samples(static_cast<size_t>(clients));
  std::vector<std::thread> threads;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] {
      RpcClient& c = *conns[static_cast<size_t>(i)];
      // Spread the clients' calls over the period.
      auto next =
          Clock::now() + std::chrono::microseconds(
                             rate_hz > 0 ? static_cast<long>(1e6 / rate_hz * i / clients) : 0);
      while (Clock::now() < end) {
        if (rate_hz > 0) {
          std::this_thread::sleep_until(next);
          next += std::chrono::microseconds(static_cast<long>(1e6 / rate_hz));
        }
        const auto t0 = Clock::now();
        const json r = c.Call("status");
        if (!r.contains("result")) break;
        samples[static_cast<size_t>(i)].push_back(
            std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
      }
    });
  }
  for (auto& t : threads) t.join();
  std::vector<double> all;
  for (auto& s : samples) all.insert(all.end(), s.begin(), s.end());
  std::sort(all.begin(), all.end());
  Latency l;
  l.n = all.size();
  if (all.empty()) return l;
  l.p50_us = all[all.size() / 2];
  l.p99_us = all[std::min(all.size() - 1, all.size() * 99 / 100)];
  l.max_us = all.back();
  l.per_s = static_cast<double>(all.size()) / seconds;
  return l;
}

void PrintLatency(const char* what, const Latency& l) {
  std::printf("  %-30s %7zu replies, %8.0f/s, p50 %6.0f us, p99 %6.0f us, max %6.0f us\n", what,
              l.n, l.per_s, l.p50_us, l.p99_us, l.max_us);
}

// ptheadd on the shipped config `file`, in `dir`, quiet; null, saying
// why, when it did not start.
std::unique_ptr<Daemon> Started(const fs::path& dir, const std::string& file) {
  fs::create_directories(dir);
  json config = pthead::test::SimConfig(dir, PTHEAD_SOURCE_DIR, file);
  config["log_level"] = "warn";
  auto daemon = std::make_unique<Daemon>(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd");
  if (daemon->error().empty()) return daemon;
  std::fprintf(stderr, "daemon_bench: %s\n", daemon->error().c_str());
  return nullptr;
}

// A scene calibration at real speed on the shipped near scene, in `dir`:
// its time against its physical minimum. 0 when it ran.
int SceneRun(const fs::path& dir) {
  const std::unique_ptr<Daemon> daemon = Started(dir, "sim-scene-near.json");
  if (!daemon) return 1;
  RpcClient client(daemon->socket());
  client.Call("subscribe", {{"topics", {"job"}}});
  std::this_thread::sleep_for(std::chrono::seconds(1));  // from a still head
  const auto t0 = Clock::now();
  const json end =
      pthead::test::RunJobToEnd(client, {{"target", "scene"}}, std::chrono::minutes(10));
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  if (end.value("state", "") != "done") {
    std::printf("  the scene run failed: %s\n", end.dump().c_str());
    return 1;
  }
  const json& r = end["result"];
  const double minimum = r.value("minimum_seconds", 0.0);
  const double solve = r["solver"]["solve_time_s"].get<double>();
  std::printf("calibration on the scene (near, 5 x 5 views over +-20 deg, 1280 x 960):\n");
  std::printf(
      "  physical minimum %.3f s (two frames at the start, the moves from below, settles, "
      "frames, the return and a frame there)\n",
      minimum);
  std::printf("  %.3f s wall (job %.3f s), solve %.3f s: %.2f x the minimum (+ solve)\n", wall,
              r["seconds"].get<double>(), solve, minimum > 0 ? (wall - solve) / minimum : 0.0);
  return daemon->Terminate();
}

}  // namespace

int main() {
  const fs::path dir =
      fs::temp_directory_path() / ("pthead-daemon-bench-" + std::to_string(::getpid()));
  const std::unique_ptr<Daemon> head = Started(dir, "sim-head.json");
  if (!head) return 1;
  Daemon& daemon = *head;
  RpcClient client(daemon.socket());
  client.Call("subscribe", {{"topics", {"job"}}});

  struct Run {
    double wall = 0, solve = 0, rms = 0;
  };
  std::vector<Run> runs;
  for (int run = 0; run < 3; ++run) {
    // From a still head, as the minimum counts it: right after the last
    // run's return, view 0 would wait out that move's settle.
    std::this_thread::sleep_for(std::chrono::seconds(1));
    const auto t0 = Clock::now();
    const json started = client.Call("calibrate");
    const int id = started["result"]["job"];
    auto end = client.WaitEvent("job", [&](const json& e) {
      return e["job"] == id && (e["state"] == "done" || e["state"] == "failed");
    });
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    if (!end || (*end)["state"] != "done") {
      std::printf("  run %d failed: %s\n", run + 1, end ? end->dump().c_str() : "no end event");
      return 1;
    }
    runs.push_back({wall, (*end)["result"]["solver"]["solve_time_s"].get<double>(),
                    (*end)["result"]["rms_px"].get<double>()});
  }
  // The physical minimum of the paper's sequence from where the runs start,
  // as the daemon times it from the unit's reported speed and acceleration,
  // the settle and the measured frames (docs/protocol.md, calibration.plan).
  const json plan = client.Call("calibration.plan", {{"views", 3}});
  const json& motion = plan["result"]["paper"]["motion_seconds"];
  if (!motion.is_number()) {
    std::printf("  no physical minimum: %s\n", plan.dump().c_str());
    return 1;
  }
  const double minimum = motion.get<double>();
  std::printf("calibration (paper's sequence, 3 views):\n");
  std::printf(
      "  physical minimum %.3f s (moves, settles, frames and the return; frame period %.4f "
      "s, first frame %.4f s)\n",
      minimum, plan["result"]["frame_period_s"].get<double>(),
      plan["result"]["frame_wait_s"].is_number() ? plan["result"]["frame_wait_s"].get<double>()
                                                 : 0.0);
  for (size_t k = 0; k < runs.size(); ++k) {
    const Run& r = runs[k];
    std::printf("  run %zu: %.3f s wall, solve %.3f s: %.2f x the minimum (+ solve), rms %.3f px\n",
                k + 1, r.wall, r.solve, (r.wall - r.solve) / minimum, r.rms);
  }

  std::printf("status with 32 clients connected:\n");
  PrintLatency("idle, each at 20 Hz", StatusLatency(daemon.socket(), 32, 3.0, 20));
  PrintLatency("idle, back to back", StatusLatency(daemon.socket(), 32, 2.0, 0));
  std::atomic<bool> done{false};
  std::thread job([&] {
    RpcClient c(daemon.socket());
    c.Call("subscribe", {{"topics", {"job"}}});
    const int id = c.Call("calibrate")["result"]["job"];
    c.WaitEvent("job", [&](const json& e) { return e["job"] == id && e["state"] != "running"; });
    done = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  PrintLatency("calibrating, each at 20 Hz", StatusLatency(daemon.socket(), 32, 2.0, 20));
  job.join();
  int code = daemon.Terminate();
  if (code == 0) code = SceneRun(dir / "scene");
  fs::remove_all(dir);
  return code;
}
