// The V4L2 driver through its real code path, against the in-process fake
// device behind its system-call seam.
#include "pthead/drivers/v4l2_camera.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <thread>

#include "drivers/fake_v4l2.h"

namespace pthead::drivers {
namespace {

using test::FakeV4l2;
using test::FakeV4l2Config;
using namespace std::chrono_literals;

V4l2CameraConfig Settings(int width = 640, int height = 480, std::string format = "") {
  V4l2CameraConfig c;
  c.device = "/dev/video7";
  c.settings.width = width;
  c.settings.height = height;
  c.settings.pixel_format = std::move(format);
  return c;
}

std::unique_ptr<V4l2Camera> OpenOrDie(const std::shared_ptr<FakeV4l2>& fake,
                                      V4l2CameraConfig config = Settings()) {
  auto camera = V4l2Camera::Open(std::move(config), fake);
  EXPECT_TRUE(camera.ok()) << camera.error().message;
  return camera ? std::move(*camera) : nullptr;
}

TEST(V4l2Camera, PrefersUncompressedGreyAndTheAskedSize) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});  // offers YUYV first, then GREY
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  EXPECT_EQ(camera->PixelFormat(), "GREY");
  EXPECT_EQ(camera->Width(), 640);
  EXPECT_EQ(camera->Height(), 480);
  EXPECT_EQ(camera->Fps(), 100);
  EXPECT_EQ(camera->Describe(),
            "v4l2 /dev/video7 (Fake Camera) 640x480 GREY 100 fps; autofocus off");
}

TEST(V4l2Camera, KeepsTheDeviceSizeWhenNoneIsAsked) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = OpenOrDie(fake, Settings(0, 0));
  ASSERT_TRUE(camera);
  EXPECT_EQ(camera->Width(), 320);
}

struct FormatCase {
  std::uint32_t fourcc;
  const char* name;
  int depth;
  int tolerance;  // grey levels: JPEG is lossy
};

class V4l2Formats : public testing::TestWithParam<FormatCase> {};

TEST_P(V4l2Formats, DeliversGrey) {
  const FormatCase& c = GetParam();
  FakeV4l2Config fc;
  fc.formats = {c.fourcc};
  auto fake = std::make_shared<FakeV4l2>(fc);
  auto camera = OpenOrDie(fake, Settings(640, 480, c.name));
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->Start().ok());
  auto frame = camera->FrameAfter(0, 1s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  ASSERT_EQ(frame->image.depth(), c.depth);
  ASSERT_EQ(frame->image.size(), cv::Size(640, 480));
  const auto seq = static_cast<std::uint32_t>(frame->sequence);
  int worst = 0;
  for (int y = 0; y < 480; y += 7) {
    for (int x = 0; x < 640; x += 5) {
      const int want = FakeV4l2::Pattern(seq, x, y);
      const int got = c.depth == CV_16U ? frame->image.at<std::uint16_t>(y, x) / 257
                                        : frame->image.at<std::uint8_t>(y, x);
      worst = std::max(worst, std::abs(want - got));
    }
  }
  EXPECT_LE(worst, c.tolerance);
}

INSTANTIATE_TEST_SUITE_P(All, V4l2Formats,
                         testing::Values(FormatCase{V4L2_PIX_FMT_GREY, "GREY", CV_8U, 0},
                                         FormatCase{V4L2_PIX_FMT_Y16, "Y16", CV_16U, 0},
                                         FormatCase{V4L2_PIX_FMT_YUYV, "YUYV", CV_8U, 0},
                                         FormatCase{V4L2_PIX_FMT_MJPEG, "MJPG", CV_8U, 40}),
                         [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(V4l2Camera, NamesTheNearestSizeItCannotDeliver) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = V4l2Camera::Open(Settings(1280, 960), fake);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.error().code, ErrorCode::kCamera);
  EXPECT_EQ(camera.error().message,
            "/dev/video7: cannot deliver 1280x960 GREY; its nearest is 640x480");
}

TEST(V4l2Camera, ListsTheFormatsOfferedWhenTheAskedOneIsNot) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = V4l2Camera::Open(Settings(640, 480, "Y16"), fake);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.error().message, "/dev/video7: does not offer Y16 (it offers YUYV, GREY)");
  auto unknown = V4l2Camera::Open(Settings(640, 480, "RGB3"), fake);
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.error().code, ErrorCode::kInvalidArgument);
}

