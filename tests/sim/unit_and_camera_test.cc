// The simulated head: motion profiles, the unit's behaviour, and a camera
// whose queue goes stale and whose frames blur while the head moves.
#include <gtest/gtest.h>

#include <atomic>
#include <iostream>
#include <random>
#include <thread>

#include "pthead/calib/detect.h"
#include "pthead/sim/camera.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/scene.h"

namespace pthead::sim {
namespace {

using calib::Rigid;
using drivers::Steps;
constexpr std::int64_t kSecond = 1'000'000'000;

// A clock the test moves by hand.
struct FakeClock {
  std::shared_ptr<std::atomic<std::int64_t>> now =
      std::make_shared<std::atomic<std::int64_t>>(kSecond);
  void Advance(double seconds) { *now += static_cast<std::int64_t>(seconds * 1e9); }
  [[nodiscard]] SimPanTiltUnit::Clock Fn() const {
    return [n = now] { return n->load(); };
  }
  // A sleep that moves the clock instead of waiting.
  [[nodiscard]] SimCamera::SleepUntil Sleep() const {
    return [n = now](std::int64_t t) {
      if (t > n->load()) n->store(t);
    };
  }
};

TEST(Motion, TrapezoidAndTriangleFollowTheProfile) {
  const AxisProfile p{1000, 4000};  // cruise reached after 0.25 s and 125 steps
  const AxisMove far(0, 1000, p);
  EXPECT_NEAR(far.Duration(), 1000.0 / 1000 + 1000.0 / 4000, 1e-12);
  EXPECT_NEAR(far.PositionAt(0.25), 125, 1e-9);
  EXPECT_NEAR(far.PositionAt(0.5), 125 + 250, 1e-9);
  EXPECT_NEAR(far.PositionAt(far.Duration()), 1000, 1e-12);
  const AxisMove near(100, 0, p);  // triangular, backwards
  EXPECT_NEAR(near.Duration(), 2 * std::sqrt(100.0 / 4000), 1e-12);
  EXPECT_NEAR(near.PositionAt(near.Duration() / 2), 50, 1e-9);
  // A halt at cruise decelerates over v^2 / 2a = 125 steps.
  const AxisMove halt = far.HaltedAt(0.5);
  EXPECT_NEAR(halt.to(), 375 + 125, 1e-9);
  EXPECT_NEAR(halt.Duration(), 0.25, 1e-12);
}

TEST(SimPanTilt, MovesInStepsOnTheProfileAndReportsWhereItIs) {
  FakeClock clock;
  SimPanTiltConfig c;
  c.pan = {1000, 4000};
  c.tilt = {1000, 4000};
  SimPanTiltUnit unit(c, clock.Fn());
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({694, -694}).ok());
  clock.Advance(0.25);
  EXPECT_EQ(*unit.Position(), (Steps{125, -125}));
  clock.Advance(10);
  EXPECT_EQ(*unit.Position(), (Steps{694, -694}));
  // The true pose is the kinematics of conventions.md at the steps reached.
  EXPECT_TRUE(
      unit.TrueBaseFromRobot(*clock.now)
          .R.isApprox(
              calib::BaseFromRobot(calib::DegToRad(694 * 0.0072), calib::DegToRad(-694 * 0.0072)).R,
              1e-12));
  auto beyond = unit.MoveTo({40000, 0});
  ASSERT_FALSE(beyond.ok());
  EXPECT_EQ(beyond.error().code, ErrorCode::kLimit);
  EXPECT_NE(
      beyond.error().message.find("pan 40000 steps is outside the unit's limits -25000 to 25000"),
      std::string::npos)
      << beyond.error().message;
}

TEST(SimPanTilt, HaltStopsShortOnAWholeStep) {
  FakeClock clock;
  SimPanTiltConfig c;
  c.pan = {1000, 4000};
  SimPanTiltUnit unit(c, clock.Fn());
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({3000, 0}).ok());
  clock.Advance(0.5);  // at 375 steps, cruising
  ASSERT_TRUE(unit.Halt().ok());
  clock.Advance(5);
  EXPECT_EQ(unit.Position()->pan, 500);  // 375 + v^2 / 2a
}

