#include "pthead/calib/solver.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <random>
#include <thread>

#include "pthead/calib/closed_form.h"
#include "pthead/names.h"
#include "residuals.h"

namespace pthead::calib {
namespace {

using internal::PosePriorResidual;
using internal::View0Residual;
using internal::ViewKAxesResidual;
using internal::ViewKResidual;
using internal::ViewPoints;

using internal::kIntrinsicsBlock;
using internal::kKinematicsBlock;
using internal::kPinholeBlock;
using internal::kPixelResidual;
using internal::kPosePriorResidual;
using internal::kRigidBlock;

using RigidBlock = std::array<double, kRigidBlock>;  // rotation vector, translation

RigidBlock ToBlock(const Rigid& T) {
  const Eigen::Vector3d r = VectorFromRotation(T.R);
  return {r.x(), r.y(), r.z(), T.t.x(), T.t.y(), T.t.z()};
}
static_assert(kRigidBlock == 6, "ToBlock and FromBlock write and read three plus three members");

// The core parameters after the free intrinsics, in this order in the
// Jacobian's columns (FreeBlocks), the covariance and
// CovarianceParameterNames alike.
constexpr int kCameraFromRobotAt = 0;
constexpr int kCameraFromWorldAt = kCameraFromRobotAt + kRigidBlock;
constexpr int kKinematicsAt = kCameraFromWorldAt + kRigidBlock;  // `axes` only
constexpr int kCoreAfterIntrinsics = kKinematicsAt + kKinematicsBlock;

// Each LM step solves the normal equations (J^T J + lambda D) dx = -J^T r
// by a dense Cholesky factorisation. The problems are small and dense (at
// most 24 parameters, 6 more for each general pose: still far below
// where sparse solvers pay), and Ceres scales J's columns to unit norm
// (jacobi_scaling), so squaring J's condition number, which is what QR
// avoids, loses nothing the stopping tolerances can see: the tests check
// that LM lands where it lands from the ground truth, to 1e-6.
constexpr ceres::LinearSolverType kLinearSolver = ceres::DENSE_NORMAL_CHOLESKY;

Rigid FromBlock(const double* b) {
  return {RotationFromVector(Eigen::Vector3d(b[0], b[1], b[2])), Eigen::Vector3d(b[3], b[4], b[5])};
}

ViewPoints PointsOf(const View& v, double inv_sigma,
                    const std::array<double, kNumIntrinsics>& intrinsics) {
  return {v.world, v.image, inv_sigma, intrinsics};
}

// The size of the intrinsics block of a model's residuals: a pinhole's
// residuals take ku, kv, u0 and v0 alone (residuals.h's kPinholeBlock).
int IntrinsicsBlockSize(CameraModel model) {
  return model == CameraModel::kPinhole ? kPinholeBlock : kIntrinsicsBlock;
}

// A view's points through camera_from_world alone, in pixels, over an
// intrinsics block of `block` members (kPinholeBlock or kIntrinsicsBlock),
// the others held at `intrinsics`.
ceres::CostFunction* View0Cost(const View& v, int block,
                               const std::array<double, kNumIntrinsics>& intrinsics) {
  ViewPoints points = PointsOf(v, 1.0, intrinsics);
  const int n = points.num_residuals();
  if (block == kPinholeBlock) {
    return new ceres::AutoDiffCostFunction<View0Residual<kPinholeBlock>, ceres::DYNAMIC,
                                           kPinholeBlock, kRigidBlock>(
        new View0Residual<kPinholeBlock>{std::move(points)}, n);
  }
  return new ceres::AutoDiffCostFunction<View0Residual<>, ceres::DYNAMIC, kIntrinsicsBlock,
                                         kRigidBlock>(new View0Residual<>{std::move(points)}, n);
}

// The Ceres problem of one calibration, over parameter blocks it owns.
class CalibrationProblem {
 public:
  CalibrationProblem(const Problem& problem, const SolveOptions& options, const Calibration& start,
                     double sigma_px)
      : corrections_(problem.views.size(), RigidBlock{}),
        axes_(options.kinematics == KinematicsModel::kAxes) {
    intrinsics_ = start.intrinsics.ToArray();
    camera_from_robot_ = ToBlock(start.camera_from_robot);
    camera0_from_world_ = ToBlock(start.camera_from_world);
    if (axes_ && start.kinematics.model == KinematicsModel::kAxes) {
      kinematics_ = {start.kinematics.axis_skew_rad, start.kinematics.axis_offset_m};
    }

    const std::vector<int> free = FreeIntrinsics(options.model);
    std::vector<int> constant;
    for (int i = 0; i < kNumIntrinsics; ++i) {
      if (std::find(free.begin(), free.end(), i) == free.end()) {
        constant.push_back(i);
        intrinsics_[static_cast<size_t>(i)] = 0.0;  // not estimated: zero
      }
    }
    free_intrinsics_ = free;
    model_ = options.model;
    if (IntrinsicsBlockSize(model_) == kPinholeBlock) {
      problem_.AddParameterBlock(intrinsics_.data(), kPinholeBlock);
    } else {
      problem_.AddParameterBlock(intrinsics_.data(), kNumIntrinsics,
                                 new ceres::SubsetManifold(kNumIntrinsics, constant));
    }
    problem_.AddParameterBlock(camera_from_robot_.data(), kRigidBlock);
    problem_.AddParameterBlock(camera0_from_world_.data(), kRigidBlock);
    if (axes_) problem_.AddParameterBlock(kinematics_.data(), kKinematicsBlock);
    for (size_t k = 0; k < problem.views.size(); ++k) {
      problem_.AddParameterBlock(corrections_[k].data(), kRigidBlock);
      if (problem.views[k].pose_exact) {
        problem_.SetParameterBlockConstant(corrections_[k].data());
      } else {
        inexact_.push_back(k);
        problem_.AddResidualBlock(
            new ceres::AutoDiffCostFunction<PosePriorResidual, kPosePriorResidual, kRigidBlock>(
                new PosePriorResidual{1.0 / DegToRad(options.pose_prior.rotation_deg),
                                      1.0 / options.pose_prior.translation_m}),
            nullptr, corrections_[k].data());
      }
    }

    if (IntrinsicsBlockSize(model_) == kPinholeBlock) {
      AddViews<kPinholeBlock>(problem, 1.0 / sigma_px);
    } else {
      AddViews<kIntrinsicsBlock>(problem, 1.0 / sigma_px);
    }
  }