TEST(V4l2Camera, RefusesADeviceWithNoFormatItReads) {
  FakeV4l2Config fc;
  fc.formats = {V4L2_PIX_FMT_RGB24};
  auto camera = V4l2Camera::Open(Settings(), std::make_shared<FakeV4l2>(fc));
  ASSERT_FALSE(camera.ok());
  EXPECT_NE(camera.error().message.find("offers no format pthead reads (it offers RGB3"),
            std::string::npos)
      << camera.error().message;
}

TEST(V4l2Camera, RefusesADeviceThatDoesNotCapture) {
  FakeV4l2Config fc;
  fc.capture = false;
  auto camera = V4l2Camera::Open(Settings(), std::make_shared<FakeV4l2>(fc));
  ASSERT_FALSE(camera.ok());
  EXPECT_NE(camera.error().message.find("does not capture video"), std::string::npos);
}

TEST(V4l2Camera, SetsFrameRateExposureAndGain) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  V4l2CameraConfig c = Settings();
  c.settings.fps = 50;
  c.settings.exposure_us = 2500;
  c.settings.gain = 12;
  auto camera = OpenOrDie(fake, c);
  ASSERT_TRUE(camera);
  EXPECT_EQ(camera->Fps(), 50);
  EXPECT_EQ(fake->Control(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
  EXPECT_EQ(fake->Control(V4L2_CID_EXPOSURE_ABSOLUTE), 25);  // in 100 us
  EXPECT_EQ(fake->Control(V4L2_CID_GAIN), 12);
}

TEST(V4l2Camera, ControlErrorsNameTheControl) {
  FakeV4l2Config fc;
  fc.has_gain = false;
  V4l2CameraConfig c = Settings();
  c.settings.gain = 3;
  auto missing = V4l2Camera::Open(c, std::make_shared<FakeV4l2>(fc));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().message,
            "/dev/video7: has no gain control; leave it out of the config");
  V4l2CameraConfig far = Settings();
  far.settings.exposure_us = 1e6;
  auto range = V4l2Camera::Open(far, std::make_shared<FakeV4l2>(FakeV4l2Config{}));
  ASSERT_FALSE(range.ok());
  EXPECT_EQ(range.error().message, "/dev/video7: exposure 10000 is outside its range 1..5000");
}

TEST(V4l2Camera, DropsStaleQueuedFrames) {
  for (bool soe : {false, true}) {
    FakeV4l2Config fc;
    fc.start_of_exposure_stamps = soe;
    auto fake = std::make_shared<FakeV4l2>(fc);
    auto camera = OpenOrDie(fake);
    ASSERT_TRUE(camera);
    ASSERT_TRUE(camera->Start().ok());
    std::this_thread::sleep_for(120ms);  // ~12 frames: the 4 buffers hold frames 0..3, stale
    const std::int64_t after = MonotonicNowNs();
    auto frame = camera->FrameAfter(after, 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    EXPECT_GE(frame->exposure_start_ns, after);
    EXPECT_GT(frame->sequence, 4u) << "a queued stale frame was returned";
    // It took the next frames as they came, rather than waiting out the timeout.
    EXPECT_LT(MonotonicNowNs() - after, 500'000'000);
  }
}

TEST(V4l2Camera, StreamsFramesInOrder) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->Start().ok());
  std::uint64_t last = 0;
  std::int64_t last_start = 0;
  for (int i = 0; i < 10; ++i) {
    auto frame = camera->FrameAfter(0, 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    if (i > 0) {
      EXPECT_GT(frame->sequence, last);
      EXPECT_GT(frame->exposure_start_ns, last_start);
    }
    last = frame->sequence;
    last_start = frame->exposure_start_ns;
  }
}

