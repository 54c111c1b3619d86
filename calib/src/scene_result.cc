#include "pthead/calib/scene_result.h"

#include <cmath>

#include "pthead/calib/kinematics.h"

namespace pthead::calib {

Solution SolutionOfScene(const SceneCalibration& scene, const std::vector<PanTilt>& angles) {
  const SceneSolution& s = scene.solution;
  Solution out;
  out.method = Method::kLm;
  out.calibration.intrinsics = s.intrinsics;
  out.calibration.camera_from_robot = s.camera_from_robot;
  out.calibration.kinematics = s.kinematics;
  out.initial = out.calibration;
  for (size_t k = 0; k < angles.size(); ++k) {
    PanTilt a = angles[k];
    if (k < s.corrections.size()) {
      a.pan_rad += s.corrections[k].pan_rad;
      a.tilt_rad += s.corrections[k].tilt_rad;
    }
    out.pan_tilt.emplace_back(a);
    out.base_from_robot.push_back(BaseFromRobot(a, s.kinematics));
  }
  out.stddev.covariance = s.covariance;
  const Eigen::MatrixXd& c = s.covariance.matrix;
  if (c.rows() >= 10) {
    for (int i = 0; i < 4; ++i) out.stddev.intrinsics[static_cast<size_t>(i)] = std::sqrt(c(i, i));
    for (int i = 0; i < 3; ++i) {
      out.stddev.camera_from_robot_rotation_deg(i) = RadToDeg(std::sqrt(c(4 + i, 4 + i)));
      out.stddev.camera_from_robot_translation_m(i) = std::sqrt(c(7 + i, 7 + i));
    }
    if (c.rows() == 12) {
      out.stddev.axis_skew_deg = RadToDeg(std::sqrt(c(10, 10)));
      out.stddev.axis_offset_m = std::sqrt(c(11, 11));
    }
    out.has_stddev = true;
  }
  out.report.termination = s.termination;
  out.report.iterations = s.iterations;
  out.report.solve_time_s = s.solve_time_s;
  out.report.rms_px = s.rms_px;
  out.report.image_sigma_px = s.rms_px / std::sqrt(2.0);
  return out;
}

nlohmann::json ToJson(const SceneCalibration& s) {
  return {{"views", s.views},
          {"tracks", s.tracks},
          {"points", s.solution.points},
          {"observations", s.solution.observations},
          {"misfit_tracks", s.solution.misfit_tracks},
          {"features_per_view", s.features_per_view},
          {"fewest_features", s.fewest_features},
          {"inlier_share", s.inlier_share},
          {"distinct_share", s.distinct_share},
          {"offset_m", s.offset_m},
          {"offset_from", s.offset_from}};
}

std::vector<PanTilt> SceneAngles(const Session& session) {
  std::vector<PanTilt> out;
  for (const SessionView& v : session.views)
    out.push_back(PanTiltOf(session, v).value_or(PanTilt{}));
  return out;
}

}  // namespace pthead::calib
