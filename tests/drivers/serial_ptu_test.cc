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
  // Opens, sets speeds of its own (not the unit's defaults) and moves away
  // from home: what a power cycle then loses.
  static void OpenSetSpeedsAndMove(SerialPtu& unit) {
    ASSERT_TRUE(unit.Open().ok());
    ASSERT_TRUE(unit.SetSpeeds({1500, 6000}, {1200, 5000}).ok());
    ASSERT_TRUE(unit.MoveTo({500, 100}).ok());
    ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  }
};

TEST_F(SerialPtuTest, OpensTurnsEchoAndVerboseOffAndReadsTheUnit) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok()) << ptu.error().message;
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_NEAR(unit.Resolution().pan_deg, 0.0072, 1e-12);  // 25.92 arc-seconds
  EXPECT_NEAR(unit.Resolution().tilt_deg, 0.0072, 1e-12);
  EXPECT_EQ(unit.Limits().pan_max, 3090);
  EXPECT_EQ(unit.Limits().tilt_min, -907);
  EXPECT_NE(unit.Describe().find("Pan-Tilt Controller"), std::string::npos) << unit.Describe();
}

TEST_F(SerialPtuTest, MovesAndReportsTheStepsReached) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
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
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.SetSpeeds({1500, 6000}, {1200, 5000}).ok());
  const sim::SimPanTiltUnit& head = (*ptu)->firmware().unit();
  EXPECT_EQ(head.PanProfile().speed_steps_s, 1500);
  EXPECT_EQ(head.PanProfile().accel_steps_s2, 6000);
  EXPECT_EQ(head.TiltProfile().speed_steps_s, 1200);
  EXPECT_EQ(head.TiltProfile().accel_steps_s2, 5000);
  // Read back through the queries (PS, TS, PA, TA without an argument).
  auto speeds = unit.Speeds();
  ASSERT_TRUE(speeds.ok()) << speeds.error().message;
  EXPECT_EQ(speeds->pan.steps_per_s, 1500);
  EXPECT_EQ(speeds->pan.steps_per_s2, 6000);
  EXPECT_EQ(speeds->tilt.steps_per_s, 1200);
  EXPECT_EQ(speeds->tilt.steps_per_s2, 5000);
  const Status bad = unit.SetSpeeds({0, 6000}, {1200, 5000});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "the PTU refused PS0: Illegal Command Argument");
}

TEST_F(SerialPtuTest, LimitsComeBackInTheUnitsOwnWords) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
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
  auto expect_open_fails = [](auto fault, const std::string& suffix, ErrorCode code,
                              const std::string& words) {
    sim::FirmwareConfig c = Firmware();
    fault(c.faults);
    auto ptu = sim::ServedPtu::Start(c, Link() + suffix);
    ASSERT_TRUE(ptu.ok());
    SerialPtu unit(Config((*ptu)->device()));
    const Status st = unit.Open();
    ASSERT_FALSE(st.ok()) << suffix;
    EXPECT_EQ(st.error().code, code) << st.error().message;
    EXPECT_NE(st.error().message.find(words), std::string::npos) << st.error().message;
  };
  // The echo of the opening delimiter, ED and FT answered; PP's reply lost.
  expect_open_fails([](sim::FirmwareFaults& f) { f.drop_every = 4; }, "-lossy", ErrorCode::kTimeout,
                    "did not answer PP");
  expect_open_fails([](sim::FirmwareFaults& f) { f.delay_ms = 800; }, "-late", ErrorCode::kTimeout,
                    "did not answer");
  // ..., PP, I answered; CI garbled.
  expect_open_fails([](sim::FirmwareFaults& f) { f.corrupt_every = 6; }, "-bad", ErrorCode::kParse,
                    "to CI: not a PTU reply");
}

