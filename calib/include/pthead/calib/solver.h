// The calibration solver: the initial estimate of closed_form.h refined
// jointly over every view (paper section 5 and equation 8).
//
// Unknowns (paper equation 4): the intrinsics of the chosen CameraModel,
// camera_from_robot (H_gc) and camera_from_world of view 0 (H_wc1), each
// rigid transform as a rotation vector and a translation, and with the
// `axes` kinematics the tilt axis' skew and offset. View k is seen as
//
//   camera_k_from_world = camera_from_robot * robot_k_from_base
//                         * base_from_robot_0 * robot_from_camera
//                         * camera_0_from_world                  (eqs. 5-7)
//
// and the cost is the sum of squared pixel distances between measured and
// projected chart points (equation 8, with the intrinsics the paper omits).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/result.h"

namespace pthead::calib {

enum class Method {
  kLm,          // Levenberg-Marquardt (Ceres): the default
  kEa,          // the paper's evolutionary algorithm (section 5)
  kClosedForm,  // the initial estimate alone (section 4)
};
std::string_view ToString(Method method);
std::optional<Method> ParseMethod(std::string_view name);
// "lm", "ea" or "closed-form", for messages.
std::string MethodNames();

// The paper's evolutionary algorithm. Mutation (equation 12) is
//   p'(j) = p(j) + s(j) * N(0, lambda * f(p) / m)
// with f / m the mean squared residual (px^2) and s(j) = (sum_i J_ij^2)^-1/2
// at the initial estimate: the change of parameter j alone that moves the
// sum of squared residuals by one px^2. As printed, N(0, lambda f) mixes
// pixels with focal lengths and radians (see the paper's errata).
struct EaOptions {
  int population = 5;           // N, as the paper
  double lambda = 0.6;          // the paper's perturbation scale
  int stall_generations = 200;  // stop when the best cost has not improved for this long
  int max_generations = 20000;
  std::uint64_t seed = 1;
};

// Prior on general robot poses (View::pose_exact false): each view's pose is
// corrected by a small rigid motion with these one-sigma sizes.
struct PosePrior {
  double rotation_deg = 0.1;
  double translation_m = 0.002;
};

struct SolveOptions {
  Method method = Method::kLm;
  CameraModel model = CameraModel::kPinhole;
  // The pan-tilt kinematics (kinematics.h). `axes` needs every view's
  // pan-tilt angles. With `ideal` and pan-tilt views, check_pose_fit also
  // fits `axes` and warns when the axes are measurably not ideal.
  KinematicsModel kinematics = KinematicsModel::kIdeal;
  int max_iterations = 500;  // LM
  EaOptions ea;
  PosePrior pose_prior;
  bool compute_stddev = true;
  // With exact (pan-tilt) poses, a second fit with each view's pose free,
  // to warn when the poses disagree with the images (docs/calibration.md).
  // It costs a fit (two for ea and closed-form), and with it each view of a
  // joint RMS above 0.5 px is fitted alone for the same warning.
  bool check_pose_fit = true;
  // The measurement noise (px, one sigma on u and v) when it is known; 0
  // estimates it from the residuals. With it the sigmas at the ground truth
  // are the Cramer-Rao bound.
  double image_sigma_px = 0;

