#include "pthead/calib/kinematics.h"

#include <Eigen/Geometry>
#include <cmath>

#include "pthead/names.h"

namespace pthead::calib {

namespace {
constexpr Named<KinematicsModel> kKinematicsModels[] = {{KinematicsModel::kIdeal, "ideal"},
                                                        {KinematicsModel::kAxes, "axes"}};
}  // namespace

std::string_view ToString(KinematicsModel model) { return NameOf(kKinematicsModels, model); }

std::optional<KinematicsModel> ParseKinematicsModel(std::string_view name) {
  return ValueNamed(kKinematicsModels, name);
}

std::string KinematicsModelNames() { return NamesOf(kKinematicsModels, NameList::kQuotedOr); }

double DistanceDeg(const PanTilt& a, const PanTilt& b) {
  return RadToDeg(std::hypot(a.pan_rad - b.pan_rad, a.tilt_rad - b.tilt_rad));
}

Rigid BaseFromRobot(double pan_rad, double tilt_rad) {
  return {RotationY(pan_rad) * RotationX(tilt_rad), Eigen::Vector3d::Zero()};
}

Rigid BaseFromRobot(const PanTilt& angles, const Kinematics& k) {
  if (k.model == KinematicsModel::kIdeal) return BaseFromRobot(angles.pan_rad, angles.tilt_rad);
  const Eigen::Vector3d axis = RotationZ(k.axis_skew_rad) * Eigen::Vector3d::UnitX();
  const Rigid pan{RotationY(angles.pan_rad), Eigen::Vector3d::Zero()};
  const Rigid through{Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, k.axis_offset_m)};
  const Rigid tilt{Eigen::AngleAxisd(angles.tilt_rad, axis).toRotationMatrix(),
                   Eigen::Vector3d::Zero()};
  return pan * through * tilt * through.Inverse();
}

}  // namespace pthead::calib
