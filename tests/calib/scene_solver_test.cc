// The scene solver (scene_solver.h) on scene points of the simulated head's
// surroundings, imaged exactly with noise over a 5 x 5 grid of views over
// +-20 degrees: it finds the intrinsics and the camera's mounting from a
// start 2% and half a degree off, at 1 to 3 m where a camera turning about
// its own centre would be biased by pixels.
#include "pthead/calib/scene_solver.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <random>

#include "pthead/sim/surroundings.h"

namespace pthead::calib {
namespace {

const ImageSize kSceneSize{1280, 960};
const Intrinsics kSceneTruth{1400, 1400, 640, 480, 0, {}};

struct Truth {
  Rigid camera_from_robot;
  SceneProblem problem;
};

// Points where the middle view's and the corner views' rays meet the scene,
// each imaged in every view it falls in, with noise of sigma_px, on a head
// of `kinematics`; with track_sigma_px, each track's observations share
// one more error, e_pan pan / 20 deg + e_tilt tilt / 20 deg, each e of that
// sigma: a feature detector errs alike on the same patch, more as the
// rotation's warp of it grows away from the middle view, and a point's
// own unknowns cannot take that up; with angle_sigma_rad, each view is
// taken that far (one sigma, each axis) from the angles its steps say.
Truth Observed(const sim::Surroundings& scene, double sigma_px, std::uint64_t seed,
               const Kinematics& kinematics = {}, double track_sigma_px = 0,
               double angle_sigma_rad = 0) {
  Truth t;
  t.camera_from_robot = {RotationFromVector(Eigen::Vector3d(DegToRad(0.3), DegToRad(-0.4), 0.0)),
                         Eigen::Vector3d(0.0, 0.05, -0.03)};
  t.problem.image_size = kSceneSize;
  std::vector<Rigid> camera_from_base;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> angle_error(0, angle_sigma_rad);
  for (int r = -2; r <= 2; ++r) {
    for (int c = -2; c <= 2; ++c) {
      const PanTilt a{DegToRad(10.0 * c), DegToRad(10.0 * r)};
      t.problem.angles.push_back(a);
      const PanTilt truth{a.pan_rad + angle_error(rng), a.tilt_rad + angle_error(rng)};
      camera_from_base.push_back(t.camera_from_robot * BaseFromRobot(truth, kinematics).Inverse());
    }
  }
  std::uniform_real_distribution<double> u(0, kSceneSize.width), v(0, kSceneSize.height);
  std::normal_distribution<double> noise(0, sigma_px), shared(0, track_sigma_px);
  for (size_t from : {size_t{12}, size_t{0}, size_t{4}, size_t{20}, size_t{24}}) {
    for (int n = 0; n < 150; ++n) {
      const Eigen::Vector2d pixel{u(rng), v(rng)};  // braced: u first
      const auto seen = sim::SeenPoint(scene, kSceneTruth, camera_from_base[from], pixel);
      if (!seen) continue;
      const Eigen::Vector3d& point = *seen;
      std::vector<SceneObservation> track;
      const Eigen::Vector2d by_pan(shared(rng), shared(rng)), by_tilt(shared(rng), shared(rng));
      for (size_t k = 0; k < camera_from_base.size(); ++k) {
        const Eigen::Vector3d x = camera_from_base[k] * point;
        if (x.z() <= 0) continue;
        const Eigen::Vector2d q =
            Project(kSceneTruth, x) + Eigen::Vector2d(noise(rng), noise(rng)) +
            (by_pan * t.problem.angles[k].pan_rad + by_tilt * t.problem.angles[k].tilt_rad) /
                DegToRad(20);
        if (q.x() < 0 || q.y() < 0 || q.x() > kSceneSize.width || q.y() > kSceneSize.height)
          continue;
        track.push_back({static_cast<int>(k), q});
      }
      if (track.size() >= 2) t.problem.tracks.push_back(track);
    }
  }
  return t;
}

// The solve's start: the truth's intrinsics with ku and kv scaled, the
// mounting's rotation not known (the identity), the offset's length known,
// every point at depth_m.
SceneSolveOptions StartFrom(const Truth& t, double ku_scale, double kv_scale, double depth_m) {
  SceneSolveOptions o;
  o.start = kSceneTruth;
  o.start.ku *= ku_scale;
  o.start.kv *= kv_scale;
  o.camera_from_robot = {Eigen::Matrix3d::Identity(), t.camera_from_robot.t};
  o.offset_m = t.camera_from_robot.t.norm();
  o.start_depth_m = depth_m;
  return o;
}

TEST(SceneSolver, FindsTheIntrinsicsAndTheMountingNearAndFar) {
  for (const bool far : {false, true}) {
    const sim::Surroundings scene = far ? sim::FarSurroundings(1) : sim::NearSurroundings(1);
    const Truth t = Observed(scene, 0.3, far ? 2 : 1);
    SceneSolveOptions o;
    o.start = kSceneTruth;
    o.start.ku *= 1.02;
    o.start.kv *= 0.98;
    o.start.u0 += 10;
    o.start.v0 -= 10;
    o.camera_from_robot = {Eigen::Matrix3d::Identity(), t.camera_from_robot.t};
    o.offset_m = t.camera_from_robot.t.norm();
    o.start_depth_m = far ? 10 : 2;
    auto s = SolveScene(t.problem, o);
    ASSERT_TRUE(s.ok()) << s.error().message;
    const double mount_deg =
        RadToDeg(RotationAngle(s->camera_from_robot.R * t.camera_from_robot.R.transpose()));
    std::cout << (far ? "far" : "near") << ": " << s->points << " points, " << s->observations
              << " observations, rms " << s->rms_px << " px, " << s->iterations
              << " iterations; ku " << s->intrinsics.ku << " kv " << s->intrinsics.kv << " u0 "
              << s->intrinsics.u0 << " v0 " << s->intrinsics.v0 << "; mounting off by " << mount_deg
              << " deg; sigmas " << s->sigma_intrinsics[0] << " " << s->sigma_intrinsics[1] << " "
              << s->sigma_intrinsics[2] << " " << s->sigma_intrinsics[3] << " px, rotation "
              << s->sigma_rotation_deg.transpose() << " deg" << std::endl;
    // The errors within 4 of their sigmas.
    const double errors[4] = {s->intrinsics.ku - kSceneTruth.ku, s->intrinsics.kv - kSceneTruth.kv,
                              s->intrinsics.u0 - kSceneTruth.u0, s->intrinsics.v0 - kSceneTruth.v0};
    for (size_t i = 0; i < 4; ++i) {
      EXPECT_GT(s->sigma_intrinsics[i], 0.01) << i;
      EXPECT_LT(s->sigma_intrinsics[i], 1.0) << i;
      EXPECT_LT(std::abs(errors[i]), 4 * s->sigma_intrinsics[i]) << i;
    }
    EXPECT_NEAR(s->intrinsics.ku, kSceneTruth.ku, 1.0);
    EXPECT_NEAR(s->intrinsics.kv, kSceneTruth.kv, 1.0);
    EXPECT_NEAR(s->intrinsics.u0, kSceneTruth.u0, 1.0);
    EXPECT_NEAR(s->intrinsics.v0, kSceneTruth.v0, 1.0);
    EXPECT_LT(mount_deg, 0.03);
    EXPECT_NEAR(s->rms_px, 0.3 * std::sqrt(2.0), 0.1);
    // The offset's direction, its length held.
    EXPECT_LT((s->camera_from_robot.t - t.camera_from_robot.t).norm(), 0.01);
  }
}

// Honest sigmas: over seeds, the errors of ku, kv, u0 and v0 divided by
// their sigmas have an RMS near 1, with independent noise and with noise
// that each track's observations share (a model of independent pixel
// noise at the residuals' sigma gives 2 sigmas there: see
// CameraCovariance), and with the angles off as the encoder's prior says.
TEST(SceneSolver, ItsSigmasMatchTheSpreadOverSeedsWhenTheErrorsFollowTheTrack) {
  for (const double track_sigma_px : {0.0, 0.3}) {
    double z2 = 0;
    int n = 0;
    for (std::uint64_t seed = 1; seed <= 6; ++seed) {
      const SceneSolveOptions defaults;
      const Truth t = Observed(sim::FarSurroundings(seed), 0.1, seed, {}, track_sigma_px,
                               defaults.encoder_sigma_rad);
      SceneSolveOptions o;
      o.start = kSceneTruth;
      o.camera_from_robot = {Eigen::Matrix3d::Identity(), t.camera_from_robot.t};
      o.offset_m = t.camera_from_robot.t.norm();
      o.start_depth_m = 10;
      auto s = SolveScene(t.problem, o);
      ASSERT_TRUE(s.ok()) << s.error().message;
      const double errors[4] = {
          s->intrinsics.ku - kSceneTruth.ku, s->intrinsics.kv - kSceneTruth.kv,
          s->intrinsics.u0 - kSceneTruth.u0, s->intrinsics.v0 - kSceneTruth.v0};
      for (size_t i = 0; i < 4; ++i) {
        const double z = errors[i] / s->sigma_intrinsics[i];
        z2 += z * z;
        ++n;
      }
    }
    const double rms_z = std::sqrt(z2 / n);
    std::cout << "track sigma " << track_sigma_px << " px: the errors' RMS " << rms_z
              << " sigmas over " << n << std::endl;
    EXPECT_GT(rms_z, 0.6) << track_sigma_px;
    EXPECT_LT(rms_z, 1.5) << track_sigma_px;
  }
}

// A head built to a tolerance: the tilt axis skewed 0.1 degree and 3 mm
// off the pan axis. The ideal kinematics takes the skew into the
// intrinsics; `axes` finds it within 3 sigmas, and the intrinsics with it.
TEST(SceneSolver, FindsASkewedTiltAxisWithTheAxesKinematics) {
  const Kinematics truth{KinematicsModel::kAxes, DegToRad(0.1), 0.003};
  const Truth t = Observed(sim::NearSurroundings(1), 0.3, 1, truth);
  SceneSolveOptions o = StartFrom(t, 1.02, 0.98, 2);
  auto ideal = SolveScene(t.problem, o);
  ASSERT_TRUE(ideal.ok()) << ideal.error().message;
  o.kinematics.model = KinematicsModel::kAxes;
  auto axes = SolveScene(t.problem, o);
  ASSERT_TRUE(axes.ok()) << axes.error().message;
  ASSERT_EQ(axes->covariance.matrix.rows(), 12);
  EXPECT_EQ(axes->covariance.parameters.back(), "axis_offset");
  const double skew_sigma = std::sqrt(axes->covariance.matrix(10, 10));
  const double offset_sigma = std::sqrt(axes->covariance.matrix(11, 11));
  std::cout << "ideal: ku " << ideal->intrinsics.ku << " kv " << ideal->intrinsics.kv << " u0 "
            << ideal->intrinsics.u0 << " v0 " << ideal->intrinsics.v0 << ", rms " << ideal->rms_px
            << "; axes: ku " << axes->intrinsics.ku << " kv " << axes->intrinsics.kv << " u0 "
            << axes->intrinsics.u0 << " v0 " << axes->intrinsics.v0 << ", rms " << axes->rms_px
            << ", skew " << RadToDeg(axes->kinematics.axis_skew_rad) << " +- "
            << RadToDeg(skew_sigma) << " deg, offset " << axes->kinematics.axis_offset_m << " +- "
            << offset_sigma << " m" << std::endl;
  EXPECT_NEAR(axes->kinematics.axis_skew_rad, truth.axis_skew_rad, 3 * skew_sigma);
  EXPECT_NEAR(axes->kinematics.axis_offset_m, truth.axis_offset_m, 3 * offset_sigma);
  const double errors[4] = {
      axes->intrinsics.ku - kSceneTruth.ku, axes->intrinsics.kv - kSceneTruth.kv,
      axes->intrinsics.u0 - kSceneTruth.u0, axes->intrinsics.v0 - kSceneTruth.v0};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_LT(std::abs(errors[i]), 4 * axes->sigma_intrinsics[i]) << i;
    EXPECT_LT(std::abs(errors[i]), 0.5) << i;
  }
}

// A fifth of the points slide sideways, 0.25 px a view in the order the
// views are taken: each view's observation of them fits within the robust
// loss' scale (a track within a row looks like parallax), but their tracks
// as a whole do not. Kept, they pull ku by 4.7 sigmas; dropped as misfits,
// ku, kv, u0 and v0 land within 3 sigmas (1.5), and few static tracks go
// with them (none went with every point standing still).
TEST(SceneSolver, DropsTheTracksOfPointsThatMoveBetweenViews) {
  constexpr double kSlidePx = 0.25;
  Truth t = Observed(sim::NearSurroundings(2), 0.1, 2);
  std::mt19937_64 rng(11);
  std::bernoulli_distribution moves(0.2);
  std::vector<bool> moved;
  for (auto& track : t.problem.tracks) {
    moved.push_back(moves(rng));
    if (!moved.back()) continue;
    for (SceneObservation& o : track) o.pixel.x() += kSlidePx * o.view;
  }
  const SceneSolveOptions o = StartFrom(t, 1.02, 1.02, 2);
  auto worst_z = [](const SceneSolution& s) {
    const double errors[4] = {s.intrinsics.ku - kSceneTruth.ku, s.intrinsics.kv - kSceneTruth.kv,
                              s.intrinsics.u0 - kSceneTruth.u0, s.intrinsics.v0 - kSceneTruth.v0};
    double z = 0;
    for (size_t i = 0; i < 4; ++i) z = std::max(z, std::abs(errors[i]) / s.sigma_intrinsics[i]);
    return z;
  };
  SceneSolveOptions kept = o;
  kept.misfit_rounds = 0;
  auto with_them = SolveScene(t.problem, kept);
  ASSERT_TRUE(with_them.ok()) << with_them.error().message;
  EXPECT_EQ(with_them->misfit_tracks, 0);
  auto s = SolveScene(t.problem, o);
  ASSERT_TRUE(s.ok()) << s.error().message;
  const auto moving = static_cast<int>(std::count(moved.begin(), moved.end(), true));
  const int tracks = static_cast<int>(moved.size());
  std::cout << moving << " of " << tracks << " tracks moving; kept, ku is off by "
            << with_them->intrinsics.ku - kSceneTruth.ku << " px (" << worst_z(*with_them)
            << " sigmas at worst); " << s->misfit_tracks << " dropped, ku off by "
            << s->intrinsics.ku - kSceneTruth.ku << " px (" << worst_z(*s) << " sigmas at worst)"
            << std::endl;
  EXPECT_GT(worst_z(*with_them), 4);
  EXPECT_LT(worst_z(*s), 3);
  EXPECT_GT(s->misfit_tracks, 0.8 * moving);
  EXPECT_LT(s->misfit_tracks, moving + 0.02 * (tracks - moving));
  EXPECT_EQ(s->points, tracks - s->misfit_tracks);
}

TEST(SceneSolver, RefusesTooFewPointsOrViewsWithTheReason) {
  const Truth t = Observed(sim::NearSurroundings(1), 0.3, 3);
  SceneProblem few = t.problem;
  few.tracks.resize(5);
  SceneSolveOptions o;
  o.start = kSceneTruth;
  auto s = SolveScene(few, o);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kDegenerate);
  EXPECT_NE(s.error().message.find("point the head at a textured, static scene"),
            std::string::npos);
  SceneProblem two = t.problem;
  two.angles.resize(2);
  EXPECT_EQ(SolveScene(two, o).error().code, ErrorCode::kInvalidArgument);
  SceneProblem twice = t.problem;
  twice.tracks[0].push_back(twice.tracks[0].front());
  EXPECT_EQ(SolveScene(twice, o).error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
