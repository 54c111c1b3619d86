// The Aravis driver through the real GVCP/GVSP path, against Aravis's own
// fake GigE Vision camera on 127.0.0.1. The camera is opened by address:
// these tests never enumerate devices (discovery would broadcast).
//
// One fake camera at a time can hold the GVCP port, so CTest runs these
// tests one by one (RESOURCE_LOCK in tests/CMakeLists.txt).
#include "pthead/drivers/aravis_camera.h"

#include <arv.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "pthead/calib/detect.h"
#include "pthead/daemon/head.h"

namespace pthead::drivers {
namespace {

using namespace std::chrono_literals;

// A 9x6 chessboard (inner corners) on a light background: the fill pattern.
cv::Mat ChartImage(int width, int height) {
  cv::Mat image(height, width, CV_8UC1, cv::Scalar(200));
  const int square = 40;
  const int x0 = (width - 10 * square) / 2;
  const int y0 = (height - 7 * square) / 2;
  for (int j = 0; j < 7; ++j) {
    for (int i = 0; i < 10; ++i) {
      if ((i + j) % 2 == 0) {
        cv::rectangle(image, cv::Rect(x0 + i * square, y0 + j * square, square, square),
                      cv::Scalar(30), cv::FILLED);
      }
    }
  }
  return image;
}

void FillWithChart(ArvBuffer* buffer, void* data, guint32 /*exposure_us*/, guint32 /*gain*/,
                   ArvPixelFormat format) {
  const auto* chart = static_cast<const cv::Mat*>(data);
  // The fake's buffer holds a whole payload; its received size is still 0 here.
  auto* out = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, nullptr)));
  if (arv_buffer_get_image_width(buffer) != chart->cols ||
      arv_buffer_get_image_height(buffer) != chart->rows) {
    return;
  }
  if (format == ARV_PIXEL_FORMAT_MONO_8 || format == ARV_PIXEL_FORMAT_BAYER_RG_8) {
    std::memcpy(out, chart->data, chart->total());
  } else if (format == ARV_PIXEL_FORMAT_MONO_16) {
    for (std::size_t k = 0; k < chart->total(); ++k) {
      const auto v = static_cast<std::uint16_t>(chart->data[k] * 257);
      std::memcpy(out + 2 * k, &v, 2);
    }
  }
}

class AravisCameraTest : public testing::Test {
 protected:
  void SetUp() override { StartFake(); }
  void TearDown() override { StopFake(); }

