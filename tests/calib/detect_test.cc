#include "pthead/calib/detect.h"

#include <gtest/gtest.h>

#include <iostream>

#include <opencv2/imgproc.hpp>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

struct Rendered {
  cv::Mat image;
  std::vector<Eigen::Vector2d> truth;
};

Rendered RenderView(const sim::Scene& scene, const Rigid& base_from_robot,
                    const sim::RenderOptions& o = {}) {
  const Rigid T = scene.CameraFromWorld(base_from_robot);
  auto img = sim::Render(scene, T, o);
  EXPECT_TRUE(img.ok());
  Rendered r{*img, {}};
  for (const auto& p : scene.chart.WorldPoints())
    r.truth.push_back(Project(scene.intrinsics, T * p));
  return r;
}

double RmsError(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += (a[i] - b[i]).squaredNorm();
  return std::sqrt(sum / static_cast<double>(a.size()));
}

// Target of issue 3: at most 0.05 px RMS on sharp synthetic images.
TEST(Detect, CornersWithinFiveHundredthsOfAPixel) {
  sim::Scene scene;
  scene.chart.square_size_m = 0.05;  // a chart that fills more of the image
  scene.base_from_world.t = Eigen::Vector3d(-0.2, -0.125, 1.0);
  for (const Rigid& pose : sim::PaperSequence(0, 0, 5, 0.0072)) {
    const Rendered r = RenderView(scene, pose);
    auto found = DetectChessboard(r.image, 9, 6);
    ASSERT_TRUE(found.ok()) << found.error().message;
    ASSERT_EQ(found->size(), 54u);
    EXPECT_LT(RmsError(*found, r.truth), 0.05);
  }
}

// The refinement's own error, the same at every frame of a pose (no noise
// to average out): noise-free views near and far, at poses that put the
// corners at all sub-pixel phases. The saddle fit centred on the nearest pixel left 0.0091 px
// RMS per axis here; weighed about the estimate, 0.0034.
TEST(Detect, TheRepeatableErrorIsSmall) {
  double sum = 0;
  int n = 0;
  for (double z : {0.6, 1.0, 1.6}) {
    sim::Scene scene;
    scene.base_from_world.t.z() = z;
    for (double pan_deg : {-8.0, -3.013, 4.507}) {
      for (double tilt_deg : {-6.0, 5.33}) {
        const Rendered r =
            RenderView(scene, calib::BaseFromRobot(DegToRad(pan_deg), DegToRad(tilt_deg)));
        auto found = DetectChessboard(r.image, scene.chart.cols, scene.chart.rows);
        ASSERT_TRUE(found.ok()) << found.error().message;
        for (size_t i = 0; i < found->size(); ++i) sum += ((*found)[i] - r.truth[i]).squaredNorm();
        n += static_cast<int>(found->size());
      }
    }
  }
  const double per_axis = std::sqrt(sum / (2.0 * n));
  std::cout << "repeatable error: " << per_axis << " px RMS per axis\n";
  EXPECT_LT(per_axis, 0.0075);
}

// A big sensor: the grid is placed on a reduced copy (bounded time and
// memory), the corners refined on the full image as accurately as on a
// small one.
TEST(Detect, ABigImageIsAsAccurate) {
  sim::Scene scene;
  scene.image_size = {4800, 3600};  // 17 Mpx, the small scene's 1280x960 times 3.75
  scene.intrinsics = {5250, 5250, 2400, 1800, 0, {}};
  scene.chart.square_size_m = 0.05;
  scene.base_from_world.t = Eigen::Vector3d(-0.2, -0.125, 1.0);
  const Rendered r = RenderView(scene, Rigid::Identity());
  auto found = DetectChessboard(r.image, 9, 6);
  ASSERT_TRUE(found.ok()) << found.error().message;
  EXPECT_LT(RmsError(*found, r.truth), 0.05);
}

TEST(Detect, SixteenBitAndColourImages) {
  sim::Scene scene;
  sim::RenderOptions o;
  o.bit_depth = 16;
  const Rendered r = RenderView(scene, Rigid::Identity(), o);
  ASSERT_EQ(r.image.depth(), CV_16U);
  auto found = DetectChessboard(r.image, 9, 6);
  ASSERT_TRUE(found.ok()) << found.error().message;
  EXPECT_LT(RmsError(*found, r.truth), 0.1);
  cv::Mat colour;
  cv::cvtColor(ToGrey8(r.image), colour, cv::COLOR_GRAY2BGR);
  EXPECT_TRUE(DetectChessboard(colour, 9, 6).ok());
}

