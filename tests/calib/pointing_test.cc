// Pointing a calibrated head at a point: solved with the calibration's
// kinematics and hand-eye transform, exact to the pixel.
#include "pthead/calib/pointing.h"

#include <gtest/gtest.h>

#include <random>

namespace pthead::calib {
namespace {

// A camera 5 cm above and 3 cm behind the axes, turned a little, with
// distortion; on ideal axes or on a head built to a tolerance.
Calibration Head(const Kinematics& kinematics) {
  Calibration c;
  c.intrinsics = {1400, 1390, 645, 470, 0, {-0.1, 0.02, 0.001, -0.0005, 0}};
  c.camera_from_robot = {RotationFromVector(Eigen::Vector3d(0.01, -0.02, 0.005)),
                         Eigen::Vector3d(0.01, 0.05, -0.03)};
  c.camera_from_world = {RotationX(0.05), Eigen::Vector3d(-0.1, -0.07, 1.0)};
  c.kinematics = kinematics;
  return c;
}

const Kinematics kSkewed{KinematicsModel::kAxes, DegToRad(0.3), 0.01};

Eigen::Vector2d Seen(const Calibration& c, const PanTilt& at, const Eigen::Vector3d& base_point) {
  return Project(c.intrinsics, BaseFromCamera(c, at).Inverse() * base_point);
}

TEST(Pointing, ImagesThePointAtThePrincipalPoint) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const Kinematics& k : {Kinematics{}, kSkewed}) {
    const Calibration c = Head(k);
    for (int trial = 0; trial < 50; ++trial) {
      // Anywhere from 0.3 to 5 m away, up to 60 degrees off to either side.
      const double range = 0.3 + 4.7 * (0.5 + 0.5 * u(rng));
      const double az = DegToRad(60 * u(rng)), el = DegToRad(40 * u(rng));
      const Eigen::Vector3d p = range * Eigen::Vector3d(std::sin(az) * std::cos(el), -std::sin(el),
                                                        std::cos(az) * std::cos(el));
      auto at = AimAt(c, p);
      ASSERT_TRUE(at.ok()) << at.error().message;
      const Eigen::Vector2d seen = Seen(c, *at, p);
      EXPECT_LT((seen - Eigen::Vector2d(c.intrinsics.u0, c.intrinsics.v0)).norm(), 1e-8)
          << "range " << range << " at " << RadToDeg(az) << ", " << RadToDeg(el);
    }
  }
}

// A pixel seen now, at a depth, is a point of the base frame: imaged at that
// pixel from where it was seen, at the principal point once aimed at.
TEST(Pointing, APixelAtADepthIsAPointAndCanBeAimedAt) {
  const Calibration c = Head(kSkewed);
  const PanTilt now{DegToRad(3), DegToRad(-2)};
  const Eigen::Vector2d pixel(1100, 200);
  auto p = BasePointFromPixel(c, now, pixel, 1.2);
  ASSERT_TRUE(p.ok());
  EXPECT_LT((Seen(c, now, *p) - pixel).norm(), 1e-6);
  EXPECT_NEAR((BaseFromCamera(c, now).Inverse() * *p).z(), 1.2, 1e-12);
  auto at = AimAt(c, *p);
  ASSERT_TRUE(at.ok());
  EXPECT_LT((Seen(c, *at, *p) - Eigen::Vector2d(645, 470)).norm(), 1e-8);
  EXPECT_GT(at->pan_rad, now.pan_rad);    // the pixel is right of centre
  EXPECT_GT(at->tilt_rad, now.tilt_rad);  // and above it
  EXPECT_FALSE(BasePointFromPixel(c, now, pixel, 0).ok());
  EXPECT_FALSE(BasePointFromPixel(c, now, pixel, std::nan("")).ok());
}

// A chart corner: through view 0's pose, the world frame is the base's.
TEST(Pointing, AWorldPointGoesThroughViewZerosPose) {
  const Calibration c = Head(kSkewed);
  const PanTilt view0{DegToRad(1), DegToRad(2)};
  const Eigen::Vector3d corner(0.1, 0.075, 0);
  const Eigen::Vector3d p = BasePointFromWorld(c, BaseFromRobot(view0, c.kinematics), corner);
  EXPECT_LT((Seen(c, view0, p) - Project(c.intrinsics, c.camera_from_world * corner)).norm(), 1e-9);
}

// Pointing with the ideal kinematics on a skewed head misses by about the
// skew times the distance the tilt turns the camera through; with the
// head's own kinematics it does not miss at all.
TEST(Pointing, TheIdealKinematicsMissOnASkewedHead) {
  const Calibration real = Head(kSkewed);
  Calibration ideal = real;
  ideal.kinematics = {};
  const Eigen::Vector3d p(0.4, -0.3, 1.0);
  auto wrong = AimAt(ideal, p);
  ASSERT_TRUE(wrong.ok());
  const double miss = (Seen(real, *wrong, p) - Eigen::Vector2d(645, 470)).norm();
  EXPECT_GT(miss, 2.0) << "px";
  auto right = AimAt(real, p);
  ASSERT_TRUE(right.ok());
  EXPECT_LT((Seen(real, *right, p) - Eigen::Vector2d(645, 470)).norm(), 1e-8);
}

TEST(Pointing, APointOnThePanAxisIsOutOfReach) {
  const Calibration c = Head({});
  auto at = AimAt(c, Eigen::Vector3d(0, -2.0, 0));
  ASSERT_FALSE(at.ok());
  EXPECT_EQ(at.error().code, ErrorCode::kLimit);
  EXPECT_FALSE(AimAt(c, Eigen::Vector3d(0, 0.01, 0.01)).ok());  // inside the camera's offset
}

}  // namespace
}  // namespace pthead::calib
