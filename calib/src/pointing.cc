#include "pthead/calib/pointing.h"

#include <Eigen/Dense>
#include <cmath>

namespace pthead::calib {

Rigid BaseFromCamera(const Calibration& c, const PanTilt& angles) {
  return BaseFromRobot(angles, c.kinematics) * c.camera_from_robot.Inverse();
}

Result<Eigen::Vector3d> BasePointFromPixel(const Calibration& c, const PanTilt& angles,
                                           const Eigen::Vector2d& pixel, double depth_m) {
  if (!(depth_m > 0) || !std::isfinite(depth_m)) {
    return MakeError(ErrorCode::kInvalidArgument, "the depth must be a positive number of metres");
  }
  const Eigen::Vector2d n = Unproject(c.intrinsics, pixel);
  return BaseFromCamera(c, angles) * Eigen::Vector3d(n.x() * depth_m, n.y() * depth_m, depth_m);
}

Eigen::Vector3d BasePointFromWorld(const Calibration& c, const Rigid& base_from_robot_0,
                                   const Eigen::Vector3d& world) {
  return base_from_robot_0 * c.camera_from_robot.Inverse() * c.camera_from_world * world;
}

namespace {

// x/z and y/z of the point in the camera frame, and z.
Eigen::Vector3d OffAxis(const Calibration& c, const Eigen::Vector3d& base_point,
                        const Eigen::Vector2d& angles) {
  const Eigen::Vector3d p = BaseFromCamera(c, {angles.x(), angles.y()}).Inverse() * base_point;
  return {p.x() / p.z(), p.y() / p.z(), p.z()};
}

}  // namespace

Result<PanTilt> AimAt(const Calibration& c, const Eigen::Vector3d& base_point) {
  auto unreachable = [] {
    return MakeError(ErrorCode::kLimit,
                     "no pan and tilt image this point at the principal point: it is on the pan "
                     "axis, or nearer the axes than the camera");
  };
  // From the base's origin: positive pan turns towards +x, positive tilt
  // towards -y (conventions.md).
  Eigen::Vector2d a(std::atan2(base_point.x(), base_point.z()),
                    std::atan2(-base_point.y(), std::hypot(base_point.x(), base_point.z())));
  if (!a.allFinite()) return unreachable();
  constexpr double kH = 1e-7;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const Eigen::Vector3d f = OffAxis(c, base_point, a);
    if (!(f.z() > 0)) return unreachable();
    if (f.head<2>().norm() < 1e-13) return PanTilt{a.x(), a.y()};
    Eigen::Matrix2d J;
    for (int i = 0; i < 2; ++i) {
      Eigen::Vector2d step = Eigen::Vector2d::Zero();
      step(i) = kH;
      J.col(i) = (OffAxis(c, base_point, a + step) - OffAxis(c, base_point, a - step)).head<2>() /
                 (2 * kH);
    }
    if (std::abs(J.determinant()) < 1e-12) return unreachable();
    Eigen::Vector2d delta = J.inverse() * -f.head<2>();
    if (delta.norm() > 0.5) delta *= 0.5 / delta.norm();  // at most about 30 degrees a step
    a += delta;
  }
  return unreachable();
}

}  // namespace pthead::calib
