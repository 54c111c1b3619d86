#include "pthead/calib/closed_form.h"

#include <gtest/gtest.h>

#include <random>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

using sim::Scenario;

double RotationError(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return RotationAngle(a.transpose() * b);
}

TEST(EquationNine, ExactOnNoiseFreeNonCoplanarPoints) {
  const Scenario s = sim::NonCoplanarScenario();
  const Problem p = sim::ProjectViews(s.scene, s.poses, 0.0, 1);
  for (size_t k = 0; k < p.views.size(); ++k) {
    auto est = EstimateViewLinear(p.views[k].world, p.views[k].image);
    ASSERT_TRUE(est.ok()) << est.error().message;
    EXPECT_NEAR(est->intrinsics.ku, s.scene.intrinsics.ku, 1e-6);
    EXPECT_NEAR(est->intrinsics.kv, s.scene.intrinsics.kv, 1e-6);
    EXPECT_NEAR(est->intrinsics.u0, s.scene.intrinsics.u0, 1e-6);
    EXPECT_NEAR(est->intrinsics.v0, s.scene.intrinsics.v0, 1e-6);
    const Rigid truth = s.scene.CameraFromWorld(s.poses[k]);
    EXPECT_LT(RotationError(est->camera_from_world.R, truth.R), 1e-9);
    EXPECT_LT((est->camera_from_world.t - truth.t).norm(), 1e-9);
  }
}

TEST(EquationNine, CloseUnderNoise) {
  const Scenario s = sim::NonCoplanarScenario();
  const Problem p = sim::ProjectViews(s.scene, s.poses, 0.5, 3);
  auto est = EstimateViewLinear(p.views[0].world, p.views[0].image);
  ASSERT_TRUE(est.ok());
  EXPECT_NEAR(est->intrinsics.ku, 1400, 60);
  EXPECT_NEAR(est->intrinsics.u0, 640, 40);
}

TEST(EquationNine, RejectsCoplanarAndTooFewPoints) {
  const Scenario s = sim::PaperScenario();
  const Problem p = sim::ProjectViews(s.scene, s.poses, 0.0, 1);
  auto coplanar = EstimateViewLinear(p.views[0].world, p.views[0].image);
  ASSERT_FALSE(coplanar.ok());
  EXPECT_EQ(coplanar.error().code, ErrorCode::kDegenerate);
  EXPECT_NE(coplanar.error().message.find("coplanar"), std::string::npos);
  std::vector<Eigen::Vector3d> w(p.views[0].world.begin(), p.views[0].world.begin() + 6);
  std::vector<Eigen::Vector2d> i(p.views[0].image.begin(), p.views[0].image.begin() + 6);
  EXPECT_FALSE(EstimateViewLinear(w, i).ok());
}

// The DLT recovers a homography exactly from exact points, whatever its
// scale and units, stays within the noise of it from noisy ones, and refuses
// points that do not determine one.
TEST(Homography, ExactFromExactPointsAndRefusesALine) {
  Eigen::Matrix3d truth;
  truth << 1350.0, 40.0, 600.0, -25.0, 1420.0, 470.0, 0.08, -0.05, 1.0;
  std::vector<Eigen::Vector2d> plane, image, noisy;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.5);
  for (int j = 0; j < 6; ++j) {
    for (int i = 0; i < 9; ++i) {
      plane.emplace_back(i * 0.025, j * 0.025);
      image.push_back((truth * plane.back().homogeneous()).hnormalized());
      noisy.push_back(image.back() + Eigen::Vector2d(noise(rng), noise(rng)));
    }
  }
  auto exact = EstimateHomography(plane, image);
  ASSERT_TRUE(exact.ok()) << exact.error().message;
  EXPECT_LT((*exact - truth).norm() / truth.norm(), 1e-10);
  auto fitted = EstimateHomography(plane, noisy);
  ASSERT_TRUE(fitted.ok());
  // Eight parameters from 54 pairs: the fitted mapping is off the true one
  // by about 0.5 * sqrt(8 / 54) = 0.19 px RMS over the chart.
  double sum = 0;
  for (const auto& p : plane) {
    const Eigen::Vector2d a = (*fitted * p.homogeneous()).hnormalized();
    sum += (a - (truth * p.homogeneous()).hnormalized()).squaredNorm();
  }
  EXPECT_LT(std::sqrt(sum / static_cast<double>(plane.size())), 0.3);

  std::vector<Eigen::Vector2d> line(plane.begin(), plane.begin() + 9);  // one row
  std::vector<Eigen::Vector2d> line_image(image.begin(), image.begin() + 9);
  auto degenerate = EstimateHomography(line, line_image);
  ASSERT_FALSE(degenerate.ok());
  EXPECT_EQ(degenerate.error().code, ErrorCode::kDegenerate);
  EXPECT_FALSE(
      EstimateHomography({plane.begin(), plane.begin() + 3}, {image.begin(), image.begin() + 3})
          .ok());
}

