// Closed-form estimates: the paper's section 4 and what a planar chart needs.
//
// Yang and Illingworth, "Calibrating a Robot Camera", BMVC 1994:
//  - equation (9): per view, the intrinsics and camera_from_world from n >= 7
//    non-coplanar points (eleven unknowns over t3, recovered through R's
//    orthogonality);
//  - equations (10), (11): the hand-eye transform camera_from_robot from two
//    motions (AX = XB), by axis differences and the two atan terms.
// For planar charts, where equation (9) is singular, a homography per view
// with the focal length fixed by the known robot rotations; for more than two
// motions, the least-squares rotation of Park and Martin (1994), and for two
// that too where it reprojects better than equation (10), which is singular
// for a camera mounted square to the robot (EstimateInitial).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/result.h"

namespace pthead::calib {

struct ViewEstimate {
  Intrinsics intrinsics;
  Rigid camera_from_world;
};

// Equation (9): the linear estimate from one view of n >= 7 non-coplanar
// points: u (a1 x + a2 y + a3 z + 1) = a4 x + a5 y + a6 z + a7, and the v row
// likewise with a8..a11, then |t3| = (a1^2 + a2^2 + a3^2)^(-1/2), r3 = a t3,
// u0 = t3 (a4 r31 + a5 r32 + a6 r33), ku, r1, t1 (and v0, kv, r2, t2).
Result<ViewEstimate> EstimateViewLinear(const std::vector<Eigen::Vector3d>& world,
                                        const std::vector<Eigen::Vector2d>& image);

// Homography image_from_plane of a planar chart, plane coordinates (x, y).
Result<Eigen::Matrix3d> EstimateHomography(const std::vector<Eigen::Vector2d>& plane,
                                           const std::vector<Eigen::Vector2d>& image);

// camera_from_plane from a homography and the camera matrix K (Zhang 2000,
// section 3.1), with the chart in front of the camera.
Rigid PoseFromHomography(const Eigen::Matrix3d& image_from_plane, const Eigen::Matrix3d& K);

// The focal length (ku = kv) at which the camera rotations recovered from the
// homographies turn by the angles the robot turned. Conjugation preserves a
// rotation's angle (R_c = R_gc R_g R_gc^T, equation 10), so this needs no
// hand-eye estimate, and it stays well-posed for a fronto-parallel chart and
// 5 degree motions, where Zhang's constraints are nearly singular.
Result<double> EstimateFocalFromRotations(const std::vector<Eigen::Matrix3d>& image_from_plane,
                                          const std::vector<Eigen::Matrix3d>& base_from_robot_R,
                                          const Eigen::Vector2d& principal_point);

// One motion between two views: the camera's and the robot's displacement.
struct Motion {
  Rigid camera_b_from_camera_a;  // paper: H_c1c2
  Rigid robot_b_from_robot_a;    // paper: H_g1g2
};

// Equations (10) and (11) for exactly two motions.
Result<Rigid> HandEyePaper(const std::vector<Motion>& motions);

// Least squares for two or more motions: rotation by Park and Martin (the
// rotation best mapping the robot's rotation vectors onto the camera's),
// translation from equation (11) stacked over all motions.
Result<Rigid> HandEyeLeastSquares(const std::vector<Motion>& motions);

// The initial estimate of the whole calibration (paper section 4): the
// intrinsics (mean of per-view equation (9) estimates, or the planar
// estimate), camera_from_world of view 0, and camera_from_robot (from two
// motions, equations (10) and (11) or Park and Martin's rotation, whichever
// reprojects all views better; from more, Park and Martin's).
struct InitialEstimate {
  Intrinsics intrinsics;
  Rigid camera_from_robot;
  Rigid camera_from_world;  // view 0
  std::vector<Rigid> per_view_camera_from_world;
  std::vector<std::string> warnings;
};
Result<InitialEstimate> EstimateInitial(const Problem& problem);

}  // namespace pthead::calib
