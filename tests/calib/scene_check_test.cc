// The check without a chart (scene_check.h) on features made from a known
// change: nothing changed, the camera turned on its mount, a refocus, and a
// scene where some of it moved.
#include "pthead/calib/scene_check.h"

#include <gtest/gtest.h>

#include <random>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/pointing.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib {
namespace {

Calibration CheckedHead() {
  Calibration c;
  c.intrinsics = {1400, 1400, 640, 480, 0, {}};
  c.camera_from_robot = {RotationFromVector(Eigen::Vector3d(0.01, -0.02, 0.005)),
                         Eigen::Vector3d(0.0, 0.05, -0.03)};
  return c;
}

struct CheckTruth {
  Intrinsics now;                 // the intrinsics at the check
  Eigen::Vector3d turn{0, 0, 0};  // the camera's turn about its own axes (rad)
  double noise_px = 0.1;          // a feature's, per coordinate, in each image
  double moved_share = 0;         // of the features: displaced 3 to 20 px
};

// Four poses of 300 features each, seen by the calibration's camera at the
// reference and by `truth`'s at the check (each pose revisited within a
// quarter step on each axis).
std::vector<SceneCheckPose> CheckPoses(const Calibration& c, const CheckTruth& truth,
                                       std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(40, 1240), v(40, 920), unit(0, 1), away(3, 20);
  std::normal_distribution<double> noise(0, truth.noise_px), repeat(0, DegToRad(0.0018));
  std::vector<SceneCheckPose> out;
  for (const PanTilt at : {PanTilt{0, 0}, PanTilt{DegToRad(10), 0}, PanTilt{0, DegToRad(10)},
                           PanTilt{DegToRad(10), DegToRad(10)}}) {
    SceneCheckPose pose{at, {}, {}};
    // About the camera's x and y: near enough the tilt and pan axes.
    const Eigen::Matrix3d error = RotationFromVector(Eigen::Vector3d(repeat(rng), repeat(rng), 0));
    for (int k = 0; k < 300; ++k) {
      const Eigen::Vector2d q(u(rng), v(rng));
      const Eigen::Vector3d ray = Unproject(c.intrinsics, q).homogeneous();
      Eigen::Vector2d now = Project(truth.now, RotationFromVector(truth.turn) * error * ray);
      if (unit(rng) < truth.moved_share) now += away(rng) * Eigen::Vector2d(1, 0);
      pose.reference.push_back(q + Eigen::Vector2d(noise(rng), noise(rng)));
      pose.now.push_back(now + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    out.push_back(pose);
  }
  return out;
}

TEST(SceneCheck, SaysOkWhenNothingChanged) {
  const Calibration c = CheckedHead();
  int ok = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    auto check = CheckScene(c, CheckPoses(c, {c.intrinsics}, seed));
    ASSERT_TRUE(check) << check.error().message;
    EXPECT_NEAR(check->factor, 1.0, 0.1) << seed;
    EXPECT_NEAR(check->sigma_px, 0.1 * std::sqrt(2.0), 0.02) << seed;
    for (int k = 0; k < kSceneChangeSize; ++k) {
      EXPECT_LT(std::abs(check->change(k)), 4 * check->sigma(k)) << seed << " " << k;
    }
    ok += check->ok ? 1 : 0;
  }
  EXPECT_GE(ok, 19);
}

TEST(SceneCheck, FindsTheCameraTurnedOnItsMount) {
  const Calibration c = CheckedHead();
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0, 1);
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    CheckTruth truth{c.intrinsics};
    const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    truth.turn = DegToRad(0.05) * axis;
    auto check = CheckScene(c, CheckPoses(c, truth, seed));
    ASSERT_TRUE(check) << check.error().message;
    EXPECT_FALSE(check->ok) << seed;
    EXPECT_GT(check->change_factor, 5) << seed;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(check->change(4 + k), truth.turn(k), 4 * check->sigma(4 + k)) << seed;
    }
  }
}

TEST(SceneCheck, FindsARefocus) {
  const Calibration c = CheckedHead();
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    CheckTruth truth{c.intrinsics};
    truth.now.ku *= 1.005;
    truth.now.kv *= 1.005;
    auto check = CheckScene(c, CheckPoses(c, truth, seed));
    ASSERT_TRUE(check) << check.error().message;
    EXPECT_FALSE(check->ok) << seed;
    EXPECT_NEAR(check->change(0), 7.0, 4 * check->sigma(0)) << seed;
    EXPECT_NEAR(check->change(1), 7.0, 4 * check->sigma(1)) << seed;
    EXPECT_LT(check->sigma(0), 0.5);
  }
}

TEST(SceneCheck, LeavesOutWhatMovedInTheScene) {
  const Calibration c = CheckedHead();
  CheckTruth truth{c.intrinsics};
  truth.moved_share = 0.2;
  int ok = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    auto check = CheckScene(c, CheckPoses(c, truth, seed));
    ASSERT_TRUE(check) << check.error().message;
    ok += check->ok ? 1 : 0;
    for (size_t i = 0; i < check->inliers.size(); ++i) {
      EXPECT_NEAR(check->inliers[i], 0.8 * check->matches[i], 25) << seed;
    }
  }
  EXPECT_GE(ok, 9);
}

TEST(SceneCheck, RefusesPosesWithTooFewMatches) {
  const Calibration c = CheckedHead();
  std::vector<SceneCheckPose> poses = CheckPoses(c, {c.intrinsics}, 1);
  poses[2].reference.resize(10);
  poses[2].now.resize(10);
  auto check = CheckScene(c, poses);
  ASSERT_FALSE(check);
  EXPECT_EQ(check.error().code, ErrorCode::kDegenerate);
  EXPECT_NE(check.error().message.find("only 10 of the reference's features were found again at "
                                       "pose 2"),
            std::string::npos)
      << check.error().message;
  poses[2].now.resize(9);
  EXPECT_EQ(CheckScene(c, poses).error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