  ceres::Problem& problem() { return problem_; }
  [[nodiscard]] size_t num_points() const { return num_points_; }
  [[nodiscard]] const std::vector<size_t>& inexact_views() const { return inexact_; }
  [[nodiscard]] int num_free_core() const {
    return static_cast<int>(free_intrinsics_.size()) +
           (axes_ ? kCoreAfterIntrinsics : kKinematicsAt);
  }

  [[nodiscard]] Calibration Current() const {
    Calibration c{Intrinsics::FromArray(intrinsics_.data()),
                  FromBlock(camera_from_robot_.data()),
                  FromBlock(camera0_from_world_.data()),
                  {}};
    if (axes_) c.kinematics = {KinematicsModel::kAxes, kinematics_[0], kinematics_[1]};
    return c;
  }

  // The free parameters as one vector (for the EA): free intrinsics,
  // camera_from_robot, camera_0_from_world, the kinematics' skew and offset
  // (axes), corrections of inexact views.
  [[nodiscard]] Eigen::VectorXd FreeVector() const {
    std::vector<double> x;
    for (int i : free_intrinsics_) x.push_back(intrinsics_[static_cast<size_t>(i)]);
    x.insert(x.end(), camera_from_robot_.begin(), camera_from_robot_.end());
    x.insert(x.end(), camera0_from_world_.begin(), camera0_from_world_.end());
    if (axes_) x.insert(x.end(), kinematics_.begin(), kinematics_.end());
    for (size_t k : inexact_) x.insert(x.end(), corrections_[k].begin(), corrections_[k].end());
    return Eigen::Map<Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
  }

  void SetFreeVector(const Eigen::VectorXd& x) {
    Eigen::Index n = 0;
    for (int i : free_intrinsics_) intrinsics_[static_cast<size_t>(i)] = x(n++);
    for (double& v : camera_from_robot_) v = x(n++);
    for (double& v : camera0_from_world_) v = x(n++);
    if (axes_) {
      for (double& v : kinematics_) v = x(n++);
    }
    for (size_t k : inexact_) {
      for (double& v : corrections_[k]) v = x(n++);
    }
  }

  // Blocks in the order of FreeVector (tangent spaces match its layout).
  std::vector<double*> FreeBlocks() {
    std::vector<double*> blocks = {intrinsics_.data(), camera_from_robot_.data(),
                                   camera0_from_world_.data()};
    if (axes_) blocks.push_back(kinematics_.data());
    for (size_t k : inexact_) blocks.push_back(corrections_[k].data());
    return blocks;
  }

  // Sum of squared residuals (Ceres' cost is half of it).
  double SumOfSquares() {
    double cost = 0;
    ceres::Problem::EvaluateOptions eo;
    problem_.Evaluate(eo, &cost, nullptr, nullptr, nullptr);
    return 2.0 * cost;
  }

  // Column norms of the Jacobian at the current parameters, FreeVector order.
  Eigen::VectorXd JacobianColumnNorms() {
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = FreeBlocks();
    ceres::CRSMatrix J;
    problem_.Evaluate(eo, nullptr, nullptr, nullptr, &J);
    Eigen::VectorXd sq = Eigen::VectorXd::Zero(J.num_cols);
    for (size_t i = 0; i < J.values.size(); ++i) {
      sq(J.cols[i]) += J.values[i] * J.values[i];
    }
    return sq.cwiseSqrt();
  }

  [[nodiscard]] CameraModel model() const { return model_; }

  // The problem with each view's pose as the solution has it: by the `axes`
  // kinematics, or corrected (base_from_robot * D_k) for general poses.
  [[nodiscard]] Problem Corrected(const Problem& problem) const {
    Problem out = problem;
    if (axes_) {
      const Kinematics k = Current().kinematics;
      for (auto& v : out.views) v.base_from_robot = BaseFromRobot(*v.pan_tilt, k);
    }
    for (size_t k : inexact_) {
      out.views[k].base_from_robot =
          out.views[k].base_from_robot * FromBlock(corrections_[k].data());
    }
    return out;
  }
  double* intrinsics() { return intrinsics_.data(); }
  double* camera_from_robot() { return camera_from_robot_.data(); }
  double* camera0_from_world() { return camera0_from_world_.data(); }
  [[nodiscard]] bool axes() const { return axes_; }

 private:
  // One residual block a view (residuals.h), over an intrinsics block of N.
  template <int N>
  void AddViews(const Problem& problem, double inv_sigma) {
    const Rigid& base_from_robot_0 = problem.views[0].base_from_robot;
    for (size_t k = 0; k < problem.views.size(); ++k) {
      const View& v = problem.views[k];
      if (v.world.empty()) continue;
      const Rigid robot_k_from_robot_0 = v.base_from_robot.Inverse() * base_from_robot_0;
      ViewPoints points = PointsOf(v, inv_sigma, intrinsics_);
      const int n = points.num_residuals();
      if (k == 0) {
        problem_.AddResidualBlock(
            new ceres::AutoDiffCostFunction<View0Residual<N>, ceres::DYNAMIC, N, kRigidBlock>(
                new View0Residual<N>{std::move(points)}, n),
            nullptr, intrinsics_.data(), camera0_from_world_.data());
      } else if (axes_) {  // every view has its angles (Refine checks)
        problem_.AddResidualBlock(
            new ceres::AutoDiffCostFunction<ViewKAxesResidual<N>, ceres::DYNAMIC, N, kRigidBlock,
                                            kRigidBlock, kKinematicsBlock>(
                new ViewKAxesResidual<N>{std::move(points), *problem.views[0].pan_tilt,
                                         *v.pan_tilt},
                n),
            nullptr, intrinsics_.data(), camera_from_robot_.data(), camera0_from_world_.data(),
            kinematics_.data());
      } else if (problem.views[0].pose_exact && v.pose_exact) {
        problem_.AddResidualBlock(
            new ceres::AutoDiffCostFunction<ViewKResidual<N>, ceres::DYNAMIC, N, kRigidBlock,
                                            kRigidBlock>(
                new ViewKResidual<N>{std::move(points), robot_k_from_robot_0}, n),
            nullptr, intrinsics_.data(), camera_from_robot_.data(), camera0_from_world_.data());
      } else {
        problem_.AddResidualBlock(
            new ceres::AutoDiffCostFunction<ViewKResidual<N>, ceres::DYNAMIC, N, kRigidBlock,
                                            kRigidBlock, kRigidBlock, kRigidBlock>(
                new ViewKResidual<N>{std::move(points), robot_k_from_robot_0}, n),
            nullptr, intrinsics_.data(), camera_from_robot_.data(), camera0_from_world_.data(),
            corrections_[0].data(), corrections_[k].data());
      }
      num_points_ += v.world.size();
    }
  }

