// ptheadd end to end: started on the simulated head in a temporary folder,
// driven over its socket.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "daemon/daemon_harness.h"
#include "test_support.h"

namespace pthead::test {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// The result of a call that must succeed.
json Result(RpcClient& client, const std::string& method, const json& params = json::object()) {
  json r = client.Call(method, params);
  EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << ": " << r.dump();
  return r.value("result", json());
}

// The error code of a call that must fail.
int ErrorCode(RpcClient& client, const std::string& method, const json& params = json::object()) {
  json r = client.Call(method, params);
  EXPECT_TRUE(r.contains("error")) << method << ": " << r.dump();
  return r.contains("error") ? r["error"]["code"].get<int>() : 0;
}

// ptheadd from this build, on a config; the test fails if it does not serve.
class TestDaemon : public Daemon {
 public:
  TestDaemon(const std::filesystem::path& dir, const json& config)
      : Daemon(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd") {
    EXPECT_EQ(error(), "");
  }
};

class DaemonTest : public TempDirTest {
 protected:
  json Config() { return FastSimConfig(dir_, PTHEAD_SOURCE_DIR); }

  // Runs a calibration on `client` (subscribed to jobs) and returns its last event.
  static json RunJob(RpcClient& client, const json& params = json::object()) {
    json started = Result(client, "calibrate", params);
    const int id = started.value("job", 0);
    auto end = client.WaitEvent("job", [&](const json& e) {
      return e["job"] == id &&
             (e["state"] == "done" || e["state"] == "failed" || e["state"] == "cancelled");
    });
    EXPECT_TRUE(end.has_value()) << "no end event for job " << id;
    return end.value_or(json());
  }

  // |estimate - truth| within three reported sigmas.
  static void ExpectWithin3Sigma(const std::string& what, double estimate, double truth,
                                 double sigma) {
    EXPECT_GT(sigma, 0) << what;
    EXPECT_LE(std::abs(estimate - truth), 3 * sigma)
        << what << ": " << estimate << " vs truth " << truth << " (sigma " << sigma << ")";
  }

  static void ExpectGroundTruth(const json& c) {
    const json& in = c["intrinsics"];
    const json& sd = c["stddev"];
    ExpectWithin3Sigma("ku", in["ku"], 1400, sd["ku"]);
    ExpectWithin3Sigma("kv", in["kv"], 1400, sd["kv"]);
    ExpectWithin3Sigma("u0", in["u0"], 640, sd["u0"]);
    ExpectWithin3Sigma("v0", in["v0"], 480, sd["v0"]);
    const double truth_t[3] = {0.0, 0.05, -0.03};
    for (int i = 0; i < 3; ++i) {
      ExpectWithin3Sigma("camera_from_robot t[" + std::to_string(i) + "]",
                         c["camera_from_robot"]["t"][static_cast<size_t>(i)], truth_t[i],
                         sd["camera_from_robot"]["translation_m"][static_cast<size_t>(i)]);
    }
  }
};

TEST_F(DaemonTest, CalibratesTheSimulatedHeadToItsGroundTruth) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  ASSERT_TRUE(client.connected());
  json status = Result(client, "status");
  EXPECT_EQ(status["state"], "idle");
  EXPECT_EQ(status["calibration"]["present"], false);
  for (const char* key : {"state", "pan_steps", "tilt_steps", "pan_deg", "tilt_deg", "moving",
                          "camera", "calibration", "job", "version"}) {
    EXPECT_TRUE(status.contains(key)) << key;
  }
  EXPECT_EQ(ErrorCode(client, "calibration.get"), protocol::kNotFound);

