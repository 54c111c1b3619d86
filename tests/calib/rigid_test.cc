#include "pthead/calib/rigid.h"

#include <gtest/gtest.h>

#include <random>

#include "pthead/calib/kinematics.h"

namespace pthead::calib {
namespace {

TEST(Rigid, ComposesRightToLeftAndInverts) {
  const Rigid a_from_b{RotationZ(0.3) * RotationX(-0.2), Eigen::Vector3d(1, 2, 3)};
  const Rigid b_from_c{RotationY(0.7), Eigen::Vector3d(-0.5, 0.1, 0.2)};
  const Eigen::Vector3d p_c(0.3, -0.4, 2.0);
  EXPECT_TRUE(((a_from_b * b_from_c) * p_c).isApprox(a_from_b * (b_from_c * p_c), 1e-12));
  EXPECT_TRUE((a_from_b.Inverse() * (a_from_b * p_c)).isApprox(p_c, 1e-12));
}

TEST(Rigid, RotationVectorRoundTrip) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2.5, 2.5);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d v(u(rng) / 2, u(rng) / 2, u(rng) / 2);
    EXPECT_TRUE(VectorFromRotation(RotationFromVector(v)).isApprox(v, 1e-10)) << v.transpose();
    EXPECT_NEAR(RotationAngle(RotationFromVector(v)), v.norm(), 1e-12);
  }
  EXPECT_NEAR(RotationAngle(RotationX(1e-9)), 1e-9, 1e-20);
}

TEST(Rigid, NearestRotationIsOrthonormal) {
  Eigen::Matrix3d M = RotationY(0.4);
  M(0, 1) += 0.01;
  M(2, 2) *= 1.02;
  const Eigen::Matrix3d R = NearestRotation(M);
  EXPECT_TRUE((R * R.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-12));
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_LT((R - RotationY(0.4)).norm(), 0.03);
}

// conventions.md: positive pan turns the view to the right (+x of B), and
// positive tilt turns it up (-y of B).
// URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll), in the form with the smaller
// angles (|pitch| <= 90 degrees): a pure yaw of -0.5 rad reads as one, not
// as (pi, -pi, 2.64) as Eigen's eulerAngles(2, 1, 0) gives it.
TEST(Rigid, RollPitchYawIsTheSmallestAngleForm) {
  auto matrix = [](const Eigen::Vector3d& rpy) -> Eigen::Matrix3d {
    return RotationZ(rpy(2)) * RotationY(rpy(1)) * RotationX(rpy(0));
  };
  const Eigen::Vector3d cases[] = {{0, 0, -0.5},  {0, 0, 3.0},  {0, 0.7, 0},    {0, -1.2, 0},
                                   {0.4, 0, 0},   {-2.9, 0, 0}, {0.3, -0.2, 1}, {2.5, 1.4, -3},
                                   {-1, 0.01, 2}, {0, 0, 0}};
  for (const Eigen::Vector3d& rpy : cases) {
    const Eigen::Vector3d got = RollPitchYaw(matrix(rpy));
    EXPECT_TRUE(got.isApprox(rpy, 1e-12) || (got - rpy).norm() < 1e-12)
        << rpy.transpose() << " -> " << got.transpose();
  }
  // Every rotation: the angles rebuild it, pitch within +-90 degrees, roll
  // and yaw within +-180; at +-90 degrees of pitch (gimbal lock) too.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-kPi, kPi);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Matrix3d R = matrix({angle(rng), angle(rng), angle(rng)});
    const Eigen::Vector3d got = RollPitchYaw(R);
    EXPECT_LT((matrix(got) - R).norm(), 1e-12) << i;
    EXPECT_LE(std::abs(got(1)), kPi / 2 + 1e-12);
  }
  for (const double pitch : {kPi / 2, -kPi / 2}) {
    const Eigen::Matrix3d R = matrix({0.3, pitch, -0.8});
    const Eigen::Vector3d got = RollPitchYaw(R);
    EXPECT_LT((matrix(got) - R).norm(), 1e-9) << got.transpose();
    EXPECT_EQ(got(0), 0.0);
  }
}

TEST(PanTilt, KinematicsFollowTheConventions) {
  const Eigen::Vector3d forward(0, 0, 1);
  const Eigen::Vector3d panned = BaseFromRobot(DegToRad(10), 0) * forward;
  EXPECT_GT(panned.x(), 0.17);
  EXPECT_NEAR(panned.y(), 0, 1e-15);
  const Eigen::Vector3d tilted = BaseFromRobot(0, DegToRad(10)) * forward;
  EXPECT_LT(tilted.y(), -0.17);
  EXPECT_NEAR(tilted.x(), 0, 1e-15);
  // Ry(pan) * Rx(tilt): the tilt axis is carried by the pan axis.
  const Rigid both = BaseFromRobot(0.3, 0.2);
  EXPECT_TRUE(both.R.isApprox(RotationY(0.3) * RotationX(0.2), 1e-15));
  EXPECT_TRUE(both.t.isZero());
}

}  // namespace
}  // namespace pthead::calib
