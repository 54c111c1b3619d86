#include "pthead/calib/solver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "pthead/calib/detect.h"
#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

using sim::Scenario;

// |a - b| <= rel * max(|b|, floor): "equal to 1e-6 relative", with a floor
// for parameters whose value is near zero.
void ExpectNear(double a, double b, double rel, double floor, const std::string& what) {
  EXPECT_LE(std::abs(a - b), rel * std::max(std::abs(b), floor))
      << what << ": " << a << " vs " << b;
}

void ExpectSameOptimum(const Calibration& a, const Calibration& b, double rel) {
  const auto ia = a.intrinsics.ToArray(), ib = b.intrinsics.ToArray();
  for (int i = 0; i < kNumIntrinsics; ++i) {
    ExpectNear(ia[static_cast<size_t>(i)], ib[static_cast<size_t>(i)], rel,
               i < kSkewIdx ? 1.0 : 0.01, "intrinsic " + std::to_string(i));
  }
  EXPECT_LE(RotationAngle(a.camera_from_robot.R.transpose() * b.camera_from_robot.R), rel);
  EXPECT_LE(RotationAngle(a.camera_from_world.R.transpose() * b.camera_from_world.R), rel);
  for (int i = 0; i < 3; ++i) {
    ExpectNear(a.camera_from_robot.t(i), b.camera_from_robot.t(i), rel, 0.1, "camera_from_robot.t");
    ExpectNear(a.camera_from_world.t(i), b.camera_from_world.t(i), rel, 0.1, "camera_from_world.t");
  }
}

struct Case {
  std::string name;
  Scenario scenario;
  CameraModel model;
};

std::vector<Case> Cases() {
  // Distortion needs a chart that reaches into the image's corners.
  Scenario radial = sim::PaperScenario();
  radial.scene.chart.square_size_m = 0.08;
  radial.scene.base_from_world.t = Eigen::Vector3d(-0.32, -0.2, 1.0);
  radial.scene.intrinsics.distortion = {-0.12, 0.05, 0, 0, 0};
  Scenario brown = sim::SixViewScenario();
  brown.scene.chart.square_size_m = 0.06;
  brown.scene.base_from_world.t = Eigen::Vector3d(-0.24, -0.15, 1.0);
  brown.scene.intrinsics.distortion = {-0.2, 0.1, 0.001, -0.0008, -0.02};
  Scenario skewed = sim::SixViewScenario();
  skewed.scene.intrinsics.skew = 1.5;
  Scenario tilted = sim::PaperScenario();
  tilted.scene.camera_from_robot.R = RotationFromVector(Eigen::Vector3d(0.05, -0.3, 0.02));
  tilted.scene.base_from_world = {RotationY(DegToRad(-15)), Eigen::Vector3d(0.15, -0.07, 1.0)};
  return {{"paper", sim::PaperScenario(), CameraModel::kPinhole},
          {"paper-rotated-mount", tilted, CameraModel::kPinhole},
          {"six-view", sim::SixViewScenario(), CameraModel::kPinhole},
          {"non-coplanar", sim::NonCoplanarScenario(), CameraModel::kPinhole},
          {"paper-radial2", radial, CameraModel::kRadial2},
          {"six-view-opencv5", brown, CameraModel::kOpenCV5},
          {"six-view-skew", skewed, CameraModel::kSkew}};
}

// The issue's bar: LM from the closed-form start lands where it lands when
// started at the ground truth, to 1e-6 relative, on every case.
TEST(Lm, ReachesTheOptimumFromTheClosedFormStart) {
  for (const Case& c : Cases()) {
    SCOPED_TRACE(c.name);
    const Problem p = sim::ProjectViews(c.scenario.scene, c.scenario.poses, 0.5, 42);
    SolveOptions o;
    o.model = c.model;
    auto from_closed_form = Solve(p, o);
    ASSERT_TRUE(from_closed_form.ok()) << from_closed_form.error().message;
    auto from_truth = Refine(p, sim::TruthOf(c.scenario), o);
    ASSERT_TRUE(from_truth.ok()) << from_truth.error().message;
    ExpectSameOptimum(from_closed_form->calibration, from_truth->calibration, 1e-6);
    // RMS is per point: sqrt(2) sigma for sigma on u and v.
    EXPECT_NEAR(from_closed_form->report.rms_px, 0.5 * std::sqrt(2.0), 0.1);
  }
}