  Result(client, "subscribe", {{"topics", {"job", "position"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  ExpectGroundTruth(end["result"]);
  EXPECT_LT(end["result"]["rms_px"].get<double>(), 0.2);

  // Progress: every step in order, each named.
  std::vector<int> steps;
  for (const json& e : client.seen()) {
    if (e["topic"] == "job" && e["state"] == "running") steps.push_back(e["step"]["index"]);
  }
  ASSERT_EQ(steps.size(), 8u);
  for (int k = 0; k < 8; ++k) EXPECT_EQ(steps[static_cast<size_t>(k)], k + 1);
  bool saw_motion = false;
  for (const json& e : client.seen())
    saw_motion = saw_motion || (e["topic"] == "position" && e["moving"] == true);
  EXPECT_TRUE(saw_motion);

  // The session and the calibration are on disk, the head back at the start.
  const fs::path session = end["result"]["session_path"].get<std::string>();
  EXPECT_TRUE(fs::exists(session / "session.json"));
  for (int k = 0; k < 3; ++k)
    EXPECT_TRUE(fs::exists(session / ("view-" + std::to_string(k) + ".png")));
  EXPECT_TRUE(fs::exists(dir_ / "state" / "calibration.json"));
  const json current = Result(client, "calibration.get");
  EXPECT_EQ(current["created"], end["result"]["created"]);
  status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], 0);
  EXPECT_EQ(status["tilt_steps"], 0);
  EXPECT_EQ(status["calibration"]["present"], true);
  EXPECT_EQ(status["job"], nullptr);
  EXPECT_EQ(daemon.Terminate(), 0);
}

TEST_F(DaemonTest, MovesInDegreesOrStepsAndRefusesLimits) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  json r = Result(client, "move", {{"pan_deg", 5}, {"tilt_deg", -2}});
  EXPECT_EQ(r["pan_steps"], 694);
  EXPECT_EQ(r["tilt_steps"], -278);
  r = Result(client, "move", {{"pan_steps", 100}, {"relative", true}});
  EXPECT_EQ(r["pan_steps"], 794);
  EXPECT_EQ(r["tilt_steps"], -278);
  json limit = client.Call("move", {{"pan_deg", 200}});
  ASSERT_TRUE(limit.contains("error"));
  EXPECT_EQ(limit["error"]["code"], protocol::kLimitExceeded);
  EXPECT_NE(limit["error"]["message"].get<std::string>().find("outside the limits"),
            std::string::npos);
  EXPECT_EQ(limit["error"]["data"]["error"], "limit");
  r = Result(client, "home");
  EXPECT_EQ(r["pan_steps"], 0);
  r = Result(client, "move", {{"tilt_deg", 1}, {"wait", false}});
  EXPECT_EQ(r["moving"], true);
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(Result(client, "status")["tilt_steps"], 139);
}

TEST_F(DaemonTest, BusyWhileAJobRunsAndStopAlwaysWorks) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  RpcClient other(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json started = Result(client, "calibrate");
  const int id = started["job"];
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["step"]["what"].get<std::string>().rfind("moving to view 2", 0) == 0;
  }));
  EXPECT_EQ(ErrorCode(other, "move", {{"pan_deg", 1}}), protocol::kBusy);
  EXPECT_EQ(ErrorCode(other, "calibrate"), protocol::kBusy);
  EXPECT_EQ(ErrorCode(other, "capture"), protocol::kBusy);
  EXPECT_EQ(Result(other, "status")["state"], "calibrating");
  const json stopped = Result(other, "stop");
  EXPECT_EQ(stopped["stopped"], true);
  auto end = client.WaitEvent(
      "job", [&](const json& e) { return e["state"] == "cancelled"; }, 10s);
  ASSERT_TRUE(end.has_value());
  EXPECT_EQ((*end)["error"]["code"], protocol::kCancelled);
  // Stopped means stopped: the head stays where it halted, short of view 2.
  std::this_thread::sleep_for(300ms);
  const json status = Result(other, "status");
  EXPECT_EQ(status["moving"], false);
  EXPECT_EQ(status["state"], "idle");
  EXPECT_LT(status["tilt_steps"].get<int>(), 694);
  EXPECT_EQ(Result(other, "job.get", {{"job", id}})["state"], "cancelled");
  EXPECT_EQ(ErrorCode(other, "calibration.get"), protocol::kNotFound);
}

