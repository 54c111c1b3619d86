#include "pthead/calib/pointing.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace pthead::calib {

Rigid BaseFromCamera(const Calibration& c, const PanTilt& angles) {
  return BaseFromRobot(angles, c.kinematics) * c.camera_from_robot.Inverse();
}

PointingModel PointingModelOf(const Solution& s) {
  PointingModel m;
  m.calibration = s.calibration;
  if (s.has_stddev) m.covariance = s.stddev.covariance;
  if (!s.pan_tilt.empty()) m.view0 = s.pan_tilt[0];
  if (!s.base_from_robot.empty()) m.base_from_robot_0 = s.base_from_robot[0];
  return m;
}

Rigid BaseFromWorld(const PointingModel& m, const Calibration& c) {
  const Rigid base_from_robot_0 =
      m.view0 ? BaseFromRobot(*m.view0, c.kinematics) : m.base_from_robot_0;
  return base_from_robot_0 * c.camera_from_robot.Inverse() * c.camera_from_world;
}

Result<Eigen::Vector3d> TargetInBase(const PointingModel& m, const Calibration& c,
                                     const Target& target, const PanTilt& now) {
  if (target.world) return BaseFromWorld(m, c) * *target.world;
  if (!target.pixel) {
    return MakeError(ErrorCode::kInvalidArgument, "give a pixel or a world point to point at");
  }
  const Eigen::Vector2d n = Unproject(c.intrinsics, *target.pixel);
  const Eigen::Vector3d ray(n.x(), n.y(), 1.0);  // in the camera frame, z = 1
  const Rigid base_from_camera = BaseFromCamera(c, now);
  if (target.depth_m) {
    if (!(*target.depth_m > 0) || !std::isfinite(*target.depth_m)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "the depth must be a positive number of metres");
    }
    return base_from_camera * (ray * *target.depth_m);
  }
  // The chart's plane (world z = 0) in the camera frame: normal . x = d.
  const Rigid camera_from_world = base_from_camera.Inverse() * BaseFromWorld(m, c);
  const Eigen::Vector3d normal = camera_from_world.R.col(2);
  const double along = normal.dot(ray);
  const double depth = along == 0 ? -1 : normal.dot(camera_from_world.t) / along;
  if (!(depth > 0) || !std::isfinite(depth)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "this pixel's ray does not meet the chart's plane in front of the camera; "
                     "give its depth_m");
  }
  return base_from_camera * (ray * depth);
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

std::vector<Moved> MovedAlongTheCovariance(const Calibration& c, const Covariance& cov,
                                           double fraction) {
  const auto n = static_cast<Eigen::Index>(cov.parameters.size());
  std::vector<Moved> out;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double h = fraction * std::max(std::sqrt(cov.matrix(i, i)), 1e-12);
    Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
    d(i) = h;
    out.push_back({Perturbed(c, cov.parameters, d), Perturbed(c, cov.parameters, -d), 2 * h});
  }
  return out;
}

std::vector<Moved> MovedAlongTheCovariance(const PointingModel& m) {
  return MovedAlongTheCovariance(m.calibration, m.covariance);
}

Result<Prediction> Predict(const PointingModel& m, const Target& target, const PanTilt& now,
                           const PanTilt& at) {
  auto pixel_of = [&](const Calibration& c) -> Result<Eigen::Vector2d> {
    auto p = TargetInBase(m, c, target, now);
    if (!p) return p.error();
    return Project(c.intrinsics, BaseFromCamera(c, at).Inverse() * *p);
  };
  auto pixel = pixel_of(m.calibration);
  if (!pixel) return pixel.error();
  Prediction out{*pixel, std::nan(""), {}};
  if (m.covariance.empty()) return out;
  const std::vector<Moved> moved = MovedAlongTheCovariance(m);
  const auto n = static_cast<Eigen::Index>(moved.size());
  Eigen::MatrixXd J(2, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Moved& d = moved[static_cast<size_t>(i)];
    auto plus = pixel_of(d.plus);
    auto minus = pixel_of(d.minus);
    if (!plus || !minus) return out;  // at the edge of the chart's plane: no error to give
    J.col(i) = (*plus - *minus) / d.step;
  }
  const Eigen::MatrixXd& C = m.covariance.matrix;
  out.error_px = std::sqrt(std::max((J * C * J.transpose()).trace(), 0.0));
  out.jacobian = std::move(J);
  return out;
}

}  // namespace pthead::calib