// conventions.md: odd cols + rows fixes the orientation by the black square
// outside corner (0, 0), whichever way up the board hangs.
TEST(Detect, OrientationFollowsTheChartNotTheImage) {
  for (double roll_deg : {0.0, 90.0, 180.0, 270.0, 30.0}) {
    sim::Scene scene;
    scene.chart = {Chart::Type::kChessboard, 7, 4, 0.03, {}};
    // Turn the board in its own plane about its centre.
    const Eigen::Vector3d centre(3 * 0.03, 1.5 * 0.03, 0);
    const Eigen::Matrix3d Rz = RotationZ(DegToRad(roll_deg));
    scene.base_from_world = {Rz, Eigen::Vector3d(0, 0, 1.0) - Rz * centre};
    const Rendered r = RenderView(scene, Rigid::Identity());
    auto found = DetectChessboard(r.image, 7, 4);
    ASSERT_TRUE(found.ok()) << roll_deg << ": " << found.error().message;
    EXPECT_LT(RmsError(*found, r.truth), 0.1) << "roll " << roll_deg;
  }
}

// Even cols + rows: a half turn looks the same, and corner (0, 0) is the
// candidate nearest the image's top-left corner.
TEST(Detect, EvenBoardsTakeTheCornerNearestTopLeft) {
  for (double roll_deg : {0.0, 180.0}) {
    sim::Scene scene;
    scene.chart = {Chart::Type::kChessboard, 8, 6, 0.03, {}};
    const Eigen::Vector3d centre(3.5 * 0.03, 2.5 * 0.03, 0);
    const Eigen::Matrix3d Rz = RotationZ(DegToRad(roll_deg));
    scene.base_from_world = {Rz, Eigen::Vector3d(0, 0, 1.0) - Rz * centre};
    const Rendered r = RenderView(scene, Rigid::Identity());
    auto found = DetectChessboard(r.image, 8, 6);
    ASSERT_TRUE(found.ok()) << found.error().message;
    EXPECT_LT((*found)[0].x(), (*found).back().x());
    EXPECT_LT((*found)[0].y(), (*found).back().y());
  }
}

TEST(Detect, SquareBoardsAreOrientedToo) {
  for (double roll_deg : {0.0, 90.0, 180.0, 270.0}) {
    sim::Scene scene;
    scene.chart = {Chart::Type::kChessboard, 5, 5, 0.03, {}};
    const Eigen::Vector3d centre(2 * 0.03, 2 * 0.03, 0);
    const Eigen::Matrix3d Rz = RotationZ(DegToRad(roll_deg));
    scene.base_from_world = {Rz, Eigen::Vector3d(0, 0, 0.8) - Rz * centre};
    const Rendered r = RenderView(scene, Rigid::Identity());
    auto found = DetectChessboard(r.image, 5, 5);
    ASSERT_TRUE(found.ok()) << found.error().message;
    // 5 + 5 is even: (0,0) and (4,4) are both candidates; the black-square
    // rule still removes the 90 degree turns.
    const bool as_truth = RmsError(*found, r.truth) < 0.1;
    std::vector<Eigen::Vector2d> turned(r.truth.rbegin(), r.truth.rend());
    EXPECT_TRUE(as_truth || RmsError(*found, turned) < 0.1) << roll_deg;
  }
}

// Tracking (the vision settle): corners found in one frame, followed into
// the next one of a head that moved by up to a pixel (a ringing head's
// frame-to-frame shift), are as near the truth as a detection there, and
// within a hundredth of a pixel of it; a chart gone elsewhere is not
// tracked.
TEST(Detect, TracksCornersIntoTheNextFrame) {
  sim::Scene scene;
  const Rendered first = RenderView(scene, Rigid::Identity());
  auto found = DetectChessboard(first.image, scene.chart.cols, scene.chart.rows);
  ASSERT_TRUE(found.ok()) << found.error().message;
  for (double pan_deg : {0.01, 0.02, 0.04}) {  // 0.24, 0.49 and 0.98 px at 1400 px a radian
    const Rendered next = RenderView(scene, calib::BaseFromRobot(DegToRad(pan_deg), 0));
    auto tracked = TrackChessboard(next.image, *found, scene.chart.cols, scene.chart.rows);
    ASSERT_TRUE(tracked.ok()) << pan_deg << ": " << tracked.error().message;
    auto detected = DetectChessboard(next.image, scene.chart.cols, scene.chart.rows);
    ASSERT_TRUE(detected.ok());
    EXPECT_LT(RmsError(*tracked, next.truth), 0.05) << pan_deg;
    EXPECT_LT(RmsError(*tracked, *detected), 0.01) << pan_deg;
  }
  const Rendered far = RenderView(scene, calib::BaseFromRobot(DegToRad(1.0), 0));  // 24 px
  auto lost = TrackChessboard(far.image, *found, scene.chart.cols, scene.chart.rows);
  ASSERT_FALSE(lost.ok());
  EXPECT_EQ(lost.error().code, ErrorCode::kChartNotFound);
  EXPECT_EQ(TrackChessboard(far.image, {}, 9, 6).error().code, ErrorCode::kInvalidArgument);
  // Followed where it can be, else found anew.
  auto followed = FollowChessboard(far.image, &*found, scene.chart.cols, scene.chart.rows);
  ASSERT_TRUE(followed.ok()) << followed.error().message;
  EXPECT_LT(RmsError(*followed, far.truth), 0.05);
  auto fresh = FollowChessboard(first.image, nullptr, scene.chart.cols, scene.chart.rows);
  ASSERT_TRUE(fresh.ok());
  EXPECT_LT(RmsError(*fresh, *found), 1e-9);
}

