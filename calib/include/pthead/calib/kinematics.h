// The pan-tilt kinematics of conventions.md: where the stage that carries the
// camera is, given the angles the unit reached.
//
//   ideal:  base_from_robot(pan, tilt) = Ry(pan) * Rx(tilt)
//   axes:   base_from_robot(pan, tilt) = Ry(pan) * T(d) * R(a, tilt) * T(-d)
//           a = Rz(axis_skew) * [1, 0, 0],  d = [0, 0, axis_offset]
//
// The `axes` model is a real head's: its tilt axis is not exactly
// perpendicular to the pan axis (skew) and passes at a distance from it
// (offset). Both are seen in the images, and the solver estimates them.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "pthead/calib/rigid.h"

namespace pthead::calib {

enum class KinematicsModel { kIdeal, kAxes };
std::string_view ToString(KinematicsModel model);
std::optional<KinematicsModel> ParseKinematicsModel(std::string_view name);
// The models' names as an error lists them: "ideal" or "axes", quoted.
std::string KinematicsModelNames();

struct Kinematics {
  KinematicsModel model = KinematicsModel::kIdeal;
  double axis_skew_rad = 0;  // the tilt axis turned about z, away from x (axes only)
  double axis_offset_m = 0;  // the tilt axis' distance from the pan axis, along z (axes only)
};

// The angles a pan-tilt unit reached (steps times its resolution).
struct PanTilt {
  double pan_rad = 0;
  double tilt_rad = 0;
};
// The distance between two poses in the (pan, tilt) plane, in degrees.
double DistanceDeg(const PanTilt& a, const PanTilt& b);

// Ideal kinematics: base_from_robot = Ry(pan) * Rx(tilt).
Rigid BaseFromRobot(double pan_rad, double tilt_rad);
// Either model (an ideal Kinematics ignores skew and offset).
Rigid BaseFromRobot(const PanTilt& angles, const Kinematics& kinematics);

}  // namespace pthead::calib
