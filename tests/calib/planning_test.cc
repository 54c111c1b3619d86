// Planning views: the predicted uncertainty is the solver's own, honest
// against the spread over seeded solves, and a greedy plan of 8 views beats
// the paper's sequence by more than ten times.
#include "pthead/calib/planning.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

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

// A planner asks about thousands of views at once, taken in chunks on
// several threads: each view's information is its own whatever the chunk,
// and together they are the inverse of the solver's covariance.
TEST(Planning, ViewsInformationAddsUpToTheSolversCovariance) {
  std::vector<PanTilt> angles;
  for (int k = 0; k < 41; ++k) {  // across three chunks
    angles.push_back({DegToRad(-10 + 0.5 * k), DegToRad(k % 2 == 0 ? 3.0 : -4.0)});
  }
  const sim::Scenario sc =
      sim::PanTiltScenario("many", sim::Scene{}, sim::SimPanTiltConfig{}, angles);
  const Problem problem = sim::Observe(sc, 0, 1);
  const Calibration truth = sim::TruthOf(sc);
  auto info = InformationAt(problem, truth, {});
  ASSERT_TRUE(info.ok()) << info.error().message;
  ASSERT_EQ(info->per_view.size(), angles.size());
  auto u = UncertaintyAt(problem, truth, {}, 1.0);
  ASSERT_TRUE(u.ok()) << u.error().message;
  ASSERT_EQ(u->covariance.parameters, info->names);
  Eigen::MatrixXd sum =
      Eigen::MatrixXd::Zero(u->covariance.matrix.rows(), u->covariance.matrix.cols());
  for (const Eigen::MatrixXd& m : info->per_view) sum += m;
  // The covariance's rotations are small rotations, the information's
  // rotation vectors: the variances of the rest do not depend on that.
  const Eigen::MatrixXd C = sum.inverse();
  int compared = 0;
  for (size_t i = 0; i < info->names.size(); ++i) {
    if (info->names[i].find(".r") != std::string::npos) continue;
    const auto at = static_cast<Eigen::Index>(i);
    EXPECT_NEAR(C(at, at), u->covariance.matrix(at, at), 1e-6 * u->covariance.matrix(at, at))
        << info->names[i];
    ++compared;
  }
  EXPECT_GE(compared, 10);
  // A view's information does not depend on the views beside it.
  Problem two;
  two.views = {problem.views[0], problem.views[37]};
  auto alone = InformationAt(two, truth, {});
  ASSERT_TRUE(alone.ok());
  EXPECT_LT((alone->per_view[1] - info->per_view[37]).norm(), 1e-9 * info->per_view[37].norm());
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
  request.range = sim::RangeOf(sim::SimPanTiltConfig{});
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
  request.range = sim::RangeOf(sim::SimPanTiltConfig{});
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

// A plan from candidates found once is the plan made from scratch, for
// each count of views and bound: the candidates do not depend on them.
TEST(Planning, PlansFromCandidatesFoundOnceAreThoseMadeAnew) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  PlanRequest request;
  request.range = sim::RangeOf(sim::SimPanTiltConfig{});
  request.start = sc.angles[0];
  request.constraints.grid_deg = 1;
  auto candidates = FindCandidates(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(candidates.ok()) << candidates.error().message;
  ASSERT_GT(candidates->poses.size(), 100u);
  EXPECT_EQ(candidates->poses[0].pan_rad, request.start.pan_rad);
  EXPECT_EQ(candidates->information.per_view.size(), candidates->poses.size());
  RunTiming timing;
  timing.pan = timing.tilt = {DegToRad(14.4), DegToRad(28.8)};
  timing.settle_s = 0.3;
  timing.frame_s = 1.0 / 30;
  for (int views : {4, 8}) {
    for (std::optional<double> bound : {std::optional<double>(), std::optional<double>(8.0)}) {
      request.views = views;
      request.timing = timing;
      request.max_seconds = bound;
      auto anew = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
      auto reused = PlanViews(model, sc.scene.chart, *candidates, request);
      ASSERT_TRUE(anew.ok() && reused.ok());
      ASSERT_EQ(reused->angles.size(), anew->angles.size());
      for (size_t k = 0; k < anew->angles.size(); ++k) {
        EXPECT_EQ(reused->angles[k].pan_rad, anew->angles[k].pan_rad);
        EXPECT_EQ(reused->angles[k].tilt_rad, anew->angles[k].tilt_rad);
      }
      EXPECT_EQ(reused->predicted.intrinsics[kKu], anew->predicted.intrinsics[kKu]);
    }
  }
  request.views = static_cast<int>(candidates->poses.size()) + 1;
  EXPECT_EQ(PlanViews(model, sc.scene.chart, *candidates, request).error().code,
            ErrorCode::kNotFound);
}

// The candidates lie on the grid through the start, so that runs from
// different starts image the chart at different sub-pixel offsets: the
// detector's error at a pose repeats (docs/calibration.md), and runs that
// revisit the same poses all share it.
TEST(Planning, TheGridPassesThroughTheStart) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  ViewConstraints grid;
  grid.grid_deg = 1;
  const PanTilt start{DegToRad(0.3), DegToRad(-0.2)};
  auto through = PosesSeeingTheChart(model, sc.scene.chart, sc.scene.image_size,
                                     sim::RangeOf(sim::SimPanTiltConfig{}), grid, start);
  auto corner = PosesSeeingTheChart(model, sc.scene.chart, sc.scene.image_size,
                                    sim::RangeOf(sim::SimPanTiltConfig{}), grid);
  ASSERT_TRUE(through.ok() && corner.ok());
  ASSERT_GT(through->size(), 100u);
  // On the grid through the start, and (for the low corner's, -180 and -45
  // degrees) through whole degrees.
  auto off_grid = [](double rad, double at_deg) {
    const double k = RadToDeg(rad) - at_deg;
    return std::abs(k - std::round(k));
  };
  for (const PanTilt& p : *through) {
    EXPECT_LT(off_grid(p.pan_rad, 0.3), 1e-6);
    EXPECT_LT(off_grid(p.tilt_rad, -0.2), 1e-6);
  }
  for (const PanTilt& p : *corner) {
    EXPECT_LT(off_grid(p.pan_rad, 0), 1e-6);
    EXPECT_LT(off_grid(p.tilt_rad, 0), 1e-6);
  }
  PlanRequest request;
  request.views = 4;
  request.range = sim::RangeOf(sim::SimPanTiltConfig{});
  request.start = start;
  request.constraints = grid;
  auto plan = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(plan.ok()) << plan.error().message;
  ASSERT_EQ(plan->angles.size(), 4u);
  EXPECT_EQ(plan->angles[0].pan_rad, start.pan_rad);
  for (const PanTilt& p : plan->angles) {
    EXPECT_LT(off_grid(p.pan_rad, 0.3), 1e-6);
    EXPECT_LT(off_grid(p.tilt_rad, -0.2), 1e-6);
  }
}