TEST(Lm, RecoversTheTruthWithoutNoise) {
  for (const Case& c : Cases()) {
    SCOPED_TRACE(c.name);
    const Problem p = sim::ProjectViews(c.scenario.scene, c.scenario.poses, 0.0, 1);
    SolveOptions o;
    o.model = c.model;
    auto s = Solve(p, o);
    ASSERT_TRUE(s.ok()) << s.error().message;
    ExpectSameOptimum(s->calibration, sim::TruthOf(c.scenario), 1e-6);
    EXPECT_LT(s->report.rms_px, 1e-6);
  }
}

TEST(Lm, ReportsPerViewRmsAndTheInitialEstimate) {
  const Scenario s = sim::PaperScenario();
  auto sol = Solve(sim::ProjectViews(s.scene, s.poses, 0.5, 5), SolveOptions{});
  ASSERT_TRUE(sol.ok());
  ASSERT_EQ(sol->report.per_view_rms_px.size(), 3u);
  for (double r : sol->report.per_view_rms_px) EXPECT_NEAR(r, 0.5 * std::sqrt(2.0), 0.15);
  EXPECT_GT(sol->report.initial_rms_px, sol->report.rms_px);
  EXPECT_GT(sol->report.iterations, 0);
  EXPECT_TRUE(sol->has_stddev);
  EXPECT_EQ(sol->method, Method::kLm);
}

TEST(ClosedForm, ReturnsTheInitialEstimateUnrefined) {
  const Scenario s = sim::PaperScenario();
  SolveOptions o;
  o.method = Method::kClosedForm;
  auto sol = Solve(sim::ProjectViews(s.scene, s.poses, 0.5, 5), o);
  ASSERT_TRUE(sol.ok());
  EXPECT_EQ(sol->calibration.intrinsics.ku, sol->initial.intrinsics.ku);
  EXPECT_NEAR(sol->report.rms_px, sol->report.initial_rms_px, 1e-9 * sol->report.rms_px);
}

TEST(Ea, IsSeededAndApproachesTheLmOptimum) {
  const Scenario s = sim::PaperScenario();
  const Problem p = sim::ProjectViews(s.scene, s.poses, 0.5, 9);
  SolveOptions ea;
  ea.method = Method::kEa;
  auto a = Solve(p, ea), b = Solve(p, ea);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->calibration.intrinsics.ku, b->calibration.intrinsics.ku);  // reproducible
  EXPECT_EQ(a->report.iterations, b->report.iterations);
  ea.ea.seed = 2;
  auto c = Solve(p, ea);
  ASSERT_TRUE(c.ok());
  EXPECT_NE(a->calibration.intrinsics.ku, c->calibration.intrinsics.ku);

  auto lm = Solve(p, SolveOptions{});
  ASSERT_TRUE(lm.ok());
  EXPECT_LT(a->report.rms_px, a->report.initial_rms_px);
  EXPECT_GE(a->report.rms_px, lm->report.rms_px * (1 - 1e-9));  // LM is the optimum
  EXPECT_LT(a->report.rms_px, lm->report.rms_px * 1.05);
  EXPECT_NE(a->report.termination.find("generations"), std::string::npos);
}

