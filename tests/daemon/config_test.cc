#include "pthead/daemon/config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace pthead::daemon {
namespace {

namespace fs = std::filesystem;

class ConfigTest : public ::testing::Test {
 protected:
  std::string Write(const std::string& text) {
    const fs::path p =
        fs::temp_directory_path() / ("pthead-config-" + std::to_string(::getpid()) + ".json");
    std::ofstream(p) << text;
    return p.string();
  }
  std::string ErrorOf(const std::string& text) {
    const std::string f = Write(text);
    auto c = LoadConfig(f);
    fs::remove(f);
    return c.ok() ? "(valid)" : c.error().message.substr(f.size() + 2);
  }
};

const char* kChart =
    R"("chart": {"type": "chessboard", "inner_corners": [9, 6], "square_size_m": 0.025})";

TEST_F(ConfigTest, TheShippedSimConfigIsValid) {
  auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->pan_tilt.driver, "sim");
  EXPECT_EQ(c->sim.scene.intrinsics.ku, 1400);
  EXPECT_EQ(c->sim.scene.base_from_world.t.z(), 1.0);
  EXPECT_EQ(c->sim.render.supersampling, 8);
}

TEST_F(ConfigTest, TheInstalledHardwareConfigIsValid) {
  auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/ptheadd.json");
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->pan_tilt.driver, "serial");
  EXPECT_EQ(c->pan_tilt.serial.device, "/dev/ttyUSB0");
  EXPECT_EQ(c->camera.driver, "v4l2");
  EXPECT_EQ(c->sequence.settle_ms, 500);
  ASSERT_TRUE(c->limits.tilt_deg.has_value());
  EXPECT_EQ((*c->limits.tilt_deg)[1], 30);
}

TEST_F(ConfigTest, SequenceLimitsAndServerKeys) {
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "limits": {"pan_deg": [10, -10]}})"),
            "$.limits.pan_deg: expected min below max, got an array of 2");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sequence": {"motions": []}})"),
            "$.sequence.motions: expected an array of 2 to 64 motions, got an array of 0");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sequence": {"motions": [{"tilt_deg": 5}]}})"),
            "$.sequence.motions: expected an array of 2 to 64 motions, got an array of 1");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "sequence": {"motions": [{"pan_deg": 100}, {"tilt_deg": 5}]}})"),
            "$.sequence.motions[0].pan_deg: expected a number from -90 to 90, got 100");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "sequence": {"motions": [{"tilt_deg": 5}, {"tlt_deg": 5}]}})"),
            "$.sequence.motions[1].tlt_deg: unknown member; did you mean tilt_deg? (known: "
            "pan_deg, tilt_deg)");
  EXPECT_EQ(
      ErrorOf(std::string("{") + kChart + R"(, "sequence": {"motions": [{"tilt_deg": 5}, {}]}})"),
      "$.sequence.motions[1]: expected a motion: pan_deg or tilt_deg not 0, got an object");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sequence": {"frames_per_view": 0}})"),
            "$.sequence.frames_per_view: expected an integer from 1 to 64, got 0");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sequence": {"method": "newton"}})"),
            "$.sequence.method: expected \"lm\", \"ea\" or \"closed-form\", got \"newton\"");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "calibration": {"kinematics": "real"}})"),
            "$.calibration.kinematics: expected \"ideal\" or \"axes\", got \"real\"");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "server": {"max_clients": 0}})"),
            "$.server.max_clients: expected an integer from 1 to 1024, got 0");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "pan_tilt": {"speed_deg_s": 10}})"),
            "$.pan_tilt: give both \"speed_deg_s\" and \"accel_deg_s2\", or neither");
}

