// The device factory: each driver chosen independently by the config.
#include "pthead/daemon/devices.h"

#include <gtest/gtest.h>

#include "test_support.h"

namespace pthead::daemon {
namespace {

using namespace std::chrono_literals;

Config SimHead() {
  auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
  EXPECT_TRUE(c.ok()) << c.error().message;
  Config config = *c;
  config.sim.pan_tilt.time_scale = 20;  // fast moves
  return config;
}

class DevicesTest : public test::TempDirTest {
 protected:
  // The serial driver on the simulated firmware served at `link`.
  Config ServedSerialHead(const std::string& link) const {
    Config config = SimHead();
    config.pan_tilt.driver = "serial";
    config.pan_tilt.serial.device = link;
    config.sim_serve_ptu = link;
    return config;
  }
};

TEST_F(DevicesTest, SimulatedUnitAndCamera) {
  auto devices = Devices::Open(SimHead());
  ASSERT_TRUE(devices.ok()) << devices.error().message;
  auto& d = **devices;
  ASSERT_TRUE(d.pan_tilt().MoveTo({300, -200}).ok());
  ASSERT_TRUE(d.pan_tilt().AwaitStopped(5s).ok());
  EXPECT_EQ(*d.pan_tilt().Position(), (drivers::Steps{300, -200}));
  ASSERT_TRUE(d.camera()->Start().ok());
  auto frame = d.camera()->FrameAfter(drivers::MonotonicNowNs(), 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  EXPECT_EQ(frame->image.size(), cv::Size(1280, 960));
}

TEST_F(DevicesTest, SerialDriverOnTheServedFirmwareWithASimulatedCamera) {
  const std::string link = (dir_ / "ptu").string();
  Config config = ServedSerialHead(link);
  auto devices = Devices::Open(config);
  ASSERT_TRUE(devices.ok()) << devices.error().message;
  auto& d = **devices;
  EXPECT_NE(d.pan_tilt().Describe().find("serial PTU on " + link), std::string::npos);
  EXPECT_DOUBLE_EQ(d.pan_tilt().Resolution().pan_deg, 0.0072);
  EXPECT_DOUBLE_EQ(d.pan_tilt().Resolution().tilt_deg, 0.0072);
  ASSERT_TRUE(d.pan_tilt().MoveTo({694, 0}).ok());
  ASSERT_TRUE(d.pan_tilt().AwaitStopped(10s).ok());
  EXPECT_EQ(*d.pan_tilt().Position(), (drivers::Steps{694, 0}));
  EXPECT_EQ(d.camera()->Describe(), "simulated camera");
}

// pan_tilt.speed_deg_s beyond what the unit takes (PU) is refused at start,
// with the unit's range and the key to change.
TEST_F(DevicesTest, ASpeedBeyondTheUnitsRangeIsRefusedAtStart) {
  const std::string link = (dir_ / "ptu").string();
  Config config = ServedSerialHead(link);
  config.sim.firmware.max_speed_steps_s = 1985;
  config.pan_tilt.speed_deg_s = 18;  // 2500 positions a second at 0.0072
  config.pan_tilt.accel_deg_s2 = 40;
  auto devices = Devices::Open(config);
  ASSERT_FALSE(devices.ok());
  EXPECT_EQ(devices.error().message,
            "pan_tilt.speed_deg_s: the PTU's pan axis takes speeds from 0 to 1985 positions/sec "
            "(PL, PU), not 2500; choose a speed within them");
}

TEST_F(DevicesTest, AMissingCameraNamesTheDevice) {
  Config config = SimHead();
  config.camera.driver = "v4l2";
  config.camera.device = (dir_ / "video9").string();
  auto devices = Devices::Open(config);
  ASSERT_FALSE(devices.ok());
  EXPECT_EQ(devices.error().code, ErrorCode::kNotFound);
  EXPECT_EQ(devices.error().message,
            config.camera.device +
                ": cannot open (No such file or directory); is the camera plugged in, and is this "
                "its device?");
}

TEST_F(DevicesTest, AMissingSerialUnitNamesTheDevice) {
  Config config = SimHead();
  config.pan_tilt.driver = "serial";
  config.pan_tilt.serial.device = (dir_ / "ttyUSB9").string();
  config.camera.driver = "v4l2";
  config.camera.device = "/dev/null";
  auto devices = Devices::Open(config);
  ASSERT_FALSE(devices.ok());
  EXPECT_NE(devices.error().message.find(config.pan_tilt.serial.device), std::string::npos)
      << devices.error().message;
}

}  // namespace
}  // namespace pthead::daemon
