// Checking a calibration without a chart (issue 38): the scene's features
// seen at a few poses right after a calibration (its reference) are seen
// again at the same poses later. Revisited from the same side, a stepper
// head comes back to the same angles, so a static scene's features come
// back to the same pixels unless the camera changed: turned on its mount
// (every feature moves as the pure rotation K dR K^-1 says, at every pose
// alike) or refocused (ku, kv and the principal point change).
//
// The model of a feature seen at `reference` and now at `now`, at pose i:
//   now = Project(K + dK, dR * E_i * Unproject(K, reference))
// where dK changes ku, kv, u0 and v0, dR = Exp([rx ry rz]) turns the camera
// about its own axes, and E_i = Exp(dpan_i a_i + dtilt_i c_i) is the pose's
// repeatability error (a_i and c_i the pan and tilt axes in the camera
// frame there), each angle with the prior N(0, repeat_sigma^2). Fitted by
// Gauss-Newton; matches beyond gate_sigmas of the fit are left out (a
// moving object), and the noise of a difference is estimated from the rest.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <vector>

#include "pthead/calib/kinematics.h"
#include "pthead/calib/solver.h"
#include "pthead/calib/verify.h"
#include "pthead/result.h"

namespace pthead::calib {

struct SceneCheckPose {
  PanTilt at;                              // the angles the steps say
  std::vector<Eigen::Vector2d> reference;  // a feature, where the reference saw it
  std::vector<Eigen::Vector2d> now;        // the same feature, where it is seen now
};

struct SceneCheckOptions {
  // The head's repeatability at a pose revisited from the same side, per
  // axis (radians): a quarter of the PTU's 0.0072 degree step.
  double repeat_sigma_rad = DegToRad(0.0018);
  double tolerance = kDefaultVerifyTolerance;
  double gate_sigmas = 4;  // matches farther from the fit are outliers
  int min_matches = 30;    // a pose's, and 3 times this in all
};

// The estimated change, each with its sigma: ku, kv, u0, v0 (px) and the
// camera's rotation about its own axes x, y, z (radians).
inline constexpr int kSceneChangeSize = 7;
using SceneChangeVector = Eigen::Matrix<double, kSceneChangeSize, 1>;

struct SceneCheck {
  std::vector<int> matches;  // per pose
  std::vector<int> inliers;  // per pose
  double sigma_px = 0;       // of a difference, per coordinate, from the fit
  double rms_px = 0;         // of the inliers' differences, radial, nothing changed
  // sqrt(r' S^-1 r / n) for the n coordinates r of the inliers'
  // differences with nothing changed, S their covariance (sigma_px and the
  // poses' repeatability): about 1 when nothing changed, as verify's.
  double factor = 0;
  // sqrt(d' C^-1 d / 7) for the estimated change d and its covariance C:
  // about 1 when nothing changed; what a small change shows in first.
  double change_factor = 0;
  SceneChangeVector change = SceneChangeVector::Zero();
  SceneChangeVector sigma = SceneChangeVector::Zero();
  double tolerance = 0;
  bool ok = false;  // factor and change_factor both within the tolerance
};

// Fits the change of `calibration` (its intrinsics, camera_from_robot and
// kinematics) from the poses' matches. kDegenerate naming the pose and the
// fix when a pose has fewer than min_matches matches (the scene or the
// camera changed much) or too few of them fit; kInvalidArgument for no
// poses or references and nows of different sizes.
Result<SceneCheck> CheckScene(const Calibration& calibration,
                              const std::vector<SceneCheckPose>& poses,
                              const SceneCheckOptions& options = {});

// As the protocol gives it (docs/protocol.md, verify {"target": "scene"}).
nlohmann::json ToJson(const SceneCheck& check);

}  // namespace pthead::calib