  // `genicam`: the fake's GenICam file; empty: Aravis's own.
  void StartFake(const std::string& genicam = "") {
    fake_ = arv_gv_fake_camera_new_full("127.0.0.1", "PTHEAD01",
                                        genicam.empty() ? nullptr : genicam.c_str());
    ASSERT_NE(fake_, nullptr);
    for (int i = 0; i < 100 && !arv_gv_fake_camera_is_running(fake_); ++i) {
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(arv_gv_fake_camera_is_running(fake_)) << "cannot bind GVCP on 127.0.0.1";
    arv_fake_camera_set_fill_pattern(arv_gv_fake_camera_get_fake_camera(fake_), FillWithChart,
                                     &chart_);
  }
  void StopFake() {
    if (fake_ != nullptr) g_object_unref(fake_);
    fake_ = nullptr;
  }

  static AravisCameraConfig Config() {
    AravisCameraConfig c;
    c.address = "127.0.0.1";
    c.settings.width = 640;
    c.settings.height = 480;
    c.settings.fps = 50;
    c.settings.exposure_us = 2000;
    return c;
  }

  cv::Mat chart_ = ChartImage(640, 480);
  ArvGvFakeCamera* fake_ = nullptr;
};

TEST_F(AravisCameraTest, CapturesTheChartByAddress) {
  auto camera = AravisCamera::Open(Config());
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  EXPECT_EQ((*camera)->Width(), 640);
  EXPECT_EQ((*camera)->Height(), 480);
  EXPECT_DOUBLE_EQ((*camera)->Fps(), 50);
  EXPECT_DOUBLE_EQ((*camera)->ExposureUs(), 2000);
  EXPECT_NE((*camera)->Describe().find("aravis 127.0.0.1 (Fake"), std::string::npos)
      << (*camera)->Describe();
  ASSERT_TRUE((*camera)->Start().ok());
  auto frame = (*camera)->FrameAfter(MonotonicNowNs(), 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  ASSERT_EQ(frame->image.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(frame->image, chart_, cv::NORM_INF), 0);
  auto corners = calib::DetectChessboard(frame->image, 9, 6);
  ASSERT_TRUE(corners.ok()) << corners.error().message;
  EXPECT_EQ(corners->size(), 54u);
  EXPECT_TRUE((*camera)->Stop().ok());
}

TEST_F(AravisCameraTest, DeliversMono16) {
  AravisCameraConfig c = Config();
  c.settings.pixel_format = "Mono16";
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  auto frame = (*camera)->FrameAfter(0, 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  ASSERT_EQ(frame->image.type(), CV_16UC1);
  EXPECT_EQ(frame->image.at<std::uint16_t>(0, 0), 200 * 257);
}

TEST_F(AravisCameraTest, DropsStaleFramesFromThePool) {
  AravisCameraConfig c = Config();
  c.trigger = "free";  // the path for cameras without a software trigger
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  std::this_thread::sleep_for(300ms);  // the 4 buffers fill with stale frames
  const std::int64_t after = MonotonicNowNs();
  auto frame = (*camera)->FrameAfter(after, 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  EXPECT_GE(frame->exposure_start_ns, after);
  // Arrived no earlier than one exposure and one frame period after `after`.
  EXPECT_GE(MonotonicNowNs() - after, 22'000'000);
  auto next = (*camera)->FrameAfter(0, 2s);
  ASSERT_TRUE(next.ok()) << next.error().message;
  EXPECT_GT(next->sequence, frame->sequence);
}

// Free running, the stream is drained as frames arrive: the pool is never
// full (no underruns, so a USB3 Vision camera never holds frames back), and
// the frame kept is the newest, not the oldest queued.
TEST_F(AravisCameraTest, FreeRunningDrainsTheStreamAndKeepsTheNewestFrame) {
  AravisCameraConfig c = Config();
  c.trigger = "free";
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  std::this_thread::sleep_for(600ms);  // 30 frames at 50 fps into 4 buffers
  const std::int64_t asked = MonotonicNowNs();
  auto frame = (*camera)->FrameAfter(0, 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  // The oldest queued frame would be 600 ms old; the newest is one frame
  // period, the exposure and a packet's trip (22 ms and a little) old.
  EXPECT_GT(frame->exposure_start_ns, asked - 150'000'000)
      << "a frame " << static_cast<double>(asked - frame->exposure_start_ns) / 1e6 << " ms old";
  // A timeout's message carries the stream's statistics: no underruns.
  auto none = (*camera)->FrameAfter(MonotonicNowNs() + 10'000'000'000, 100ms);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().message.find(" 0 lost for want of a free buffer"), std::string::npos)
      << none.error().message;
}

// Free running, the exposure changes after Configure (an automatic exposure
// that raised it, here written into the fake): a frame's age is reckoned
// with the exposure it has now, never the one read at open.
TEST_F(AravisCameraTest, FreeRunningReckonsAFramesAgeWithTheExposureItHasNow) {
  AravisCameraConfig c = Config();
  c.trigger = "free";
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  EXPECT_DOUBLE_EQ((*camera)->ExposureUs(), 2000);
  ASSERT_TRUE((*camera)->Start().ok());
  ASSERT_TRUE(arv_fake_camera_write_register(arv_gv_fake_camera_get_fake_camera(fake_),
                                             ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US, 15000));
  auto frame = (*camera)->FrameAfter(0, 2s);
  const std::int64_t now = MonotonicNowNs();
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  EXPECT_DOUBLE_EQ((*camera)->ExposureUs(), 15000);
  // At least the new exposure and a frame period (20 ms) before its arrival.
  EXPECT_GE(now - frame->exposure_start_ns, 35'000'000)
      << "taken as " << static_cast<double>(now - frame->exposure_start_ns) / 1e6 << " ms old";
}

// Binning another program left set halves the pixel a calibration measures
// in: it is set back to 1x1 at open, and said.
TEST_F(AravisCameraTest, BinningLeftSetByAnotherProgramIsReset) {
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(fake_);
  ASSERT_TRUE(arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_BINNING_HORIZONTAL, 2));
  ASSERT_TRUE(arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_BINNING_VERTICAL, 2));
  auto camera = AravisCamera::Open(Config());
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  guint32 h = 0, v = 0;
  ASSERT_TRUE(arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_BINNING_HORIZONTAL, &h));
  ASSERT_TRUE(arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_BINNING_VERTICAL, &v));
  EXPECT_EQ(h, 1u);
  EXPECT_EQ(v, 1u);
  EXPECT_NE((*camera)->Describe().find("reset what was left set: binning 2x2"), std::string::npos)
      << (*camera)->Describe();
  ASSERT_TRUE((*camera)->Start().ok());
  auto frame = (*camera)->FrameAfter(MonotonicNowNs(), 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  EXPECT_EQ(frame->image.cols, 640);
}

// Aravis's fake camera with features real cameras have and the fake lacks,
// each a plain register in the fake's memory that the test sets (as
// another program would have left it) and reads back: the GenICam SFNC's
// ExposureAuto, DecimationHorizontal/Vertical, ReverseX/Y and
// ChunkModeActive, and a motorised lens's FocusAuto and FocusStepper (the
// names of Basler's optic control). The fake's image does not change with
// them; what is tested is what the driver sets and reports.
class AravisFeaturesTest : public AravisCameraTest {
 protected:
  static constexpr guint32 kExposureAuto = 0x4000, kFocusAuto = 0x4004, kFocusStepper = 0x4008,
                           kDecimationH = 0x400c, kDecimationV = 0x4010, kReverseX = 0x4014,
                           kReverseY = 0x4018, kChunkModeActive = 0x401c;
  static constexpr guint32 kOff = 0, kContinuous = 2;

  void SetUp() override {
    genicam_ = testing::TempDir() + "pthead-aravis-features.xml";
    std::ofstream(genicam_) << GenicamWithFeatures();
    StartFake(genicam_);
    for (guint32 r : {kDecimationH, kDecimationV}) ASSERT_TRUE(Write(r, 1));
  }
  void TearDown() override {
    StopFake();
    std::remove(genicam_.c_str());
  }
  bool Write(guint32 address, guint32 value) {
    return arv_fake_camera_write_register(arv_gv_fake_camera_get_fake_camera(fake_), address,
                                          value) == TRUE;
  }
  guint32 Read(guint32 address) {
    guint32 v = 0xdeadbeef;
    arv_fake_camera_read_register(arv_gv_fake_camera_get_fake_camera(fake_), address, &v);
    return v;
  }

 private:
  static std::string Register(const std::string& name, guint32 address) {
    char text[400];
    std::snprintf(text, sizeof text,
                  "<IntReg Name=\"%sRegister\" NameSpace=\"Custom\"><Address>0x%x</Address>"
                  "<Length>4</Length><AccessMode>RW</AccessMode><pPort>Device</pPort>"
                  "<Sign>Unsigned</Sign><Endianess>BigEndian</Endianess></IntReg>\n",
                  name.c_str(), address);
    return text;
  }
  static std::string Enumeration(const std::string& name, guint32 address) {
    return "<Enumeration Name=\"" + name +
           "\" NameSpace=\"Standard\"><EnumEntry Name=\"Off\"><Value>0</Value></EnumEntry>"
           "<EnumEntry Name=\"Once\"><Value>1</Value></EnumEntry>"
           "<EnumEntry Name=\"Continuous\"><Value>2</Value></EnumEntry><pValue>" +
           name + "Register</pValue></Enumeration>\n" + Register(name, address);
  }
  static std::string Boolean(const std::string& name, guint32 address) {
    return "<Boolean Name=\"" + name + "\" NameSpace=\"Standard\"><pValue>" + name +
           "Register</pValue><OnValue>1</OnValue><OffValue>0</OffValue></Boolean>\n" +
           Register(name, address);
  }
  static std::string Integer(const std::string& name, guint32 address, int min, int max) {
    return "<Integer Name=\"" + name + "\" NameSpace=\"Standard\"><pValue>" + name +
           "Register</pValue><Min>" + std::to_string(min) + "</Min><Max>" + std::to_string(max) +
           "</Max></Integer>\n" + Register(name, address);
  }
  // Aravis's own fake GenICam document (as the library holds it), with the
  // features above added before its end.
  static std::string GenicamWithFeatures() {
    ArvFakeCamera* stock = arv_fake_camera_new("STOCK");
    size_t size = 0;
    const char* xml = arv_fake_camera_get_genicam_xml(stock, &size);
    std::string doc(xml, size);
    g_object_unref(stock);
    const std::string added =
        Enumeration("ExposureAuto", kExposureAuto) + Enumeration("FocusAuto", kFocusAuto) +
        Integer("FocusStepper", kFocusStepper, 0, 10000) +
        Integer("DecimationHorizontal", kDecimationH, 1, 8) +
        Integer("DecimationVertical", kDecimationV, 1, 8) + Boolean("ReverseX", kReverseX) +
        Boolean("ReverseY", kReverseY) + Boolean("ChunkModeActive", kChunkModeActive);
    const std::size_t end = doc.rfind("</RegisterDescription>");
    if (end != std::string::npos) doc.insert(end, added);
    return doc;
  }
  std::string genicam_;
};

// Decimation, reversed axes and chunk data another program left on are set
// back at open, and said (with chunk mode on, Aravis 0.8 finds no image).
TEST_F(AravisFeaturesTest, DecimationReversalAndChunkModeLeftSetAreReset) {
  ASSERT_TRUE(Write(kDecimationH, 2));
  ASSERT_TRUE(Write(kReverseX, 1));
  ASSERT_TRUE(Write(kReverseY, 1));
  ASSERT_TRUE(Write(kChunkModeActive, 1));
  auto camera = AravisCamera::Open(Config());
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  EXPECT_EQ(Read(kDecimationH), 1u);
  EXPECT_EQ(Read(kDecimationV), 1u);
  EXPECT_EQ(Read(kReverseX), 0u);
  EXPECT_EQ(Read(kReverseY), 0u);
  EXPECT_EQ(Read(kChunkModeActive), 0u);
  EXPECT_NE((*camera)->Describe().find(
                "reset what was left set: DecimationHorizontal 2, ReverseX, ReverseY, "
                "ChunkModeActive"),
            std::string::npos)
      << (*camera)->Describe();
}

// Automatic exposure and focus change the exposure and the focal length
// between views: off at open; automatic exposure stays on when the config
// asks for it (camera.exposure_auto).
TEST_F(AravisFeaturesTest, AutomaticExposureAndFocusGoOffUnlessAskedFor) {
  ASSERT_TRUE(Write(kExposureAuto, kContinuous));
  ASSERT_TRUE(Write(kFocusAuto, kContinuous));
  {
    auto camera = AravisCamera::Open(Config());
    ASSERT_TRUE(camera.ok()) << camera.error().message;
    EXPECT_EQ(Read(kExposureAuto), kOff);
    EXPECT_EQ(Read(kFocusAuto), kOff);
  }
  ASSERT_TRUE(Write(kExposureAuto, kContinuous));
  AravisCameraConfig c = Config();
  c.settings.exposure_auto = true;
  c.settings.exposure_us.reset();
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  EXPECT_EQ(Read(kExposureAuto), kContinuous);
  EXPECT_EQ(Read(kFocusAuto), kOff);
}

// A motorised lens's focus is reported (and so recorded with a calibration).
TEST_F(AravisFeaturesTest, ReportsAMotorisedLensFocus) {
  ASSERT_TRUE(Write(kFocusStepper, 1234));
  auto camera = AravisCamera::Open(Config());
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  auto lens = (*camera)->Lens();
  ASSERT_TRUE(lens.ok()) << lens.error().message;
  ASSERT_EQ(lens->size(), 1u);
  EXPECT_EQ((*lens)[0].what, "focus");
  EXPECT_EQ((*lens)[0].control, "FocusStepper");
  EXPECT_EQ((*lens)[0].value, 1234);
  ASSERT_TRUE(Write(kFocusStepper, 1500));  // refocused
  lens = (*camera)->Lens();
  ASSERT_TRUE(lens.ok());
  EXPECT_EQ((*lens)[0].value, 1500);
}

TEST_F(AravisCameraTest, SettingErrorsNameTheSetting) {
  AravisCameraConfig c = Config();
  c.settings.exposure_us = 1e9;
  auto camera = AravisCamera::Open(c);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.error().code, ErrorCode::kCamera);
  EXPECT_NE(camera.error().message.find("camera at 127.0.0.1: exposure 1e+09 is outside its range"),
            std::string::npos)
      << camera.error().message;
  AravisCameraConfig f = Config();
  f.settings.pixel_format = "RGB8";
  auto format = AravisCamera::Open(f);
  ASSERT_FALSE(format.ok());
  EXPECT_EQ(format.error().code, ErrorCode::kInvalidArgument);
}

TEST_F(AravisCameraTest, ATimeoutWhenNoFreshFrameCanArrive) {
  AravisCameraConfig c = Config();
  c.settings.fps = 2;  // a frame every 500 ms
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  const std::int64_t t0 = MonotonicNowNs();
  auto frame = (*camera)->FrameAfter(t0 + 10'000'000'000, 300ms);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.error().code, ErrorCode::kTimeout) << frame.error().message;
  EXPECT_EQ(frame.error().message.rfind(
                "camera at 127.0.0.1: delivered no fresh frame within 300 ms; the stream has ", 0),
            0u)
      << frame.error().message;
  EXPECT_NE(frame.error().message.find("lost for want of a free buffer"), std::string::npos);
  EXPECT_LT(MonotonicNowNs() - t0, 2'000'000'000);
}

TEST_F(AravisCameraTest, ACameraThatGoesAwayIsDeviceGone) {
  auto camera = AravisCamera::Open(Config());
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  ASSERT_TRUE((*camera)->FrameAfter(0, 2s).ok());
  StopFake();
  const std::int64_t t0 = MonotonicNowNs();
  auto frame = (*camera)->FrameAfter(MonotonicNowNs(), 500ms);
  const std::int64_t t1 = MonotonicNowNs();
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.error().code, ErrorCode::kDeviceGone) << frame.error().message;
  EXPECT_LT(t1 - t0, 5'000'000'000) << "the probe must not hang";
  EXPECT_TRUE((*camera)->Stop().ok());  // and stopping a gone camera is fine
  // Closing it takes Aravis about 7.5 s more: it waits out its GVCP retries.
}

// The daemon's head reopens a camera that went away, once it answers again.
TEST_F(AravisCameraTest, TheHeadOpensACameraThatWentAwayAgainWhenItIsBack) {
  auto loaded = daemon::LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  daemon::Config config = *loaded;
  config.camera.driver = "aravis";
  config.camera.address = "127.0.0.1";
  config.camera.settings = Config().settings;
  auto devices = daemon::Devices::Open(config);
  ASSERT_TRUE(devices.ok()) << devices.error().message;
  auto head = daemon::Head::Start(std::move(*devices), config);
  ASSERT_TRUE(head.ok()) << head.error().message;
  auto lease = (*head)->Acquire({daemon::Activity::kCapture});
  ASSERT_TRUE(lease.ok());
  ASSERT_TRUE((*head)->FrameAfter(*lease, MonotonicNowNs(), 2s).ok());
  StopFake();
  auto gone = (*head)->FrameAfter(*lease, MonotonicNowNs(), 500ms);
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.error().code, ErrorCode::kDeviceGone) << gone.error().message;
  EXPECT_NE((*head)->State().camera_gone.find("stopped answering"), std::string::npos);
  const std::int64_t t0 = MonotonicNowNs();
  StartFake();
  while ((*head)->State().camera_gone.size() > 0 && MonotonicNowNs() - t0 < 30'000'000'000) {
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE((*head)->State().camera_gone.empty()) << "not reopened within 30 s";
  std::printf("reopened %.1f s after the camera came back\n",
              static_cast<double>(MonotonicNowNs() - t0) / 1e9);
  auto back = (*head)->FrameAfter(*lease, MonotonicNowNs(), 2s);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->image.size(), cv::Size(640, 480));
}

TEST(AravisCamera, NoCameraAtTheAddressIsNotFound) {
  AravisCameraConfig c;
  c.address = "127.0.0.1";  // nothing listens: no fake camera in this test
  auto camera = AravisCamera::Open(c);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.error().code, ErrorCode::kNotFound);
  EXPECT_NE(camera.error().message.find("camera at 127.0.0.1 does not answer"), std::string::npos)
      << camera.error().message;
}

TEST(AravisCamera, NeedsExactlyOneName) {
  AravisCameraConfig none;
  EXPECT_EQ(AravisCamera::Open(none).error().code, ErrorCode::kInvalidArgument);
  AravisCameraConfig bad;
  bad.address = "camera.local";
  auto r = AravisCamera::Open(bad);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message, "camera address \"camera.local\" is not an IPv4 address");
}

// Real behaviours (docs/drivers.md has the table with their sources).

TEST_F(AravisCameraTest, ASoftwareTriggerExposesEachFrameOnCommand) {
  auto camera = AravisCamera::Open(Config());  // "auto": the fake has TriggerSoftware
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  EXPECT_TRUE((*camera)->SoftwareTrigger());
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(fake_);
  guint32 mode = 0, source = 0;
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_TRIGGER_MODE, &mode);
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOURCE, &source);
  EXPECT_EQ(mode, 1u);
  EXPECT_EQ(source, 1u);  // Software
  ASSERT_TRUE((*camera)->Start().ok());
  std::uint64_t last = 0;
  for (int i = 0; i < 3; ++i) {
    std::this_thread::sleep_for(150ms);  // free running, several frames would pass meanwhile
    const std::int64_t after = MonotonicNowNs() + 20'000'000;  // the settle ends in 20 ms
    auto frame = (*camera)->FrameAfter(after, 2s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    EXPECT_GE(frame->exposure_start_ns, after);
    if (i > 0) {
      EXPECT_EQ(frame->sequence, last + 1) << "one frame a trigger";
    }
    last = frame->sequence;
    EXPECT_EQ(cv::norm(frame->image, chart_, cv::NORM_INF), 0);
  }
}