  ceres::Problem problem_;
  std::array<double, kNumIntrinsics> intrinsics_{};
  RigidBlock camera_from_robot_{};
  RigidBlock camera0_from_world_{};
  std::vector<RigidBlock> corrections_;
  std::array<double, kKinematicsBlock> kinematics_{};  // axis_skew_rad, axis_offset_m
  bool axes_ = false;
  std::vector<int> free_intrinsics_;
  std::vector<size_t> inexact_;
  size_t num_points_ = 0;
  CameraModel model_ = CameraModel::kPinhole;
};

struct RefineOutcome {
  std::string termination;
  int iterations = 0;
  int evaluations = 0;
};

Result<RefineOutcome> RunLm(CalibrationProblem& cp, const SolveOptions& options) {
  ceres::Solver::Options so;
  so.linear_solver_type = kLinearSolver;
  so.max_num_iterations = options.max_iterations;
  // Tight enough that LM stops at the optimum to about 1e-9 relative: it
  // ends when a step no longer changes the cost in double precision.
  so.function_tolerance = 1e-16;
  so.gradient_tolerance = 1e-20;
  so.parameter_tolerance = 1e-15;
  // One residual block a view (residuals.h): too few to share between
  // threads (a second one made the fit slower, not faster).
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &cp.problem(), &summary);
  if (summary.termination_type == ceres::FAILURE ||
      summary.termination_type == ceres::USER_FAILURE) {
    return MakeError(ErrorCode::kNoConvergence, "Levenberg-Marquardt failed: " + summary.message);
  }
  if (summary.termination_type == ceres::NO_CONVERGENCE) {
    return MakeError(ErrorCode::kNoConvergence,
                     "Levenberg-Marquardt did not converge in " +
                         std::to_string(options.max_iterations) +
                         " iterations; check the chart points and the robot poses");
  }
  return RefineOutcome{summary.message, static_cast<int>(summary.iterations.size()) - 1,
                       summary.num_residual_evaluations};
}

// Section 5: mutation (equation 12, scaled per parameter) and pairwise
// selection over a population made by perturbing the initial solution.
RefineOutcome RunEa(CalibrationProblem& cp, const EaOptions& ea) {
  const double m = 2.0 * static_cast<double>(cp.num_points());
  const Eigen::VectorXd norms = cp.JacobianColumnNorms();
  Eigen::VectorXd scale(norms.size());
  for (Eigen::Index j = 0; j < norms.size(); ++j) scale(j) = norms(j) > 0 ? 1.0 / norms(j) : 0.0;

  std::mt19937_64 rng(ea.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  int evaluations = 0;
  auto cost = [&](const Eigen::VectorXd& x) {
    cp.SetFreeVector(x);
    ++evaluations;
    return cp.SumOfSquares();
  };
  auto mutate = [&](const Eigen::VectorXd& x, double f) {
    const double sd = std::sqrt(ea.lambda * f / m);
    Eigen::VectorXd y = x;
    for (Eigen::Index j = 0; j < y.size(); ++j) y(j) += scale(j) * sd * gauss(rng);
    return y;
  };

  const auto n = static_cast<size_t>(ea.population);
  std::vector<Eigen::VectorXd> pop(n);
  std::vector<double> f(n);
  pop[0] = cp.FreeVector();
  f[0] = cost(pop[0]);
  for (size_t i = 1; i < n; ++i) {
    pop[i] = mutate(pop[0], f[0]);
    f[i] = cost(pop[i]);
  }
  size_t best = static_cast<size_t>(std::min_element(f.begin(), f.end()) - f.begin());
  double best_cost = f[best];
  int stall = 0, generation = 0;
  while (generation < ea.max_generations && stall < ea.stall_generations) {
    ++generation;
    for (size_t i = 0; i < n; ++i) {
      Eigen::VectorXd child = mutate(pop[i], f[i]);
      const double fc = cost(child);
      if (fc < f[i]) {
        pop[i] = std::move(child);
        f[i] = fc;
      }
    }
    best = static_cast<size_t>(std::min_element(f.begin(), f.end()) - f.begin());
    if (f[best] < best_cost * (1.0 - 1e-12)) {
      best_cost = f[best];
      stall = 0;
    } else {
      ++stall;
    }
  }
  cp.SetFreeVector(pop[best]);
  std::string why =
      stall >= ea.stall_generations
          ? "best cost unchanged for " + std::to_string(ea.stall_generations) + " generations"
          : "stopped after " + std::to_string(ea.max_generations) + " generations";
  return {why, generation, evaluations};
}

// d/dr of Log(R(r_hat)^T R(r)) at r_hat: maps rotation-vector covariance to
// small rotations about the source frame's axes.
Eigen::Matrix3d LocalRotationJacobian(const double* block) {
  const Eigen::Vector3d r(block[0], block[1], block[2]);
  const Eigen::Matrix3d Rt = RotationFromVector(r).transpose();
  Eigen::Matrix3d J;
  const double h = 1e-7;
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d dp = r, dm = r;
    dp(i) += h;
    dm(i) -= h;
    J.col(i) = (VectorFromRotation(Rt * RotationFromVector(dp)) -
                VectorFromRotation(Rt * RotationFromVector(dm))) /
               (2 * h);
  }
  return J;
}

// One-sigma uncertainties from the Jacobian J at the solution:
// covariance = variance_scale * (J^T J)^-1, computed with J's columns scaled
// to unit norm so that focal lengths and distortion coefficients, which
// differ by many orders of magnitude, do not make it look singular.
Status ComputeUncertainty(CalibrationProblem& cp, double variance_scale, Uncertainty* out) {
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = cp.FreeBlocks();
  ceres::CRSMatrix crs;
  cp.problem().Evaluate(eo, nullptr, nullptr, nullptr, &crs);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int k = crs.rows[static_cast<size_t>(r)]; k < crs.rows[static_cast<size_t>(r) + 1]; ++k) {
      J(r, crs.cols[static_cast<size_t>(k)]) = crs.values[static_cast<size_t>(k)];
    }
  }
  Eigen::VectorXd scale = J.colwise().norm().transpose();
  for (Eigen::Index i = 0; i < scale.size(); ++i) scale(i) = scale(i) > 0 ? 1.0 / scale(i) : 1.0;
  const Eigen::MatrixXd Js = J * scale.asDiagonal();
  // The SVD of Js's n x n triangle R (Js = Q R, Q orthonormal), whose
  // singular values and right vectors are Js's: a QR of the tall matrix and
  // a small SVD, where Jacobi's SVD of the tall one took several times as
  // long.
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(Js);
  const Eigen::Index n_cols = Js.cols();
  const Eigen::MatrixXd R =
      qr.matrixQR().topRows(std::min(Js.rows(), n_cols)).triangularView<Eigen::Upper>();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(R, Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  if (sv.size() == 0 || sv(sv.size() - 1) < 1e-9 * sv(0)) {
    return MakeError(ErrorCode::kDegenerate,
                     "the parameters' covariance is singular: the data do not determine every "
                     "parameter (more views, larger motions or a larger chart help)");
  }
  const Eigen::MatrixXd V = svd.matrixV();
  const Eigen::MatrixXd cov = scale.asDiagonal() * V * sv.cwiseAbs2().cwiseInverse().asDiagonal() *
                              V.transpose() * scale.asDiagonal() * variance_scale;

  const std::vector<int> free = FreeIntrinsics(cp.model());
  Eigen::Index n = 0;
  for (int i : free) {
    out->intrinsics[static_cast<size_t>(i)] = std::sqrt(cov(n, n));
    ++n;
  }
  auto rigid = [&](Eigen::Index at, const double* block, Eigen::Vector3d* rot_deg,
                   Eigen::Vector3d* t_m) {
    const Eigen::Matrix3d Jr = LocalRotationJacobian(block);
    const Eigen::Matrix3d cr = Jr * cov.block<3, 3>(at, at) * Jr.transpose();
    for (int i = 0; i < 3; ++i) {
      (*rot_deg)(i) = RadToDeg(std::sqrt(std::max(cr(i, i), 0.0)));
      (*t_m)(i) = std::sqrt(cov(at + 3 + i, at + 3 + i));
    }
  };
  // The covariance in local coordinates: rotation vectors mapped to small
  // rotations, the corrections of general poses left out.
  const Eigen::Index core = cp.num_free_core();
  Eigen::MatrixXd to_local = Eigen::MatrixXd::Identity(core, core);
  to_local.block<3, 3>(n + kCameraFromRobotAt, n + kCameraFromRobotAt) =
      LocalRotationJacobian(cp.camera_from_robot());
  to_local.block<3, 3>(n + kCameraFromWorldAt, n + kCameraFromWorldAt) =
      LocalRotationJacobian(cp.camera0_from_world());
  out->covariance.matrix = to_local * cov.topLeftCorner(core, core) * to_local.transpose();
  const std::vector<std::string>& names = CovarianceParameterNames();
  out->covariance.parameters.clear();
  for (int i : free) out->covariance.parameters.push_back(names[static_cast<size_t>(i)]);
  for (Eigen::Index i = n; i < core; ++i) {  // the transforms, then the axes' skew and offset
    out->covariance.parameters.push_back(names[static_cast<size_t>(kIntrinsicsBlock + i - n)]);
  }
  rigid(n + kCameraFromRobotAt, cp.camera_from_robot(), &out->camera_from_robot_rotation_deg,
        &out->camera_from_robot_translation_m);
  rigid(n + kCameraFromWorldAt, cp.camera0_from_world(), &out->camera_from_world_rotation_deg,
        &out->camera_from_world_translation_m);
  if (cp.axes()) {
    out->axis_skew_deg = RadToDeg(std::sqrt(cov(n + kKinematicsAt, n + kKinematicsAt)));
    out->axis_offset_m = std::sqrt(cov(n + kKinematicsAt + 1, n + kKinematicsAt + 1));
  }
  return {};
}

