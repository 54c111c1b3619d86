// Cross-validation (compare.h) on the simulated head's six-view sequence:
// independent calibrations of one head agree within their sigmas, while a
// camera moved on its mount, or a step size wrong in one of them, does not.
#include "pthead/calib/compare.h"

#include <gtest/gtest.h>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

constexpr double kNoisePx = 0.05;

Solution SolveSix(const sim::Scenario& s, std::uint64_t seed) {
  auto sol = Solve(sim::Observe(s, kNoisePx, seed), SolveOptions{});
  EXPECT_TRUE(sol.ok());
  return *sol;
}

TEST(Compare, IndependentCalibrationsOfOneHeadAreConsistent) {
  const sim::Scenario s = sim::SixViewScenario();
  const Solution a = SolveSix(s, 11), b = SolveSix(s, 12);
  auto c = CompareCalibrations(a, b, s.scene.image_size, CompareOptions{});
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_TRUE(c->consistent) << ::testing::PrintToString(c->reasons);
  EXPECT_LT(c->projection.factor, 2.0);
  EXPECT_LT(c->pointing.factor, 2.0);
  EXPECT_GT(c->projection.factor, 0.2);
  EXPECT_GT(c->pointing.factor, 0.2);
  EXPECT_GT(c->projection.dof, 0);
  EXPECT_GT(c->factor, 0.2);
  EXPECT_LT(c->factor, 2.0);
  EXPECT_GE(c->dof, std::max(c->projection.dof, c->pointing.dof));
  ASSERT_EQ(c->projection.difference.size(), 16u * 12u);
  ASSERT_EQ(c->pointing.difference.size(), 7u * 5u);
  EXPECT_GT(c->projection.predicted_rms, 0);
  // A calibration compared with itself differs by nothing.
  auto same = CompareCalibrations(a, a, s.scene.image_size, CompareOptions{});
  ASSERT_TRUE(same.ok());
  EXPECT_LT(same->projection.rms, 1e-9);
  EXPECT_LT(same->pointing.rms, 1e-9);
  EXPECT_LT(same->fitted_rotation_deg.norm(), 1e-9);
  const nlohmann::json j = ToJson(*c);
  EXPECT_EQ(j["verdict"], "consistent");
  EXPECT_EQ(j["projection"]["difference"].size(), 192u);
}

TEST(Compare, ACameraTurnedOnItsMountIsSeenInPointingNotInProjection) {
  const sim::Scenario s = sim::SixViewScenario();
  sim::Scenario moved = s;
  // Turned 0.2 degrees about its vertical axis, as by a knock.
  moved.scene.camera_from_robot.R = RotationY(DegToRad(0.2)) * moved.scene.camera_from_robot.R;
  moved = sim::PanTiltScenario("moved", moved.scene, sim::SimPanTiltConfig{}, moved.angles);
  const Solution a = SolveSix(s, 21), b = SolveSix(moved, 22);
  auto c = CompareCalibrations(a, b, s.scene.image_size, CompareOptions{});
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_FALSE(c->consistent);
  EXPECT_GT(c->pointing.factor, 3.0) << ::testing::PrintToString(c->reasons);
  EXPECT_LT(c->projection.factor, 2.0) << ::testing::PrintToString(c->reasons);
  EXPECT_NEAR(c->fitted_rotation_deg.norm(), 0.2, 0.05);
  EXPECT_NE(c->reasons[1].find("one of them is wrong"), std::string::npos);
}

TEST(Compare, AWrongStepSizeIsInconsistent) {
  const sim::Scenario s = sim::SixViewScenario();
  Problem p = sim::Observe(s, kNoisePx, 31);
  // The second calibration's unit steps 5% more than its driver believes.
  Problem wrong = sim::Observe(s, kNoisePx, 32);
  for (View& v : wrong.views) {
    v.pan_tilt->pan_rad /= 1.05;
    v.pan_tilt->tilt_rad /= 1.05;
    v.base_from_robot = BaseFromRobot(*v.pan_tilt, Kinematics{});
  }
  auto a = Solve(p, SolveOptions{});
  auto b = Solve(wrong, SolveOptions{});
  ASSERT_TRUE(a.ok() && b.ok());
  auto c = CompareCalibrations(*a, *b, s.scene.image_size, CompareOptions{});
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_FALSE(c->consistent) << ::testing::PrintToString(c->reasons);
  EXPECT_GT(c->factor, 3.0);
  EXPECT_GT(c->projection.factor, 2.0);
}

// A calibration's halves: its even and odd views solved apart agree; when
// the camera moved on its mount between its views, they do not, and the
// verdict is no better than usable, with the reason.
TEST(Compare, HalvesOfOneRunAgreeUnlessTheCameraMovedDuringIt) {
  const sim::Scenario s = sim::SixViewScenario();
  const Problem p = sim::Observe(s, kNoisePx, 51);
  auto halves = CompareHalves(p, SolveOptions{}, CompareOptions{});
  ASSERT_TRUE(halves.ok()) << halves.error().message;
  EXPECT_TRUE(halves->consistent) << ::testing::PrintToString(halves->reasons);
  const nlohmann::json j = HalvesToJson(halves);
  EXPECT_EQ(j["verdict"], "consistent");
  EXPECT_EQ(j["views"], "even and odd");
  EXPECT_FALSE(j["pointing"].contains("predicted"));
  Quality q;
  q.verdict = "good";
  WithHalves(*halves, &q);
  EXPECT_EQ(q.verdict, "good");

  sim::Scenario moved = s;
  moved.scene.camera_from_robot.R = RotationY(DegToRad(0.5)) * moved.scene.camera_from_robot.R;
  moved = sim::PanTiltScenario("moved", moved.scene, sim::SimPanTiltConfig{}, moved.angles);
  Problem knocked = p;
  const Problem after = sim::Observe(moved, kNoisePx, 52);
  for (size_t k = 1; k < knocked.views.size(); k += 2) knocked.views[k] = after.views[k];
  auto apart = CompareHalves(knocked, SolveOptions{}, CompareOptions{});
  ASSERT_TRUE(apart.ok()) << apart.error().message;
  EXPECT_FALSE(apart->consistent);
  WithHalves(*apart, &q);
  EXPECT_EQ(q.verdict, "usable");
  ASSERT_FALSE(q.reasons.empty());
  EXPECT_NE(q.reasons.back().find("its halves (the even and the odd views, solved apart) disagree"),
            std::string::npos);
  // Fewer than 6 views: not compared, and said why.
  Problem five = p;
  five.views.resize(5);
  auto none = CompareHalves(five, SolveOptions{}, CompareOptions{});
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(HalvesToJson(none)["verdict"], "not compared");
}

TEST(Compare, NeedsBothCovariancesAndOneImageSize) {
  const sim::Scenario s = sim::SixViewScenario();
  Solution a = SolveSix(s, 41);
  Solution none = a;
  none.has_stddev = false;
  auto c = CompareCalibrations(a, none, s.scene.image_size, CompareOptions{});
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.error().code, ErrorCode::kDegenerate);
  EXPECT_NE(c.error().message.find("second calibration has no covariance"), std::string::npos);
  CompareOptions bad;
  bad.range_m = 0;
  EXPECT_EQ(CompareCalibrations(a, a, s.scene.image_size, bad).error().code,
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