TEST(V4l2Camera, TimesOutWhenFramesStop) {
  FakeV4l2Config fc;
  fc.frames_then_silence = 2;
  auto fake = std::make_shared<FakeV4l2>(fc);
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->Start().ok());
  const std::int64_t t0 = MonotonicNowNs();
  auto frame = camera->FrameAfter(t0 + 50'000'000, 200ms);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.error().code, ErrorCode::kTimeout);
  EXPECT_EQ(frame.error().message, "/dev/video7: delivered no fresh frame within 200 ms");
  const double waited_ms = static_cast<double>(MonotonicNowNs() - t0) / 1e6;
  EXPECT_GE(waited_ms, 195);
  EXPECT_LT(waited_ms, 400);
}

TEST(V4l2Camera, AnUnpluggedCameraIsDeviceGone) {
  FakeV4l2Config fc;
  fc.frames_then_unplug = 3;
  auto fake = std::make_shared<FakeV4l2>(fc);
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->Start().ok());
  auto frame = camera->FrameAfter(MonotonicNowNs() + 100'000'000, 1s);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.error().code, ErrorCode::kDeviceGone);
  EXPECT_NE(frame.error().message.find("check that the camera is plugged in"), std::string::npos);
  (void)camera->Stop();  // a gone device may refuse STREAMOFF; the buffers are released anyway
  EXPECT_EQ(fake->Mapped(), 0);
}

TEST(V4l2Camera, OpenErrorsSayWhatToCheck) {
  struct Case {
    int err;
    ErrorCode code;
    const char* message;
  };
  for (const Case& c :
       {Case{ENOENT, ErrorCode::kNotFound,
             "/dev/video7: cannot open (No such file or directory); is the camera plugged in, and "
             "is this its device?"},
        Case{EACCES, ErrorCode::kCamera,
             "/dev/video7: cannot open (Permission denied); is the daemon's user in the video "
             "group?"},
        Case{EBUSY, ErrorCode::kBusy,
             "/dev/video7: cannot open (Device or resource busy); another program is using the "
             "camera"}}) {
    FakeV4l2Config fc;
    fc.open_errno = c.err;
    auto camera = V4l2Camera::Open(Settings(), std::make_shared<FakeV4l2>(fc));
    ASSERT_FALSE(camera.ok());
    EXPECT_EQ(camera.error().code, c.code);
    EXPECT_EQ(camera.error().message, c.message);
  }
}

TEST(V4l2Camera, ASecondUserIsBusy) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto first = OpenOrDie(fake);
  ASSERT_TRUE(first);
  ASSERT_TRUE(first->Start().ok());
  auto second = V4l2Camera::Open(Settings(), fake);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().code, ErrorCode::kBusy);
  EXPECT_EQ(second.error().message, "/dev/video7: refuses format GREY (Device or resource busy)");
}

TEST(V4l2Camera, FrameBeforeStartIsAnError) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  auto frame = camera->FrameAfter(0, 10ms);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.error().message, "/dev/video7: is not streaming; call Start first");
}

TEST(V4l2Camera, ReleasesBuffersAndDescriptor) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  {
    auto camera = OpenOrDie(fake);
    ASSERT_TRUE(camera);
    ASSERT_TRUE(camera->Start().ok());
    EXPECT_EQ(fake->Mapped(), 4);
    ASSERT_TRUE(camera->Stop().ok());
    EXPECT_EQ(fake->Mapped(), 0);
    ASSERT_TRUE(camera->Start().ok());  // and streams again
    EXPECT_TRUE(camera->FrameAfter(0, 1s).ok());
  }
  EXPECT_EQ(fake->Mapped(), 0);
  EXPECT_EQ(fake->OpenFds(), 0);
}

// Real behaviours (docs/drivers.md has the table with their sources).

// uvcvideo flags its buffers start-of-exposure, but stamps each when its
// first packet arrives: here 60 ms after the exposure ended. A frame exposed
// before `after` (the end of the settle) must never pass as fresh.
TEST(V4l2Camera, AUvcFrameStampedLateIsNotTakenForAFreshOne) {
  for (bool realtime : {false, true}) {  // and uvcvideo loaded with clock=realtime
    FakeV4l2Config fc;
    fc.uvc_first_packet_ms = 60;
    fc.realtime_stamps = realtime;
    auto fake = std::make_shared<FakeV4l2>(fc);
    auto camera = OpenOrDie(fake);
    ASSERT_TRUE(camera);
    ASSERT_TRUE(camera->Start().ok());
    std::this_thread::sleep_for(150ms);
    for (int i = 0; i < 5; ++i) {
      const std::int64_t after = MonotonicNowNs();
      auto frame = camera->FrameAfter(after, 2s);
      ASSERT_TRUE(frame.ok()) << frame.error().message;
      EXPECT_GE(fake->ExposureStartNs(static_cast<std::uint32_t>(frame->sequence)), after)
          << "frame " << frame->sequence << " was exposed before the settle ended"
          << (realtime ? " (realtime stamps)" : "");
      EXPECT_LE(frame->exposure_start_ns,
                fake->ExposureStartNs(static_cast<std::uint32_t>(frame->sequence)));
      std::this_thread::sleep_for(30ms);
    }
  }
}