  // kInvalidArgument with a sentence when an option is out of range.
  [[nodiscard]] Status Validate() const;
};

struct Calibration {
  Intrinsics intrinsics;
  Rigid camera_from_robot;
  Rigid camera_from_world;  // of view 0
  Kinematics kinematics;    // the model, and its skew and offset for `axes`
};

// The covariance of the estimated parameters in the coordinates of their
// sigmas, named (px for the intrinsics, radians and metres for the rest):
//   ku kv u0 v0 skew k1 k2 p1 p2 k3  the intrinsics the model estimates
//   camera_from_robot.rx .ry .rz     small rotations about the robot axes:
//                                    R = R_estimate * Exp([rx ry rz])
//   camera_from_robot.tx .ty .tz     added to the translation
//   camera_from_world.rx ... .tz     the same, about the world axes
//   axis_skew axis_offset            the `axes` kinematics (rad, m)
// The corrections of general robot poses are left out (marginalised).
struct Covariance {
  std::vector<std::string> parameters;
  Eigen::MatrixXd matrix;  // parameters.size() square
  [[nodiscard]] bool empty() const { return parameters.empty(); }
};
// Every name a Covariance may use, in its order.
const std::vector<std::string>& CovarianceParameterNames();
// `c` moved by `delta` in the coordinates of `parameters` (as Covariance).
Calibration Perturbed(const Calibration& c, const std::vector<std::string>& parameters,
                      const Eigen::VectorXd& delta);

// One-sigma uncertainties, from the Jacobian and the residuals. Rotations
// are small angles about the axes of the transform's source frame (the
// robot frame for camera_from_robot, the world frame for camera_from_world).
struct Uncertainty {
  std::array<double, kNumIntrinsics> intrinsics{};  // zero where not estimated
  Eigen::Vector3d camera_from_robot_rotation_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d camera_from_robot_translation_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d camera_from_world_rotation_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d camera_from_world_translation_m = Eigen::Vector3d::Zero();
  double axis_skew_deg = 0;  // `axes` kinematics only
  double axis_offset_m = 0;
  Covariance covariance;  // the whole covariance the sigmas come from
};

struct SolveReport {
  std::string termination;  // the refinement's own words
  int iterations = 0;       // LM iterations or EA generations
  int cost_evaluations = 0;
  double initial_rms_px = 0;
  double rms_px = 0;
  std::vector<double> per_view_rms_px;
  // The image noise (px, one sigma on u and v) the sigmas assume: the
  // option's image_sigma_px when given, else estimated from the residuals,
  // sqrt(sum of squares / degrees of freedom).
  double image_sigma_px = 0;
  double solve_time_s = 0;
  std::vector<std::string> warnings;
  // The model does not fit the views (the misfit warnings say how): its
  // sigmas understate the errors.
  bool misfit = false;
};

struct Solution {
  Method method = Method::kLm;
  CameraModel model = CameraModel::kPinhole;
  Calibration calibration;
  Calibration initial;
  Uncertainty stddev;
  bool has_stddev = false;
  // The robot poses the solution used: as given for exact poses, corrected
  // within their prior for general ones.
  std::vector<Rigid> base_from_robot;
  std::vector<std::optional<PanTilt>> pan_tilt;  // each view's angles, where known
  SolveReport report;
};

// Solves a calibration problem: initial estimate, then the chosen refinement.
Result<Solution> Solve(const Problem& problem, const SolveOptions& options);

// Refines from a given start (used by Solve, and by tests that start at the
// ground truth).
Result<Solution> Refine(const Problem& problem, const Calibration& start,
                        const SolveOptions& options);

// The solver's covariance at `at` rather than at a solution: what Solve
// would report for `problem`'s views (exact pan-tilt poses) if the images
// had noise `image_sigma_px` and the optimum were `at` (planning.h).
Result<Uncertainty> UncertaintyAt(const Problem& problem, const Calibration& at,
                                  const SolveOptions& options, double image_sigma_px);

// Each view's Fisher information about the core parameters at `at`, for 1
// px of noise: J_k^T J_k of the rows of view k's points, in the solver's
// own coordinates (rotation vectors) and in the order of the Covariance's
// `parameters`, which `names` holds. Views' information adds: the
// information of a set of views is the sum of theirs.
struct ViewInformation {
  std::vector<std::string> names;
  std::vector<Eigen::MatrixXd> per_view;
};
Result<ViewInformation> InformationAt(const Problem& problem, const Calibration& at,
                                      const SolveOptions& options);

// Projections of every view's chart points through a calibration, and the
// per-view camera_from_world it implies (equations 5 to 7), with the
// calibration's kinematics.
Rigid RobotKFromRobot0(const Calibration& calibration, const Problem& problem, size_t view);
Rigid CameraFromWorld(const Calibration& calibration, const Problem& problem, size_t view);
std::vector<double> PerViewRms(const Calibration& calibration, const Problem& problem);
double Rms(const Calibration& calibration, const Problem& problem);

}  // namespace pthead::calib