TEST(SimPanTilt, RingsAfterAMoveUntilSettled) {
  FakeClock clock;
  SimPanTiltConfig c;
  SimPanTiltUnit unit(c, clock.Fn());
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({0, 694}).ok());
  const std::int64_t end = unit.MoveEndNs();
  EXPECT_FALSE(unit.SettledAt(end + 10'000'000));
  EXPECT_TRUE(unit.SettledAt(end + static_cast<std::int64_t>(c.settle_ms * 1e6)));
  const double ringing = calib::RadToDeg(
      calib::RotationAngle(unit.TrueBaseFromRobot(end + 20'000'000).R.transpose() *
                           calib::BaseFromRobot(0, calib::DegToRad(694 * 0.0072)).R));
  EXPECT_GT(ringing, 0.001);
  EXPECT_LT(ringing, c.settle_amplitude_deg);
}

TEST(SimPanTilt, ImperfectionsMoveTheTruthNotTheSteps) {
  FakeClock clock;
  SimPanTiltConfig c;
  c.backlash_steps = 10;
  c.tilt_axis_offset_m = Eigen::Vector3d(0, 0.01, 0.02);
  c.axis_skew_deg = 0.5;
  c.settle_ms = 0;
  SimPanTiltUnit unit(c, clock.Fn());
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({100, 694}).ok());
  clock.Advance(10);
  EXPECT_EQ(*unit.Position(), (Steps{100, 694}));
  const Rigid truth = unit.TrueBaseFromRobot(*clock.now);
  const Rigid ideal =
      calib::BaseFromRobot(calib::DegToRad(100 * 0.0072), calib::DegToRad(694 * 0.0072));
  EXPECT_GT(calib::RotationAngle(truth.R.transpose() * ideal.R), calib::DegToRad(0.01));
  EXPECT_GT(truth.t.norm(), 1e-4);  // the offset tilt axis translates the stage
}

// The sim's axes are conventions.md's `axes` model: with any offset (a
// 3-vector) and skew, the unit's truth is the model's kinematics with the
// component of the offset along the axes' common perpendicular, its frames
// moved along the pan axis by ModelAxesOf's shift.
TEST(SimPanTilt, AxesAreTheConventionsModelUpToAShiftAlongThePanAxis) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    SimPanTiltConfig c;
    c.axis_skew_deg = 2 * u(rng);
    c.tilt_axis_offset_m = 0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const ModelAxes m = ModelAxesOf(c);
    EXPECT_EQ(m.kinematics.model, calib::KinematicsModel::kAxes);
    EXPECT_DOUBLE_EQ(m.kinematics.axis_offset_m, c.tilt_axis_offset_m.z());
    EXPECT_DOUBLE_EQ(calib::RadToDeg(m.kinematics.axis_skew_rad), c.axis_skew_deg);
    EXPECT_EQ(m.shift.x(), 0);
    EXPECT_EQ(m.shift.z(), 0);
    const Rigid shift{Eigen::Matrix3d::Identity(), m.shift};
    const double pan = 60 * u(rng), tilt = 40 * u(rng);
    const Rigid sim = TrueBaseFromRobot(c, pan, tilt);
    const Rigid model =
        shift * calib::BaseFromRobot({calib::DegToRad(pan), calib::DegToRad(tilt)}, m.kinematics) *
        shift.Inverse();
    EXPECT_LT((sim.R - model.R).norm(), 1e-14);
    EXPECT_LT((sim.t - model.t).norm(), 1e-15);
  }
}