// RMS of view k when its camera_from_world is fitted alone with the
// intrinsics held: what the joint RMS is compared with.
double SingleViewRms(const Problem& problem, size_t k, const Intrinsics& intrinsics,
                     const Rigid& guess) {
  auto intr = intrinsics.ToArray();
  RigidBlock pose = ToBlock(guess);
  ceres::Problem p;
  const View& v = problem.views[k];
  if (v.world.empty()) return 0.0;
  // The intrinsics held: a block of the first four, the others constants.
  p.AddResidualBlock(View0Cost(v, kPinholeBlock, intr), nullptr, intr.data(), pose.data());
  p.SetParameterBlockConstant(intr.data());
  ceres::Solver::Options so;
  so.linear_solver_type = kLinearSolver;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &p, &summary);
  return std::sqrt(2.0 * summary.final_cost / static_cast<double>(v.world.size()));
}

}  // namespace

namespace {

// Every covariance parameter's name, in the layout above: a wrong count does
// not compile (too many) or leaves a null (too few).
constexpr std::array<const char*, kIntrinsicsBlock + kCoreAfterIntrinsics> kParameterNames = {
    "ku",
    "kv",
    "u0",
    "v0",
    "skew",
    "k1",
    "k2",
    "p1",
    "p2",
    "k3",
    "camera_from_robot.rx",
    "camera_from_robot.ry",
    "camera_from_robot.rz",
    "camera_from_robot.tx",
    "camera_from_robot.ty",
    "camera_from_robot.tz",
    "camera_from_world.rx",
    "camera_from_world.ry",
    "camera_from_world.rz",
    "camera_from_world.tx",
    "camera_from_world.ty",
    "camera_from_world.tz",
    "axis_skew",
    "axis_offset"};
static_assert(kParameterNames.back() != nullptr);

}  // namespace

