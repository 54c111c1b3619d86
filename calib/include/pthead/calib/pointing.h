// Pointing a calibrated head: the pan and tilt angles at which the camera
// images a point at its principal point (u0, v0), with the calibration's
// intrinsics, camera_from_robot and kinematics (the camera is not at the
// axes' crossing, so this is solved, not assumed a pure rotation), and how
// far from where it is predicted the point may really be imaged.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "pthead/calib/kinematics.h"
#include "pthead/calib/solver.h"
#include "pthead/result.h"

namespace pthead::calib {

// What pointing needs of a calibration result.
struct PointingModel {
  Calibration calibration;
  Covariance covariance;  // empty: no predicted error
  // View 0's pose, which ties the world frame to the base: from its angles
  // by the kinematics where known, else as the solution used it.
  std::optional<PanTilt> view0;
  Rigid base_from_robot_0;
};
// The model of a solution (its calibration, covariance and view 0).
PointingModel PointingModelOf(const Solution& solution);

// What to point at: a pixel of the image seen from the head's current
// position, at `depth_m` along the optical axis (default: where its ray
// meets the chart's plane, world z = 0), or a point of the world frame.
struct Target {
  std::optional<Eigen::Vector2d> pixel;
  std::optional<double> depth_m;
  std::optional<Eigen::Vector3d> world;  // metres
};

// base_from_camera with the head at `angles`.
Rigid BaseFromCamera(const Calibration& calibration, const PanTilt& angles);

// base_from_world = base_from_robot_0 * robot_from_camera * camera_0_from_world,
// for `calibration` (the model's, or one perturbed from it).
Rigid BaseFromWorld(const PointingModel& model, const Calibration& calibration);

// The target in the base frame, with the head at `now`, by `calibration`.
// kInvalidArgument for a depth that is not positive, or a pixel whose ray
// does not meet the chart's plane in front of the camera.
Result<Eigen::Vector3d> TargetInBase(const PointingModel& model, const Calibration& calibration,
                                     const Target& target, const PanTilt& now);

// The angles at which `base_point` is imaged at (u0, v0): Newton's method on
// the two equations x/z = 0 and y/z = 0 of the point in the camera frame,
// from the angles that face it from the base's origin. kLimit when no
// angles image it in front of the camera (a point on the pan axis, or inside
// the camera's offset from it).
Result<PanTilt> AimAt(const Calibration& calibration, const Eigen::Vector3d& base_point);

// The calibration moved `fraction` of a sigma each way along each
// parameter of its covariance (in its order): the central differences of a
// prediction's Jacobian. The default thousandth is well inside where a
// pixel is linear. Empty without a covariance.
struct Moved {
  Calibration plus, minus;
  double step = 0;  // from minus to plus, in the parameter's units
};
std::vector<Moved> MovedAlongTheCovariance(const Calibration& calibration,
                                           const Covariance& covariance, double fraction = 1e-3);
std::vector<Moved> MovedAlongTheCovariance(const PointingModel& model);

// Where the target is imaged with the head at `at`, and the one-sigma error
// of that prediction from the calibration's covariance: the radial RMS,
// sqrt(trace(J C J^T)), J the pixel's Jacobian in the covariance's
// parameters by central differences (NaN without a covariance).
struct Prediction {
  Eigen::Vector2d pixel;
  double error_px = 0;
  // d pixel / d parameter, 2 x the covariance's size (none without one).
  Eigen::MatrixXd jacobian;
};
Result<Prediction> Predict(const PointingModel& model, const Target& target, const PanTilt& now,
                           const PanTilt& at);

}  // namespace pthead::calib
