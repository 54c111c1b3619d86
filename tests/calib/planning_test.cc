// Planning views: the predicted uncertainty is the solver's own, honest
// against the spread over seeded solves, and a greedy plan of 8 views beats
// the paper's sequence by more than ten times.
#include "pthead/calib/planning.h"

#include <gtest/gtest.h>

#include <iostream>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

const PanTiltRange kRange{DegToRad(-180), DegToRad(180), DegToRad(-45), DegToRad(30)};

PointingModel TrueModel(const sim::Scenario& sc) {
  PointingModel m;
  m.calibration = sim::TruthOf(sc);
  m.view0 = sc.angles[0];
  return m;
}

// The RMS over seeded solves of `angles` of each estimate's error against
// the truth: ku and camera_from_robot's translation (norm, metres).
struct Spread {
  double ku = 0, t = 0;
};
Spread SpreadOver(const std::vector<PanTilt>& angles, double sigma, int runs) {
  const sim::Scenario sc =
      sim::PanTiltScenario("planned", sim::Scene{}, sim::SimPanTiltConfig{}, angles);
  const Calibration truth = sim::TruthOf(sc);
  Spread s;
  for (int r = 0; r < runs; ++r) {
    auto sol = Solve(sim::Observe(sc, sigma, 300 + static_cast<std::uint64_t>(r)), {});
    EXPECT_TRUE(sol.ok());
    if (!sol.ok()) return s;
    const double dku = sol->calibration.intrinsics.ku - truth.intrinsics.ku;
    s.ku += dku * dku / runs;
    s.t += (sol->calibration.camera_from_robot.t - truth.camera_from_robot.t).squaredNorm() / runs;
  }
  s.ku = std::sqrt(s.ku);
  s.t = std::sqrt(s.t);
  return s;
}

TEST(Planning, ThePredictionIsTheSolversOwnCovariance) {
  const sim::Scenario sc = sim::PaperScenario();
  auto predicted = PredictUncertainty(TrueModel(sc), sc.scene.chart, sc.angles, 0.1, {});
  ASSERT_TRUE(predicted.ok()) << predicted.error().message;
  SolveOptions known;
  known.image_sigma_px = 0.1;
  auto sol = Solve(sim::Observe(sc, 0.1, 1), known);
  ASSERT_TRUE(sol.ok());
  for (int i : {kKu, kKv, kU0, kV0}) {
    const auto at = static_cast<size_t>(i);
    EXPECT_NEAR(predicted->intrinsics[at], sol->stddev.intrinsics[at],
                0.05 * sol->stddev.intrinsics[at])
        << i;
  }
  EXPECT_NEAR(predicted->camera_from_robot_translation_m.norm(),
              sol->stddev.camera_from_robot_translation_m.norm(),
              0.05 * sol->stddev.camera_from_robot_translation_m.norm());
}

// The shipped simulated head's figures (issue 16): at 0.03 px, the paper's
// three views give sigma ku about 7.8 px and the hand-eye translation about
// 5.6 mm; eight planned views at least ten times less of each. Over 20
// seeded solves of each, the spread is within 25% of the prediction.
TEST(Planning, EightPlannedViewsBeatThePapersSequenceTenTimesAndThePredictionHolds) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  constexpr double kSigma = 0.03;
  auto paper = PredictUncertainty(model, sc.scene.chart, sc.angles, kSigma, {});
  ASSERT_TRUE(paper.ok());
  PlanRequest request;
  request.views = 8;
  request.range = kRange;
  request.start = sc.angles[0];
  request.image_sigma_px = kSigma;
  auto plan = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(plan.ok()) << plan.error().message;
  ASSERT_EQ(plan->angles.size(), 8u);
  const double paper_ku = paper->intrinsics[kKu], planned_ku = plan->predicted.intrinsics[kKu];
  const double paper_t = paper->camera_from_robot_translation_m.norm();
  const double planned_t = plan->predicted.camera_from_robot_translation_m.norm();
  std::cout << "predicted at " << kSigma << " px: paper sigma ku " << paper_ku << " px, t "
            << paper_t * 1e3 << " mm; planned 8 views ku " << planned_ku << " px, t "
            << planned_t * 1e3 << " mm\n";
  for (const PanTilt& a : plan->angles) {
    std::cout << "  pan " << RadToDeg(a.pan_rad) << " tilt " << RadToDeg(a.tilt_rad) << "\n";
  }
  EXPECT_LT(planned_ku, paper_ku / 10);
  EXPECT_LT(planned_t, paper_t / 10);
  const Spread paper_spread = SpreadOver(sc.angles, kSigma, 20);
  const Spread planned_spread = SpreadOver(plan->angles, kSigma, 20);
  std::cout << "achieved over 20 solves: paper ku " << paper_spread.ku << " px, t "
            << paper_spread.t * 1e3 << " mm; planned ku " << planned_spread.ku << " px, t "
            << planned_spread.t * 1e3 << " mm\n";
  EXPECT_NEAR(planned_spread.ku / planned_ku, 1.0, 0.25);
  EXPECT_NEAR(planned_spread.t / planned_t, 1.0, 0.25);
  EXPECT_NEAR(paper_spread.ku / paper_ku, 1.0, 0.25);
  EXPECT_NEAR(paper_spread.t / paper_t, 1.0, 0.25);
}

TEST(Planning, ObjectivesAndRefusals) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  EXPECT_EQ(ParseObjective("hand_eye"), Objective::kHandEye);
  EXPECT_EQ(ParseObjective("eye"), std::nullopt);
  PlanRequest request;
  request.views = 4;
  request.range = kRange;
  request.start = sc.angles[0];
  request.constraints.grid_deg = 1;  // a quarter of the candidates: quicker
  double ku[3], t[3];
  for (Objective o : {Objective::kBalanced, Objective::kHandEye, Objective::kIntrinsics}) {
    request.objective = o;
    auto plan = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
    ASSERT_TRUE(plan.ok()) << plan.error().message;
    ku[static_cast<int>(o)] = plan->predicted.intrinsics[kKu];
    t[static_cast<int>(o)] = plan->predicted.camera_from_robot_translation_m.norm();
  }
  // Each objective does at least as well on what it weighs as the other one.
  EXPECT_LE(ku[2], ku[1] * 1.0001);
  EXPECT_LE(t[1], t[2] * 1.0001);
  request.range = {0, DegToRad(1), 0, DegToRad(1)};
  request.views = 12;
  auto few = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_FALSE(few.ok());
  EXPECT_EQ(few.error().code, ErrorCode::kNotFound);
  request.views = 1;
  EXPECT_EQ(PlanViews(model, sc.scene.chart, sc.scene.image_size, request).error().code,
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