// A streaming camera on a fake MJPEG device with `fc`'s faults.
std::unique_ptr<V4l2Camera> StreamingMjpeg(FakeV4l2Config fc) {
  fc.formats = {V4L2_PIX_FMT_MJPEG};
  auto camera = OpenOrDie(std::make_shared<FakeV4l2>(fc));
  if (camera) {
    EXPECT_TRUE(camera->Start().ok());
  }
  return camera;
}

TEST(V4l2Camera, AFrameThatDoesNotDecodeIsDroppedAndTheWaitGoesOn) {
  FakeV4l2Config fc;
  fc.corrupt_jpeg_every = 2;
  auto camera = StreamingMjpeg(fc);
  ASSERT_TRUE(camera);
  for (int i = 0; i < 4; ++i) {
    auto frame = camera->FrameAfter(MonotonicNowNs(), 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    EXPECT_EQ(frame->sequence % 2, 0u) << "only whole frames";
  }
  FakeV4l2Config all_bad = fc;
  all_bad.corrupt_jpeg_every = 1;
  auto broken = StreamingMjpeg(all_bad);
  ASSERT_TRUE(broken);
  auto none = broken->FrameAfter(0, 200ms);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, ErrorCode::kTimeout);
  EXPECT_NE(none.error().message.find("did not decode"), std::string::npos) << none.error().message;
}

// A frame whose last packets were lost decodes, but with its bottom grey:
// libjpeg only warns ("Premature end of JPEG file"). Such a frame is dropped.
TEST(V4l2Camera, ATruncatedJpegFrameIsDroppedNotDecodedWithAGreyBottom) {
  FakeV4l2Config fc;
  fc.truncate_jpeg_every = 2;
  auto camera = StreamingMjpeg(fc);
  ASSERT_TRUE(camera);
  for (int i = 0; i < 4; ++i) {
    auto frame = camera->FrameAfter(MonotonicNowNs(), 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    EXPECT_EQ(frame->sequence % 2, 0u) << "only whole frames";
    // The last row is the pattern, not the decoder's grey fill.
    const int y = frame->image.rows - 1;
    EXPECT_NEAR(frame->image.at<std::uint8_t>(y, 5),
                FakeV4l2::Pattern(static_cast<std::uint32_t>(frame->sequence), 5, y), 8);
  }
}

TEST(V4l2Camera, ASizeAboveMaxPixelsIsRefused) {
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  V4l2CameraConfig config = Settings();
  config.settings.max_pixels = 100'000;
  auto camera = V4l2Camera::Open(config, fake);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.error().message,
            "/dev/video7: delivers 640x480 pixels, more than camera.max_pixels (100000); ask for a "
            "smaller size (camera.width, camera.height) or raise the limit");
}

TEST(V4l2Camera, AJpegFrameClaimingAnotherSizeIsNotDecoded) {
  FakeV4l2Config fc;
  fc.formats = {V4L2_PIX_FMT_MJPEG};
  fc.jpeg_claims_side = 40000;
  auto camera = OpenOrDie(std::make_shared<FakeV4l2>(fc));
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->Start().ok());
  auto none = camera->FrameAfter(0, 200ms);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().message.find("claims 40000x40000 pixels, not the 640x480 negotiated"),
            std::string::npos)
      << none.error().message;
}