TEST(Planning, RunSecondsFollowTheTrapezoidalProfile) {
  const AxisDynamics axis{DegToRad(10), DegToRad(40)};  // cruise after 0.25 s and 1.25 degrees
  EXPECT_DOUBLE_EQ(MoveSeconds(0, axis), 0);
  EXPECT_NEAR(MoveSeconds(DegToRad(20), axis), 2.0 + 0.25, 1e-12);  // d/v + v/a
  EXPECT_NEAR(MoveSeconds(DegToRad(0.625), axis), 2 * std::sqrt(0.625 / 40.0), 1e-12);
  RunTiming t{axis, {DegToRad(5), DegToRad(40)}, 0.1, 0.05, 2, 0};
  // Pan 20 (2.25 s) with tilt 5 (1.125 s): the slower axis counts, both ways.
  const std::vector<PanTilt> there_and_back = {{0, 0}, {DegToRad(20), DegToRad(5)}};
  EXPECT_NEAR(RunSeconds(there_and_back, t), 0.1 + 2.25 + 0.1 + 0.1 + 2.25, 1e-12);
  // Reached from above on pan, with an approach: down past it, then up.
  t.approach_rad = DegToRad(1);
  const std::vector<PanTilt> down = {{DegToRad(20), 0}, {0, 0}};
  // View 0 is approached too: down 1 degree on both axes (tilt is the slower) and back.
  const double first = 2 * MoveSeconds(DegToRad(1), t.tilt) + 0.1;
  EXPECT_NEAR(RunSeconds(down, t),
              first + 0.1 + MoveSeconds(DegToRad(21), axis) + MoveSeconds(DegToRad(1), axis) + 0.1 +
                  0.1 + MoveSeconds(DegToRad(20), axis),
              1e-12);
  // A view's first frame may take longer than a period (exposure, delivery).
  EXPECT_NEAR(FramesSeconds(t), 0.1, 1e-12);
  t.first_frame_s = 0.07;
  EXPECT_NEAR(FramesSeconds(t), 0.07 + 0.05, 1e-12);
  t.first_frame_s = 0;
  // The finishing work overlaps the return: the longer of the two counts.
  t.approach_rad = 0;
  t.finish_s_per_view = 0.5;  // 1 s for the two views, against the 2.25 s return
  EXPECT_NEAR(RunSeconds(there_and_back, t), 0.1 + 2.25 + 0.1 + 0.1 + 2.25, 1e-12);
  t.finish_s_per_view = 1.5;  // 3 s
  EXPECT_NEAR(RunSeconds(there_and_back, t), 0.1 + 2.25 + 0.1 + 0.1 + 3, 1e-12);
}