TEST_F(DaemonTest, CancelStopsThenReturnsAndKeepsTheCalibration) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  ASSERT_EQ(RunJob(client)["state"], "done");
  const std::string created = Result(client, "calibration.get")["created"];
  Result(client, "move", {{"pan_deg", -3}, {"tilt_deg", 1}});
  const json started = Result(client, "calibrate");
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["job"] == started["job"] &&
           e["step"]["what"].get<std::string>().rfind("moving to view 3", 0) == 0;
  }));
  const json cancel = Result(client, "job.cancel", {{"job", started["job"]}});
  EXPECT_EQ(cancel["cancelling"], true);
  auto end = client.WaitEvent("job", [&](const json& e) { return e["state"] == "cancelled"; });
  ASSERT_TRUE(end.has_value());
  EXPECT_NE((*end)["error"]["message"].get<std::string>().find("cancelled"), std::string::npos);
  const json status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], -417);  // back where it started
  EXPECT_EQ(status["tilt_steps"], 139);
  EXPECT_EQ(Result(client, "calibration.get")["created"], created);  // unchanged
}

TEST_F(DaemonTest, ARestartKeepsTheCalibration) {
  json config = Config();
  std::string created;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    created = Result(client, "calibration.get")["created"];
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  TestDaemon again(dir_, config);
  RpcClient client(again.socket());
  EXPECT_EQ(Result(client, "calibration.get")["created"], created);
  EXPECT_EQ(Result(client, "status")["calibration"]["present"], true);
}

TEST_F(DaemonTest, EveryErrorCode) {
  json config = Config();
  config["sim"]["camera"]["faults"] = {{"stop_after_frames", 4}};  // two runs of two views
  config["sequence"]["frame_timeout_ms"] = 500;
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  auto raw = [&](const std::string& line) {
    client.SendRaw(line + "\n");
    auto reply = client.ReadLine(5s);
    return reply ? json::parse(*reply, nullptr, false) : json();
  };
  EXPECT_EQ(raw("{\"jsonrpc\": \"2.0\", \"method\": ")["error"]["code"], protocol::kParseError);
  EXPECT_EQ(raw("{\"jsonrpc\": \"1.0\", \"id\": 1, \"method\": \"status\"}")["error"]["code"],
            protocol::kInvalidRequest);
  EXPECT_EQ(ErrorCode(client, "no.such.method"), protocol::kMethodNotFound);
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", "five"}}), protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", 1}, {"speed", 3}}), protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", 400}}), protocol::kLimitExceeded);
  EXPECT_EQ(ErrorCode(client, "job.get", {{"job", 99}}), protocol::kNotFound);
  EXPECT_EQ(ErrorCode(client, "capture", {{"path", "../../etc/x.png"}}), protocol::kInvalidParams);
  // The chart out of view in the second view.
  Result(client, "subscribe", {{"topics", {"job"}}});
  json failed = RunJob(client, {{"motions", {{{"pan_deg", 60}}}}});
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_EQ(failed["error"]["code"], protocol::kChartNotFound) << failed.dump();
  EXPECT_NE(failed["error"]["message"].get<std::string>().find("view 2 of 2"), std::string::npos);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);  // returned
  // No motion at all: the data cannot determine the calibration.
  json degenerate = RunJob(client, {{"motions", {{{"pan_deg", 0}}}}, {"method", "closed-form"}});
  EXPECT_EQ(degenerate["state"], "failed");
  EXPECT_EQ(degenerate["error"]["code"], protocol::kCalibrationFailed) << degenerate.dump();
  // The camera has delivered its frames: it times out now.
  EXPECT_EQ(ErrorCode(client, "capture"), protocol::kHardwareTimeout);
  // Busy: a move while another runs.
  RpcClient other(daemon.socket());
  Result(client, "move", {{"pan_deg", 20}, {"wait", false}});
  EXPECT_EQ(ErrorCode(other, "home"), protocol::kBusy);
}

TEST_F(DaemonTest, TheSerialDriverOnTheSimulatedFirmware) {
  json config = Config();
  const std::string link = (dir_ / "ptu").string();
  config["pan_tilt"] = {{"driver", "serial"}, {"device", link}, {"reply_timeout_ms", 2000}};
  config["sim"]["serve_ptu"] = link;
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  const json status = Result(client, "status");
  EXPECT_NE(status["pan_tilt"].get<std::string>().find("serial PTU on " + link), std::string::npos);
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  ExpectGroundTruth(end["result"]);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
}

