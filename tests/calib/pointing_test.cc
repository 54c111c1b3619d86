// Pointing a calibrated head at a point: solved with the calibration's
// kinematics and hand-eye transform, exact to the pixel.
#include "pthead/calib/pointing.h"

#include <gtest/gtest.h>

#include <iostream>
#include <random>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

// A camera 5 cm above and 3 cm behind the axes, turned a little, with
// distortion; on ideal axes or on a head built to a tolerance.
Calibration Head(const Kinematics& kinematics) {
  Calibration c;
  c.intrinsics = {1400, 1390, 645, 470, 0, {-0.1, 0.02, 0.001, -0.0005, 0}};
  c.camera_from_robot = {RotationFromVector(Eigen::Vector3d(0.01, -0.02, 0.005)),
                         Eigen::Vector3d(0.01, 0.05, -0.03)};
  c.camera_from_world = {RotationX(0.05), Eigen::Vector3d(-0.1, -0.07, 1.0)};
  c.kinematics = kinematics;
  return c;
}

const Kinematics kSkewed{KinematicsModel::kAxes, DegToRad(0.3), 0.01};

Eigen::Vector2d Seen(const Calibration& c, const PanTilt& at, const Eigen::Vector3d& base_point) {
  return Project(c.intrinsics, BaseFromCamera(c, at).Inverse() * base_point);
}

TEST(Pointing, ImagesThePointAtThePrincipalPoint) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const Kinematics& k : {Kinematics{}, kSkewed}) {
    const Calibration c = Head(k);
    for (int trial = 0; trial < 50; ++trial) {
      // Anywhere from 0.3 to 5 m away, up to 60 degrees off to either side.
      const double range = 0.3 + 4.7 * (0.5 + 0.5 * u(rng));
      const double az = DegToRad(60 * u(rng)), el = DegToRad(40 * u(rng));
      const Eigen::Vector3d p = range * Eigen::Vector3d(std::sin(az) * std::cos(el), -std::sin(el),
                                                        std::cos(az) * std::cos(el));
      auto at = AimAt(c, p);
      ASSERT_TRUE(at.ok()) << at.error().message;
      const Eigen::Vector2d seen = Seen(c, *at, p);
      EXPECT_LT((seen - Eigen::Vector2d(c.intrinsics.u0, c.intrinsics.v0)).norm(), 1e-8)
          << "range " << range << " at " << RadToDeg(az) << ", " << RadToDeg(el);
    }
  }
}

// A model whose view 0 is at `view0`.
PointingModel ModelOf(const Calibration& c, const PanTilt& view0) {
  PointingModel m;
  m.calibration = c;
  m.view0 = view0;
  return m;
}

// A pixel seen now, at a depth, is a point of the base frame: imaged at that
// pixel from where it was seen, at the principal point once aimed at.
TEST(Pointing, APixelAtADepthIsAPointAndCanBeAimedAt) {
  const Calibration c = Head(kSkewed);
  const PointingModel m = ModelOf(c, {});
  const PanTilt now{DegToRad(3), DegToRad(-2)};
  const Eigen::Vector2d pixel(1100, 200);
  auto p = TargetInBase(m, c, {pixel, 1.2, std::nullopt}, now);
  ASSERT_TRUE(p.ok());
  EXPECT_LT((Seen(c, now, *p) - pixel).norm(), 1e-6);
  EXPECT_NEAR((BaseFromCamera(c, now).Inverse() * *p).z(), 1.2, 1e-12);
  auto at = AimAt(c, *p);
  ASSERT_TRUE(at.ok());
  EXPECT_LT((Seen(c, *at, *p) - Eigen::Vector2d(645, 470)).norm(), 1e-8);
  EXPECT_GT(at->pan_rad, now.pan_rad);    // the pixel is right of centre
  EXPECT_GT(at->tilt_rad, now.tilt_rad);  // and above it
  EXPECT_FALSE(TargetInBase(m, c, {pixel, 0.0, std::nullopt}, now).ok());
  EXPECT_FALSE(TargetInBase(m, c, {pixel, std::nan(""), std::nullopt}, now).ok());
  EXPECT_FALSE(TargetInBase(m, c, {}, now).ok());
}

// A chart corner: through view 0's pose the world frame is the base's, and
// without a depth a pixel on the chart is that chart point, from anywhere.
TEST(Pointing, AWorldPointGoesThroughViewZerosPoseAndAPixelMeetsTheChart) {
  const Calibration c = Head(kSkewed);
  const PanTilt view0{DegToRad(1), DegToRad(2)};
  const PointingModel m = ModelOf(c, view0);
  const Eigen::Vector3d corner(0.1, 0.075, 0);
  auto p = TargetInBase(m, c, {std::nullopt, std::nullopt, corner}, {});
  ASSERT_TRUE(p.ok());
  EXPECT_LT((Seen(c, view0, *p) - Project(c.intrinsics, c.camera_from_world * corner)).norm(),
            1e-9);
  const PanTilt now{DegToRad(-2), DegToRad(1)};
  auto on_chart = TargetInBase(m, c, {Seen(c, now, *p), std::nullopt, std::nullopt}, now);
  ASSERT_TRUE(on_chart.ok()) << on_chart.error().message;
  EXPECT_LT((*on_chart - *p).norm(), 1e-9);
  // Turned away from the chart: its plane is behind, so there is no default depth.
  auto away = TargetInBase(m, c, {Eigen::Vector2d(645, 470), std::nullopt, std::nullopt},
                           {DegToRad(180), 0});
  EXPECT_FALSE(away.ok());
}