// Wrong inner-corner counts, either way, are "not found" (and answered in
// about a second: OpenCV's classic detector alone takes tens of seconds).
// Four noisy frames of a still view: their corners averaged are nearer the
// truth than one frame's; averaging the images first (kept at 16 bits) is
// measured beside it (docs/calibration.md, "Averaged frames").
TEST(Detect, AveragedFramesAreNearerTheTruth) {
  sim::Scene scene;
  const Rigid pose = Rigid::Identity();
  double single = 0, corners = 0, images = 0;
  constexpr int kGroups = 6, kFrames = 4;
  for (int g = 0; g < kGroups; ++g) {
    std::vector<cv::Mat> frames;
    cv::Mat sum = cv::Mat::zeros(scene.image_size.height, scene.image_size.width, CV_32F);
    Rendered r;
    for (int f = 0; f < kFrames; ++f) {
      sim::RenderOptions o;
      o.noise_sigma = 0.02;
      o.seed = static_cast<std::uint64_t>(100 + g * kFrames + f);
      r = RenderView(scene, pose, o);
      frames.push_back(r.image);
      cv::Mat as_float;
      r.image.convertTo(as_float, CV_32F);
      sum += as_float;
    }
    auto one = DetectChessboard(frames[0], scene.chart.cols, scene.chart.rows);
    auto averaged = DetectChessboardAveraged(frames, scene.chart.cols, scene.chart.rows);
    cv::Mat mean16;
    sum.convertTo(mean16, CV_16U, 256.0 / kFrames);
    auto of_mean = DetectChessboard(mean16, scene.chart.cols, scene.chart.rows);
    ASSERT_TRUE(one.ok() && averaged.ok() && of_mean.ok());
    single += RmsError(*one, r.truth) / kGroups;
    corners += RmsError(*averaged, r.truth) / kGroups;
    images += RmsError(*of_mean, r.truth) / kGroups;
  }
  std::cout << "RMS error against the truth: one frame " << single << " px, " << kFrames
            << " frames' corners averaged " << corners << " px, their images averaged " << images
            << " px\n";
  EXPECT_LT(corners, 0.8 * single);
  // One frame that does not show the chart names itself.
  std::vector<cv::Mat> with_blank = {
      RenderView(scene, pose).image,
      cv::Mat::zeros(scene.image_size.height, scene.image_size.width, CV_8U)};
  auto missing = DetectChessboardAveraged(with_blank, scene.chart.cols, scene.chart.rows);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("frame 2 of 2"), std::string::npos)
      << missing.error().message;
}