const std::vector<std::string>& CovarianceParameterNames() {
  static const std::vector<std::string> names(kParameterNames.begin(), kParameterNames.end());
  return names;
}

Calibration Perturbed(const Calibration& c, const std::vector<std::string>& parameters,
                      const Eigen::VectorXd& delta) {
  const std::vector<std::string>& names = CovarianceParameterNames();
  auto intrinsics = c.intrinsics.ToArray();
  Eigen::Vector3d rotation[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Eigen::Vector3d translation[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Calibration out = c;
  for (size_t i = 0; i < parameters.size(); ++i) {
    const auto at =
        static_cast<size_t>(std::find(names.begin(), names.end(), parameters[i]) - names.begin());
    const double d = delta(static_cast<Eigen::Index>(i));
    constexpr size_t kRigid = kRigidBlock, kKinematics = kIntrinsicsBlock + kKinematicsAt;
    if (at < kIntrinsicsBlock) {
      intrinsics[at] += d;
    } else if (at < kKinematics) {
      const size_t r = at - kIntrinsicsBlock;  // transform r / 6, member r % 6
      (r % kRigid < 3 ? rotation : translation)[r / kRigid](static_cast<Eigen::Index>(r % 3)) += d;
    } else if (at == kKinematics) {
      out.kinematics.axis_skew_rad += d;
    } else if (at == kKinematics + 1) {
      out.kinematics.axis_offset_m += d;
    }
  }
  out.intrinsics = Intrinsics::FromArray(intrinsics.data());
  Rigid* transforms[2] = {&out.camera_from_robot, &out.camera_from_world};
  for (int k = 0; k < 2; ++k) {
    transforms[k]->R = transforms[k]->R * RotationFromVector(rotation[k]);
    transforms[k]->t += translation[k];
  }
  return out;
}

namespace {
constexpr Named<Method> kMethods[] = {
    {Method::kLm, "lm"}, {Method::kEa, "ea"}, {Method::kClosedForm, "closed-form"}};
}  // namespace

std::string_view ToString(Method method) { return NameOf(kMethods, method); }

std::optional<Method> ParseMethod(std::string_view name) { return ValueNamed(kMethods, name); }

std::string MethodNames() { return NamesOf(kMethods, NameList::kQuotedOr); }

Status SolveOptions::Validate() const {
  auto fail = [](const std::string& why) { return MakeError(ErrorCode::kInvalidArgument, why); };
  if (max_iterations < 1) return fail("max_iterations must be at least 1");
  if (ea.population < 2) return fail("the EA's population must be at least 2");
  if (!(ea.lambda > 0)) return fail("the EA's lambda must be positive");
  if (ea.stall_generations < 1) return fail("the EA's stall_generations must be at least 1");
  if (ea.max_generations < 1) return fail("the EA's max_generations must be at least 1");
  if (image_sigma_px < 0) return fail("image_sigma_px must not be negative");
  if (!(pose_prior.rotation_deg > 0) || !(pose_prior.translation_m > 0)) {
    return fail("the pose prior's sigmas must be positive");
  }
  return {};
}

Rigid RobotKFromRobot0(const Calibration& c, const Problem& problem, size_t view) {
  const View& v0 = problem.views[0];
  const View& vk = problem.views[view];
  if (c.kinematics.model == KinematicsModel::kAxes && v0.pan_tilt && vk.pan_tilt) {
    return BaseFromRobot(*vk.pan_tilt, c.kinematics).Inverse() *
           BaseFromRobot(*v0.pan_tilt, c.kinematics);
  }
  return vk.base_from_robot.Inverse() * v0.base_from_robot;
}

Rigid CameraFromWorld(const Calibration& c, const Problem& problem, size_t view) {
  return c.camera_from_robot * RobotKFromRobot0(c, problem, view) * c.camera_from_robot.Inverse() *
         c.camera_from_world;
}

std::vector<double> PerViewRms(const Calibration& c, const Problem& problem) {
  std::vector<double> out;
  for (size_t k = 0; k < problem.views.size(); ++k) {
    const Rigid T = CameraFromWorld(c, problem, k);
    const View& v = problem.views[k];
    double sum = 0;
    for (size_t j = 0; j < v.world.size(); ++j) {
      sum += (Project(c.intrinsics, T * v.world[j]) - v.image[j]).squaredNorm();
    }
    out.push_back(v.world.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(v.world.size())));
  }
  return out;
}

namespace {

// The RMS over all points from each view's RMS, weighted by its points.
double CombinedRms(const std::vector<double>& per_view, const Problem& problem) {
  double sum = 0;
  size_t n = 0;
  for (size_t k = 0; k < per_view.size(); ++k) {
    sum += per_view[k] * per_view[k] * static_cast<double>(problem.views[k].world.size());
    n += problem.views[k].world.size();
  }
  return n == 0 ? 0.0 : std::sqrt(sum / static_cast<double>(n));
}

// A least-squares fit from `start`, the views' poses as `problem` has them
// (exact, or corrected within `options.pose_prior`): its RMS and solution.
struct Fit {
  double rms_px = 0;
  Calibration calibration;
};
Result<Fit> FitFrom(const Problem& problem, const Calibration& start, const SolveOptions& options) {
  CalibrationProblem cp(problem, options, start, 1.0);
  if (auto lm = RunLm(cp, options); !lm) return lm.error();
  return Fit{CombinedRms(PerViewRms(cp.Current(), cp.Corrected(problem)), problem), cp.Current()};
}

// The RMS the views reach with each view's camera pose free and the
// intrinsics (the model's free ones) shared, from `start`: what the pose fit
// compares the poses as given with. Parametrised so, each residual depends
// on the intrinsics and its own view's pose (16 parameters, where the joint
// problem's take 34), no pose is tied to another, and the poses are
// eliminated (Schur): a few iterations, where corrections of the robot poses
// under a loose prior took hundreds of ill-conditioned ones.
Result<double> FreePoseRms(const Problem& problem, const Calibration& start,
                           const SolveOptions& options) {
  std::array<double, kNumIntrinsics> intrinsics = start.intrinsics.ToArray();
  const std::vector<int> free = FreeIntrinsics(options.model);
  std::vector<int> constant;
  for (int i = 0; i < kNumIntrinsics; ++i) {
    if (std::find(free.begin(), free.end(), i) == free.end()) constant.push_back(i);
  }
  ceres::Problem p;
  const int block = IntrinsicsBlockSize(options.model);
  if (block == kPinholeBlock) {
    p.AddParameterBlock(intrinsics.data(), kPinholeBlock);
  } else {
    p.AddParameterBlock(intrinsics.data(), kNumIntrinsics,
                        new ceres::SubsetManifold(kNumIntrinsics, constant));
  }
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  ordering->AddElementToGroup(intrinsics.data(), 1);
  std::vector<RigidBlock> poses(problem.views.size());
  size_t points = 0;
  for (size_t k = 0; k < problem.views.size(); ++k) {
    const View& v = problem.views[k];
    poses[k] = ToBlock(CameraFromWorld(start, problem, k));
    p.AddParameterBlock(poses[k].data(), kRigidBlock);
    ordering->AddElementToGroup(poses[k].data(), 0);
    if (v.world.empty()) continue;
    p.AddResidualBlock(View0Cost(v, block, intrinsics), nullptr, intrinsics.data(),
                       poses[k].data());
    points += v.world.size();
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.linear_solver_ordering = ordering;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &p, &summary);
  if (summary.termination_type == ceres::FAILURE ||
      summary.termination_type == ceres::USER_FAILURE || points == 0) {
    return MakeError(ErrorCode::kNoConvergence, "the free-pose fit failed: " + summary.message);
  }
  return std::sqrt(2.0 * summary.final_cost / static_cast<double>(points));
}

// Exact (pan-tilt) poses that disagree with the images: the fit with the
// poses as given against one with each view's pose free (a prior too loose
// to hold it). Where the model fits, both reach the image noise (their
// ratio is within a few percent of 1); a misfit shows as the first at 1.5
// times the second or more. Under the ideal kinematics the same views are
// also solved with the axes kinematics: where that fits, or where its skew
// or offset is more than 4 sigmas from zero, the axes are not ideal (a real
// head's); otherwise a misfit is a wrong step size or pose convention.
//
// The fits run one after the other: each takes about a millisecond, and a
// thread of its own made them slower (a new thread's stack and allocator
// arena cost more in page faults than the second core gives back;
// bench/startup_bench, issue 34).
std::optional<std::string> PoseFitWarning(const Problem& problem, const Calibration& solved,
                                          double rms_px, const SolveOptions& options) {
  SolveOptions lm = options;
  lm.method = Method::kLm;
  lm.kinematics = solved.kinematics.model;
  // With the axes kinematics, where the ideal ones were solved for.
  std::optional<Result<Solution>> axes;
  if (solved.kinematics.model == KinematicsModel::kIdeal &&
      std::all_of(problem.views.begin(), problem.views.end(),
                  [](const View& v) { return v.pan_tilt.has_value(); })) {
    SolveOptions ao = lm;
    ao.kinematics = KinematicsModel::kAxes;
    ao.check_pose_fit = false;
    ao.compute_stddev = true;
    Calibration start = solved;
    start.kinematics = {KinematicsModel::kAxes, 0, 0};
    axes = Refine(problem, start, ao);
  }
  // Each view's pose free.
  const Result<double> freed = FreePoseRms(problem, solved, options);
  double as_given = rms_px;
  bool given_fitted = true;
  if (options.method != Method::kLm) {
    auto fit = FitFrom(problem, solved, lm);
    given_fitted = fit.ok();
    if (fit) as_given = fit->rms_px;
  }
  if (!given_fitted || !freed) return std::nullopt;
  const auto fits = [&](double rms) { return rms <= 1.5 * *freed + 0.005; };
  char text[768];

  if (axes && *axes && (*axes)->has_stddev) {
    const Kinematics& k = (*axes)->calibration.kinematics;
    const Uncertainty& u = (*axes)->stddev;
    const bool significant = std::abs(RadToDeg(k.axis_skew_rad)) > 4 * u.axis_skew_deg ||
                             std::abs(k.axis_offset_m) > 4 * u.axis_offset_m;
    if (fits((*axes)->report.rms_px) && (significant || !fits(as_given))) {
      std::snprintf(
          text, sizeof text,
          "the pan-tilt axes are not ideal: with the axes kinematics the tilt axis is skewed "
          "%.4f +- %.4f deg and passes %.2f +- %.2f mm from the pan axis (RMS %.3f px, against "
          "%.3f px with the ideal kinematics), and ku is %.1f px, not %.1f; solve with the axes "
          "kinematics (kinematics \"axes\", docs/calibration.md)",
          RadToDeg(k.axis_skew_rad), u.axis_skew_deg, k.axis_offset_m * 1000,
          u.axis_offset_m * 1000, (*axes)->report.rms_px, as_given,
          (*axes)->calibration.intrinsics.ku, solved.intrinsics.ku);
      return std::string(text);
    }
  }
  if (fits(as_given)) return std::nullopt;
  std::snprintf(text, sizeof text,
                "the pan-tilt poses disagree with the images: RMS %.3f px with the poses as "
                "given, %.3f px with each view's pose free; check the step size (step_deg, "
                "pan_step_deg, tilt_step_deg: the unit's resolution) and the pose convention "
                "(docs/conventions.md)",
                as_given, *freed);
  return std::string(text);
}

}  // namespace

double Rms(const Calibration& c, const Problem& problem) {
  return CombinedRms(PerViewRms(c, problem), problem);
}

namespace {

Status ExactPanTiltViews(const Problem& problem) {
  for (const View& v : problem.views) {
    if (!v.pose_exact || !v.pan_tilt) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "a prediction needs every view's pan and tilt (exact poses)");
    }
  }
  if (problem.views.empty()) return MakeError(ErrorCode::kInvalidArgument, "there are no views");
  return {};
}

}  // namespace