// An offset of the tilt axis along itself, or along the pan axis, changes no
// image: the projections of the chart are those of an ideal head (with its
// frames moved along the pan axis, for the second) at every pose.
TEST(SimPanTilt, AnOffsetAlongThePanOrTiltAxisChangesNoImage) {
  const Scene scene;
  SimPanTiltConfig along_tilt;
  along_tilt.axis_skew_deg = 0.4;
  along_tilt.tilt_axis_offset_m =
      0.03 * (calib::RotationZ(calib::DegToRad(0.4)) * Eigen::Vector3d::UnitX());
  SimPanTiltConfig skewed_only;
  skewed_only.axis_skew_deg = 0.4;
  SimPanTiltConfig along_pan;
  along_pan.tilt_axis_offset_m = Eigen::Vector3d(0, 0.02, 0);
  Scene moved = scene;  // the frames moved 20 mm along the pan axis
  const Rigid d{Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0.02, 0)};
  moved.camera_from_robot = scene.camera_from_robot * d;
  moved.base_from_world = d.Inverse() * scene.base_from_world;
  const std::pair<double, double> poses[] = {{0, 0}, {0, 5}, {5, 5}, {-7, 3}, {12, -9}};
  for (auto [pan, tilt] : poses) {
    auto image = [&](const Scene& sc, const SimPanTiltConfig& c) {
      return ProjectViews(sc, {TrueBaseFromRobot(c, pan, tilt)}, 0.0, 1).views[0].image;
    };
    const auto a = image(scene, along_tilt), b = image(scene, skewed_only);
    const auto e = image(scene, along_pan), f = image(moved, SimPanTiltConfig{});
    double tilt_diff = 0, pan_diff = 0, unmoved_diff = 0;
    const auto g = image(scene, SimPanTiltConfig{});
    for (size_t j = 0; j < a.size(); ++j) {
      tilt_diff = std::max(tilt_diff, (a[j] - b[j]).norm());
      pan_diff = std::max(pan_diff, (e[j] - f[j]).norm());
      unmoved_diff = std::max(unmoved_diff, (e[j] - g[j]).norm());
    }
    EXPECT_LT(tilt_diff, 1e-9) << pan << ", " << tilt;
    EXPECT_LT(pan_diff, 1e-9) << pan << ", " << tilt;
    if (tilt != 0) {
      EXPECT_GT(unmoved_diff, 0.1) << "the offset does move the stage";
    }
  }
}

TEST(SimPanTilt, StallFaultStopsShortOfTheTarget) {
  FakeClock clock;
  SimPanTiltConfig c;
  c.stall_fraction = 0.5;
  SimPanTiltUnit unit(c, clock.Fn());
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({1000, 0}).ok());
  clock.Advance(10);
  EXPECT_EQ(unit.Position()->pan, 500);
}

// On the real clock, sped up: AwaitStopped returns when the move is done,
// and times out when asked to wait less.
TEST(SimPanTilt, AwaitStoppedWaitsForTheMove) {
  SimPanTiltConfig c;
  c.time_scale = 20;  // a 1 s move takes 50 ms
  c.pan = {1000, 1e9};
  SimPanTiltUnit unit(c);
  ASSERT_TRUE(unit.Open().ok());
  ASSERT_TRUE(unit.MoveTo({1000, 0}).ok());
  auto early = unit.AwaitStopped(std::chrono::milliseconds(5));
  ASSERT_FALSE(early.ok());
  EXPECT_EQ(early.error().code, ErrorCode::kTimeout);
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(unit.Position()->pan, 1000);
  // A halt from another thread ends the wait early.
  ASSERT_TRUE(unit.MoveTo({-3000, 0}).ok());
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    (void)unit.Halt();
  });
  ASSERT_TRUE(unit.AwaitStopped(std::chrono::milliseconds(5000)).ok());
  stopper.join();
  EXPECT_GT(unit.Position()->pan, -3000);
}

class SimCameraTest : public ::testing::Test {
 protected:
  SimCameraTest() : unit_(UnitConfig(), clock_.Fn()) { EXPECT_TRUE(unit_.Open().ok()); }
  static SimPanTiltConfig UnitConfig() {
    SimPanTiltConfig c;
    c.pan = {2000, 8000};
    c.tilt = {2000, 8000};
    return c;
  }
  std::vector<Eigen::Vector2d> Truth(const Scene& scene, std::int64_t t) const {
    std::vector<Eigen::Vector2d> uv;
    const Rigid T = scene.CameraFromWorld(unit_.TrueBaseFromRobot(t));
    for (const auto& p : scene.chart.WorldPoints())
      uv.push_back(calib::Project(scene.intrinsics, T * p));
    return uv;
  }
  static double Rms(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
    double s = 0;
    for (size_t i = 0; i < a.size(); ++i) s += (a[i] - b[i]).squaredNorm();
    return std::sqrt(s / static_cast<double>(a.size()));
  }
  FakeClock clock_;
  SimPanTiltUnit unit_;
};

