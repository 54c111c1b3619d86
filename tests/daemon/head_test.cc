// The head as the daemon drives it, over the simulated unit and the real
// V4L2 driver on the fake device: a camera that goes away is closed, status
// says so, and it is opened again (and streams) once it is back.
#include "pthead/daemon/head.h"

#include <gtest/gtest.h>

#include <thread>

#include "drivers/fake_v4l2.h"

namespace pthead::daemon {
namespace {

using namespace std::chrono_literals;

Config V4l2Head() {
  auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
  EXPECT_TRUE(c.ok()) << c.error().message;
  Config config = *c;
  config.camera.driver = "v4l2";
  config.camera.device = "/dev/video7";
  config.camera.settings.width = 640;
  config.camera.settings.height = 480;
  return config;
}

// The head on the fake V4L2 camera (and the simulated unit), a first frame taken.
Result<std::unique_ptr<Head>> V4l2HeadStreaming(const Config& config,
                                                const std::shared_ptr<test::FakeV4l2>& fake) {
  auto devices = Devices::Open(config, fake);
  if (!devices) return devices.error();
  auto head = Head::Start(std::move(*devices), config);
  if (!head) return head.error();
  auto lease = (*head)->Acquire({Activity::kCapture});
  if (!lease) return lease.error();
  if (auto frame = (*head)->FrameAfter(*lease, drivers::MonotonicNowNs(), 1s); !frame) {
    return frame.error();
  }
  return head;
}

// The head on the simulated devices, four times as fast.
Result<std::unique_ptr<Head>> FastSimHead() {
  auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
  if (!c) return c.error();
  c->sim.pan_tilt.time_scale = 4;
  c->sim.camera.time_scale = 4;
  auto devices = Devices::Open(*c);
  if (!devices) return devices.error();
  return Head::Start(std::move(*devices), *c);
}

// Waits up to `limit` for `done`; whether it came.
template <typename F>
bool Within(std::chrono::milliseconds limit, F done) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

TEST(Head, AV4l2CameraThatGoesAwayIsClosedAndOpenedAgainWhenItIsBack) {
  auto fake = std::make_shared<test::FakeV4l2>(test::FakeV4l2Config{});
  const Config config = V4l2Head();
  auto head = V4l2HeadStreaming(config, fake);
  ASSERT_TRUE(head.ok()) << head.error().message;
  auto lease = (*head)->Acquire({Activity::kCapture});
  ASSERT_TRUE(lease.ok());
  EXPECT_TRUE((*head)->State().camera_gone.empty());

  fake->Unplug();
  auto gone = (*head)->FrameAfter(*lease, drivers::MonotonicNowNs(), 1s);
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.error().code, ErrorCode::kDeviceGone) << gone.error().message;
  const std::string why = (*head)->State().camera_gone;
  EXPECT_NE(why.find("/dev/video7"), std::string::npos) << why;
  // Closed at once: a node held open would come back under another number.
  EXPECT_TRUE(Within(1s, [&] { return fake->OpenFds() == 0; }));
  EXPECT_EQ(fake->Mapped(), 0);
  auto still_gone = (*head)->FrameAfter(*lease, 0, 1s);
  ASSERT_FALSE(still_gone.ok());
  EXPECT_EQ(still_gone.error().code, ErrorCode::kDeviceGone);
  EXPECT_NE(still_gone.error().message.find("the camera is gone (" + why + ")"), std::string::npos)
      << still_gone.error().message;
  // Out for a while: the keeper's tries fail, and it stays gone.
  std::this_thread::sleep_for(1500ms);
  EXPECT_EQ((*head)->State().camera_gone, why);

  fake->Replug();
  ASSERT_TRUE(Within(3s, [&] { return (*head)->State().camera_gone.empty(); }));
  EXPECT_EQ(fake->OpenFds(), 1);
  auto back = (*head)->FrameAfter(*lease, drivers::MonotonicNowNs(), 1s);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->image.size(), cv::Size(640, 480));
  EXPECT_EQ((*head)->DescribeCamera(),
            "v4l2 /dev/video7 (Fake Camera) 640x480 GREY 100 fps; autofocus off");
}