Result<Uncertainty> UncertaintyAt(const Problem& problem, const Calibration& at,
                                  const SolveOptions& options, double image_sigma_px) {
  if (Status s = ExactPanTiltViews(problem); !s) return s.error();
  if (!(image_sigma_px > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "the image noise must be positive");
  }
  CalibrationProblem cp(problem, options, at, 1.0);
  Uncertainty u;
  if (Status s = ComputeUncertainty(cp, image_sigma_px * image_sigma_px, &u); !s) {
    return s.error();
  }
  return u;
}

namespace {

// J_k^T J_k of each of `problem`'s views (InformationAt).
std::vector<Eigen::MatrixXd> PerViewInformation(const Problem& problem, const Calibration& at,
                                                const SolveOptions& options) {
  CalibrationProblem cp(problem, options, at, 1.0);
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = cp.FreeBlocks();
  ceres::CRSMatrix crs;
  cp.problem().Evaluate(eo, nullptr, nullptr, nullptr, &crs);
  // The rows in the order the residuals were added: view by view, point by
  // point, u and v.
  std::vector<Eigen::MatrixXd> out;
  int row = 0;
  for (const View& v : problem.views) {
    const int rows = kPixelResidual * static_cast<int>(v.world.size());
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(rows, crs.num_cols);
    for (int r = 0; r < rows; ++r, ++row) {
      const auto at_row = static_cast<size_t>(row);
      for (int k = crs.rows[at_row]; k < crs.rows[at_row + 1]; ++k) {
        J(r, crs.cols[static_cast<size_t>(k)]) = crs.values[static_cast<size_t>(k)];
      }
    }
    out.push_back(J.transpose() * J);
  }
  return out;
}

}  // namespace

