#include "pthead/calib/solver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "pthead/sim/scenarios.h"

namespace pthead::calib {
namespace {

using sim::Scenario;

Calibration Truth(const Scenario& s) {
  return {s.scene.intrinsics, s.scene.camera_from_robot, s.scene.CameraFromWorld(s.poses[0])};
}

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

// The bar: LM from the closed-form start lands where it lands when
// started at the ground truth, to 1e-6 relative, on every case.
TEST(Lm, ReachesTheOptimumFromTheClosedFormStart) {
  for (const Case& c : Cases()) {
    SCOPED_TRACE(c.name);
    const Problem p = sim::ProjectViews(c.scenario.scene, c.scenario.poses, 0.5, 42);
    SolveOptions o;
    o.model = c.model;
    auto from_closed_form = Solve(p, o);
    ASSERT_TRUE(from_closed_form.ok()) << from_closed_form.error().message;
    auto from_truth = Refine(p, Truth(c.scenario), o);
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
    ExpectSameOptimum(s->calibration, Truth(c.scenario), 1e-6);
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
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.ea.population = 1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("population"), std::string::npos);
  o = SolveOptions{};
  o.pose_prior.translation_m = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(ParseMethod("ea"), Method::kEa);
  EXPECT_EQ(ParseMethod("closed-form"), Method::kClosedForm);
  EXPECT_FALSE(ParseMethod("gauss-newton").has_value());
}

// The reported sigmas are honest: over 200 seeded runs the spread of the
// estimates is within 20% of the mean reported sigma.
TEST(Uncertainty, MatchesMonteCarloSpread) {
  const Scenario s = sim::SixViewScenario();
  const Calibration truth = Truth(s);
  constexpr int kRuns = 200;
  std::vector<std::array<double, 10>> err(kRuns), sigma(kRuns);
  SolveOptions options;
  options.check_pose_fit = false;  // the spread is what is measured here
  for (int r = 0; r < kRuns; ++r) {
    auto sol =
        Solve(sim::ProjectViews(s.scene, s.poses, 0.5, 1000 + static_cast<uint64_t>(r)), options);
    ASSERT_TRUE(sol.ok());
    ASSERT_TRUE(sol->has_stddev);
    const auto& c = sol->calibration;
    const Eigen::Vector3d drot =
        VectorFromRotation(truth.camera_from_robot.R.transpose() * c.camera_from_robot.R);
    err[static_cast<size_t>(r)] = {c.intrinsics.ku,           c.intrinsics.kv,
                                   c.intrinsics.u0,           c.intrinsics.v0,
                                   RadToDeg(drot.x()),        RadToDeg(drot.y()),
                                   RadToDeg(drot.z()),        c.camera_from_robot.t.x(),
                                   c.camera_from_robot.t.y(), c.camera_from_robot.t.z()};
    const auto& u = sol->stddev;
    sigma[static_cast<size_t>(r)] = {u.intrinsics[kKu],
                                     u.intrinsics[kKv],
                                     u.intrinsics[kU0],
                                     u.intrinsics[kV0],
                                     u.camera_from_robot_rotation_deg.x(),
                                     u.camera_from_robot_rotation_deg.y(),
                                     u.camera_from_robot_rotation_deg.z(),
                                     u.camera_from_robot_translation_m.x(),
                                     u.camera_from_robot_translation_m.y(),
                                     u.camera_from_robot_translation_m.z()};
  }
  const char* names[] = {"ku", "kv", "u0", "v0", "rot x", "rot y", "rot z", "t x", "t y", "t z"};
  for (size_t i = 0; i < 10; ++i) {
    double mean = 0, mean_sigma = 0;
    for (int r = 0; r < kRuns; ++r) {
      mean += err[static_cast<size_t>(r)][i] / kRuns;
      mean_sigma += sigma[static_cast<size_t>(r)][i] / kRuns;
    }
    double var = 0;
    for (int r = 0; r < kRuns; ++r) {
      var += std::pow(err[static_cast<size_t>(r)][i] - mean, 2) / (kRuns - 1);
    }
    const double ratio = std::sqrt(var) / mean_sigma;
    EXPECT_GT(ratio, 0.8) << names[i];
    EXPECT_LT(ratio, 1.2) << names[i];
  }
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

}  // namespace
}  // namespace pthead::calib