TEST_F(SerialPtuTest, AHangUpMidMoveIsAnErrorAndTheUnitIsReopened) {
  sim::FirmwareConfig c = Firmware();
  c.unit.time_scale = 1;
  auto ptu = sim::ServedPtu::Start(c, Link());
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

// An Ethernet unit (PTU-E46, D48E): the same protocol over TCP, the same
// handshake, and a dropped connection is a hang-up, reconnected later.
TEST_F(SerialPtuTest, AnEthernetUnitOverTcpMovesAndIsReconnectedAfterADrop) {
  auto ptu = sim::ServedPtu::StartTcp(Firmware(), 0);
  ASSERT_TRUE(ptu.ok()) << ptu.error().message;
  ASSERT_EQ((*ptu)->device().rfind("tcp:127.0.0.1:", 0), 0u);
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_NE(unit.Describe().find("serial PTU on tcp:127.0.0.1:"), std::string::npos);
  EXPECT_EQ(unit.Limits().pan_max, 3090);
  ASSERT_TRUE(unit.MoveTo({694, 100}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(*unit.Position(), (Steps{694, 100}));
  (*ptu)->HangUp();
  const auto gone = unit.Position();
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.error().code, ErrorCode::kDeviceGone) << gone.error().message;
  const Status refused = unit.Open();  // nobody listens: a message that says what to check
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("cannot connect to the PTU at tcp:127.0.0.1:"),
            std::string::npos)
      << refused.error().message;
  ASSERT_TRUE((*ptu)->Replug().ok());
  auto back = unit.Position();
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(*back, (Steps{694, 100}));
}

TEST_F(SerialPtuTest, ATcpDeviceThatIsNotHostAndPortIsRefused) {
  SerialPtu unit(Config("tcp:nowhere:40x0"));
  const Status s = unit.Open();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(s.error().message,
            "tcp:nowhere:40x0: expected tcp:HOST:PORT (an Ethernet PTU listens on 4000)");
}

// A missing device is named as missing (libserial says "Bad file
// descriptor"), and a file that is no serial device as such.
TEST_F(SerialPtuTest, AMissingDeviceOrOneThatIsNoPortIsNamed) {
  SerialPtu missing(Config("/dev/pthead-no-such-tty"));
  Status s = missing.Open();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kDeviceGone);
  EXPECT_EQ(s.error().message.rfind(
                "cannot open the PTU at /dev/pthead-no-such-tty: no such device (is its serial "
                "adapter plugged in?",
                0),
            0u)
      << s.error().message;
  SerialPtu file(Config(PTHEAD_SOURCE_DIR "/README.md"));
  s = file.Open();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("README.md is not a serial device"), std::string::npos)
      << s.error().message;
}

TEST_F(SerialPtuTest, HaltFromAnotherThreadEndsAWait) {
  sim::FirmwareConfig c = Firmware();
  c.unit.time_scale = 1;  // a 1.5 s move
  auto ptu = sim::ServedPtu::Start(c, Link());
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

// Real behaviours (docs/drivers.md has the table with their sources).

TEST_F(SerialPtuTest, EachAxisHasItsOwnResolution) {
  sim::FirmwareConfig c = Firmware();
  c.unit.step = {92.5714 / 3600, 46.2857 / 3600};  // Hamlib's defaults for a FLIR unit
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_NEAR(unit.Resolution().pan_deg, 92.5714 / 3600, 1e-9);
  EXPECT_NEAR(unit.Resolution().tilt_deg, 46.2857 / 3600, 1e-9);
}

TEST_F(SerialPtuTest, AUnitLeftInSlavedModeIsPutInImmediateMode) {
  sim::FirmwareConfig c = Firmware();
  c.start_slaved = true;  // it would hold PP/TP until A, and report the old position
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({694, 694}).ok());
  const Status st = unit.AwaitStopped(std::chrono::milliseconds(5000));
  ASSERT_TRUE(st.ok()) << st.error().message;
  EXPECT_EQ(*unit.Position(), (Steps{694, 694}));
}

TEST_F(SerialPtuTest, AMoveThatStopsShortWithoutAHaltIsAMotorFault) {
  sim::FirmwareConfig c = Firmware();
  c.unit.stall_fraction = 0.5;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({1000, 0}).ok());
  const Status st = unit.AwaitStopped(std::chrono::milliseconds(5000));
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kMotorFault);
  EXPECT_NE(st.error().message.find("steps, asked for pan 1000, tilt 0"), std::string::npos)
      << st.error().message;
  EXPECT_LT(unit.Position()->pan, 1000);
}

