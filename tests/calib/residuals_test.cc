// Jacobians of the refinement's residuals against numeric differentiation.
#include "residuals.h"

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

namespace pthead::calib::internal {
namespace {

// Ceres' automatic derivatives of `cost` at `params` against numeric ones.
void ExpectJacobianMatchesNumeric(const ceres::CostFunction& cost,
                                  const std::vector<const double*>& params,
                                  double tolerance = 1e-6) {
  ceres::NumericDiffOptions numeric;
  const std::vector<const ceres::Manifold*>* no_manifolds = nullptr;
  ceres::GradientChecker checker(&cost, no_manifolds, numeric);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(params.data(), tolerance, &results)) << results.error_log;
}

TEST(Residuals, ViewKJacobianMatchesNumeric) {
  const Rigid motion{RotationY(0.087) * RotationX(0.087), Eigen::Vector3d(0.001, -0.002, 0.003)};
  ViewKResidual<> r{{{Eigen::Vector3d(0.05, 0.075, 0.0), Eigen::Vector3d(0.2, -0.1, 0.05)},
                     {Eigen::Vector2d(700.2, 520.9), Eigen::Vector2d(900.0, 300.5)},
                     1.0},
                    motion};
  ceres::AutoDiffCostFunction<ViewKResidual<>, ceres::DYNAMIC, 10, 6, 6, 6, 6> cost(
      new ViewKResidual<>(r), r.points.num_residuals());
  double intr[10] = {1400, 1380, 640, 480, 0.5, -0.1, 0.03, 0.001, -0.002, 0.01};
  double cfr[6] = {0.01, -0.2, 0.03, 0.0, 0.05, -0.03};
  double c0fw[6] = {0.02, 0.01, -0.01, -0.1, -0.07, 1.0};
  double d0[6] = {0.001, -0.002, 0.0005, 0.001, 0.0, -0.001};
  double dk[6] = {-0.001, 0.001, 0.002, 0.0, 0.002, 0.001};
  std::vector<const double*> params = {intr, cfr, c0fw, d0, dk};
  ExpectJacobianMatchesNumeric(cost, params);
}

TEST(Residuals, ViewKAxesJacobianMatchesNumeric) {
  ViewKAxesResidual<> r{{{Eigen::Vector3d(0.05, 0.075, 0.0), Eigen::Vector3d(-0.1, 0.2, 0.03)},
                         {Eigen::Vector2d(700.2, 520.9), Eigen::Vector2d(400.0, 810.0)},
                         1.0},
                        PanTilt{0.02, -0.05},
                        PanTilt{0.11, 0.04}};
  ceres::AutoDiffCostFunction<ViewKAxesResidual<>, ceres::DYNAMIC, 10, 6, 6, 2> cost(
      new ViewKAxesResidual<>(r), r.points.num_residuals());
  double intr[10] = {1400, 1380, 640, 480, 0.5, -0.1, 0.03, 0.001, -0.002, 0.01};
  double cfr[6] = {0.01, -0.2, 0.03, 0.0, 0.05, -0.03};
  double c0fw[6] = {0.02, 0.01, -0.01, -0.1, -0.07, 1.0};
  double kinematics[2] = {0.005, 0.012};
  std::vector<const double*> params = {intr, cfr, c0fw, kinematics};
  ExpectJacobianMatchesNumeric(cost, params);
}

// The templated chain is conventions.md's axes kinematics, as
// BaseFromRobot(angles, kinematics) composes it.
TEST(Residuals, RobotKFromRobot0IsTheAxesKinematics) {
  const Kinematics k{KinematicsModel::kAxes, DegToRad(0.7), 0.03};
  const PanTilt a0{0.1, -0.2}, ak{-0.3, 0.25};
  const Eigen::Vector3d p(0.2, -0.1, 0.4);
  const Eigen::Vector3d expected = BaseFromRobot(ak, k).Inverse() * BaseFromRobot(a0, k) * p;
  const double kin[2] = {k.axis_skew_rad, k.axis_offset_m};
  double out[3];
  RobotKFromRobot0(kin, a0, ak, p.data(), out);
  EXPECT_NEAR((Eigen::Vector3d(out[0], out[1], out[2]) - expected).norm(), 0, 1e-14);
}

// A pinhole's residuals take ku, kv, u0 and v0 alone: the same residuals as
// the whole block's with the others held, and derivatives that match.
TEST(Residuals, PinholeBlockIsTheWholeBlockWithTheRestHeld) {
  const double intr[10] = {1400, 1380, 640, 480, 0.5, -0.1, 0.03, 0.001, -0.002, 0.01};
  ViewPoints points{{Eigen::Vector3d(0.35, 0.3, 0.0), Eigen::Vector3d(-0.1, 0.05, 0.2)},
                    {Eigen::Vector2d(600.0, 470.0), Eigen::Vector2d(500.0, 400.0)},
                    2.0};
  std::copy(intr, intr + 10, points.fixed.begin());
  const double c0fw[6] = {0.2, -0.1, 0.05, -0.1, -0.07, 1.0};
  View0Residual<kPinholeBlock> four{points};
  View0Residual<> ten{points};
  double a[4], b[4];
  ASSERT_TRUE(four(intr, c0fw, a));
  ASSERT_TRUE(ten(intr, c0fw, b));
  for (int i = 0; i < 4; ++i) EXPECT_EQ(a[i], b[i]) << i;
  ceres::AutoDiffCostFunction<View0Residual<kPinholeBlock>, ceres::DYNAMIC, kPinholeBlock, 6> cost(
      new View0Residual<kPinholeBlock>(four), points.num_residuals());
  ExpectJacobianMatchesNumeric(cost, {intr, c0fw});
}

TEST(Residuals, View0AndPriorJacobiansMatchNumeric) {
  View0Residual<> r{{{Eigen::Vector3d(0.35, 0.3, 0.0)}, {Eigen::Vector2d(600.0, 470.0)}, 2.0}};
  ceres::AutoDiffCostFunction<View0Residual<>, ceres::DYNAMIC, 10, 6> cost(
      new View0Residual<>(r), r.points.num_residuals());
  double intr[10] = {1400, 1380, 640, 480, 0, -0.1, 0.03, 0, 0, 0};
  double c0fw[6] = {0.2, -0.1, 0.05, -0.1, -0.07, 1.0};
  std::vector<const double*> params = {intr, c0fw};
  ExpectJacobianMatchesNumeric(cost, params);

  ceres::AutoDiffCostFunction<PosePriorResidual, 6, 6> prior(new PosePriorResidual{100.0, 500.0});
  double d[6] = {0.001, 0.002, -0.003, 0.001, 0.0, 0.002};
  ExpectJacobianMatchesNumeric(prior, {d}, 1e-8);
}

// The residual is the paper's equations (5)-(7) and (8): each point through
// the chain of transforms, projected, minus the measurement; the chain is
// evaluated once a view, so points off the chart's plane and far from the
// origin are projected as the whole chain would project them one by one.
TEST(Residuals, ViewKIsTheChainOfEquationsSixAndSeven) {
  const Rigid X{RotationY(0.1), Eigen::Vector3d(0.0, 0.05, -0.03)};
  const Rigid C0{RotationX(0.05), Eigen::Vector3d(-0.1, -0.07, 1.0)};
  const Rigid M{RotationY(0.087), Eigen::Vector3d(0.01, 0.0, -0.02)};
  const Intrinsics k{1400, 1400, 640, 480, 0, {-0.2, 0.05, 0.001, -0.001, 0.01}};
  ViewPoints points;
  points.inv_sigma = 1.0;
  for (const Eigen::Vector3d& w :
       {Eigen::Vector3d(0.05, 0.1, 0.0), Eigen::Vector3d(-0.2, 0.15, 0.3),
        Eigen::Vector3d(0.4, -0.3, -0.1)}) {
    points.world.push_back(w);
    points.observed.push_back(Project(k, (X * M * X.Inverse() * C0) * w));
  }
  ViewKResidual<> r{points, M};
  const auto intr = k.ToArray();
  const Eigen::Vector3d xr = VectorFromRotation(X.R), cr = VectorFromRotation(C0.R);
  const double cfr[6] = {xr.x(), xr.y(), xr.z(), X.t.x(), X.t.y(), X.t.z()};
  const double c0fw[6] = {cr.x(), cr.y(), cr.z(), C0.t.x(), C0.t.y(), C0.t.z()};
  const double zero[6] = {};
  double res[6];
  ASSERT_TRUE(r(intr.data(), cfr, c0fw, zero, zero, res));
  for (double e : res) EXPECT_NEAR(e, 0, 1e-9);
  // Off by a pixel in u at the second point: that residual alone.
  r.points.observed[1].x() += 1.0;
  ASSERT_TRUE(r(intr.data(), cfr, c0fw, res));
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(res[i], i == 2 ? -1.0 : 0.0, 1e-9) << i;
}

}  // namespace
}  // namespace pthead::calib::internal