// Perturbed moves each parameter in the covariance's coordinates.
TEST(Pointing, PerturbedMovesEachNamedParameter) {
  const Calibration c = Head(kSkewed);
  const std::vector<std::string> names = {"ku", "camera_from_robot.ry", "camera_from_world.tz",
                                          "axis_skew"};
  const Calibration p = Perturbed(c, names, Eigen::Vector4d(2.0, 0.01, -0.03, 0.001));
  EXPECT_EQ(p.intrinsics.ku, c.intrinsics.ku + 2.0);
  EXPECT_EQ(p.intrinsics.kv, c.intrinsics.kv);
  EXPECT_TRUE(p.camera_from_robot.R.isApprox(c.camera_from_robot.R * RotationY(0.01), 1e-14));
  EXPECT_EQ(p.camera_from_robot.t, c.camera_from_robot.t);
  EXPECT_NEAR(p.camera_from_world.t.z(), c.camera_from_world.t.z() - 0.03, 1e-15);
  EXPECT_EQ(p.camera_from_world.R, c.camera_from_world.R);
  EXPECT_EQ(p.kinematics.axis_skew_rad, c.kinematics.axis_skew_rad + 0.001);
  EXPECT_EQ(p.kinematics.axis_offset_m, c.kinematics.axis_offset_m);
}

// The predicted error is honest: over 100 seeded solves of the paper's
// sequence, the RMS distance between where the solution predicts a chart
// corner once aimed at and where the true head images it is within 20% of
// the mean predicted error, for both forms of target.
TEST(Pointing, ThePredictedErrorMatchesTheSpreadOverSolves) {
  sim::SimPanTiltConfig head;
  head.axis_skew_deg = 0.2;
  head.tilt_axis_offset_m = Eigen::Vector3d(0, 0, 0.01);
  const sim::Scenario sc =
      sim::PanTiltScenario("skewed", sim::Scene{}, head, sim::PaperAngles(0, 0, 5, 0.0072));
  const Calibration truth = sim::TruthOf(sc);
  const PointingModel true_model = ModelOf(truth, sc.angles[0]);
  const Eigen::Vector3d corner(0.2, 0.125, 0);  // the chart's far corner, off-centre
  const PanTilt now{DegToRad(0), DegToRad(5)};
  const Eigen::Vector3d truly = BaseFromWorld(true_model, truth) * corner;
  const Eigen::Vector2d seen_now = Seen(truth, now, truly);
  SolveOptions axes;
  axes.kinematics = KinematicsModel::kAxes;
  constexpr int kRuns = 100;
  for (const bool world : {true, false}) {
    double sq = 0, predicted = 0;
    for (int r = 0; r < kRuns; ++r) {
      auto sol = Solve(sim::Observe(sc, 0.1, 500 + static_cast<uint64_t>(r)), axes);
      ASSERT_TRUE(sol.ok()) << sol.error().message;
      const PointingModel m = PointingModelOf(*sol);
      ASSERT_FALSE(m.covariance.empty());
      const Target target = world ? Target{std::nullopt, std::nullopt, corner}
                                  : Target{seen_now, std::nullopt, std::nullopt};
      auto p = TargetInBase(m, m.calibration, target, now);
      ASSERT_TRUE(p.ok()) << p.error().message;
      auto at = AimAt(m.calibration, *p);
      ASSERT_TRUE(at.ok()) << at.error().message;
      auto prediction = Predict(m, target, now, *at);
      ASSERT_TRUE(prediction.ok());
      sq += (Seen(truth, *at, truly) - prediction->pixel).squaredNorm() / kRuns;
      predicted += prediction->error_px / kRuns;
    }
    const double ratio = std::sqrt(sq) / predicted;
    EXPECT_GT(ratio, 0.8) << (world ? "world" : "pixel") << ": predicted " << predicted;
    EXPECT_LT(ratio, 1.25) << (world ? "world" : "pixel") << ": predicted " << predicted;
    std::cout << (world ? "world" : "pixel") << " target: actual RMS " << std::sqrt(sq)
              << " px, predicted " << predicted << " px\n";
  }
}

// Pointing with the ideal kinematics on a skewed head misses by about the
// skew times the distance the tilt turns the camera through; with the
// head's own kinematics it does not miss at all.
TEST(Pointing, TheIdealKinematicsMissOnASkewedHead) {
  const Calibration real = Head(kSkewed);
  Calibration ideal = real;
  ideal.kinematics = {};
  const Eigen::Vector3d p(0.4, -0.3, 1.0);
  auto wrong = AimAt(ideal, p);
  ASSERT_TRUE(wrong.ok());
  const double miss = (Seen(real, *wrong, p) - Eigen::Vector2d(645, 470)).norm();
  EXPECT_GT(miss, 2.0) << "px";
  auto right = AimAt(real, p);
  ASSERT_TRUE(right.ok());
  EXPECT_LT((Seen(real, *right, p) - Eigen::Vector2d(645, 470)).norm(), 1e-8);
}

TEST(Pointing, APointOnThePanAxisIsOutOfReach) {
  const Calibration c = Head({});
  auto at = AimAt(c, Eigen::Vector3d(0, -2.0, 0));
  ASSERT_FALSE(at.ok());
  EXPECT_EQ(at.error().code, ErrorCode::kLimit);
  EXPECT_FALSE(AimAt(c, Eigen::Vector3d(0, 0.01, 0.01)).ok());  // inside the camera's offset
}

}  // namespace
}  // namespace pthead::calib
