// Calibration without a chart from images (scene.h): rendered views of the
// simulated head's surroundings give the intrinsics and the mounting; a
// blank, a repetitive and a moving scene are refused with the fix named.
#include "pthead/calib/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>

#include "pthead/calib/rigid.h"
#include "pthead/sim/surroundings.h"

namespace pthead::calib {
namespace {

const ImageSize kViewSize{640, 480};
const Intrinsics kTruth{700, 700, 320, 240, 0, {}};
const Rigid kMount{RotationFromVector(Eigen::Vector3d(DegToRad(0.3), DegToRad(-0.4), 0)),
                   Eigen::Vector3d(0, 0.05, -0.03)};

struct SceneViews {
  std::vector<cv::Mat> images;
  std::vector<PanTilt> angles;
};

// A cols x rows grid of views `step_deg` apart, centred ahead, each
// exposed at its own time (what moves, moves between them).
sim::Surroundings Textured(sim::Texture texture) {
  sim::Surroundings s = sim::NearSurroundings(3);
  s.texture = texture;
  return s;
}

SceneViews RenderGrid(const sim::Surroundings& scene, int cols, int rows, double step_deg) {
  SceneViews v;
  sim::RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  double time_s = 0;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const PanTilt a{DegToRad(step_deg * (c - (cols - 1) / 2.0)),
                      DegToRad(step_deg * (r - (rows - 1) / 2.0))};
      cv::Mat reflectance;
      EXPECT_TRUE(sim::RenderSurroundings(scene, kTruth, kViewSize,
                                          kMount * BaseFromRobot(a.pan_rad, a.tilt_rad).Inverse(),
                                          time_s, o, &reflectance)
                      .ok());
      time_s += 2;
      ++o.seed;
      auto image = sim::Expose(reflectance, o);
      EXPECT_TRUE(image.ok());
      v.images.push_back(*image);
      v.angles.push_back(a);
    }
  }
  return v;
}

SceneOptions SceneStart() {
  SceneOptions o;
  o.solve.start = kTruth;
  o.solve.start.ku *= 1.02;
  o.solve.start.kv *= 1.02;
  o.solve.camera_from_robot = {Eigen::Matrix3d::Identity(), kMount.t};
  o.solve.offset_m = kMount.t.norm();
  o.solve.start_depth_m = 2;
  return o;
}

TEST(Scene, CalibratesOnRenderedViewsOfTheNearSurroundings) {
  const SceneViews v = RenderGrid(sim::NearSurroundings(3), 4, 4, 8);
  auto s = CalibrateScene(v.images, v.angles, SceneStart());
  ASSERT_TRUE(s.ok()) << s.error().message;
  const SceneSolution& x = s->solution;
  EXPECT_NEAR(x.intrinsics.ku, kTruth.ku, 1.5);
  EXPECT_NEAR(x.intrinsics.kv, kTruth.kv, 1.5);
  EXPECT_NEAR(x.intrinsics.u0, kTruth.u0, 1.5);
  EXPECT_NEAR(x.intrinsics.v0, kTruth.v0, 1.5);
  EXPECT_LT(RadToDeg(RotationAngle(x.camera_from_robot.R * kMount.R.transpose())), 0.05);
  EXPECT_EQ(s->views, 16);
  EXPECT_GT(s->tracks, 1000);
  // The tracks the solve dropped as misfits count as outliers (11%).
  EXPECT_GT(s->inlier_share, 0.85);
  EXPECT_GT(s->distinct_share, 0.8);
  EXPECT_GT(s->fewest_features, 300);
  // The covariance, in the chart solver's coordinates: its sigmas are the
  // solution's, and the translation cannot move along the offset (its
  // length is held).
  ASSERT_EQ(x.covariance.matrix.rows(), 10);
  EXPECT_NEAR(std::sqrt(x.covariance.matrix(0, 0)), x.sigma_intrinsics[0], 1e-12);
  const Eigen::Matrix3d ct = x.covariance.matrix.bottomRightCorner<3, 3>();
  const Eigen::Vector3d along = x.camera_from_robot.t.normalized();
  EXPECT_GT(ct.trace(), 0);
  EXPECT_LT(along.dot(ct * along), 1e-9 * ct.trace());
  const Solution as_chart = SolutionOfScene(*s, v.angles);
  EXPECT_TRUE(as_chart.has_stddev);
  EXPECT_EQ(as_chart.pan_tilt.size(), 16u);
  EXPECT_NEAR(as_chart.stddev.intrinsics[0], x.sigma_intrinsics[0], 1e-12);
  EXPECT_GT(as_chart.stddev.camera_from_robot_translation_m.norm(), 0);
  EXPECT_EQ(ToJson(*s)["tracks"], s->tracks);
}

bool Says(const Result<SceneCalibration>& r, const std::string& words) {
  return !r.ok() && r.error().code == ErrorCode::kDegenerate &&
         r.error().message.find(words) != std::string::npos;
}

TEST(Scene, ABlankWallIsRefusedForItsFeatures) {
  const SceneViews v = RenderGrid(Textured(sim::Texture::kBlank), 3, 1, 8);
  auto s = CalibrateScene(v.images, v.angles, SceneStart());
  EXPECT_TRUE(Says(s, "point the head at a textured, static scene")) << s.error().message;
  EXPECT_TRUE(Says(s, "view 0 has ")) << s.error().message;
}

TEST(Scene, ARepetitiveTextureIsRefusedForItsMatches) {
  const SceneViews v = RenderGrid(Textured(sim::Texture::kRepetitive), 3, 3, 8);
  auto s = CalibrateScene(v.images, v.angles, SceneStart());
  EXPECT_TRUE(Says(s, "repetitive"))
      << (s.ok() ? "solved: " + ToJson(*s).dump() + " ku " +
                       std::to_string(s->solution.intrinsics.ku) + " u0 " +
                       std::to_string(s->solution.intrinsics.u0) + " v0 " +
                       std::to_string(s->solution.intrinsics.v0)
                 : s.error().message);
}

TEST(Scene, AMovingSceneIsRefusedForItsOutliers) {
  const SceneViews v = RenderGrid(sim::NearSurroundings(3, 1.0), 3, 3, 8);
  auto s = CalibrateScene(v.images, v.angles, SceneStart());
  EXPECT_TRUE(Says(s, "moving")) << (s.ok() ? "solved" : s.error().message);
  if (!s.ok()) std::cout << s.error().message << std::endl;
}

TEST(Scene, TooFewViewsAreRefused) {
  auto s = CalibrateScene({}, {}, SceneStart());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