TEST(V4l2Camera, ReadsUyvyAndTenAndTwelveBitGrey) {
  for (auto [fourcc, name] :
       {std::pair{V4L2_PIX_FMT_UYVY, "UYVY"}, std::pair{V4L2_PIX_FMT_Y10, "Y10"},
        std::pair{V4L2_PIX_FMT_Y12, "Y12"}}) {
    FakeV4l2Config fc;
    fc.formats = {fourcc};
    auto fake = std::make_shared<FakeV4l2>(fc);
    auto camera = OpenOrDie(fake, Settings(640, 480, name));
    ASSERT_TRUE(camera) << name;
    ASSERT_TRUE(camera->Start().ok());
    auto frame = camera->FrameAfter(0, 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    const auto k = static_cast<std::uint32_t>(frame->sequence);
    for (auto [x, y] : {std::pair{3, 5}, std::pair{100, 200}}) {
      const int want = FakeV4l2::Pattern(k, x, y);
      if (fourcc == V4L2_PIX_FMT_UYVY) {
        ASSERT_EQ(frame->image.type(), CV_8UC1);
        EXPECT_EQ(frame->image.at<std::uint8_t>(y, x), want) << name;
      } else {
        ASSERT_EQ(frame->image.type(), CV_16UC1);  // scaled to 16 bits
        EXPECT_NEAR(frame->image.at<std::uint16_t>(y, x), want * 257, 64) << name;
      }
    }
  }
}

// A USB bus without the bandwidth: STREAMON says ENOSPC, "No space left on
// device", which sends people to their disks. The message says what it is;
// without camera.pixel_format the driver falls back to MJPG.
TEST(V4l2Camera, WithoutTheUsbBandwidthItSaysSoAndFallsBackToMjpg) {
  FakeV4l2Config c;
  c.formats = {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG};
  c.bandwidth_for_mjpeg_only = true;
  auto fake = std::make_shared<FakeV4l2>(c);
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  EXPECT_EQ(camera->PixelFormat(), "YUYV");
  ASSERT_TRUE(camera->Start().ok());
  EXPECT_EQ(camera->PixelFormat(), "MJPG");
  EXPECT_NE(camera->Describe().find("MJPG: the USB bus lacked the bandwidth for YUYV"),
            std::string::npos)
      << camera->Describe();
  auto frame = camera->FrameAfter(MonotonicNowNs(), 2s);
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  EXPECT_EQ(frame->image.cols, 640);

  // Asked for YUYV by name: no fallback, and the words that help.
  auto asked = OpenOrDie(std::make_shared<FakeV4l2>(c), Settings(640, 480, "YUYV"));
  ASSERT_TRUE(asked);
  const Status refused = asked->Start();
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().message,
            "/dev/video7: not enough USB bandwidth for 640x480 YUYV at 100 fps (VIDIOC_STREAMON "
            "said ENOSPC, \"No space left on device\", which is about the USB bus, not a disk): "
            "use MJPG (camera.pixel_format), a lower resolution or frame rate, or another USB "
            "port, on a bus of its own");
}

// A webcam ships with continuous autofocus on, and digital zoom and pan
// persist in it: each changes the image's scale between views. At open
// autofocus and automatic white balance go off and zoom and pan go back to
// their defaults; the scale then stays put from frame to frame.
TEST(V4l2Camera, AutofocusGoesOffAndDigitalZoomAndPanAreReset) {
  FakeV4l2Config c;
  c.zoom_left = 200;
  c.digital_pan_left = 7200;
  auto fake = std::make_shared<FakeV4l2>(c);
  auto camera = OpenOrDie(fake);
  ASSERT_TRUE(camera);
  EXPECT_EQ(fake->Control(V4L2_CID_FOCUS_AUTO), 0);
  EXPECT_EQ(fake->Control(V4L2_CID_AUTO_WHITE_BALANCE), 0);
  EXPECT_EQ(fake->Control(V4L2_CID_ZOOM_ABSOLUTE), 100);
  EXPECT_EQ(fake->Control(V4L2_CID_PAN_ABSOLUTE), 0);
  EXPECT_EQ(fake->Control(V4L2_CID_FOCUS_ABSOLUTE), 30);  // kept
  EXPECT_NE(
      camera->Describe().find("autofocus off; zoom 200 reset to 100; digital pan 7200 reset to 0"),
      std::string::npos)
      << camera->Describe();
  ASSERT_TRUE(camera->Start().ok());
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 3; ++i) {
    auto frame = camera->FrameAfter(MonotonicNowNs(), 1s);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    // The pattern where it belongs: no zoom, no hunting focus.
    for (const auto& [x, y] : {std::pair{3, 3}, std::pair{632, 240}, std::pair{100, 420}}) {
      EXPECT_EQ(frame->image.at<std::uint8_t>(y, x),
                FakeV4l2::Pattern(static_cast<std::uint32_t>(frame->sequence), x, y))
          << x << "," << y;
    }
  }
}