// A typo at any level is refused naming the key, where it is and the
// nearest known name, rather than silently keeping a default.
TEST_F(ConfigTest, UnknownKeysAreRefusedWithTheNearestName) {
  const std::string c = std::string("{") + kChart;
  const std::pair<std::string, std::string> cases[] = {
      {c + R"(, "sockett": "/tmp/s"})", "$.sockett: unknown member; did you mean socket?"},
      {c + R"(, "sequense": {}})", "$.sequense: unknown member; did you mean sequence?"},
      {c + R"(, "pan_tilt": {"baudrate": 9600}})",
       "$.pan_tilt.baudrate: unknown member; did you mean baud?"},
      {c + R"(, "camera": {"exposure": 100}})",
       "$.camera.exposure: unknown member; did you mean exposure_us?"},
      {c + R"(, "server": {"max_client": 3}})",
       "$.server.max_client: unknown member; did you mean max_clients?"},
      {c + R"(, "limits": {"pan": [-10, 10]}})", "$.limits.pan: unknown member"},
      {c + R"(, "calibration": {"kinematic": "axes"}})",
       "$.calibration.kinematic: unknown member; did you mean kinematics?"},
      {c + R"(, "sim": {"intrinsic": {}}})",
       "$.sim.intrinsic: unknown member; did you mean intrinsics?"},
      {c + R"(, "sim": {"intrinsics": {"ku": 1, "kv": 1, "u0": 1, "v0": 1, "skw": 0}}})",
       "$.sim.intrinsics.skw: unknown member; did you mean skew?"},
      {c + R"(, "sim": {"pan_tilt": {"faults": {"stall": 0.5}}}})",
       "$.sim.pan_tilt.faults.stall: unknown member"},
      {c + R"(, "sim": {"camera": {"fsp": 10}}})",
       "$.sim.camera.fsp: unknown member; did you mean fps?"},
      {R"({"chart": {"type": "chessboard", "inner_corners": [9, 6], "square_size_m": 0.025,
           "square_size": 0.03}})",
       "$.chart.square_size: unknown member; did you mean square_size_m?"},
  };
  for (const auto& [text, error] : cases) {
    const std::string got = ErrorOf(text);
    EXPECT_EQ(got.substr(0, error.size()), error) << text << "\n" << got;
    EXPECT_NE(got.find("(known: "), std::string::npos) << got;
  }
}

TEST_F(ConfigTest, DefaultsApplyAndDevicesAreChecked) {
  auto f = Write(std::string("{") + kChart + "}");
  auto c = LoadConfig(f);
  fs::remove(f);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->socket, "/run/pthead/ptheadd.sock");
  EXPECT_EQ(c->pan_tilt.serial.baud, 9600);
  EXPECT_EQ(c->pan_tilt.serial.reply_timeout_ms, 1000);
  EXPECT_EQ(c->pan_tilt.serial.hold_power, drivers::HoldSetting::kRegular);
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "pan_tilt": {"hold_power": "off"}})"),
            "$.pan_tilt.hold_power: expected \"regular\", \"low\" or \"keep\", got a string");
  EXPECT_EQ(c->calibration.kinematics, calib::KinematicsModel::kIdeal);
  auto g = Write(std::string("{") + kChart + R"(, "calibration": {"kinematics": "axes"}})");
  auto axes = LoadConfig(g);
  fs::remove(g);
  ASSERT_TRUE(axes.ok()) << axes.error().message;
  EXPECT_EQ(axes->calibration.kinematics, calib::KinematicsModel::kAxes);
  // The verdict's range and thresholds.
  EXPECT_EQ(c->quality.range_m, 5);
  EXPECT_EQ(c->quality.good_px, 0.5);
  EXPECT_EQ(c->quality.poor_px, 5);
  auto q = Write(std::string("{") + kChart + R"(, "quality": {"range_m": 2, "poor_deg": 0.2}})");
  auto quality = LoadConfig(q);
  fs::remove(q);
  ASSERT_TRUE(quality.ok()) << quality.error().message;
  EXPECT_EQ(quality->quality.range_m, 2);
  EXPECT_EQ(quality->quality.poor_deg, 0.2);
  EXPECT_NE(ErrorOf(std::string("{") + kChart + R"(, "quality": {"good_px": 3, "poor_px": 1}})")
                .find("$.quality: a poor threshold below its good one"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string("{") + kChart + R"(, "quality": {"range": 3}})")
                .find("$.quality.range: unknown member; did you mean range_m?"),
            std::string::npos);
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "pan_tilt": {"reply_timeout_ms": 1}})"),
            "$.pan_tilt.reply_timeout_ms: expected an integer from 10 to 60000, got 1");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "pan_tilt": {"driver": "serial"}})"),
            "$.pan_tilt.device: missing (required by the serial driver)");
  EXPECT_EQ(
      ErrorOf(std::string("{") + kChart +
              R"(, "pan_tilt": {"driver": "serial", "device": "/dev/ttyUSB0", "baud": 1234}})"),
      "$.pan_tilt.baud: expected 9600, 19200, 38400, 57600 or 115200, got 1234");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "camera": {"driver": "aravis"}})"),
            "$.camera: an aravis camera needs \"device_id\" or \"address\"");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "camera": {"driver": "aravis", "address": "127.0.0.1"}})"),
            "(valid)");
  EXPECT_EQ(ErrorOf(R"({"socket": 5})"), "$.socket: expected a string, got 5");
  EXPECT_EQ(ErrorOf(R"({})"), "$.chart: missing (required)");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "log_level": "loud"})"),
            "$.log_level: expected one of \"trace\", \"debug\", \"info\", \"warn\", \"error\", got "
            "\"loud\"");
}

