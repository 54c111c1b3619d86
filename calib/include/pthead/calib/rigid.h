// Rigid transforms (conventions.md); the pan-tilt kinematics are in kinematics.h.
//
// A Rigid named `<to>_from_<from>` maps a point's coordinates in frame
// <from> to frame <to>: p_to = R * p_from + t. Compose right to left:
// camera_from_world = camera_from_robot * robot_from_world.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace pthead::calib {

struct Rigid {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  static Rigid Identity() { return {}; }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return R * p + t; }
  Rigid operator*(const Rigid& o) const { return {R * o.R, R * o.t + t}; }
  [[nodiscard]] Rigid Inverse() const { return {R.transpose(), -(R.transpose() * t)}; }
};

// Right-handed elementary rotations (conventions.md), angles in radians.
Eigen::Matrix3d RotationX(double angle_rad);
Eigen::Matrix3d RotationY(double angle_rad);
Eigen::Matrix3d RotationZ(double angle_rad);

// Rotation vector (axis times angle, radians) to matrix and back.
Eigen::Matrix3d RotationFromVector(const Eigen::Vector3d& rotation_vector);
Eigen::Vector3d VectorFromRotation(const Eigen::Matrix3d& R);

// Angle of a rotation in radians, in [0, pi].
double RotationAngle(const Eigen::Matrix3d& R);

// Roll, pitch and yaw (radians) about fixed x, y and z, as URDF's rpy and
// ROS's tf write them: R = Rz(yaw) Ry(pitch) Rx(roll). Of the two angle
// sets every rotation has, the one with |pitch| <= pi/2 (the smaller
// angles: a pure yaw is a yaw, not a half turn about x and y with it); at
// pitch +-pi/2, where only yaw - roll (or yaw + roll) is defined, roll is 0.
Eigen::Vector3d RollPitchYaw(const Eigen::Matrix3d& R);

// The nearest rotation (Frobenius norm) to an almost-orthonormal matrix.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& M);

constexpr double kPi = 3.14159265358979323846;
constexpr double DegToRad(double deg) { return deg * kPi / 180.0; }
constexpr double RadToDeg(double rad) { return rad * 180.0 / kPi; }

}  // namespace pthead::calib