Result<ViewInformation> InformationAt(const Problem& problem, const Calibration& at,
                                      const SolveOptions& options) {
  if (Status s = ExactPanTiltViews(problem); !s) return s.error();
  ViewInformation out;
  const std::vector<std::string>& names = CovarianceParameterNames();
  for (int i : FreeIntrinsics(options.model)) out.names.push_back(names[static_cast<size_t>(i)]);
  const bool axes = options.kinematics == KinematicsModel::kAxes;
  for (int i = 0; i < (axes ? kCoreAfterIntrinsics : kKinematicsAt); ++i) {
    out.names.push_back(names[static_cast<size_t>(kIntrinsicsBlock + i)]);
  }
  // A planner asks about thousands of views: they are taken in chunks, each
  // a problem of its own with view 0 first (the others' poses are relative
  // to it), on as many threads as the host has cores. One problem of them
  // all spent most of its time allocating its Jacobian.
  constexpr size_t kChunk = 16;
  const size_t views = problem.views.size();
  out.per_view.resize(views);
  auto chunk = [&](size_t begin) {
    Problem part;
    part.views.push_back(problem.views[0]);
    const size_t end = std::min(views, begin + kChunk);
    part.views.insert(part.views.end(), problem.views.begin() + static_cast<std::ptrdiff_t>(begin),
                      problem.views.begin() + static_cast<std::ptrdiff_t>(end));
    std::vector<Eigen::MatrixXd> info = PerViewInformation(part, at, options);
    if (begin == 1) out.per_view[0] = std::move(info[0]);
    for (size_t k = begin; k < end; ++k) out.per_view[k] = std::move(info[k - begin + 1]);
  };
  if (views == 1) {
    out.per_view = PerViewInformation(problem, at, options);
    return out;
  }
  std::atomic<size_t> next{1};
  auto work = [&] {
    for (size_t begin; (begin = next.fetch_add(kChunk)) < views;) chunk(begin);
  };
  const size_t threads = std::min<size_t>(std::max(1U, std::thread::hardware_concurrency()),
                                          (views - 1 + kChunk - 1) / kChunk);
  std::vector<std::thread> helpers;
  for (size_t t = 1; t < threads; ++t) helpers.emplace_back(work);
  work();
  for (std::thread& t : helpers) t.join();
  return out;
}

namespace {

// The axes kinematics needs every view's pan-tilt angles.
Status CheckAxesViews(const Problem& problem, const SolveOptions& options) {
  if (options.kinematics != KinematicsModel::kAxes) return {};
  for (size_t k = 0; k < problem.views.size(); ++k) {
    if (!problem.views[k].pan_tilt || !problem.views[k].pose_exact) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "view " + std::to_string(k) +
                           " has a general robot pose, not pan-tilt angles: the axes "
                           "kinematics needs the angles of every view; solve with the ideal "
                           "kinematics (--kinematics ideal)");
    }
  }
  return {};
}