// The noise fresh in every frame, from two or from all frames of a still
// view, is the spread of each frame's corners about their mean over many; what
// moves all corners alike (a ringing head) does not count; what stays is
// the error the same in every frame, which no averaging removes.
TEST(Detect, MeasuresTheNoiseFreshInEveryFrame) {
  sim::Scene scene;
  constexpr int kFrames = 8;
  std::vector<std::vector<Eigen::Vector2d>> found;
  std::vector<Eigen::Vector2d> truth;
  for (int f = 0; f < kFrames; ++f) {
    sim::RenderOptions o;
    o.noise_sigma = 0.02;
    o.seed = static_cast<std::uint64_t>(300 + f);
    const Rendered r = RenderView(scene, Rigid::Identity(), o);
    auto corners = DetectChessboard(r.image, scene.chart.cols, scene.chart.rows);
    ASSERT_TRUE(corners.ok()) << corners.error().message;
    found.push_back(*corners);
    truth = r.truth;
  }
  const size_t n = truth.size();
  std::vector<Eigen::Vector2d> mean(n, Eigen::Vector2d::Zero());
  for (const auto& c : found)
    for (size_t i = 0; i < n; ++i) mean[i] += c[i] / kFrames;
  double about_mean = 0;  // each frame's, about the frames' mean
  for (const auto& c : found)
    for (size_t i = 0; i < n; ++i) about_mean += (c[i] - mean[i]).squaredNorm();
  const double fresh = std::sqrt(about_mean / (2.0 * static_cast<double>(n) * (kFrames - 1)));
  double pairs = 0;
  for (size_t f = 0; f + 1 < kFrames; f += 2) {
    auto measured = FreshNoisePx({found[f], found[f + 1]});
    ASSERT_TRUE(measured.ok());
    pairs += *measured / (kFrames / 2);
  }
  auto all = FreshNoisePx(found);
  ASSERT_TRUE(all.ok());
  const double repeating = RmsError(mean, truth) / std::sqrt(2.0);  // per axis, and fresh / 8
  std::cout << "fresh in every frame: " << fresh << " px (about the mean of " << kFrames << "), "
            << pairs << " px (from pairs), " << *all << " px (from all); the mean of " << kFrames
            << " frames " << repeating << " px off the truth (per axis)\n";
  EXPECT_NEAR(pairs, fresh, 0.15 * fresh);
  EXPECT_NEAR(*all, fresh, 0.05 * fresh);
  // A shift of the whole chart is not noise.
  std::vector<Eigen::Vector2d> shifted = found[1];
  for (Eigen::Vector2d& p : shifted) p += Eigen::Vector2d(0.3, -0.2);
  EXPECT_NEAR(*FreshNoisePx({found[0], shifted}), *FreshNoisePx({found[0], found[1]}), 1e-9);
  EXPECT_EQ(FreshNoisePx({found[0], {}}).error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(FreshNoisePx({found[0]}).error().code, ErrorCode::kInvalidArgument);
}

TEST(Detect, WrongCountsAreNotFound) {
  sim::Scene scene;
  const cv::Mat image = RenderView(scene, Rigid::Identity()).image;
  for (auto [cols, rows] : {std::pair{8, 6}, std::pair{10, 6}, std::pair{9, 5}}) {
    auto r = DetectChessboard(image, cols, rows);
    ASSERT_FALSE(r.ok()) << cols << "x" << rows;
    EXPECT_EQ(r.error().code, ErrorCode::kChartNotFound);
  }
  EXPECT_TRUE(DetectChessboard(image, 6, 9).ok());  // the same board, read the other way
}

TEST(Detect, ReportsWhyTheChartWasNotFound) {
  sim::Scene scene;
  sim::RenderOptions blurred;
  blurred.blur_sigma_px = 9;
  auto r = DetectChessboard(RenderView(scene, Rigid::Identity(), blurred).image, 9, 6);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kChartNotFound);
  EXPECT_NE(r.error().message.find("blurred"), std::string::npos) << r.error().message;

  // Half the chart out of the image.
  scene.base_from_world.t = Eigen::Vector3d(-0.5, -0.07, 1.0);
  r = DetectChessboard(RenderView(scene, Rigid::Identity()).image, 9, 6);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("whole chart is in the image"), std::string::npos);

  // A flat grey image, with a sensor's noise: no chart, not "blurred".
  cv::Mat flat(480, 640, CV_8U, cv::Scalar(128));
  cv::Mat noise(flat.size(), CV_8S);
  cv::randn(noise, 0, 1.5);
  cv::add(flat, noise, flat, cv::noArray(), CV_8U);
  for (const cv::Mat& image : {cv::Mat(480, 640, CV_8U, cv::Scalar(128)), flat}) {
    auto none = DetectChessboard(image, 9, 6);
    ASSERT_FALSE(none.ok());
    EXPECT_EQ(none.error().code, ErrorCode::kChartNotFound);
    EXPECT_NE(none.error().message.find("no chart in view: the image is nearly uniform (grey 128"),
              std::string::npos)
        << none.error().message;
    EXPECT_EQ(none.error().message.find("blurred"), std::string::npos) << none.error().message;
  }
  const cv::Mat blank(480, 640, CV_8U, cv::Scalar(128));
  EXPECT_EQ(DetectChessboard(blank, 2, 6).error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
