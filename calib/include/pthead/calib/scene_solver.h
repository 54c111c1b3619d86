// Calibration without a chart (issue 38, in progress): the intrinsics and
// the camera's mounting from the head's own rotations over a static scene.
//
// Unknowns: ku, kv, u0, v0 (the pinhole model; distortion held at the
// start's), camera_from_robot's rotation, the direction of the camera's
// offset from the axes (its length is held: images cannot tell it, since
// the scene and the offset scale together), a correction of each view's
// pan and tilt with a prior of the encoder's sigma, and each scene point as
// a bearing and an inverse depth in the first view that sees it:
//
//   X_anchor = (x, y, 1) / rho,                       camera frame of view a
//   X_k = camera_from_robot * robot_from_base(k) * base_from_robot(a)
//         * robot_from_camera * X_anchor
//
// with base_from_robot of the ideal or the `axes` kinematics (kinematics.h:
// the tilt axis' skew and offset estimated too)
//
// so that points at any depth, infinity included (rho = 0), are modelled
// without assuming the camera turns about its own centre. The cost is the
// sum of the Huber-weighted pixel residuals of every observation, plus the
// angle priors; Ceres' Schur complement eliminates the points, and the
// sigmas are taken from the same complement, each track's residuals one
// sample of the noise (scene_solver.cc's CameraCovariance).
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/calib/solver.h"
#include "pthead/result.h"

namespace pthead::calib {

struct SceneObservation {
  int view = 0;
  Eigen::Vector2d pixel;
};

struct SceneProblem {
  ImageSize image_size;
  std::vector<PanTilt> angles;  // each view's, as its steps say
  // Each scene point's observations, by view (its first is its anchor).
  std::vector<std::vector<SceneObservation>> tracks;
};

struct SceneSolveOptions {
  Intrinsics start;         // the nominal or current intrinsics
  Rigid camera_from_robot;  // the start: its rotation, and its offset's direction
  double offset_m = 0.058;  // the offset's length, held
  // `ideal`, or `axes`: the tilt axis' skew and offset estimated too, from
  // these values.
  Kinematics kinematics;
  double encoder_sigma_rad = DegToRad(0.0072);  // one step
  double huber_px = 1.0;                        // the robust loss' scale
  // A feature position's sigma a coordinate, weighing the angle priors
  // against the pixels; the solve measures it and solves again when its
  // residuals say otherwise (SceneSolution::feature_sigma_px).
  double feature_sigma_px = 0.2;
  double start_depth_m = 3;  // every point's start
  // After the solve, the tracks whose whitened residuals exceed what a
  // static point's would with probability 1e-4 are dropped and the rest
  // solved again, up to this many times (0: none dropped).
  int misfit_rounds = 3;
  int max_iterations = 200;
  // The stopping rule: three iterations in a row that move ku, kv, u0 and
  // v0 by at most settled_px and the mounting by at most settled_rad.
  double settled_px = 1e-3;
  double settled_rad = 1e-7;
};

struct SceneSolution {
  Intrinsics intrinsics;
  Rigid camera_from_robot;
  std::vector<PanTilt> corrections;  // each view's, added to its angles
  Kinematics kinematics;             // the start's model, its skew and offset estimated for axes
  double rms_px = 0;                 // of the observations within 3 huber_px
  // The feature sigma the angle priors were weighed with: the inliers'
  // noise a coordinate, the unknowns they fit counted.
  double feature_sigma_px = 0;
  // One-sigma uncertainties, the points marginalised (the Schur complement
  // of the robustly weighted Jacobian), from the residuals each track
  // shows (a sandwich covariance, so errors a track's observations share
  // are counted) and the angle priors: ku, kv, u0, v0 (px), and
  // camera_from_robot's rotation vector (degrees).
  std::array<double, 4> sigma_intrinsics{};
  Eigen::Vector3d sigma_rotation_deg = Eigen::Vector3d::Zero();
  // Their covariance, in the chart solver's coordinates (solver.h's
  // Covariance): ku kv u0 v0, camera_from_robot.rx .ry .rz (R = R_estimate
  // * Exp(r)) and .tx .ty .tz (the offset's direction, its length held);
  // then, for the axes kinematics, axis_skew (rad) and axis_offset (m).
  Covariance covariance;
  int observations = 0, points = 0, iterations = 0;  // those of the tracks kept
  // Dropped: the tracks whose points misfit as a whole (moved?), and their
  // observations.
  int misfit_tracks = 0, misfit_observations = 0;
  int inliers = 0;  // observations within 3 huber_px
  double solve_time_s = 0;
  std::string termination;
};

// kInvalidArgument for a track that names a view out of range, or fewer
// than 3 views; kDegenerate for fewer than 20 points seen twice.
Result<SceneSolution> SolveScene(const SceneProblem& problem, const SceneSolveOptions& options);

}  // namespace pthead::calib