TEST(Planning, OrderingShortensARunAndKeepsTheStartFirst) {
  const RunTiming t{{DegToRad(10), DegToRad(40)}, {DegToRad(10), DegToRad(40)}, 0.1, 0.03, 1, 0};
  std::vector<PanTilt> zigzag = {{0, 0}};
  for (int k : {3, -3, 2, -2, 1, -1}) zigzag.push_back({DegToRad(5.0 * k), 0});
  const std::vector<PanTilt> ordered = OrderForTime(zigzag, t);
  ASSERT_EQ(ordered.size(), zigzag.size());
  EXPECT_EQ(ordered[0].pan_rad, 0);
  EXPECT_LT(RunSeconds(ordered, t), 0.75 * RunSeconds(zigzag, t));
  // The same views.
  std::vector<double> a, b;
  for (const PanTilt& p : ordered) a.push_back(p.pan_rad);
  for (const PanTilt& p : zigzag) b.push_back(p.pan_rad);
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);
}

// 8 views on a 1 degree grid from the paper's start, timed as a unit of
// 10 degrees/s and 40 degrees/s^2 with a 200 ms settle, 30 frames a second.
PlanRequest TimedRequest(const sim::Scenario& sc) {
  PlanRequest request;
  request.views = 8;
  request.range = sim::RangeOf(sim::SimPanTiltConfig{});
  request.start = sc.angles[0];
  request.constraints.grid_deg = 1;
  request.timing =
      RunTiming{{DegToRad(10), DegToRad(40)}, {DegToRad(10), DegToRad(40)}, 0.2, 1.0 / 30, 1, 0};
  return request;
}

TEST(Planning, MaxSecondsBoundsThePlan) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  PlanRequest request = TimedRequest(sc);
  auto free = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(free.ok()) << free.error().message;
  ASSERT_TRUE(free->seconds.has_value());
  EXPECT_EQ(free->angles.size(), 8U);
  // Within half the time, and within a quarter: a greedy choice that took
  // the far views first used the time up after them (no plan of 3 views
  // within a quarter); each pick now leaves time for the rest, and the best
  // of 3 to 8 views is kept.
  for (double f : {0.5, 0.25}) {
    request.max_seconds = f * *free->seconds;
    auto bounded = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
    ASSERT_TRUE(bounded.ok()) << bounded.error().message;
    EXPECT_LE(*bounded->seconds, *request.max_seconds);
    EXPECT_GE(bounded->angles.size(), 3U);
    EXPECT_GT(bounded->predicted.intrinsics[0], free->predicted.intrinsics[0]);
    std::cout << "8 views unbounded: " << *free->seconds << " s, sigma ku "
              << free->predicted.intrinsics[0] << " px; within " << *request.max_seconds
              << " s: " << bounded->angles.size() << " views, " << *bounded->seconds
              << " s, sigma ku " << bounded->predicted.intrinsics[0] << " px\n";
  }
  request.max_seconds = 0.1;
  auto none = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().message,
            "max_seconds 0.1 is too short for the 3 views a calibration needs");
}

// Within a bound, a frame more at a view costs a frame period and a view
// more a move and a settle: with the noise split into its fresh and
// repeating parts, the plan weighs both and takes frames where they buy
// more than views; where every frame repeats the last one's error, one.
TEST(Planning, TheBoundedPlanChoosesTheFramesAView) {
  const sim::Scenario sc = sim::PaperScenario();
  const PointingModel model = TrueModel(sc);
  PlanRequest request = TimedRequest(sc);
  request.max_seconds = 7;
  const FrameNoise noise{0.03, 0.01};
  request.image_sigma_px = noise.At(1);
  auto one = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(one.ok()) << one.error().message;
  EXPECT_EQ(one->frames, 1);
  request.frame_noise = noise;
  auto chosen = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(chosen.ok()) << chosen.error().message;
  std::cout << "within 7 s, one frame a view: " << one->angles.size() << " views, sigma ku "
            << one->predicted.intrinsics[0] << " px; frames chosen: " << chosen->angles.size()
            << " views of " << chosen->frames << " frames, sigma ku "
            << chosen->predicted.intrinsics[0] << " px, " << *chosen->seconds << " s\n";
  EXPECT_GT(chosen->frames, 1);
  EXPECT_LE(chosen->frames, request.max_frames);
  EXPECT_LE(*chosen->seconds, *request.max_seconds);
  EXPECT_DOUBLE_EQ(chosen->image_sigma_px, noise.At(chosen->frames));
  EXPECT_LT(chosen->predicted.intrinsics[0], 0.8 * one->predicted.intrinsics[0]);
  // Timed with its frames.
  RunTiming timing = *request.timing;
  timing.frames = chosen->frames;
  EXPECT_DOUBLE_EQ(*chosen->seconds, RunSeconds(chosen->angles, timing));
  // Nothing fresh to average: frames would only cost time.
  request.frame_noise = FrameNoise{0, 0.03};
  auto repeating = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(repeating.ok());
  EXPECT_EQ(repeating->frames, 1);
  // Unbounded, the frames are the timing's.
  request.max_seconds.reset();
  request.frame_noise = noise;
  request.timing->frames = 3;
  auto unbounded = PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
  ASSERT_TRUE(unbounded.ok());
  EXPECT_EQ(unbounded->frames, 3);
  EXPECT_DOUBLE_EQ(unbounded->image_sigma_px, request.image_sigma_px);
}