TEST_F(SimCameraTest, QueuedFramesGoStaleAndFrameAfterSkipsThem) {
  Scene scene;
  SimCameraConfig cc;
  SimCamera camera(cc, scene, RenderOptions{}, unit_, clock_.Fn(), clock_.Sleep());
  ASSERT_TRUE(camera.Start().ok());
  clock_.Advance(0.5);  // 15 frames exposed; 4 buffers hold the first 4
  ASSERT_TRUE(unit_.MoveTo({694, 0}).ok());
  clock_.Advance(1.0);
  const std::int64_t settled = unit_.MoveEndNs() + static_cast<std::int64_t>(150e6);
  ASSERT_LT(settled, *clock_.now);

  auto stale = camera.NextQueued(std::chrono::milliseconds(100));
  ASSERT_TRUE(stale.ok()) << stale.error().message;
  EXPECT_EQ(stale->sequence, 0u);  // exposed before the move, still first in the queue
  auto fresh = camera.FrameAfter(settled, std::chrono::milliseconds(100));
  ASSERT_TRUE(fresh.ok()) << fresh.error().message;
  EXPECT_GE(fresh->exposure_start_ns, settled);
  auto corners = calib::DetectChessboard(fresh->image, 9, 6);
  ASSERT_TRUE(corners.ok()) << corners.error().message;
  EXPECT_LT(Rms(*corners, Truth(scene, fresh->exposure_start_ns)), 0.05);
}

TEST_F(SimCameraTest, NoiseIsFreshInEveryFrameAndRepeatsFromRunToRun) {
  SimCameraConfig cc;
  RenderOptions noisy;
  noisy.noise_sigma = 0.05;
  SimCamera first(cc, Scene{}, noisy, unit_, clock_.Fn(), clock_.Sleep());
  ASSERT_TRUE(first.Start().ok());
  clock_.Advance(0.2);
  auto a = first.FrameAfter(*clock_.now, std::chrono::milliseconds(100));
  auto b = first.FrameAfter(*clock_.now, std::chrono::milliseconds(100));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(cv::norm(a->image, b->image, cv::NORM_L1), 0) << "the same noise twice";
  // Another run, started at another time: its first frame here is the same.
  clock_.Advance(0.77);
  SimCamera second(cc, Scene{}, noisy, unit_, clock_.Fn(), clock_.Sleep());
  ASSERT_TRUE(second.Start().ok());
  clock_.Advance(0.35);
  auto c = second.FrameAfter(*clock_.now, std::chrono::milliseconds(100));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->sequence, a->sequence);
  EXPECT_EQ(cv::norm(a->image, c->image, cv::NORM_L1), 0);
}

TEST_F(SimCameraTest, FramesExposedDuringAMoveAreBlurred) {
  Scene scene;
  SimCameraConfig cc;
  cc.exposure_ms = 30;
  SimCamera camera(cc, scene, RenderOptions{}, unit_, clock_.Fn(), clock_.Sleep());
  ASSERT_TRUE(camera.Start().ok());
  ASSERT_TRUE(unit_.MoveTo({-1500, 0}).ok());  // at 2000 steps/s: 14 degrees/s
  const std::int64_t moving = *clock_.now + static_cast<std::int64_t>(0.3e9);
  clock_.Advance(0.3);  // cruising; the next frame is exposed during the move
  auto frame = camera.FrameAfter(moving, std::chrono::milliseconds(100));
  ASSERT_TRUE(frame.ok());
  auto corners = calib::DetectChessboard(frame->image, 9, 6);
  // Smeared by about 0.4 degrees (10 px): blurred or far off.
  if (corners.ok()) {
    EXPECT_GT(Rms(*corners, Truth(scene, frame->exposure_start_ns)), 0.5);
  }
}