TEST(PlanarEstimate, FocalFromRobotRotationsIsExactWithoutNoise) {
  const Scenario s = sim::PaperScenario();
  const Problem p = sim::ProjectViews(s.scene, s.poses, 0.0, 1);
  std::vector<Eigen::Matrix3d> H, R;
  for (const auto& v : p.views) {
    std::vector<Eigen::Vector2d> plane;
    for (const auto& w : v.world) plane.push_back(w.head<2>());
    auto h = EstimateHomography(plane, v.image);
    ASSERT_TRUE(h.ok());
    H.push_back(*h);
    R.push_back(v.base_from_robot.R);
  }
  auto f = EstimateFocalFromRotations(H, R, Eigen::Vector2d(640, 480));
  ASSERT_TRUE(f.ok()) << f.error().message;
  EXPECT_NEAR(*f, 1400.0, 0.01);  // the homographies' own precision
}

std::vector<Motion> ExactMotions(const Scenario& s) {
  std::vector<Motion> motions;
  for (size_t k = 1; k < s.poses.size(); ++k) {
    Motion m;
    m.robot_b_from_robot_a = s.poses[k].Inverse() * s.poses[k - 1];
    m.camera_b_from_camera_a =
        s.scene.CameraFromWorld(s.poses[k]) * s.scene.CameraFromWorld(s.poses[k - 1]).Inverse();
    motions.push_back(m);
  }
  return motions;
}

TEST(HandEye, PaperFormulasRecoverAnyMountExactly) {
  Scenario s = sim::PaperScenario();
  for (const Eigen::Vector3d& r : {Eigen::Vector3d(0.02, -0.3, 0.1),
                                   Eigen::Vector3d(1.2, 0.4, -0.7), Eigen::Vector3d(0, 0, 0)}) {
    s.scene.camera_from_robot.R = RotationFromVector(r);
    auto X = HandEyePaper(ExactMotions(s));
    ASSERT_TRUE(X.ok());
    EXPECT_LT(RotationError(X->R, s.scene.camera_from_robot.R), 1e-9) << r.transpose();
    EXPECT_LT((X->t - s.scene.camera_from_robot.t).norm(), 1e-7) << r.transpose();
  }
}

TEST(HandEye, LeastSquaresAgreesWithPaperAndTakesMoreMotions) {
  Scenario s = sim::SixViewScenario();
  s.scene.camera_from_robot.R = RotationFromVector(Eigen::Vector3d(0.1, 0.2, -0.05));
  auto X = HandEyeLeastSquares(ExactMotions(s));
  ASSERT_TRUE(X.ok());
  EXPECT_LT(RotationError(X->R, s.scene.camera_from_robot.R), 1e-9);
  EXPECT_LT((X->t - s.scene.camera_from_robot.t).norm(), 1e-8);

  const std::vector<Motion> all = ExactMotions(s);
  const std::vector<Motion> two(all.begin(), all.begin() + 2);
  auto a = HandEyePaper(two), b = HandEyeLeastSquares(two);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT(RotationError(a->R, b->R), 1e-9);
  EXPECT_FALSE(HandEyePaper(ExactMotions(s)).ok());  // the paper's form takes exactly two
}

TEST(InitialEstimate, PlanarPaperSequenceIsNearTheTruth) {
  const Scenario s = sim::PaperScenario();
  auto est = EstimateInitial(sim::ProjectViews(s.scene, s.poses, 0.5, 11));
  ASSERT_TRUE(est.ok()) << est.error().message;
  // A small fronto-parallel chart leaves its homographies' rotations noisy:
  // the focal length starts within about 15%, well inside LM's basin.
  EXPECT_NEAR(est->intrinsics.ku, 1400, 210);
  EXPECT_LT(RotationError(est->camera_from_robot.R, s.scene.camera_from_robot.R), DegToRad(2));
}

// Equation (10) takes its axis from the cross product of the axis
// differences kc - kg, which vanish for a camera mounted square to the head:
// then that axis is the noise's, and now and then the angle comes out far
// off. Three views a planner picks for a chart at 1.6 m (its two motions'
// axes 8 degrees apart), 300 noisy runs: equation (10) alone is 63 degrees
// off in one, and the initial estimate, which takes Park and Martin's
// rotation where that reprojects better, stays within 10 degrees, where LM
// finds the truth.
TEST(InitialEstimate, SurvivesEquationTensSingularityForASquareMount) {
  sim::Scene scene;
  scene.base_from_world.t = Eigen::Vector3d(-0.1, -0.07, 1.6);
  ASSERT_LT(RotationAngle(scene.camera_from_robot.R), 1e-12);  // mounted square
  const std::vector<PanTilt> angles = {
      {0, 0}, {DegToRad(18), DegToRad(12.5)}, {DegToRad(-17.5), DegToRad(-16)}};
  const Scenario s = sim::PanTiltScenario("far", scene, sim::SimPanTiltConfig{}, angles);
  double worst_paper = 0, worst = 0;
  for (std::uint64_t seed = 1000; seed < 1300; ++seed) {
    const Problem p = sim::Observe(s, 0.03, seed);
    auto est = EstimateInitial(p);
    ASSERT_TRUE(est.ok()) << est.error().message;
    worst = std::max(worst, RotationError(est->camera_from_robot.R, scene.camera_from_robot.R));
    std::vector<Motion> motions(2);
    for (size_t k = 1; k < 3; ++k) {
      motions[k - 1].robot_b_from_robot_a =
          p.views[k].base_from_robot.Inverse() * p.views[k - 1].base_from_robot;
      motions[k - 1].camera_b_from_camera_a =
          est->per_view_camera_from_world[k] * est->per_view_camera_from_world[k - 1].Inverse();
    }
    auto paper = HandEyePaper(motions);
    ASSERT_TRUE(paper.ok());
    worst_paper = std::max(worst_paper, RotationError(paper->R, scene.camera_from_robot.R));
  }
  EXPECT_GT(worst_paper, DegToRad(30));
  EXPECT_LT(worst, DegToRad(10));
}

