// Pointing a calibrated head: the pan and tilt angles at which the camera
// images a point at its principal point (u0, v0), with the calibration's
// intrinsics, camera_from_robot and kinematics (the camera is not at the
// axes' crossing, so this is solved, not assumed a pure rotation).
#pragma once

#include <Eigen/Core>

#include "pthead/calib/kinematics.h"
#include "pthead/calib/solver.h"
#include "pthead/result.h"

namespace pthead::calib {

// base_from_camera with the head at `angles`.
Rigid BaseFromCamera(const Calibration& calibration, const PanTilt& angles);

// The point seen at `pixel` with the head at `angles`, `depth_m` in front of
// the camera (along its optical axis), in the base frame. kInvalidArgument
// for a depth that is not positive.
Result<Eigen::Vector3d> BasePointFromPixel(const Calibration& calibration, const PanTilt& angles,
                                           const Eigen::Vector2d& pixel, double depth_m);

// A point of the calibration's world frame in the base frame:
// base_from_world = base_from_robot_0 * robot_from_camera * camera_0_from_world,
// with view 0's pose as the solution used it (Solution::base_from_robot[0]).
Eigen::Vector3d BasePointFromWorld(const Calibration& calibration, const Rigid& base_from_robot_0,
                                   const Eigen::Vector3d& world);

// The angles at which `base_point` is imaged at (u0, v0): Newton's method on
// the two equations x/z = 0 and y/z = 0 of the point in the camera frame,
// from the angles that face it from the base's origin. kLimit when no
// angles image it in front of the camera (a point on the pan axis, or inside
// the camera's offset from it).
Result<PanTilt> AimAt(const Calibration& calibration, const Eigen::Vector3d& base_point);

}  // namespace pthead::calib
