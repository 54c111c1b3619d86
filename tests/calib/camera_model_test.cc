#include "pthead/calib/camera_model.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

namespace pthead::calib {
namespace {

Intrinsics Distorted() {
  Intrinsics k{1400, 1390, 641.5, 479.25, 0.8, {-0.21, 0.08, 0.0012, -0.0007, -0.01}};
  return k;
}

TEST(CameraModel, PinholeIsEquationOne) {
  const Intrinsics k{1400, 1300, 640, 480, 0, {}};
  const Eigen::Vector2d uv = Project(k, Eigen::Vector3d(0.1, -0.2, 2.0));
  EXPECT_DOUBLE_EQ(uv.x(), 1400 * 0.05 + 640);  // + u0, as equation (1)
  EXPECT_DOUBLE_EQ(uv.y(), 1300 * -0.1 + 480);
}

TEST(CameraModel, DistortionMatchesOpenCV) {
  const Intrinsics k{1400, 1390, 641.5, 479.25, 0, {-0.21, 0.08, 0.0012, -0.0007, -0.01}};
  const cv::Matx33d K(k.ku, 0, k.u0, 0, k.kv, k.v0, 0, 0, 1);
  std::vector<cv::Point3d> pts = {{0.1, -0.2, 1.5}, {-0.3, 0.25, 1.2}, {0.0, 0.0, 1.0}};
  std::vector<cv::Point2d> cv_uv;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K,
                    std::vector<double>(k.distortion.begin(), k.distortion.end()), cv_uv);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector2d uv = Project(k, Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z));
    EXPECT_NEAR(uv.x(), cv_uv[i].x, 1e-9);
    EXPECT_NEAR(uv.y(), cv_uv[i].y, 1e-9);
  }
}

TEST(CameraModel, UnprojectInvertsProject) {
  const Intrinsics k = Distorted();
  for (double x : {-0.35, -0.1, 0.0, 0.2, 0.4}) {
    for (double y : {-0.3, 0.0, 0.15, 0.3}) {
      const Eigen::Vector2d uv = Project(k, Eigen::Vector3d(x, y, 1.0));
      EXPECT_TRUE(Unproject(k, uv).isApprox(Eigen::Vector2d(x, y), 1e-10)) << x << " " << y;
    }
  }
}

TEST(CameraModel, NamesRoundTrip) {
  for (auto m :
       {CameraModel::kPinhole, CameraModel::kSkew, CameraModel::kRadial2, CameraModel::kOpenCV5}) {
    EXPECT_EQ(ParseCameraModel(ToString(m)), m);
  }
  EXPECT_FALSE(ParseCameraModel("fisheye").has_value());
  EXPECT_EQ(FreeIntrinsics(CameraModel::kPinhole).size(), 4u);
  EXPECT_EQ(FreeIntrinsics(CameraModel::kSkew).size(), 5u);
  EXPECT_EQ(FreeIntrinsics(CameraModel::kRadial2).size(), 6u);
  EXPECT_EQ(FreeIntrinsics(CameraModel::kOpenCV5).size(), 9u);
}

}  // namespace
}  // namespace pthead::calib