TEST_F(AravisCameraTest, ACameraLeftInTriggerModeIsCleared) {
  // Another program left it waiting for a trigger on a line: no frame comes.
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(fake_);
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_TRIGGER_MODE, 1);
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOURCE, 0);
  AravisCameraConfig c = Config();
  c.trigger = "free";
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  auto frame = (*camera)->FrameAfter(0, 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
}

TEST_F(AravisCameraTest, ACameraControlledByAnotherProgramIsBusy) {
  auto first = AravisCamera::Open(Config());
  ASSERT_TRUE(first.ok()) << first.error().message;
  auto second = AravisCamera::Open(Config());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().code, ErrorCode::kBusy) << second.error().message;
  EXPECT_NE(second.error().message.find("controlled by another program"), std::string::npos);
}

TEST_F(AravisCameraTest, DeliversBayerAsGrey) {
  AravisCameraConfig c = Config();
  c.settings.pixel_format = "BayerRG8";
  auto camera = AravisCamera::Open(c);
  ASSERT_TRUE(camera.ok()) << camera.error().message;
  ASSERT_TRUE((*camera)->Start().ok());
  auto frame = (*camera)->FrameAfter(0, 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  ASSERT_EQ(frame->image.type(), CV_8UC1);
  auto corners = calib::DetectChessboard(frame->image, 9, 6);
  ASSERT_TRUE(corners.ok()) << corners.error().message;
}

TEST(GreyFromGenicam, UnpacksMono12AndMono12pAndHonoursLinePadding) {
  const int w = 4, h = 2, pad = 3;
  const std::uint16_t pixels[h][w] = {{0x000, 0xABC, 0x123, 0xFFF}, {0x800, 0x001, 0x7F0, 0x456}};
  // Mono12: little-endian 16-bit words, 12 bits used; each line padded.
  std::vector<std::uint8_t> mono12;
  for (const auto& row : pixels) {
    for (std::uint16_t p : row) {
      mono12.push_back(static_cast<std::uint8_t>(p & 0xFF));
      mono12.push_back(static_cast<std::uint8_t>(p >> 8));
    }
    mono12.insert(mono12.end(), pad, 0xEE);
  }
  // Mono12p (PFNC): two pixels in three bytes, the first in the low 12 bits.
  std::vector<std::uint8_t> mono12p;
  for (const auto& row : pixels) {
    for (int x = 0; x < w; x += 2) {
      mono12p.push_back(static_cast<std::uint8_t>(row[x] & 0xFF));
      mono12p.push_back(static_cast<std::uint8_t>((row[x] >> 8) | ((row[x + 1] & 0x0F) << 4)));
      mono12p.push_back(static_cast<std::uint8_t>(row[x + 1] >> 4));
    }
    mono12p.insert(mono12p.end(), pad, 0xEE);
  }
  for (auto [format, bytes] : {std::pair{ARV_PIXEL_FORMAT_MONO_12, &mono12},
                               std::pair{std::uint32_t{0x010C0047u}, &mono12p}}) {
    auto grey = GreyFromGenicam(format, bytes->data(), bytes->size(), w, h, pad);
    ASSERT_TRUE(grey.ok()) << grey.error().message;
    ASSERT_EQ(grey->type(), CV_16UC1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        EXPECT_EQ(grey->at<std::uint16_t>(y, x), pixels[y][x] << 4)
            << format << " " << x << "," << y;
      }
    }
  }
  EXPECT_EQ(GreyFromGenicam(ARV_PIXEL_FORMAT_MONO_12, mono12.data(), 10, w, h, pad).error().code,
            ErrorCode::kCamera);  // short
  EXPECT_FALSE(
      GreyFromGenicam(ARV_PIXEL_FORMAT_RGB_8_PACKED, mono12.data(), mono12.size(), w, h, 0).ok());
}

}  // namespace
}  // namespace pthead::drivers
