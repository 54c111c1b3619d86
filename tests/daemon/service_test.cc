// The service over devices whose every call can be made to hang, as a unit
// that stopped answering or a camera stuck in the kernel does: no client
// ever waits for the hardware. `status` answers within 100 ms while any
// hardware call (the monitor's position, a move, a reset, a frame, the halt
// itself) hangs, a second hardware request is refused as busy at once, and
// `stop` answers with an error when its halt cannot go through.
#include "pthead/daemon/service.h"

#include <gtest/gtest.h>

#include <asio/executor_work_guard.hpp>
#include <asio/post.hpp>
#include <condition_variable>
#include <filesystem>
#include <thread>

namespace pthead::daemon {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace fs = std::filesystem;

// Every hardware call passes it; while held, calls wait until released.
class Gate {
 public:
  void Pass() {
    std::unique_lock lock(mu_);
    ++waiting_;
    cv_.notify_all();
    cv_.wait(lock, [&] { return !held_; });
    --waiting_;
  }
  void Hold() {
    std::lock_guard lock(mu_);
    held_ = true;
  }
  void Release() {
    {
      std::lock_guard lock(mu_);
      held_ = false;
    }
    cv_.notify_all();
  }
  // Whether a call is waiting at the gate within `limit`.
  bool SomeoneWaits(std::chrono::milliseconds limit) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, limit, [&] { return waiting_ > 0; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool held_ = false;
  int waiting_ = 0;
};

class HangingUnit : public drivers::PanTiltUnit {
 public:
  explicit HangingUnit(Gate& gate) : gate_(gate) {}
  Status Open() override { return {}; }
  Result<drivers::Steps> Position() override {
    gate_.Pass();
    return drivers::Steps{};
  }
  Status MoveTo(const drivers::Steps&) override {
    gate_.Pass();
    return {};
  }
  Status AwaitStopped(std::chrono::milliseconds) override {
    gate_.Pass();
    return {};
  }
  Status Halt() override {
    gate_.Pass();
    return {};
  }
  Status SetSpeeds(const drivers::AxisSpeed&, const drivers::AxisSpeed&) override {
    gate_.Pass();
    return {};
  }
  Result<drivers::PanTiltSpeeds> Speeds() override {
    gate_.Pass();
    return drivers::PanTiltSpeeds{{1000, 4000}, {1000, 4000}};
  }
  Status Home() override {
    gate_.Pass();
    return {};
  }
  [[nodiscard]] drivers::StepSize Resolution() const override { return {}; }
  [[nodiscard]] drivers::StepLimits Limits() const override { return {-1000, 1000, -1000, 1000}; }
  [[nodiscard]] std::string Describe() const override { return "hanging unit"; }

 private:
  Gate& gate_;
};

class HangingCamera : public drivers::Camera {
 public:
  explicit HangingCamera(Gate& gate) : gate_(gate) {}
  Status Start() override { return {}; }
  Status Stop() override { return {}; }
  Result<drivers::Frame> FrameAfter(std::int64_t after_ns, std::chrono::milliseconds) override {
    gate_.Pass();
    return drivers::Frame{cv::Mat(48, 64, CV_8UC1, cv::Scalar(128)), after_ns, 1};
  }
  Result<drivers::LensState> Lens() override { return drivers::LensState{}; }
  [[nodiscard]] std::string Describe() const override { return "hanging camera"; }

 private:
  Gate& gate_;
};

// Collects what the service sends, from the IO thread.
class FakeClient : public Client {
 public:
  void Send(std::string line) override {
    std::lock_guard lock(mu_);
    lines_.push_back(std::move(line));
    cv_.notify_all();
  }
  // The reply to request `id`, if it comes within `limit`.
  std::optional<json> Reply(int id, std::chrono::milliseconds limit) {
    std::unique_lock lock(mu_);
    std::optional<json> found;
    cv_.wait_for(lock, limit, [&] {
      for (const auto& line : lines_) {
        json j = json::parse(line);
        if (j.value("id", json()) == id) found = j;
      }
      return found.has_value();
    });
    return found;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::string> lines_;
};

class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto config = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
    ASSERT_TRUE(config.ok()) << config.error().message;
    dir_ = fs::temp_directory_path() /
           ("pthead-service-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    config->state_dir = dir_.string();
    auto devices = Devices::Of(std::make_unique<HangingUnit>(gate_), [this] {
      return Result<std::unique_ptr<drivers::Camera>>(std::make_unique<HangingCamera>(gate_));
    });
    ASSERT_TRUE(devices.ok());
    auto head = Head::Start(std::move(*devices), *config);
    ASSERT_TRUE(head.ok()) << head.error().message;
    auto store = Store::Open(dir_);
    ASSERT_TRUE(store.ok()) << store.error().message;
    service_.emplace(io_, *config, std::move(*head), std::move(*store));
    io_thread_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    gate_.Release();
    if (service_) {
      // Destroyed on the IO thread, as ptheadd does after its loop.
      guard_.reset();
      io_.stop();
      io_thread_.join();
      service_.reset();
    }
    fs::remove_all(dir_);
  }