TEST_F(SerialPtuTest, APowerUpBannerIsNotTakenForTheReplyToEchoOff) {
  sim::FirmwareConfig c = Firmware();
  c.power_up_ms = 300;  // ED is lost while it powers up, then "Initializing...*"
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  const Status st = unit.Open();
  ASSERT_TRUE(st.ok()) << st.error().message;
  ASSERT_TRUE(unit.MoveTo({100, 200}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(*unit.Position(), (Steps{100, 200}));
}

TEST_F(SerialPtuTest, AHalfSentCommandIsEndedBeforeEchoOff) {
  sim::FirmwareConfig c = Firmware();
  c.faults.pending = "PP12";  // "ED" would become "PP12ED"
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  const Status st = unit.Open();
  ASSERT_TRUE(st.ok()) << st.error().message;
  EXPECT_TRUE(unit.Position().ok());
}

TEST_F(SerialPtuTest, ANetworkedUnitIsNamedAndCanBeSelected) {
  sim::FirmwareConfig c = Firmware();
  c.unit_id = 5;  // answers only while "_5" is selected (manual 7.3.2)
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  {
    SerialPtu unit(Config((*ptu)->device()));
    const Status st = unit.Open();
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, ErrorCode::kNotFound) << st.error().message;
    EXPECT_NE(st.error().message.find("network unit 5"), std::string::npos) << st.error().message;
    EXPECT_NE(st.error().message.find("pan_tilt.unit_id"), std::string::npos);
  }
  SerialPtuConfig config = Config((*ptu)->device());
  config.unit_id = 5;
  SerialPtu unit(config);
  const Status st = unit.Open();
  ASSERT_TRUE(st.ok()) << st.error().message;
  ASSERT_TRUE(unit.MoveTo({300, 0}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(unit.Position()->pan, 300);
}

TEST_F(SerialPtuTest, LostSynchronyIsAFaultUntilAReset) {
  sim::FirmwareConfig c = Firmware();
  c.faults.lose_sync_at_move = 1;  // PP1000 stops halfway, then "!P"
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({1000, 0}).ok());
  const Status waited = unit.AwaitStopped(std::chrono::milliseconds(5000));
  ASSERT_FALSE(waited.ok());
  EXPECT_EQ(waited.error().code, ErrorCode::kMotorFault) << waited.error().message;
  for (const Status& st : {unit.MoveTo({0, 0}), Status(unit.Position().error())}) {
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, ErrorCode::kMotorFault);
    EXPECT_NE(st.error().message.find("lost synchrony on the pan axis"), std::string::npos)
        << st.error().message;
    EXPECT_NE(st.error().message.find("home"), std::string::npos);
  }
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(*unit.Position(), (Steps{0, 0}));
  EXPECT_TRUE(unit.MoveTo({100, 0}).ok());
}

// The power goes while the line stays up (a USB-serial adapter powered by
// the host): in reset mode RD the unit keeps no position, so every move and
// position is refused until a reset; the speeds set are set again.
TEST_F(SerialPtuTest, APowerCycleInRdIsAFaultUntilAResetAndTheSpeedsAreSetAgain) {
  sim::FirmwareConfig c = Firmware();
  c.reset_on_power_up = false;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  OpenSetSpeedsAndMove(unit);
  if (HasFatalFailure()) return;
  (*ptu)->PowerCycle(200);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  for (const Status& st : {Status(unit.Position().error()), unit.MoveTo({0, 0})}) {
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, ErrorCode::kMotorFault);
    EXPECT_NE(st.error().message.find("was power-cycled and did not home itself"),
              std::string::npos)
        << st.error().message;
    EXPECT_NE(st.error().message.find("home the head"), std::string::npos);
  }
  const sim::SimPanTiltUnit& head = (*ptu)->firmware().unit();
  EXPECT_EQ(head.PanProfile().speed_steps_s, 1500);  // set again after the power-up
  EXPECT_EQ(head.TiltProfile().accel_steps_s2, 5000);
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(*unit.Position(), (Steps{0, 0}));
  EXPECT_EQ(head.Target(), (Steps{0, 0}));  // truly home, not where the counter restarted
  ASSERT_TRUE(unit.MoveTo({100, 0}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(*unit.Position(), (Steps{100, 0}));
}

// In reset mode RE the unit homes itself as it powers up: nothing to latch,
// the handshake and the speeds are redone and the next query answers.
TEST_F(SerialPtuTest, APowerCycleInReRecoversByItself) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  OpenSetSpeedsAndMove(unit);
  if (HasFatalFailure()) return;
  (*ptu)->PowerCycle(100);
  // The query may meet the unit while it is off, homing, or up again.
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  Result<Steps> at = unit.Position();
  while (!at.ok() && at.error().code == ErrorCode::kTimeout &&
         std::chrono::steady_clock::now() < end) {
    at = unit.Position();
  }
  ASSERT_TRUE(at.ok()) << at.error().message;
  EXPECT_EQ(*at, (Steps{0, 0}));
  auto speeds = unit.Speeds();
  ASSERT_TRUE(speeds.ok()) << speeds.error().message;
  EXPECT_EQ(speeds->pan.steps_per_s, 1500);
  EXPECT_EQ(speeds->tilt.steps_per_s2, 5000);
  EXPECT_TRUE(unit.MoveTo({200, 0}).ok());
}

// A site's user limits keep the camera off its mount: the driver keeps the
// unit in LU and moves within them, never widening them to the factory's.
TEST_F(SerialPtuTest, UserLimitsAreKeptAndNeverWidened) {
  sim::FirmwareConfig c = Firmware();
  c.limit_mode = LimitMode::kUser;
  c.user_limits = StepLimits{-1000, 1000, -300, 300};
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_EQ((*ptu)->firmware().limit_mode(), LimitMode::kUser);
  const StepLimits l = unit.Limits();
  EXPECT_EQ(l.pan_min, -1000);
  EXPECT_EQ(l.pan_max, 1000);
  EXPECT_EQ(l.tilt_min, -300);
  EXPECT_EQ(l.tilt_max, 300);
  EXPECT_NE(unit.Describe().find("user limits"), std::string::npos) << unit.Describe();
  const Status beyond = unit.MoveTo({2000, 0});  // within the factory's 3090
  ASSERT_FALSE(beyond.ok());
  EXPECT_EQ(beyond.error().code, ErrorCode::kLimit) << beyond.error().message;
  // A reset keeps them too.
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(unit.Limits().pan_max, 1000);
}

TEST_F(SerialPtuTest, LimitsLeftDisabledAreEnforced) {
  sim::FirmwareConfig c = Firmware();
  c.limit_mode = LimitMode::kDisabled;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_EQ((*ptu)->firmware().limit_mode(), LimitMode::kFactory);
  EXPECT_EQ(unit.MoveTo({4000, 0}).error().code, ErrorCode::kLimit);
}

// Continuous pan (PCE): no pan limits; the reach is one turn either way.
TEST_F(SerialPtuTest, AContinuousPanUnitHasNoPanLimits) {
  sim::FirmwareConfig c = Firmware();
  c.continuous_pan = true;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_EQ(unit.Limits().pan_min, -25000);  // 180 degrees at 0.0072
  EXPECT_EQ(unit.Limits().pan_max, 25000);
  EXPECT_EQ(unit.Limits().tilt_max, 1800);
  EXPECT_TRUE(unit.MoveTo({4000, 0}).ok());  // past the factory's 3090
}

// Hold power left off: at rest an axis falls to a full-step detent, so the
// steps reached are not where the head is. The driver sets regular hold.
TEST_F(SerialPtuTest, HoldPowerLeftOffIsSetToRegularSoTheAxesStayWhereTheyStopped) {
  sim::FirmwareConfig c = Firmware();
  c.hold_power = HoldPower::kOff;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_EQ((*ptu)->firmware().hold_power(0), HoldPower::kRegular);
  EXPECT_EQ((*ptu)->firmware().hold_power(1), HoldPower::kRegular);
  ASSERT_TRUE(unit.MoveTo({501, -95}).ok());  // neither on a 7-step detent
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // time to fall, were it off
  EXPECT_EQ(*(*ptu)->firmware().unit().Position(), (Steps{501, -95}));
  EXPECT_EQ(*unit.Position(), (Steps{501, -95}));
}

TEST_F(SerialPtuTest, HoldPowerKeptAsFoundRefusesAUnitWithItOff) {
  sim::FirmwareConfig c = Firmware();
  c.hold_power = HoldPower::kOff;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtuConfig keep = Config((*ptu)->device());
  keep.hold_power = HoldSetting::kKeep;
  SerialPtu unit(keep);
  const Status opened = unit.Open();
  ASSERT_FALSE(opened.ok());
  EXPECT_EQ(opened.error().message,
            "the PTU's pan axis has its hold power off (PH answered OFF): at rest it falls to a "
            "full-step detent, a bias at every view; set pan_tilt.hold_power to \"regular\" or "
            "\"low\"");
}

// A unit takes speeds within PL..PU only: one outside is refused before it
// is sent, naming the unit's range.
TEST_F(SerialPtuTest, ASpeedOutsideTheUnitsRangeIsRefusedNamingIt) {
  sim::FirmwareConfig c = Firmware();
  c.min_speed_steps_s = 57;
  c.max_speed_steps_s = 1985;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  const Status fast = unit.SetSpeeds({2500, 6000}, {1000, 5000});
  ASSERT_FALSE(fast.ok());
  EXPECT_EQ(fast.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(fast.error().message,
            "the PTU's pan axis takes speeds from 57 to 1985 positions/sec (PL, PU), not 2500; "
            "choose a speed within them");
  EXPECT_NE(unit.SetSpeeds({1000, 6000}, {20, 5000}).error().message.find("tilt axis"),
            std::string::npos);
  EXPECT_TRUE(unit.SetSpeeds({1985, 6000}, {57, 5000}).ok());
}

// A slow axis takes a long while a step: standing still between two polls
// is no stall.
TEST_F(SerialPtuTest, ASlowAxisIsNotTakenForAStalledOne) {
  sim::FirmwareConfig c = Firmware();
  c.unit.time_scale = 1;
  c.unit.pan = {4, 100};  // 4 steps a second
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({6, 0}).ok());
  const Status waited = unit.AwaitStopped(std::chrono::milliseconds(10000));
  EXPECT_TRUE(waited.ok()) << waited.error().message;
  EXPECT_EQ(*unit.Position(), (Steps{6, 0}));
}

TEST_F(SerialPtuTest, ALateReplyIsNotTakenForTheNextCommandsAnswer) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({100, 200}).ok());
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  (*ptu)->DelayNextReply(700);  // PP's "* 100" comes after its 500 ms
  auto late = unit.Position();
  ASSERT_FALSE(late.ok());
  EXPECT_EQ(late.error().code, ErrorCode::kTimeout);
  auto next = unit.Position();  // TP must not read "* 100"
  ASSERT_TRUE(next.ok()) << next.error().message;
  EXPECT_EQ(*next, (Steps{100, 200}));
}