TEST_F(ConfigTest, CameraSettingsAndDriverPairs) {
  auto f = Write(std::string("{") + kChart +
                 R"(, "camera": {"driver": "v4l2", "device": "/dev/video2", "width": 1280,
                     "height": 960, "fps": 15, "pixel_format": "Y16", "exposure_us": 5000,
                     "gain": 2, "buffers": 6}})");
  auto c = LoadConfig(f);
  fs::remove(f);
  ASSERT_TRUE(c.ok()) << c.error().message;
  const drivers::CameraSettings& s = c->camera.settings;
  EXPECT_EQ(s.width, 1280);
  EXPECT_EQ(s.height, 960);
  EXPECT_EQ(s.fps, 15);
  EXPECT_EQ(s.pixel_format, "Y16");
  EXPECT_EQ(s.exposure_us, 5000);
  EXPECT_EQ(s.gain, 2);
  EXPECT_EQ(s.buffers, 6);
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "camera": {"width": 640}})"),
            "$.camera: give both \"width\" and \"height\", or neither");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "camera": {"buffers": 1}})"),
            "$.camera.buffers: expected an integer from 2 to 32, got 1");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "pan_tilt": {"driver": "serial", "device": "/dev/ttyUSB0"}})"),
            "$.camera.driver: a simulated camera needs the simulated head: set pan_tilt.driver to "
            "\"sim\", or sim.serve_ptu to the serial device");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "pan_tilt": {"driver": "serial", "device": "/tmp/ptu"},
                        "sim": {"serve_ptu": "/tmp/ptu"}})"),
            "(valid)");
}

TEST_F(ConfigTest, SimKeysNameTheirPath) {
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "sim": {"intrinsics": {"ku": 1400, "kv": 1400, "u0": 640}}})"),
            "$.sim.intrinsics.v0: missing (required)");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sim": {"render": {"bit_depth": 12}}})"),
            "$.sim.render.bit_depth: expected 8 or 16, got 12");
  EXPECT_EQ(
      ErrorOf(
          std::string("{") + kChart +
          R"(, "sim": {"camera_from_robot": {"R": [[1,0,0],[0,1,0],[0,0,-1]], "t": [0,0,0]}}})"),
      "$.sim.camera_from_robot.R: expected a rotation matrix (orthonormal, determinant +1)");
}