// A coplanar points chart whose plane is not z = 0 takes the planar path in
// a frame fitted to its plane: the estimate is the one of the same board at
// z = 0, carried into the tilted frame.
TEST(InitialEstimate, TiltedPlanarPointsChartUsesItsOwnPlane) {
  const Scenario flat = sim::PaperScenario();
  Scenario tilted = flat;
  const Rigid world_from_board{RotationX(0.3) * RotationY(-0.2), Eigen::Vector3d(0.02, 0.01, 0.05)};
  tilted.scene.chart.type = Chart::Type::kPoints;
  for (const auto& p : flat.scene.chart.WorldPoints()) {
    tilted.scene.chart.points.push_back(world_from_board * p);
  }
  tilted.scene.base_from_world = flat.scene.base_from_world * world_from_board.Inverse();
  auto a = EstimateInitial(sim::ProjectViews(flat.scene, flat.poses, 0.0, 1));
  auto b = EstimateInitial(sim::ProjectViews(tilted.scene, tilted.poses, 0.0, 1));
  ASSERT_TRUE(a.ok() && b.ok());
  // Equal to the homographies' precision in the two plane frames (the
  // hand-eye rotation, from 5 degree motions, amplifies it); a wrong plane
  // frame would be off by degrees and centimetres.
  EXPECT_NEAR(b->intrinsics.ku, a->intrinsics.ku, 1e-3);
  const Rigid expected = a->camera_from_world * world_from_board.Inverse();
  EXPECT_LT(RotationError(b->camera_from_world.R, expected.R), 1e-6);
  EXPECT_LT((b->camera_from_world.t - expected.t).norm(), 5e-6);
  EXPECT_LT(RotationError(b->camera_from_robot.R, a->camera_from_robot.R), 1e-4);
}

TEST(InitialEstimate, NonCoplanarAveragesEquationNine) {
  const Scenario s = sim::NonCoplanarScenario();
  auto est = EstimateInitial(sim::ProjectViews(s.scene, s.poses, 0.0, 1));
  ASSERT_TRUE(est.ok()) << est.error().message;
  EXPECT_NEAR(est->intrinsics.ku, 1400, 1e-6);
  EXPECT_NEAR(est->intrinsics.v0, 480, 1e-6);
  EXPECT_LT(RotationError(est->camera_from_robot.R, s.scene.camera_from_robot.R), 1e-8);
  EXPECT_LT((est->camera_from_robot.t - s.scene.camera_from_robot.t).norm(), 1e-6);
}

TEST(InitialEstimate, RejectsDegenerateSequences) {
  const Scenario s = sim::PaperScenario();
  Problem two = sim::ProjectViews(s.scene, {s.poses[0], s.poses[1]}, 0.0, 1);
  auto e = EstimateInitial(two);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("at least 3 views"), std::string::npos);

  // Tilt, then tilt again: both axes are x.
  const auto pose = [](double pan, double tilt) {
    return BaseFromRobot(DegToRad(pan), DegToRad(tilt));
  };
  e = EstimateInitial(sim::ProjectViews(s.scene, {pose(0, 0), pose(0, 5), pose(0, 10)}, 0.0, 1));
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("parallel"), std::string::npos);

  e = EstimateInitial(sim::ProjectViews(s.scene, {pose(0, 0), pose(0, 0), pose(5, 0)}, 0.0, 1));
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("barely rotated between views 0 and 1"), std::string::npos);

  Problem few = sim::ProjectViews(s.scene, s.poses, 0.0, 1);
  few.views[2].world.resize(5);
  few.views[2].image.resize(5);
  e = EstimateInitial(few);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("view 2 has 5 points"), std::string::npos);
}

TEST(InitialEstimate, WarnsAboutSmallMotions) {
  const Scenario s = sim::PaperScenario();
  auto est =
      EstimateInitial(sim::ProjectViews(s.scene, sim::PaperSequence(0, 0, 2, 0.0072), 0.0, 1));
  ASSERT_TRUE(est.ok()) << est.error().message;
  ASSERT_FALSE(est->warnings.empty());
  EXPECT_NE(est->warnings[0].find("smaller than 3 degrees"), std::string::npos);
}

}  // namespace
}  // namespace pthead::calib
