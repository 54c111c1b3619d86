// The Aravis driver through the real GVCP/GVSP path, against Aravis's own
// fake GigE Vision camera on 127.0.0.1. The camera is opened by address:
// these tests never enumerate devices (discovery would broadcast).
//
// One fake camera at a time can hold the GVCP port, so CTest runs these
// tests one by one (RESOURCE_LOCK in tests/CMakeLists.txt).
#include "pthead/drivers/aravis_camera.h"

#include <arv.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <thread>

#include "pthead/calib/detect.h"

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
  if (format == ARV_PIXEL_FORMAT_MONO_8) {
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

  void StartFake() {
    fake_ = arv_gv_fake_camera_new("127.0.0.1", "PTHEAD01");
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
  auto camera = AravisCamera::Open(Config());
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
  EXPECT_EQ(frame.error().message, "camera at 127.0.0.1: delivered no fresh frame within 300 ms");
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

}  // namespace
}  // namespace pthead::drivers
