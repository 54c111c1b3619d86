#include "pthead/sim/scene.h"

#include <gtest/gtest.h>

#include "pthead/sim/scenarios.h"

namespace pthead::sim {
namespace {

using calib::Rigid;

// The paper's sequence in whole steps: 5 degrees is 694 steps of 0.0072.
TEST(Scene, PaperSequenceMovesInWholeSteps) {
  const auto poses = PaperSequence(0, 0, 5, 0.0072);
  ASSERT_EQ(poses.size(), 3u);
  EXPECT_TRUE(poses[0].R.isIdentity());
  EXPECT_TRUE(poses[1].R.isApprox(calib::RotationX(calib::DegToRad(694 * 0.0072)), 1e-15));
  EXPECT_TRUE(poses[2].R.isApprox(calib::RotationY(calib::DegToRad(694 * 0.0072)) *
                                      calib::RotationX(calib::DegToRad(694 * 0.0072)),
                                  1e-15));
}

TEST(Scene, ProjectionsAreExactAndNoiseIsAsDocumented) {
  const Scenario s = PaperScenario();
  const auto exact = ProjectViews(s.scene, s.poses, 0.0, 1);
  const Rigid T = s.scene.CameraFromWorld(s.poses[0]);
  EXPECT_TRUE(exact.views[0].image[0].isApprox(
      calib::Project(s.scene.intrinsics, T * exact.views[0].world[0]), 1e-12));
  // Zero-mean Gaussian noise, and the paper's uniform [0, k], biased by k/2.
  const auto gauss = ProjectViews(s.scene, s.poses, 1.0, 7);
  const auto uniform = ProjectViews(s.scene, s.poses, 1.0, 7, PointNoise::kUniformPaper);
  Eigen::Vector2d mean_g = Eigen::Vector2d::Zero(), mean_u = Eigen::Vector2d::Zero();
  double var_g = 0;
  size_t n = 0;
  for (size_t k = 0; k < exact.views.size(); ++k) {
    for (size_t j = 0; j < exact.views[k].image.size(); ++j, ++n) {
      const Eigen::Vector2d dg = gauss.views[k].image[j] - exact.views[k].image[j];
      mean_g += dg;
      var_g += dg.squaredNorm();
      mean_u += uniform.views[k].image[j] - exact.views[k].image[j];
    }
  }
  mean_g /= static_cast<double>(n);
  mean_u /= static_cast<double>(n);
  EXPECT_LT(mean_g.norm(), 0.15);
  EXPECT_NEAR(var_g / static_cast<double>(2 * n), 1.0, 0.15);
  EXPECT_NEAR(mean_u.x(), 0.5, 0.05);
  EXPECT_NEAR(mean_u.y(), 0.5, 0.05);
}

// Edges land where the chart's squares project: the intensity across an edge
// integrates to its position within 1/100 px.
TEST(Render, EdgesAreWhereTheChartProjects) {
  Scene scene;
  scene.chart.square_size_m = 0.05;
  scene.base_from_world.t = Eigen::Vector3d(-0.2, -0.125, 1.0);
  RenderOptions o;
  o.blur_sigma_px = 0;
  o.bit_depth = 16;
  const Rigid T = scene.CameraFromWorld(Rigid::Identity());
  auto img = Render(scene, T, o);
  ASSERT_TRUE(img.ok());
  ASSERT_EQ(img->type(), CV_16UC1);
  // A row through the middle of the first row of squares.
  const double y = 0.5 * (calib::Project(scene.intrinsics, T * Eigen::Vector3d(0, 0, 0)).y() +
                          calib::Project(scene.intrinsics, T * Eigen::Vector3d(0, 0.05, 0)).y());
  const int row = static_cast<int>(y);
  const double black = o.black * 65535, white = o.white * 65535;
  for (int i = 0; i < 9; ++i) {
    const double xe = calib::Project(scene.intrinsics, T * Eigen::Vector3d(i * 0.05, 0, 0)).x();
    const int c0 = static_cast<int>(xe) - 5, c1 = static_cast<int>(xe) + 5;
    const bool white_right = img->at<uint16_t>(row, c1) > img->at<uint16_t>(row, c0);
    double covered = 0;
    for (int c = c0; c <= c1; ++c) {
      const double f = (img->at<uint16_t>(row, c) - black) / (white - black);
      covered += white_right ? f : 1 - f;
    }
    EXPECT_NEAR((c1 + 0.5) - covered, xe, 0.01) << "edge " << i;
  }
}

// A points chart (the two-wing chart) is drawn as dots centred on the
// projections of its points.
TEST(Render, PointsChartsAreDotsOnTheirPoints) {
  const Scenario s = NonCoplanarScenario();
  RenderOptions o;
  o.blur_sigma_px = 0;
  o.bit_depth = 16;
  const Rigid T = s.scene.CameraFromWorld(s.poses[1]);
  auto img = Render(s.scene, T, o);
  ASSERT_TRUE(img.ok()) << img.error().message;
  for (const auto& p : s.scene.chart.points) {
    const Eigen::Vector2d c = calib::Project(s.scene.intrinsics, T * p);
    double sum = 0, sx = 0, sy = 0;
    for (int y = static_cast<int>(c.y()) - 6; y <= static_cast<int>(c.y()) + 6; ++y) {
      for (int x = static_cast<int>(c.x()) - 6; x <= static_cast<int>(c.x()) + 6; ++x) {
        const double dark = o.white - img->at<uint16_t>(y, x) / 65535.0;
        sum += dark;
        sx += dark * x;
        sy += dark * y;
      }
    }
    ASSERT_GT(sum, 1.0);
    EXPECT_NEAR(sx / sum, c.x(), 0.05);
    EXPECT_NEAR(sy / sum, c.y(), 0.05);
  }
}

TEST(Render, RejectsWhatItCannotDraw) {
  Scene board;
  RenderOptions o;
  o.bit_depth = 12;
  EXPECT_EQ(Render(board, Rigid::Identity(), o).error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::sim
