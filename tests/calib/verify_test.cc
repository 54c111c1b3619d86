// Verifying a calibration on views it was not solved from: the planned poses
// see the whole chart, an accurate calibration meets its expected RMS, and a
// wrong step size or a moved camera does not.
#include "pthead/calib/verify.h"

#include <gtest/gtest.h>

#include <iostream>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

constexpr double kSigmaPx = 0.1;

// The checks of `scenario`'s views at `angles`, by the same head (or the
// head `seen_by` says), with noise.
std::vector<VerifyView> ViewsAt(const sim::Scenario& scenario, const std::vector<PanTilt>& angles,
                                std::uint64_t seed, const sim::Scene* seen_by = nullptr) {
  sim::SimPanTiltConfig head;  // the scenarios here are of ideal heads
  const sim::Scenario at =
      sim::PanTiltScenario("verify", seen_by ? *seen_by : scenario.scene, head, angles);
  const Problem p = sim::Observe(at, kSigmaPx, seed);
  std::vector<VerifyView> out;
  for (size_t k = 0; k < p.views.size(); ++k) {
    out.push_back({angles[k], p.views[k].world, p.views[k].image});
  }
  return out;
}

std::vector<PanTilt> UsedAngles(const Solution& s) {
  std::vector<PanTilt> out;
  for (const auto& a : s.pan_tilt) out.push_back(*a);
  return out;
}

TEST(VerifyPlan, PosesSeeTheWholeChartAreSpreadAndAvoidTheCalibrationsViews) {
  const sim::Scenario sc = sim::PaperScenario();
  const Calibration truth = sim::TruthOf(sc);
  PointingModel model;
  model.calibration = truth;
  model.view0 = sc.angles[0];
  PlanOptions options;
  options.views = 6;
  auto poses = PlanVerifyPoses(model, sc.scene.chart, sc.scene.image_size,
                               sim::RangeOf(sim::SimPanTiltConfig{}), sc.angles, options);
  ASSERT_TRUE(poses.ok()) << poses.error().message;
  ASSERT_EQ(poses->size(), 6U);
  const double margin = ViewConstraints().margin * 960;
  for (const PanTilt& p : *poses) {
    // The board's outer corners, one square beyond the inner ones.
    const Rigid camera_from_world =
        BaseFromCamera(truth, p).Inverse() * BaseFromWorld(model, truth);
    for (const Eigen::Vector3d& w :
         {Eigen::Vector3d(-0.025, -0.025, 0), Eigen::Vector3d(0.225, -0.025, 0),
          Eigen::Vector3d(0.225, 0.15, 0), Eigen::Vector3d(-0.025, 0.15, 0)}) {
      const Eigen::Vector2d px = Project(truth.intrinsics, camera_from_world * w);
      EXPECT_GE(px.x(), margin - 1e-9);
      EXPECT_GE(px.y(), margin - 1e-9);
      EXPECT_LE(px.x(), 1280 - margin + 1e-9);
      EXPECT_LE(px.y(), 960 - margin + 1e-9);
    }
    for (const PanTilt& u : sc.angles) {
      EXPECT_GE(RadToDeg(std::hypot(p.pan_rad - u.pan_rad, p.tilt_rad - u.tilt_rad)), 1.0);
    }
  }
  // Spread: the poses span most of the pan and tilt at which the chart is
  // in view (at 1 m, the image is about 50 by 38 degrees, the chart 14 by 10).
  double pan_lo = 1e9, pan_hi = -1e9, tilt_lo = 1e9, tilt_hi = -1e9;
  for (const PanTilt& p : *poses) {
    pan_lo = std::min(pan_lo, RadToDeg(p.pan_rad));
    pan_hi = std::max(pan_hi, RadToDeg(p.pan_rad));
    tilt_lo = std::min(tilt_lo, RadToDeg(p.tilt_rad));
    tilt_hi = std::max(tilt_hi, RadToDeg(p.tilt_rad));
  }
  EXPECT_GT(pan_hi - pan_lo, 20.0);
  EXPECT_GT(tilt_hi - tilt_lo, 15.0);
  // Within a narrow range only a few poses qualify.
  const PanTiltRange narrow{0, DegToRad(1), 0, DegToRad(1)};
  options.views = 10;
  auto few = PlanVerifyPoses(model, sc.scene.chart, sc.scene.image_size, narrow, {}, options);
  ASSERT_FALSE(few.ok());
  EXPECT_EQ(few.error().code, ErrorCode::kNotFound);
  EXPECT_NE(few.error().message.find("only 9 poses"), std::string::npos) << few.error().message;
}