// The refinement itself (LM, EA, or none for the closed form) from `start`,
// into s's termination, iterations and image_sigma_px: the problem at the
// solution, and in *variance_scale what its covariance is to be scaled by.
// The residual variance is in px^2; with pose priors the pixels are
// reweighted by it and solved again, so that priors (in their own sigmas)
// and pixels are combined in the right proportion.
Result<std::unique_ptr<CalibrationProblem>> RunRefinement(const Problem& problem,
                                                          const Calibration& start,
                                                          const SolveOptions& options, Solution* s,
                                                          double* variance_scale) {
  auto cp = std::make_unique<CalibrationProblem>(problem, options, start, 1.0);
  RefineOutcome outcome{"closed-form estimate, not refined", 0, 0};
  if (options.method == Method::kLm) {
    auto lm = RunLm(*cp, options);
    if (!lm) return lm.error();
    outcome = *lm;
  } else if (options.method == Method::kEa) {
    outcome = RunEa(*cp, options.ea);
  }
  const double m = 2.0 * static_cast<double>(cp->num_points());
  const double dof = std::max(1.0, m - cp->num_free_core());
  const double variance = options.image_sigma_px > 0
                              ? options.image_sigma_px * options.image_sigma_px
                              : cp->SumOfSquares() / dof;
  s->report.image_sigma_px = std::sqrt(variance);
  *variance_scale = variance;
  if (!cp->inexact_views().empty() && options.method != Method::kClosedForm) {
    const double sigma_px = std::max(std::sqrt(variance), 1e-3);
    cp = std::make_unique<CalibrationProblem>(problem, options, cp->Current(), sigma_px);
    if (options.method == Method::kLm) {
      auto lm = RunLm(*cp, options);
      if (!lm) return lm.error();
      outcome.iterations += lm->iterations;
    }
    *variance_scale = 1.0;
  }
  s->report.termination = outcome.termination;
  s->report.iterations = outcome.iterations;
  s->report.cost_evaluations = outcome.evaluations;
  return cp;
}

// The warnings of a solution whose model does not fit its views, into
// s->report.warnings: each view far worse in the joint solution than alone,
// the pose-fit check, an RMS far above the image noise given; and then that
// the sigmas understate the errors.
void AddMisfitWarnings(const Problem& problem, const Problem& corrected,
                       const CalibrationProblem& cp, const SolveOptions& options, Solution* s) {
  const size_t warned_before = s->report.warnings.size();
  // Joint RMS far above what each view reaches alone: the robot poses do not
  // agree with the images (a wrong pose convention, or inaccurate poses).
  // (Not for a closed-form estimate: unrefined, it fits each view worse
  // than the view fits alone whatever the poses.)
  for (size_t k = 0;
       k < problem.views.size() && options.check_pose_fit && options.method != Method::kClosedForm;
       ++k) {
    const double joint = s->report.per_view_rms_px[k];
    if (joint <= 0.5) continue;  // cannot exceed 2 * alone + 0.5: no need to fit it alone
    const double alone = SingleViewRms(problem, k, s->calibration.intrinsics,
                                       CameraFromWorld(s->calibration, corrected, k));
    if (joint > 2.0 * alone + 0.5) {
      s->report.warnings.push_back(
          "view " + std::to_string(k) + ": RMS " + std::to_string(joint) +
          " px in the joint solution but " + std::to_string(alone) +
          " px when fitted alone; the robot poses disagree with the images (" +
          (problem.views[k].pose_exact
               ? "check the step size and the pose convention)"
               : "check the pose convention, or give general poses a larger prior)"));
    }
  }
  if (options.check_pose_fit && cp.inexact_views().empty()) {
    if (auto warning = PoseFitWarning(problem, s->calibration, s->report.rms_px, options)) {
      s->report.warnings.push_back(*warning);
    }
  }
  if (options.image_sigma_px > 0 && s->report.rms_px > 3 * options.image_sigma_px) {
    s->report.warnings.push_back("RMS " + std::to_string(s->report.rms_px) +
                                 " px, far above the image noise given (image_sigma_px " +
                                 std::to_string(options.image_sigma_px) +
                                 "): the model does not fit these views");
  }
  s->report.misfit = s->report.warnings.size() > warned_before;
  if (s->report.misfit && s->has_stddev) {
    s->report.warnings.push_back(
        "the sigmas assume a model that fits: with the misfit above they understate the errors");
  }
}

}  // namespace

// Named steps: check, refine, measure the fit, the sigmas, the warnings.
Result<Solution> Refine(const Problem& problem, const Calibration& start,
                        const SolveOptions& options) {
  if (Status valid = options.Validate(); !valid) return valid.error();
  if (Status axes = CheckAxesViews(problem, options); !axes) return axes.error();
  const auto t0 = std::chrono::steady_clock::now();

  Solution s;
  s.method = options.method;
  s.model = options.model;
  s.initial = start;
  s.report.initial_rms_px = Rms(start, problem);
  double variance_scale = 1.0;
  auto cp = RunRefinement(problem, start, options, &s, &variance_scale);
  if (!cp) return cp.error();

  s.calibration = (*cp)->Current();
  const Problem corrected = (*cp)->Corrected(problem);
  for (const auto& v : corrected.views) s.base_from_robot.push_back(v.base_from_robot);
  for (const auto& v : problem.views) s.pan_tilt.push_back(v.pan_tilt);
  s.report.per_view_rms_px = PerViewRms(s.calibration, corrected);
  s.report.rms_px = CombinedRms(s.report.per_view_rms_px, corrected);

  if (options.compute_stddev) {
    if (auto st = ComputeUncertainty(**cp, variance_scale, &s.stddev); st) {
      s.has_stddev = true;
    } else {
      s.report.warnings.push_back(st.error().message);
    }
  }
  AddMisfitWarnings(problem, corrected, **cp, options, &s);
  if (s.calibration.intrinsics.ku <= 0 || s.calibration.intrinsics.kv <= 0) {
    return MakeError(ErrorCode::kNoConvergence,
                     "the solution has a non-positive focal length; the initial estimate was too "
                     "far from the optimum");
  }
  s.report.solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return s;
}

Result<Solution> Solve(const Problem& problem, const SolveOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  auto initial = EstimateInitial(problem);
  if (!initial) return initial.error();
  // The closed form is the paper's (ideal axes); with the axes kinematics the
  // skew and offset start at zero: LM from there lands where it lands from
  // their true values, in as few iterations (bench/axes_bench).
  const Calibration start{initial->intrinsics,
                          initial->camera_from_robot,
                          initial->camera_from_world,
                          {options.kinematics, 0, 0}};
  auto solution = Refine(problem, start, options);
  if (!solution) return solution;
  solution->report.warnings.insert(solution->report.warnings.begin(), initial->warnings.begin(),
                                   initial->warnings.end());
  solution->report.solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return solution;
}

}  // namespace pthead::calib