TEST_F(DaemonTest, AnUnpluggedUnitIsDeviceGoneAndStatusStillAnswers) {
  json config = Config();
  const std::string link = (dir_ / "ptu").string();
  config["pan_tilt"] = {{"driver", "serial"}, {"device", link}, {"reply_timeout_ms", 300}};
  config["sim"]["serve_ptu"] = link;
  config["sim"]["firmware"] = {{"faults", {{"hang_up_after", 20}}}};  // a few polls after start
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  json status;
  for (int i = 0; i < 50; ++i) {
    status = Result(client, "status");
    if (status["fault"].is_string()) break;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_EQ(status["state"], "fault") << status.dump();
  const json moved = client.Call("move", {{"pan_deg", 1}});
  ASSERT_TRUE(moved.contains("error")) << moved.dump();
  EXPECT_EQ(moved["error"]["code"], protocol::kDeviceGone) << moved.dump();
  EXPECT_EQ(Result(client, "status")["version"], "0.1.0");
}

TEST_F(DaemonTest, AnOversizedLineClosesOnlyItsConnection) {
  TestDaemon daemon(dir_, Config());
  RpcClient bad(daemon.socket());
  RpcClient good(daemon.socket());
  std::string huge =
      "{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": \"status\", \"params\": {\"x\": \"";
  huge += std::string(protocol::kMaxLineBytes + 10, 'a');
  bad.SendRaw(huge);
  auto reply = bad.ReadLine(5s);
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(json::parse(*reply)["error"]["code"], protocol::kInvalidRequest);
  EXPECT_FALSE(bad.ReadLine(2s).has_value());  // closed
  EXPECT_EQ(Result(good, "status")["state"], "idle");
}

TEST_F(DaemonTest, AtMostMaxClients) {
  json config = Config();
  config["server"] = {{"max_clients", 2}};
  TestDaemon daemon(dir_, config);
  auto first = std::make_unique<RpcClient>(daemon.socket());
  RpcClient second(daemon.socket());
  EXPECT_EQ(Result(second, "status")["clients"], 2);  // second's request follows its accept
  RpcClient third(daemon.socket());
  auto refused = third.ReadLine(5s);
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ(json::parse(*refused)["error"]["code"], protocol::kBusy);
  EXPECT_FALSE(third.ReadLine(2s).has_value());  // closed
  first.reset();
  std::this_thread::sleep_for(200ms);
  RpcClient fourth(daemon.socket());
  EXPECT_EQ(Result(fourth, "status")["state"], "idle");
  EXPECT_EQ(Result(second, "status")["clients"], 2);
}

TEST_F(DaemonTest, AClientThatNeverReadsIsDroppedAndOthersAreServed) {
  json config = Config();
  config["server"] = {{"max_queued_kib", 64}};
  TestDaemon daemon(dir_, config);
  RpcClient deaf(daemon.socket());
  RpcClient other(daemon.socket());
  // 20000 status requests, about 8 MB of replies, none of them read.
  std::string burst;
  for (int i = 0; i < 20000; ++i) {
    burst += protocol::RequestLine(i, "status", json::object()) + "\n";
  }
  std::thread sender([&] { deaf.SendRaw(burst); });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(Result(other, "status")["state"], "idle");
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  sender.join();
  // The daemon gave up on it: reading now finds the end after what was queued.
  bool closed = false;
  for (int i = 0; i < 100000 && !closed; ++i) closed = !deaf.ReadLine(5s).has_value();
  EXPECT_TRUE(closed);
  EXPECT_NE(daemon.Log().find("reads too slowly"), std::string::npos);
  EXPECT_EQ(Result(other, "status")["clients"], 1);
}

TEST_F(DaemonTest, SigtermDuringAJobHaltsAndExitsCleanly) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  Result(client, "calibrate");
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["step"]["what"].get<std::string>().rfind("moving to view 2", 0) == 0;
  }));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(daemon.Terminate(), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  EXPECT_FALSE(fs::exists(dir_ / "state" / "calibration.json"));
  EXPECT_FALSE(fs::exists(dir_ / "ptheadd.sock"));
}

}  // namespace
}  // namespace pthead::test