// The lens state a calibration records (camera.lens): the focus and zoom
// the device reports, named by their controls; none for a fixed lens.
TEST(V4l2Camera, ReportsTheLensItsFocusAndZoomStandAt) {
  V4l2CameraConfig c = Settings();
  c.settings.focus = 42;
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = OpenOrDie(fake, c);
  ASSERT_TRUE(camera);
  auto lens = camera->Lens();
  ASSERT_TRUE(lens.ok()) << lens.error().message;
  ASSERT_EQ(lens->size(), 2u);
  EXPECT_EQ((*lens)[0].what, "focus");
  EXPECT_EQ((*lens)[0].control, "FOCUS_ABSOLUTE");
  EXPECT_EQ((*lens)[0].value, 42);
  EXPECT_EQ((*lens)[1].what, "zoom");
  EXPECT_EQ((*lens)[1].control, "ZOOM_ABSOLUTE");
  EXPECT_EQ((*lens)[1].value, 100);
  FakeV4l2Config fixed;
  fixed.has_lens_controls = false;
  auto plain = OpenOrDie(std::make_shared<FakeV4l2>(fixed));
  ASSERT_TRUE(plain);
  auto none = plain->Lens();
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
}

TEST(V4l2Camera, AFocusFromTheConfigIsSetWithAutofocusOff) {
  V4l2CameraConfig c = Settings();
  c.settings.focus = 42;
  auto fake = std::make_shared<FakeV4l2>(FakeV4l2Config{});
  auto camera = OpenOrDie(fake, c);
  ASSERT_TRUE(camera);
  EXPECT_EQ(fake->Control(V4L2_CID_FOCUS_AUTO), 0);
  EXPECT_EQ(fake->Control(V4L2_CID_FOCUS_ABSOLUTE), 42);
  c.settings.focus = 300;
  auto refused = V4l2Camera::Open(c, std::make_shared<FakeV4l2>(FakeV4l2Config{}));
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("focus 300 is outside its range 0..255"),
            std::string::npos)
      << refused.error().message;
}

TEST(V4l2Camera, AMultiPlanarDeviceIsRefusedClearly) {
  FakeV4l2Config fc;
  fc.multi_planar = true;
  auto camera = V4l2Camera::Open(Settings(), std::make_shared<FakeV4l2>(fc));
  ASSERT_FALSE(camera.ok());
  EXPECT_NE(camera.error().message.find("multi-planar"), std::string::npos)
      << camera.error().message;
}

TEST(V4l2Camera, ExposureFallsBackToTheGenericControlAndReportsWhatTheDeviceKept) {
  FakeV4l2Config fc;
  fc.exposure_absolute = false;  // only V4L2_CID_EXPOSURE
  auto fake = std::make_shared<FakeV4l2>(fc);
  V4l2CameraConfig c = Settings();
  c.settings.exposure_us = 2500;
  auto camera = OpenOrDie(fake, c);
  ASSERT_TRUE(camera);
  EXPECT_EQ(fake->Control(V4L2_CID_EXPOSURE), 25);
  EXPECT_NE(camera->Describe().find("V4L2_CID_EXPOSURE"), std::string::npos) << camera->Describe();

  FakeV4l2Config stepped;
  stepped.exposure_step = 10;  // 25 becomes 30
  auto fake2 = std::make_shared<FakeV4l2>(stepped);
  auto rounded = OpenOrDie(fake2, c);
  ASSERT_TRUE(rounded);
  EXPECT_EQ(fake2->Control(V4L2_CID_EXPOSURE_ABSOLUTE), 30);
  EXPECT_NE(rounded->Describe().find("exposure 25 asked, the device keeps 30"), std::string::npos)
      << rounded->Describe();
}

}  // namespace
}  // namespace pthead::drivers