// The expectation is honest: over 40 seeded calibrations of the paper's
// sequence, each verified on 4 planned views, the mean squared factor is 1
// within 5% and none is above 1.2; the RMS found against the RMS expected
// spreads more (the calibration's uncertainty, a few parameters drawn once,
// dominates it far from the calibration's views) but is 1 on average.
TEST(Verify, AnAccurateCalibrationMeetsItsExpectation) {
  const sim::Scenario sc = sim::PaperScenario();
  constexpr int kRuns = 40;
  double factor2 = 0, ratio2 = 0, worst = 0, calibration_part = 0;
  for (int r = 0; r < kRuns; ++r) {
    auto sol = Solve(sim::Observe(sc, kSigmaPx, 900 + static_cast<std::uint64_t>(r)), {});
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    const PointingModel model = PointingModelOf(*sol);
    auto poses = PlanVerifyPoses(model, sc.scene.chart, sc.scene.image_size,
                                 sim::RangeOf(sim::SimPanTiltConfig{}), UsedAngles(*sol), {});
    ASSERT_TRUE(poses.ok()) << poses.error().message;
    auto v = Verify(model, sol->report.image_sigma_px,
                    ViewsAt(sc, *poses, 7000 + static_cast<std::uint64_t>(r)));
    ASSERT_TRUE(v.ok()) << v.error().message;
    EXPECT_TRUE(v->ok) << "factor " << v->factor;
    EXPECT_NEAR(v->image_sigma_px, kSigmaPx, 0.03);
    factor2 += v->factor * v->factor / kRuns;
    ratio2 += v->rms_ratio * v->rms_ratio / kRuns;
    worst = std::max(worst, v->factor);
    for (const ViewCheck& c : v->views) calibration_part += c.calibration_px / (4.0 * kRuns);
  }
  std::cout << "mean factor^2 " << factor2 << ", worst factor " << worst
            << ", mean (rms/expected)^2 " << ratio2 << ", mean calibration part "
            << calibration_part << " px\n";
  EXPECT_NEAR(factor2, 1.0, 0.05);
  EXPECT_LT(worst, 1.2);
  EXPECT_NEAR(ratio2, 1.0, 0.25);
  EXPECT_GT(calibration_part, 0.2 * kSigmaPx);
}

TEST(Verify, AWrongStepSizeIsFlagged) {
  const sim::Scenario sc = sim::PaperScenario();
  // Solved as if each step were 5% larger than it is (2% is not seen: the
  // focal length and the chart's distance absorb most of it).
  Problem wrong = sim::Observe(sc, kSigmaPx, 5);
  for (View& v : wrong.views) {
    v.pan_tilt = PanTilt{1.05 * v.pan_tilt->pan_rad, 1.05 * v.pan_tilt->tilt_rad};
    v.base_from_robot = BaseFromRobot(v.pan_tilt->pan_rad, v.pan_tilt->tilt_rad);
  }
  auto sol = Solve(wrong, {});
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  const PointingModel model = PointingModelOf(*sol);
  auto poses = PlanVerifyPoses(model, sc.scene.chart, sc.scene.image_size,
                               sim::RangeOf(sim::SimPanTiltConfig{}), UsedAngles(*sol), {});
  ASSERT_TRUE(poses.ok()) << poses.error().message;
  // The unit's steps read with the same wrong size.
  std::vector<PanTilt> truly;
  for (const PanTilt& p : *poses) truly.push_back({p.pan_rad / 1.05, p.tilt_rad / 1.05});
  std::vector<VerifyView> views = ViewsAt(sc, truly, 6);
  for (size_t k = 0; k < views.size(); ++k) views[k].at = (*poses)[k];
  auto v = Verify(model, sol->report.image_sigma_px, views);
  ASSERT_TRUE(v.ok());
  std::cout << "wrong step: rms " << v->rms_px << " px, expected " << v->expected_rms_px
            << ", factor " << v->factor << "\n";
  EXPECT_FALSE(v->ok);
  EXPECT_GT(v->factor, 2.0);
  EXPECT_EQ(ToJson(*v)["verdict"], "worse_than_expected");
}

TEST(Verify, AMovedCameraIsFlagged) {
  const sim::Scenario sc = sim::PaperScenario();
  auto sol = Solve(sim::Observe(sc, kSigmaPx, 8), {});
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  const PointingModel model = PointingModelOf(*sol);
  auto poses = PlanVerifyPoses(model, sc.scene.chart, sc.scene.image_size,
                               sim::RangeOf(sim::SimPanTiltConfig{}), UsedAngles(*sol), {});
  ASSERT_TRUE(poses.ok());
  // Knocked by a tenth of a degree about x after the calibration.
  sim::Scene knocked = sc.scene;
  knocked.camera_from_robot.R = RotationX(DegToRad(0.1)) * knocked.camera_from_robot.R;
  auto v = Verify(model, sol->report.image_sigma_px, ViewsAt(sc, *poses, 9, &knocked));
  ASSERT_TRUE(v.ok());
  std::cout << "moved camera: rms " << v->rms_px << " px, factor " << v->factor << "\n";
  EXPECT_FALSE(v->ok);
  EXPECT_GT(v->rms_px, 2.0);  // 0.1 degree at 1400 px a radian
  const nlohmann::json j = ToJson(*v);
  ASSERT_EQ(j["views"].size(), 4U);
  EXPECT_EQ(j["views"][0]["points"], 54);
}

TEST(Verify, RefusesViewsWithoutPoints) {
  PointingModel model;
  EXPECT_FALSE(Verify(model, 0.1, {}).ok());
  VerifyView empty;
  EXPECT_EQ(Verify(model, 0.1, {empty}).error().code, ErrorCode::kInvalidArgument);
  VerifyView odd{{}, {Eigen::Vector3d::Zero()}, {}};
  EXPECT_NE(Verify(model, 0.1, {odd}).error().message.find("0 points found for 1"),
            std::string::npos);
  EXPECT_FALSE(Verify(model, -1, {odd}).ok());
}

}  // namespace
}  // namespace pthead::calib