TEST(Planning, TheMarginIsMeasuredOnTheCapturedCorners) {
  const sim::Scenario sc = sim::PaperScenario();
  const Chart& chart = sc.scene.chart;
  const std::vector<Eigen::Vector3d> world = chart.WorldPoints();
  // Fronto-parallel, 4000 px a metre: a 25 mm square is 100 px, corner (0, 0) at (300, 150).
  std::vector<Eigen::Vector2d> corners;
  for (const Eigen::Vector3d& w : world)
    corners.emplace_back(300 + 4000 * w.x(), 150 + 4000 * w.y());
  // The outline is one square (100 px) outside the corners: left edge at 200.
  auto m = ChartMarginPx(chart, corners, {1280, 960});
  ASSERT_TRUE(m.ok()) << m.error().message;
  const double right = 1280 - (300 + 4000 * world.back().x() + 100);
  const double bottom = 960 - (150 + 4000 * world.back().y() + 100);
  EXPECT_NEAR(*m, std::min({200.0, 50.0, right, bottom}), 1e-4);
  corners.pop_back();
  EXPECT_EQ(ChartMarginPx(chart, corners, {1280, 960}).error().code, ErrorCode::kInvalidArgument);
}

// The margin grows with the estimate's error: from a rough estimate (the
// paper's sequence at 3 px of noise, a hundred times the shipped head's),
// some poses kept by the fixed margin alone put the true chart nearer the
// edge than that margin, or past it; with three sigmas of the predicted
// error added, none does. (At the shipped noise, and at ten times it, the
// estimate's error is too small for any pose to fall short.)
TEST(Planning, TheMarginCoversTheEstimatesError) {
  const sim::Scenario sc = sim::PaperScenario();
  const Chart& chart = sc.scene.chart;
  const Calibration truth = sim::TruthOf(sc);
  auto rough = Solve(sim::Observe(sc, 3.0, 7), {});
  ASSERT_TRUE(rough.ok()) << rough.error().message;
  const PointingModel model = PointingModelOf(*rough);
  ASSERT_FALSE(model.covariance.empty());
  const PanTiltRange range = sim::RangeOf(sim::SimPanTiltConfig{});
  ViewConstraints fixed;
  fixed.grid_deg = 1;
  fixed.margin_sigmas = 0;
  ViewConstraints covered = fixed;
  covered.margin_sigmas = 3;
  auto loose = PosesSeeingTheChart(model, chart, sc.scene.image_size, range, fixed);
  auto kept = PosesSeeingTheChart(model, chart, sc.scene.image_size, range, covered);
  ASSERT_TRUE(loose.ok() && kept.ok());
  ASSERT_GT(kept->size(), 50u);
  EXPECT_LT(kept->size(), loose->size());
  const double margin = fixed.margin * sc.scene.image_size.height;
  // How far inside the image the true chart is at a pose.
  const PointingModel true_model = TrueModel(sc);
  auto true_margin = [&](const PanTilt& p) {
    const Rigid camera_from_world =
        BaseFromCamera(truth, p).Inverse() * BaseFromWorld(true_model, truth);
    std::vector<Eigen::Vector2d> corners;
    for (const Eigen::Vector3d& w : chart.WorldPoints())
      corners.push_back(Project(truth.intrinsics, camera_from_world * w));
    auto m = ChartMarginPx(chart, corners, sc.scene.image_size);
    return m.ok() ? *m : -1e9;
  };
  int loose_short = 0, kept_short = 0;
  for (const PanTilt& p : *loose) loose_short += true_margin(p) < margin;
  for (const PanTilt& p : *kept) kept_short += true_margin(p) < margin;
  std::cout << loose->size() << " poses by the margin alone, " << loose_short
            << " of them short of it in truth; " << kept->size() << " with 3 sigmas, " << kept_short
            << " short\n";
  EXPECT_GT(loose_short, 10);
  EXPECT_EQ(kept_short, 0);
}

}  // namespace
}  // namespace pthead::calib