TEST_F(ConfigTest, SimulatedUnitCameraAndFirmwareKeys) {
  const std::string f = Write(std::string("{") + kChart + R"(, "sim": {
    "time_scale": 10,
    "pan_tilt": {"step_deg": 0.0072, "pan": {"speed_steps_s": 1500, "accel_steps_s2": 5000},
                 "limits": {"pan": [-3090, 3090], "tilt": [-907, 1800]}, "settle_ms": 200,
                 "backlash_steps": 3, "tilt_axis_offset_m": [0, 0.01, 0], "axis_skew_deg": 0.2,
                 "faults": {"stall_fraction": 0.9}},
    "camera": {"fps": 25, "exposure_ms": 8, "buffers": 3, "motion_samples": 4,
               "faults": {"drop_every": 7, "unplug_after_frames": 40}},
    "firmware": {"reset_s": 2, "reset_on_power_up": false, "limit_mode": "user",
                 "user_limits": {"pan": [-1000, 1000]}, "continuous_pan": true,
                 "hold_power": "off", "detent_steps": 8,
                 "faults": {"delay_ms": 50, "hang_up_after": 9, "replug_after_ms": 300,
                            "power_cycle_after": 40, "power_off_ms": 500}}}})");
  auto c = LoadConfig(f);
  fs::remove(f);
  ASSERT_TRUE(c.ok()) << c.error().message;
  const auto& s = c->sim;
  EXPECT_EQ(s.pan_tilt.pan.speed_steps_s, 1500);
  EXPECT_EQ(s.pan_tilt.tilt.speed_steps_s, 2000);  // default kept
  EXPECT_EQ(s.pan_tilt.limits.tilt_max, 1800);
  EXPECT_EQ(s.pan_tilt.time_scale, 10);
  EXPECT_EQ(s.camera.time_scale, 10);
  EXPECT_EQ(s.pan_tilt.backlash_steps, 3);
  EXPECT_EQ(s.pan_tilt.stall_fraction, 0.9);
  EXPECT_EQ(s.camera.buffers, 3);
  EXPECT_EQ(s.camera.drop_every, 7);
  EXPECT_EQ(s.camera.unplug_after_frames, 40);
  EXPECT_EQ(s.firmware.faults.hang_up_after, 9);
  EXPECT_EQ(s.firmware.faults.replug_after_ms, 300);
  EXPECT_EQ(s.firmware.unit.limits.pan_max, 3090);
  EXPECT_FALSE(s.firmware.reset_on_power_up);
  EXPECT_EQ(s.firmware.limit_mode, drivers::LimitMode::kUser);
  ASSERT_TRUE(s.firmware.user_limits.has_value());
  EXPECT_EQ(s.firmware.user_limits->pan_max, 1000);
  EXPECT_EQ(s.firmware.user_limits->tilt_max, 1800);  // the unit's, where not given
  EXPECT_TRUE(s.firmware.continuous_pan);
  EXPECT_EQ(s.firmware.hold_power, drivers::HoldPower::kOff);
  EXPECT_EQ(s.firmware.detent_steps, 8);
  EXPECT_EQ(s.firmware.faults.power_cycle_after, 40);
  EXPECT_EQ(s.firmware.faults.power_off_ms, 500);
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sim": {"firmware": {"limit_mode": "usr"}}})"),
            "$.sim.firmware.limit_mode: expected \"factory\", \"user\" or \"disabled\", got a "
            "string");

  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "sim": {"camera": {"fps": 30, "exposure_ms": 40}}})"),
            "$.sim.camera.exposure_ms: an exposure cannot be longer than the frame period");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart +
                    R"(, "sim": {"pan_tilt": {"limits": {"pan": [10, 20]}}}})"),
            "$.sim.pan_tilt.limits.pan: expected [min, max] steps with min <= 0 <= max, got an "
            "array of 2");
  EXPECT_EQ(ErrorOf(std::string("{") + kChart + R"(, "sim": {"camera": {"buffers": 0}}})"),
            "$.sim.camera.buffers: expected an integer from 1 to 32, got 0");
}

}  // namespace
}  // namespace pthead::daemon