// Plugged back into a bus without the bandwidth for the format asked for:
// status says so in words that point at the bus, and the keeper goes on
// trying until the bandwidth is there.
TEST(Head, ACameraBackWithoutTheUsbBandwidthSaysSoAndIsTriedAgain) {
  test::FakeV4l2Config c;
  c.formats = {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG};
  auto fake = std::make_shared<test::FakeV4l2>(c);
  Config config = V4l2Head();
  config.camera.settings.pixel_format = "YUYV";  // asked for: no fallback to MJPG
  auto head = V4l2HeadStreaming(config, fake);
  ASSERT_TRUE(head.ok()) << head.error().message;
  auto lease = (*head)->Acquire({Activity::kCapture});
  ASSERT_TRUE(lease.ok());
  fake->Unplug();
  EXPECT_FALSE((*head)->FrameAfter(*lease, drivers::MonotonicNowNs(), 1s).ok());
  fake->LimitBandwidthToMjpeg(true);
  fake->Replug();
  ASSERT_TRUE(Within(10s, [&] {
    return (*head)->State().camera_gone.find("not enough USB bandwidth") != std::string::npos;
  })) << (*head)->State().camera_gone;
  EXPECT_NE((*head)->State().camera_gone.find("it is back but cannot stream"), std::string::npos);
  fake->LimitBandwidthToMjpeg(false);
  ASSERT_TRUE(Within(10s, [&] { return (*head)->State().camera_gone.empty(); }));
  EXPECT_TRUE((*head)->FrameAfter(*lease, drivers::MonotonicNowNs(), 1s).ok());
}

// A stop and a move that cross: however close the stop comes before the
// move, the move does not start, until the lease's holder resumes.
TEST(Head, AStopRefusesTheLeasesMovesUntilItResumes) {
  auto head = FastSimHead();
  ASSERT_TRUE(head.ok()) << head.error().message;
  drivers::Steps start;
  {
    auto lease = (*head)->Acquire({Activity::kMove});
    ASSERT_TRUE(lease.ok());
    auto here = (*head)->Position(*lease);
    ASSERT_TRUE(here.ok());
    // Away from where a reset ends.
    auto away = (*head)->Move(*lease, {here->pan + 300, here->tilt + 200}, true);
    ASSERT_TRUE(away.ok()) << away.error().message;
    start = *away;
    ASSERT_TRUE((*head)->Stop().ok());
    const std::int64_t halted_ns = (*head)->LastMotionEndNs();
    const drivers::Steps target{start.pan + 500, start.tilt};
    auto refused = (*head)->Move(*lease, target, true);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kCancelled) << refused.error().message;
    EXPECT_EQ((*head)->Home(*lease).error().code, ErrorCode::kCancelled);
    auto still = (*head)->Position(*lease);
    ASSERT_TRUE(still.ok());
    EXPECT_EQ(*still, start);
    EXPECT_EQ((*head)->LastMotionEndNs(), halted_ns);  // not begun, not even for a step
    (*head)->Resume(*lease);
    auto moved = (*head)->Move(*lease, target, true);
    ASSERT_TRUE(moved.ok()) << moved.error().message;
    EXPECT_EQ(*moved, target);
    ASSERT_TRUE((*head)->Stop().ok());
  }
  // A new lease starts clean.
  auto next = (*head)->Acquire({Activity::kMove});
  ASSERT_TRUE(next.ok());
  EXPECT_TRUE((*head)->Move(*next, start, true).ok());
}

TEST(Head, AStopEndsAMoveNotWaitedForAsCancelled) {
  auto head = FastSimHead();
  ASSERT_TRUE(head.ok()) << head.error().message;
  auto lease = (*head)->Acquire({Activity::kMove});
  ASSERT_TRUE(lease.ok());
  auto here = (*head)->Position(*lease);
  ASSERT_TRUE(here.ok());
  const drivers::Steps target{here->pan + 2000, here->tilt};
  ASSERT_TRUE((*head)->Move(*lease, target, false).ok());
  ASSERT_TRUE((*head)->Stop().ok());
  auto stopped = (*head)->AwaitStopped(*lease);
  ASSERT_FALSE(stopped.ok());
  EXPECT_EQ(stopped.error().code, ErrorCode::kCancelled) << stopped.error().message;
  auto at = (*head)->Position(*lease);
  ASSERT_TRUE(at.ok());
  EXPECT_NE(*at, target);
  // Resumed, the same two calls end where they were sent.
  (*head)->Resume(*lease);
  ASSERT_TRUE((*head)->Move(*lease, target, false).ok());
  auto arrived = (*head)->AwaitStopped(*lease);
  ASSERT_TRUE(arrived.ok()) << arrived.error().message;
  EXPECT_EQ(*arrived, target);
}

}  // namespace
}  // namespace pthead::daemon