// A ring's blur costs few renders, and looks as the mean of many does.
TEST_F(SimCameraTest, AFrameExposedWhileTheHeadRingsIsBlurredAsItMoves) {
  Scene scene;
  SimCamera camera(SimCameraConfig{}, scene, RenderOptions{}, unit_, clock_.Fn(), clock_.Sleep());
  ASSERT_TRUE(camera.Start().ok());
  ASSERT_TRUE(unit_.MoveTo({694, 0}).ok());
  auto frame = camera.FrameAfter(unit_.MoveEndNs(), std::chrono::milliseconds(2000));
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  const std::int64_t t0 = frame->exposure_start_ns, t1 = t0 + 10'000'000;
  ASSERT_FALSE(unit_.SettledAt(t0));
  // The exposure as the mean of 64 renders (at the middles of its 64
  // parts), and as one at its start.
  cv::Mat sum, one;
  for (int i = 0; i < 64; ++i) {
    ASSERT_TRUE(RenderReflectance(scene,
                                  scene.CameraFromWorld(
                                      unit_.TrueBaseFromRobot(t0 + (t1 - t0) * (2 * i + 1) / 128)),
                                  RenderOptions{}, &one)
                    .ok());
    if (i == 0) {
      sum = one.clone();
    } else {
      sum += one;
    }
  }
  auto dense = Expose(sum / 64, RenderOptions{});
  auto sharp = Render(scene, scene.CameraFromWorld(unit_.TrueBaseFromRobot(t0)), RenderOptions{});
  ASSERT_TRUE(dense.ok() && sharp.ok());
  auto seen = calib::DetectChessboard(frame->image, 9, 6);
  auto blurred = calib::DetectChessboard(*dense, 9, 6);
  auto still = calib::DetectChessboard(*sharp, 9, 6);
  ASSERT_TRUE(seen.ok() && blurred.ok() && still.ok());
  const double off = Rms(*seen, *blurred), unblurred = Rms(*still, *blurred);
  std::cout << "exposed " << 1e-6 * static_cast<double>(t0 - unit_.MoveEndNs())
            << " ms after the move: " << off << " px from 64 renders' mean, which is " << unblurred
            << " px from the exposure's start" << std::endl;
  EXPECT_LT(off, 0.01);
  EXPECT_GT(unblurred, 3 * off);
}

TEST(SimCamera, FaultsDropFramesAndTimeOut) {
  SimPanTiltUnit unit(SimPanTiltConfig{});
  ASSERT_TRUE(unit.Open().ok());
  SimCameraConfig cc;
  cc.time_scale = 10;
  cc.drop_every = 2;
  cc.stop_after_frames = 2;
  Scene scene;
  RenderOptions ro;
  SimCamera camera(cc, scene, ro, unit);
  EXPECT_EQ(camera.FrameAfter(0, std::chrono::milliseconds(10)).error().code, ErrorCode::kCamera);
  ASSERT_TRUE(camera.Start().ok());
  auto a = camera.NextQueued(std::chrono::milliseconds(1000));
  auto b = camera.NextQueued(std::chrono::milliseconds(1000));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(b->sequence - a->sequence, 2u);  // every second frame dropped
  auto none = camera.NextQueued(std::chrono::milliseconds(50));
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, ErrorCode::kTimeout);
}

TEST(SimCamera, AnUnpluggedCameraStaysGone) {
  SimPanTiltUnit unit(SimPanTiltConfig{});
  ASSERT_TRUE(unit.Open().ok());
  SimCameraConfig cc;
  cc.time_scale = 10;
  cc.unplug_after_frames = 2;
  SimCamera camera(cc, Scene{}, RenderOptions{}, unit);
  ASSERT_TRUE(camera.Start().ok());
  ASSERT_TRUE(camera.NextQueued(std::chrono::milliseconds(1000)).ok());
  ASSERT_TRUE(camera.NextQueued(std::chrono::milliseconds(1000)).ok());
  auto gone = camera.NextQueued(std::chrono::milliseconds(1000));
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.error().code, ErrorCode::kDeviceGone);
  EXPECT_NE(gone.error().message.find("unplugged after 2 frames"), std::string::npos);
  // Restarting the stream does not bring it back.
  ASSERT_TRUE(camera.Stop().ok());
  EXPECT_EQ(camera.Start().error().code, ErrorCode::kDeviceGone);
  EXPECT_EQ(camera.FrameAfter(0, std::chrono::milliseconds(10)).error().code,
            ErrorCode::kDeviceGone);
}

}  // namespace
}  // namespace pthead::sim
