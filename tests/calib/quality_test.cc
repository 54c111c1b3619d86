// The verdict (quality.h) on the simulated head's views: the paper's
// sequence usable, its distortion terms undetermined (opencv5) poor, a
// misfit (a doubled step) poor; each threshold moves the verdict.
#include "pthead/calib/quality.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

Solution SolvePaper(CameraModel model, std::uint64_t seed) {
  const sim::Scenario s = sim::PaperScenario();
  SolveOptions options;
  options.model = model;
  auto sol = Solve(sim::Observe(s, 0.02, seed), options);
  EXPECT_TRUE(sol.ok());
  return *sol;
}

bool Says(const Quality& q, const std::string& words) {
  return std::any_of(q.reasons.begin(), q.reasons.end(),
                     [&](const std::string& r) { return r.find(words) != std::string::npos; });
}

TEST(Quality, ThePapersSequenceIsUsableAndEachThresholdMovesTheVerdict) {
  const Solution sol = SolvePaper(CameraModel::kPinhole, 3);
  const ImageSize size = sim::PaperScenario().scene.image_size;
  const Quality q = AssessQuality(sol, size, QualityOptions{});
  EXPECT_EQ(q.verdict, "usable") << ::testing::PrintToString(q.reasons);
  EXPECT_TRUE(Says(q, "a point at 5 m is imaged within")) << ::testing::PrintToString(q.reasons);
  // Corners farther off than the centre, and a far point than the chart.
  for (size_t k = 1; k < 5; ++k) {
    EXPECT_GT(q.at_range_px[k], q.at_range_px[0]);
    EXPECT_GT(q.at_range_px[k], q.at_chart_px[k]);
  }
  EXPECT_GT(q.pointing_deg, 0);
  EXPECT_NEAR(q.chart_distance_m, sol.calibration.camera_from_world.t.norm(), 1e-12);
  QualityOptions loose;
  loose.good_px = 1e3;
  loose.poor_px = 1e4;
  loose.good_deg = 10;
  loose.poor_deg = 20;
  EXPECT_EQ(AssessQuality(sol, size, loose).verdict, "good");
  QualityOptions strict;
  strict.good_px = strict.poor_px = 0.01;
  EXPECT_EQ(AssessQuality(sol, size, strict).verdict, "poor");
  // A nearer range: a smaller projection error (the hand-eye part grows
  // with the range, the intrinsics' part does not shrink).
  QualityOptions near;
  near.range_m = 1;
  EXPECT_LE(AssessQuality(sol, size, near).at_range_px[1], q.at_range_px[1] * 1.0001);
}

// The report's map: the assessment's corner and centre figures, on a grid.
TEST(Quality, TheUncertaintyMapGrowsTowardsTheCorners) {
  const Solution sol = SolvePaper(CameraModel::kPinhole, 3);
  const ImageSize size = sim::PaperScenario().scene.image_size;
  const UncertaintyMap map = ProjectionUncertaintyMap(sol, size, 5, 8, 6);
  ASSERT_EQ(map.sigma.size(), 48u);
  const double corner = map.sigma[0], centre = map.sigma[3 * 8 + 4];
  EXPECT_GT(corner, centre);
  const Quality q = AssessQuality(sol, size, QualityOptions{});
  EXPECT_LT(corner, q.at_range_px[1]);  // a cell's centre is inside the corner
  EXPECT_GT(corner, q.at_range_px[0]);
  // Pointing: the assessment's figure is the largest of its 5 x 5 grid.
  const UncertaintyMap pointing = PointingUncertaintyMap(sol, QualityOptions{}, 5, 5);
  ASSERT_EQ(pointing.sigma.size(), 25u);
  EXPECT_DOUBLE_EQ(*std::max_element(pointing.sigma.begin(), pointing.sigma.end()), q.pointing_deg);
  Solution none = sol;
  none.has_stddev = false;
  EXPECT_TRUE(ProjectionUncertaintyMap(none, size, 5).sigma.empty());
}

TEST(Quality, DistortionTheViewsDoNotDetermineIsPoorAndNamed) {
  const Solution sol = SolvePaper(CameraModel::kOpenCV5, 4);
  const Quality q = AssessQuality(sol, sim::PaperScenario().scene.image_size, QualityOptions{});
  EXPECT_EQ(q.verdict, "poor");
  ASSERT_FALSE(q.undetermined.empty());
  EXPECT_TRUE(
      Says(q, ": not determined by these views; use planned views or fewer distortion terms"))
      << ::testing::PrintToString(q.reasons);
  const nlohmann::json j = ToJson(q);
  EXPECT_EQ(j["verdict"], "poor");
  EXPECT_EQ(j["projection_px_at_range"]["corners"].size(), 4u);
  EXPECT_EQ(j["range_m"], 5.0);
}

TEST(Quality, AModelThatDoesNotFitIsPoor) {
  const sim::Scenario s = sim::PaperScenario();
  Problem p = sim::ProjectViews(s.scene, s.poses, 0.05, 78);
  const std::vector<Rigid> doubled = sim::PaperSequence(0, 0, 10, 0.0072);
  for (size_t k = 0; k < p.views.size(); ++k) p.views[k].base_from_robot = doubled[k];
  auto sol = Solve(p, SolveOptions{});
  ASSERT_TRUE(sol.ok());
  ASSERT_TRUE(sol->report.misfit);
  const Quality q = AssessQuality(*sol, s.scene.image_size, QualityOptions{});
  EXPECT_EQ(q.verdict, "poor");
  EXPECT_TRUE(Says(q, "the model does not fit the views")) << ::testing::PrintToString(q.reasons);
}

TEST(Quality, TheRecordedOptionsAreReadBackAndMalformedOnesFallBack) {
  bool spans = false;
  QualityOptions o = QualityOptionsOf(
      ToJson(AssessQuality(SolvePaper(CameraModel::kPinhole, 3), {1280, 960}, QualityOptions{12})),
      &spans);
  EXPECT_TRUE(spans);
  EXPECT_EQ(o.range_m, 12);
  EXPECT_EQ(o.pan_min_deg, QualityOptions{}.pan_min_deg);
  o = QualityOptionsOf({{"range_m", -1}, {"pan_deg", {10, -10}}, {"tilt_deg", {"a", 2}}}, &spans);
  EXPECT_FALSE(spans);
  EXPECT_EQ(o.range_m, QualityOptions{}.range_m);
  EXPECT_EQ(o.pan_max_deg, QualityOptions{}.pan_max_deg);
  o = QualityOptionsOf({{"pan_deg", {-5, 5}}}, &spans);
  EXPECT_FALSE(spans);  // tilt missing
  EXPECT_EQ(o.pan_max_deg, 5);
  EXPECT_EQ(QualityOptionsOf(nullptr).range_m, QualityOptions{}.range_m);
}

}  // namespace
}  // namespace pthead::calib
