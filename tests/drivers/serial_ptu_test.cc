// The serial PTU driver, through its real libserial code path, against the
// simulated firmware on a pseudo-terminal.
#include "pthead/drivers/serial_ptu.h"

#include <gtest/gtest.h>

#include <thread>

#include "pthead/sim/ptu_firmware.h"
#include "test_support.h"

namespace pthead::drivers {
namespace {

sim::FirmwareConfig Firmware() {
  sim::FirmwareConfig c;
  c.unit.time_scale = 20;
  c.unit.settle_ms = 0;
  c.unit.limits = {-3090, 3090, -907, 1800};
  c.reset_s = 0.5;
  return c;
}

class SerialPtuTest : public ::testing::Test {
 protected:
  static std::string Link() { return pthead::test::TestPath(".link").string(); }
  static SerialPtuConfig Config(const std::string& device) {
    SerialPtuConfig c;
    c.device = device;
    c.reply_timeout_ms = 500;
    c.reset_timeout_ms = 5000;
    return c;
  }
};

TEST_F(SerialPtuTest, OpensTurnsEchoAndVerboseOffAndReadsTheUnit) {
  auto ptu = sim::PtyPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok()) << ptu.error().message;
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_NEAR(unit.StepDegrees(), 0.0072, 1e-12);  // 25.92 arc-seconds
  EXPECT_EQ(unit.Limits().pan_max, 3090);
  EXPECT_EQ(unit.Limits().tilt_min, -907);
  EXPECT_NE(unit.Describe().find("Pan-Tilt Controller"), std::string::npos) << unit.Describe();
}

TEST_F(SerialPtuTest, MovesAndReportsTheStepsReached) {
  auto ptu = sim::PtyPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({694, 694}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(*unit.Position(), (Steps{694, 694}));
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(*unit.Position(), (Steps{0, 0}));
}

TEST_F(SerialPtuTest, SetsSpeedAndAccelerationPerAxis) {
  auto ptu = sim::PtyPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.SetSpeeds({1500, 6000}, {1200, 5000}).ok());
  const sim::SimPanTiltUnit& head = (*ptu)->firmware().unit();
  EXPECT_EQ(head.PanProfile().speed_steps_s, 1500);
  EXPECT_EQ(head.PanProfile().accel_steps_s2, 6000);
  EXPECT_EQ(head.TiltProfile().speed_steps_s, 1200);
  EXPECT_EQ(head.TiltProfile().accel_steps_s2, 5000);
  const Status bad = unit.SetSpeeds({0, 6000}, {1200, 5000});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "the PTU refused PS0: Illegal Command Argument");
}

TEST_F(SerialPtuTest, LimitsComeBackInTheUnitsOwnWords) {
  auto ptu = sim::PtyPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  const Status st = unit.MoveTo({4000, 0});
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kLimit);
  EXPECT_EQ(st.error().message, "the PTU refused PP4000: Maximum allowable Pan position is 3090");
}

TEST_F(SerialPtuTest, ADroppedALateAndAGarbledReplyAreErrors) {
  // Opening a unit with `faults` fails with `code`, the message saying `words`.
  auto expect_open_fails = [](sim::FirmwareFaults faults, const std::string& suffix, ErrorCode code,
                              const std::string& words) {
    sim::FirmwareConfig c = Firmware();
    c.faults = faults;
    auto ptu = sim::PtyPtu::Start(c, Link() + suffix);
    ASSERT_TRUE(ptu.ok());
    SerialPtu unit(Config((*ptu)->device()));
    const Status st = unit.Open();
    ASSERT_FALSE(st.ok()) << suffix;
    EXPECT_EQ(st.error().code, code) << st.error().message;
    EXPECT_NE(st.error().message.find(words), std::string::npos) << st.error().message;
  };
  // ED, FT answered; CI's reply lost.
  expect_open_fails({.drop_every = 3}, "-lossy", ErrorCode::kTimeout, "did not answer CI");
  expect_open_fails({.delay_ms = 800}, "-late", ErrorCode::kTimeout, "did not answer ED");
  // ED, FT, CI answered; LE garbled.
  expect_open_fails({.corrupt_every = 4}, "-bad", ErrorCode::kParse, "to LE: not a PTU reply");
}

TEST_F(SerialPtuTest, AHangUpMidMoveIsAnErrorAndTheUnitIsReopened) {
  sim::FirmwareConfig c = Firmware();
  c.unit.time_scale = 1;
  auto ptu = sim::PtyPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({3000, 0}).ok());
  (*ptu)->HangUp();
  auto gone = unit.Position();
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.error().code, ErrorCode::kDeviceGone);
  EXPECT_NE(gone.error().message.find("hung up"), std::string::npos) << gone.error().message;
  EXPECT_EQ(unit.Position().error().code, ErrorCode::kDeviceGone);  // still unplugged
  ASSERT_TRUE((*ptu)->Replug().ok());
  auto back = unit.Position();
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(unit.Halt().ok());
}

TEST_F(SerialPtuTest, HaltFromAnotherThreadEndsAWait) {
  sim::FirmwareConfig c = Firmware();
  c.unit.time_scale = 1;  // a 1.5 s move
  auto ptu = sim::PtyPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({3000, 0}).ok());
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    EXPECT_TRUE(unit.Halt().ok());
  });
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  stopper.join();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(1200));
  EXPECT_LT(unit.Position()->pan, 3000);
}

}  // namespace
}  // namespace pthead::drivers