TEST_F(SerialPtuTest, ALateReplyIsNotTakenForAMovesAnswer) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  (*ptu)->DelayNextReply(700);  // PP's "* 0" comes after its 500 ms
  ASSERT_EQ(unit.Position().error().code, ErrorCode::kTimeout);
  // PP5000 must not read "* 0" as its answer, and so miss its refusal.
  const Status moved = unit.MoveTo({5000, 0});
  ASSERT_FALSE(moved.ok());
  EXPECT_EQ(moved.error().code, ErrorCode::kLimit) << moved.error().message;
  EXPECT_NE(moved.error().message.find("PP5000"), std::string::npos) << moved.error().message;
  auto at = unit.Position();
  ASSERT_TRUE(at.ok()) << at.error().message;
  EXPECT_EQ(*at, (Steps{0, 0}));
}

TEST_F(SerialPtuTest, AStaleReplyDoesNotEndTheWaitForAReset) {
  auto ptu = sim::ServedPtu::Start(Firmware(), Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  (*ptu)->DelayNextReply(700);  // PP300's "*" comes after its 500 ms, during R
  ASSERT_EQ(unit.MoveTo({300, 300}).error().code, ErrorCode::kTimeout);
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(*unit.Position(), (Steps{0, 0}));
}

TEST_F(SerialPtuTest, AResetFindsTheLimitsAnew) {
  sim::FirmwareConfig c = Firmware();
  c.faults.reset_narrows_steps = 10;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  EXPECT_EQ(unit.Limits().pan_max, 3090);
  ASSERT_TRUE(unit.Home().ok());
  EXPECT_EQ(unit.Limits().pan_max, 3080);
  EXPECT_EQ(unit.Limits().tilt_min, -897);
}

TEST_F(SerialPtuTest, ProfileChangesGetTheirOwnTimeAndWaitForRest) {
  sim::FirmwareConfig c = Firmware();
  c.profile_change_ms = 700;  // longer than a reply's 500 ms
  c.unit.time_scale = 1;
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  const Status set = unit.SetSpeeds({1500, 6000}, {1200, 5000});
  ASSERT_TRUE(set.ok()) << set.error().message;
  EXPECT_EQ((*ptu)->firmware().unit().TiltProfile().accel_steps_s2, 5000);
  ASSERT_TRUE(unit.MoveTo({3000, 0}).ok());
  const Status moving = unit.SetSpeeds({1000, 6000}, {1000, 5000});
  ASSERT_FALSE(moving.ok());
  EXPECT_EQ(moving.error().code, ErrorCode::kBusy) << moving.error().message;
  EXPECT_TRUE(unit.Halt().ok());
}

TEST_F(SerialPtuTest, HaltDuringAResetDoesNotWait) {
  sim::FirmwareConfig c = Firmware();
  c.reset_s = 2.0 * c.unit.time_scale;  // 2 s
  auto ptu = sim::ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  SerialPtu unit(Config((*ptu)->device()));
  ASSERT_TRUE(unit.Open().ok());
  std::thread homing([&] { EXPECT_TRUE(unit.Home().ok()); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(unit.Halt().ok());
  (void)unit.Limits();
  (void)unit.Describe();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(100));
  homing.join();
  EXPECT_EQ(*unit.Position(), (Steps{0, 0}));  // the halt's reply did not confuse it
}

}  // namespace
}  // namespace pthead::drivers