  // Sends a request as a client would; its id.
  int Send(const std::string& method, const json& params = json::object()) {
    const int id = next_id_++;
    const std::string line =
        json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", params}}.dump();
    asio::post(io_, [this, line] { service_->HandleLine(client_, line); });
    return id;
  }

  // `status` answers, within 100 ms each time, `busy_with` and `state` as expected.
  void StatusAnswersAtOnce(const json& busy_with, const std::string& state) {
    for (int i = 0; i < 10; ++i) {
      const auto start = std::chrono::steady_clock::now();
      const auto reply = client_->Reply(Send("status"), 100ms);
      ASSERT_TRUE(reply.has_value())
          << "status did not answer within 100 ms while a hardware call hangs";
      EXPECT_LT(std::chrono::steady_clock::now() - start, 100ms);
      EXPECT_EQ((*reply)["result"]["busy_with"], busy_with);
      EXPECT_EQ((*reply)["result"]["state"], state);
    }
  }

  Gate gate_;
  fs::path dir_;
  asio::io_context io_;
  asio::executor_work_guard<asio::io_context::executor_type> guard_ = asio::make_work_guard(io_);
  std::optional<Service> service_;
  std::thread io_thread_;
  std::shared_ptr<FakeClient> client_ = std::make_shared<FakeClient>();
  int next_id_ = 1;
};

TEST_F(ServiceTest, StatusAnswersWhileTheMonitorsPositionHangs) {
  gate_.Hold();
  ASSERT_TRUE(gate_.SomeoneWaits(2s));  // the monitor polls every 0.5 s
  StatusAnswersAtOnce(nullptr, "idle");
}

TEST_F(ServiceTest, StatusAnswersWhileAResetHangsAndAStopCannotHalt) {
  gate_.Hold();
  const int home = Send("home");
  ASSERT_TRUE(gate_.SomeoneWaits(1s));
  StatusAnswersAtOnce("home", "homing");
  const auto busy = client_->Reply(Send("move", {{"pan_deg", 1}}), 100ms);
  ASSERT_TRUE(busy.has_value());
  EXPECT_EQ((*busy)["error"]["data"]["error"], "busy");

  // The halt hangs too: stop says so after a second, and meanwhile nobody waits.
  const int stop = Send("stop");
  StatusAnswersAtOnce("home", "homing");
  const auto stopped = client_->Reply(stop, 3s);
  ASSERT_TRUE(stopped.has_value());
  EXPECT_EQ((*stopped)["error"]["data"]["error"], "timeout");
  EXPECT_NE(
      (*stopped)["error"]["message"].get<std::string>().find("the motors may still be moving"),
      std::string::npos);

  gate_.Release();  // the stop goes through as the reset ends: the reset was stopped
  const auto homed = client_->Reply(home, 3s);
  ASSERT_TRUE(homed.has_value());
  EXPECT_EQ((*homed)["error"]["data"]["error"], "cancelled") << homed->dump();
  const auto next = client_->Reply(Send("stop"), 3s);
  ASSERT_TRUE(next.has_value());
  EXPECT_EQ((*next)["result"]["stopped"], true) << next->dump();
}

TEST_F(ServiceTest, StatusAnswersWhileAMoveHangs) {
  gate_.Hold();
  const int move = Send("move", {{"pan_deg", 1}});
  ASSERT_TRUE(gate_.SomeoneWaits(1s));
  StatusAnswersAtOnce("move", "moving");
  gate_.Release();
  ASSERT_TRUE(client_->Reply(move, 3s).has_value());
}

TEST_F(ServiceTest, StatusAnswersWhileAFrameHangs) {
  gate_.Hold();
  const int capture = Send("capture");
  ASSERT_TRUE(gate_.SomeoneWaits(1s));
  StatusAnswersAtOnce("capture", "capturing");
  gate_.Release();
  const auto captured = client_->Reply(capture, 3s);
  ASSERT_TRUE(captured.has_value());
  EXPECT_TRUE(captured->contains("result")) << captured->dump();
}

// A read-only client is told every method it may call, from the method
// table (the list typed by hand left out calibration.export and .report).
TEST_F(ServiceTest, AReadOnlyClientIsToldTheMethodsItMayCall) {
  client_->read_only = true;
  const auto refused = client_->Reply(Send("calibrate"), 2s);
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ((*refused)["error"]["code"], protocol::kForbidden);
  EXPECT_NE((*refused)["error"]["message"].get<std::string>().find(
                "may only call calibration.compare, calibration.export, calibration.get, "
                "calibration.history, "
                "calibration.list, calibration.report, job.get, "
                "status, subscribe"),
            std::string::npos)
      << refused->dump();
  const auto allowed = client_->Reply(Send("status"), 2s);
  ASSERT_TRUE(allowed.has_value());
  EXPECT_TRUE(allowed->contains("result")) << allowed->dump();
}

}  // namespace
}  // namespace pthead::daemon