TEST(Options, AreValidated) {
  SolveOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.ea.population = 1;
  const Status population = o.Validate();
  ASSERT_FALSE(population.ok());
  EXPECT_EQ(population.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(population.error().message.find("population"), std::string::npos);
  o = SolveOptions{};
  o.pose_prior.translation_m = 0;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_EQ(ParseMethod("ea"), Method::kEa);
  EXPECT_EQ(ParseMethod("closed-form"), Method::kClosedForm);
  EXPECT_FALSE(ParseMethod("gauss-newton").has_value());
}

// Each estimate and its reported sigma, in the same order: the intrinsics,
// camera_from_robot (small rotations about the robot's axes, degrees, and
// translation), camera_from_world (the same about the world's), and with the
// axes kinematics the skew (degrees) and offset.
struct Estimates {
  std::vector<double> value, sigma;
  std::vector<std::string> names;
};
Estimates EstimatesOf(const Solution& sol, const Calibration& truth) {
  const auto& c = sol.calibration;
  const auto& u = sol.stddev;
  Estimates e;
  auto add = [&](const std::string& name, double v, double sd) {
    e.names.push_back(name);
    e.value.push_back(v);
    e.sigma.push_back(sd);
  };
  add("ku", c.intrinsics.ku, u.intrinsics[kKu]);
  add("kv", c.intrinsics.kv, u.intrinsics[kKv]);
  add("u0", c.intrinsics.u0, u.intrinsics[kU0]);
  add("v0", c.intrinsics.v0, u.intrinsics[kV0]);
  auto rigid = [&](const std::string& name, const Rigid& est, const Rigid& tru,
                   const Eigen::Vector3d& sr, const Eigen::Vector3d& st) {
    const Eigen::Vector3d drot = VectorFromRotation(tru.R.transpose() * est.R);
    for (int i = 0; i < 3; ++i) add(name + " rot " + "xyz"[i], RadToDeg(drot(i)), sr(i));
    for (int i = 0; i < 3; ++i) add(name + " t " + "xyz"[i], est.t(i), st(i));
  };
  rigid("camera_from_robot", c.camera_from_robot, truth.camera_from_robot,
        u.camera_from_robot_rotation_deg, u.camera_from_robot_translation_m);
  rigid("camera_from_world", c.camera_from_world, truth.camera_from_world,
        u.camera_from_world_rotation_deg, u.camera_from_world_translation_m);
  if (c.kinematics.model == KinematicsModel::kAxes) {
    add("axis skew", RadToDeg(c.kinematics.axis_skew_rad), u.axis_skew_deg);
    add("axis offset", c.kinematics.axis_offset_m, u.axis_offset_m);
  }
  return e;
}

// The reported sigmas are honest: over `runs` seeded runs the spread of
// each estimate is within 20% of its mean reported sigma.
void ExpectSigmasMatchTheSpread(const Scenario& s, double noise_px, const SolveOptions& options,
                                int runs) {
  const Calibration truth = sim::TruthOf(s);
  std::vector<Estimates> all;
  for (int r = 0; r < runs; ++r) {
    auto sol = Solve(sim::Observe(s, noise_px, 1000 + static_cast<uint64_t>(r)), options);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    ASSERT_TRUE(sol->has_stddev);
    all.push_back(EstimatesOf(*sol, truth));
  }
  for (size_t i = 0; i < all[0].value.size(); ++i) {
    double mean = 0, mean_sigma = 0;
    for (const auto& e : all) {
      mean += e.value[i] / runs;
      mean_sigma += e.sigma[i] / runs;
    }
    double var = 0;
    for (const auto& e : all) var += std::pow(e.value[i] - mean, 2) / (runs - 1);
    const double ratio = std::sqrt(var) / mean_sigma;
    EXPECT_GT(ratio, 0.8) << all[0].names[i];
    EXPECT_LT(ratio, 1.2) << all[0].names[i];
  }
}

TEST(Uncertainty, MatchesMonteCarloSpread) {
  SolveOptions options;
  options.kinematics = KinematicsModel::kIdeal;
  options.check_pose_fit = false;  // the spread is what is measured here
  ExpectSigmasMatchTheSpread(sim::SixViewScenario(), 0.5, options, 200);
}

// General robot poses are off by tenths of a degree and millimetres: a prior
// per view absorbs that, where trusting them exactly does not.
TEST(PosePrior, AbsorbsInaccurateGeneralPoses) {
  const Scenario s = sim::SixViewScenario();
  Problem p = sim::ProjectViews(s.scene, s.poses, 0.3, 77);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  for (auto& v : p.views) {
    const Eigen::Vector3d w(g(rng), g(rng), g(rng));
    const Eigen::Vector3d t(g(rng), g(rng), g(rng));
    v.base_from_robot = v.base_from_robot * Rigid{RotationFromVector(DegToRad(0.1) * w), 0.002 * t};
  }
  auto exact = Solve(p, SolveOptions{});
  ASSERT_TRUE(exact.ok());
  for (auto& v : p.views) v.pose_exact = false;
  auto prior = Solve(p, SolveOptions{});
  ASSERT_TRUE(prior.ok()) << prior.error().message;
  EXPECT_GT(exact->report.rms_px, 1.0);
  EXPECT_LT(prior->report.rms_px, 0.3 * std::sqrt(2.0) * 1.1);
  EXPECT_LT(std::abs(prior->calibration.intrinsics.ku - 1400),
            std::abs(exact->calibration.intrinsics.ku - 1400));
}

TEST(PosePrior, WarnsWhenPosesContradictTheImages) {
  const Scenario s = sim::SixViewScenario();
  Problem p = sim::ProjectViews(s.scene, s.poses, 0.3, 77);
  // A wrong convention: robot_from_base given where base_from_robot belongs.
  for (auto& v : p.views) v.base_from_robot = v.base_from_robot.Inverse();
  p.views[0].base_from_robot = p.views[0].base_from_robot.Inverse();
  auto sol = Solve(p, SolveOptions{});
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  bool warned = false;
  for (const auto& w : sol->report.warnings) warned |= w.find("disagree") != std::string::npos;
  EXPECT_TRUE(warned);
}

// Pan-tilt poses read with a doubled step (step_deg twice the unit's):
// every motion is taken for twice what it was. Each method warns, naming
// the step size, and says its sigmas assume a model that fits.
TEST(PosePrior, WarnsWhenPanTiltPosesAreWrongByTheirStep) {
  const Scenario s = sim::PaperScenario();
  constexpr double kNoise = 0.05;  // about what the detector reaches on sharp images
  Problem p = sim::ProjectViews(s.scene, s.poses, kNoise, 78);
  const std::vector<Rigid> doubled = sim::PaperSequence(0, 0, 10, 0.0072);
  for (size_t k = 0; k < p.views.size(); ++k) p.views[k].base_from_robot = doubled[k];
  for (Method method : {Method::kLm, Method::kEa, Method::kClosedForm}) {
    SolveOptions options;
    options.method = method;
    auto sol = Solve(p, options);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    std::string all;
    for (const auto& w : sol->report.warnings) all += w + "\n";
    EXPECT_NE(all.find("disagree"), std::string::npos)
        << ToString(method) << ": RMS " << sol->report.rms_px << " px, warnings:\n"
        << all;
    EXPECT_NE(all.find("step size"), std::string::npos) << all;
    EXPECT_NE(all.find("the sigmas assume a model that fits"), std::string::npos) << all;
  }
  SolveOptions known_noise;
  known_noise.image_sigma_px = kNoise * std::sqrt(2.0);
  auto noisy = Solve(p, known_noise);
  ASSERT_TRUE(noisy.ok());
  std::string all;
  for (const auto& w : noisy->report.warnings) all += w + "\n";
  EXPECT_NE(all.find("far above the image noise given (image_sigma_px 0.07"), std::string::npos)
      << all;
  // The same views with their true poses: no such warning, from any method
  // (a closed-form estimate, unrefined, fits each view worse than alone).
  Problem right = sim::ProjectViews(s.scene, s.poses, kNoise, 78);
  for (Method method : {Method::kLm, Method::kEa, Method::kClosedForm}) {
    SolveOptions options;
    options.method = method;
    auto sol = Solve(right, options);
    ASSERT_TRUE(sol.ok());
    for (const auto& w : sol->report.warnings) {
      EXPECT_EQ(w.find("disagree"), std::string::npos) << ToString(method) << ": " << w;
      EXPECT_EQ(w.find("pose convention"), std::string::npos) << ToString(method) << ": " << w;
    }
  }
}

// A head built to a tolerance (issue 14's third row): the tilt axis turned
// 0.3 degrees towards the pan axis and passing 10 mm from it (the 20 mm along
// the pan axis changes no image).
sim::SimPanTiltConfig SkewedHead() {
  sim::SimPanTiltConfig c;
  c.axis_skew_deg = 0.3;
  c.tilt_axis_offset_m = Eigen::Vector3d(0, 0.02, 0.01);
  return c;
}

TEST(Axes, RecoversTheSkewAndOffsetExactlyWithoutNoise) {
  for (const auto& angles : {sim::PaperAngles(0, 0, 5, 0.0072), sim::SixViewAngles()}) {
    const Scenario s = sim::PanTiltScenario("skewed", sim::Scene{}, SkewedHead(), angles);
    const Calibration truth = sim::TruthOf(s);
    EXPECT_NEAR(RadToDeg(truth.kinematics.axis_skew_rad), 0.3, 1e-12);
    EXPECT_NEAR(truth.kinematics.axis_offset_m, 0.01, 1e-12);
    for (Method method : {Method::kLm, Method::kEa}) {
      SCOPED_TRACE(std::to_string(angles.size()) + " views, " + std::string(ToString(method)));
      SolveOptions o;
      o.kinematics = KinematicsModel::kAxes;
      o.method = method;
      auto sol = Solve(sim::Observe(s, 0.0, 1), o);
      ASSERT_TRUE(sol.ok()) << sol.error().message;
      EXPECT_EQ(sol->calibration.kinematics.model, KinematicsModel::kAxes);
      if (method == Method::kLm) {
        ExpectSameOptimum(sol->calibration, truth, 1e-6);
        EXPECT_NEAR(sol->calibration.kinematics.axis_skew_rad, truth.kinematics.axis_skew_rad,
                    1e-9);
        EXPECT_NEAR(sol->calibration.kinematics.axis_offset_m, 0.01, 1e-8);
        EXPECT_LT(sol->report.rms_px, 1e-6);
      } else {  // the EA searches the skew and offset too: far better than zero
        EXPECT_NEAR(RadToDeg(sol->calibration.kinematics.axis_skew_rad), 0.3, 0.03);
        EXPECT_LT(sol->report.rms_px, 0.1 * sol->report.initial_rms_px);
      }
      EXPECT_TRUE(sol->report.warnings.empty()) << sol->report.warnings.front();
    }
  }
}

TEST(Axes, SigmasMatchTheMonteCarloSpreadOnTheSkewedHead) {
  SolveOptions options;
  options.kinematics = KinematicsModel::kAxes;
  options.check_pose_fit = false;
  ExpectSigmasMatchTheSpread(
      sim::PanTiltScenario("skewed", sim::Scene{}, SkewedHead(), sim::PaperAngles(0, 0, 5, 0.0072)),
      0.025, options, 200);
}

// Issue 14's table on rendered and detected images of the paper's sequence:
// with the axes kinematics ku and the hand-eye translation are within 3
// reported sigmas of the truth, and the skew and offset within 3 sigmas of
// the head's; with the ideal kinematics the imperfect heads are far off and
// the solver says why.
TEST(Axes, TheIssueTableWithTheAxesModel) {
  sim::SimPanTiltConfig tenth;
  tenth.axis_skew_deg = 0.1;
  for (const auto& head : {sim::SimPanTiltConfig{}, tenth, SkewedHead()}) {
    SCOPED_TRACE("skew " + std::to_string(head.axis_skew_deg));
    const Scenario s =
        sim::PanTiltScenario("head", sim::Scene{}, head, sim::PaperAngles(0, 0, 5, 0.0072));
    const Calibration truth = sim::TruthOf(s);
    sim::RenderOptions ro;
    ro.noise_sigma = 0.02;  // config/sim-head.json
    Problem p;
    p.image_size = s.scene.image_size;
    for (size_t k = 0; k < s.poses.size(); ++k) {
      ro.seed = 10 + k;
      auto img = sim::Render(s.scene, s.scene.CameraFromWorld(s.poses[k]), ro);
      ASSERT_TRUE(img.ok());
      auto corners = DetectChessboard(*img, 9, 6);
      ASSERT_TRUE(corners.ok()) << corners.error().message;
      View v;
      v.pan_tilt = s.angles[k];
      v.base_from_robot = BaseFromRobot(s.angles[k].pan_rad, s.angles[k].tilt_rad);
      v.world = s.scene.chart.WorldPoints();
      v.image = *corners;
      p.views.push_back(v);
    }
    SolveOptions with_axes;
    with_axes.kinematics = KinematicsModel::kAxes;
    auto axes = Solve(p, with_axes);
    ASSERT_TRUE(axes.ok()) << axes.error().message;
    const auto& c = axes->calibration;
    const auto& u = axes->stddev;
    EXPECT_LT(axes->report.rms_px, 0.04);
    EXPECT_TRUE(axes->report.warnings.empty()) << axes->report.warnings.front();
    EXPECT_LT(std::abs(c.intrinsics.ku - truth.intrinsics.ku), 3 * u.intrinsics[kKu]);
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(c.camera_from_robot.t(i) - truth.camera_from_robot.t(i)),
                3 * u.camera_from_robot_translation_m(i))
          << "t " << i;
    }
    EXPECT_LT(std::abs(RadToDeg(c.kinematics.axis_skew_rad - truth.kinematics.axis_skew_rad)),
              3 * u.axis_skew_deg);
    EXPECT_LT(std::abs(c.kinematics.axis_offset_m - truth.kinematics.axis_offset_m),
              3 * u.axis_offset_m);

    auto paper = Solve(p, SolveOptions{});  // the default: the ideal kinematics
    ASSERT_TRUE(paper.ok());
    std::string all;
    for (const auto& w : paper->report.warnings) all += w + "\n";
    if (head.axis_skew_deg == 0) {
      EXPECT_TRUE(all.empty()) << all;
    } else {
      EXPECT_GT(std::abs(paper->calibration.intrinsics.ku - truth.intrinsics.ku),
                5 * paper->stddev.intrinsics[kKu]);
      EXPECT_NE(all.find("the pan-tilt axes are not ideal"), std::string::npos) << all;
      EXPECT_NE(all.find("axes kinematics"), std::string::npos) << all;
    }
  }
}

TEST(Axes, NeedsTheAnglesOfEveryView) {
  const Scenario s = sim::PaperScenario();
  Problem p = sim::Observe(s, 0.1, 3);
  EXPECT_EQ(SolveOptions{}.kinematics, KinematicsModel::kIdeal);
  p.views[1].pan_tilt.reset();  // a general pose
  ASSERT_TRUE(Solve(p, SolveOptions{}).ok());
  SolveOptions axes;
  axes.kinematics = KinematicsModel::kAxes;
  auto sol = Solve(p, axes);
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(sol.error().message.find("view 1 has a general robot pose"), std::string::npos)
      << sol.error().message;
  EXPECT_EQ(ParseKinematicsModel("axes"), KinematicsModel::kAxes);
  EXPECT_EQ(ParseKinematicsModel("ideal"), KinematicsModel::kIdeal);
  EXPECT_FALSE(ParseKinematicsModel("real").has_value());
}

}  // namespace
}  // namespace pthead::calib
